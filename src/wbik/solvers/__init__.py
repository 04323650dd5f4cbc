"""Solvers turn a Stack at a Configuration into a step dq."""

from .backends import make_backend
from .classical import (ClassicalSolver, damped_pinv, nullspace_projector, prioritized,
                        weighted_pinv)
from .hierarchical import HierarchicalSolver
from .report import LevelReport, StepReport
from .weighted import DEFAULT_BACKEND, WeightedSolver

SOLVERS = {"weighted": WeightedSolver, "hierarchical": HierarchicalSolver,
           "classical": ClassicalSolver}

__all__ = ["WeightedSolver", "HierarchicalSolver", "ClassicalSolver", "StepReport",
           "LevelReport", "make_backend", "damped_pinv", "weighted_pinv",
           "nullspace_projector", "prioritized", "DEFAULT_BACKEND", "SOLVERS"]
