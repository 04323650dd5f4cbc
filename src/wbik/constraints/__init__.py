"""Hard limits on the step dq, shared by every priority level."""

from .limits import ConfigurationLimit, VelocityLimit

__all__ = ["ConfigurationLimit", "VelocityLimit"]
