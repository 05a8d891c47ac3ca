"""A box squeezed flat between the two finger pads stays a grasp.

The square peg (10 mm steel box in a holder) in randomised worlds of `costream eval`: with
the pads' former rigid contact impedance (the objects' TIGHT_SOLIMP), seeds 3 and 5 blew up
as the fingers closed (seed 3: MuJoCo's bad-acceleration reset; seed 5: the peg shot out at
several m/s, 234 N of true force) and 6 of 6 grasp-time seeds failed; the gel pads'
PAD_SOLIMP holds them. Real compiler, solver and simulator; the judge reads the world.
"""

from __future__ import annotations

from pathlib import Path

import pytest

from costream_compiler.evaluation.profile import load_task_profile
from costream_compiler.evaluation.trial import run_trial

pytestmark = pytest.mark.slow

TASK = Path(__file__).resolve().parents[2] / "examples" / "square_peg_insertion" / "task.yaml"


@pytest.mark.parametrize("seed", [3, 5])
def test_square_peg_grasp_holds_in_randomised_worlds(seed: int) -> None:
    rec = run_trial(str(TASK), "full", seed, load_task_profile(TASK, "franka_panda"))
    assert not rec["sim_unstable"], rec["failure_reason"]
    # the grasp closed, lifted the peg and carried it to the hole
    assert rec["failed_stage"] not in ("grasp", "lift", "approach"), rec["failure_reason"]
    assert rec["stages_done"] >= 4, rec["failure_reason"]
    # no impact spike anywhere in the run: a blown-up squeeze showed 50-800 N
    assert rec["true_peak_force_n"] < 25.0
