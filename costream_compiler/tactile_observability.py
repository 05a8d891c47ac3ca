"""Can a tactile residual run on a held part? A check from its declared geometry and surface.

The tactile residual tracks in-hand slip on the GelSight's normal map, so the contact must
show something that moves with the part: declared surface relief, or an edge or corner of
the part inside the gel window. A smooth flat face that covers the whole window shows
none of it — in-plane slip and the turn about the pad normal leave the image unchanged.

The gel window is the GelSight Mini's image, 320 x 240 pixels at 0.0634 mm per pixel
(20.3 x 15.2 mm), centred on the pad, which is centred on the TCP; on the Franka Hand the
pads close along the TCP's y axis and the window's long side runs along the TCP's x, its
short side along the TCP's z (``runtime/assets/franka_panda.xml``, site
``gelsight_pad``). The face under the pad is the one whose normal is closest to the
TCP's y; it is reported when its edges lie outside the window along both of its axes.
A cloth always is (it deforms; the residual models a rigid part's slip). Cylinders (the
contact line's direction and ends move), spheres, meshes and textured parts are never
reported: the runtime estimator makes the final call from the image
itself and says why when it cannot track.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from costream_plan.se3 import SE3

__all__ = ["GEL_WINDOW_M", "untrackable_reason"]

#: The GelSight Mini's window: 320 x 240 pixels at 0.0634 mm per pixel.
GEL_WINDOW_M: tuple[float, float] = (320 * 0.0634e-3, 240 * 0.0634e-3)


def untrackable_reason(
    geometry: dict[str, Any], surface: dict[str, Any] | None, T_obj_tcp: SE3
) -> str:
    """Why a tactile residual cannot track this part held this way ("" if it may).

    Args:
        geometry: the object's ``geometry`` entry (Scene Summary or plan form).
        surface: its ``surface`` entry (None or absent: smooth).
        T_obj_tcp: the grasp, the TCP pose in the object frame.
    """
    if geometry.get("type") == "cloth":
        return (
            "a cloth deforms in the hand: the tactile residual tracks a rigid part's slip "
            "and has no model of a pinched, folding sheet"
        )
    if surface and surface.get("relief", "smooth") != "smooth":
        return ""
    if geometry.get("type") != "box":
        return ""
    size = np.asarray(geometry["size"], dtype=float)
    R, p = T_obj_tcp.rotation, T_obj_tcp.translation
    k = int(np.argmax(np.abs(R[:, 1])))  # the face normal: the pads close along TCP y
    half_window = {0: 0.5 * GEL_WINDOW_M[0], 2: 0.5 * GEL_WINDOW_M[1]}  # along TCP x, z
    for i in (i for i in range(3) if i != k):
        # The window's half-extent along the face axis i (its projection on TCP x and z).
        reach_m = sum(abs(R[i, a]) * h for a, h in half_window.items())
        if 0.5 * size[i] - abs(p[i]) < reach_m:
            return ""  # an edge (normal to axis i) may be in view
    face_mm = " x ".join(f"{size[i] * 1e3:.0f}" for i in range(3) if i != k)
    win_mm = " x ".join(f"{w * 1e3:.1f}" for w in GEL_WINDOW_M)
    return (
        f"the pad presses a smooth flat {face_mm} mm face that covers the whole "
        f"{win_mm} mm gel window (no edge in view): nothing to track in-plane slip on; "
        "declare the face's `surface` relief (knurl, grain) or grasp it nearer an edge"
    )
