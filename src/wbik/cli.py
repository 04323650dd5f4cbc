"""The ``wbik`` command: run, check, robots, frames, srdf, ik.

Exit codes: 0 success, 2 user error (bad config, unknown name; one paragraph, no traceback),
3 IK not converged, 130 interrupted (Ctrl-C), 1 internal error.
"""

from __future__ import annotations

import json
import sys
from pathlib import Path

import click
import numpy as np

from .errors import WbikError
from .files import check_writable, write_text


def _user_errors(fn):
    """Turn a WbikError into a one-paragraph message and exit code 2."""
    import functools

    @functools.wraps(fn)
    def wrapper(*args, **kwargs):
        try:
            return fn(*args, **kwargs)
        except WbikError as exc:
            message = str(exc)  # (each value is quoted short; this bounds the whole)
            if len(message) > 4000:
                message = f"{message[:4000]}... ({len(message)} characters)"
            click.echo(f"wbik: error: {message}", err=True)
            sys.exit(2)
        except KeyboardInterrupt:  # Ctrl-C: the shell's convention, and no traceback
            click.echo("wbik: interrupted", err=True)
            sys.exit(130)

    return wrapper


def _version(ctx, _param, value):
    if not value or ctx.resilient_parsing:
        return
    from importlib.metadata import version

    from . import kernel

    click.echo(f"wbik {version('wbik')} ({kernel.status()})")
    ctx.exit()


@click.group(context_settings={"help_option_names": ["-h", "--help"]})
@click.option("--version", is_flag=True, expose_value=False, is_eager=True, callback=_version,
              help="Show the version and the path ticks take (compiled kernel or Python).")
def main():
    """Whole-body inverse kinematics: run YAML task stacks on real robots.

    Exit codes: 0 success, 2 user error (bad config, unknown name), 3 IK not converged
    (wbik ik), 130 interrupted, 1 internal error. YAML reference: docs/config.md.
    """


@main.command()
@click.argument("config", type=click.Path(dir_okay=False))
@click.option("--summary", "summary_path", type=click.Path(dir_okay=False),
              help="Write the run summary as JSON to this file.")
@click.option("--duration", type=click.FloatRange(min=0, min_open=True),
              help="Override the config's duration (s).")
@click.option("--dt", type=click.FloatRange(min=0, min_open=True),
              help="Override the config's time step (s).")
@click.option("--out", "out_path", type=click.Path(dir_okay=False),
              help="Write the trajectory (time, q by joint name, task errors) to a .csv or "
                   ".npz file.")
@click.option("--retime", is_flag=True,
              help="Time-parametrise the trajectory written by --out (TOPP-RA) under the "
                   "URDF velocity limits and --max-acceleration, so a robot can execute it.")
@click.option("--max-acceleration", type=click.FloatRange(min=0, min_open=True), default=5.0,
              show_default=True, help="Joint acceleration limit for --retime (rad/s^2, m/s^2).")
@click.option("--plot", "plot_path", type=click.Path(dir_okay=False),
              help="Plot task errors over time and joints against their limits to a PNG.")
@click.option("--viz", is_flag=True,
              help="Replay the run in a browser, in real time (Meshcat viewer served on "
                   "127.0.0.1 only; the URL is printed).")
@click.option("--speed", type=click.FloatRange(min=0, min_open=True), default=1.0,
              show_default=True, help="Replay speed of --viz (0.5: half speed).")
@click.option("--show-collision", is_flag=True,
              help="Draw the collision geometry too (--viz, --record).")
@click.option("--record", "record_path", type=click.Path(dir_okay=False),
              help="Write a self-contained HTML replay of the run (offline, with animation "
                   "controls) to this .html file.")
@click.option("--quiet", "-q", is_flag=True, help="Print nothing but errors.")
@_user_errors
def run(config, summary_path, duration, dt, out_path, retime, max_acceleration, plot_path,
        viz, speed, show_collision, record_path, quiet):
    """Run the task stack in CONFIG and print a summary table.

    Every output is written whole or not at all; Ctrl-C exits with 130 and says which
    outputs were written and which were left as they were."""
    from .config import load_setup

    _finite_options(duration=duration, dt=dt, max_acceleration=max_acceleration, speed=speed)
    if retime and not out_path:
        raise WbikError("--retime re-times the trajectory written by --out: give --out too")
    for path, suffixes in ((out_path, (".csv", ".npz")), (plot_path, (".png",)),
                           (record_path, (".html",))):
        if path and Path(path).suffix not in suffixes:  # fail before the run, not after
            raise WbikError(f"{path}: the file name must end in {' or '.join(suffixes)}")
    outputs = [p for p in (out_path, summary_path, plot_path, record_path) if p]
    for path in outputs:
        check_writable(path)
    setup = load_setup(config, duration=duration, dt=dt)
    written = []  # the outputs complete so far, for an interruption's message
    try:
        _run(setup, config, summary_path, out_path, retime, max_acceleration, plot_path, viz,
             speed, show_collision, record_path, quiet, written)
    except KeyboardInterrupt:
        kept = ", ".join(written) if written else "nothing"
        untouched = [p for p in outputs if p not in written]
        click.echo(f"wbik: interrupted; written: {kept}"
                   + (f"; untouched (as they were): {', '.join(untouched)}" if untouched
                      else ""), err=True)
        sys.exit(130)


def _run(setup, config, summary_path, out_path, retime, max_acceleration, plot_path, viz,
         speed, show_collision, record_path, quiet, written):
    """The run and its outputs (each complete or not written: see ``wbik.files``)."""
    from .loop import run_setup
    from .output import plot, write_trajectory

    ticks = int(round(setup.duration / setup.dt))
    log = None
    if viz or record_path:
        from .viz import TargetLog

        log = TargetLog(setup.tasks)  # each tick's targets, for the replay

    def after_tick(k, n):
        if log is not None:
            log(k, n)
        if progress is not None:
            progress(k, n)

    long_run = ticks >= 2000 and sys.stderr.isatty()
    with _progress(ticks, enabled=not quiet and long_run) as progress:
        record = run_setup(setup, after_tick)
    summary = {"config": str(config), **record.summary(), "notes": setup.notes}
    if out_path:
        if retime:
            from .motion.retime import retime as retime_trajectory

            r = retime_trajectory(setup.robot, record.q, setup.dt, max_acceleration)
            write_trajectory(record, setup.robot, out_path, r.times, r.q)
            summary["retimed"] = {"duration": r.duration,
                                  "velocity_limits": dict(zip(
                                      setup.robot.joint_names if setup.robot.nq == setup.robot.nv
                                      else [str(i) for i in range(setup.robot.nv)],
                                      np.where(np.isfinite(r.velocity_limit), r.velocity_limit,
                                               None).tolist())),
                                  "acceleration_limit": r.acceleration_limit}
        else:
            write_trajectory(record, setup.robot, out_path)
        written.append(out_path)
    if plot_path:
        plot(record, setup.robot, plot_path)
        written.append(plot_path)
    if summary_path:
        write_text(summary_path, json.dumps(json_safe(summary), indent=2, allow_nan=False)
                   + "\n")
        written.append(summary_path)
    if not quiet:
        click.echo(format_summary(summary))
    if viz or record_path:  # obstacles drawn (moving, warning colour when near), and the
        # support polygon, CoM and contacts
        from .viz import balance_view, collision_view

        scene_view = collision_view(setup.scene, record.collision)
        scene_view["balance"] = balance_view(record.balance, setup.contacts)
    if record_path:
        from .viz import record_html

        record_html(setup.robot, record.q, record.dt, record_path, targets=log.series(),
                    show_collision=show_collision, **scene_view)
        written.append(record_path)
        if not quiet:
            click.echo(f"replay written to {record_path}")
    if viz:
        from .viz import live

        interactive = sys.stdin.isatty()
        live(setup.robot, record.q, record.dt, targets=log.series(), speed=speed,
             show_collision=show_collision, wait=60.0 if interactive else 0.0,
             hold=interactive, echo=lambda m: click.echo(m, err=True), **scene_view)


def _finite_options(**options) -> None:
    """click's FloatRange lets inf and nan through: a WbikError naming the option (a value
    or a tuple of them, ``nargs``)."""
    for name, value in options.items():
        values = value if isinstance(value, tuple) else (value,)
        if value is not None and not all(np.isfinite(v) and abs(v) <= 1e9 for v in values):
            raise WbikError(f"--{name.replace('_', '-')} must be finite, of magnitude at "
                            f"most 1e9, got {' '.join(map(str, values))}")


def json_safe(value):
    """value with every NaN or infinite float replaced by None (JSON has no such numbers:
    ``Infinity`` is not valid JSON); numpy scalars and arrays as plain Python."""
    if isinstance(value, dict):
        return {k: json_safe(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [json_safe(v) for v in value]
    if isinstance(value, np.ndarray):
        return json_safe(value.tolist())
    if isinstance(value, (float, np.floating)):
        return float(value) if np.isfinite(value) else None
    if isinstance(value, np.integer):
        return int(value)
    if isinstance(value, np.bool_):
        return bool(value)
    return value


class _progress:
    """A tqdm progress bar on stderr for long runs (nothing when disabled)."""

    def __init__(self, total: int, enabled: bool):
        self.total, self.enabled, self.bar = total, enabled, None

    def __enter__(self):
        if not self.enabled:
            return None
        from tqdm import tqdm

        self.bar = tqdm(total=self.total, unit="tick", file=sys.stderr, leave=False)
        return lambda k, n: self.bar.update(1)

    def __exit__(self, *exc):
        if self.bar is not None:
            self.bar.close()


def format_summary(s: dict) -> str:
    lines = [f"{s['robot']}: nq {s['nq']}, nv {s['nv']}, {s['ticks']} ticks of "
             f"{s['dt'] * 1e3:g} ms",
             f"{'task':<28} {'final error':>12} {'max error':>12}  detail"]
    for name, e in s["tasks"].items():
        detail = ""
        if "final_position_error" in e:
            detail = (f"pos {e['final_position_error']:.2e} m, "
                      f"rot {e['final_orientation_error']:.2e} rad")
        lines.append(f"{name:<28} {e['final_error']:>12.3e} {e['max_error']:>12.3e}  {detail}")
    for note in s.get("notes", []):
        lines.append(f"note: {note}")
    if "retimed" in s:
        lines.append(f"retimed: {s['retimed']['duration']:.3f} s under the velocity limits and "
                     f"{s['retimed']['acceleration_limit']:g} rad/s^2")
    c = s.get("collision")
    if c is not None:
        closest = ("no pair came within the influence distance" if c["min_distance"] is None
                   else f"min distance {c['min_distance'] * 1e3:.2f} mm ({c['min_pair']}, "
                        f"t = {c['min_time']:.3f} s)")
        lines.append(f"collisions: {c['pairs']} pairs, safety distance "
                     f"{c['safety_distance'] * 1e3:g} mm; {closest}; rows active in "
                     f"{c['ticks_active']} ticks, relaxed in {c['ticks_relaxed']}, step "
                     f"shortened in {c['ticks_shortened']}")
    for name, c in (s.get("contacts") or {}).items():
        held = ("never held" if c["max_position_error"] is None else
                f"max error {c['max_position_error']:.2e} m"
                + (f", {c['max_orientation_error']:.2e} rad" if c["type"] == "surface" else ""))
        lines.append(f"contact {name} ({c['type']}): held {c['ticks_holding']} ticks, {held}")
    p = s.get("support_polygon")
    if p is not None:
        inside = ("no contact held" if p["min_distance_to_edges"] is None else
                  f"CoM at least {p['min_distance_to_edges'] * 1e3:.2f} mm inside "
                  f"(t = {p['min_time']:.3f} s)")
        lines.append(f"support polygon: margin {p['margin'] * 1e3:g} mm; {inside}; rows "
                     f"active in {p['ticks_active']} ticks")
    if s.get("ticks_relaxed"):
        lines.append(f"relaxed: constraint rows could not all hold in {s['ticks_relaxed']} "
                     "ticks (see the summary's `relaxed`)")
    t = s["solve_time_us"]
    lines.append(f"solve time: median {t['median']:.1f} us, p99 {t['p99']:.1f} us; "
                 f"max limit violation {s['limits']['max_violation']:.3g}; "
                 f"solver failures {s['solver_failures']}")
    return "\n".join(lines)


@main.command()
@click.argument("config", type=click.Path(dir_okay=False))
@_user_errors
def check(config):
    """Validate CONFIG (schema, robot, frame and joint names) without running it."""
    from .config import load_setup

    setup = load_setup(config)
    click.echo(f"{config}: ok ({setup.robot.name}, {len(setup.tasks)} tasks, "
               f"{setup.duration:g} s at dt {setup.dt:g} s)")


@main.command()
def robots():
    """List the registry entries and every example-robot-data name."""
    import yaml

    from .resources import data_dir
    from .robot import example_robot_data_names, registry_names

    click.echo("registry (robots/):")
    for name in registry_names():
        entry = yaml.safe_load((data_dir("robots") / f"{name}.yaml").read_text()) or {}
        click.echo(f"  {name:<10} {entry.get('description', '')}")
    click.echo("example-robot-data:")
    click.echo("  " + " ".join(example_robot_data_names()))


@main.command()
@click.argument("robot")
@click.option("--collisions", is_flag=True,
              help="Instead of the frames: the self-collision pairs that are checked (with "
                   "their distance at the default posture), then the disabled pairs per reason.")
@click.option("--safety-distance", type=click.FloatRange(min=0), default=None,
              help="With --collisions: pairs closer than this (m) at the default posture are "
                   "disabled as 'default' [default: 0].")
@click.option("--mobile-base", is_flag=True,
              help="Put the robot on a planar mobile base (the root joint mobile_base: x, y, "
                   "yaw) with its default velocity limits.")
@_user_errors
def frames(robot, collisions, safety_distance, mobile_base):
    """List ROBOT's frames, joints with their limits, and postures."""
    from .robot import load_robot

    _finite_options(safety_distance=safety_distance)
    if safety_distance is not None and not collisions:
        raise WbikError("--safety-distance applies to --collisions: give --collisions too")
    r = load_robot(robot, mobile_base=mobile_base or None)
    m = r.model
    if collisions:
        _print_collision_pairs(r, safety_distance or 0.0)
        return
    click.echo(f"{r.name}: nq {r.nq}, nv {r.nv}, floating base: {r.floating_base}"
               + (", mobile base: True" if r.mobile_base else ""))
    click.echo("joints (lower, upper, velocity limit):")
    limited = dict(zip(r.limited_q.tolist(), zip(r.lower, r.upper)))
    for j in range(1, m.njoints):
        lo_hi = limited.get(m.idx_qs[j])
        rng = f"[{lo_hi[0]:+.4f}, {lo_hi[1]:+.4f}]" if lo_hi else "unlimited"
        vel = r.velocity_limit[m.idx_vs[j]:m.idx_vs[j] + m.nvs[j]]
        vel = " ".join(f"{v:g}" for v in vel) if len(set(vel)) > 1 else f"{vel[0]:g}"
        click.echo(f"  {m.names[j]:<32} {m.joints[j].shortname():<22} {rng:<20} {vel}")
    click.echo("frames:" + "".join(
        f"\n  {f}" + (f"  ({' and '.join(r.shared_frame_names[f])} frames share this name: "
                      f"it means the {r.shared_frame_names[f][0]} frame)"
                      if f in r.shared_frame_names else "")
        for f in dict.fromkeys(r.frame_names)))
    if r.frames:
        click.echo("roles: " + ", ".join(f"{k} = {v}" for k, v in r.frames.items()))
    click.echo("postures: " + ", ".join(r.postures) + f" (default: {r.default_posture})")


def _print_collision_pairs(r, safety_distance: float) -> None:
    import warnings

    from .collision import collision_geometry, select_pairs

    geometry = collision_geometry(r)
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        s = select_pairs(r, geometry, safety_distance=safety_distance)
    n = len(s.names)
    click.echo(f"{r.name}: nq {r.nq}, nv {r.nv}, floating base: {r.floating_base}")
    click.echo(f"collision geometry: {n} geometries (meshes as convex hulls) on "
               f"{len(set(s.links))} links; SRDF: {r.srdf or 'none'}")
    click.echo(f"self-collision pairs checked: {len(s.enabled)} of {n * (n - 1) // 2} "
               f"(safety distance {safety_distance:g} m; distance at the default posture "
               f"{r.default_posture}):")
    rows = [(s.pair_name(i, j), "/".join(s.link_pair(i, j)), s.distances[(i, j)])
            for i, j in s.enabled]
    wide_pair = max((len(a) for a, _, _ in rows), default=0)
    wide_link = max((len(b) for _, b, _ in rows), default=0)
    for pair, links, d in rows:
        click.echo(f"  {pair:<{wide_pair}}  {links:<{wide_link}}  {d:+.4f} m")
    click.echo("disabled: " + ", ".join(f"{k} {v}" for k, v in s.counts().items())
               + f" (total {len(s.disabled)})")
    for w in caught:
        click.echo(f"note: {w.message}")


@main.command()
@click.argument("robot")
@click.option("--samples", type=int, default=10000, show_default=True,
              help="Random configurations to sample (inside the joint limits).")
@click.option("--out", "out_path", required=True, type=click.Path(dir_okay=False),
              help="The SRDF file to write.")
@click.option("--seed", type=int, default=0, show_default=True, help="Seed of the samples.")
@click.option("--jobs", type=int, default=None,
              help="Processes that sample, this one included; 1: no process pool "
                   "[default: every core, unless the first samples show that starting "
                   "workers would cost more than they save].")
@click.option("--exact-meshes", is_flag=True,
              help="Check collisions on the meshes themselves, not on their convex hulls.")
@_user_errors
def srdf(robot, samples, out_path, seed, jobs, exact_meshes):
    """Write an SRDF for ROBOT that disables the self-collision pairs needing no check.

    Like MoveIt's setup assistant: adjacent link pairs, pairs in collision at the default
    posture, pairs in collision in at least 95 % of the samples and pairs never in collision
    in any sample are disabled (by link name; reasons Adjacent, Default, Always, Never).
    """
    from .collision import generate_srdf

    if samples < 1:
        raise WbikError(f"--samples must be at least 1, got {samples}")
    if seed < 0:
        raise WbikError(f"--seed must be >= 0, got {seed}")
    if jobs is not None and jobs < 1:
        raise WbikError(f"--jobs must be at least 1, got {jobs}")
    check_writable(out_path, "--out")
    report = generate_srdf(robot, samples, out=out_path, seed=seed, jobs=jobs,
                           exact_meshes=exact_meshes)
    click.echo(report.summary())


@main.command()
@click.argument("robot")
@click.option("--frame", required=True, help="Frame (or registry role) to place.")
@click.option("--position", nargs=3, type=float, required=True, metavar="X Y Z",
              help="Target position in the world frame (m).")
@click.option("--quat-wxyz", nargs=4, type=float, metavar="W X Y Z",
              help="Target orientation as a quaternion, w first. Without it only the "
                   "position is solved for.")
@click.option("--locked-joint", "locked", multiple=True, metavar="NAME",
              help="Lock a joint (or a glob such as 'hand_*') at the default posture; "
                   "repeatable.")
@click.option("--time-budget", type=click.FloatRange(min=0, min_open=True), default=5.0,
              show_default=True, help="Time budget in milliseconds, restarts included.")
@click.option("--seed", type=int, default=0, show_default=True, help="Seed of the restarts.")
@click.option("--self-collision", is_flag=True,
              help="Reject solutions closer than --safety-distance on any enabled "
                   "self-collision pair (see `wbik frames ROBOT --collisions`).")
@click.option("--safety-distance", type=click.FloatRange(min=0), default=0.01,
              show_default=True, help="m, with --self-collision.")
@click.option("--all", "every", is_flag=True,
              help="Print every closed-form solution inside the limits (a pose: needs "
                   "--quat-wxyz), nearest the default posture first.")
@click.option("--json", "as_json", is_flag=True, help="Print the result as JSON.")
@_user_errors
def ik(robot, frame, position, quat_wxyz, locked, time_budget, seed, self_collision,
       safety_distance, every, as_json):
    """Solve inverse kinematics for one frame and print the joint values by name.

    Exit code 0 when converged, 3 when not (the best configuration found is still printed,
    with its residual), 2 on bad input. With --all: every closed-form solution; exit 3 when
    the target has none.
    """
    import numpy as np

    from .ik import solve_ik
    from .robot import load_robot

    _finite_options(position=position, quat_wxyz=quat_wxyz or None, time_budget=time_budget,
                    safety_distance=safety_distance)
    if quat_wxyz and np.linalg.norm(quat_wxyz) < 1e-9:
        raise WbikError(f"--quat-wxyz must not be all zero, got {' '.join(map(str, quat_wxyz))}")
    if seed < 0:
        raise WbikError(f"--seed must be >= 0, got {seed}")
    r = load_robot(robot, locked_joints=list(locked) or None)
    goal = (np.array(position), np.array(quat_wxyz)) if quat_wxyz else np.array(position)
    if every:
        _print_every(r, frame, goal, as_json)
        return
    scene = None
    if self_collision:
        from .collision import CollisionScene

        scene = CollisionScene(r, safety_distance=safety_distance,
                               influence_distance=safety_distance + 0.04)
    result = solve_ik(r, {frame: goal}, time_budget=time_budget * 1e-3, seed=seed,
                      collisions=scene)
    joints = result.joint_values(r)
    if as_json:
        click.echo(json.dumps(json_safe({
            "robot": r.name, "frame": frame, "status": result.status, "path": result.path,
            "residuals": result.residuals, "iterations": result.iterations,
            "restarts": result.restarts, "time_ms": result.time * 1e3,
            "min_distance": result.min_distance, "joints": joints, "q": result.q.tolist()}),
            indent=2, allow_nan=False))
    else:
        for name, values in joints.items():
            click.echo(f"{name:<32} " + " ".join(f"{v:+.6f}" for v in values))
        res = result.residuals[next(iter(result.residuals))]
        detail = ", ".join(f"{k} {v:.2e}" for k, v in res.items())
        click.echo(f"{result.status} in {result.time * 1e3:.2f} ms ({result.iterations} "
                   f"iterations, {result.restarts} restarts); {detail}")
    sys.exit(0 if result.converged else 3)


def _print_every(r, frame: str, goal, as_json: bool) -> None:
    """Every closed-form solution of a pose target (``wbik ik --all``)."""
    from .analytic import AnalyticIK, AnalyticSweep
    from .errors import WbikError
    from .tasks.frame import as_pose

    if not isinstance(goal, tuple):
        raise WbikError("--all solves a pose: give --quat-wxyz too")
    try:
        solver = AnalyticIK(r, frame)
    except WbikError as exc:
        if "lock one of them" not in str(exc):
            raise
        solver = AnalyticSweep(r, frame)  # a 7-joint arm: its last joint swept
    result = solver.solve(as_pose(goal), r.q0)
    solutions = result.every()
    m = r.model
    names = [m.names[j] for j in range(1, m.njoints) if m.nqs[j] == 1]
    idx = [m.idx_qs[m.getJointId(n)] for n in names]
    if as_json:
        click.echo(json.dumps({"robot": r.name, "frame": frame, "family": solver.family,
                               "polished": result.polished, "solutions": [
                                   {n: float(q[i]) for n, i in zip(names, idx)}
                                   for q in solutions]}, indent=2))
    else:
        click.echo(f"{len(solutions)} solutions ({solver.family}"
                   f"{', polished' if result.polished else ''}), nearest the default posture "
                   "first; rad")
        click.echo("  # " + " ".join(f"{n[-10:]:>10}" for n in names))
        for k, q in enumerate(solutions):
            click.echo(f"{k + 1:>3} " + " ".join(f"{q[i]:+10.5f}" for i in idx))
    sys.exit(0 if solutions else 3)


@main.command()
@click.argument("robot")
@click.option("--frame", help="Frame (or registry role) to map.")
@click.option("--grid", nargs=3, metavar="X0:X1:DX Y0:Y1:DY Z0:Z1:DZ",
              help="Positions (world frame, m): from X0 to X1 in steps of DX (one value: a "
                   "single slice), likewise y and z.")
@click.option("--orientations", type=click.IntRange(min=0),
              help="Orientations per position: the frame's z axis along N directions spread "
                   "over the sphere (1: straight down) [default: 0, positions only].")
@click.option("--poses", type=click.Path(dir_okay=False),
              help="Targets from a file instead of a grid: rows x y z qw qx qy qz (or x y z) "
                   "in .csv/.txt/.npy/.npz, or 4x4 matrices in .npy.")
@click.option("--out", type=click.Path(dir_okay=False),
              help="The array file, one row per target: .npz, or .parquet (needs pyarrow).")
@click.option("--summary", type=click.Path(dir_okay=False),
              help="Write the summary as JSON to this file.")
@click.option("--plot", type=click.Path(dir_okay=False),
              help="PNG of the map's slices (the fraction of orientations reached).")
@click.option("--slice-axis", type=click.Choice(["x", "y", "z"]),
              help="Axis the --plot slices cut across [default: z].")
@click.option("--viz", is_flag=True,
              help="Show the map as coloured points over the robot in a browser (Meshcat, "
                   "127.0.0.1 only).")
@click.option("--record", type=click.Path(dir_okay=False),
              help="Write the map over the robot as a self-contained .html page.")
@click.option("--workers", type=click.IntRange(min=1),
              help="Worker processes (or Ray actors) [default: every core; Ray: every CPU "
                   "of the cluster].")
@click.option("--engine", type=click.Choice(["pool", "ray"]),
              help="pool: processes on this machine; ray: Ray actors (pip install "
                   "'wbik[ray]') [default: pool].")
@click.option("--address", help="An existing Ray cluster (auto, HOST:6379, "
                                "ray://HOST:10001); implies --engine ray.")
@click.option("--chunk-size", type=click.IntRange(min=1),
              help="Targets per chunk; the results depend on it [default: 100].")
@click.option("--seed", type=click.IntRange(min=0), help="Seed of the restarts [default: 0].")
@click.option("--restarts", type=click.IntRange(min=0),
              help="Random restarts per target [default: 3].")
@click.option("--no-neighbours", is_flag=True,
              help="Start every target from the default posture, not from a neighbour's "
                   "solution.")
@click.option("--locked-joint", "locked_joints", multiple=True, metavar="NAME",
              help="Lock a joint (or a glob) at the default posture; repeatable.")
@click.option("--resume", is_flag=True,
              help="Complete an interrupted run from OUT.partial (its chunks not solved "
                   "again).")
@click.option("--quiet", "-q", is_flag=True, help="Print nothing but errors.")
@_user_errors
def reach(robot, quiet, **given):
    """Reachability map of a frame over a grid of positions times orientations, or over
    poses from a file, with batch IK on every core (or a Ray cluster).

    ROBOT is a robot (registry, example-robot-data name, URDF) or a YAML file with the same
    keys (docs/reach.md); options given here override the file's. Same seed, same results
    whichever engine and number of workers. Ctrl-C keeps the finished chunks in OUT.partial
    (exit 130); --resume completes the run."""
    from .reach.command import run_reach

    run_reach(robot, given, click.echo, quiet)


if __name__ == "__main__":
    main()
