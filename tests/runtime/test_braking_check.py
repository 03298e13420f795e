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
            assert closest > 0.05
            assert filt.braking_check_stops + filt.braking_check_slowdowns > 0
        else:
            assert closest < 0.0


def test_bad_parameters_are_refused(ur5: RobotModel) -> None:
    for args in ((-1.0, 0.1, 15.0), (2.0, float("nan"), 15.0), (2.0, 0.1, 0.0)):
        with pytest.raises(ValueError):
            BrakingCheck(ur5, SK, *args)
    with pytest.raises(ValueError):
        BrakingCheck(ur5, SK, 2.0, 0.1, 15.0, samples=0)


def test_every_command_that_leaves_the_filter_passes_the_check_or_brakes(ur5: RobotModel) -> None:
    """Driven into a hand that rests ahead, the filter blends refused commands toward braking
    (the robot slows instead of braking hard) and every command it sends is one the check
    passes, or the brake."""
    qd_cmd, tip = _toward(ur5, 0.5)
    p_h = tip + np.array([0.5, 0.0, 0.0])
    s = controller_settings("default")
    filt, _ = build_controller("cbf", ur5, SK, s, path_speed=0.5)
    check = filt.braking_check
    assert check is not None
    q, qd = Q.copy(), np.zeros(6)
    modes = set()
    for k in range(400):
        human = hand_person(p_h, t=k * s.period)
        out = filt.step(k * s.period, q, qd, human, JointVelocity(qd_cmd))
        modes.add(out.mode)
        if out.mode != "brake":
            assert check.check(q, qd, out.qdd, s.period, human).ok
        qd = np.clip(qd + out.qdd * s.period, -ur5.qd_limit, ur5.qd_limit)
        q = q + qd * s.period
    assert filt.braking_check_slowdowns > 0 and "qp" in modes


def test_the_clearance_is_the_reference_sweep_less_the_growth_at_each_instant(
    ur5: RobotModel,
) -> None:
    """The check against its reference form, pair by pair: at sample j of the braking (time
    tau_j), every robot capsule grown by how far its points move in half an interval, against
    every body capsule grown by v_H (T_r + dt + min(tau_j + dtau / 2, T_s))."""
    from hrcsafe.geometry.capsules import capsule_pair_distances
    from hrcsafe.human.state import inflated_radii

    check = BrakingCheck(ur5, SK, 2.0, 0.1, 15.0, samples=6)
    rng = np.random.default_rng(3)
    for _ in range(5):
        qd = rng.uniform(-1.5, 1.5, 6)
        qdd = rng.uniform(-5.0, 5.0, 6)
        _, tip = _toward(ur5, 0.5)
        human = hand_person(tip + rng.uniform(-0.6, 0.6, 3))
        res = check.check(Q, qd, qdd, 0.002, human)
        q1 = Q + qd * 0.002 + 0.5 * qdd * 0.002**2
        qd1 = qd + qdd * 0.002
        traj, t_stop = check.braking_trajectory(q1, qd1)
        step = t_stop / 6
        between = 0.5 * step * (ur5.lever_bound @ np.abs(qd1))
        prox, dist = SK.capsule_proximal, SK.capsule_distal
        hr = inflated_radii(SK.capsule_radius, prox, dist, human)
        best = np.inf
        for j, qj in enumerate(traj):
            a, b = ur5.capsules_at(qj)
            pairs = capsule_pair_distances(
                a,
                b,
                ur5.capsules.radius + between,
                human.positions[prox],
                human.positions[dist],
                hr,
            )
            tau = min(j * step + 0.5 * step, t_stop)
            best = min(best, float(pairs.distance.min()) - 2.0 * (0.1 + 0.002 + tau))
        np.testing.assert_allclose(res.clearance, best, atol=1e-9)
        assert res.ok == (best > 0.0)


def test_reusing_the_cycles_capsules_changes_nothing_and_is_never_stale(ur5: RobotModel) -> None:
    """Checking blends of one cycle's state with ``reuse`` gives what a fresh check gives;
    without ``reuse`` a state whose arrays changed in place is read again."""
    check = BrakingCheck(ur5, SK, 2.0, 0.1, 15.0)
    qd, tip = _toward(ur5, 0.5)
    human = hand_person(tip + np.array([0.45, 0.0, 0.0]))
    first = check.check(Q, qd, np.zeros(6), 0.002, human)
    for share in (0.25, 0.5, 0.75):
        qdd = -share * 15.0 * np.sign(qd)
        assert check.check(Q, qd, qdd, 0.002, human, reuse=True) == BrakingCheck(
            ur5, SK, 2.0, 0.1, 15.0
        ).check(Q, qd, qdd, 0.002, human)
    human.positions[:] += np.array([5.0, 0.0, 0.0])  # the same object, moved far away
    moved = check.check(Q, qd, np.zeros(6), 0.002, human)
    assert moved.ok and moved.clearance > first.clearance + 4.0


def test_checking_several_commands_at_once_is_checking_each(ur5: RobotModel) -> None:
    """``check_many`` (the filter's blends, in one pass) gives what ``check`` gives for each
    command, to rounding: the same verdicts and stop times."""
    check = BrakingCheck(ur5, SK, 2.0, 0.1, 15.0)
    rng = np.random.default_rng(11)
    _, tip = _toward(ur5, 0.5)
    for _ in range(20):
        qd = rng.uniform(-1.5, 1.5, 6)
        qdds = rng.uniform(-10.0, 10.0, (4, 6))
        human = hand_person(tip + rng.uniform(-0.8, 0.8, 3))
        many = check.check_many(Q, qd, qdds, 0.002, human)
        assert len(many) == 4
        for qdd, res in zip(qdds, many, strict=True):
            one = check.check(Q, qd, qdd, 0.002, human)
            assert res.ok == one.ok
            np.testing.assert_allclose(res.clearance, one.clearance, rtol=0.0, atol=1e-12)
            np.testing.assert_allclose(res.stop_time, one.stop_time, rtol=1e-15, atol=0.0)


def test_the_cycle_time_includes_the_check(ur5: RobotModel) -> None:
    """A command's ``cycle_us`` counts the braking check (the runtime's deadline is judged on
    it): with a check that takes 3 ms, every cycle reports at least that."""
    import time

    qd, tip = _toward(ur5, 0.5)
    filt, _ = build_controller("cbf", ur5, SK, controller_settings("default"), path_speed=0.5)
    check = filt.braking_check
    assert check is not None
    slow_check = check.check

    def slow(*args: object, **kwargs: object) -> object:
        time.sleep(0.003)
        return slow_check(*args, **kwargs)  # type: ignore[arg-type]

    check.check = slow  # type: ignore[method-assign]
    for far in (2.0, 0.3):  # passes (qp), refused (blended or braked)
        out = filt.step(0.0, Q, qd, hand_person(tip + np.array([far, 0.0, 0.0])), JointVelocity(qd))
        assert out.cycle_us >= 3000.0, (out.mode, out.reason, out.cycle_us)


def test_commands_of_the_wrong_shape_are_refused(ur5: RobotModel) -> None:
    check = BrakingCheck(ur5, SK, 2.0, 0.1, 15.0)
    human = hand_person(np.array([0.5, 0.0, 0.5]))
    for bad in (np.zeros(6), np.zeros((2, 5)), np.zeros((1, 2, 6))):
        with pytest.raises(ValueError, match="shape"):
            check.check_many(Q, np.zeros(6), bad, 0.002, human)
