"""The safety cycle (SafetyFilter): QP mode, the paper's fallback, braking on bad human data,
external nominal commands."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from hrcsafe.control.barriers import barrier_from_settings
from hrcsafe.control.braking import fallback_acceleration
from hrcsafe.control.nominal import JointAcceleration, JointVelocity, PathTracker
from hrcsafe.control.trajectory import CartesianPath
from hrcsafe.human.skeleton import default_skeleton
from hrcsafe.human.state import HumanState
from hrcsafe.robot.model import RobotModel
from hrcsafe.runtime.filter import SafetyFilter
from hrcsafe.settings import controller_settings

R_DOWN = np.diag([1.0, -1.0, -1.0])


def _person(offset: np.ndarray) -> HumanState:
    """A still person whose joints are spread along a line at ``offset``."""
    sk = default_skeleton()
    J = sk.n_joints
    pos = offset + np.linspace([0.0, 0.0, 0.0], [0.0, 0.0, 0.6], J)
    z = np.zeros((J, 3))
    return HumanState(
        0.0,
        True,
        pos,
        z,
        z.copy(),
        np.tile([1.0, 0, 0, 0], (J, 1)),
        z.copy(),
        z.copy(),
        np.ones(J, bool),
    )


class _Controller:
    """A barrier filter and its path tracker: ``step(t, q, qd, human)``."""

    def __init__(self, ur5: RobotModel, **over) -> None:
        self.path = CartesianPath([[0.4, -0.3, 0.3], [0.4, 0.3, 0.3]], R_DOWN, 0.5)
        self.settings = s = controller_settings("default", over)
        self.filter = SafetyFilter(ur5, s, [barrier_from_settings(ur5, default_skeleton(), s)])
        self.tracker = PathTracker(self.path, s)

    def step(self, t, q, qd, human):
        # the perception's state of this instant (a state of an earlier time is stale)
        return self.filter.step(t, q, qd, dataclasses.replace(human, stamp=t), self.tracker)


def _moving(person: HumanState, velocity: np.ndarray) -> HumanState:
    """``person`` with every joint moving at ``velocity`` [m/s]."""
    return dataclasses.replace(person, velocities=np.tile(velocity, (person.n_joints, 1)))


def _controller(ur5: RobotModel, **over) -> tuple[_Controller, np.ndarray]:
    c = _Controller(ur5, **over)
    q0 = ur5.inverse_kinematics(
        c.path.reference(0.0).position, R_DOWN, [0, -1.8, 1.8, -1.57, -1.57, 0]
    )
    return c, q0


def test_far_person_gives_the_nominal_solution(ur5: RobotModel) -> None:
    c, q0 = _controller(ur5)
    out = c.step(0.0, q0, np.zeros(6), _person(np.array([3.0, 3.0, 0.0])))
    assert out.mode == "qp" and out.solution is not None
    assert not out.solution.active_rows.any()
    # unconstrained optimum of the damped least squares
    kin = ur5.kinematics(q0, np.zeros(6))
    J = kin.ee_jacobian
    x = np.linalg.solve(
        J.T @ J + c.settings.damping * np.eye(6), J.T @ (out.nominal.xdd - kin.ee_drift)
    )
    np.testing.assert_allclose(out.qdd, np.clip(x, -c.settings.alpha, c.settings.alpha), atol=1e-6)
    assert out.solution.kkt_residual < 1e-6


@pytest.mark.parametrize("period", [0.04, 0.008, 0.002])
def test_fallback_follows_the_papers_profile_at_any_rate(ur5: RobotModel, period: float) -> None:
    c, _ = _controller(ur5, period=period, max_deceleration=1e3)
    qd = np.array([1.0, -0.5, 0.3, 0.0, 0.2, -1.0])
    v = qd.copy()
    n = round(0.4 / period)
    for _ in range(n):
        v = v + fallback_acceleration(v, c.settings) * period
    # 0.8 per 0.04 s, whatever the rate
    np.testing.assert_allclose(v, qd * 0.8 ** (0.4 / 0.04), rtol=1e-9)


def test_fallback_brakes_to_zero_and_resumes(ur5: RobotModel) -> None:
    c, q0 = _controller(ur5, period=0.04, max_deceleration=50.0)
    qd = np.full(6, 0.5)
    # a person inside the margin with the paper's barrier: rows cannot be formed -> fallback
    c_paper, _ = _controller(ur5, barrier="paper", period=0.04, max_deceleration=50.0)
    kin = ur5.kinematics(q0, qd)
    inside = _person(kin.capsule_b[5] + np.array([0.0, 0.0, -0.3]))
    v = qd.copy()
    modes = []
    for k in range(200):
        out = c_paper.step(0.04 * k, q0, v, inside)
        modes.append(out.mode)
        v = v + out.qdd * 0.04
        assert np.isfinite(out.qdd).all()
    assert set(modes) == {"fallback"}
    assert np.max(np.abs(v)) == 0.0
    assert c_paper.filter.fallback_steps == 200
    # the person leaves: normal operation resumes at once
    out = c_paper.step(8.0, q0, v, _person(np.array([3.0, 3.0, 0.0])))
    assert out.mode == "qp"
    del c


@pytest.mark.parametrize("bad", ["invalid", "nan"])
def test_bad_human_state_brakes_and_never_outputs_nan(ur5: RobotModel, bad: str) -> None:
    c, q0 = _controller(ur5)
    sk = default_skeleton()
    if bad == "invalid":
        hs = HumanState.invalid(0.0, sk.n_joints)
    else:
        p = _person(np.array([1.0, 0.0, 0.0]))
        pos = p.positions.copy()
        pos[5, 1] = np.nan
        hs = HumanState(
            0.0,
            True,
            pos,
            p.velocities,
            p.accelerations,
            p.quaternions,
            p.omega,
            p.alpha,
            p.joint_valid,
        )
    qd = np.full(6, 0.8)
    v = qd.copy()
    for k in range(100):
        out = c.step(0.002 * k, q0, v, hs)
        assert out.mode == "brake" and np.isfinite(out.qdd).all()
        assert np.all(np.abs(out.qdd) <= c.settings.max_deceleration + 1e-12)
        v = v + out.qdd * c.settings.period
    assert np.max(np.abs(v)) < 1e-12
    assert c.filter.brake_steps == 100


def test_barrier_row_binds_when_the_person_is_close(ur5: RobotModel) -> None:
    c, q0 = _controller(ur5)
    kin = ur5.kinematics(q0, np.zeros(6))
    # person right in front of the tool, approaching fast
    near = _person(kin.capsule_b[5] + np.array([0.0, 0.22, -0.3]))
    moving = _moving(near, np.array([0.0, -1.0, 0.0]))
    qd = np.array([0.0, 0.0, 0.0, 0.0, 0.0, 0.0])
    out = c.step(0.0, q0, qd, moving)
    rows = out.rows[0]
    # one row per link toward its closest capsule, then the other body parts near it
    assert len(out.rows) == 1 and rows.n > 6 and rows.links[:6].tolist() == list(range(6))
    assert all(":" in nm.split("barrier:", 1)[1] for nm in rows.names[6:])
    assert out.mode in ("qp", "fallback")
    if out.mode == "qp":
        assert out.solution is not None and out.solution.active_rows.any()
        assert out.problem is not None and out.problem.violation(out.qdd) < 1e-7


def test_an_external_joint_velocity_command_is_followed_and_filtered(ur5: RobotModel) -> None:
    """A planner's joint velocities (no path tracker): followed within the limits when nobody
    is near; with a person approaching the tool, the barrier row changes the command."""
    s = controller_settings("default")
    filt = SafetyFilter(ur5, s, [barrier_from_settings(ur5, default_skeleton(), s)])
    q0 = np.array([0.0, -1.8, 1.8, -1.57, -1.57, 0.0])
    qd_des = np.array([0.3, -0.2, 0.1, 0.0, 0.4, -0.3])
    far = _person(np.array([3.0, 3.0, 0.0]))
    q, qd = q0.copy(), np.zeros(6)
    for k in range(200):  # 0.4 s at 500 Hz
        t = 0.002 * k
        out = filt.step(t, q, qd, dataclasses.replace(far, stamp=t), JointVelocity(qd_des))
        assert out.mode == "qp" and np.all(np.abs(out.qdd) <= s.alpha + 1e-9)
        qd = qd + out.qdd * s.period
        q = q + qd * s.period
    np.testing.assert_allclose(qd, qd_des, atol=1e-3)  # reached at the acceleration bound
    assert isinstance(out.nominal, JointVelocity)
    # a joint-acceleration command on the same state is the same QP's cost
    acc = filt.step(0.0, q0, np.zeros(6), far, JointAcceleration(np.full(6, 1.0)))
    np.testing.assert_allclose(acc.qdd, 1.0 / (1.0 + s.damping), atol=1e-9)
    # a person in front of the tool moving toward it: the row binds, the command changes
    kin = ur5.kinematics(q0, qd_des)
    near = _person(kin.capsule_b[5] + np.array([0.0, 0.18, -0.3]))
    moving = _moving(near, np.array([0.0, -1.0, 0.0]))
    free = filt.step(0.0, q0, qd_des, far, JointVelocity(qd_des))
    held = filt.step(0.0, q0, qd_des, moving, JointVelocity(qd_des))
    assert held.mode in ("qp", "fallback")
    assert np.max(np.abs(held.qdd - free.qdd)) > 0.1
    if held.mode == "qp":
        assert held.solution is not None and held.solution.active_rows.any()
