"""The second derivative of the true capsule distance (derivations, section 2b).

The closest points of two axes slide along them as the bodies move; the barrier's rows use the
fixed pair's :math:`\\ddot d` minus the sliding correction.  Checked here against central finite
differences of the *true* distance, whose closest points are found afresh at every instant by
enumerating every active set (not by the package's segment routine), along random rigid
trajectories of both axes, in every case of the derivation's table; and the UR5 rows against the
finite-difference :math:`\\ddot h + k_1\\dot h + k_0 h` of the true capsule distance.
"""

from __future__ import annotations

import numpy as np
import pytest
from barrier_reference import sliding_correction
from scipy.spatial.transform import Rotation

from hrcsafe.control import _kernels
from hrcsafe.control.barriers import ExponentialBarrier
from hrcsafe.human.skeleton import default_skeleton
from hrcsafe.human.state import HumanState
from hrcsafe.robot.model import RobotModel


def _true_params(a: np.ndarray, d1: np.ndarray, b: np.ndarray, d2: np.ndarray):
    """The closest parameters ``(s, u)`` of ``a + s d1`` and ``b + u d2`` over [0, 1]^2 by
    enumeration: the interior stationary point (if inside), the best point of each of the
    four edges, and the distance of each; the smallest wins."""
    r0 = a - b
    M = np.array([[d1 @ d1, -(d1 @ d2)], [-(d1 @ d2), d2 @ d2]])
    g = np.array([r0 @ d1, -(r0 @ d2)])
    cands = []
    if np.linalg.det(M) > 1e-14 * M[0, 0] * M[1, 1]:
        s, u = np.linalg.solve(M, -g)
        if 0 <= s <= 1 and 0 <= u <= 1:
            cands.append((s, u))
    for s in (0.0, 1.0):
        cands.append((s, float(np.clip((r0 + s * d1) @ d2 / (d2 @ d2), 0, 1))))
    for u in (0.0, 1.0):
        cands.append((float(np.clip(-(r0 - u * d2) @ d1 / (d1 @ d1), 0, 1)), u))
    dist = [np.linalg.norm(a + s * d1 - b - u * d2) for s, u in cands]
    k = int(np.argmin(dist))
    return cands[k][0], cands[k][1], dist[k]


class _Axis:
    """A segment moving rigidly: the start point on a parabola, the direction turning with
    the rotation vector :math:`\\omega t + \\alpha t^2/2`."""

    def __init__(self, rng: np.random.Generator, x0: np.ndarray, d0: np.ndarray) -> None:
        self.x0, self.d0 = x0, d0
        self.v, self.acc = rng.normal(0, 0.5, 3), rng.normal(0, 2.0, 3)
        self.w, self.alpha = rng.normal(0, 1.5, 3), rng.normal(0, 3.0, 3)

    def at(self, t: float) -> tuple[np.ndarray, np.ndarray]:
        R = Rotation.from_rotvec(self.w * t + 0.5 * self.alpha * t * t).as_matrix()
        return self.x0 + self.v * t + 0.5 * self.acc * t * t, R @ self.d0

    def point_motion(self, x: float) -> tuple[np.ndarray, np.ndarray]:
        """Velocity and acceleration at t = 0 of the point at parameter ``x``."""
        d = x * self.d0
        wd = np.cross(self.w, d)
        return self.v + wd, self.acc + np.cross(self.alpha, d) + np.cross(self.w, wd)


def _case(s: float, u: float) -> str:
    inside = [0 < s < 1, 0 < u < 1]
    return {(True, True): "interior", (False, False): "vertex"}.get(
        tuple(inside), "edge_robot_end" if not inside[0] else "edge_human_end"
    )


def _scene(rng: np.random.Generator, case: str) -> tuple[_Axis, _Axis]:
    """Two axes 0.15-0.6 m apart whose closest pair is (most likely) of the given case."""
    d1 = rng.normal(size=3)
    d1 *= rng.uniform(0.2, 0.5) / np.linalg.norm(d1)
    d2 = rng.normal(size=3)
    d2 *= rng.uniform(0.2, 0.5) / np.linalg.norm(d2)
    a = rng.normal(0, 0.3, 3)
    s0 = {"interior": 0.5, "edge_robot_end": 1.4, "edge_human_end": 0.5, "vertex": 1.4}.get(
        case, 1.02
    )  # "near_end": the robot's end point, close to sliding in
    u0 = {"edge_human_end": -0.4, "vertex": -0.4}.get(case, 0.5)
    n = np.cross(d1, d2)
    n /= np.linalg.norm(n)
    b = a + s0 * d1 - u0 * d2 + n * rng.uniform(0.15, 0.6)
    return _Axis(rng, a, d1), _Axis(rng, b, d2)


def _analytic(robot: _Axis, human: _Axis, horizon: float = 0.0):
    """``(d, fixed-pair d'', exact d'', case)`` at t = 0 from the formulas."""
    a, d1 = robot.at(0.0)
    b, d2 = human.at(0.0)
    s, u, d = _true_params(a, d1, b, d2)
    vp, ap = robot.point_motion(s)
    vq, aq = human.point_motion(u)
    r, rd, rdd = a + s * d1 - b - u * d2, vp - vq, ap - aq
    n = r / np.linalg.norm(r)
    hd = n @ rd
    fixed = n @ rdd + (rd @ rd - hd * hd) / np.linalg.norm(r)
    c = sliding_correction(
        r[None], rd[None], d1[None], np.cross(robot.w, d1)[None], d2[None],
        np.cross(human.w, d2)[None], np.array([s]), np.array([u]), True, horizon,
    )[0]  # fmt: skip
    return d, fixed, fixed - c, _case(s, u), (s, u)


def _fd(robot: _Axis, human: _Axis, step: float) -> tuple[float, tuple[str, ...]]:
    """Central second difference of the true distance, and the case at -step, 0, +step."""
    vals, cases = [], []
    for t in (-step, 0.0, step):
        a, d1 = robot.at(t)
        b, d2 = human.at(t)
        s, u, d = _true_params(a, d1, b, d2)
        vals.append(d)
        cases.append(_case(s, u))
    return (vals[0] - 2 * vals[1] + vals[2]) / step**2, tuple(cases)


@pytest.mark.parametrize("case", ["interior", "edge_robot_end", "edge_human_end", "vertex"])
def test_exact_second_derivative_matches_finite_differences_of_the_true_distance(
    case: str,
) -> None:
    rng = np.random.default_rng(
        {"interior": 1, "edge_robot_end": 2, "edge_human_end": 3}.get(case, 4)
    )
    step = 1e-4
    tested, fixed_off = 0, 0.0
    for _ in range(300):
        robot, human = _scene(rng, case)
        _, fixed, exact, got, _ = _analytic(robot, human)
        fd, cases = _fd(robot, human, step)
        if got != case or set(cases) != {case}:
            continue  # the closest pair changes case within the step: not differentiable
        tested += 1
        np.testing.assert_allclose(exact, fd, rtol=2e-4, atol=2e-4)
        fixed_off = max(fixed_off, abs(fixed - fd))
        assert exact <= fixed + 1e-12  # sliding only ever lowers the second derivative
    assert tested >= 100
    if case == "vertex":
        assert fixed_off < 1e-3  # two ends: the fixed pair is exact
    else:
        assert fixed_off > 0.05  # the fixed pair is wrong here: the test can tell them apart


def test_correction_grows_with_the_free_set_and_the_horizon() -> None:
    """Counting an end point as free only lowers d'' (the conservative one-sided value)."""
    rng = np.random.default_rng(5)
    for _ in range(500):
        robot, human = _scene(rng, str(rng.choice(["interior", "edge_robot_end", "vertex"])))
        _, _, e0, _, _ = _analytic(robot, human, horizon=0.0)
        _, _, e1, _, _ = _analytic(robot, human, horizon=0.05)
        assert e1 <= e0 + 1e-12


def test_an_end_point_about_to_slide_counts_as_sliding() -> None:
    """A closest point at the end of the robot's axis that enters the axis within the horizon
    (seen by brute force) is counted as sliding: the lower, conservative d'' of the interior
    case, not the edge case's."""
    rng = np.random.default_rng(6)
    h = 2e-3
    entering, flagged = 0, 0
    for _ in range(2000):
        robot, human = _scene(rng, "near_end")
        _, _, edge, case, _ = _analytic(robot, human, horizon=0.0)
        if case != "edge_robot_end":
            continue
        a, d1 = robot.at(h)
        b, d2 = human.at(h)
        s_h, u_h, _ = _true_params(a, d1, b, d2)
        if _case(s_h, u_h) != "interior":
            continue  # it does not start sliding within the step
        entering += 1
        _, _, ahead, _, _ = _analytic(robot, human, horizon=2 * h)
        flagged += ahead < edge - 1e-9
    assert entering >= 10
    assert (
        flagged >= 0.9 * entering
    )  # first order: a point entering by its acceleration alone is missed


def test_kernel_helper_equals_the_reference_form() -> None:
    rng = np.random.default_rng(7)
    for _ in range(300):
        r, rd, d1, e1, d2, e2 = rng.normal(0, 0.4, (6, 3))
        s, u = rng.choice([0.0, 0.3, 1.0]), rng.choice([0.0, 0.6, 1.0])
        slides, horizon = bool(rng.integers(2)), float(rng.choice([0.0, 0.01]))
        wl = np.cross(d1, e1) / (d1 @ d1)  # an angular velocity with w x d1 = e1 - (e1.d1)..
        wh = np.cross(d2, e2) / (d2 @ d2)
        a0, b0 = rng.normal(0, 0.3, (2, 3))
        p, xh = a0 + s * d1, b0 + u * d2
        p = xh + r  # any offset: the helper takes r = p - xh
        got = _kernels._sliding_correction(
            tuple(p), tuple(xh), tuple(a0), tuple(a0 + d1), tuple(b0), tuple(b0 + d2),
            tuple(rd), tuple(wl), tuple(wh), s, u, slides, horizon,
        )  # fmt: skip
        want = sliding_correction(
            r[None], rd[None], d1[None], np.cross(wl, d1)[None], d2[None],
            np.cross(wh, d2)[None], np.array([s]), np.array([u]), slides, horizon,
        )[0]  # fmt: skip
        np.testing.assert_allclose(got, want, rtol=1e-10, atol=1e-12)


@pytest.fixture(scope="module")
def ur5() -> RobotModel:
    return RobotModel.load("ur5")


def _forearm_person(p_elbow, p_wrist, v, a, w, alpha) -> HumanState:
    """A person far away but for the right forearm (elbow -> wrist), which translates with
    ``v``, ``a`` and turns with ``w``, ``alpha``; the hand is a point at the wrist."""
    sk = default_skeleton()
    J = sk.n_joints
    pos = np.array([10.0, 10.0, 10.0]) + np.arange(J)[:, None] * np.array([0.3, 0.0, 0.0])
    e, wr, hd, sh = (sk.joint_index(n) for n in ("r_elbow", "r_wrist", "r_hand", "r_shoulder"))
    pos[e], pos[wr] = p_elbow, p_wrist
    pos[hd] = p_wrist
    pos[sh] = p_elbow + 5.0 * (p_elbow - p_wrist) / np.linalg.norm(p_elbow - p_wrist)
    omega, alph = np.zeros((J, 3)), np.zeros((J, 3))
    omega[wr], alph[wr] = w, alpha
    return HumanState(
        0.0, True, pos, np.tile(v, (J, 1)), np.tile(a, (J, 1)), np.tile([1.0, 0, 0, 0], (J, 1)),
        omega, alph, np.ones(J, bool),
    )  # fmt: skip


def _true_h(ur5, sk, link: int, motion, positions: np.ndarray, t: float):
    """The true h of ``link`` at time ``t`` (brute-force capsule distance minus D_s = 0.1)
    and ``(closest human capsule, case of its closest pair)``; ``motion`` = ``(q, qd, qdd, pe,
    pw, v, a, w, alpha)``: the arm on a parabola in joint space, the forearm elbow ``pe`` ->
    wrist ``pw`` translating with ``v``, ``a`` and turning with ``w``, ``alpha``."""
    from hrcsafe.geometry.capsules import capsule_pair_distances

    q, qd, qdd, pe, pw, v, a, w, alpha = motion
    ra, rb = ur5.capsules_at(q + qd * t + 0.5 * qdd * t * t)
    R = Rotation.from_rotvec(w * t + 0.5 * alpha * t * t).as_matrix()
    e = pe + v * t + 0.5 * a * t * t
    wr = e + R @ (pw - pe)
    pos = positions.copy()
    pos[sk.joint_index("r_elbow")], pos[sk.joint_index("r_wrist")] = e, wr
    pos[sk.joint_index("r_hand")] = wr
    ha, hb = sk.capsule_endpoints(pos)
    sl = slice(link, link + 1)
    pairs = capsule_pair_distances(
        ra[sl], rb[sl], ur5.capsules.radius[sl], ha, hb, sk.capsule_radius
    )
    c = int(np.argmin(pairs.distance[0]))
    return float(pairs.distance[0, c] - 0.1), (c, _case(float(pairs.s[0, c]), float(pairs.t[0, c])))


def test_ur5_rows_follow_the_true_capsule_distance(ur5: RobotModel) -> None:
    """The exponential barrier's row gives the true distance's h'' + k1 h' + k0 h (finite
    differences of the brute-force capsule distance), not the fixed pair's."""
    rng = np.random.default_rng(8)
    sk = default_skeleton()
    k0, k1 = 25.0, 10.0
    bar = ExponentialBarrier(ur5, sk, 0.1, k0, k1, "closest", sliding=True, horizon=0.0)
    fixed_bar = ExponentialBarrier(ur5, sk, 0.1, k0, k1, "closest", sliding=False)
    checked, fixed_off = 0, 0.0
    for _ in range(500):
        q = rng.uniform(-2, 2, 6)
        qd, qdd = rng.uniform(-1, 1, 6), rng.uniform(-3, 3, 6)
        kin = ur5.kinematics(q, qd)
        link = int(rng.choice(bar.links))
        mid = 0.5 * (kin.capsule_a[link] + kin.capsule_b[link])
        axis = rng.normal(size=3)
        axis /= np.linalg.norm(axis)
        off = rng.normal(size=3)
        off *= rng.uniform(0.25, 0.45) / np.linalg.norm(off)
        centre = mid + off
        pe, pw = centre - 0.13 * axis, centre + 0.13 * axis
        v, a = rng.normal(0, 0.5, 3), rng.normal(0, 2, 3)
        w, alpha = rng.normal(0, 1.5, 3), rng.normal(0, 3, 3)
        person = _forearm_person(pe, pw, v, a, w, alpha)
        rows = bar.rows(kin, person)
        k = int(np.flatnonzero(rows.links == link)[0])
        e_i, w_i = sk.joint_index("r_elbow"), sk.joint_index("r_wrist")
        j = int(rows.human_capsule[k])
        if (sk.capsule_proximal[j], sk.capsule_distal[j]) != (e_i, w_i):
            continue

        step = 1e-4
        motion = (q, qd, qdd, pe, pw, v, a, w, alpha)
        (hm, jm), (h0, j0), (hp, jp) = (
            _true_h(ur5, sk, link, motion, person.positions, t) for t in (-step, 0.0, step)
        )
        if not (jm == j0 == jp) or j0[0] != j:
            continue  # the closest capsule or the pair's case changes within the step
        np.testing.assert_allclose(rows.h[k], h0, atol=1e-9)
        hdd = (hp - 2 * h0 + hm) / step**2
        hd = (hp - hm) / (2 * step)
        lhs = hdd + k1 * hd + k0 * h0
        got = -rows.A[k] @ qdd + rows.upper[k]
        fixed = fixed_bar.rows(kin, person)
        fixed_got = -fixed.A[k] @ qdd + fixed.upper[k]
        np.testing.assert_allclose(got, lhs, rtol=1e-3, atol=2e-3)
        fixed_off = max(fixed_off, abs(fixed_got - lhs))
        checked += 1
    assert checked >= 40
    assert fixed_off > 0.05
