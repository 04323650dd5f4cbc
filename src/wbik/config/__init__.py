"""YAML task stacks: schema, validated loading with located errors, and the builder."""

from .build import Setup, build_setup, load_setup
from .load import read_config

__all__ = ["Setup", "build_setup", "load_setup", "read_config"]
