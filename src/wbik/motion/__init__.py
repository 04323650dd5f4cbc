"""Motion generation: profiles, straight paths in the right space, waypoints, cyclic curves,
online jerk-limited targets, and time parametrisation of joint trajectories."""

from .binding import OnlineMotion, TaskMotion, feedforward
from .paths import Curve, Segment, Waypoints
from .profiles import PROFILES, profile
from .spaces import JointSpace, PoseSpace, VectorSpace

__all__ = ["PROFILES", "profile", "Segment", "Waypoints", "Curve", "VectorSpace", "PoseSpace",
           "JointSpace", "TaskMotion", "OnlineMotion", "feedforward"]
