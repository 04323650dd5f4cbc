"""The task catalogue. Each task: residual e(q), Jacobian J = de/dq, weight, gain, priority."""

from .base import Task
from .com import ComTask
from .damping import DampingTask
from .frame import FrameTask
from .orientation import OrientationTask
from .position import PositionTask
from .posture import PostureTask

__all__ = ["Task", "FrameTask", "PositionTask", "OrientationTask", "ComTask", "PostureTask",
           "DampingTask"]
