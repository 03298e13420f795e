"""Tests of hrcsafe.geometry.transforms: quaternions (w, x, y, z) and rigid transforms."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

from hrcsafe.errors import GeometryError
from hrcsafe.geometry.transforms import (
    RigidTransform,
    cross,
    matrix_to_quat,
    quat_conjugate,
    quat_exp,
    quat_log,
    quat_make_continuous,
    quat_multiply,
    quat_normalize,
    quat_rotate,
    quat_to_matrix,
    skew,
)


def _random_quats(rng: np.random.Generator, n: int) -> np.ndarray:
    return quat_normalize(rng.normal(size=(n, 4)))


def _rot_x(a: float) -> np.ndarray:
    c, s = np.cos(a), np.sin(a)
    return np.array([[1, 0, 0], [0, c, -s], [0, s, c]])


def _rot_z(a: float) -> np.ndarray:
    c, s = np.cos(a), np.sin(a)
    return np.array([[c, -s, 0], [s, c, 0], [0, 0, 1]])


def test_quat_to_matrix_is_a_proper_rotation_and_matches_known_cases() -> None:
    rng = np.random.default_rng(1)
    R = quat_to_matrix(_random_quats(rng, 100))
    np.testing.assert_allclose(
        R @ np.swapaxes(R, -1, -2), np.broadcast_to(np.eye(3), R.shape), atol=1e-12
    )
    np.testing.assert_allclose(np.linalg.det(R), 1.0, rtol=0, atol=1e-12)
    half = np.pi / 4  # 90 degrees about z
    np.testing.assert_allclose(
        quat_to_matrix([np.cos(half), 0, 0, np.sin(half)]), _rot_z(np.pi / 2), atol=1e-15
    )
    np.testing.assert_allclose(quat_to_matrix([1.0, 0, 0, 0]), np.eye(3), rtol=0, atol=0)


def test_quaternion_matrix_round_trip_including_180_degrees() -> None:
    rng = np.random.default_rng(2)
    q = _random_quats(rng, 500)
    q = q * np.where(q[:, :1] < 0, -1.0, 1.0)  # matrix_to_quat returns w >= 0
    back = matrix_to_quat(quat_to_matrix(q))
    np.testing.assert_allclose(back, q, rtol=0, atol=1e-12)
    # rotations by pi (w = 0) about axes and a skew axis: every branch of Shepperd's method
    axes = np.array([[1.0, 0, 0], [0, 1, 0], [0, 0, 1], [1, 1, 0], [1, -2, 3]])
    axes /= np.linalg.norm(axes, axis=1, keepdims=True)
    q_pi = np.concatenate([np.zeros((5, 1)), axes], axis=1)
    R_pi = quat_to_matrix(q_pi)
    q_back = matrix_to_quat(R_pi)
    np.testing.assert_allclose(quat_to_matrix(q_back), R_pi, rtol=0, atol=1e-12)
    np.testing.assert_allclose(np.abs(q_back), np.abs(q_pi), rtol=0, atol=1e-12)
    # batch shape is kept
    assert matrix_to_quat(np.broadcast_to(np.eye(3), (2, 3, 3, 3))).shape == (2, 3, 4)
    with pytest.raises(GeometryError, match=r"\(\.\.\., 3, 3\)"):
        matrix_to_quat(np.eye(4))


def test_exp_log_are_inverse() -> None:
    rng = np.random.default_rng(3)
    axis = rng.normal(size=(300, 3))
    axis /= np.linalg.norm(axis, axis=1, keepdims=True)
    angle = rng.uniform(0.0, np.pi - 1e-6, size=(300, 1))
    v = axis * angle
    np.testing.assert_allclose(quat_log(quat_exp(v)), v, rtol=0, atol=1e-10)
    q = _random_quats(rng, 300)
    np.testing.assert_allclose(
        quat_to_matrix(quat_exp(quat_log(q))), quat_to_matrix(q), rtol=0, atol=1e-12
    )
    # small angles: the series branch
    tiny = np.array([[1e-12, -2e-12, 3e-12], [0.0, 0.0, 0.0]])
    np.testing.assert_allclose(quat_log(quat_exp(tiny)), tiny, rtol=0, atol=1e-24)
    np.testing.assert_allclose(quat_exp(tiny)[1], [1.0, 0, 0, 0], rtol=0, atol=0)
    # q and -q give the same (shorter) rotation vector
    np.testing.assert_allclose(quat_log(-q), quat_log(q), rtol=0, atol=1e-12)
    # exp of a rotation vector is a rotation about that axis by its norm
    np.testing.assert_allclose(
        quat_to_matrix(quat_exp([0.3, 0, 0])), _rot_x(0.3), rtol=0, atol=1e-15
    )


def test_multiply_matches_matrix_product_and_rotate() -> None:
    rng = np.random.default_rng(4)
    p, q = _random_quats(rng, 200), _random_quats(rng, 200)
    np.testing.assert_allclose(
        quat_to_matrix(quat_multiply(p, q)), quat_to_matrix(p) @ quat_to_matrix(q), atol=1e-12
    )
    np.testing.assert_allclose(
        quat_multiply(q, quat_conjugate(q)), np.tile([1.0, 0, 0, 0], (200, 1)), atol=1e-12
    )
    v = rng.normal(size=(200, 3))
    np.testing.assert_allclose(
        quat_rotate(q, v), np.einsum("nij,nj->ni", quat_to_matrix(q), v), atol=1e-12
    )
    # rotating v as the pure quaternion (0, v): q (0, v) q*
    pure = np.concatenate([np.zeros((200, 1)), v], axis=1)
    np.testing.assert_allclose(
        quat_multiply(quat_multiply(q, pure), quat_conjugate(q))[:, 1:],
        quat_rotate(q, v),
        atol=1e-12,
    )


def test_normalize_continuity_skew_cross() -> None:
    rng = np.random.default_rng(5)
    q = rng.normal(size=(50, 4))
    n = quat_normalize(q)
    np.testing.assert_allclose(np.linalg.norm(n, axis=1), 1.0, rtol=0, atol=1e-15)
    with pytest.raises(GeometryError, match="zero or non-finite"):
        quat_normalize([0.0, 0, 0, 0])
    with pytest.raises(GeometryError, match="zero or non-finite"):
        quat_normalize([np.nan, 0, 0, 1])
    flipped = quat_make_continuous(-n, n)
    np.testing.assert_allclose(flipped, n, rtol=0, atol=0)
    a, b = rng.normal(size=(50, 3)), rng.normal(size=(50, 3))
    np.testing.assert_allclose(cross(a, b), np.cross(a, b), rtol=0, atol=1e-14)
    np.testing.assert_allclose(np.einsum("nij,nj->ni", skew(a), b), np.cross(a, b), atol=1e-14)


def test_rigid_transform_inverse_compose_apply() -> None:
    rng = np.random.default_rng(6)
    A = RigidTransform(quat_to_matrix(_random_quats(rng, 1)[0]), rng.normal(size=3))
    B = RigidTransform(quat_to_matrix(_random_quats(rng, 1)[0]), rng.normal(size=3))
    x = rng.normal(size=(20, 3))
    np.testing.assert_allclose((A @ B).apply(x), A.apply(B.apply(x)), rtol=0, atol=1e-12)
    np.testing.assert_allclose(A.inverse().apply(A.apply(x)), x, rtol=0, atol=1e-12)
    np.testing.assert_allclose((A @ A.inverse()).matrix(), np.eye(4), rtol=0, atol=1e-12)
    np.testing.assert_allclose((A @ B).matrix(), A.matrix() @ B.matrix(), rtol=0, atol=1e-12)
    np.testing.assert_allclose(RigidTransform.from_matrix(A.matrix()).matrix(), A.matrix(), atol=0)
    np.testing.assert_allclose(A.apply_vector(x), x @ A.rotation.T, rtol=0, atol=1e-15)
    np.testing.assert_allclose(RigidTransform.identity().apply(x), x, rtol=0, atol=0)
    # orientations: the frame rotation composes on the left
    q = _random_quats(rng, 5)
    np.testing.assert_allclose(
        quat_to_matrix(A.apply_quat(q)), A.rotation @ quat_to_matrix(q), rtol=0, atol=1e-12
    )


def test_from_rpy_xyz() -> None:
    r, p, y = 0.1, -0.4, 2.0
    T = RigidTransform.from_rpy_xyz([r, p, y], [1.0, 2.0, 3.0])
    cp, sp = np.cos(p), np.sin(p)
    Ry = np.array([[cp, 0, sp], [0, 1, 0], [-sp, 0, cp]])
    np.testing.assert_allclose(T.rotation, _rot_z(y) @ Ry @ _rot_x(r), rtol=0, atol=1e-15)
    np.testing.assert_allclose(T.translation, [1.0, 2.0, 3.0], rtol=0, atol=0)
    with pytest.raises(GeometryError, match="rpy"):
        RigidTransform.from_rpy_xyz([0.1, 0.2], [0, 0, 0])
    with pytest.raises(GeometryError, match="translation"):
        RigidTransform.from_rpy_xyz([0.1, 0.2, 0.3], [0, 0])


def test_rigid_transform_validation_and_immutability() -> None:
    with pytest.raises(GeometryError, match="proper rotation"):
        RigidTransform(np.diag([1.0, 1.0, -1.0]), np.zeros(3))  # a reflection
    with pytest.raises(GeometryError, match="proper rotation"):
        RigidTransform(2.0 * np.eye(3), np.zeros(3))
    with pytest.raises(GeometryError, match=r"\(3, 3\)"):
        RigidTransform(np.eye(4), np.zeros(3))
    with pytest.raises(GeometryError, match="non-finite"):
        RigidTransform(np.eye(3), np.array([0.0, np.nan, 0.0]))
    with pytest.raises(GeometryError, match=r"\(4, 4\)"):
        RigidTransform.from_matrix(np.eye(3))
    T = RigidTransform.identity()
    with pytest.raises(GeometryError, match=r"\(\.\.\., 3\)"):
        T.apply(np.zeros((5, 2)))
    with pytest.raises(GeometryError, match=r"\(\.\.\., 3\)"):
        T.apply_vector(np.zeros(4))
    # the transform keeps its own read-only copies of the arrays
    R, t = np.eye(3), np.zeros(3)
    T = RigidTransform(R, t)
    t[0] = 5.0
    R[0, 0] = -1.0
    np.testing.assert_allclose(T.matrix(), np.eye(4), rtol=0, atol=0)
    with pytest.raises(ValueError, match="read-only"):
        T.translation[0] = 1.0


@given(
    roll=st.floats(-3.1, 3.1),
    pitch=st.floats(-1.5, 1.5),
    yaw=st.floats(-3.1, 3.1),
)
def test_rpy_is_the_inverse_of_from_rpy_xyz(roll: float, pitch: float, yaw: float) -> None:
    tf = RigidTransform.from_rpy_xyz([roll, pitch, yaw], [0.1, -0.2, 0.3])
    np.testing.assert_allclose(tf.rpy, (roll, pitch, yaw), rtol=0, atol=1e-9)
    again = RigidTransform.from_rpy_xyz(tf.rpy, tf.translation)
    np.testing.assert_allclose(again.rotation, tf.rotation, rtol=0, atol=1e-12)
