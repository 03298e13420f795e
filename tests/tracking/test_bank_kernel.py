"""The bank's compiled predict-gate-update against its NumPy reference form."""

from __future__ import annotations

import numpy as np
import pinocchio as pin

from hrcsafe.geometry.transforms import RigidTransform
from hrcsafe.human.skeleton import default_skeleton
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
