"""The separation rows (derivations, section 2c) and the graded fallback (section 2d)."""

from __future__ import annotations

import numpy as np
import pytest

from hrcsafe.control.barriers import (
    ExponentialBarrier,
    SeparationBarrier,
    barriers_from_settings,
)
from hrcsafe.control.nominal import JointVelocity
from hrcsafe.human.skeleton import default_skeleton
from hrcsafe.robot.model import RobotModel
from hrcsafe.runtime.filter import SafetyFilter
from hrcsafe.settings import controller_settings
from people import hand_person


@pytest.fixture(scope="module")
def ur5() -> RobotModel:
    return RobotModel.load("ur5")


def test_the_row_predicts_the_next_approach_speed(ur5: RobotModel) -> None:
    """u' = u - dt n^T (J qdd + Jdot qd): the row's left side against the approach speed of the
    same point one (small) step later, by finite differences of the kinematics."""
    rng = np.random.default_rng(1)
    dt = 1e-5
    bar = SeparationBarrier(ur5, default_skeleton(), 0.1, 2.0, 0.1, 5.0, dt, 5.0)
    changed = 0.0
    for _ in range(20):
        q, qd, qdd = rng.uniform(-2, 2, 6), rng.uniform(-1, 1, 6), rng.uniform(-5, 5, 6)
        kin = ur5.kinematics(q, qd)
        link = int(rng.choice(bar.links))
        p_h = kin.capsule_b[link] + rng.normal(0, 1, 3) * 0.2 + np.array([0.0, 0.0, 0.5])
        rows = bar.rows(kin, hand_person(p_h, np.zeros(3)))
        k = int(np.flatnonzero(rows.links == link)[0])
        n = rows.control_point[k] - rows.human_point[k]
        n /= np.linalg.norm(n)
        # the control point is fixed on its link: its velocity at the next step
        pts = kin.link_origin.copy()
        pts[link] = rows.control_point[k]
        u0 = -n @ kin.point_velocities(pts)[link]
        k1 = ur5.kinematics(q + qd * dt + 0.5 * qdd * dt * dt, qd + qdd * dt)
        # the same body point one step later (to first order: its error is O(dt^2))
        pts1 = k1.link_origin.copy()
        pts1[link] = pts[link] + dt * kin.point_velocities(pts)[link]
        u1 = -n @ k1.point_velocities(pts1)[link]
        drift_part = rows.upper[k] - (rows.barrier[k] - u0)  # upper = u_max - u + dt n^T Jdot qd
        predicted = u0 + rows.A[k] @ qdd - drift_part  # A = -dt n^T J
        np.testing.assert_allclose(predicted, u1, atol=1e-8, rtol=1e-4)
        changed = max(changed, abs(u1 - u0))
    assert changed > 1e-5  # the steps change the approach speed: the test can fail


def test_no_approach_inside_the_margin_and_the_braking_curve_outside(ur5: RobotModel) -> None:
    sk = default_skeleton()
    bar = SeparationBarrier(ur5, sk, 0.1, 2.0, 0.1, 5.0, 0.002, 5.0)
    q = np.array([0.2, -1.4, 1.6, -1.7, -1.5, 0.3])
    kin = ur5.kinematics(q, np.zeros(6))
    link = 4
    mid = 0.5 * (kin.capsule_a[link] + kin.capsule_b[link])
    for gap, want_zero in ((0.25, True), (0.6, False)):
        p_h = mid + np.array([0.0, 0.0, 1.0]) * (gap + 0.11)
        rows = bar.rows(kin, hand_person(p_h, np.zeros(3)))
        k = int(np.flatnonzero(rows.links == link)[0])
        u_max = rows.barrier[k]
        if want_zero:
            assert u_max == 0.0
        else:
            assert 0.0 < u_max < np.sqrt(2 * 5.0 * rows.h[k])


def _closed_loop(
    ur5: RobotModel, barriers: bool, latency: float = 0.08
) -> list[tuple[float, float]]:
    """A hand approaches the wrist head-on at 2.0 m/s and stops 0.3 m in front of where the
    wrist started, while the planner drives the wrist toward it at 0.5 m/s; the filter sees the
    hand ``latency`` [s] late (as a camera chain does).  Returns, for every 2 ms step, the true
    surface distance between the hand and the closest link and that link's approach speed
    toward the hand [m, m/s], integrating the filter's commands."""
    sk = default_skeleton()
    s = controller_settings("default", {"separation": True})
    bars = barriers_from_settings(ur5, sk, s) if barriers else []
    filt = SafetyFilter(ur5, s, bars, joints_per_person=sk.n_joints)
    q = np.array([0.0, -1.6, 1.6, -1.57, -1.57, 0.0])
    qd = np.zeros(6)
    kin = ur5.kinematics(q, qd)
    toward = np.array([1.0, 0.0, 0.0])
    # the joint velocity that moves the wrist's end at 0.5 m/s along +x (least squares)
    Jw = kin.point_jacobians(kin.capsule_b)[5]
    qd_cmd = np.linalg.lstsq(Jw, 0.5 * toward, rcond=None)[0]
    stop = kin.capsule_b[5] + 0.3 * toward
    start = stop + 0.8 * toward

    def hand(t: float) -> tuple[np.ndarray, np.ndarray]:
        if t < 0.4:  # 0.8 m at 2.0 m/s, then still
            return start - 2.0 * toward * t, -2.0 * toward
        return stop, np.zeros(3)

    dt = s.period
    out = []
    for k in range(int(1.5 / dt)):
        t = k * dt
        p_seen, v_seen = hand(max(t - latency, 0.0))
        cmd = filt.step(
            t, q, qd, hand_person(p_seen, v_seen, max(t - latency, 0.0)), JointVelocity(qd_cmd)
        )
        qd = np.clip(qd + cmd.qdd * dt, -ur5.qd_limit, ur5.qd_limit)
        q = q + qd * dt
        kin = ur5.kinematics(q, qd)
        p_h = hand(t + dt)[0]
        best = (np.inf, 0.0)
        for i in range(ur5.capsules.n):
            a, b = kin.capsule_a[i], kin.capsule_b[i]
            seg = b - a
            c = a + np.clip((p_h - a) @ seg / (seg @ seg), 0, 1) * seg
            d = float(np.linalg.norm(p_h - c) - ur5.capsules.radius[i] - 0.06)
            if d < best[0]:
                pts = kin.link_origin.copy()
                pts[i] = c
                nrm = (p_h - c) / np.linalg.norm(p_h - c)
                best = (d, float(kin.point_velocities(pts)[i] @ nrm))
        out.append(best)
    return out


def test_a_hand_at_2mps_never_meets_a_link_moving_toward_it(ur5: RobotModel) -> None:
    """Without the barriers the wrist runs into the resting hand (robot-caused contact); with
    them, no link closer than the margin is moving toward the hand."""
    without = _closed_loop(ur5, barriers=False)
    assert any(d <= 0.0 and v > 0.05 for d, v in without)
    with_rows = _closed_loop(ur5, barriers=True)
    assert min(d for d, _ in with_rows) > 0.0
    assert all(v <= 0.05 for d, v in with_rows if d < 0.1)
    assert min(d for d, _ in with_rows) < 0.4  # the hand did come close (not vacuous)


def _infeasible_case(ur5: RobotModel):
    sk = default_skeleton()
    q = np.array([0.2, -1.4, 1.6, -1.7, -1.5, 0.3])
    qd = np.array([0.0, 1.5, -1.5, 0.8, 0.0, 0.0])
    kin = ur5.kinematics(q, qd)
    link = 4
    # a hand just in front of where the wrist is heading, closer than the margin
    v = kin.point_velocities(kin.capsule_b)[link]
    p_h = kin.capsule_b[link] + 0.2 * v / np.linalg.norm(v)
    return q, qd, kin, hand_person(p_h, np.zeros(3)), sk


@pytest.mark.parametrize("fallback", ["graded", "paper"])
def test_infeasible_rows_fall_back(ur5: RobotModel, fallback: str) -> None:
    q, qd, _, human, sk = _infeasible_case(ur5)
    s = controller_settings("default", {"fallback": fallback, "separation": True})
    filt = SafetyFilter(ur5, s, barriers_from_settings(ur5, sk, s), joints_per_person=sk.n_joints)
    out = filt.step(0.0, q, qd, human, JointVelocity(qd))
    assert out.mode == "fallback"
    assert ("graded" in out.reason) == (fallback == "graded")
    assert filt.graded_steps == (1 if fallback == "graded" else 0)


def test_the_graded_solution_never_moves_a_link_toward_the_person(ur5: RobotModel) -> None:
    q, qd, kin, human, sk = _infeasible_case(ur5)
    out = {}
    for fallback in ("graded", "paper"):
        s = controller_settings("default", {"fallback": fallback, "separation": True})
        bars = barriers_from_settings(ur5, sk, s)
        filt = SafetyFilter(ur5, s, bars, joints_per_person=sk.n_joints)
        out[fallback] = filt.step(0.0, q, qd, human, JointVelocity(qd))
    sep = next(r for r in out["graded"].rows if r.names and r.names[0].startswith("separation"))
    dt = 0.002
    pts = kin.link_origin.copy()
    pts[sep.links] = sep.control_point
    J = kin.point_jacobians(pts)[sep.links]
    drift = kin.point_drifts(pts)[sep.links]
    n = sep.control_point - sep.human_point
    n /= np.linalg.norm(n, axis=1, keepdims=True)
    u = -np.einsum("ki,kij,j->k", n, J, qd)

    def next_u(qdd: np.ndarray) -> np.ndarray:
        return u - dt * np.einsum("ki,ki->k", n, np.einsum("kij,j->ki", J, qdd) + drift)

    graded, paper = next_u(out["graded"].qdd), next_u(out["paper"].qdd)
    assert (graded <= np.maximum(u, 0.0) + 1e-9).all()  # no link starts or speeds up its approach
    worst = int(np.argmin(sep.h))
    assert u[worst] > 0.3  # the case is a fast approach
    assert graded[worst] < paper[worst]  # graded sheds the approach faster than the paper's
    # it is within the joint bounds (the command contract)
    lb, ub = out["graded"].problem.lb[:6], out["graded"].problem.ub[:6]
    assert ((out["graded"].qdd >= lb - 1e-9) & (out["graded"].qdd <= ub + 1e-9)).all()


def test_the_separation_rows_are_added_when_asked(ur5: RobotModel) -> None:
    sk = default_skeleton()
    paper = barriers_from_settings(ur5, sk, controller_settings("paper"))
    default = barriers_from_settings(ur5, sk, controller_settings("default"))
    both = barriers_from_settings(ur5, sk, controller_settings("default", {"separation": True}))
    assert len(paper) == 1 and not isinstance(paper[0], SeparationBarrier)
    assert len(default) == 1 and isinstance(default[0], ExponentialBarrier)
    assert isinstance(both[0], ExponentialBarrier) and isinstance(both[1], SeparationBarrier)
    assert controller_settings("paper").fallback == "paper"
    assert controller_settings("default").fallback == "graded"


def test_invalid_separation_parameters_are_refused(ur5: RobotModel) -> None:
    sk = default_skeleton()
    for kw in (
        {"human_speed": -1.0},
        {"reaction_time": float("nan")},
        {"deceleration": 0.0},
        {"joint_deceleration": -2.0},
    ):
        args = {"human_speed": 2.0, "reaction_time": 0.1, "deceleration": 5.0, "step": 0.002}
        args["joint_deceleration"] = 5.0
        args.update(kw)
        with pytest.raises(ValueError):
            SeparationBarrier(ur5, sk, 0.1, **args)
