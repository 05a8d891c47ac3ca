"""Randomised evaluation: world draws, per-trial compile from perception, the sweep, the CLI."""

from __future__ import annotations

import json
import math
import shutil
from pathlib import Path

import numpy as np
import pytest
from typer.testing import CliRunner

from costream_compiler.cli import app
from costream_compiler.evaluation import trial as tr
from costream_compiler.evaluation.profile import load_profile
from costream_compiler.evaluation.world_draw import draw_world
from costream_plan.se3 import SE3
from costream_runtime.robot_model import RobotModel
from costream_runtime.sim.mujoco_backend import MujocoBackend
from costream_runtime.sim.variation import apply_physics, draw_physics, mismatched_model

EXAMPLES = Path(__file__).parents[2] / "examples"
DRILL = str(EXAMPLES / "drill_insertion" / "task.yaml")
runner = CliRunner()


@pytest.fixture(scope="module")
def profile() -> dict:
    return load_profile("franka_panda")


@pytest.fixture(scope="module")
def nominal() -> dict:
    return tr._nominal(DRILL).model_dump(mode="json")


def test_wilson_interval_known_values():
    assert tr.wilson_interval(0, 15) == pytest.approx((0.0, 0.2039), abs=1e-4)
    assert tr.wilson_interval(15, 15) == pytest.approx((0.7961, 1.0), abs=1e-4)
    assert tr.wilson_interval(12, 15) == pytest.approx((0.5481, 0.9295), abs=1e-4)


def test_world_draws_stay_in_the_declared_ranges(profile, nominal):
    scene = nominal["scene"]
    belief = {o["id"]: SE3.from_dict(o["pose"]) for o in scene["objects"]}
    src = {o["id"]: o["geometry_source"] for o in scene["objects"]}
    play = profile["placement"]["contained"]
    clip = profile["perception"]["sigma_clip"]
    moved = []
    for seed in range(20):
        true, seen, rec = draw_world(tr.trial_rng(DRILL, seed), scene, profile)
        truth = {o["id"]: SE3.from_dict(o["pose"]) for o in true["objects"]}
        for oid in ("fixture", "bit_holder"):  # fixtures: within 3 sigma of calibration
            d = truth[oid].translation - belief[oid].translation
            assert np.abs(d).max() <= 3 * src[oid]["pose_sigma_m"] + 1e-12
        # the bit sits in its holder: it moves with the holder, within the seat's play
        holder_shift = truth["bit_holder"].translation - belief["bit_holder"].translation
        d_bit = truth["drill_bit"].translation - belief["drill_bit"].translation - holder_shift
        assert np.abs(d_bit[:2]).max() <= play["xy_m"] + 2e-5
        for oid, T_seen in seen.items():  # perception: within its stated sigma (3-sigma clip)
            dm, dr = truth[oid].distance(T_seen)
            assert dm <= math.sqrt(3) * clip * src[oid]["pose_sigma_m"] + 1e-12
            assert math.degrees(dr) <= clip * src[oid]["pose_sigma_deg"] + 1e-9
        moved.append(rec["drill_bit"]["perceived_minus_true"]["dxyz_m"])
    assert np.std(np.array(moved), axis=0).min() > 1e-4  # perception errs, trial to trial
    again = draw_world(tr.trial_rng(DRILL, 3), scene, profile)[2]
    assert again == draw_world(tr.trial_rng(DRILL, 3), scene, profile)[2]  # seeded


def test_a_movable_object_on_the_table_is_placed_within_range(profile):
    gpu = str(EXAMPLES / "gpu_insertion" / "task.yaml")
    scene = tr._nominal(gpu).scene.model_dump(mode="json")
    tb = profile["placement"]["table"]
    offs = [
        draw_world(tr.trial_rng(gpu, s), scene, profile)[2]["gpu"]["true_minus_belief"]
        for s in range(20)
    ]
    xy = np.array([o["dxyz_m"][:2] for o in offs])
    yaw = np.array([o["yaw_deg"] for o in offs])
    assert np.abs(xy).max() <= tb["xy_m"] and np.abs(xy).max() > 0.5 * tb["xy_m"]
    assert np.abs(yaw).max() <= tb["yaw_deg"] + 1e-9 and np.abs(yaw).max() > 5.0
    assert all(abs(o["dxyz_m"][2]) < 1e-9 for o in offs)  # it still rests on the table


def test_the_plan_is_compiled_from_what_perception_saw(profile, nominal):
    _, seen, _ = draw_world(tr.trial_rng(DRILL, 1), nominal["scene"], profile)
    plan = tr.compile_perceived(DRILL, seen).model_dump(mode="json")
    poses = {o["id"]: SE3.from_dict(o["pose"]) for o in plan["scene"]["objects"]}
    for oid in ("fixture", "bit_holder"):
        assert poses[oid].distance(seen[oid])[0] < 1e-9
    # the bit `in` the calibrated holder is located by the *perceived* holder's socket
    # (axis and floor: costream_compiler/seating.py), its turn about the axis as perceived
    belief = {o["id"]: SE3.from_dict(o["pose"]) for o in nominal["scene"]["objects"]}
    seated = seen["bit_holder"] @ belief["bit_holder"].inverse() @ belief["drill_bit"]
    np.testing.assert_allclose(poses["drill_bit"].translation, seated.translation, atol=1e-9)
    assert 0.0 < poses["drill_bit"].distance(seen["drill_bit"])[0] < 0.006
    pre = next(s for s in plan["stages"] if s["name"] == "pre_grasp")
    pre0 = next(s for s in nominal["stages"] if s["name"] == "pre_grasp")
    moved = SE3.from_dict(pre["anchor"]).distance(SE3.from_dict(pre0["anchor"]))[0]
    assert moved > 1e-4  # grounding ran on the perceived bit, not the belief


def test_physics_and_model_mismatch_are_applied(profile, nominal):
    phys = draw_physics(np.random.default_rng(0), profile, nominal["scene"])
    b = MujocoBackend(nominal["scene"], torque_noise_std_Nm=0.0)
    mu0 = b.model.geom_friction[:, 0].copy()
    m0 = b.model.body_mass[b.info.object_body_id["drill_bit"]]
    model = RobotModel.load()
    apply_physics(b, model, phys)
    bit = b.info.object_body_id["drill_bit"]
    assert b.model.body_mass[bit] == pytest.approx(m0 * phys["mass_factor"]["drill_bit"])
    assert not np.allclose(b.model.geom_friction[:, 0], mu0)
    dof = np.asarray(b.info.robot.arm_dofadr)
    np.testing.assert_allclose(b.model.dof_frictionloss[dof], phys["joint_friction_nm"])
    # the sensor bias is what the drawn end-effector wrench amounts to at the joints
    s = b.read()
    model.update(s.q, s.dq)
    F = np.linalg.lstsq(model.J_tcp.T, b.tau_bias_Nm, rcond=None)[0]
    np.testing.assert_allclose(F, phys["tau_bias_wrench"], atol=1e-6)
    # the controller's model carries the payload error the world does not have
    mm = mismatched_model(phys)
    mm.update(s.q, s.dq)
    dg = mm.gravity - model.gravity
    assert np.abs(dg).max() > 0.05 * abs(phys["payload_mass_error_kg"]) > 0


@pytest.mark.parametrize(
    "args, says",
    [
        (["--trials", "0"], "--trials"),
        (["--trials", "-3"], "--trials"),
        (["--conditions", "full,bogus"], "valid choices: full, ablate-reactive, open-loop"),
        (["--perturb", "rotate:10deg@nope+0.5s"], "valid choices:"),
        (["--perturb", "rotate:ten"], "expected e.g."),
    ],
)
def test_bad_eval_input_exits_2_before_any_trial(tmp_path, args, says):
    out = tmp_path / "ev"
    res = runner.invoke(app, ["eval", str(EXAMPLES), *args, "--out", str(out)])
    assert res.exit_code == 2, res.output
    assert says in res.output
    assert not out.exists()


@pytest.mark.slow
def test_sweep_same_table_with_jobs_and_resume(tmp_path):
    shutil.copytree(EXAMPLES / "press_button", tmp_path / "tasks" / "press_button")
    tasks = str(tmp_path / "tasks")
    one, two = tmp_path / "one", tmp_path / "two"
    base = ["eval", tasks, "--trials", "2", "--conditions", "full", "--json", "--html"]
    r1 = runner.invoke(app, [*base, "--out", str(one)])
    r2 = runner.invoke(app, [*base, "--out", str(two), "--jobs", "2"])
    assert r1.exit_code == r2.exit_code == 0, r2.output
    t1 = json.loads((one / "table.json").read_text())
    assert t1 == json.loads((two / "table.json").read_text())
    (row,) = t1["rows"]
    assert row["task"] == "press_button" and row["full"]["trials"] == 2
    recs = [json.loads(x) for x in (one / "trials.jsonl").read_text().splitlines()]
    assert sorted(r["seed"] for r in recs) == [0, 1]
    for r in recs:  # what each trial drew and ran with is on record
        assert r["world"]["panel"]["true_minus_belief"]["dxyz_m"] != [0.0, 0.0, 0.0]
        assert set(r["physics"]) >= {"pad_friction_factor", "tau_bias_wrench"}
        assert r["wall_s"] > 0 and r["duration_s"] > 0 and "true_peak_force_n" in r
        assert isinstance(r["recoveries"], list)  # the recoveries the trial made
    # the same seeds draw the same worlds and give the same outcomes, whatever the order
    by_seed = {r["seed"]: r for r in recs}
    recs2 = [json.loads(x) for x in (two / "trials.jsonl").read_text().splitlines()]
    for r in recs2:
        a = {k: v for k, v in by_seed[r["seed"]].items() if k != "wall_s"}
        assert a == {k: v for k, v in r.items() if k != "wall_s"}
    # --resume runs nothing that is already there
    before = (one / "trials.jsonl").read_text()
    r3 = runner.invoke(app, [*base, "--out", str(one), "--resume"])
    assert r3.exit_code == 0 and (one / "trials.jsonl").read_text() == before
    assert (one / "table.md").read_text().startswith("| task | full |")
    # --html: each trial's run folder with its own page, linked from OUT/report.html
    page = (one / "report.html").read_text()
    for r in recs:
        assert r["run_dir"] == f"runs/press_button/full/seed{r['seed']}"
        assert (one / r["run_dir"] / "log.npz").is_file()
        assert (one / r["run_dir"] / "report.html").is_file()
        assert f'href="{r["run_dir"]}/report.html"' in page


def _task_with_evaluation(tmp_path: Path, block: str) -> Path:
    d = tmp_path / "tasks" / "gpu_insertion"
    shutil.copytree(EXAMPLES / "gpu_insertion", d)
    (d / "task.yaml").write_text((d / "task.yaml").read_text() + block)
    return d / "task.yaml"


def test_a_tasks_evaluation_block_overrides_the_profile(tmp_path):
    from costream_compiler.evaluation.cli_support import prepare_eval

    task = _task_with_evaluation(
        tmp_path, "evaluation:\n  placement:\n    table: {xy_m: 0.0, yaw_deg: 40}\n"
    )
    spec = prepare_eval([task], 1, "full", None, None)
    prof = spec.profiles[str(task)]
    assert prof["placement"]["table"] == {"xy_m": 0.0, "yaw_deg": 40}
    assert prof["judge"] == load_profile("franka_panda")["judge"]  # the rest as declared
    scene = tr._nominal(str(task)).scene.model_dump(mode="json")
    off = draw_world(tr.trial_rng(task, 0), scene, prof)[2]["gpu"]["true_minus_belief"]
    assert off["dxyz_m"][:2] == [0.0, 0.0]


def test_a_bad_evaluation_block_names_file_line_and_path(tmp_path):
    task = _task_with_evaluation(tmp_path, "evaluation:\n  placement:\n    tabel: {xy_m: 0.1}\n")
    out = tmp_path / "ev"
    res = runner.invoke(app, ["eval", str(task), "--trials", "1", "--out", str(out)])
    assert res.exit_code == 2 and not out.exists()
    assert "task.yaml:" in res.output and "evaluation.placement.tabel" in res.output
    assert "valid choices: contained, fixture_sigma_clip, table" in res.output
    assert "|     tabel: {xy_m: 0.1}" in res.output and "did you mean 'table'?" in res.output


@pytest.mark.parametrize(
    "stage, says",
    [("nope", "has no stage 'nope'"), ("pre_grasp", "holds nothing in stage 'pre_grasp'")],
)
def test_run_refuses_a_perturbation_of_an_unknown_or_empty_handed_stage(tmp_path, stage, says):
    plan = tmp_path / "plan.json"
    assert runner.invoke(app, ["compile", DRILL, "-o", str(plan)]).exit_code == 0
    out = tmp_path / "run"
    res = runner.invoke(
        app,
        ["run", str(plan), "--sim", "--perturb", f"rotate:10deg@{stage}+0.5s", "--out", str(out)],
    )
    assert res.exit_code == 2 and not out.exists()
    assert says in res.output
    assert "valid choices (stages that hold a rigid part): grasp, lift, approach, insert" in (
        res.output
    )


def test_run_refuses_to_turn_a_held_cloth_naming_it(tmp_path):
    plan = tmp_path / "plan.json"
    task = str(EXAMPLES / "clothes_to_box" / "task.yaml")
    assert runner.invoke(app, ["compile", task, "-o", str(plan)]).exit_code == 0
    out = tmp_path / "run"
    res = runner.invoke(
        app,
        ["run", str(plan), "--sim", "--perturb", "rotate:10deg@transfer+0.5s", "--out", str(out)],
    )
    assert res.exit_code == 2 and not out.exists()
    assert "stage 'transfer' holds the cloth 'towel', which cannot be turned" in res.output
    assert "valid choices (stages that hold a rigid part): none" in res.output


# --- the progress display (stderr; no simulation: trials are faked) ------------------------


class _Clock:
    def __init__(self) -> None:
        self.t = 100.0

    def __call__(self) -> float:
        return self.t


def _rec(task: str, cond: str, seed: int, ok: bool) -> dict:
    return {
        "task": task,
        "condition": cond,
        "seed": seed,
        "success": ok,
        "failed_stage": None if ok else "press",
    }


def _work(conds=("full",), trials=2):
    from costream_compiler.evaluation.runner import EvalSpec

    return EvalSpec([str(EXAMPLES / "press_button" / "task.yaml")], list(conds), trials).work()


def test_progress_counts_rate_eta_and_successes_per_task():
    import io

    from costream_compiler.evaluation.progress import EvalProgress

    clock, buf = _Clock(), io.StringIO()
    work = _work(("full", "open-loop"), trials=2)
    with EvalProgress(work, stream=buf, live=True, clock=clock, width=300, refresh_s=None) as p:
        assert p.status().startswith("[0/4] 0% · -- trials/min · elapsed 0s · ETA --")
        clock.t += 30
        p.result(_rec("press_button", "full", 0, True))
        clock.t += 30
        p.result(_rec("press_button", "open-loop", 0, False))
        assert p.status() == (
            "[2/4] 50% · 2.0 trials/min · elapsed 1m00s · ETA 1m00s · "
            "successes: press_button full 1/1, open-loop 0/1"
        )
    out = buf.getvalue()
    assert "\r\x1b[2K[1/4] press_button full seed 0: success\n" in out
    assert "[2/4] press_button open-loop seed 0: failed at press\n" in out
    assert out.endswith("\r\x1b[2K" + p.status() + "\n")  # the last state stays on screen


def test_progress_resumed_trials_count_as_done_not_in_the_rate():
    import io

    from costream_compiler.evaluation.progress import EvalProgress

    clock = _Clock()
    work = _work(trials=3)
    done = [_rec("press_button", "full", 0, True), _rec("other", "full", 0, True)]
    p = EvalProgress(work, done, stream=io.StringIO(), live=False, clock=clock)
    assert (p.done, p.total, p.rate_per_min(), p.eta_s()) == (1, 3, None, None)
    clock.t += 60
    p.result(_rec("press_button", "full", 1, False))
    assert p.rate_per_min() == pytest.approx(1.0) and p.eta_s() == pytest.approx(60.0)
    assert p.successes() == "press_button full 1/2"


def test_progress_off_a_terminal_is_one_plain_line_per_trial_and_fits_the_width():
    import io

    from costream_compiler.evaluation.progress import EvalProgress

    buf = io.StringIO()
    with EvalProgress(_work(), stream=buf, clock=_Clock()) as p:  # StringIO: no terminal
        p.result(_rec("press_button", "full", 0, True))
    assert buf.getvalue() == "[1/2] press_button full seed 0: success\n"
    live = io.StringIO()
    with EvalProgress(_work(), stream=live, live=True, width=30, refresh_s=None):
        pass
    assert all(len(x) <= 29 for x in live.getvalue().replace("\r\x1b[2K", "\n").splitlines())


@pytest.fixture
def fake_trials(monkeypatch):
    """`costream eval` with every trial faked: seed 0 succeeds, the others fail."""
    from costream_compiler.evaluation import cli_support

    def run_trials(spec, out, jobs, resume, on_result, ray=None):
        out.mkdir(parents=True, exist_ok=True)
        recs = []
        for t in spec.work():
            recs.append(_rec(t.key[0], t.condition, t.seed, t.seed == 0))
            on_result(recs[-1])
        return recs

    monkeypatch.setattr(cli_support, "run_trials", run_trials)
    return [str(EXAMPLES / "press_button"), "--trials", "3"]


def test_eval_json_keeps_stdout_machine_readable(fake_trials, tmp_path, monkeypatch):
    from costream_compiler.evaluation import progress

    args = ["eval", *fake_trials, "--json", "--out", str(tmp_path / "ev")]
    res = runner.invoke(app, args)
    assert res.exit_code == 0, res.output
    assert json.loads(res.stdout)["rows"][0]["full"]["successes"] == 1
    assert res.stderr == ""  # not a terminal: nothing drawn, as before
    monkeypatch.setattr(progress, "is_terminal", lambda stream: True)
    res = runner.invoke(app, args)
    assert json.loads(res.stdout)["rows"][0]["full"]["trials"] == 3  # still only JSON
    assert "[3/3] 100%" in res.stderr and "successes: press_button full 1/3" in res.stderr


def test_eval_progress_lines_off_a_terminal_and_quiet(fake_trials, tmp_path):
    res = runner.invoke(app, ["eval", *fake_trials, "--out", str(tmp_path / "a")])
    assert res.exit_code == 0, res.output
    assert res.stderr.splitlines() == [
        "[1/3] press_button full seed 0: success",
        "[2/3] press_button full seed 1: failed at press",
        "[3/3] press_button full seed 2: failed at press",
    ]
    assert "| press_button | 1/3" in res.stdout
    res = runner.invoke(app, ["eval", *fake_trials, "--quiet", "--out", str(tmp_path / "b")])
    assert res.exit_code == 0 and res.stderr == ""
    assert "| press_button | 1/3" in res.stdout  # the table is the result: still printed
