"""PUMA 260 forward kinematics and its exact link rates against finite differences."""

from __future__ import annotations

import numpy as np
import pytest

from hrcsafe.errors import ConfigError
from hrcsafe.experiments.puma260 import (
    INCH,
    PUMA260_DH,
    PUMA260_STRETCHED,
    WRIST_CENTRE_FRAME,
    Puma260,
    dh_transform,
)
from hrcsafe.geometry.transforms import RigidTransform
from hrcsafe.human.bone_frames import frame_rates

BASE = RigidTransform.from_rpy_xyz((0.3, -0.2, 1.1), (0.5, -0.4, 0.9))


def trajectory(t: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """A smooth joint trajectory with all six joints moving: q, qd, qdd of shape (..., 6)."""
    k = np.arange(1, 7)
    amp = 0.4 + 0.1 * k
    w = 0.7 + 0.35 * k
    phi = 0.3 * k
    ta = np.asarray(t, dtype=float)[..., None]
    q = amp * np.sin(w * ta + phi) + 0.1 * k
    qd = amp * w * np.cos(w * ta + phi)
    qdd = -amp * w**2 * np.sin(w * ta + phi)
    return q, qd, qdd


def test_dh_table_is_the_puma_260() -> None:
    # MEAM 520 dimensions: 13 in base height, 8 in upper arm and forearm, 2.5 in offsets
    assert PUMA260_DH[0].d == pytest.approx(0.3302)
    assert PUMA260_DH[1].a == pytest.approx(0.2032)
    assert PUMA260_DH[3].d == pytest.approx(0.2032)
    assert PUMA260_DH[1].d == PUMA260_DH[2].d == pytest.approx(-0.0635)
    assert PUMA260_DH[5].d == pytest.approx(2.5 * INCH)


def test_zero_and_stretched_poses() -> None:
    arm = Puma260()
    o = arm.frames(np.zeros(6))[:, :3, 3] / INCH
    # at q = 0: upper arm along x0, forearm up (L shape), offsets along y0
    np.testing.assert_allclose(o[1], [0, 0, 13], atol=1e-12)
    np.testing.assert_allclose(o[2], [8, 2.5, 13], atol=1e-12)
    np.testing.assert_allclose(o[WRIST_CENTRE_FRAME], [8, 5, 21], atol=1e-12)
    np.testing.assert_allclose(o[5], o[4], atol=1e-12)  # spherical wrist
    np.testing.assert_allclose(o[6], [8, 5, 23.5], atol=1e-12)
    o = arm.frames(np.array(PUMA260_STRETCHED))[:, :3, 3] / INCH
    np.testing.assert_allclose(o[WRIST_CENTRE_FRAME], [16, 5, 13], atol=1e-12)


def test_dh_transform_is_rigid_and_batched() -> None:
    T = dh_transform(0.1, 0.7, -0.2, np.linspace(-3, 3, 5))
    assert T.shape == (5, 4, 4)
    R = T[:, :3, :3]
    np.testing.assert_allclose(
        R @ np.swapaxes(R, 1, 2), np.broadcast_to(np.eye(3), R.shape), atol=1e-12
    )
    np.testing.assert_allclose(np.linalg.det(R), 1.0)


def test_base_transform_applies() -> None:
    q = trajectory(np.array(0.4))[0]
    local = Puma260().frames(q)
    world = Puma260(BASE).frames(q)
    np.testing.assert_allclose(world, BASE.matrix() @ local, atol=1e-12)


@pytest.mark.parametrize("t", [0.0, 0.37, 1.9])
def test_rates_match_finite_differences(t: float) -> None:
    arm = Puma260(BASE)
    h = 1e-4
    kin = arm.kinematics(*trajectory(np.array(t)))
    near = arm.kinematics(*trajectory(np.array([t - h, t, t + h])))
    o, R = near.origins, near.rotations
    v_fd = (o[2] - o[0]) / (2 * h)
    a_fd = (o[2] - 2 * o[1] + o[0]) / h**2
    np.testing.assert_allclose(kin.velocities, v_fd, atol=1e-6)
    np.testing.assert_allclose(kin.accelerations, a_fd, atol=2e-5)
    # omega = vee(R' R^T), alpha = vee(R'' R^T) (skew part), from the rotations alone
    w_fd, dw_fd = frame_rates(R[0], R[1], R[2], h)
    np.testing.assert_allclose(kin.omega, w_fd, atol=1e-6)
    np.testing.assert_allclose(kin.alpha, dw_fd, atol=2e-5)
    np.testing.assert_allclose(kin.alpha, (near.omega[2] - near.omega[0]) / (2 * h), atol=1e-6)
    np.testing.assert_allclose(kin.omega[0], 0.0)
    np.testing.assert_allclose(kin.velocities[0], 0.0)


def test_point_fixed_in_a_link() -> None:
    arm = Puma260(BASE)
    c = np.array([0.05, -0.02, 0.1])
    h = 1e-4
    p, v, a = arm.kinematics(*trajectory(np.array(0.8))).point(3, c)
    pp = arm.kinematics(*trajectory(np.array([0.8 - h, 0.8, 0.8 + h]))).point(3, c)[0]
    np.testing.assert_allclose(p, pp[1], atol=1e-12)
    np.testing.assert_allclose(v, (pp[2] - pp[0]) / (2 * h), atol=1e-6)
    np.testing.assert_allclose(a, (pp[2] - 2 * pp[1] + pp[0]) / h**2, atol=2e-5)


def test_link3_rate_is_the_sum_of_the_first_three_joints() -> None:
    arm = Puma260()
    q, qd, qdd = trajectory(np.array(1.2))
    kin = arm.kinematics(q, qd, qdd)
    z = kin.rotations[:3, :, 2]
    np.testing.assert_allclose(kin.omega[3], qd[:3] @ z, atol=1e-12)
    # the wrist joints do not move link 3 (nor the wrist centre)
    q2 = q.copy()
    q2[3:] += 0.5
    other = arm.kinematics(q2, qd, qdd)
    np.testing.assert_allclose(other.origins[WRIST_CENTRE_FRAME], kin.origins[WRIST_CENTRE_FRAME])
    np.testing.assert_allclose(other.omega[3], kin.omega[3])


def test_vectorised_over_time() -> None:
    arm = Puma260(BASE)
    t = np.linspace(0.0, 2.0, 7)
    batch = arm.kinematics(*trajectory(t))
    assert batch.origins.shape == (7, 7, 3)
    one = arm.kinematics(*trajectory(t[3]))
    np.testing.assert_allclose(batch.alpha[3], one.alpha, atol=1e-12)
    np.testing.assert_allclose(batch.accelerations[3], one.accelerations, atol=1e-12)


def test_bad_joint_arrays() -> None:
    with pytest.raises(ConfigError):
        Puma260().frames(np.zeros(5))
    with pytest.raises(ConfigError):
        Puma260(dh=())
    assert Puma260().n_joints == 6
