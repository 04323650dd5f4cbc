"""The task catalogue. Each task: residual e(q), Jacobian J = de/dq, weight, gain, priority."""

from .alignment import AlignmentTask, RelativeAlignmentTask
from .base import Task
from .collision import CollisionTask
from .com import ComTask
from .damping import DampingTask
from .distance import DistanceTask
from .frame import FrameTask
from .joint_coupling import JointCouplingTask
from .joint_limits import JointLimitTask
from .look_at import LookAtTask
from .orientation import OrientationTask
from .position import PositionTask
from .posture import PostureTask
from .relative_frame import RelativeFrameTask
from .relative_position import RelativePositionTask
from .relative_vector import RelativeVectorTask
from .vector import VectorTask

__all__ = ["Task", "FrameTask", "PositionTask", "OrientationTask", "VectorTask",
           "RelativePositionTask", "RelativeVectorTask", "RelativeFrameTask", "AlignmentTask",
           "RelativeAlignmentTask", "ComTask", "PostureTask", "DampingTask", "JointLimitTask",
           "JointCouplingTask", "DistanceTask", "LookAtTask", "CollisionTask"]
