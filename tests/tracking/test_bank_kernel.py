"""The bank's compiled kernels (hrcsafe.tracking._kernels) against the NumPy reference forms of
``filter_reference``: the filter formulas one by one, and whole frames of the bank."""

from __future__ import annotations

import numpy as np
import pinocchio as pin
import pytest
from filter_reference import (
    apply_frame,
    ekf_extrapolate,
    ekf_predict,
    inv_batch,
    joseph_update,
    lkf_extrapolate,
    lkf_predict,
)

from assertions import assert_close
from hrcsafe.geometry.transforms import RigidTransform
from hrcsafe.human.skeleton import default_skeleton
from hrcsafe.tracking import _kernels, lkf, qekf
from hrcsafe.tracking.bank import TrackerBank
from hrcsafe.tracking.frames import SkeletonFrame
from hrcsafe.tracking.lkf import LkfSettings
from hrcsafe.tracking.qekf import EkfSettings
from hrcsafe.tracking.settings import FusionCamera, GateSettings, ProcessSettings


def _spd(rng: np.random.Generator, b: int, n: int, scale: float = 1.0) -> np.ndarray:
    A = rng.normal(size=(b, n, n))
    return scale * (A @ A.transpose(0, 2, 1) + 0.1 * np.eye(n))


def test_kernel_sizes_are_the_models() -> None:
    assert (_kernels.LKF_DIM, _kernels.POSITION_DIM) == (lkf.STATE_DIM, lkf.MEAS_DIM)
    assert (_kernels.EKF_DIM, _kernels.QUATERNION_DIM) == (qekf.STATE_DIM, qekf.MEAS_DIM)


@pytest.mark.parametrize("model", ["scaled", "white_jerk"])
def test_lkf_predict_kernel_matches_the_reference(model: str) -> None:
    rng = np.random.default_rng(20)
    b = 6
    x, P = rng.normal(size=(b, 9)), _spd(rng, b, 9)
    dt = rng.uniform(0.0, 0.1, b)
    dt[0] = 0.0
    s = LkfSettings(model=model)  # type: ignore[arg-type]
    xr, Pr = x.copy(), P.copy()
    lkf_predict(xr, Pr, dt, s)
    T = np.empty((9, 9))
    for i in range(b):
        _kernels._lkf_predict(
            x[i], P[i], dt[i], s.q_rate, model == "white_jerk", s.jerk_psd, 0.0, T
        )
    assert_close(x, xr)
    assert_close(P, Pr)


@pytest.mark.parametrize("w_scale", [0.0, 1e-5, 2.0, 5.0], ids=["zero", "small", "mid", "large"])
def test_ekf_predict_kernel_matches_the_reference(w_scale: float) -> None:
    rng = np.random.default_rng(21)
    b = 6
    x = np.zeros((b, 10))
    q = rng.normal(size=(b, 4))
    x[:, 0:4] = q / np.linalg.norm(q, axis=1, keepdims=True)
    x[:, 4:10] = w_scale * rng.normal(size=(b, 6))
    P = _spd(rng, b, 10, 0.01)
    dt = rng.uniform(0.0, 0.3, b)
    dt[0] = 0.0
    s = EkfSettings()
    xr, Pr = x.copy(), P.copy()
    ekf_predict(xr, Pr, dt, s)
    work = (np.empty(4), np.empty((4, 3)), np.empty((4, 4)), np.empty((4, 10)), np.empty((10, 10)))
    for i in range(b):
        _kernels._ekf_predict(x[i], P[i], dt[i], s.q_rate, *work)
    assert_close(x, xr)
    assert_close(P, Pr)


@pytest.mark.parametrize(("n", "m"), [(9, 3), (10, 4)])
def test_joseph_kernel_matches_the_reference(n: int, m: int) -> None:
    rng = np.random.default_rng(22)
    b = 5
    x, P = rng.normal(size=(b, n)), _spd(rng, b, n)
    r = rng.normal(size=(b, m))
    R = _spd(rng, 1, m, 0.1)[0]
    S_inv = inv_batch(P[:, :m, :m] + R)
    xr, Pr = x.copy(), P.copy()
    joseph_update(xr, Pr, r, S_inv, R)
    K, KR, T = np.empty((n, m)), np.empty((n, m)), np.empty((n, n))
    for i in range(b):
        S_inv_k, W = np.empty((m, m)), np.empty((m, m))
        _kernels._inverse(P[i, :m, :m] + R, S_inv_k, W, m)
        assert_close(S_inv_k, S_inv[i])
        _kernels._joseph(x[i], P[i], r[i], S_inv_k, R, K, KR, T, n, m)
    assert_close(x, xr)
    assert_close(P, Pr)


class ReferenceBank(TrackerBank):
    """The bank with the NumPy reference form of its frame step (everything else, the
    history and re-ordering included, is the bank's)."""

    def _apply(self, t, meas):  # type: ignore[no-untyped-def]
        return apply_frame(self, t, meas)


def _banks(model: str, noise_level_max: float = 1.0) -> tuple[TrackerBank, TrackerBank]:
    sk = default_skeleton()
    rot = pin.exp3(np.array([0.1, -0.4, 0.2]))
    cams = {
        "a": FusionCamera(),
        "b": FusionCamera(transform=RigidTransform(rot, np.array([0.2, -0.1, 0.05]))),
    }
    gates = GateSettings(reinit_after_s=0.1, warmup_updates=3)
    lkf = LkfSettings(model=model, noise_level_max=noise_level_max)  # type: ignore[arg-type]
    process = ProcessSettings(lkf=lkf)
    return (
        TrackerBank(sk, cams, process=process, gates=gates),
        ReferenceBank(sk, cams, process=process, gates=gates),
    )


@pytest.mark.parametrize(
    ("model", "noise_level_max"), [("scaled", 1.0), ("white_jerk", 1.0), ("white_jerk", 300.0)]
)
def test_tracker_bank_kernel_matches_the_reference(model: str, noise_level_max: float) -> None:
    """Both implementations of a frame's predict-gate-update on the same noisy, jumpy,
    partly occluded and out-of-order frames: identical results and decisions, the same state
    (to rounding; the noise levels included) after every frame, and the estimate the reference
    extrapolation."""
    rng = np.random.default_rng(6)
    a, b = _banks(model, noise_level_max)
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
        if k % 53 == 0:
            quat[rng.integers(J)] *= -1.0  # the same rotation, the other sign
        qq = quat + rng.normal(0, 0.02, (J, 4))
        if k % 41 == 0:
            qq[rng.integers(J)] = rng.normal(size=4)  # an orientation outlier
        qq /= np.linalg.norm(qq, axis=1, keepdims=True)
        valid = rng.uniform(size=J) > 0.15
        if k % 97 == 50:
            valid[:] = False  # a frame without any valid joint
        frame = SkeletonFrame(cam, t + late, p, qq, valid)
        ra, rb = a.process_or_drop(frame), b.process_or_drop(frame)
        assert tuple(ra) == tuple(rb)
        assert_close(a._state.buf, b._state.buf)
        est = a.estimate(t + 0.02)
        s = a._state
        dt = t + 0.02 - s.t_f
        xl, xe = lkf_extrapolate(s.lx, dt), ekf_extrapolate(s.ex, dt)
        jv = est.joint_valid
        assert_close(est.positions[jv], xl[jv, 0:3])
        assert_close(est.velocities[jv], xl[jv, 3:6])
        assert_close(est.accelerations[jv], xl[jv, 6:9])
        assert_close(est.quaternions[jv], xe[jv, 0:4])
        assert_close(est.omega[jv], xe[jv, 4:7])
        assert_close(est.alpha[jv], xe[jv, 7:10])
        np.testing.assert_array_equal(jv, (t + 0.02 - s.t_acc <= 0.2).all(axis=0))
    c = a.counters
    assert c == b.counters
    assert c.positions_rejected > 0 and c.orientations_rejected > 0 and c.initialisations > 0
    assert c.frames_reordered > 0 and c.frames_replayed > 0
    level = a._state.level
    if noise_level_max > 1.0:  # the adaptation moved, within its range
        assert level.max() > 0.0 and level.max() <= np.log(noise_level_max)
    else:
        assert not level.any()
