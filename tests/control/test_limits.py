"""The joint limits of the safety QP (eq. 17 and the position limits with braking distance):
the compiled bounds against their NumPy reference form, the box never empty while the speed is
within beta, a joint pushed into its limit stops before it, constructor validation."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from hrcsafe.control.limits import AccelerationLimit, JointLimits, PositionLimit, VelocityLimit
from hrcsafe.control.qp import assemble, joint_cost
from hrcsafe.control.solver import make_solver
from hrcsafe.errors import ConfigError

#: The compiled bounds against the reference form (same operations: agreement to rounding).
TOL = 1e-12
#: How far a joint may end beyond its position limit in the closed loop [rad].
POSITION_TOL = 1e-9

INF = math.inf


# ----------------------------------------------------------------------- the reference form


def stop_speed_ref(d: np.ndarray, a: float, T: float) -> np.ndarray:
    """The largest speed after a step ``T`` from which a joint ``d`` from its limit still stops
    before it braking at ``a``: ``v T + v^2/(2a) <= d``, i.e.
    ``v_max(d) = 2d / (T + sqrt(T^2 + 2d/a))`` (0 for ``d <= 0``, inf for ``d = inf``)."""
    d = np.asarray(d, dtype=float)
    with np.errstate(invalid="ignore", divide="ignore"):
        v = 2.0 * d / (T + np.sqrt(T * T + 2.0 * d / a))
    return np.where(d <= 0.0, 0.0, np.where(np.isinf(d), INF, v))


def bounds_ref(
    q: np.ndarray,
    qd: np.ndarray,
    alpha: float,
    beta: np.ndarray,
    lo: np.ndarray,
    hi: np.ndarray,
    a: float,
    T: float,
) -> tuple[np.ndarray, np.ndarray]:
    """The joint bounds in NumPy: acceleration ``|qdd| <= alpha``, velocity
    ``|qd + qdd T| <= beta``, position ``qdd <= max((v_max(hi - q) - qd)/T, -b)`` and the
    mirror ``qdd >= min((-v_max(q - lo) - qd)/T, b)``, ``b = min(a, alpha)``."""
    b = min(a, alpha)
    with np.errstate(invalid="ignore"):
        p_hi = np.maximum((stop_speed_ref(hi - q, a, T) - qd) / T, -b)
        p_lo = np.minimum((-stop_speed_ref(q - lo, a, T) - qd) / T, b)
        ub = np.minimum(np.minimum(alpha, (beta - qd) / T), p_hi)
        lb = np.maximum(np.maximum(-alpha, (-beta - qd) / T), p_lo)
    return lb, ub


def _random_limits(rng: np.random.Generator, n: int) -> dict:
    """Random limits, some of them infinite."""
    alpha = float(rng.choice([rng.uniform(0.1, 50.0), INF], p=[0.8, 0.2]))
    beta = rng.uniform(0.1, 5.0, n)
    beta[rng.random(n) < 0.2] = INF
    lo = rng.uniform(-4.0, 0.0, n)
    hi = lo + rng.uniform(0.0, 6.0, n)
    lo[rng.random(n) < 0.2] = -INF
    hi[rng.random(n) < 0.2] = INF
    a = float(rng.choice([alpha, rng.uniform(0.1, 50.0), INF]))
    return {"alpha": alpha, "beta": beta, "lo": lo, "hi": hi, "a": a}


def _random_state(rng: np.random.Generator, lim: dict, n: int) -> tuple[np.ndarray, np.ndarray]:
    """Positions inside, at and beyond the limits; speeds small to absurd."""
    lo = np.where(np.isfinite(lim["lo"]), lim["lo"], -5.0)
    hi = np.where(np.isfinite(lim["hi"]), lim["hi"], 5.0)
    q = rng.uniform(lo - 0.5, hi + 0.5)
    at = rng.random(n)
    q = np.where(at < 0.1, lo, np.where(at < 0.2, hi, q))
    qd = rng.normal(0.0, 1.0, n) * 10.0 ** rng.uniform(-3, 2, n)
    qd[rng.random(n) < 0.1] = 0.0
    return q, qd


# ----------------------------------------------------------------- compiled == reference


@pytest.mark.parametrize("seed", range(40))
def test_joint_limits_equal_the_reference_form(seed: int) -> None:
    rng = np.random.default_rng(seed)
    n = 6
    lim = _random_limits(rng, n)
    T = float(rng.uniform(1e-3, 0.05))
    stop = None if rng.random() < 0.3 else lim["a"]
    a = lim["alpha"] if stop is None else stop
    jl = JointLimits(lim["alpha"], lim["beta"], lim["lo"], lim["hi"], stop_deceleration=stop)
    for _ in range(20):
        q, qd = _random_state(rng, lim, n)
        lb, ub = jl.bounds(q, qd, T)
        lb_ref, ub_ref = bounds_ref(q, qd, lim["alpha"], lim["beta"], lim["lo"], lim["hi"], a, T)
        assert lb.shape == ub.shape == (n,)
        np.testing.assert_allclose(lb, lb_ref, rtol=TOL, atol=TOL)
        np.testing.assert_allclose(ub, ub_ref, rtol=TOL, atol=TOL)


def test_a_scalar_beta_and_no_position_limits_broadcast_to_every_joint() -> None:
    rng = np.random.default_rng(7)
    jl = JointLimits(4.0, 2.0)
    for n in (1, 6, 7):  # any number of joints
        q, qd = rng.uniform(-10, 10, n), rng.uniform(-3, 3, n)
        lb, ub = jl.bounds(q, qd, 0.01)
        lb_ref, ub_ref = bounds_ref(
            q, qd, 4.0, np.full(n, 2.0), np.full(n, -INF), np.full(n, INF), 4.0, 0.01
        )
        np.testing.assert_allclose(lb, lb_ref, rtol=TOL, atol=TOL)
        np.testing.assert_allclose(ub, ub_ref, rtol=TOL, atol=TOL)


@pytest.mark.parametrize("seed", range(10))
def test_the_single_limits_are_the_reference_with_the_others_infinite(seed: int) -> None:
    rng = np.random.default_rng(100 + seed)
    n = 6
    T = float(rng.uniform(1e-3, 0.05))
    alpha = float(rng.uniform(0.5, 30.0))
    beta = rng.uniform(0.2, 4.0, n)
    lo = rng.uniform(-3.0, 0.0, n)
    hi = lo + rng.uniform(0.0, 4.0, n)
    a = float(rng.uniform(0.5, 30.0))
    none_lo, none_hi = np.full(n, -INF), np.full(n, INF)
    lims = {
        "acceleration": (AccelerationLimit(alpha), (alpha, np.full(n, INF), none_lo, none_hi, INF)),
        "velocity": (VelocityLimit(beta), (INF, beta, none_lo, none_hi, INF)),
        "position": (PositionLimit(lo, hi, a), (INF, np.full(n, INF), lo, hi, a)),
    }
    for name, (lim, (al, be, lo_, hi_, a_)) in lims.items():
        assert lim.name == name
        for _ in range(20):
            q = rng.uniform(lo - 0.3, hi + 0.3)
            qd = rng.normal(0.0, 2.0, n)
            lb, ub = lim.bounds(q, qd, T)
            lb_ref, ub_ref = bounds_ref(q, qd, al, be, lo_, hi_, a_, T)
            np.testing.assert_allclose(lb, lb_ref, rtol=TOL, atol=TOL)
            np.testing.assert_allclose(ub, ub_ref, rtol=TOL, atol=TOL)
    # the closed forms of the first two
    q, qd = rng.uniform(-1, 1, n), rng.normal(0.0, 2.0, n)
    lb, ub = AccelerationLimit(alpha).bounds(q, qd, T)
    np.testing.assert_array_equal(lb, -alpha)
    np.testing.assert_array_equal(ub, alpha)
    lb, ub = VelocityLimit(beta).bounds(q, qd, T)
    np.testing.assert_allclose(lb, (-beta - qd) / T, rtol=TOL)
    np.testing.assert_allclose(ub, (beta - qd) / T, rtol=TOL)


def test_position_bound_examples() -> None:
    """Hand-checked values: a joint at rest far from its limits is free; one at its upper limit
    may not move up; one beyond it moving on brakes at ``a``; nan propagates."""
    T, a = 0.01, 2.0
    lim = PositionLimit([-1.0], [1.0], a)
    lb, ub = lim.bounds(np.array([0.0]), np.array([0.0]), T)
    v = 2.0 * 1.0 / (T + math.sqrt(T * T + 2.0 * 1.0 / a))
    np.testing.assert_allclose(ub, v / T, rtol=TOL)
    np.testing.assert_allclose(lb, -v / T, rtol=TOL)
    lb, ub = lim.bounds(np.array([1.0]), np.array([0.0]), T)
    np.testing.assert_array_equal(ub, 0.0)
    lb, ub = lim.bounds(np.array([1.05]), np.array([0.5]), T)
    np.testing.assert_array_equal(ub, -a)
    assert lb[0] <= ub[0]
    lb, ub = lim.bounds(np.array([np.nan]), np.array([0.0]), T)
    assert np.isnan(lb).all() and np.isnan(ub).all()
    lb, ub = JointLimits(1.0, 1.0, [-1.0], [1.0]).bounds(np.array([0.0]), np.array([np.nan]), T)
    assert np.isnan(lb).all() and np.isnan(ub).all()


# ------------------------------------------------------------------- never an empty box


@settings(max_examples=300, deadline=None, database=None)
@given(
    seed=st.integers(0, 2**32 - 1),
    alpha=st.floats(0.05, 100.0),
    stop_frac=st.one_of(st.none(), st.floats(0.01, 10.0)),
    T=st.floats(1e-4, 0.1),
)
def test_the_box_is_never_empty_while_the_speed_is_within_beta(
    seed: int, alpha: float, stop_frac: float | None, T: float
) -> None:
    """With ``|qd| <= beta``, ``lb <= ub`` wherever the joint is: inside, at or beyond its
    position limits, however close and fast, whatever the braking deceleration of the position
    limits (beyond ``alpha`` a too-fast joint brakes at ``alpha``)."""
    rng = np.random.default_rng(seed)
    n = 6
    beta = rng.uniform(0.01, 5.0, n)
    lo = rng.uniform(-3.0, 0.0, n)
    hi = lo + rng.uniform(0.0, 3.0, n) * rng.choice([0.0, 1e-9, 1.0], n)
    stop = None if stop_frac is None else stop_frac * alpha
    jl = JointLimits(alpha, beta, lo, hi, stop_deceleration=stop)
    for _ in range(10):
        q = rng.uniform(lo - 0.2, hi + 0.2)
        near = rng.random(n) < 0.3
        q = np.where(near, np.where(rng.random(n) < 0.5, lo, hi) + rng.normal(0, 1e-6, n), q)
        qd = beta * rng.uniform(-1.0, 1.0, n)
        qd = np.where(rng.random(n) < 0.3, np.sign(qd) * beta, qd)
        lb, ub = jl.bounds(q, qd, T)
        assert np.all(lb <= ub), (q, qd, lb, ub)
        # the position limit alone never empties the box, whatever the speed
        plb, pub = PositionLimit(lo, hi, stop or alpha).bounds(q, 20.0 * qd, T)
        assert np.all(plb <= pub)


def test_a_speed_beyond_beta_by_more_than_alpha_dt_empties_the_box() -> None:
    """The documented exception: the QP is then infeasible and the filter falls back."""
    alpha, beta, T = 2.0, 1.0, 0.01
    jl = JointLimits(alpha, beta)
    lb, ub = jl.bounds(np.zeros(2), np.array([beta + 0.9 * alpha * T, beta + 1.1 * alpha * T]), T)
    assert lb[0] <= ub[0]
    assert lb[1] > ub[1]


# ---------------------------------------------------- closed loop: never past the limit

#: The closed loop's QP: the joint cost |qdd - nominal|^2 (no damping) within the bounds.
_DAQP = make_solver("daqp")


@settings(max_examples=40, deadline=None, database=None)
@given(
    seed=st.integers(0, 2**32 - 1),
    alpha=st.floats(0.5, 30.0),
    T=st.floats(2e-3, 0.04),
    solver=st.sampled_from(["clip", "daqp"]),
)
def test_a_joint_pushed_into_its_limit_stops_before_it(
    seed: int, alpha: float, T: float, solver: str
) -> None:
    """Six joints whose nominal always wants ``+alpha`` (or ``-alpha``), from random positions
    inside their limits at random speeds up to ``v_max(d)`` (and ``beta``), integrated as the
    simulator does (``qd += qdd T; q += qd T``) with ``qdd`` the solution of the QP (DAQP, or
    its closed form for a box, the clip): they never pass their limit and come to rest before
    it."""
    rng = np.random.default_rng(seed)
    n = 6
    lo = rng.uniform(-2.0, 0.0, n)
    hi = lo + rng.uniform(1e-3, 2.0, n)
    q = rng.uniform(lo, hi)
    toward = rng.choice([-1.0, 1.0], n)  # the side each joint is pushed to
    v_up = stop_speed_ref(hi - q, alpha, T)
    v_down = stop_speed_ref(q - lo, alpha, T)
    qd = rng.uniform(-v_down, v_up)
    # some joints start at exactly the largest speed toward the limit they are pushed to
    qd = np.where(rng.random(n) < 0.3, np.where(toward > 0, v_up, -v_down), qd)
    beta = np.maximum(np.abs(qd), rng.uniform(0.5, 3.0, n))
    beta[rng.random(n) < 0.3] = INF
    jl = JointLimits(alpha, beta, lo, hi)
    nominal = toward * alpha
    rest = 0
    past_hi = past_lo = -INF
    for _ in range(20_000):
        lb, ub = jl.bounds(q, qd, T)
        assert np.all(lb <= ub)
        if solver == "clip":
            qdd = np.clip(nominal, lb, ub)
        else:
            sol = _DAQP.solve(assemble(*joint_cost(nominal, 0.0), [(lb, ub)]))
            assert sol.ok
            qdd = sol.x
        qd = qd + qdd * T
        q = q + qd * T
        past_hi = max(past_hi, float(np.max(q - hi)))
        past_lo = max(past_lo, float(np.max(lo - q)))
        rest = rest + 1 if np.max(np.abs(qd)) < POSITION_TOL else 0
        if rest > 5:
            break
    assert past_hi <= POSITION_TOL and past_lo <= POSITION_TOL
    assert rest > 5, f"not at rest: qd = {qd}"
    # at rest just before the limit it was pushed to
    end = np.where(toward > 0, hi - q, q - lo)
    assert np.all(end >= -POSITION_TOL)
    np.testing.assert_allclose(end, 0.0, atol=1e-6)


def test_a_joint_too_fast_for_its_limit_brakes_at_the_stop_deceleration() -> None:
    """Faster than ``v_max(d)`` (a joint entering at speed): the bound is ``-a`` (full braking),
    never an empty box; braking at ``a`` the joint passes the limit by at most what its excess
    speed allows."""
    alpha, T = 5.0, 0.01
    jl = JointLimits(alpha, INF, [-1.0], [1.0])
    q, qd = np.array([0.9]), np.array([3.0])  # v_max(0.1) ~ 0.95 rad/s
    lb, ub = jl.bounds(q, qd, T)
    np.testing.assert_array_equal(ub, -alpha)
    assert lb[0] <= ub[0]
    while qd[0] > 0:
        lb, ub = jl.bounds(q, qd, T)
        qd = qd + np.clip(alpha, lb, ub) * T
        q = q + qd * T
    assert q[0] > 1.0  # it did pass (3 rad/s cannot stop within 0.1 rad at 5 rad/s^2)
    assert q[0] <= 0.9 + 3.0**2 / (2 * alpha) + 3.0 * T


# ------------------------------------------------------------------------ validation


@pytest.mark.parametrize(
    "args, kwargs",
    [
        ((np.nan, 1.0), {}),
        ((0.0, 1.0), {}),
        ((-1.0, 1.0), {}),
        ((1.0, np.nan), {}),
        ((1.0, 0.0), {}),
        ((1.0, -1.0), {}),
        ((1.0, [1.0, -1.0]), {}),
        ((1.0, [[1.0, 1.0]]), {}),
        ((1.0, [1.0] * 6, [-1.0] * 5, [1.0] * 5), {}),
        ((1.0, 1.0, [-1.0] * 6, [1.0] * 5), {}),
        ((1.0, 1.0, [np.nan], [1.0]), {}),
        ((1.0, 1.0, [-1.0], [np.nan]), {}),
        ((1.0, 1.0, [1.0, 0.0], [2.0, -1.0]), {}),
        ((1.0, 1.0, [-1.0], [1.0]), {"stop_deceleration": 0.0}),
        ((1.0, 1.0, [-1.0], [1.0]), {"stop_deceleration": -2.0}),
        ((1.0, 1.0, [-1.0], [1.0]), {"stop_deceleration": np.nan}),
    ],
)
def test_joint_limits_refuse_bad_settings(args: tuple, kwargs: dict) -> None:
    with pytest.raises(ConfigError):
        JointLimits(*args, **kwargs)


def test_the_single_limits_refuse_bad_settings() -> None:
    for make in (
        lambda: AccelerationLimit(np.nan),
        lambda: AccelerationLimit(0.0),
        lambda: VelocityLimit(-1.0),
        lambda: VelocityLimit([1.0, np.nan]),
        lambda: PositionLimit([0.0], [-1.0], 1.0),
        lambda: PositionLimit([0.0, 0.0], [1.0, 1.0, 1.0], 1.0),
        lambda: PositionLimit([0.0], [1.0], 0.0),
        lambda: PositionLimit([0.0], [1.0], np.nan),
    ):
        with pytest.raises(ConfigError):
            make()


def test_limits_of_another_number_of_joints_are_refused_at_bounds() -> None:
    jl = JointLimits(1.0, [1.0, 2.0, 3.0])
    with pytest.raises(ConfigError, match="beta"):
        jl.bounds(np.zeros(6), np.zeros(6), 0.01)
    lb, ub = jl.bounds(np.zeros(3), np.zeros(3), 0.01)  # its own number is fine
    assert lb.shape == ub.shape == (3,)
