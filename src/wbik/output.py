"""What a run leaves behind: the trajectory file (CSV or NPZ) and the plot."""

from __future__ import annotations

import csv
from pathlib import Path

import numpy as np

from .errors import WbikError
from .files import atomic_path
from .loop import RunRecord
from .robot import Robot


def coordinate_names(robot: Robot) -> list[str]:
    """One name per q coordinate: the joint name, with a suffix for multi-coordinate joints
    (root_joint.x ... root_joint.qw for a free flyer, joint.cos / joint.sin if continuous,
    mobile_base.x, .y, .cos, .sin for a planar base: cos and sin of its yaw)."""
    m, names = robot.model, []
    for j in range(1, m.njoints):
        n, name = m.nqs[j], m.names[j]
        if n == 1:
            names.append(name)
        elif n == 2:
            names += [f"{name}.cos", f"{name}.sin"]
        elif n == 7:
            names += [f"{name}.{c}" for c in ("x", "y", "z", "qx", "qy", "qz", "qw")]
        elif n == 4 and m.joints[j].shortname() == "JointModelPlanar":
            names += [f"{name}.{c}" for c in ("x", "y", "cos", "sin")]
        else:
            names += [f"{name}.{i}" for i in range(n)]
    return names


def write_trajectory(record: RunRecord, robot: Robot, path: str | Path,
                     times: np.ndarray | None = None, qs: np.ndarray | None = None) -> None:
    """Time, q by joint name, each task's error per tick and, when collisions are watched,
    ``collision.min_distance`` (m; NaN when no pair is within the influence distance), with
    contacts each one's ``contact.NAME.position_error`` and ``.orientation_error`` (m, rad;
    NaN while it does not hold) and ``support_polygon.distance_inside`` (m, the CoM's
    projection to the polygon's edges), to .csv or .npz.

    ``times``/``qs`` replace the run's own (a re-timed trajectory); task errors are then
    left out, since they belong to the run's ticks.
    """
    path = Path(path)
    if path.suffix not in (".csv", ".npz"):
        raise WbikError(f"--out {path}: the file name must end in .csv or .npz")
    if times is None:
        times = np.array([0.0, *record.times])
        qs = np.array(record.q)
        errors = {f"error.{task}.{metric}": np.array([np.nan, *values])
                  for task, metrics in record.errors.items() for metric, values in metrics.items()}
        if record.collision is not None:
            errors["collision.min_distance"] = np.array(record.collision.min_distance)
        if record.balance is not None:
            b = record.balance
            for name in b.contacts:
                errors[f"contact.{name}.position_error"] = np.array(b.position_error[name])
                errors[f"contact.{name}.orientation_error"] = np.array(b.orientation_error[name])
            if b.margin is not None:
                errors["support_polygon.distance_inside"] = np.array(b.distance_inside)
    else:
        errors = {}
    columns = {"time": np.asarray(times)}
    for i, name in enumerate(coordinate_names(robot)):
        columns[f"q.{name}"] = np.asarray(qs)[:, i]
    columns.update(errors)
    with atomic_path(path) as tmp:  # whole or not at all
        if path.suffix == ".npz":
            np.savez_compressed(tmp, **columns)
            return
        with tmp.open("w", newline="") as f:
            writer = csv.writer(f)
            writer.writerow(columns)
            for row in zip(*columns.values()):
                writer.writerow([f"{v:.9g}" for v in row])


def plot(record: RunRecord, robot: Robot, path: str | Path) -> None:
    """Task errors over time (log scale) and each limited joint against its limits."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    t = np.array(record.times)
    qs = np.array(record.q)[1:]
    log = record.collision
    fig, axes = plt.subplots(3 if log else 2, 1, figsize=(9, 10 if log else 7), sharex=True)
    ax_err, ax_q = axes[:2]
    for task, metrics in record.errors.items():
        for metric, values in metrics.items():
            label = task if metric == "error" else f"{task} ({metric.removesuffix('_error')})"
            ax_err.semilogy(t, np.maximum(values, 1e-16), label=label)
    ax_err.set_ylabel("task error (m, rad, ...)")
    ax_err.legend(fontsize=7, ncol=2)
    ax_err.grid(True, which="both", alpha=0.3)
    # each limited joint scaled to its range: 0 = lower limit, 1 = upper limit
    span = robot.upper - robot.lower
    for k, qi in enumerate(robot.limited_q):
        ax_q.plot(t, (qs[:, qi] - robot.lower[k]) / span[k], lw=0.8)
    ax_q.axhline(0.0, color="k", lw=1)
    ax_q.axhline(1.0, color="k", lw=1)
    ax_q.set_ylim(-0.05, 1.05)
    ax_q.set_ylabel("joint position in its range\n(0 = lower, 1 = upper limit)")
    if log:
        ax_d = axes[2]
        ax_d.plot(t, log.min_distance[1:], label="smallest pair distance")
        ax_d.axhline(log.safety_distance, color="r", lw=1, label="safety distance d_s")
        ax_d.axhline(log.influence_distance, color="0.5", lw=1, ls="--",
                     label="influence distance d_i")
        ax_d.set_ylabel("distance (m)\n(gaps: no pair within d_i)")
        ax_d.legend(fontsize=7)
        ax_d.grid(True, alpha=0.3)
    axes[-1].set_xlabel("time (s)")
    fig.suptitle(f"{record.robot}: {record.ticks} ticks of {record.dt * 1e3:g} ms")
    fig.tight_layout()
    with atomic_path(path) as tmp:
        fig.savefig(tmp, dpi=100)
    plt.close(fig)
