"""Insertion without a lead-in (costream_compiler/insertion_strategy.py): the compiler
searches on the face where the cavity's chamfer and play cannot take the anchor's lateral
uncertainty, from the geometry alone, and goes straight in where they can."""

from __future__ import annotations

import json
import shutil
from pathlib import Path

import numpy as np
import pytest

from costream_compiler.compiler import compile_loaded
from costream_compiler.insertion_strategy import geometry_of_refs
from costream_compiler.loader import load_task
from costream_compiler.profiles import load_calibration
from costream_plan.trajectory import SampledTrajectory

REPO = Path(__file__).resolve().parents[2]
SQUARE = REPO / "examples/square_peg_insertion"


def _sharp_square(tmp_path: Path, chamfer_m: float = 0.0, width_m: float = 0.0104) -> Path:
    """The square peg example's scene with a socket of another width and chamfer (0.2 mm
    of play a side and no chamfer by default: a different task from the example)."""
    d = tmp_path / "sharp_square"
    shutil.copytree(SQUARE, d)
    scene = (d / "scene.yaml").read_text()
    old = "width: 0.0108, length: 0.0108, depth: 0.03, chamfer: 0.0015"
    assert old in scene
    scene = scene.replace(
        old, f"width: {width_m}, length: {width_m}, depth: 0.03, chamfer: {chamfer_m}"
    )
    (d / "scene.yaml").write_text(scene)
    return d / "task.yaml"


def _insert(plan):  # type: ignore[no-untyped-def]
    return next(s for s in plan.stages if s.kind == "insert")


def test_sharp_socket_gets_a_contact_spiral_from_its_geometry(tmp_path: Path) -> None:
    lt = load_task(_sharp_square(tmp_path))
    cal = load_calibration("franka_panda")
    g = geometry_of_refs("square_peg.tip", "fixture.square_hole", lt.task.scene, cal)
    assert g is not None and g.needs_search
    assert g.capture_m == pytest.approx(0.0002, abs=1e-9)  # play only, no chamfer
    plan = compile_loaded(lt)
    st = _insert(plan)
    assert st.motion.template == "insertion"
    # the force loop keeps it on the face and lets it tip; the lateral axes stay stiff
    assert st.composition.owned.force == ("z", "rx", "ry")
    assert st.composition.owned.residual == ("rx", "ry")
    assert st.controller.mode == "admittance"
    # the spiral: out to the uncertainty at a pitch below twice the capture range, at the
    # face's height (a constant z while it turns)
    traj = SampledTrajectory(st.motion.t, st.motion.pos, st.motion.quat_wxyz)
    t = np.linspace(0.0, traj.duration_s, 3000)
    P, _ = traj.sample_many(t)
    tool = np.asarray(st.T_tool_tcp.to_se3().inverse().translation)  # tcp -> tool offset
    assert np.allclose(tool[:2], 0.0)
    lateral = np.linalg.norm(P[:, :2] - P[0, :2], axis=1)
    radius, pitch = g.spiral(cal)
    assert lateral.max() == pytest.approx(radius, rel=0.05)
    assert pitch < 2.0 * g.capture_m
    k_out = int(np.argmax(lateral))  # the spiral's end; back to the axis and in after it
    k_in = int(np.argmax(lateral > 0.05 * radius))
    assert np.ptp(P[k_in : k_out + 1, 2]) < 1e-4  # on the face, not descending, as it turns
    assert P[-1, 2] - P[k_out, 2] > 0.015  # then in, to the depth


def test_a_cavity_that_captures_its_uncertainty_goes_straight_in(tmp_path: Path) -> None:
    """The same socket with the example's 1.5 mm chamfer and 0.4 mm play: no search, and
    the insertion as before (lateral and tilt on the force loop)."""
    lt = load_task(_sharp_square(tmp_path, chamfer_m=0.0015, width_m=0.0108))
    g = geometry_of_refs(
        "square_peg.tip", "fixture.square_hole", lt.task.scene, load_calibration("franka_panda")
    )
    assert g is not None and not g.needs_search
    st = _insert(compile_loaded(lt))
    assert st.composition.owned.force == ("x", "y", "rx", "ry")
    assert st.controller.stiffness[0] == pytest.approx(1000.0)


def test_examples_keep_their_insertions(tmp_path: Path) -> None:
    """No example's cavity needs the search (each has a chamfer that captures its
    uncertainty): their insert stages compile as they did (force on lateral and tilt)."""
    for name in ("square_peg_insertion", "templated_peg_insertion"):
        d = tmp_path / name
        shutil.copytree(REPO / "examples" / name, d)
        st = _insert(compile_loaded(load_task(d / "task.yaml")))
        assert st.composition.owned.force == ("x", "y", "rx", "ry"), name


def test_an_explicit_search_is_kept(tmp_path: Path) -> None:
    task = _sharp_square(tmp_path)
    text = task.read_text().replace(
        "residual_bounds: loose", "residual_bounds: loose\n    search: none"
    )
    task.write_text(text)
    st = _insert(compile_loaded(load_task(task)))
    assert st.composition.owned.force == ("x", "y", "rx", "ry")
    assert json.dumps(st.motion.model_dump(mode="json")).count("face") == 0


@pytest.mark.slow
def test_sharp_socket_insertion_succeeds_in_a_randomised_world(tmp_path: Path) -> None:
    """A randomised trial (true world drawn, compiled from perception, judged in the world)
    of the sharp square socket: the peg lands beside the mouth and the spiral finds it.
    Seed 0 is a debug seed: of this task's worlds 0-5, five succeed (measured with
    `costream eval`; seed 1 stalls on no_progress); before the search existed the square
    socket's worlds stalled at the mouth in 4 of 4."""
    from costream_compiler.evaluation.profile import load_profile
    from costream_compiler.evaluation.trial import run_trial

    task = _sharp_square(tmp_path)
    rec = run_trial(str(task), "full", 0, load_profile("franka_panda"))
    assert rec["success"], (rec["failure_reason"], rec["judge"]["reasons"])
    assert not rec["sim_unstable"]
