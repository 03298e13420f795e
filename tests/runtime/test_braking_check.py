"""The second, independent check of every command (``hrcsafe.runtime.braking_check``)."""

from __future__ import annotations

import numpy as np
import pytest

from hrcsafe.control.barriers import barriers_from_settings
from hrcsafe.control.nominal import JointVelocity
from hrcsafe.human.skeleton import default_skeleton
from hrcsafe.robot.model import RobotModel
from hrcsafe.runtime.braking_check import BrakingCheck
from hrcsafe.runtime.controllers import build_controller
from hrcsafe.runtime.filter import SafetyFilter
from hrcsafe.settings import controller_settings
from people import hand_person

SK = default_skeleton()
Q = np.array([0.0, -1.6, 1.6, -1.57, -1.57, 0.0])


@pytest.fixture(scope="module")
def ur5() -> RobotModel:
    return RobotModel.load("ur5")


def _toward(ur5: RobotModel, speed: float) -> tuple[np.ndarray, np.ndarray]:
    """Joint velocities moving the wrist's end along +x at ``speed``, and the end's position."""
    kin = ur5.kinematics(Q, np.zeros(6))
    J = kin.point_jacobians(kin.capsule_b)[5]
    return np.linalg.lstsq(J, speed * np.array([1.0, 0, 0]), rcond=None)[0], kin.capsule_b[5]


def test_the_check_brakes_a_command_the_qp_alone_lets_through(ur5: RobotModel) -> None:
    """The wrist moves at 0.5 m/s toward a hand 0.3 m away: the barrier QP accepts the command
    (h > 0, the hand is still); braking after it, the wrist would need 0.2 s to stop, in which a
    hand at 2 m/s covers 0.4 m: the check brakes now."""
    qd, tip = _toward(ur5, 0.5)
    hand = hand_person(tip + np.array([0.3 + 0.045 + 0.06, 0.0, 0.0]))
    s = controller_settings("default")
    plain = SafetyFilter(ur5, s, barriers_from_settings(ur5, SK, s), joints_per_person=SK.n_joints)
    out = plain.step(0.0, Q, qd, hand, JointVelocity(qd))
    assert out.mode == "qp"
    checked, _ = build_controller(
        "cbf", ur5, SK, controller_settings("default", {"braking_check": True}), path_speed=0.5
    )
    out2 = checked.step(0.0, Q, qd, hand, JointVelocity(qd))
    assert out2.mode == "brake" and out2.reason.startswith("braking check")
    assert checked.braking_check_stops == 1
    assert np.all(out2.qdd * qd <= 0.0)  # braking, never faster


def test_the_check_passes_when_the_people_are_far_or_the_robot_still(ur5: RobotModel) -> None:
    check = BrakingCheck(ur5, SK, 2.0, 0.1, 15.0)
    qd, tip = _toward(ur5, 0.5)
    far = check.check(Q, qd, np.zeros(6), 0.002, hand_person(tip + np.array([2.0, 0.0, 0.0])))
    assert far.ok and far.clearance > 0.5
    near = hand_person(tip + np.array([0.35, 0.0, 0.0]))
    still = check.check(Q, np.zeros(6), np.zeros(6), 0.002, near)
    assert still.ok and still.stop_time == 0.0
    moving = check.check(Q, qd, np.zeros(6), 0.002, near)
    assert not moving.ok and moving.stop_time > 0.0
    assert moving.clearance < still.clearance


def test_the_braking_trajectory_stops_every_joint_at_the_deceleration(ur5: RobotModel) -> None:
    check = BrakingCheck(ur5, SK, 2.0, 0.1, 10.0, samples=8)
    qd1 = np.array([1.0, -0.5, 0.0, 0.2, -2.0, 0.0])
    traj, t_stop = check.braking_trajectory(Q, qd1)
    assert t_stop == pytest.approx(0.2)
    np.testing.assert_array_equal(traj[0], Q)
    np.testing.assert_allclose(traj[-1] - Q, np.sign(qd1) * qd1**2 / (2 * 10.0), atol=1e-12)
    # monotone in every joint: a braking joint never turns back
    steps = np.diff(traj, axis=0) * np.sign(qd1)
    assert (steps >= -1e-15).all()


def test_a_closed_loop_that_hits_the_hand_without_the_filter_is_clear_with_the_check(
    ur5: RobotModel,
) -> None:
    """The planner drives the wrist at 0.5 m/s into a hand that rests 0.3 m ahead: without
    any filter the wrist hits it; with the exponential barrier and the check, the wrist stops
    before the grown hand and no link is ever moving toward it when close."""
    qd_cmd, tip = _toward(ur5, 0.5)
    p_h = tip + np.array([0.3 + 0.045 + 0.06, 0.0, 0.0])
    for check in (False, True):
        s = controller_settings("default", {"braking_check": check})
        filt, _ = build_controller("cbf" if check else "none", ur5, SK, s, path_speed=0.5)
        q, qd = Q.copy(), np.zeros(6)
        closest = np.inf
        for k in range(600):
            out = filt.step(
                k * s.period, q, qd, hand_person(p_h, t=k * s.period), JointVelocity(qd_cmd)
            )
            qd = np.clip(qd + out.qdd * s.period, -ur5.qd_limit, ur5.qd_limit)
            q = q + qd * s.period
            a, b = ur5.capsules_at(q)
            seg = b - a
            t = np.clip(np.einsum("ij,ij->i", p_h - a, seg) / np.einsum("ij,ij->i", seg, seg), 0, 1)
            d = np.linalg.norm(p_h - (a + t[:, None] * seg), axis=1) - ur5.capsules.radius - 0.06
            closest = min(closest, float(d.min()))
        if check:
            assert closest > 0.05 and filt.braking_check_stops > 0
        else:
            assert closest < 0.0


def test_bad_parameters_are_refused(ur5: RobotModel) -> None:
    for args in ((-1.0, 0.1, 15.0), (2.0, float("nan"), 15.0), (2.0, 0.1, 0.0)):
        with pytest.raises(ValueError):
            BrakingCheck(ur5, SK, *args)
    with pytest.raises(ValueError):
        BrakingCheck(ur5, SK, 2.0, 0.1, 15.0, samples=0)
