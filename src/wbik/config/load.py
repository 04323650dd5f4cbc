"""Read a task-stack YAML file (safe loader only) and validate it, with errors that name the
file, the line and the key path, e.g. ``tasks[2].target.position: expected 3 numbers``."""

from __future__ import annotations

from pathlib import Path

import yaml
from pydantic import ValidationError

from ..errors import ConfigError
from .schema import MOTION_TYPES, TASK_TYPES, StackConfig


class Source:
    """The YAML text of one file, with the position of every key for error messages."""

    def __init__(self, path: str | Path, text: str | None = None):
        self.path = str(path)
        try:
            self.text = Path(path).read_text() if text is None else text
        except OSError as exc:
            raise ConfigError(f"{path}: cannot read: {exc.strerror}") from None
        try:
            self.node = yaml.compose(self.text, Loader=yaml.SafeLoader)
            self.data = yaml.safe_load(self.text)
        except yaml.YAMLError as exc:
            mark = getattr(exc, "problem_mark", None)
            where = f":{mark.line + 1}" if mark is not None else ""
            problem = getattr(exc, "problem", None) or str(exc)
            raise ConfigError(f"{self.path}{where}: YAML syntax error: {problem}") from None

    def line(self, path: tuple) -> int | None:
        """1-based line of the deepest node of path that exists in the file."""
        node, line = self.node, None
        for key in path:
            if node is None:
                break
            line = node.start_mark.line + 1
            if isinstance(node, yaml.MappingNode):
                node = next((v for k, v in node.value if k.value == key), None)
            elif isinstance(node, yaml.SequenceNode) and isinstance(key, int):
                node = node.value[key] if key < len(node.value) else None
            else:
                node = None
        if node is not None:
            line = node.start_mark.line + 1
        return line

    def error(self, path: tuple, message: str) -> ConfigError:
        line = self.line(path)
        where = f"{self.path}:{line}" if line else self.path
        return ConfigError(f"{where}: {format_path(path)}: {message}" if path
                           else f"{where}: {message}")


def format_path(path: tuple) -> str:
    out = ""
    for key in path:
        out += f"[{key}]" if isinstance(key, int) else (f".{key}" if out else str(key))
    return out


def _clean_loc(loc: tuple) -> tuple:
    """Drop pydantic's union-branch tags (task type names, 'str', 'RobotSpec', ...)."""
    out = []
    for i, key in enumerate(loc):
        if isinstance(key, str) and (
            (i >= 2 and loc[i - 2] == "tasks" and isinstance(loc[i - 1], int)
             and key in TASK_TYPES)
            or (i and loc[i - 1] == "motion" and key in MOTION_TYPES)
            or key in ("str", "RobotSpec", "float", "list[float]", "list[constrained-float]",
                       "constrained-float")
            or key.startswith(("function-", "list["))
        ):
            continue
        out.append(key)
    return tuple(out)


def _message(err: dict) -> str:
    kind, msg, value = err["type"], err["msg"], err.get("input")
    if kind == "extra_forbidden":
        return "unknown key"
    if kind in ("union_tag_invalid", "union_tag_not_found"):
        motion = "motion" in err["loc"][-1:] or str(err["ctx"].get("expected_tags", "")
                                                      ).startswith("'interpolate'")
        what, types = ("motion", MOTION_TYPES) if motion else ("task", TASK_TYPES)
        if kind == "union_tag_not_found":
            return f"missing key 'type'; valid {what} types: " + ", ".join(types)
        return f"unknown {what} type {err['ctx']['tag']!r}; valid types: " + ", ".join(types)
    if kind in ("too_short", "too_long") and isinstance(value, list):
        ctx = err["ctx"]
        n = ctx.get("min_length") if kind == "too_short" else ctx.get("max_length")
        if value and all(isinstance(v, (int, float)) for v in value):  # a fixed-size vector
            return f"expected {n} numbers, got {len(value)}"
        bound = "at least" if kind == "too_short" else "at most"
        return f"expected {bound} {n} item{'s' * (n != 1)}, got {len(value)}"
    if kind == "finite_number":
        return f"expected a finite number, got {value!r}"
    return f"{msg[0].lower()}{msg[1:]}" + (f" (got {value!r})" if kind != "missing" else "")


def read_config(path: str | Path, text: str | None = None) -> tuple[StackConfig, Source]:
    """Parse and validate; raise ConfigError naming file, line and key of the first problems."""
    src = Source(path, text)
    if not isinstance(src.data, dict):
        raise src.error((), "expected a mapping of keys (robot, tasks, dt, ...) at the top")
    try:
        return StackConfig.model_validate(src.data), src
    except ValidationError as exc:
        seen, lines = set(), []
        for err in exc.errors():
            loc = _clean_loc(tuple(err["loc"]))
            text = str(src.error(loc, _message(err)))
            if loc not in seen:  # one message per key: unions report each branch
                seen.add(loc)
                lines.append(text)
        raise ConfigError("\n".join(lines[:5]) + ("\n..." if len(lines) > 5 else "")) from None
