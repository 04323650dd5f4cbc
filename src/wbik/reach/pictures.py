"""Pictures of a reachability map: PNG slices, and coloured points over the robot in Meshcat."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from ..errors import WbikError
from ..files import atomic_path
from .maps import AXES, ReachMap

MAX_SLICES = 9


def slice_indices(n: int, count: int = MAX_SLICES) -> list[int]:
    """Up to ``count`` indices of n, evenly spread, first and last included."""
    if n <= count:
        return list(range(n))
    return sorted({int(round(i)) for i in np.linspace(0, n - 1, count)})


def plot_slices(m: ReachMap, path: str | Path, axis: str = "z",
                count: int = MAX_SLICES, dpi: int = 80) -> Path:
    """PNG of the map cut across ``axis`` (x, y or z) at up to ``count`` values: each panel
    the reachability (the fraction of the orientations reached) over the other two axes, the
    robot's base (the world origin) marked. Poses from a file: their positions seen from
    above (x, y) and from the side (x, z), reached ones coloured. Whole or not at all."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    if axis not in AXES:
        raise WbikError(f"slice axis must be x, y or z, got {axis!r}")
    b = m.batch
    title = (f"{b.robot} {m.frame}: {len(b)} targets, {100 * b.reachable_fraction:.1f} % "
             "reached")
    if m.grid is None:
        fig, axes = plt.subplots(1, 2, figsize=(9, 4.4), squeeze=False)
        P, ok = b.targets[:, :3], b.converged
        for ax, (i, j) in zip(axes[0], ((0, 1), (0, 2))):
            ax.scatter(P[~ok, i], P[~ok, j], s=4, c="0.8", label="not reached", lw=0)
            ax.scatter(P[ok, i], P[ok, j], s=4, c="tab:green", label="reached", lw=0)
            ax.set_xlabel(f"{AXES[i]} (m)")
            ax.set_ylabel(f"{AXES[j]} (m)")
            ax.set_aspect("equal")
            ax.plot(0, 0, "k+", ms=10)
        axes[0][0].legend(loc="upper right", fontsize=8, markerscale=3)
    else:
        a = AXES.index(axis)
        others = [i for i in range(3) if i != a]
        values = m.grid[a]
        # the slices spread over the span where something is reached (all if nothing is)
        reached = np.flatnonzero(np.moveaxis(m.reachability, a, 0).reshape(len(values), -1)
                                 .max(axis=1) > 0)
        first, last = (reached[0], reached[-1]) if len(reached) else (0, len(values) - 1)
        picks = [first + k for k in slice_indices(last - first + 1, count)]
        cols = min(3, len(picks))
        rows = -(-len(picks) // cols)
        u, v = m.grid[others[0]], m.grid[others[1]]
        span_u = (u[-1] - u[0]) or 1.0
        span_v = (v[-1] - v[0]) or 1.0
        panel = 2.6
        height = max(1.2, min(2.0 * panel, panel * span_v / span_u))
        fig, axes = plt.subplots(rows, cols, figsize=(panel * cols + 1.2, height * rows + 0.7),
                                 squeeze=False, sharex=True, sharey=True,
                                 layout="constrained")
        du = (u[1] - u[0]) / 2 if len(u) > 1 else 0.05
        dv = (v[1] - v[0]) / 2 if len(v) > 1 else 0.05
        image = None
        for ax, k in zip(axes.ravel(), picks):
            cut = np.take(m.reachability, k, axis=a)  # (len(u), len(v))
            image = ax.imshow(cut.T, origin="lower", vmin=0.0, vmax=1.0, cmap="viridis",
                              interpolation="nearest", aspect="equal",
                              extent=(u[0] - du, u[-1] + du, v[0] - dv, v[-1] + dv))
            ax.plot(0, 0, "+", color="tab:red", ms=8, mew=1.5)
            ax.set_title(f"{axis} = {values[k]:+.3g} m", fontsize=9)
            ax.tick_params(labelsize=7)
        for ax in axes[-1]:
            ax.set_xlabel(f"{AXES[others[0]]} (m)", fontsize=8)
        for ax in axes[:, 0]:
            ax.set_ylabel(f"{AXES[others[1]]} (m)", fontsize=8)
        for ax in axes.ravel()[len(picks):]:
            ax.axis("off")
        label = ("fraction of the orientations reached" if m.orientations is not None
                 else "reached")
        fig.colorbar(image, ax=axes, shrink=0.7, label=label)
        if m.orientations is not None:
            title += f", {len(m.orientations)} orientations per position"
    fig.suptitle(title, fontsize=10)  # (the robot's base: the red cross)
    path = Path(path)
    try:
        with atomic_path(path) as tmp:
            fig.savefig(tmp, dpi=dpi, format="png")
    finally:
        plt.close(fig)
    return path


def point_colors(values: np.ndarray) -> np.ndarray:
    """RGB in 0..1 of viridis at ``values`` (0..1)."""
    import matplotlib

    return np.asarray(matplotlib.colormaps["viridis"](np.clip(values, 0, 1)))[:, :3]


def draw_map(viewer, m: ReachMap, size: float | None = None) -> int:
    """The map as coloured points on ``viewer`` (a ``wbik.viz.Viewer``) under
    ``/meshcat/reach``: each reached position coloured by its reachability (viridis, as the
    slices); positions never reached are left out. Returns how many points."""
    import meshcat.geometry as mg

    P, r = m.positions, m.per_position
    keep = r > 0
    if size is None:
        steps = [np.diff(g).min() for g in (m.grid or ()) if len(g) > 1]
        size = 0.3 * min(steps) if steps else 0.02
    if keep.any():
        viewer._request(viewer.vis["reach"].set_object,
                        mg.PointCloud(position=P[keep].T.astype(np.float32),
                                      color=point_colors(r[keep]).T.astype(np.float32),
                                      size=float(size)))
    return int(keep.sum())


def record_map(robot, m: ReachMap, path: str | Path) -> Path:
    """One self-contained HTML page: the robot at its default posture and the map's points
    (see ``draw_map``); opens from disk, no server."""
    from ..files import write_text
    from ..viz import Viewer

    path = Path(path)
    with Viewer(robot, camera=None) as viewer:
        viewer.show_grid(False)  # its lines would cut through the points
        draw_map(viewer, m)
        viewer.frame(robot.q0, extra_points=list(m.positions[m.per_position > 0][::50]))
        html = viewer.static_html()
    write_text(path, html)
    return path


def show_map(robot, m: ReachMap, hold: bool, echo) -> None:
    """The map in a live viewer (127.0.0.1 only): the URL through ``echo``; with ``hold``,
    served until Ctrl-C."""
    import time

    from ..viz import Viewer

    viewer = Viewer(robot, camera=None)
    try:
        viewer.show_grid(False)
        n = draw_map(viewer, m)
        viewer.frame(robot.q0, extra_points=list(m.positions[m.per_position > 0][::50]))
        echo(f"wbik: viewer at {viewer.url} ({n} reached positions drawn)")
        if hold:
            echo("wbik: Ctrl-C to close the viewer")
            while True:
                time.sleep(0.5)
    except KeyboardInterrupt:
        echo("wbik: viewer closed")
    finally:
        viewer.close()
