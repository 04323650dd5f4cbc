"""Read a task-stack YAML file (safe loader only) and validate it, with errors that name the
file, the line and the key path, e.g. ``tasks[2].target.position: expected 3 numbers``.

The file is read as bytes and decoded as UTF-8 (a BOM allowed); the YAML loader is the safe
one, and on top of it refuses what would let a small file cost a lot or mean two things:
a key given twice in one mapping (the last would silently win), nesting deeper than
``MAX_DEPTH``, aliases that expand to more than ``MAX_NODES`` values (a "billion laughs"
file), an alias inside the node it names, files over ``MAX_BYTES`` and over ``MAX_NODES``
values. Floats are read as
YAML 1.2 writes them too (``1e-3`` is a number, not the string PyYAML's YAML 1.1 makes it).
"""

from __future__ import annotations

import re
from pathlib import Path

import yaml
from pydantic import ValidationError

from ..errors import ConfigError, clip, shorten
from .schema import MOTION_TYPES, OWN_ERRORS, TASK_TYPES, StackConfig, clock_problem

MAX_BYTES = 1 << 20  # 1 MiB: a hundred times the largest example stack
MAX_DEPTH = 64  # nested mappings and lists (an example stack nests 7 deep)
# values (mappings, lists, scalars, keys) in the file, and once aliases are expanded (the
# largest example stack has 132; PyYAML composes some 30,000 a second)
MAX_NODES = 10_000
MAX_EXPANDED = 100_000


class _Refused(Exception):
    """A file the loader will not take: the line (1-based), the key path, the reason."""

    def __init__(self, line: int | None, path: tuple, message: str):
        super().__init__(message)
        self.line, self.path, self.message = line, path, message


class _Loader(yaml.SafeLoader):
    """SafeLoader that refuses duplicate keys and deep nesting while composing, and keeps the
    key path of the node being composed for its messages."""

    def __init__(self, text: str):
        super().__init__(text)
        self._path: list = []  # key or index of each node being composed (None: a key)
        self._nodes = 0

    def compose_node(self, parent, index):
        key = index.value if isinstance(index, yaml.ScalarNode) else index
        self._path.append(key)
        try:
            self._nodes += 1
            if len(self._path) > MAX_DEPTH + 1 or self._nodes > MAX_NODES:
                # (+1: the document's root)
                mark = self.peek_event().start_mark
                raise _Refused(mark.line + 1, self.key_path()[:8],
                               f"nested deeper than {MAX_DEPTH} levels" if self._nodes <=
                               MAX_NODES else f"the file holds more than {MAX_NODES} values "
                               "(keys, numbers, lists, ...): not a task stack")
            return super().compose_node(parent, index)
        finally:
            self._path.pop()

    def key_path(self) -> tuple:
        return tuple(k for k in self._path if k is not None)

    def compose_mapping_node(self, anchor):
        node = super().compose_mapping_node(anchor)
        first = {}
        for key, _ in node.value:
            if not isinstance(key, yaml.ScalarNode) or key.tag == "tag:yaml.org,2002:merge":
                continue
            seen = first.setdefault((key.tag, key.value), key)
            if seen is not key:
                raise _Refused(key.start_mark.line + 1, self.key_path() + (key.value,),
                               f"duplicate key {shorten(key.value)} (first at line "
                               f"{seen.start_mark.line + 1}): a key may appear once in a "
                               "mapping, else the last would silently win")
        return node


# YAML 1.2 floats PyYAML's YAML 1.1 resolver reads as strings: 1e-3, 2E+5, 1.0e3
_Loader.add_implicit_resolver(
    "tag:yaml.org,2002:float",
    re.compile(r"^[-+]?[0-9][0-9_]*(?:\.[0-9_]*)?[eE][-+]?[0-9]+$"), list("-+0123456789"))


def _measure(root: yaml.Node) -> None:
    """Refuse a node graph that aliases expand beyond MAX_EXPANDED values or MAX_DEPTH levels,
    or where an alias is inside the node it names. Iterative, each node visited once."""
    done: dict[int, tuple[int, int]] = {}  # id -> (expanded values, expanded depth)
    active: set[int] = set()
    stack = [(root, False)]
    while stack:
        node, finished = stack.pop()
        kids = _children(node)
        if finished:
            active.discard(id(node))
            size = 1 + sum(done[id(k)][0] for k in kids)
            depth = 1 + max((done[id(k)][1] for k in kids), default=0)
            if size > MAX_EXPANDED:
                raise _Refused(node.start_mark.line + 1, (), "aliases expand the file to more "
                               f"than {MAX_EXPANDED} values (each *alias copies its &anchor)")
            if depth > MAX_DEPTH + 1:
                raise _Refused(node.start_mark.line + 1, (), "aliases nest the file deeper "
                               f"than {MAX_DEPTH} levels")
            done[id(node)] = (size, depth)
            continue
        if id(node) in done:
            continue
        active.add(id(node))
        stack.append((node, True))
        for k in kids:
            if id(k) in active:
                raise _Refused(k.start_mark.line + 1, (), "an alias refers to a node that "
                               "contains it (a recursive structure)")
            if id(k) not in done:
                stack.append((k, False))


def _children(node: yaml.Node) -> list:
    if isinstance(node, yaml.SequenceNode):
        return node.value
    if isinstance(node, yaml.MappingNode):
        return [n for pair in node.value for n in pair]
    return []


def _decode(path: str, data: bytes) -> str:
    """UTF-8 text of a file's bytes, or a ConfigError that says what the file is instead."""
    for bom, name in ((b"\xff\xfe\x00\x00", "UTF-32"), (b"\x00\x00\xfe\xff", "UTF-32"),
                      (b"\xff\xfe", "UTF-16"), (b"\xfe\xff", "UTF-16")):
        if data.startswith(bom):
            raise ConfigError(f"{path}: the file is {name} text; wbik reads UTF-8: save it "
                              "as UTF-8")
    if b"\x00" in data:
        line = data.count(b"\n", 0, data.index(b"\x00")) + 1
        raise ConfigError(f"{path}:{line}: the file holds NUL bytes: "
                          "it is not a text file (or it is UTF-16 without a BOM); wbik reads "
                          "UTF-8 YAML")
    try:
        return data.decode("utf-8-sig")
    except UnicodeDecodeError as exc:
        line = data.count(b"\n", 0, exc.start) + 1
        raise ConfigError(f"{path}:{line}: the file is not UTF-8 text (byte "
                          f"0x{data[exc.start]:02x}, say Latin-1): save it as UTF-8"
                          ) from None


class Source:
    """The YAML text of one file, with the position of every key for error messages."""

    def __init__(self, path: str | Path, text: str | None = None):
        self.path = str(path)
        if text is None:
            try:
                with open(path, "rb") as f:
                    data = f.read(MAX_BYTES + 1)
            except OSError as exc:
                raise ConfigError(f"{path}: cannot read: {exc.strerror}") from None
            if len(data) > MAX_BYTES:
                raise ConfigError(f"{path}: the file is larger than {MAX_BYTES >> 20} MiB: "
                                  "not a task stack")
            text = _decode(self.path, data)
        elif len(text) > MAX_BYTES:
            raise ConfigError(f"{path}: the text is longer than {MAX_BYTES >> 20} MiB: not a "
                              "task stack")
        self.text = text
        loader = None
        try:
            loader = _Loader(text)  # (the reader checks every character here)
            self.node = loader.get_single_node()
            if self.node is not None:
                _measure(self.node)
            self.data = None if self.node is None else loader.construct_document(self.node)
        except _Refused as exc:
            where = f"{self.path}:{exc.line}" if exc.line else self.path
            raise ConfigError(f"{where}: {format_path(exc.path)}: {exc.message}" if exc.path
                              else f"{where}: {exc.message}") from None
        except yaml.reader.ReaderError as exc:  # a control character: no mark, a position
            line = text.count("\n", 0, exc.position) + 1
            char = chr(exc.character) if isinstance(exc.character, int) else exc.character
            raise ConfigError(f"{self.path}:{line}: YAML syntax error: character "
                              f"{char!r} is not allowed in YAML") from None
        except yaml.YAMLError as exc:
            mark = getattr(exc, "problem_mark", None)
            where = f":{mark.line + 1}" if mark is not None else ""
            problem = getattr(exc, "problem", None) or str(exc)
            context = getattr(exc, "context", None)
            if context:
                problem = f"{context}, {problem}"
            raise ConfigError(f"{self.path}{where}: YAML syntax error: {clip(problem)}"
                              ) from None
        except (ValueError, OverflowError) as exc:  # a scalar Python cannot convert
            raise ConfigError(f"{self.path}: a value cannot be read: {clip(exc)}") from None
        finally:
            if loader is not None:
                loader.dispose()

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
        key = key if isinstance(key, int) else clip(key, 60)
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
            or key in ("str", "RobotSpec", "float", "int", "bool", "list[float]",
                       "list[constrained-float]", "constrained-float")
            or key.startswith(("function-", "list["))
        ):
            continue
        out.append(key)
    return tuple(out)


def _message(err: dict) -> str:
    kind, msg, value = err["type"], err["msg"], err.get("input")
    if kind in OWN_ERRORS:  # the schema's own messages say everything
        return msg
    if kind == "extra_forbidden":
        return "unknown key"
    if kind in ("union_tag_invalid", "union_tag_not_found"):
        motion = "motion" in err["loc"][-1:] or str(err["ctx"].get("expected_tags", "")
                                                      ).startswith("'interpolate'")
        what, types = ("motion", MOTION_TYPES) if motion else ("task", TASK_TYPES)
        if kind == "union_tag_not_found":
            return f"missing key 'type'; valid {what} types: " + ", ".join(types)
        return (f"unknown {what} type {shorten(err['ctx']['tag'])}; valid types: "
                + ", ".join(types))
    if kind in ("too_short", "too_long") and isinstance(value, list):
        ctx = err["ctx"]
        n = ctx.get("min_length") if kind == "too_short" else ctx.get("max_length")
        if value and all(isinstance(v, (int, float)) for v in value):  # a fixed-size vector
            return f"expected {n} numbers, got {len(value)}"
        bound = "at least" if kind == "too_short" else "at most"
        return f"expected {bound} {n} item{'s' * (n != 1)}, got {len(value)}"
    if kind == "finite_number":
        return f"expected a finite number, got {shorten(value)}"
    return f"{msg[0].lower()}{clip(msg[1:])}" + (f" (got {shorten(value)})"
                                                 if kind != "missing" else "")


def read_config(path: str | Path, text: str | None = None) -> tuple[StackConfig, Source]:
    """Parse and validate; raise ConfigError naming file, line and key of the first problems."""
    src = Source(path, text)
    if not isinstance(src.data, dict):
        raise src.error((), "expected a mapping of keys (robot, tasks, dt, ...) at the top")
    try:
        cfg = StackConfig.model_validate(src.data)
    except ValidationError as exc:
        seen, lines = set(), []
        for err in exc.errors():
            loc = _clean_loc(tuple(err["loc"]))
            text = str(src.error(loc, _message(err)))
            if loc not in seen:  # one message per key: unions report each branch
                seen.add(loc)
                lines.append(text)
        raise ConfigError("\n".join(lines[:5]) + ("\n..." if len(lines) > 5 else "")) from None
    problem = clock_problem(cfg.duration, cfg.dt)
    if problem:
        raise src.error(("duration",) if "duration" in src.data else ("dt",), problem)
    return cfg, src
