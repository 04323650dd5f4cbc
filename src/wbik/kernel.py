"""The compiled kernel (wbik._kernel) and which path wbik takes: compiled or Python.

``pip install`` builds the kernel where a C++ compiler exists. It writes the rows of the
tasks it knows (``compiled_kinds``) and forms H, g and the box in one call per build, on the
same Pinocchio model and data as the Python side; it also integrates, evaluates IK iterates
and contacts (docs/kernel.md). Every other task keeps its Python ``compute``, stacked beside
the compiled rows. The Python path is the reference: it runs where the kernel is missing, was
built against another pin version, or is switched off with the environment variable
``WBIK_KERNEL=0`` (read when a Stack, Configuration, solver, task or contact is built).
"""

from __future__ import annotations

import importlib.metadata
import importlib.util
import os
import warnings

import numpy as np
import pinocchio as pin


def compiled_kinds() -> dict:
    """The task classes whose rows the kernel writes, by kind (the exact class: a subclass
    may compute otherwise). PostureTask, DampingTask and ConfigurationLimit are compiled too."""
    from .tasks import ComTask, FrameTask, OrientationTask, PositionTask

    return {FrameTask: "pose", PositionTask: "position", OrientationTask: "orientation",
            ComTask: "com"}


class KernelWarning(UserWarning):
    """wbik runs on its Python path: its compiled kernel is missing or unusable."""


def _load():
    """The kernel module, or None and why not."""
    if importlib.util.find_spec(f"{__package__}._kernel") is None:
        return None, ("not built (wbik was installed without a C++ compiler: install g++ and "
                      "reinstall wbik; see docs/kernel.md)")
    try:
        from . import _kernel
    except ImportError as exc:
        return None, f"not loadable ({exc})"
    if _kernel.PIN_VERSION != pin.__version__:
        return None, (f"built against pin {_kernel.PIN_VERSION}, pin {pin.__version__} is "
                      "installed (reinstall wbik to rebuild it)")
    return _kernel, ""


def _bind_daqp(module) -> str:
    """Let the kernel call daqp's C solver itself; '' when it does, else why not."""
    if module is None:
        return "no kernel"
    import daqp

    try:
        installed = importlib.metadata.version("daqp")
    except importlib.metadata.PackageNotFoundError:  # (daqp importable, but unregistered)
        installed = "of unknown version"
    if installed != module.DAQP_VERSION:
        return (f"daqp {installed} is installed, the kernel knows daqp {module.DAQP_VERSION}'s "
                "C interface")
    if not module.bind_daqp(daqp.__file__):
        return f"daqp's C functions were not found in {daqp.__file__}"
    return ""


_KERNEL, _MISSING = _load()
_DAQP_MISSING = _bind_daqp(_KERNEL)  # why the kernel does not call daqp itself ('' if it does)
# the compiled module, or None: objects that chose the kernel when built (``active()``, kept
# as a flag so that they stay picklable) call its functions through this
compiled = _KERNEL
_warned = False


def status() -> str:
    """Which path Stacks take, for ``wbik --version`` and reports."""
    if _KERNEL is None:
        return f"Python path: compiled kernel {_MISSING}"
    if not _switched_on():
        return "Python path: compiled kernel switched off (WBIK_KERNEL=0)"
    if _DAQP_MISSING:
        return f"compiled kernel, pin {pin.__version__} (daqp through Python: {_DAQP_MISSING})"
    return f"compiled kernel, pin {pin.__version__}, daqp {_KERNEL.DAQP_VERSION}"


def _switched_on() -> bool:
    return os.environ.get("WBIK_KERNEL", "1").strip().lower() not in ("0", "off", "false", "no")


def active() -> bool:
    """Whether a Stack built now uses the kernel; when it cannot, says why once per process."""
    global _warned
    if _KERNEL is None and not _warned:
        warnings.warn(f"wbik runs on its Python path: its compiled kernel is {_MISSING}",
                      KernelWarning, stacklevel=3)
        _warned = True
    return _KERNEL is not None and _switched_on()


# daqp's own defaults (daqp 0.11.0's constants.h)
DAQP_PRIMAL_TOL, DAQP_EPS_PROX = 1e-6, -1e-6


def compiled_daqp(primal_tol: float = DAQP_PRIMAL_TOL, eps_prox: float = DAQP_EPS_PROX):
    """daqp's QP solve with these settings (the others daqp's defaults) through the kernel,
    which calls daqp's C function itself, or None when the kernel is off or does not know the
    installed daqp. Called as ``daqp.solve`` is, ``solve(H, g, A, upper, lower, sense)``, it
    returns x, or None unless daqp's exitflag > 0; a StackKernel's ``solve`` takes it too."""
    return _KERNEL.Daqp(primal_tol, eps_prox) if calls_daqp() else None


def calls_daqp() -> bool:
    """Whether objects built now may let the kernel call daqp's C solver itself."""
    return active() and not _DAQP_MISSING


def python_daqp(primal_tol: float = DAQP_PRIMAL_TOL, eps_prox: float = DAQP_EPS_PROX):
    """The same solve through daqp's Python ``solve``: the same C function, the same numbers."""
    import daqp

    solve, settings = daqp.solve, {"primal_tol": primal_tol, "eps_prox": eps_prox}

    def python_solve(H, g, A, upper, lower, sense):
        x, _, exitflag, _ = solve(H, g, A, upper, lower, sense, **settings)
        return x if exitflag > 0 else None

    return python_solve


def daqp_solver(primal_tol: float = DAQP_PRIMAL_TOL, eps_prox: float = DAQP_EPS_PROX):
    """daqp's solve (see compiled_daqp), through the kernel when it can, else through Python."""
    return compiled_daqp(primal_tol, eps_prox) or python_daqp(primal_tol, eps_prox)


def integrator(conf, limited, frames):
    """The kernel's integration for a Configuration built now (q (+) v, the limits' clamp and
    the kinematics pass in one call: ``integrator(q, v)``), or None on the Python path."""
    if not active():
        return None
    robot = conf.robot
    return _KERNEL.Integrator(conf.model, conf.data, limited, robot.lower, robot.upper, frames)


def task_rows(model, J, e, views, frames):
    """TaskRows writing the raw rows of the compiled tasks among ``views`` ([(task, e, J)]
    over the buffers J and e) at each ``evaluate(conf)``, after the kinematics pass (which
    updates ``frames``, or all when empty); and the views left to Python. (None, views) on
    the Python path."""
    if not active():
        return None, list(views)
    kinds = compiled_kinds()
    rows, python, start = _KERNEL.TaskRows(model, J, e, list(frames)), [], 0
    for view in views:
        task = view[0]
        if not _add_task(rows, kinds, task, start, np.zeros(task.dim)):
            python.append(view)
        start += task.dim
    return rows, python


def _add_task(rows, kinds, task, row: int, ff_scale) -> bool:
    """Give the kernel a dense task at ``row``; whether it computes it (else Python does)."""
    kind = kinds.get(type(task), "")
    rows.add_task(task, row, ff_scale, kind, getattr(task, "frame_id", 0),
                  getattr(task, "offset", np.zeros(3)), getattr(task, "axes", []))
    return bool(kind)


def stack_kernel(stack, model):
    """A StackKernel over the Stack's buffers, given the tasks and position limits it
    compiles (their names added to ``stack.compiled``), or None when the kernel is off. The
    Stack evaluates the rest in Python: the other tasks, and the position box unless the
    kernel ``writes_bounds``."""
    if not active():
        return None
    from .constraints.limits import ConfigurationLimit
    from .tasks import DampingTask, PostureTask

    kinds = compiled_kinds()
    qp = stack.qp
    kernel = _KERNEL.StackKernel(model, qp.A, qp.b, qp.H, qp.g, stack._scale_rows[:, 0].copy(),
                                 stack._scale_b, stack._h_diagonal, qp.lb, qp.ub,
                                 stack._rate_lb, stack._rate_ub)
    for task, _, _ in stack._dense:  # every dense task: the kernel scales its rows
        if _add_task(kernel, kinds, task, qp.rows[task.name].start,
                     np.sqrt(task.weight) * (1.0 - task.gain)):
            stack.compiled.add(task.name)
    for task, e, scale, _ in stack._diagonal:
        if type(task) in (PostureTask, DampingTask):
            kernel.add_diagonal(type(task) is PostureTask, task, e, task.selection.tolist(),
                                scale, task.weight * (1 - task.gain))
            stack.compiled.add(task.name)
    positions = stack._position
    if positions and all(type(c) is ConfigurationLimit for c in positions):
        for c in positions:  # (indices: arrays or slices)
            kernel.add_position_limit(np.arange(stack.nv)[c.v_idx].tolist(),
                                      np.arange(model.nq)[c.q_idx].tolist(), c.lower, c.upper)
    return kernel
