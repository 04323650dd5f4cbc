"""Collision geometry: self-collision pairs."""

from .pairs import (DefaultCollisionWarning, PairSet, collision_geometry, select_pairs,
                    srdf_disabled_pairs)

__all__ = [
    "DefaultCollisionWarning", "PairSet", "collision_geometry", "select_pairs",
    "srdf_disabled_pairs",
]
