"""wbik: whole-body inverse kinematics on Pinocchio, solved as a QP each control tick."""

from .collision import CollisionScene, Obstacle
from .configuration import Configuration
from .constraints import CollisionAvoidance, ConfigurationLimit, VelocityLimit
from .errors import ConfigError, UnknownNameError, WbikError
from .ik import IKResult, IKSolver, solve_ik
from .qp import QP
from .robot import Robot, load_robot
from .solvers import ClassicalSolver, HierarchicalSolver, WeightedSolver
from .stack import Stack
from .tasks import (
                    AlignmentTask,
                    CollisionTask,
                    ComTask,
                    DampingTask,
                    DistanceTask,
                    FrameTask,
                    JointCouplingTask,
                    JointLimitTask,
                    LookAtTask,
                    OrientationTask,
                    PositionTask,
                    PostureTask,
                    RelativeAlignmentTask,
                    RelativeFrameTask,
                    RelativePositionTask,
                    RelativeVectorTask,
                    Task,
                    VectorTask,
)

__version__ = "0.1.0"

__all__ = [
                    "QP",
                    "AlignmentTask",
                    "ClassicalSolver",
                    "CollisionAvoidance",
                    "CollisionScene",
                    "CollisionTask",
                    "ComTask",
                    "ConfigError",
                    "Configuration",
                    "ConfigurationLimit",
                    "DampingTask",
                    "DistanceTask",
                    "FrameTask",
                    "HierarchicalSolver",
                    "IKResult",
                    "IKSolver",
                    "JointCouplingTask",
                    "JointLimitTask",
                    "LookAtTask",
                    "Obstacle",
                    "OrientationTask",
                    "PositionTask",
                    "PostureTask",
                    "RelativeAlignmentTask",
                    "RelativeFrameTask",
                    "RelativePositionTask",
                    "RelativeVectorTask",
                    "Robot",
                    "Stack",
                    "Task",
                    "UnknownNameError",
                    "VectorTask",
                    "VelocityLimit",
                    "WbikError",
                    "WeightedSolver",
                    "load_robot",
                    "solve_ik",
]
