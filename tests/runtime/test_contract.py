"""The safety filter's command contract (``hrcsafe.runtime.filter``), on any input.

``SafetyFilter.step`` never raises; its ``qdd`` is always ``nv`` finite float64 numbers; in
``qp`` mode the solution meets every bound and barrier row; the graded fallback meets its own
QP and every joint limit; the paper's fallback and ``brake`` never speed a joint up; ``stop``
exactly when the joint state is unusable.  A hypothesis property over random (often broken)
robot states, human states and nominal commands, a seeded sweep that reaches every mode, and
one named test per failure the filter must catch.
"""

from __future__ import annotations

import dataclasses
import json
import logging
import subprocess
import sys
import textwrap
from collections.abc import Callable
from typing import Any, NamedTuple

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from hrcsafe.control.barriers import BarrierRows, barrier_from_settings
from hrcsafe.control.nominal import (
    CartesianAcceleration,
    JointAcceleration,
    JointVelocity,
    PathTracker,
)
from hrcsafe.control.qp import QPProblem
from hrcsafe.control.solver import QPSolution
from hrcsafe.control.trajectory import CartesianPath
from hrcsafe.human.skeleton import default_skeleton
from hrcsafe.human.state import HumanState
from hrcsafe.robot.model import RobotKinematics, RobotModel
from hrcsafe.runtime.filter import CONTRACT_TOL, Command, SafetyFilter
from hrcsafe.settings import ControllerSettings, controller_settings

SK = default_skeleton()
J = SK.n_joints
NV = 6
MODES = {"qp", "fallback", "brake", "stop"}
R_DOWN = np.diag([1.0, -1.0, -1.0])
Q_HOME = np.array([0.0, -1.8, 1.8, -1.57, -1.57, 0.0])
#: How much faster than ``|qd| / period`` a fallback or brake command may be (rounding).
NEVER_FASTER_RTOL = 1e-12


# ----------------------------------------------------------------------------- fixtures


class Cell(NamedTuple):
    """A filter and the things a test needs to drive it."""

    filter: SafetyFilter
    settings: ControllerSettings
    tracker: PathTracker


def _cell(ur5: RobotModel, preset: str, **over: object) -> Cell:
    s = controller_settings(preset, dict(over))
    filt = SafetyFilter(ur5, s, [barrier_from_settings(ur5, SK, s)])
    path = CartesianPath([[0.4, -0.3, 0.3], [0.4, 0.3, 0.3]], R_DOWN, 0.5)
    return Cell(filt, s, PathTracker(path, s))


@pytest.fixture(scope="module")
def cells(ur5: RobotModel) -> list[Cell]:
    """The default preset (exponential barrier, 500 Hz), the paper's preset (its barrier, 25 Hz,
    beta clamped) and the default rates with the paper's barrier."""
    return [_cell(ur5, "default"), _cell(ur5, "paper"), _cell(ur5, "default", barrier="paper")]


@pytest.fixture(scope="module")
def home_kin(ur5: RobotModel) -> RobotKinematics:
    return ur5.kinematics(Q_HOME, np.zeros(NV))


# ----------------------------------------------------------------------- random inputs

# usable kinds are repeated: about half the cases reach the QP
Q_KINDS = (
    *("inside",) * 24,
    "edge",
    "slightly_beyond",
    "far_beyond",
    "huge",
    "nan",
    "inf",
    "short",
    "long",
    "column",
    "list",
    "float32",
    "int",
    "bool",
)
QD_KINDS = (
    *("small",) * 16,
    "zero",
    "within_beta",
    "some_at_rest",
    "fast",
    "nan",
    "inf",
    "huge",
    "short",
    "list",
    "float32",
    "int",
)
HUMAN_KINDS = (
    *("far",) * 12,
    *("near",) * 12,
    "approaching",
    "subset_valid",
    "nan_in_hidden_joint",
    "nan",
    "inf",
    "huge",
    "slightly_out_of_range",
    "shape_17x2",
    "shape_16",
    "quaternions_17x3",
    "jv_length_5",
    "jv_int",
    "jv_list",
    "float32",
    "stale",
    "invalid",
    "not_a_state",
    "numpy_bool_valid",
    "two_people",
    "stamp_nan",
)
INFLATION_KINDS = (*("none",) * 5, "positive", "zero", "negative", "nan", "wrong_length", "list")
NOMINAL_KINDS = (
    *("tracker",) * 6,
    *("joint_velocity",) * 4,
    *("joint_acceleration",) * 2,
    *("cartesian",) * 2,
    "joint_velocity_nan",
    "joint_velocity_inf",
    "joint_acceleration_nan",
    "joint_acceleration_huge",
    "cartesian_nan",
)
SCALE_KINDS = (*("one",) * 6, "random", "zero", "negative", "above_one", "nan")


def _q(rng: np.random.Generator, kind: str, ur5: RobotModel) -> object:
    lo, hi = ur5.q_lower, ur5.q_upper
    q = rng.uniform(np.maximum(lo, -3.0), np.minimum(hi, 3.0))
    j = int(rng.integers(NV))
    if kind == "edge":
        q[j] = (hi if rng.random() < 0.5 else lo)[j] + rng.normal(0.0, 1e-6)
    elif kind == "slightly_beyond":  # either side of the JOINT_STATE_TOL_RAD of 0.1 rad
        q[j] = hi[j] + rng.uniform(0.0, 0.2) if rng.random() < 0.5 else lo[j] - rng.uniform(0, 0.2)
    elif kind == "far_beyond":
        q[j] = hi[j] + rng.uniform(1.0, 100.0)
    elif kind == "huge":
        q[j] = 1e300 * rng.choice([-1.0, 1.0])
    elif kind == "nan":
        q[j] = np.nan
    elif kind == "inf":
        q[j] = np.inf * rng.choice([-1.0, 1.0])
    elif kind == "short":
        return q[:5]
    elif kind == "long":
        return np.append(q, 0.0)
    elif kind == "column":
        return q[:, None]
    elif kind == "list":
        return q.tolist()
    elif kind == "float32":
        return q.astype(np.float32)
    elif kind == "int":
        return rng.integers(-3, 4, NV)
    elif kind == "bool":
        return rng.random(NV) < 0.5
    return q


def _qd(rng: np.random.Generator, kind: str, ur5: RobotModel, beta: np.ndarray) -> object:
    qd = rng.normal(0.0, 0.3, NV)
    j = int(rng.integers(NV))
    if kind == "zero":
        return np.zeros(NV)
    if kind == "within_beta":
        return rng.uniform(-beta, beta)
    if kind == "some_at_rest":
        qd[rng.random(NV) < 0.5] = 0.0
    elif kind == "fast":  # either side of the JOINT_SPEED_FACTOR of 2
        return rng.uniform(-2.3, 2.3, NV) * ur5.qd_limit
    elif kind == "nan":
        qd[j] = np.nan
    elif kind == "inf":
        qd[j] = -np.inf
    elif kind == "huge":
        qd[j] = 1e300
    elif kind == "short":
        return qd[:4]
    elif kind == "list":
        return qd.tolist()
    elif kind == "float32":
        return qd.astype(np.float32)
    elif kind == "int":
        return rng.integers(-2, 3, NV)
    return qd


def person(
    center: np.ndarray,
    stamp: float = 0.0,
    velocity: np.ndarray | None = None,
    rng: np.random.Generator | None = None,
) -> HumanState:
    """A person standing at ``center`` (joints spread over 1.6 m of height), moving at
    ``velocity`` [m/s]."""
    pos = center + np.linspace([0.0, 0.0, -0.8], [0.0, 0.0, 0.8], J)
    if rng is not None:
        pos = pos + rng.normal(0.0, 0.05, pos.shape)
    vel = np.zeros((J, 3)) if velocity is None else np.tile(velocity, (J, 1))
    z = np.zeros((J, 3))
    quats = np.tile([1.0, 0.0, 0.0, 0.0], (J, 1))
    return HumanState(stamp, True, pos, vel, z.copy(), quats, z.copy(), z.copy(), np.ones(J, bool))


#: The array attributes of a HumanState (besides joint_valid and inflation).
ARRAYS = ("positions", "velocities", "accelerations", "quaternions", "omega", "alpha")


def _map(h: HumanState, names: tuple[str, ...], fn: Callable[[str, Any], Any]) -> HumanState:
    """``h`` with each attribute ``n`` of ``names`` replaced by ``fn(n, h.n)``."""
    return dataclasses.replace(h, **{n: fn(n, getattr(h, n)) for n in names})


def _human(
    rng: np.random.Generator,
    kind: str,
    inflation: str,
    t: float,
    kin: RobotKinematics,
    max_age: float,
) -> object:
    near = kin.capsule_b[int(rng.integers(kin.capsule_b.shape[0]))] + rng.normal(0.0, 0.35, 3)
    if kind == "far":
        d = rng.uniform(2.0, 10.0)
        ang = rng.uniform(0.0, 2 * np.pi)
        h = person(np.array([d * np.cos(ang), d * np.sin(ang), 0.8]), rng=rng)
    elif kind == "approaching":
        h = person(near, velocity=rng.normal(0.0, 1.5, 3), rng=rng)
    else:
        h = person(near, rng=rng)
    h = dataclasses.replace(
        h,
        stamp=t - rng.uniform(0.0, max_age),
        velocities=h.velocities + rng.normal(0.0, 0.3, (J, 3)),
        accelerations=rng.normal(0.0, 1.0, (J, 3)),
        omega=rng.normal(0.0, 1.0, (J, 3)),
        alpha=rng.normal(0.0, 3.0, (J, 3)),
    )
    j = int(rng.integers(J))
    field = str(rng.choice(["positions", "velocities", "accelerations", "omega", "alpha"]))

    def poke(value: float, joint: int = j, name: str = field) -> HumanState:
        a = getattr(h, name).copy()
        a[joint, int(rng.integers(3))] = value
        return dataclasses.replace(h, **{name: a})

    if kind == "subset_valid":
        jv = rng.random(J) < 0.6
        pos = h.positions.copy()
        pos[~jv] = np.nan  # values of hidden joints mean nothing
        h = dataclasses.replace(h, joint_valid=jv, positions=pos)
    elif kind == "nan_in_hidden_joint":
        h = poke(np.nan)
        jv = h.joint_valid.copy()
        jv[j] = False
        h = dataclasses.replace(h, joint_valid=jv)
    elif kind == "nan":
        h = poke(np.nan)
    elif kind == "inf":
        h = poke(np.inf)
    elif kind == "huge":
        h = poke(1e200 * rng.choice([-1.0, 1.0]))
    elif kind == "slightly_out_of_range":
        h = poke(float(rng.choice([60.0, 25.0, 2e3, 2e3, 2e5])))
    elif kind == "shape_17x2":
        h = dataclasses.replace(h, positions=h.positions[:, :2].copy())
    elif kind == "shape_16":
        h = _map(h, (*ARRAYS, "joint_valid"), lambda n, a: a[:16].copy())
    elif kind == "quaternions_17x3":
        h = dataclasses.replace(h, quaternions=h.quaternions[:, :3].copy())
    elif kind == "jv_length_5":
        h = dataclasses.replace(h, joint_valid=np.ones(5, bool))
    elif kind == "jv_int":
        h = dataclasses.replace(h, joint_valid=np.ones(J, dtype=np.int64))
    elif kind == "jv_list":
        h = dataclasses.replace(h, joint_valid=[True] * J)
    elif kind == "float32":
        h = _map(h, ARRAYS, lambda n, a: a.astype(np.float32))
    elif kind == "stale":
        h = dataclasses.replace(h, stamp=t - max_age * rng.uniform(1.01, 100.0))
    elif kind == "invalid":
        h = HumanState.invalid(t, J) if rng.random() < 0.5 else dataclasses.replace(h, valid=False)
    elif kind == "not_a_state":
        return rng.choice(np.array([None, "person", 3.0, {"positions": h.positions}], object))
    elif kind == "numpy_bool_valid":
        h = dataclasses.replace(h, valid=np.True_)
    elif kind == "two_people":
        other = person(near + rng.normal(0.0, 1.0, 3), stamp=h.stamp)
        h = _map(h, (*ARRAYS, "joint_valid"), lambda n, a: np.concatenate([a, getattr(other, n)]))
    elif kind == "stamp_nan":
        h = dataclasses.replace(h, stamp=np.nan)
    n = h.positions.shape[0]
    if inflation == "positive":
        h = dataclasses.replace(h, inflation=rng.uniform(0.0, 0.5, n))
    elif inflation == "zero":
        h = dataclasses.replace(h, inflation=np.zeros(n))
    elif inflation == "negative":
        h = dataclasses.replace(h, inflation=rng.uniform(-0.3, 0.0, n))
    elif inflation == "nan":
        h = dataclasses.replace(h, inflation=np.full(n, np.nan))
    elif inflation == "wrong_length":
        h = dataclasses.replace(h, inflation=np.zeros(3))
    elif inflation == "list":
        h = dataclasses.replace(h, inflation=[0.1] * n)
    return h


def _nominal(rng: np.random.Generator, kind: str, tracker: PathTracker) -> object:
    if kind == "tracker":
        return tracker
    if kind == "joint_velocity":
        return JointVelocity(rng.uniform(-3.0, 3.0, NV))
    if kind == "joint_acceleration":
        return JointAcceleration(rng.normal(0.0, 20.0, NV))
    if kind == "cartesian":
        return CartesianAcceleration(rng.normal(0.0, 5.0, NV))
    bad = rng.normal(0.0, 1.0, NV)
    bad[rng.random(NV) < 0.5] = {"nan": np.nan, "inf": np.inf, "huge": 1e300}[kind.split("_")[-1]]
    if kind.startswith("joint_velocity"):
        return JointVelocity(bad)
    if kind.startswith("joint_acceleration"):
        return JointAcceleration(bad)
    return CartesianAcceleration(bad)


def _scale(rng: np.random.Generator, kind: str) -> float:
    return {
        "one": 1.0,
        "random": float(rng.uniform(0.0, 1.0)),
        "zero": 0.0,
        "negative": -0.5,
        "above_one": 1.5,
        "nan": float("nan"),
    }[kind]


class Case(NamedTuple):
    t: float
    q: object
    qd: object
    human: object
    nominal: object
    scale: float


def _case(
    rng: np.random.Generator,
    cell: Cell,
    ur5: RobotModel,
    kin: RobotKinematics,
    kinds: tuple[str, str, str, str, str, str],
) -> Case:
    qk, qdk, hk, ik, nk, sk = kinds
    t = float(rng.uniform(0.0, 20.0))
    return Case(
        t,
        _q(rng, qk, ur5),
        _qd(rng, qdk, ur5, cell.filter.beta),
        _human(rng, hk, ik, t, kin, cell.settings.max_human_age_s),
        _nominal(rng, nk, cell.tracker),
        _scale(rng, sk),
    )


# ------------------------------------------------------------------------ the contract


def _stop_speed(d: np.ndarray, a: float, T: float) -> np.ndarray:
    with np.errstate(invalid="ignore", divide="ignore"):
        v = 2.0 * d / (T + np.sqrt(T * T + 2.0 * d / a))
    return np.where(d <= 0.0, 0.0, v)


def _within_joint_limits(filt, s, q, qd, qdd) -> None:
    """alpha, beta and the position limits with braking distance, on their own."""
    dt = s.qp_dt
    tol = CONTRACT_TOL
    assert np.all(np.abs(qdd) <= s.alpha + tol)
    v = qd + qdd * dt
    assert np.all(np.abs(v) <= filt.beta + tol * dt + 1e-12), (v, filt.beta)
    a = s.alpha
    up_ok = (v <= _stop_speed(filt.robot.q_upper - q, a, dt) + tol * dt + 1e-12) | (qdd <= -a + tol)
    down_ok = (-v <= _stop_speed(q - filt.robot.q_lower, a, dt) + tol * dt + 1e-12) | (
        qdd >= a - tol
    )
    assert np.all(up_ok) and np.all(down_ok), (q, qd, qdd)


def check_contract(cell: Cell, c: Case, cmd: Command, counts_before: tuple[int, ...]) -> None:
    """Every clause of the command contract for the command ``cmd`` of the case ``c``."""
    filt, s = cell.filter, cell.settings
    assert isinstance(cmd, Command)
    qdd = cmd.qdd
    assert isinstance(qdd, np.ndarray) and qdd.dtype == np.float64 and qdd.shape == (NV,)
    assert np.isfinite(qdd).all()
    assert cmd.mode in MODES
    assert np.isfinite(cmd.cycle_us) and cmd.cycle_us >= 0.0
    fb, br, st_, err, cv = counts_before
    after = (filt.fallback_steps, filt.brake_steps, filt.stop_steps)
    assert after == (
        fb + (cmd.mode == "fallback"),
        br + (cmd.mode == "brake"),
        st_ + (cmd.mode == "stop"),
    )
    assert filt.errors in (err, err + 1) and (filt.errors == err or cmd.mode == "brake")
    assert filt.contract_violations in (cv, cv + 1)
    assert filt.contract_violations == cv or cmd.mode == "fallback"

    why = filt.joint_state_problem(c.q, c.qd)
    assert (cmd.mode == "stop") == bool(why), (cmd.mode, why, cmd.reason)
    if why:
        np.testing.assert_array_equal(qdd, 0.0)
        assert cmd.reason == why and cmd.kinematics is None and cmd.problem is None
        return
    q = np.asarray(c.q, dtype=float)
    qd = np.asarray(c.qd, dtype=float)
    usable, human_why = filt.human_problem(c.t, c.human)
    if usable is None or not (0.0 <= c.scale <= 1.0):
        assert cmd.mode == "brake", (cmd.mode, human_why, cmd.reason)
    if cmd.mode == "qp":
        assert cmd.reason == "" and cmd.solution is not None and cmd.solution.ok
        p = cmd.problem
        assert isinstance(p, QPProblem)
        tol = CONTRACT_TOL
        # the bounds and every barrier row of the problem
        assert np.all(p.lb - tol <= qdd) and np.all(qdd <= p.ub + tol), (p.lb, qdd, p.ub)
        if p.m:
            assert np.all(p.A @ qdd <= p.upper + tol), p.A @ qdd - p.upper
        # the problem's rows are the barriers' rows
        n_rows = sum(r.n for r in cmd.rows)
        assert p.m == n_rows
        if n_rows:
            np.testing.assert_array_equal(p.A, np.vstack([r.A for r in cmd.rows if r.n]))
            np.testing.assert_array_equal(p.upper, np.concatenate([r.upper for r in cmd.rows]))
        _within_joint_limits(filt, s, q, qd, qdd)
    elif cmd.mode == "fallback" and cmd.reason.endswith(": graded"):
        # the graded solution (derivations 2d): its own QP met, every joint limit met
        assert cmd.solution is not None and cmd.solution.ok
        p = cmd.problem
        assert isinstance(p, QPProblem) and p.n == NV + p.m
        x = cmd.solution.x
        np.testing.assert_array_equal(x[:NV], qdd)
        tol = CONTRACT_TOL
        assert np.all(p.lb - tol <= x) and np.all(x <= p.ub + tol)
        assert np.all(p.A @ x <= p.upper + tol)
        _within_joint_limits(filt, s, q, qd, qdd)
    else:
        assert cmd.reason
        # never faster: against the velocity, at most stopping it within one period
        assert np.all(qdd * qd <= 0.0), (qd, qdd)
        assert np.all(np.abs(qdd) <= np.abs(qd) / s.period * (1 + NEVER_FASTER_RTOL)), (qd, qdd)
        assert np.all(qdd[qd == 0.0] == 0.0)
        if cmd.mode == "brake":
            assert cmd.problem is None and cmd.solution is None and cmd.rows == ()
        else:
            assert cmd.problem is not None


def _counts(filt: SafetyFilter) -> tuple[int, ...]:
    return (
        filt.fallback_steps,
        filt.brake_steps,
        filt.stop_steps,
        filt.errors,
        filt.contract_violations,
    )


def _run_case(cell: Cell, c: Case) -> Command:
    before = _counts(cell.filter)
    cmd = cell.filter.step(c.t, c.q, c.qd, c.human, c.nominal, speed_scale=c.scale)
    check_contract(cell, c, cmd, before)
    return cmd


@pytest.fixture(autouse=True)
def _quiet_filter_log():
    """The filter logs every exception it catches with a traceback: thousands here."""
    logger = logging.getLogger("hrcsafe.runtime")
    level = logger.level
    logger.setLevel(logging.CRITICAL)
    yield
    logger.setLevel(level)


# ------------------------------------------------------------------- the property test


@settings(max_examples=250, deadline=None, database=None)
@given(
    seed=st.integers(0, 2**32 - 1),
    which=st.integers(0, 2),
    kinds=st.tuples(
        st.sampled_from(Q_KINDS),
        st.sampled_from(QD_KINDS),
        st.sampled_from(HUMAN_KINDS),
        st.sampled_from(INFLATION_KINDS),
        st.sampled_from(NOMINAL_KINDS),
        st.sampled_from(SCALE_KINDS),
    ),
)
def test_step_meets_the_command_contract_on_any_input(
    cells: list[Cell],
    ur5: RobotModel,
    home_kin: RobotKinematics,
    seed: int,
    which: int,
    kinds: tuple[str, str, str, str, str, str],
) -> None:
    cell = cells[which]
    c = _case(np.random.default_rng(seed), cell, ur5, home_kin, kinds)
    _run_case(cell, c)


def test_a_seeded_sweep_meets_the_contract_in_every_mode(
    cells: list[Cell], ur5: RobotModel, home_kin: RobotKinematics
) -> None:
    """The same contract over 3000 seeded cases, and every mode occurs often (so every branch
    of the contract was exercised, whatever hypothesis happened to draw)."""
    rng = np.random.default_rng(2020)
    modes: dict[str, int] = dict.fromkeys(MODES, 0)
    for _ in range(3000):
        cell = cells[int(rng.integers(len(cells)))]
        kinds = tuple(
            str(rng.choice(k))
            for k in (Q_KINDS, QD_KINDS, HUMAN_KINDS, INFLATION_KINDS, NOMINAL_KINDS, SCALE_KINDS)
        )
        cmd = _run_case(cell, _case(rng, cell, ur5, home_kin, kinds))
        modes[cmd.mode] += 1
    assert all(n >= 100 for n in modes.values()), modes


# ----------------------------------------------------------------------- named cases


@pytest.fixture()
def cell(ur5: RobotModel) -> Cell:
    """A fresh default filter (its counters start at 0)."""
    return _cell(ur5, "default")


def _near_person(kin: RobotKinematics, stamp: float = 0.0) -> HumanState:
    """A person 0.5 m from the tool, walking toward it at 1 m/s: the barrier row binds."""
    return person(
        kin.capsule_b[5] + np.array([0.0, 0.5, 0.0]), stamp, velocity=np.array([0.0, -1.0, 0.0])
    )


FAR = np.array([3.0, 3.0, 0.8])
QD = np.array([0.4, -0.3, 0.2, 0.0, 0.3, -0.5])


def test_an_absurd_human_velocity_brakes_out_of_range(cell: Cell) -> None:
    h = person(FAR)
    vel = h.velocities.copy()
    vel[3, 1] = 1e200  # finite, but no person moves at 1e200 m/s
    bad = dataclasses.replace(h, velocities=vel)
    for k in range(3):
        now = dataclasses.replace(bad, stamp=0.01 * k)
        out = cell.filter.step(0.01 * k, Q_HOME, QD, now, JointVelocity(QD))
        assert out.mode == "brake"
        assert "out of range" in out.reason
        assert np.all(out.qdd * QD <= 0.0)
    # the same value in a joint marked invalid is not a measurement: the cycle goes on
    jv = h.joint_valid.copy()
    jv[3] = False
    hidden = dataclasses.replace(bad, joint_valid=jv, stamp=0.1)
    assert cell.filter.step(0.1, Q_HOME, QD, hidden, JointVelocity(QD)).mode == "qp"


def test_a_nan_joint_speed_stops_the_robot(cell: Cell) -> None:
    qd = QD.copy()
    qd[2] = np.nan
    out = cell.filter.step(0.0, Q_HOME, qd, person(FAR), cell.tracker)
    assert out.mode == "stop"
    assert "qd is not finite" in out.reason
    np.testing.assert_array_equal(out.qdd, 0.0)
    assert out.qdd.shape == (NV,) and cell.filter.stop_steps == 1 and cell.filter.errors == 0


def test_a_nan_joint_position_stops_the_robot(cell: Cell) -> None:
    q = Q_HOME.copy()
    q[0] = np.nan
    out = cell.filter.step(0.0, q, QD, person(FAR), cell.tracker)
    assert out.mode == "stop" and "q is not finite" in out.reason
    np.testing.assert_array_equal(out.qdd, 0.0)
    # a usable state afterwards: normal operation
    assert cell.filter.step(0.0, Q_HOME, QD, person(FAR), JointVelocity(QD)).mode == "qp"


def test_human_positions_of_the_wrong_shape_brake_as_malformed(cell: Cell) -> None:
    h = person(FAR)
    bad = dataclasses.replace(h, positions=h.positions[:, :2].copy())
    assert bad.positions.shape == (17, 2)
    out = cell.filter.step(0.0, Q_HOME, QD, bad, JointVelocity(QD))
    assert out.mode == "brake" and "malformed" in out.reason
    assert cell.filter.errors == 0  # refused, not crashed


def test_joint_valid_of_the_wrong_length_brakes(cell: Cell) -> None:
    bad = dataclasses.replace(person(FAR), joint_valid=np.ones(5, bool))
    out = cell.filter.step(0.0, Q_HOME, QD, bad, JointVelocity(QD))
    assert out.mode == "brake" and "malformed" in out.reason
    assert cell.filter.errors == 0


def _float32_exact(h: HumanState) -> HumanState:
    """``h`` with every value rounded to float32 (and kept as float64)."""
    return _map(h, ARRAYS, lambda n, a: a.astype(np.float32).astype(np.float64))


def _as_float32(h: HumanState) -> HumanState:
    return _map(h, ARRAYS, lambda n, a: a.astype(np.float32))


def test_a_float32_human_state_gives_the_float64_command(
    cell: Cell, home_kin: RobotKinematics
) -> None:
    h64 = _float32_exact(_near_person(home_kin))
    h32 = _as_float32(h64)
    assert h32.positions.dtype == np.float32
    a = cell.filter.step(0.0, Q_HOME, QD, h64, JointVelocity(QD))
    b = cell.filter.step(0.0, Q_HOME, QD, h32, JointVelocity(QD))
    assert a.mode == b.mode and a.mode in ("qp", "fallback")
    assert a.solution is not None and (a.solution.active_rows.any() or a.mode == "fallback")
    np.testing.assert_allclose(b.qdd, a.qdd, rtol=0.0, atol=1e-9)
    np.testing.assert_allclose(b.rows[0].h, a.rows[0].h, rtol=0.0, atol=1e-9)


class _RaisingBarrier:
    name = "raising"

    def rows(self, kin: RobotKinematics, human: HumanState) -> BarrierRows:
        raise RuntimeError("the barrier stub failed")


def test_an_exception_in_a_barrier_brakes_and_is_counted(ur5: RobotModel) -> None:
    s = controller_settings("default")
    filt = SafetyFilter(ur5, s, [_RaisingBarrier()])
    out = filt.step(0.0, Q_HOME, QD, person(FAR), JointVelocity(QD))
    assert out.mode == "brake"
    assert filt.errors == 1 and filt.brake_steps == 1
    assert "RuntimeError" in out.reason and "the barrier stub failed" in out.reason
    assert np.all(out.qdd * QD <= 0.0) and np.isfinite(out.qdd).all()
    assert out.kinematics is not None  # the exception came after the kinematics


class _StubSolver:
    """A solver that claims success with a solution ``max_violation`` off its constraints."""

    name = "stub"

    def __init__(self, max_violation: float, status: str = "optimal") -> None:
        self.max_violation = max_violation
        self.status = status
        self.calls = 0

    def solve(self, problem: QPProblem) -> QPSolution:
        self.calls += 1
        n, m = problem.n, problem.m
        return QPSolution(
            self.status,  # type: ignore[arg-type]
            np.full(n, 0.5),
            np.zeros(n + m),
            np.zeros(n, bool),
            np.zeros(m, bool),
            self.max_violation,
            0.0,
            1.0,
            1,
            self.name,
        )


def test_a_solution_that_breaks_the_contract_falls_back(cell: Cell) -> None:
    filt = cell.filter
    filt.solver = _StubSolver(1.0)  # type: ignore[assignment]
    out = filt.step(0.0, Q_HOME, QD, person(FAR), JointVelocity(QD))
    assert filt.solver.calls == 1  # type: ignore[attr-defined]
    assert out.mode == "fallback" and filt.contract_violations == 1
    assert "command contract" in out.reason
    assert not np.allclose(out.qdd, 0.5)  # the solution was not sent
    assert np.all(out.qdd * QD <= 0.0)
    # a solution within CONTRACT_TOL is accepted, one just beyond is not
    filt.solver = _StubSolver(0.5 * CONTRACT_TOL)  # type: ignore[assignment]
    out = filt.step(0.0, Q_HOME, QD, person(FAR), JointVelocity(QD))
    assert out.mode == "qp" and filt.contract_violations == 1
    np.testing.assert_array_equal(out.qdd, 0.5)
    filt.solver = _StubSolver(2.0 * CONTRACT_TOL)  # type: ignore[assignment]
    assert filt.step(0.0, Q_HOME, QD, person(FAR), JointVelocity(QD)).mode == "fallback"
    assert filt.contract_violations == 2
    # an infeasible QP is a fallback, not a contract violation
    filt.solver = _StubSolver(np.inf, status="infeasible")  # type: ignore[assignment]
    out = filt.step(0.0, Q_HOME, QD, person(FAR), JointVelocity(QD))
    assert out.mode == "fallback" and out.reason == "QP infeasible"
    assert filt.contract_violations == 2


def test_a_stale_human_state_brakes(cell: Cell) -> None:
    age = cell.settings.max_human_age_s
    t = 5.0
    h = person(FAR, stamp=t - 1.01 * age)
    out = cell.filter.step(t, Q_HOME, QD, h, JointVelocity(QD))
    assert out.mode == "brake" and "stale" in out.reason
    fresh = dataclasses.replace(h, stamp=t - 0.99 * age)
    assert cell.filter.step(t, Q_HOME, QD, fresh, JointVelocity(QD)).mode == "qp"


def test_the_papers_beta_is_clamped_to_the_arms_speed_limits(
    ur5: RobotModel, caplog: pytest.LogCaptureFixture
) -> None:
    s = controller_settings("paper")
    assert s.beta == 8.0 and np.all(ur5.qd_limit < 8.0)
    with caplog.at_level(logging.WARNING, logger="hrcsafe.runtime"):
        filt = SafetyFilter(ur5, s, [barrier_from_settings(ur5, SK, s)])
    np.testing.assert_array_equal(filt.beta, np.minimum(8.0, ur5.qd_limit))
    warned = [r for r in caplog.records if r.levelno == logging.WARNING]
    assert len(warned) == 1 and "exceeds the speed limit" in warned[0].getMessage()
    # the clamped beta is the one the QP keeps: a joint at its speed limit may not go faster
    qd = ur5.qd_limit.copy()
    out = filt.step(0.0, Q_HOME, qd, person(FAR), JointAcceleration(np.full(NV, 100.0)))
    assert out.mode == "qp"
    assert np.all(qd + out.qdd * s.qp_dt <= ur5.qd_limit + 1e-9)
    # a beta within the limits: no warning, no clamping
    caplog.clear()
    with caplog.at_level(logging.WARNING, logger="hrcsafe.runtime"):
        d = SafetyFilter(ur5, controller_settings("default"))
    assert not caplog.records
    np.testing.assert_array_equal(d.beta, 3.0)


# ----------------------------------------------------- defects found by these tests, fixed


def test_a_float32_human_state_keeps_its_inflation(cell: Cell, home_kin: RobotKinematics) -> None:
    h64 = dataclasses.replace(_float32_exact(_near_person(home_kin)), inflation=np.full(J, 0.1))
    a = cell.filter.step(0.0, Q_HOME, QD, h64, JointVelocity(QD))
    b = cell.filter.step(0.0, Q_HOME, QD, _as_float32(h64), JointVelocity(QD))
    assert a.mode == b.mode
    np.testing.assert_allclose(b.rows[0].h, a.rows[0].h, rtol=0.0, atol=1e-9)
    np.testing.assert_allclose(b.qdd, a.qdd, rtol=0.0, atol=1e-9)


def test_a_negative_inflation_never_shrinks_the_person(
    cell: Cell, home_kin: RobotKinematics
) -> None:
    h = _near_person(home_kin)
    h_zero = dataclasses.replace(h, inflation=np.zeros(J))
    h_neg = dataclasses.replace(h, inflation=np.full(J, -0.2))
    zero = cell.filter.step(0.0, Q_HOME, QD, h_zero, JointVelocity(QD))
    neg = cell.filter.step(0.0, Q_HOME, QD, h_neg, JointVelocity(QD))
    # refused, or at most as close as with no inflation
    assert neg.mode == "brake" or np.all(neg.rows[0].h <= zero.rows[0].h + 1e-12)


def test_a_human_state_from_the_future_is_refused(cell: Cell) -> None:
    out = cell.filter.step(1.0, Q_HOME, QD, person(FAR, stamp=11.0), JointVelocity(QD))
    assert out.mode == "brake"


_WRONG_LENGTH_NOMINALS = textwrap.dedent(
    """
    import json, logging
    import numpy as np
    logging.disable(logging.CRITICAL)
    from hrcsafe.control.barriers import barrier_from_settings
    from hrcsafe.control.nominal import CartesianAcceleration, JointAcceleration, JointVelocity
    from hrcsafe.human.skeleton import default_skeleton
    from hrcsafe.human.state import HumanState
    from hrcsafe.robot.model import RobotModel
    from hrcsafe.runtime.filter import SafetyFilter
    from hrcsafe.settings import controller_settings
    ur5, sk = RobotModel.load("ur5"), default_skeleton()
    s = controller_settings("default")
    f = SafetyFilter(ur5, s, [barrier_from_settings(ur5, sk, s)])
    J = sk.n_joints
    z = np.zeros((J, 3))
    pos = np.array([3.0, 3.0, 0.0]) + np.linspace([0, 0, 0], [0, 0, 1.6], J)
    far = HumanState(0.0, True, pos, z, z, np.tile([1.0, 0, 0, 0], (J, 1)), z, z,
                     np.ones(J, bool))
    q = np.array([0.0, -1.8, 1.8, -1.57, -1.57, 0.0])
    out = []
    for nominal in (JointAcceleration(np.ones(5)), JointAcceleration(np.ones(7)),
                    JointAcceleration(np.ones(1)), JointVelocity(np.ones((1, 6))),
                    CartesianAcceleration(np.ones(3))):
        cmd = f.step(0.0, q, np.zeros(6), far, nominal)
        out.append([cmd.mode, list(cmd.qdd.shape)])
    print(json.dumps(out))
    """
)


@pytest.mark.slow
def test_a_nominal_command_of_the_wrong_length_brakes() -> None:
    """Run in a child process: the defect corrupts the heap."""
    run = subprocess.run(
        [sys.executable, "-c", _WRONG_LENGTH_NOMINALS],
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert run.returncode == 0, run.stderr[-2000:]
    for mode, shape in json.loads(run.stdout.strip().splitlines()[-1]):
        assert mode == "brake" and shape == [NV]


def test_a_robot_braking_on_and_off_warns_at_most_once_a_second(
    cell: Cell, caplog: pytest.LogCaptureFixture
) -> None:
    """Mode changes are warnings at most once per MODE_WARNING_PERIOD_S (with the count of the
    ones in between), not a line per change from inside the cycle."""
    from hrcsafe.runtime.filter import MODE_WARNING_PERIOD_S

    J = SK.n_joints
    with caplog.at_level(logging.WARNING, logger="hrcsafe.runtime"):
        t = 0.0
        for k in range(200):  # 0.4 s of brake / qp every other cycle
            t = 0.002 * k
            h = HumanState.invalid(t, J, "lost") if k % 2 else person(FAR, stamp=t)
            cell.filter.step(t, Q_HOME, QD, h, JointVelocity(QD))
        warned = [r.getMessage() for r in caplog.records if r.levelno == logging.WARNING]
        assert len(warned) == 1 and "brake" in warned[0]
        t_next = MODE_WARNING_PERIOD_S + 0.01
        cell.filter.step(t_next, Q_HOME, QD, person(FAR, stamp=t_next), JointVelocity(QD))
        cell.filter.step(t_next, Q_HOME, QD, HumanState.invalid(t_next, J), JointVelocity(QD))
    warned = [r.getMessage() for r in caplog.records if r.levelno == logging.WARNING]
    assert len(warned) == 2 and "more mode changes since the last message" in warned[1]
