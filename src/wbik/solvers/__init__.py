"""Solvers turn a Stack at a Configuration into a step dq."""

from .backends import make_backend
from .classical import (
                        ClassicalSolver,
                        damped_pinv,
                        nullspace_projector,
                        prioritized,
                        weighted_pinv,
)
from .hierarchical import HierarchicalSolver
from .report import LevelReport, StepReport
from .weighted import DEFAULT_BACKEND, WeightedSolver

SOLVERS = {"weighted": WeightedSolver, "hierarchical": HierarchicalSolver,
           "classical": ClassicalSolver}

__all__ = [
                        "DEFAULT_BACKEND",
                        "SOLVERS",
                        "ClassicalSolver",
                        "HierarchicalSolver",
                        "LevelReport",
                        "StepReport",
                        "WeightedSolver",
                        "damped_pinv",
                        "make_backend",
                        "nullspace_projector",
                        "prioritized",
                        "weighted_pinv",
]
