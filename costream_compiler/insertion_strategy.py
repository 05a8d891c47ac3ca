"""How an insertion meets its cavity: straight in, or a search on the face, chosen from the
cavity's geometry and the anchor's uncertainty (never from a task's or a part's name).

A part goes straight in when the cavity captures it wherever the anchor may be wrong: the
cavity's *capture range* — its chamfer plus the play the part leaves in it,

    capture = chamfer + min(play_x, play_y),   play = span / 2 − the part's half extent,

exceeds the *lateral uncertainty* of the part's tip over the mouth,

    u = √((3 σ_cavity)² + a_hand²) + a_track,

with ``σ_cavity`` the cavity object's stated pose sigma (its geometry source), ``a_hand``
the larger of the calibration's allowance for the part's in-hand offset left after the
grasp's tactile estimate and the part's own pose sigma (where the tactile registration does
not converge the part sits in the hand where perception put it), and ``a_track`` the
calibration's allowance for the arm's lateral tracking error at the mouth
(both measured, see the platform file). Where ``u > capture`` (a sharp-edged square socket
with 0.2 mm of play under a 0.2 mm-sigma fixture; a sharp 6.3 mm bore for a 6 mm pin),
the part lands on the face beside the mouth and stalls, so the insertion searches: the
``contact_spiral`` of :func:`costream_compiler.motion.templates.insertion` — onto the face
under a light force target, an Archimedean spiral on the face out to ``u`` whose pitch is
below twice the capture range (so it passes within the capture range of every point of the
disc), then in on the axis. The search is what people do on real arms without a lead-in
(Chhatpar & Branicky, IROS 2001).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np

#: the spiral's pitch as a share of twice the capture range (the rest covers the lag of a
#: part sliding on the face under friction)
PITCH_SHARE = 0.75


@dataclass(frozen=True)
class InsertionGeometry:
    """What decides an insertion's strategy (metres)."""

    capture_m: float
    uncertainty_m: float
    play_m: float
    chamfer_m: float

    @property
    def needs_search(self) -> bool:
        return self.uncertainty_m > self.capture_m

    def spiral(self, cal: Any) -> tuple[float, float]:
        """(radius, pitch) of the contact spiral."""
        s = cal.search
        radius = min(self.uncertainty_m, float(s["contact_spiral_max_radius_m"]))
        pitch = max(PITCH_SHARE * 2.0 * self.capture_m, float(s["contact_spiral_min_pitch_m"]))
        return radius, min(pitch, radius)


def insertion_geometry(
    part: Any, T_part_tool: Any, host: Any, aff: Any, cal: Any
) -> InsertionGeometry | None:
    """The capture range and lateral uncertainty of a part (scene object) whose tool frame
    ``T_part_tool`` goes into cavity affordance ``aff`` of ``host``; None where the cavity
    or the part's cross-section is not stated (a mesh part, a target with no cavity)."""
    from costream_compiler.feasibility import _peg_cross_section

    if aff is None or aff.type not in ("bore", "slot", "socket"):
        return None
    sec = _peg_cross_section(part, T_part_tool)
    if sec is None:
        return None
    hx, hy, radius = sec
    if getattr(aff, "diameter", None) is not None:
        play = float(aff.diameter) / 2.0 - radius
    elif getattr(aff, "width", None) is not None and getattr(aff, "length", None) is not None:
        w, ln = float(aff.width), float(aff.length)
        # the part may go in either way round (the approach's free turn): the better fit
        play = max(min(w / 2 - hx, ln / 2 - hy), min(w / 2 - hy, ln / 2 - hx))
    else:
        return None
    play = max(0.0, play)
    chamfer = float(getattr(aff, "chamfer", None) or 0.0)
    sigma = float(host.geometry_source.pose_sigma_m or 0.0)
    s = cal.search
    # in the hand: what the grasp's tactile estimate leaves, or — where that registration
    # does not converge (seen on a smooth square peg) — where perception put the part:
    # one sigma of its own pose
    hand = max(float(s["in_hand_allowance_m"]), float(part.geometry_source.pose_sigma_m or 0.0))
    u = float(np.hypot(3.0 * sigma, hand)) + float(s["tracking_allowance_m"])
    return InsertionGeometry(chamfer + play, u, play, chamfer)


def geometry_of_refs(tool: str, target: str, scene: Any, cal: Any) -> InsertionGeometry | None:
    """:func:`insertion_geometry` for ``<part>.<tool frame>`` into ``<host>.<cavity>`` of a
    scene (the tool frame's pose in the part as the scene states it)."""
    objects = {o.id: o for o in scene.objects}
    part_id, _, tool_id = tool.partition(".")
    host_id, _, aff_id = target.partition(".")
    part, host = objects.get(part_id), objects.get(host_id)
    if part is None or host is None:
        return None
    tool_aff = next((a for a in part.affordances if a.id == tool_id), None)
    aff = next((a for a in host.affordances if a.id == aff_id), None)
    if tool_aff is None or aff is None:
        return None
    return insertion_geometry(part, tool_aff.pose.to_se3(), host, aff, cal)


def choose_search(tool: str, target: str, scene: Any, platform: str) -> str:
    """The search an insertion of ``tool`` into ``target`` needs: ``contact_spiral`` where the
    cavity's capture range is smaller than the lateral uncertainty, else ``none``."""
    from costream_compiler.profiles import load_calibration

    g = geometry_of_refs(tool, target, scene, load_calibration(platform))
    return "contact_spiral" if g is not None and g.needs_search else "none"
