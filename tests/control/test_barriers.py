"""Barrier rows (eqs. 7-17, 22): the reference forms against finite differences along random
trajectories, and the compiled rows against the reference forms."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest
from barrier_reference import (
    barrier_geometry,
    hocbf_cartesian_terms,
    paper_barrier,
    paper_cartesian_terms,
    reference_rows,
)

from assertions import assert_close
from hrcsafe.control.barriers import (
    BODY_PARTS,
    PART_ROW_RANGE,
    BarrierRows,
    ExponentialBarrier,
    PaperBarrier,
    SeparationBarrier,
    barrier_from_settings,
    barriers_from_settings,
)
from hrcsafe.errors import GeometryError
from hrcsafe.human.skeleton import default_skeleton
from hrcsafe.human.state import HumanState
from hrcsafe.robot.model import RobotModel
from hrcsafe.settings import controller_settings

DS = 0.1
RHO = 0.11


def _poly(c: np.ndarray, t: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Position, velocity, acceleration of x(t) = c0 + c1 t + c2 t^2 + c3 t^3."""
    x = c[0] + c[1] * t + c[2] * t**2 + c[3] * t**3
    v = c[1] + 2 * c[2] * t + 3 * c[3] * t**2
    a = 2 * c[2] + 6 * c[3] * t
    return x, v, a


def _random_pair(rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray]:
    cc = rng.normal(0, 1, (4, 3)) * [[0.0], [0.6], [1.0], [1.0]]
    ch = rng.normal(0, 1, (4, 3)) * [[0.0], [0.6], [1.0], [1.0]]
    ch[0] = rng.normal(0, 1, 3)
    ch[0] *= rng.uniform(0.3, 0.8) / np.linalg.norm(ch[0])  # 0.3-0.8 m apart
    return cc, ch


def _geometry_at(cc, ch, t):
    xc, vc, ac = _poly(cc, t)
    xh, vh, ah = _poly(ch, t)
    g = barrier_geometry(xc[None], vc[None], xh[None], vh[None], ah[None], np.array([RHO]), DS)
    return g, ac


@pytest.mark.parametrize("seed", range(20))
def test_paper_barrier_derivative_matches_finite_differences(seed: int) -> None:
    rng = np.random.default_rng(seed)
    cc, ch = _random_pair(rng)
    a_e, b_e = 2.0, 1.0
    g, ac = _geometry_at(cc, ch, 0.0)
    if g.h[0] <= 0.02:
        pytest.skip("random pair starts inside the margin")
    a_b, b_b = paper_cartesian_terms(g, a_e, b_e)
    bdot = float(a_b[0] @ ac + b_b[0])

    def B(t: float) -> float:
        gt, _ = _geometry_at(cc, ch, t)
        return float(paper_barrier(gt.h, gt.hd, a_e, b_e)[0])

    h = 1e-6
    fd = (B(h) - B(-h)) / (2 * h)
    np.testing.assert_allclose(bdot, fd, rtol=1e-5, atol=1e-6)


@pytest.mark.parametrize("seed", range(20))
def test_h_derivatives_and_hocbf_terms_match_finite_differences(seed: int) -> None:
    rng = np.random.default_rng(100 + seed)
    cc, ch = _random_pair(rng)
    g, ac = _geometry_at(cc, ch, 0.0)
    h = 1e-6
    gp, _ = _geometry_at(cc, ch, h)
    gm, _ = _geometry_at(cc, ch, -h)
    np.testing.assert_allclose(g.hd[0], (gp.h[0] - gm.h[0]) / (2 * h), rtol=1e-6, atol=1e-8)
    hdd_fd = (gp.hd[0] - gm.hd[0]) / (2 * h)
    k0, k1 = 25.0, 10.0
    c, e = hocbf_cartesian_terms(g, k0, k1)
    np.testing.assert_allclose(
        float(c[0] @ ac + e[0]), hdd_fd + k1 * g.hd[0] + k0 * g.h[0], rtol=1e-5, atol=1e-6
    )


def test_paper_barrier_properties() -> None:
    h = np.array([1e-4, 1e-2, 0.1, 1.0, 10.0])
    B = paper_barrier(h, np.zeros(5), 2.0, 1.0)
    assert np.all(np.diff(B) < 0), "B grows as the state approaches the boundary (CBF-p2)"
    assert np.all(B > 0), "B is non-negative on the safe set (CBF-p1)"
    assert np.isnan(paper_barrier(np.array([0.0, -0.1]), np.zeros(2), 2.0, 1.0)).all()
    # the input gain a_B vanishes with the approach speed (the authority loss noted in the docs)
    g = barrier_geometry(
        np.array([[0.5, 0, 0]]),
        np.zeros((1, 3)),
        np.zeros((1, 3)),
        np.zeros((1, 3)),
        np.zeros((1, 3)),
        np.array([0.1]),
        0.1,
    )
    a_b, _ = paper_cartesian_terms(g, 2.0, 1.0)
    np.testing.assert_allclose(a_b, 0.0, atol=1e-15)


def _point_human(p: np.ndarray, v: np.ndarray, a: np.ndarray) -> HumanState:
    """A rigidly translating person whose right hand shrinks to the point ``p``."""
    sk = default_skeleton()
    J = sk.n_joints
    pos = np.tile([10.0, 10.0, 10.0], (J, 1)) + np.arange(J)[:, None] * 0.01
    pos[sk.joint_index("r_wrist")] = p
    pos[sk.joint_index("r_hand")] = p
    pos[sk.joint_index("r_elbow")] = p + np.array([0.0, 0.0, 5.0])
    return HumanState(
        stamp=0.0,
        valid=True,
        positions=pos,
        velocities=np.tile(v, (J, 1)),
        accelerations=np.tile(a, (J, 1)),
        quaternions=np.tile([1.0, 0, 0, 0], (J, 1)),
        omega=np.zeros((J, 3)),
        alpha=np.zeros((J, 3)),
        joint_valid=np.ones(J, bool),
    )


@pytest.mark.parametrize("barrier", ["paper", "hocbf"])
def test_joint_space_rows_match_finite_differences(ur5: RobotModel, barrier: str) -> None:
    """Eq. 14 in q̈: the row predicts dB/dt (paper) or h'' + k1 h' + k0 h (hocbf) exactly."""
    rng = np.random.default_rng(11)
    s = controller_settings("default", {"barrier": barrier, "control_point": "midpoint"})
    builder = barrier_from_settings(ur5, default_skeleton(), s)
    q = np.array([0.2, -1.4, 1.6, -1.7, -1.5, 0.3])
    qd, qdd = rng.uniform(-0.8, 0.8, 6), rng.uniform(-2, 2, 6)
    kin = ur5.kinematics(q, qd)
    link = 4  # wrist_2
    mid = 0.5 * (kin.capsule_a[link] + kin.capsule_b[link])
    p0 = mid + np.array([0.0, 0.0, 0.45])
    vh, ah = rng.normal(0, 0.3, 3), rng.normal(0, 0.5, 3)
    rows = builder.rows(kin, _point_human(p0, vh, ah))
    k = int(np.flatnonzero(rows.links == link)[0])
    np.testing.assert_allclose(rows.human_point[k], p0, atol=1e-12)

    def h_of(t: float) -> tuple[float, float]:
        qt = q + qd * t + 0.5 * qdd * t * t
        qdt = qd + qdd * t
        kt = ur5.kinematics(qt, qdt)
        xc = 0.5 * (kt.capsule_a[link] + kt.capsule_b[link])
        vc = kt.point_velocities(0.5 * (kt.capsule_a + kt.capsule_b))[link]
        xh = p0 + vh * t + 0.5 * ah * t * t
        g = barrier_geometry(
            xc[None],
            vc[None],
            xh[None],
            (vh + ah * t)[None],
            ah[None],
            np.array(
                [
                    ur5.capsules.radius[link]
                    + default_skeleton().capsule_radius[rows.human_capsule[k]]
                ]
            ),
            s.ds,
        )
        return float(g.h[0]), float(g.hd[0])

    step = 1e-5
    (hp, hdp), (hm, hdm), (h0, hd0) = h_of(step), h_of(-step), h_of(0.0)
    np.testing.assert_allclose(rows.h[k], h0, atol=1e-12)
    if barrier == "hocbf":
        lhs = (hdp - hdm) / (2 * step) + s.k1 * hd0 + s.k0 * h0
        np.testing.assert_allclose(-rows.A[k] @ qdd + rows.upper[k], lhs, rtol=1e-5, atol=1e-5)
    else:
        Bp = paper_barrier(np.array([hp]), np.array([hdp]), s.a_e, s.b_e)[0]
        Bm = paper_barrier(np.array([hm]), np.array([hdm]), s.a_e, s.b_e)[0]
        bdot = (Bp - Bm) / (2 * step)
        np.testing.assert_allclose(
            rows.A[k] @ qdd + s.gamma / rows.barrier[k] - rows.upper[k], bdot, rtol=1e-4, atol=1e-5
        )


def test_closest_control_point_rate_matches_true_distance_rate(ur5: RobotModel) -> None:
    """With the closest axis point, h is the true capsule distance minus D_s and h' its rate."""
    from hrcsafe.geometry.capsules import capsule_pair_distances

    rng = np.random.default_rng(12)
    s = controller_settings("default", {"control_point": "closest"})
    sk = default_skeleton()
    builder = barrier_from_settings(ur5, sk, s)
    q = np.array([0.2, -1.4, 1.6, -1.7, -1.5, 0.3])
    qd = rng.uniform(-0.8, 0.8, 6)
    kin = ur5.kinematics(q, qd)
    p0 = kin.capsule_b[2] + np.array([0.1, 0.3, 0.2])
    vh = rng.normal(0, 0.3, 3)
    rows = builder.rows(kin, _point_human(p0, vh, np.zeros(3)))

    def true_d(t: float) -> np.ndarray:
        a, b = ur5.capsules_at(q + qd * t)
        hs = _point_human(p0 + vh * t, vh, np.zeros(3))
        ha, hb = sk.capsule_endpoints(hs.positions)
        d = capsule_pair_distances(a, b, ur5.capsules.radius, ha, hb, sk.capsule_radius).distance
        return d.min(axis=1)[rows.links]

    np.testing.assert_allclose(rows.distance, true_d(0.0), atol=1e-9)
    step = 1e-6
    np.testing.assert_allclose(rows.hd, (true_d(step) - true_d(-step)) / (2 * step), atol=1e-5)


def test_no_valid_human_capsule_gives_no_rows(ur5: RobotModel) -> None:
    sk = default_skeleton()
    s = controller_settings("default")
    hs = _point_human(np.zeros(3), np.zeros(3), np.zeros(3))
    hs = HumanState(
        hs.stamp,
        True,
        hs.positions,
        hs.velocities,
        hs.accelerations,
        hs.quaternions,
        hs.omega,
        hs.alpha,
        np.zeros(sk.n_joints, bool),
    )
    rows = barrier_from_settings(ur5, sk, s).rows(ur5.kinematics(np.zeros(6), np.zeros(6)), hs)
    assert rows.n == 0


def _random_person(rng: np.random.Generator, near: np.ndarray, invalid: int = 0) -> HumanState:
    J = default_skeleton().n_joints
    pos = near + rng.normal(0, 0.25, (J, 3))
    valid = np.ones(J, bool)
    valid[rng.choice(J, invalid, replace=False)] = False
    pos[~valid] = np.nan  # invalid joints may hold anything
    q = rng.normal(size=(J, 4))
    q /= np.linalg.norm(q, axis=1, keepdims=True)
    return HumanState(
        0.0,
        True,
        pos,
        rng.normal(0, 0.5, (J, 3)),
        rng.normal(0, 1.0, (J, 3)),
        q,
        rng.normal(0, 1.0, (J, 3)),
        rng.normal(0, 2.0, (J, 3)),
        valid,
    )


@pytest.mark.parametrize("barrier", ["hocbf", "paper", "separation"])
@pytest.mark.parametrize("point", ["closest", "midpoint"])
def test_compiled_rows_match_the_reference_form(ur5: RobotModel, barrier: str, point: str) -> None:
    rng = np.random.default_rng(3)
    kind = "hocbf" if barrier == "separation" else barrier
    s = controller_settings(
        "default", {"barrier": kind, "control_point": point, "separation": True}
    )
    bs = barriers_from_settings(ur5, default_skeleton(), s)
    b = bs[-1] if barrier == "separation" else bs[0]
    want_cls = {"paper": PaperBarrier, "hocbf": ExponentialBarrier, "separation": SeparationBarrier}
    assert isinstance(b, want_cls[barrier])
    part_rows = 0
    for k in range(30):
        q, qd = rng.uniform(-2, 2, 6), rng.uniform(-1, 1, 6)
        kin = ur5.kinematics(q, qd)
        human = _random_person(rng, kin.capsule_b[3] + rng.normal(0, 0.3, 3), invalid=k % 4)
        rows, want = b.rows(kin, human), reference_rows(b, kin, human)
        n = len(b.links)
        got = _first_rows(rows, n)  # the closest capsules' rows, then the body parts'
        for name in got._fields:
            g, w = getattr(got, name), getattr(want, name)
            if name in ("names", "n_violated", "ds"):
                assert g == w
            else:
                assert_close(g, w)
        assert_close(got.distance, want.distance)
        # each body part's row: the link's row toward that part alone
        sk = default_skeleton()
        for r in range(n, rows.n):
            part = rows.names[r].rsplit(":", 1)[1]
            only = np.zeros(sk.n_joints, dtype=bool)
            for c in BODY_PARTS[part]:
                c_idx = sk.capsule_names.index(c)
                only[[sk.capsule_proximal[c_idx], sk.capsule_distal[c_idx]]] = True
            masked = dataclasses.replace(human, joint_valid=human.joint_valid & only)
            ref = reference_rows(b, kin, masked)
            k = int(np.flatnonzero(b.links == rows.links[r])[0])
            assert rows.h[r] <= PART_ROW_RANGE
            assert rows.human_capsule[r] == ref.human_capsule[k] != rows.human_capsule[k]
            assert_close(rows.A[r], ref.A[k])
            assert_close(rows.upper[r], ref.upper[k])
            assert_close(rows.h[r], ref.h[k])
            part_rows += 1
    assert (part_rows > 0) == (barrier != "paper")  # the paper's barrier has no part rows


def _first_rows(rows: BarrierRows, n: int) -> BarrierRows:
    """The first ``n`` rows of ``rows``."""
    out = {}
    for name in rows._fields:
        v = getattr(rows, name)
        if name == "names":
            v = v[:n]
        elif name == "n_violated":
            v = int(rows.violated[:n].sum())
        elif name != "ds":
            v = v[:n]
        out[name] = v
    return BarrierRows(**out)


def test_several_people_take_the_closest_capsule_of_anybody(ur5: RobotModel) -> None:
    rng = np.random.default_rng(4)
    sk = default_skeleton()
    b = barrier_from_settings(ur5, sk, controller_settings("default"))
    kin = ur5.kinematics(rng.uniform(-1, 1, 6), rng.uniform(-1, 1, 6))
    far = _random_person(rng, np.array([3.0, 0.0, 0.0]))
    near = _random_person(rng, kin.capsule_b[2] + [0.3, 0.0, 0.0])
    cat = np.concatenate
    both = HumanState(
        0.0,
        True,
        cat([far.positions, near.positions]),
        cat([far.velocities, near.velocities]),
        cat([far.accelerations, near.accelerations]),
        cat([far.quaternions, near.quaternions]),
        cat([far.omega, near.omega]),
        cat([far.alpha, near.alpha]),
        cat([far.joint_valid, near.joint_valid]),
    )
    rows, alone = b.rows(kin, both), b.rows(kin, near)
    assert (rows.human_capsule >= sk.n_capsules).all()  # every link's closest is person 2's
    np.testing.assert_array_equal(rows.human_capsule - sk.n_capsules, alone.human_capsule)
    np.testing.assert_allclose(rows.upper, alone.upper, rtol=1e-12, atol=1e-12)
    odd = HumanState.invalid(0.0, sk.n_joints + 3)
    odd = dataclasses.replace(odd, valid=True, joint_valid=np.ones(sk.n_joints + 3, bool))
    with pytest.raises(GeometryError, match="multiple of"):
        b.rows(kin, odd)
