"""wbik: whole-body inverse kinematics on Pinocchio, solved as a QP each control tick."""

from .analytic import AnalyticIK, analytic_ik
from .configuration import Configuration
from .collision import CollisionScene, Obstacle
from .constraints import (CollisionAvoidance, ConfigurationLimit, Contact, Phase, SupportPolygon,
                          VelocityLimit)
from .errors import ConfigError, UnknownNameError, WbikError
from .ik import IKResult, IKSolver, solve_ik
from .robot import Robot, load_robot
from .solvers import ClassicalSolver, HierarchicalSolver, WeightedSolver
from .qp import QP
from .reach import BatchResult, batch_ik, reach_map
from .stack import Stack
from .tasks import (AlignmentTask, ComTask, DampingTask, DistanceTask, FrameTask,
                    JointCouplingTask, JointLimitTask, LookAtTask, OrientationTask,
                    PositionTask, PostureTask, RelativeAlignmentTask, RelativeFrameTask,
                    RelativePositionTask, RelativeVectorTask, Task, VectorTask, CollisionTask)

__version__ = "0.1.0"

__all__ = [
    "Robot", "load_robot", "Configuration", "Stack", "QP",
    "WeightedSolver", "HierarchicalSolver", "ClassicalSolver",
    "solve_ik", "IKSolver", "IKResult", "analytic_ik", "AnalyticIK",
    "batch_ik", "BatchResult", "reach_map",
    "Task", "FrameTask", "PositionTask", "OrientationTask", "VectorTask",
    "RelativePositionTask", "RelativeVectorTask", "RelativeFrameTask", "AlignmentTask",
    "RelativeAlignmentTask", "ComTask", "PostureTask", "DampingTask", "JointLimitTask",
    "JointCouplingTask", "DistanceTask", "LookAtTask", "CollisionTask",
    "ConfigurationLimit", "VelocityLimit", "CollisionAvoidance", "CollisionScene", "Obstacle",
    "Contact", "Phase", "SupportPolygon",
    "WbikError", "UnknownNameError", "ConfigError",
]
