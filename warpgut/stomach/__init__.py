"""The stomach: antral geometry rigged with rings, and the ACW / TAC / sphincter motility (paper §2.2)."""

from warpgut.stomach.geometry import (
    RING_COUNT,
    AntrumGeometry,
    Centreline,
    NodeRig,
    RadiusProfile,
    Ring,
    from_mesh,
    gaussian_ring_weight,
    make_antrum,
    rig_points,
)
from warpgut.stomach.motility import AntralMotility, MotilityTable, front_age, front_distance, timing_summary
from warpgut.stomach.wall import add_antrum_wall

__all__ = [
    "RING_COUNT",
    "AntralMotility",
    "AntrumGeometry",
    "Centreline",
    "MotilityTable",
    "NodeRig",
    "RadiusProfile",
    "Ring",
    "add_antrum_wall",
    "from_mesh",
    "front_age",
    "front_distance",
    "gaussian_ring_weight",
    "make_antrum",
    "rig_points",
    "timing_summary",
]
