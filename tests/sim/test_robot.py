"""The simulated robot: its compiled integration against the NumPy form of one step."""

from __future__ import annotations

import numpy as np
import pytest

from hrcsafe.errors import HrcsafeError
from hrcsafe.sim.robot import SimulatedRobot

LOWER = np.array([-1.0, -2.0, -0.5, -3.0, -3.0, -3.0])
UPPER = np.array([1.0, 2.0, 0.5, 3.0, 3.0, 3.0])
QD_LIMIT = np.array([3.0, 3.0, 1.0, 3.0, 3.0, 0.5])


def _numpy_step(q: np.ndarray, qd: np.ndarray, qdd: np.ndarray, dt: float):
    """The NumPy form of one step that the kernel replaced (the reference)."""
    qd = np.clip(qd + qdd * dt, -QD_LIMIT, QD_LIMIT)
    q = q + qd * dt
    hit = (q < LOWER) | (q > UPPER)
    if hit.any():
        q = np.clip(q, LOWER, UPPER)
        qd = np.where(hit, 0.0, qd)
    return q, qd


def _robot() -> SimulatedRobot:
    return SimulatedRobot([0.9, 0.0, -0.45, 0.1, 0.0, 0.0], LOWER, UPPER, QD_LIMIT)


def test_advance_equals_integrate_through_limits() -> None:
    """Random commands drive joints into their speed and position limits; the compiled
    ``advance`` must give exactly the states of the NumPy step, in one call or step by step."""
    rng = np.random.default_rng(3)
    a, b = _robot(), _robot()
    q, qd = a.q.copy(), a.qd.copy()
    dt = 1e-3
    at_limit = np.zeros(6, dtype=bool)
    for _ in range(60):
        qdd = rng.normal(0.0, 40.0, 6)
        n = int(rng.integers(0, 12))
        for r in (a, b):
            r.command(qdd)
        q_out, qd_out = np.empty((n, 6)), np.empty((n, 6))
        a.advance(n, dt, q_out, qd_out)
        one = np.empty((1, 6))
        for k in range(n):
            q, qd = _numpy_step(q, qd, qdd, dt)
            b.advance(1, dt, one, one.copy())
            np.testing.assert_array_equal(q_out[k], q)
            np.testing.assert_array_equal(qd_out[k], qd)
            np.testing.assert_array_equal(b.q, q)
            np.testing.assert_array_equal(b.qd, qd)
            at_limit |= (q == LOWER) | (q == UPPER)
        np.testing.assert_array_equal(a.q, q)
        np.testing.assert_array_equal(a.qd, qd)
    assert at_limit.any()  # the test did reach a position limit


def test_advance_rejects_outputs_too_short() -> None:
    with pytest.raises(HrcsafeError, match="do not fit"):
        _robot().advance(5, 1e-3, np.empty((4, 6)), np.empty((5, 6)))


def test_stop_brakes_every_joint_to_rest_and_a_command_releases_it() -> None:
    r = _robot()
    r.command(np.array([5.0, -5.0, 2.0, 1.0, -1.0, 0.5]))
    r.advance(200, 1e-3, np.empty((200, 6)), np.empty((200, 6)))
    moving = np.abs(r.qd).max()
    assert moving > 0.1
    r.stop()
    qd = np.empty((1000, 6))
    r.advance(1000, 1e-3, np.empty((1000, 6)), qd)
    speeds = np.abs(qd).max(axis=1)
    assert np.all(np.diff(speeds) <= 1e-12)  # never speeds up
    assert speeds[-1] == 0.0
    # stopping took at least speed / deceleration
    assert np.argmax(speeds == 0.0) * 1e-3 >= moving / r.stop_deceleration - 2e-3
    r.command(np.ones(6))
    r.advance(10, 1e-3, np.empty((10, 6)), np.empty((10, 6)))
    assert np.abs(r.qd).max() > 0.0


def test_bad_commands_are_refused() -> None:
    r = _robot()
    for bad in (np.full(6, np.nan), np.zeros(5), np.full(6, np.inf)):
        with pytest.raises(HrcsafeError, match="finite accelerations"):
            r.command(bad)
