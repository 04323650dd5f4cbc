"""Hard limits on the step dq, shared by every priority level: boxes (joint positions and
velocities) and rows (collision avoidance, contacts, the support polygon)."""

from .collision import CollisionAvoidance
from .contact import Contact, Phase
from .limits import ConfigurationLimit, VelocityLimit
from .support import SupportPolygon

__all__ = ["CollisionAvoidance", "ConfigurationLimit", "Contact", "Phase", "SupportPolygon",
           "VelocityLimit"]
