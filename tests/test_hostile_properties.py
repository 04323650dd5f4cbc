"""Property-based (Hypothesis) tests of the contract under hostile input: on random robots of
the registry and of example-robot-data, from random configurations inside, at and beyond the
joint limits, toward random targets (reachable, unreachable, singular, huge, tiny), every
step is finite, never past a position or velocity limit (1e-9), quaternions and (cos, sin)
pairs stay unit (1e-12); every bad value given to the API is a ``WbikError``; every file
``wbik check`` accepts runs, and the rest are exit 2.

Example counts are small (a 2-core CI: a few seconds per property) and the runs derandomised
(the same examples every time, so a failure reproduces).
"""

from __future__ import annotations

import json

import numpy as np
import pinocchio as pin
import pytest
import yaml
from click.testing import CliRunner

hypothesis = pytest.importorskip("hypothesis")
from hypothesis import HealthCheck, assume, given, settings  # noqa: E402
from hypothesis import strategies as st  # noqa: E402

import wbik  # noqa: E402
from wbik.cli import main  # noqa: E402
from wbik.errors import WbikError  # noqa: E402

FEW = settings(max_examples=30, deadline=None, derandomize=True, database=None,
               suppress_health_check=[HealthCheck.too_slow,
                                      HealthCheck.function_scoped_fixture])

# registry entries (a planar arm, arms, a quadruped, an arm with continuous joints, a mobile
# base) and example-robot-data robots (no velocity limits, a free flyer without any limit, a
# humanoid with 35 dofs)
ROBOTS = ["planar3", "ur5", "panda", "solo12", "kinova", "tiago+base", "double_pendulum",
          "finger_edu", "hector", "quadruped", "simple_humanoid"]
_cache: dict = {}


def robot(name: str) -> wbik.Robot:
    if name not in _cache:
        _cache[name] = (wbik.load_robot("tiago", mobile_base=True) if name == "tiago+base"
                        else wbik.load_robot(name))
    return _cache[name]


def end_frame(r: wbik.Robot) -> str:
    """The end effector (the registry's role), else the last frame of the model."""
    return r.frames.get("end_effector") or r.frame_names[-1]


def start_configuration(r: wbik.Robot, rng: np.random.Generator, where: str) -> np.ndarray:
    q = r.random_configuration(rng)
    if r.floating_base:
        q[:3] = rng.uniform(-1, 1, 3)
        q[3:7] = pin.Quaternion(pin.exp3(rng.uniform(-3, 3, 3))).coeffs()
    idx, lo, hi = r.limited_q, r.lower, r.upper
    if len(idx) and where == "at":  # every limited joint on one of its limits
        q[idx] = np.where(rng.random(len(idx)) < 0.5, lo, hi)
    elif len(idx) and where == "beyond":  # some joints past their limits, by up to 0.5 rad
        past = rng.random(len(idx)) < 0.5
        out = rng.uniform(1e-9, 0.5, len(idx))
        q[idx] = np.where(past, np.where(rng.random(len(idx)) < 0.5, lo - out, hi + out), q[idx])
    return q


def target(r: wbik.Robot, conf: wbik.Configuration, frame: str, rng, kind: str) -> pin.SE3:
    here = conf.frame_pose(r.frame_id(frame))
    if kind == "reachable":  # where the frame is at another configuration
        other = wbik.Configuration(r, r.random_configuration(rng, conf.q))
        return other.frame_pose(r.frame_id(frame)).copy()
    if kind == "unreachable":
        return pin.SE3(pin.exp3(rng.uniform(-3, 3, 3)), here.translation + rng.uniform(3, 10, 3))
    if kind == "singular":  # the arm stretched: at the neutral (straight) posture, pushed out
        straight = wbik.Configuration(r, pin.neutral(r.model))
        T = straight.frame_pose(r.frame_id(frame))
        return pin.SE3(T.rotation, T.translation * 1.0001)
    if kind == "huge":
        return pin.SE3(np.eye(3), rng.choice([-1, 1], 3) * 10.0 ** rng.uniform(6, 9, 3))
    # tiny: a step of 1e-300 m and rad from where the frame is
    return pin.SE3(here.rotation @ pin.exp3(np.full(3, 1e-300)), here.translation + 1e-300)


@FEW
@given(name=st.sampled_from(ROBOTS), where=st.sampled_from(["inside", "at", "beyond"]),
       kind=st.sampled_from(["reachable", "unreachable", "singular", "huge", "tiny"]),
       solver=st.sampled_from(["weighted", "hierarchical", "classical", "proxsuite"]),
       dt=st.sampled_from([1e-3, 5e-3, 0.05]), seed=st.integers(0, 2**32 - 1))
def test_steps_are_finite_and_inside_every_limit(name, where, kind, solver, dt, seed):
    r = robot(name)
    rng = np.random.default_rng(seed)
    conf = wbik.Configuration(r, start_configuration(r, rng, where))
    frame = end_frame(r)
    hand = wbik.FrameTask(r, frame, orientation_weight=0.1, gain=0.5,
                          priority=0 if solver != "hierarchical" else 1)
    hand.set_target(target(r, conf, frame, rng, kind))
    posture = wbik.PostureTask(r, weight=1e-3, priority=2)
    stack = wbik.Stack(r.nv, [hand, posture],
                       [wbik.ConfigurationLimit(r), wbik.VelocityLimit(r)])
    if solver == "classical":
        s = wbik.ClassicalSolver(stack, 1e-3)
    elif solver == "hierarchical":
        s = wbik.HierarchicalSolver(stack)
    else:
        s = wbik.WeightedSolver(stack, "proxsuite" if solver == "proxsuite" else "daqp")
    vmax = r.velocity_limit * dt
    for _ in range(4):
        before = conf.q.copy()
        dq = s.solve(conf, dt)
        assert dq.shape == (r.nv,) and np.all(np.isfinite(dq))
        assert np.all(np.abs(dq) <= vmax + 1e-9), np.max(np.abs(dq) - vmax)
        q = conf.integrate(dq)
        assert np.all(np.isfinite(q))
        assert pin.isNormalized(r.model, q, 1e-12)  # quaternions, (cos, sin) pairs
        if len(r.limited_q):  # never past a limit, nor further past one it started past
            was = np.maximum(r.lower - before[r.limited_q], before[r.limited_q] - r.upper)
            now = np.maximum(r.lower - q[r.limited_q], q[r.limited_q] - r.upper)
            assert np.all(now <= np.maximum(was, 0.0) + 1e-9), np.max(now - np.maximum(was, 0))
        for value in hand.errors(conf).values():
            assert np.isfinite(value)


# ---- every bad value given to the API is a WbikError ----------------------------------------

JUNK = st.one_of(
    st.none(), st.booleans(), st.text(max_size=6),
    st.floats(allow_nan=True, allow_infinity=True, allow_subnormal=True),
    st.integers(min_value=-10**30, max_value=10**30),
    st.lists(st.floats(allow_nan=True, allow_infinity=True), max_size=7),
    st.lists(st.integers(-3, 3), max_size=7), st.lists(st.booleans(), max_size=4),
    st.lists(st.text(max_size=2), max_size=3),
    st.builds(lambda shape, v: np.full(shape, v),
              st.sampled_from([(), (3,), (4,), (6,), (3, 3), (4, 4), (2, 7)]),
              st.floats(allow_nan=True, allow_infinity=True)),
    st.tuples(st.lists(st.floats(), max_size=4), st.lists(st.floats(), max_size=5)),
    st.dictionaries(st.text(max_size=3), st.floats(), max_size=2),
)


def _calls(r: wbik.Robot):
    frame = end_frame(r)
    conf = wbik.Configuration(r)
    joint = r.joint_names[-1]
    return {
        "Configuration(q)": lambda v: wbik.Configuration(r, v).q,
        "integrate(v)": lambda v: wbik.Configuration(r).integrate(v),
        "integrate(dt)": lambda v: wbik.Configuration(r).integrate(np.full(r.nv, 0.01), v),
        "update(q)": lambda v: _updated(wbik.Configuration(r), v),
        "FrameTask weight": lambda v: wbik.FrameTask(r, frame, v).weight,
        "FrameTask gain": lambda v: wbik.FrameTask(r, frame, gain=v).gain,
        "FrameTask priority": lambda v: wbik.FrameTask(r, frame, priority=v).priority,
        "FrameTask target": lambda v: _set(wbik.FrameTask(r, frame), v).homogeneous,
        "PositionTask offset": lambda v: wbik.PositionTask(r, frame, v).offset,
        "PositionTask target": lambda v: _set(wbik.PositionTask(r, frame), v),
        "OrientationTask target": lambda v: _set(wbik.OrientationTask(r, frame), v),
        "VectorTask target": lambda v: _set(wbik.VectorTask(r, frame), v),
        "LookAtTask axis": lambda v: wbik.LookAtTask(r, frame, v).axis,
        "PostureTask target": lambda v: _set(wbik.PostureTask(r), v),
        "PostureTask weight": lambda v: wbik.PostureTask(r, weight=v).weight,
        "ComTask axes": lambda v: wbik.ComTask(r, axes=v).axes,
        "ComTask target": lambda v: _set(wbik.ComTask(r), v),
        "AlignmentTask target": lambda v: _set(wbik.AlignmentTask(r, frame), v),
        "DistanceTask target": lambda v: _set(wbik.DistanceTask(r, frame, r.frame_names[1]), v),
        "JointLimitTask margin": lambda v: wbik.JointLimitTask(r, v).margin,
        "JointCouplingTask coefficient": lambda v: wbik.JointCouplingTask(
            r, {joint: v}).coefficients,
        "JointCouplingTask offset": lambda v: wbik.JointCouplingTask(r, {joint: 1}, v).target,
        "JointCouplingTask mapping": lambda v: wbik.JointCouplingTask(r, v).coefficients,
        "DampingTask weight": lambda v: wbik.DampingTask(r, v).weight,
        "ClassicalSolver damping": lambda v: wbik.ClassicalSolver(
            wbik.Stack(r.nv, [wbik.PostureTask(r)]), v).solve(conf, 0.01),
        "evaluate(conf)": lambda v: wbik.PostureTask(r).evaluate(v)[0],
    }


def _updated(conf, q):
    conf.update(q)  # (None: the same q, updated again)
    return conf.q


def _set(task, value):
    task.set_target(value)
    return task.target


@settings(max_examples=300, deadline=None, derandomize=True, database=None)
@given(name=st.sampled_from(["ur5", "solo12", "planar3"]), call=st.integers(0, 10**6),
       value=JUNK)
def test_every_bad_value_is_a_wbik_error(name, call, value):
    calls = _calls(robot(name))
    key = sorted(calls)[call % len(calls)]
    try:
        result = calls[key](value)
    except WbikError as exc:
        assert len(str(exc)) < 1500
        return
    # accepted: then it holds only finite numbers (no NaN got through)
    arr = np.asarray(result, dtype=float) if not isinstance(result, list) else \
        np.array(result, dtype=float)
    assert np.all(np.isfinite(arr)), (key, value, result)


# ---- every file `wbik check` accepts runs; the rest are exit 2 ------------------------------

VALUE = st.one_of(
    st.floats(allow_nan=True, allow_infinity=True, allow_subnormal=True),
    st.floats(min_value=-2.0, max_value=2.0), st.floats(min_value=1e-4, max_value=1.0),
    st.integers(min_value=-10**20, max_value=10**20), st.integers(0, 3), st.booleans(),
    st.none(), st.text(max_size=4), st.lists(st.floats(min_value=-1, max_value=1), max_size=4),
)
VALID = {  # values in range, extreme ones included: they must run
    "dt": st.floats(1e-3, 0.05), "gain": st.floats(1e-3, 1.0),
    "position_weight": st.floats(0.0, 1e9), "priority": st.integers(0, 1_000_000),
    "x": st.floats(-1e9, 1e9), "rz": st.floats(-1e3, 1e3), "scale": st.floats(1e-9, 1e3),
    "margin": st.floats(0.0, 1.0), "radius": st.floats(1e-12, 1e6),
    "period": st.floats(1e-6, 1e6), "regularization": st.floats(0.0, 1e3),
    "damping": st.floats(0.0, 1e6)}
KEYS = sorted(VALID)
VALUES = st.sampled_from(KEYS).flatmap(
    lambda k: st.tuples(st.just(k), st.one_of(VALID[k], VALID[k], VALUE)))


def _stack_file(values: dict) -> dict:
    v = {"dt": 0.005, "gain": 0.5, "position_weight": 1.0, "priority": 0, "x": 0.1,
         "rz": 0.3, "scale": 1.0, "margin": 0.0, "radius": 0.05, "period": 1.0,
         "regularization": 1e-9, "damping": 1e-6, **values}
    return {
        "robot": "planar3", "dt": v["dt"], "duration": 0.05,
        "tasks": [
            {"type": "frame", "frame": "ee", "gain": v["gain"],
             "position_weight": v["position_weight"], "priority": v["priority"],
             "target": {"relative": True, "position": [v["x"], 0.0, 0.0],
                        "rotation_vector": [0.0, 0.0, v["rz"]]}},
            {"type": "position", "frame": "link2", "weight": 1e-3, "priority": 1,
             "motion": {"type": "circle", "radius": v["radius"], "period": v["period"]}},
            {"type": "posture", "weight": 1e-3, "priority": 2}],
        "constraints": {"velocity_limits": {"scale": v["scale"]},
                        "joint_limits": {"margin": v["margin"]}},
        "solver": {"type": values.get("solver", "weighted"),
                   "regularization": v["regularization"], "damping": v["damping"]},
    }


@settings(max_examples=40, deadline=None, derandomize=True, database=None,
          suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(pairs=st.lists(VALUES, min_size=1, max_size=4),
       solver=st.sampled_from(["weighted", "hierarchical", "classical"]))
def test_what_check_accepts_runs_and_the_rest_is_exit_2(tmp_path, pairs, solver):
    values = dict(pairs)
    path = tmp_path / "fuzz.yaml"
    path.write_text(yaml.safe_dump(_stack_file({**values, "solver": solver})))
    runner = CliRunner()
    checked = runner.invoke(main, ["check", str(path)])
    assert checked.exception is None or isinstance(checked.exception, SystemExit), (
        repr(checked.exception), path.read_text())
    assert checked.exit_code in (0, 2), checked.output
    if checked.exit_code == 2:
        assert "Traceback" not in checked.stderr and str(path) in checked.stderr
        return
    dt = values.get("dt", 0.005)
    assume(0.05 / dt <= 200)  # (a long run proves nothing more)
    summary = tmp_path / "s.json"
    ran = runner.invoke(main, ["run", str(path), "--quiet", "--summary", str(summary)])
    assert ran.exception is None or isinstance(ran.exception, SystemExit), repr(ran.exception)
    assert ran.exit_code == 0, (ran.output, path.read_text())

    def refuse(constant):
        raise AssertionError(f"{constant} in the summary")

    s = json.loads(summary.read_text(), parse_constant=refuse)
    assert s["limits"]["max_violation"] <= 1e-9
