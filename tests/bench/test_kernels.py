"""The compiled kernels against the NumPy implementations they replaced (same results to ~1e-9)."""

from __future__ import annotations

import numpy as np
import pinocchio as pin
import pytest

from hrcsafe.control._kernels import log3_kernel
from hrcsafe.control.barriers import BarrierBuilder, reference_rows
from hrcsafe.geometry import capsules as C
from hrcsafe.geometry.transforms import RigidTransform
from hrcsafe.human.skeleton import default_skeleton
from hrcsafe.human.state import HumanState
from hrcsafe.robot.model import RobotModel
from hrcsafe.settings import controller_settings
from hrcsafe.tracking import lkf, qekf
from hrcsafe.tracking.bank import TrackerBank
from hrcsafe.tracking.frames import SkeletonFrame
from hrcsafe.tracking.settings import FusionCamera, GateSettings

TOL = 1e-9


def _close(a: np.ndarray, b: np.ndarray, tol: float = TOL) -> None:
    a, b = np.asarray(a, dtype=float), np.asarray(b, dtype=float)
    assert a.shape == b.shape
    np.testing.assert_array_equal(np.isnan(a), np.isnan(b))
    np.testing.assert_array_equal(np.isinf(a), np.isinf(b))
    fin = np.isfinite(a)
    np.testing.assert_allclose(a[fin], b[fin], rtol=tol, atol=tol)


def _numpy_pairs(ra, rb, rr, ha, hb, hr, valid):  # the NumPy version the kernel replaced
    off = ~valid
    ha = np.where(off[:, None], 0.0, ha)
    hb = np.where(off[:, None], 0.0, hb)
    hr = np.where(off, 0.0, hr)
    d1, d2 = rb - ra, hb - ha
    s, t, p, q, diff, axis = C._pair_core(ra, d1, ha, d2)
    dist = axis - (rr[:, None] + hr)
    co = axis <= C.COINCIDENT_DISTANCE
    normal = np.where(
        co[..., None],
        C._fallback_normals(d1, d2),
        diff / np.where(co, 1.0, axis)[..., None],
    )
    for arr in (s, t):
        arr[:, off] = np.nan
    for arr in (p, q, normal):
        arr[:, off] = np.nan
    dist[:, off] = np.inf
    return dist, s, t, p, q, normal


def test_capsule_pairs_match_numpy_including_degenerate_cases() -> None:
    rng = np.random.default_rng(0)
    for _ in range(40):
        n, m = 6, 12
        ra, rb = rng.normal(0, 0.5, (n, 3)), rng.normal(0, 0.5, (n, 3))
        ha, hb = rng.normal(0, 0.5, (m, 3)), rng.normal(0, 0.5, (m, 3))
        rb[0] = ra[0]  # a robot sphere
        hb[1] = ha[1]  # a human sphere
        ha[2], hb[2] = ra[1] + 0.3 * (rb[1] - ra[1]), rb[1] + 0.3 * (rb[1] - ra[1])  # collinear
        hb[3] = ha[3] + (rb[2] - ra[2])  # parallel
        ha[4] = 0.5 * (ra[3] + rb[3])  # axes that touch
        hb[4] = ha[4] + np.cross(rb[3] - ra[3], [0.0, 0.0, 1.0])
        rr, hr = rng.uniform(0.02, 0.1, n), rng.uniform(0.02, 0.1, m)
        valid = rng.uniform(size=m) > 0.2
        ha[~valid] = np.nan  # invalid capsules may hold anything
        got = C.capsule_pair_distances(ra, rb, rr, ha, hb, hr, valid)
        want = _numpy_pairs(ra, rb, rr, ha, hb, hr, valid)
        for g, w in zip(got, want, strict=True):
            _close(g, w)


def test_segment_hits_match_numpy() -> None:
    rng = np.random.default_rng(1)
    p0 = rng.normal(0, 1, 3)
    p1 = rng.normal(0, 1, (30, 3))
    a, b, r = rng.normal(0, 1, (9, 3)), rng.normal(0, 1, (9, 3)), rng.uniform(0.05, 0.5, 9)
    got = C.segment_hits_capsules(p0, p1, a, b, r)
    p0b = np.broadcast_to(p0, p1.shape)
    want = C._pair_core(p0b, p1 - p0b, a, b - a)[5] < r[None, :]
    np.testing.assert_array_equal(got, want)


def _reference_kinematics(robot: RobotModel, q: np.ndarray, qd: np.ndarray) -> dict:
    """The kinematics through Pinocchio's accessors (the implementation before the kernel)."""
    m, d = robot.model, robot.data
    pin.forwardKinematics(m, d, q, qd, np.zeros(robot.nv))
    pin.computeJointJacobians(m, d, q)
    pin.updateFramePlacement(m, d, robot._ee_id)
    ids = [int(j) for j in robot.capsules.joint_ids]
    R = np.stack([d.oMi[j].rotation for j in ids])
    o = np.stack([d.oMi[j].translation for j in ids])
    vl = np.stack([d.v[j].vector for j in ids])
    al = np.stack([d.a[j].vector for j in ids])
    w = np.einsum("kij,kj->ki", R, vl[:, 3:])
    v = np.einsum("kij,kj->ki", R, vl[:, :3])
    frame = pin.ReferenceFrame.LOCAL_WORLD_ALIGNED
    return {
        "capsule_a": np.einsum("kij,kj->ki", R, robot.capsules.a_local) + o,
        "capsule_b": np.einsum("kij,kj->ki", R, robot.capsules.b_local) + o,
        "link_origin": o,
        "link_omega": w,
        "link_velocity": v,
        "link_drift_origin": np.einsum("kij,kj->ki", R, al[:, :3]) + np.cross(w, v),
        "link_drift_alpha": np.einsum("kij,kj->ki", R, al[:, 3:]),
        "link_jacobian": np.where(robot.chain_mask[:, None, :], np.asarray(d.J)[None], 0.0),
        "ee_position": np.array(d.oMf[robot._ee_id].translation),
        "ee_rotation": np.array(d.oMf[robot._ee_id].rotation),
        "ee_jacobian": np.array(pin.getFrameJacobian(m, d, robot._ee_id, frame)),
        "ee_drift": np.array(pin.getFrameClassicalAcceleration(m, d, robot._ee_id, frame).vector),
    }


@pytest.mark.parametrize("name", ["ur5", "panda"])
def test_kinematics_match_pinocchio_accessors(name: str, request) -> None:
    robot: RobotModel = request.getfixturevalue(name)
    rng = np.random.default_rng(2)
    for _ in range(20):
        q, qd = rng.uniform(-2, 2, robot.nv), rng.uniform(-2, 2, robot.nv)
        kin = robot.kinematics(q, qd)
        for key, want in _reference_kinematics(robot, q, qd).items():
            _close(getattr(kin, key), want)
        a, b = robot.capsules_at(q)
        _close(a, kin.capsule_a)
        _close(b, kin.capsule_b)
    many = robot.capsules_at_many(np.stack([q, qd]))
    _close(many[0][0], robot.capsules_at(q)[0])
    _close(many[1][1], robot.capsules_at(qd)[1])


def _random_person(rng: np.random.Generator, near: np.ndarray, invalid: int = 0) -> HumanState:
    J = default_skeleton().n_joints
    pos = near + rng.normal(0, 0.25, (J, 3))
    valid = np.ones(J, bool)
    valid[rng.choice(J, invalid, replace=False)] = False
    for a in (pos,):
        a[~valid] = np.nan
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


@pytest.mark.parametrize("barrier", ["hocbf", "paper"])
@pytest.mark.parametrize("point", ["closest", "midpoint"])
def test_barrier_rows_match_numpy(ur5: RobotModel, barrier: str, point: str) -> None:
    rng = np.random.default_rng(3)
    s = controller_settings("default", {"barrier": barrier, "control_point": point})
    builder = BarrierBuilder(ur5, default_skeleton(), s)
    for k in range(30):
        q, qd = rng.uniform(-2, 2, 6), rng.uniform(-1, 1, 6)
        kin = ur5.kinematics(q, qd)
        human = _random_person(rng, kin.capsule_b[3] + rng.normal(0, 0.3, 3), invalid=k % 4)
        got, want = builder.rows(kin, human), reference_rows(builder, kin, human)
        for name in got._fields:
            _close(getattr(got, name), getattr(want, name))


def test_several_people_take_the_closest_capsule_of_anybody(ur5: RobotModel) -> None:
    rng = np.random.default_rng(4)
    sk = default_skeleton()
    builder = BarrierBuilder(ur5, sk, controller_settings("default"))
    kin = ur5.kinematics(rng.uniform(-1, 1, 6), rng.uniform(-1, 1, 6))
    far = _random_person(rng, np.array([3.0, 0.0, 0.0]))
    near = _random_person(rng, kin.capsule_b[2] + [0.3, 0.0, 0.0])
    both = HumanState(
        0.0,
        True,
        *(np.concatenate([getattr(far, f), getattr(near, f)]) for f in (
            "positions", "velocities", "accelerations", "quaternions", "omega", "alpha",
            "joint_valid",
        )),
    )  # fmt: skip
    rows2, rows1 = builder.rows(kin, both), builder.rows(kin, near)
    _close(rows2.A, rows1.A)
    _close(rows2.upper, rows1.upper)
    np.testing.assert_array_equal(rows2.human_capsule, rows1.human_capsule + sk.n_capsules)


def test_log3_matches_pinocchio() -> None:
    rng = np.random.default_rng(5)
    out = np.empty(3)
    axes = rng.normal(size=(60, 3))
    axes /= np.linalg.norm(axes, axis=1, keepdims=True)
    angles = [0.0, 1e-9, 1e-6, 1e-4, 0.3, 1.5, 3.0, np.pi - 1e-4, np.pi - 1e-8, np.pi]
    for axis in axes:
        for ang in angles:
            R = pin.exp3(axis * ang)
            log3_kernel(R, out)
            np.testing.assert_allclose(out, pin.log3(R), atol=1e-9)


def _bank() -> TrackerBank:
    sk = default_skeleton()
    rot = pin.exp3(np.array([0.1, -0.4, 0.2]))
    cams = {
        "a": FusionCamera(),
        "b": FusionCamera(transform=RigidTransform(rot, np.array([0.2, -0.1, 0.05]))),
    }
    return TrackerBank(sk, cams, gates=GateSettings(reinit_after_s=0.1, warmup_updates=3))


def test_tracker_bank_kernel_matches_numpy() -> None:
    """Both implementations of a frame's predict-gate-update on the same noisy, jumpy,
    partly occluded and out-of-order frames: identical results and decisions."""
    rng = np.random.default_rng(6)
    a, b = _bank(), _bank()
    b._apply = b._apply_numpy  # type: ignore[method-assign]
    J = default_skeleton().n_joints
    base = rng.normal(0, 0.3, (J, 3))
    vel = rng.normal(0, 0.3, (J, 3))
    quat = np.tile([1.0, 0.0, 0.0, 0.0], (J, 1)) + rng.normal(0, 0.1, (J, 4))
    t = 0.0
    for k in range(400):
        t += rng.uniform(0.005, 0.03)
        cam = "a" if k % 3 else "b"
        late = -0.05 if k % 11 == 0 else 0.0  # some frames arrive after newer ones
        p = base + vel * t + rng.normal(0, 2e-3, (J, 3))
        if k % 37 == 0:
            p[rng.integers(J)] += 0.5  # an outlier
        qq = quat + rng.normal(0, 0.02, (J, 4))
        qq /= np.linalg.norm(qq, axis=1, keepdims=True)
        valid = rng.uniform(size=J) > 0.15
        frame = SkeletonFrame(cam, t + late, p, qq, valid)
        ra, rb = a.process_or_drop(frame), b.process_or_drop(frame)
        assert tuple(ra) == tuple(rb)
        _close(a._state.buf, b._state.buf)
        est = a.estimate(t + 0.02)
        s = a._state
        dt = t + 0.02 - s.t_f
        xl, xe = lkf.extrapolate(s.lx, dt), qekf.extrapolate(s.ex, dt)
        jv = est.joint_valid
        _close(est.positions[jv], xl[jv, 0:3])
        _close(est.velocities[jv], xl[jv, 3:6])
        _close(est.quaternions[jv], xe[jv, 0:4])
        _close(est.alpha[jv], xe[jv, 7:10])
        np.testing.assert_array_equal(jv, (t + 0.02 - s.t_acc <= 0.2).all(axis=0))
    assert a.counters.positions_rejected > 0 and a.counters.initialisations > 0


def test_copied_and_unpickled_models_read_their_own_pinocchio_data(ur5: RobotModel) -> None:
    """The kinematics kernel reads Pinocchio's memory directly: copies must not read the
    original's."""
    import copy
    import pickle

    q, qd = np.linspace(-1, 1, 6), np.linspace(0.1, 0.6, 6)
    for other in (pickle.loads(pickle.dumps(ur5)), copy.deepcopy(ur5)):
        ur5.kinematics(-q, qd)  # the original elsewhere
        got = other.kinematics(q, qd)
        for key, want in _reference_kinematics(other, q, qd).items():
            _close(getattr(got, key), want)
