"""``wbik reach``: options from the command line and/or a YAML file, the run, its outputs."""

from __future__ import annotations

import json
import sys
from pathlib import Path

from ..errors import ConfigError, WbikError
from ..files import check_writable, write_text

# YAML key -> (type check, what it must be)
KEYS = {
    "robot": (lambda v: isinstance(v, str) and v, "a robot name or URDF path"),
    "locked_joints": (lambda v: isinstance(v, list) and all(isinstance(x, str) for x in v),
                      "a list of joint names or globs"),
    "frame": (lambda v: isinstance(v, str) and v, "a frame name or registry role"),
    "grid": (lambda v: isinstance(v, (list, dict)), "[X0:X1:DX, Y0:Y1:DY, Z0:Z1:DZ] or "
             "{x: [x0, x1, dx], y: ..., z: ...}"),
    "orientations": (lambda v: _whole(v, 0), "a whole number >= 0"),
    "poses": (lambda v: isinstance(v, str) and v, "a file path"),
    "out": (lambda v: isinstance(v, str) and v, "a .npz or .parquet path"),
    "summary": (lambda v: isinstance(v, str) and v, "a .json path"),
    "plot": (lambda v: isinstance(v, str) and v, "a .png path"),
    "slice_axis": (lambda v: v in ("x", "y", "z"), "x, y or z"),
    "record": (lambda v: isinstance(v, str) and v, "an .html path"),
    "engine": (lambda v: v in ("pool", "ray"), "pool or ray"),
    "address": (lambda v: isinstance(v, str) and v, "a Ray address (auto, host:6379, "
                "ray://host:10001)"),
    "workers": (lambda v: _whole(v, 1), "a whole number >= 1"),
    "chunk_size": (lambda v: _whole(v, 1), "a whole number >= 1"),
    "seed": (lambda v: _whole(v, 0), "a whole number >= 0"),
    "restarts": (lambda v: _whole(v, 0), "a whole number >= 0"),
    "neighbours": (lambda v: isinstance(v, bool), "true or false"),
    "position_tolerance": (lambda v: _positive(v), "a number > 0 (m)"),
    "orientation_tolerance": (lambda v: _positive(v), "a number > 0 (rad)"),
}
PATH_KEYS = ("poses", "out", "summary", "plot", "record")  # relative to the YAML file


def _whole(v, low) -> bool:
    return isinstance(v, int) and not isinstance(v, bool) and v >= low


def _positive(v) -> bool:
    return isinstance(v, (int, float)) and not isinstance(v, bool) and v > 0


def read_reach_config(path: str | Path) -> dict:
    """The keys of a ``wbik reach`` YAML file, checked (errors name the file and line);
    paths are relative to the file's folder."""
    from ..config.load import Source

    src = Source(path)
    data = src.data
    if not isinstance(data, dict):
        raise ConfigError(f"{path}: a reach file is a mapping of keys (robot, frame, grid, "
                          "...), see docs/reach.md")
    out = {}
    for key, value in data.items():
        if key not in KEYS:
            raise src.error((key,), f"unknown key; valid keys: {', '.join(KEYS)}")
        check, what = KEYS[key]
        if not check(value):
            raise src.error((key,), f"expected {what}, got {value!r}")
        if key == "grid":
            value = _grid_of(value, src)
        if key in PATH_KEYS:
            value = str(Path(path).parent / value)
        out[key] = value
    for key in ("robot", "frame"):
        if key not in out:
            raise ConfigError(f"{path}: missing key {key!r}")
    return out


def _grid_of(value, src) -> list:
    from .maps import parse_range

    if isinstance(value, dict):
        if sorted(value) != ["x", "y", "z"]:
            raise src.error(("grid",), "expected the keys x, y and z")
        value = [value["x"], value["y"], value["z"]]
    if len(value) != 3:
        raise src.error(("grid",), f"expected 3 ranges (x, y, z), got {len(value)}")
    for i, (v, axis) in enumerate(zip(value, "xyz")):
        try:
            parse_range(v, axis)
        except WbikError as exc:
            raise src.error(("grid", i) if isinstance(src.data["grid"], list)
                            else ("grid", axis), str(exc)) from None
    return value


def run_reach(target: str, given: dict, echo, quiet: bool) -> None:
    """``target``: a robot (name, URDF) or a reach YAML file; ``given``: the command line's
    options (None where not given), which override the file's keys."""
    import click

    from .maps import reach_map
    from .run import BatchInterrupted
    from .store import check_output

    if target.endswith((".yaml", ".yml")):
        opts = read_reach_config(target)
    else:
        opts = {"robot": target}
    for key, value in given.items():
        if value is not None and value != () and value is not False:
            opts[key] = list(value) if key in ("grid", "locked_joints") else value
    if given.get("no_neighbours"):
        opts["neighbours"] = False
    opts.pop("no_neighbours", None)
    if "frame" not in opts:
        raise WbikError("give the frame to map: --frame F (a frame name or a registry role "
                        "such as end_effector)")
    if "out" not in opts:
        raise WbikError("give the array file to write: --out PATH.npz (or .parquet)")
    if opts.get("address") and opts.get("engine", "ray") != "ray":
        raise WbikError("--address is a Ray cluster's: it goes with --engine ray")
    engine = "ray" if opts.get("address") else opts.get("engine", "pool")
    out = check_output(opts["out"])
    suffixes = {"summary": (".json",), "plot": (".png",), "record": (".html",)}
    for key, ends in suffixes.items():
        if opts.get(key):
            if Path(opts[key]).suffix not in ends:
                raise WbikError(f"--{key} {opts[key]}: the file name must end in {ends[0]}")
            check_writable(opts[key], f"--{key}")
    from ..robot import load_robot
    from .maps import parse_range, read_poses

    grid, poses = opts.get("grid"), opts.get("poses")
    if grid is not None and poses is not None:
        raise WbikError("a reachability map needs a grid (--grid X0:X1:DX Y0:Y1:DY Z0:Z1:DZ) "
                        "or poses from a file (--poses FILE), not both")
    if grid is None and poses is None:
        raise WbikError("give the targets: --grid X0:X1:DX Y0:Y1:DY Z0:Z1:DZ [--orientations "
                        "N], or --poses FILE")
    if grid is not None:  # the targets' errors before loading the robot
        grid = [parse_range(g, a) for g, a in zip(grid, "xyz")]
    else:
        poses = read_poses(poses)
    robot = load_robot(opts["robot"], locked_joints=opts.get("locked_joints") or None)
    progress = not quiet and sys.stderr.isatty()
    written = []
    outputs = [str(out)] + [opts[k] for k in ("summary", "plot", "record") if opts.get(k)]
    try:
        m = reach_map(robot, opts["frame"], grid=grid,
                      orientation_count=opts.get("orientations", 0), poses=poses,
                      engine=engine, workers=opts.get("workers"), address=opts.get("address"),
                      chunk_size=opts.get("chunk_size", 100), seed=opts.get("seed", 0),
                      max_restarts=opts.get("restarts", 3),
                      neighbours=opts.get("neighbours", True),
                      position_tolerance=opts.get("position_tolerance", 1e-6),
                      orientation_tolerance=opts.get("orientation_tolerance", 1e-5),
                      out=out, resume=bool(opts.get("resume")), progress=progress)
        written.append(str(out))
        m.outputs["out"] = str(out)
        if opts.get("plot"):
            from .pictures import plot_slices

            plot_slices(m, opts["plot"], axis=opts.get("slice_axis", "z"))
            written.append(opts["plot"])
            m.outputs["plot"] = opts["plot"]
        if opts.get("record"):
            from .pictures import record_map

            record_map(robot, m, opts["record"])
            written.append(opts["record"])
            m.outputs["record"] = opts["record"]
        summary = m.summary()
        if opts.get("summary"):
            m.outputs["summary"] = opts["summary"]
            summary = m.summary()
            write_text(opts["summary"], json.dumps(summary, indent=2) + "\n")
            written.append(opts["summary"])
    except BatchInterrupted as exc:
        kept = (f"{exc.done} of {exc.chunks} chunks ({exc.targets_done} of {exc.targets} "
                f"targets) kept in {exc.partial}: run the same command with --resume to "
                "complete it" if exc.partial else "no chunk was finished")
        click.echo(f"wbik: interrupted; {kept}; not written: {', '.join(outputs)}", err=True)
        sys.exit(130)
    except KeyboardInterrupt:  # after the batch, while writing the outputs
        from .store import partial_folder

        untouched = [p for p in outputs if p not in written]
        kept = partial_folder(out)
        click.echo(f"wbik: interrupted; written: {', '.join(written) or 'nothing'}"
                   + (f"; untouched (as they were): {', '.join(untouched)}" if untouched
                      else "")
                   + (f"; every chunk is kept in {kept}: --resume writes {out} without "
                      "solving again" if kept.is_dir() else ""), err=True)
        sys.exit(130)
    if not quiet:
        echo(format_summary(summary))
    if opts.get("viz"):
        from .pictures import show_map

        show_map(robot, m, hold=sys.stdin.isatty(), echo=lambda s: click.echo(s, err=True))


def format_summary(s: dict) -> str:
    n = s["targets"]
    if "grid" in s:
        what = (f"{s['positions']} positions x {s['orientations']} orientations"
                if s["orientations"] else f"{s['positions']} positions")
        share = 100 * s["positions_reached_fraction"]
        where = (f"; {s['positions_reached']} positions ({share:.1f} %) reached"
                 + (" in at least one orientation" if s["orientations"] else ""))
    else:
        what, where = "poses from a file", ""
    lines = [f"{s['robot']} {s['frame']}: {n} targets ({what}); {s['converged']} reached "
             f"({100 * s['reachable_fraction']:.1f} %){where}"]
    engine = {"pool": f"a pool of {s['workers']} processes", "serial": "this process",
              "ray": f"Ray, {s['workers']} actors"}[s["engine"]]
    resumed = (f"; {s['chunks_resumed']} chunks from the partial output"
               if s["chunks_resumed"] else "")
    median = s["chunk_seconds_median"]
    lines.append(f"on {engine}: start-up {s['startup_seconds']:.2f} s, solving "
                 f"{s['solve_seconds']:.2f} s ({s['solve_rate']:.0f} targets/s), shutdown "
                 f"{s['shutdown_seconds']:.2f} s; "
                 f"{s['chunks']} chunk{'s' if s['chunks'] != 1 else ''} of {s['chunk_size']}"
                 + (f" (median {median * 1e3:.0f} ms)" if median is not None else "")
                 + resumed)
    paths = ", ".join(f"{k} {v}" for k, v in s["paths"].items() if v)
    lines.append(f"paths: {paths}; {s['seeded_by_neighbour']} started from a neighbour; "
                 f"median {s['iterations_median']:g} iterations")
    if s["outputs"]:
        lines.append("written: " + ", ".join(s["outputs"].values()))
    return "\n".join(lines)
