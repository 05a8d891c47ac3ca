"""Tactile sensing: a simulated GelSight Mini and the NormalFlow in-hand pose tracker."""

from costream_runtime.tactile.gelsight_sim import (
    GELSIGHT_MINI,
    BoxShape,
    CylinderShape,
    GelSightSpec,
    HelicalFlutes,
    Knurl,
    TactileFrame,
    contact_motion,
    object_motion_from_contact,
    render,
)
from costream_runtime.tactile.normalflow import NormalFlowTracker, TrackResult

__all__ = [
    "GELSIGHT_MINI",
    "BoxShape",
    "CylinderShape",
    "GelSightSpec",
    "HelicalFlutes",
    "Knurl",
    "NormalFlowTracker",
    "TactileFrame",
    "TrackResult",
    "contact_motion",
    "object_motion_from_contact",
    "render",
]
