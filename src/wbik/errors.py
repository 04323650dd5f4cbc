"""Errors a user can cause and fix: the CLI prints them as one paragraph and exits with 2."""

from __future__ import annotations

import difflib
from collections.abc import Iterable


class WbikError(Exception):
    """Base class of every error that comes from the user's input, not from a bug."""


class UnknownNameError(WbikError, KeyError):
    """A robot, frame, joint, posture or option name that does not exist."""

    def __init__(self, kind: str, name: str, choices: Iterable[str], context: str = ""):
        self.kind, self.name = kind, name
        self.choices = sorted(set(choices))
        near = difflib.get_close_matches(str(name), self.choices, n=5, cutoff=0.5)
        if near:
            hint = "did you mean " + ", ".join(repr(n) for n in near) + "?"
        elif len(self.choices) <= 12:
            hint = "valid choices: " + ", ".join(self.choices)
        else:
            hint = f"{len(self.choices)} choices, e.g. " + ", ".join(self.choices[:8]) + ", ..."
        super().__init__(f"unknown {kind} {name!r}{context}: {hint}")

    def __str__(self) -> str:  # KeyError would quote the message
        return self.args[0]


class ConfigError(WbikError):
    """A task-stack file that does not validate; the message names the file, line and key."""
