"""Solvers turn a Stack at a Configuration into a step dq."""

from .backends import make_backend
from .weighted import DEFAULT_BACKEND, StepReport, WeightedSolver

__all__ = ["WeightedSolver", "StepReport", "make_backend", "DEFAULT_BACKEND"]
