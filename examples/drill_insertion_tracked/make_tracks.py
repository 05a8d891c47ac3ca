"""Regenerate ``approach_tracks.json``: the drill bit's approach as a 3D keypoint tracker
would report it from an imagined video (deterministic; run from the repository root with
``python examples/drill_insertion_tracked/make_tracks.py``).

Known motion ``D(t)`` of the bit in the world, relative to frame 0 (the bit where the
approach starts, centre at (0.45, -0.15, 0.125) m, upright): over 4 s, min-jerk in time,
a translation along an arc from (0, 0, 0) to (0.05, 0.30, -0.03) m with a 4 cm rise in the
middle, no rotation. It ends with the bit's tip 10 mm above the bore's mouth. Ten keypoints
on the bit-in-hand assembly; 0.2 mm noise, 20 % occlusion, 5 % outliers.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from costream_compiler.motion.keypoint_tracks import save_tracks, synthesize_tracks
from costream_compiler.motion.timing import min_jerk
from costream_plan.se3 import SE3

T_W_BIT0 = SE3.from_pos_quat([0.45, -0.15, 0.125], [1, 0, 0, 0])
# Ten keypoints on the rigid bit-in-hand assembly, in the bit frame: the tip, the top, and
# points on the fingers and hand (a tracker follows what it sees of the moving object).
KEYPOINTS_BIT_M = np.array(
    [
        [0.0, 0.0, -0.035],
        [0.0, 0.0, 0.035],
        [0.03, 0.0, 0.05],
        [-0.03, 0.0, 0.05],
        [0.0, 0.04, 0.07],
        [0.02, -0.02, 0.0],
        [0.03, 0.03, 0.06],
        [-0.03, -0.03, 0.06],
        [0.0, -0.04, 0.04],
        [-0.02, 0.02, -0.02],
    ]
)
TIMES_S = np.linspace(0.0, 4.0, 41)
DISPLACEMENT_M = np.array([0.05, 0.30, -0.03])
RISE_M = 0.04


def approach_motion(t_s: float) -> SE3:
    s = float(min_jerk(np.array([t_s / TIMES_S[-1]]))[0])
    p = DISPLACEMENT_M * s + np.array([0.0, 0.0, RISE_M * 4.0 * s * (1.0 - s)])
    return SE3.from_translation(p)


def main() -> None:
    tracks = synthesize_tracks(
        approach_motion,
        KEYPOINTS_BIT_M,
        T_W_BIT0,
        TIMES_S,
        noise_m=2e-4,
        occlusion_fraction=0.2,
        outlier_fraction=0.05,
        seed=7,
    )
    out = Path(__file__).with_name("approach_tracks.json")
    save_tracks(tracks, out, description="drill bit approach over the fixture (synthetic)")
    print(f"wrote {out}")


if __name__ == "__main__":
    main()
