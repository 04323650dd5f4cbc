"""Hard limits on the step dq, shared by every priority level: boxes (joint positions and
velocities) and rows (collision avoidance)."""

from .collision import CollisionAvoidance
from .limits import ConfigurationLimit, VelocityLimit

__all__ = ["CollisionAvoidance", "ConfigurationLimit", "VelocityLimit"]
