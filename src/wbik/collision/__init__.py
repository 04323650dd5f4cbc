"""Collision geometry: obstacles, self-collision pairs, distances per configuration, and
SRDF generation."""

from .obstacles import Obstacle
from .pairs import (DefaultCollisionWarning, PairSet, collision_geometry, select_pairs,
                    srdf_disabled_pairs)
from .scene import CollisionScene, Distances
from .srdf import SrdfReport, generate_srdf

__all__ = [
    "Obstacle", "CollisionScene", "Distances",
    "DefaultCollisionWarning", "PairSet", "collision_geometry", "select_pairs",
    "srdf_disabled_pairs",
    "SrdfReport", "generate_srdf",
]
