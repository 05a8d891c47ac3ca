"""Regenerate ``drill_insert_tracks.json`` from its known motion (deterministic).

Run: ``python examples/tracks/make_tracks.py`` (writes next to this file).
The motion and keypoints are documented in ``README.md`` beside this file and in
:func:`drill_insert_motion`.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from costream_compiler.motion.keypoint_tracks import save_tracks, synthesize_tracks
from costream_compiler.motion.timing import min_jerk
from costream_plan.se3 import SE3

T_W_DRILL0 = SE3.from_rpy_deg([0.55, 0.05, 0.25], [0.0, 0.0, 30.0])
"""Drill pose in the world at frame 0 (m, deg)."""

KEYPOINTS_DRILL_M = np.array(
    [
        [0.00, 0.00, 0.00],  # bit tip
        [0.00, 0.00, 0.06],  # chuck
        [0.08, 0.00, 0.10],  # motor back
        [0.03, 0.00, 0.02],  # handle top
        [0.04, 0.025, 0.07],  # left side
        [0.04, -0.025, 0.07],  # right side
    ]
)
"""Six keypoints in the drill frame (bit tip at the origin, bit along +z)."""

TIMES_S = np.linspace(0.0, 2.4, 49)  # 20 Hz, 49 frames


def drill_insert_motion(t_s: float) -> SE3:
    """Known motion ``D(t)`` in the world (relative to frame 0).

    Min-jerk over 2.4 s: down 0.10 m along world −z and +15° yaw about the bit axis
    (world z through the bit tip at frame 0).
    """
    s = float(min_jerk(t_s / 2.4))
    p_tip = T_W_DRILL0.translation
    rot = SE3.from_rpy_deg([0, 0, 0], [0.0, 0.0, 15.0 * s])
    about_tip = SE3.from_translation(p_tip) @ rot @ SE3.from_translation(-p_tip)
    return SE3.from_translation([0.0, 0.0, -0.10 * s]) @ about_tip


def main() -> None:
    tracks = synthesize_tracks(
        drill_insert_motion,
        KEYPOINTS_DRILL_M,
        T_W_DRILL0,
        TIMES_S,
        noise_m=0.0005,
        occlusion_fraction=0.15,
        outlier_fraction=0.03,
        seed=7,
    )
    out = Path(__file__).with_name("drill_insert_tracks.json")
    save_tracks(
        tracks,
        out,
        description=(
            "drill: 0.10 m down along world -z with +15 deg yaw about the bit, min-jerk, 2.4 s; "
            "0.5 mm noise, 15% occluded, 3% outliers (examples/tracks/make_tracks.py)"
        ),
    )
    print(f"wrote {out} ({tracks.n_frames} frames x {tracks.n_points} points)")


if __name__ == "__main__":
    main()
