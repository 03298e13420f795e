"""Rotations, unit quaternions and rigid transforms, vectorised over leading dimensions.

Conventions
-----------
* Quaternions are Hamilton, scalar first: ``q = (w, x, y, z)``, arrays of shape ``(..., 4)``.
* ``quat_to_matrix(q) @ v`` rotates ``v`` from the body frame into the world frame.
* Angular velocities are expressed in the world frame:
  :math:`\\dot q = \\tfrac12\\,\\omega \\otimes q`.
* A :class:`RigidTransform` ``T^B_A`` maps coordinates in frame ``A`` to frame ``B``; it is also
  the pose of frame ``A`` expressed in frame ``B``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from functools import cached_property

import numpy as np
from numpy.typing import ArrayLike, NDArray

from hrcsafe.errors import GeometryError

FloatArray = NDArray[np.float64]


def skew(v: ArrayLike) -> FloatArray:
    """Cross-product matrix: ``skew(a) @ b == cross(a, b)``; ``(..., 3) -> (..., 3, 3)``."""
    v = np.asarray(v, dtype=float)
    z = np.zeros(v.shape[:-1])
    x, y, w = v[..., 0], v[..., 1], v[..., 2]
    return np.stack(
        [np.stack([z, -w, y], -1), np.stack([w, z, -x], -1), np.stack([-y, x, z], -1)], -2
    )


def cross(a: FloatArray, b: FloatArray) -> FloatArray:
    """Cross product of ``(..., 3)`` arrays, cheaper than :func:`numpy.cross` on small inputs."""
    a0, a1, a2 = a[..., 0], a[..., 1], a[..., 2]
    b0, b1, b2 = b[..., 0], b[..., 1], b[..., 2]
    return np.stack([a1 * b2 - a2 * b1, a2 * b0 - a0 * b2, a0 * b1 - a1 * b0], axis=-1)


def quat_normalize(q: ArrayLike) -> FloatArray:
    """Unit quaternion(s); raises :class:`GeometryError` for a zero or non-finite quaternion."""
    q = np.asarray(q, dtype=float)
    n = np.linalg.norm(q, axis=-1, keepdims=True)
    if not (np.isfinite(n).all() and (n > 1e-12).all()):
        raise GeometryError(f"cannot normalise a zero or non-finite quaternion: {q!r}")
    return q / n


def quat_multiply(p: ArrayLike, q: ArrayLike) -> FloatArray:
    """Hamilton product ``p ⊗ q`` of ``(..., 4)`` arrays."""
    p = np.asarray(p, dtype=float)
    q = np.asarray(q, dtype=float)
    pw, px, py, pz = p[..., 0], p[..., 1], p[..., 2], p[..., 3]
    qw, qx, qy, qz = q[..., 0], q[..., 1], q[..., 2], q[..., 3]
    return np.stack(
        [
            pw * qw - px * qx - py * qy - pz * qz,
            pw * qx + px * qw + py * qz - pz * qy,
            pw * qy - px * qz + py * qw + pz * qx,
            pw * qz + px * qy - py * qx + pz * qw,
        ],
        axis=-1,
    )


def quat_conjugate(q: ArrayLike) -> FloatArray:
    """Conjugate (the inverse of a unit quaternion)."""
    q = np.asarray(q, dtype=float)
    return q * np.array([1.0, -1.0, -1.0, -1.0])


def quat_to_matrix(q: ArrayLike) -> FloatArray:
    """Rotation matrix ``(..., 3, 3)`` of unit quaternion(s) ``(..., 4)``."""
    q = np.asarray(q, dtype=float)
    w, x, y, z = q[..., 0], q[..., 1], q[..., 2], q[..., 3]
    return np.stack(
        [
            np.stack([1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)], -1),
            np.stack([2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)], -1),
            np.stack([2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)], -1),
        ],
        -2,
    )


def matrix_to_quat(R: ArrayLike) -> FloatArray:
    """Unit quaternion(s) with ``w >= 0`` of rotation matrix(ces) ``(..., 3, 3)``.

    Numerically stable for every rotation, 180 degrees included (Shepperd's method, vectorised):
    the symmetric matrix :math:`4\\,q q^T` is built from the entries of ``R`` and the row of its
    largest diagonal term (the largest :math:`|q_i|`) is normalised.

    Raises
    ------
    GeometryError
        If the last two dimensions are not ``(3, 3)``.
    """
    R = np.asarray(R, dtype=float)
    if R.ndim < 2 or R.shape[-2:] != (3, 3):
        raise GeometryError(f"rotation matrices must have shape (..., 3, 3), got {R.shape}")
    m00, m01, m02 = R[..., 0, 0], R[..., 0, 1], R[..., 0, 2]
    m10, m11, m12 = R[..., 1, 0], R[..., 1, 1], R[..., 1, 2]
    m20, m21, m22 = R[..., 2, 0], R[..., 2, 1], R[..., 2, 2]
    k0 = 1.0 + m00 + m11 + m22  # 4 w^2
    k1 = 1.0 + m00 - m11 - m22  # 4 x^2
    k2 = 1.0 - m00 + m11 - m22  # 4 y^2
    k3 = 1.0 - m00 - m11 + m22  # 4 z^2
    wx, wy, wz = m21 - m12, m02 - m20, m10 - m01  # 4 w x, 4 w y, 4 w z
    xy, xz, yz = m01 + m10, m02 + m20, m12 + m21  # 4 x y, 4 x z, 4 y z
    Q = np.stack(
        [
            np.stack([k0, wx, wy, wz], -1),
            np.stack([wx, k1, xy, xz], -1),
            np.stack([wy, xy, k2, yz], -1),
            np.stack([wz, xz, yz, k3], -1),
        ],
        -2,
    )  # (..., 4, 4) = 4 q q^T
    i = np.argmax(np.stack([k0, k1, k2, k3], -1), axis=-1)
    row = np.take_along_axis(Q, i[..., None, None], axis=-2)[..., 0, :]
    q = row / np.linalg.norm(row, axis=-1, keepdims=True)
    return q * np.where(q[..., :1] < 0, -1.0, 1.0)


def quat_exp(v: ArrayLike) -> FloatArray:
    """Quaternion of the rotation vector ``v`` [rad] (axis times angle), ``(..., 3)->(..., 4)``."""
    v = np.asarray(v, dtype=float)
    angle = np.linalg.norm(v, axis=-1, keepdims=True)
    half = 0.5 * angle
    # sin(half)/angle with its limit 1/2 at angle -> 0
    small = angle <= 1e-9
    k = np.where(small, 0.5 - angle**2 / 48, np.sin(half) / np.where(small, 1.0, angle))
    return np.concatenate([np.cos(half), k * v], axis=-1)


def quat_log(q: ArrayLike) -> FloatArray:
    """Rotation vector [rad] of unit quaternion(s), the inverse of :func:`quat_exp`.

    The shorter rotation is returned (``q`` and ``-q`` give the same vector).
    """
    q = np.asarray(q, dtype=float)
    q = q * np.where(q[..., :1] < 0, -1.0, 1.0)
    w = np.clip(q[..., :1], -1.0, 1.0)
    s = np.linalg.norm(q[..., 1:], axis=-1, keepdims=True)
    angle = 2.0 * np.arctan2(s, w)
    k = np.where(s > 1e-12, angle / np.where(s > 1e-12, s, 1.0), 2.0)
    return k * q[..., 1:]


def quat_make_continuous(q: ArrayLike, reference: ArrayLike) -> FloatArray:
    """Flip the sign of ``q`` where needed so that ``dot(q, reference) >= 0`` (same rotation)."""
    q = np.asarray(q, dtype=float)
    dot = np.sum(q * np.asarray(reference, dtype=float), axis=-1, keepdims=True)
    return np.where(dot < 0, -q, q)


def quat_rotate(q: ArrayLike, v: ArrayLike) -> FloatArray:
    """Rotate vector(s) ``v`` by unit quaternion(s) ``q``."""
    R = quat_to_matrix(q)
    return np.einsum("...ij,...j->...i", R, np.asarray(v, dtype=float))


@dataclass(frozen=True, eq=False)
class RigidTransform:
    """A rigid transform ``x_to = R @ x_from + t`` (a frame change, eq. 18 and eq. 20).

    Attributes
    ----------
    rotation : FloatArray, shape (3, 3)
        Proper rotation matrix.
    translation : FloatArray, shape (3,)
        Translation [m].
    """

    rotation: FloatArray
    translation: FloatArray

    def __post_init__(self) -> None:
        # private read-only copies: a frozen transform must not change when the caller's arrays do
        R = np.array(self.rotation, dtype=float)
        t = np.array(self.translation, dtype=float)
        if R.shape != (3, 3) or t.shape != (3,):
            raise GeometryError(
                f"rotation must be (3, 3) and translation (3,), got {R.shape} and {t.shape}"
            )
        if not (np.isfinite(R).all() and np.isfinite(t).all()):
            raise GeometryError("rigid transform with non-finite entries: all must be finite")
        if not np.allclose(R @ R.T, np.eye(3), atol=1e-6) or np.linalg.det(R) < 0:
            raise GeometryError(
                f"rotation is not a proper rotation matrix (R R^T = I, det R = +1): {R.tolist()}"
            )
        R.flags.writeable = False
        t.flags.writeable = False
        object.__setattr__(self, "rotation", R)
        object.__setattr__(self, "translation", t)

    @staticmethod
    def identity() -> RigidTransform:
        """The identity transform."""
        return RigidTransform(np.eye(3), np.zeros(3))

    @staticmethod
    def from_matrix(T: ArrayLike) -> RigidTransform:
        """From a homogeneous ``(4, 4)`` matrix."""
        T = np.asarray(T, dtype=float)
        if T.shape != (4, 4):
            raise GeometryError(f"homogeneous matrix must be (4, 4), got {T.shape}")
        return RigidTransform(T[:3, :3], T[:3, 3])

    @staticmethod
    def from_rpy_xyz(rpy: ArrayLike, xyz: ArrayLike) -> RigidTransform:
        """From roll-pitch-yaw angles [rad] and a translation [m], ``R = Rz(y) Ry(p) Rx(r)``.

        Raises
        ------
        GeometryError
            If ``rpy`` or ``xyz`` is not a 3-vector.
        """
        rpy_a = np.asarray(rpy, dtype=float)
        if rpy_a.shape != (3,):
            raise GeometryError(f"rpy must be 3 angles (roll, pitch, yaw) [rad], got {rpy_a.shape}")
        r, p, y = (float(a) for a in rpy_a)
        cr, sr, cp, sp, cy, sy = np.cos(r), np.sin(r), np.cos(p), np.sin(p), np.cos(y), np.sin(y)
        Rz = np.array([[cy, -sy, 0], [sy, cy, 0], [0, 0, 1.0]])
        Ry = np.array([[cp, 0, sp], [0, 1.0, 0], [-sp, 0, cp]])
        Rx = np.array([[1.0, 0, 0], [0, cr, -sr], [0, sr, cr]])
        return RigidTransform(Rz @ Ry @ Rx, np.asarray(xyz, dtype=float))

    @property
    def rpy(self) -> tuple[float, float, float]:
        """Roll, pitch, yaw [rad] of the rotation, ``R = Rz(y) Ry(p) Rx(r)`` (the inverse of
        :meth:`from_rpy_xyz`; pitch in [-pi/2, pi/2])."""
        R = self.rotation
        return (
            math.atan2(float(R[2, 1]), float(R[2, 2])),
            -math.asin(max(-1.0, min(1.0, float(R[2, 0])))),
            math.atan2(float(R[1, 0]), float(R[0, 0])),
        )

    def matrix(self) -> FloatArray:
        """Homogeneous ``(4, 4)`` matrix."""
        T = np.eye(4)
        T[:3, :3] = self.rotation
        T[:3, 3] = self.translation
        return T

    def apply(self, points: ArrayLike) -> FloatArray:
        """Transform points ``(..., 3)`` [m]."""
        p = np.asarray(points, dtype=float)
        if p.shape[-1:] != (3,):
            raise GeometryError(f"points must have shape (..., 3), got {p.shape}")
        return p @ self.rotation.T + self.translation

    def apply_vector(self, vectors: ArrayLike) -> FloatArray:
        """Rotate free vectors ``(..., 3)`` (velocities, accelerations): no translation."""
        v = np.asarray(vectors, dtype=float)
        if v.shape[-1:] != (3,):
            raise GeometryError(f"vectors must have shape (..., 3), got {v.shape}")
        return v @ self.rotation.T

    @cached_property
    def quaternion(self) -> FloatArray:
        """The rotation as a unit quaternion (w, x, y, z), computed once."""
        return matrix_to_quat(self.rotation)

    def apply_quat(self, q: ArrayLike) -> FloatArray:
        """Express orientations ``(..., 4)`` given in the source frame in the target frame."""
        return quat_multiply(self.quaternion, q)

    def inverse(self) -> RigidTransform:
        """The inverse transform: ``T.inverse().apply(T.apply(x)) == x``."""
        Rt = self.rotation.T
        return RigidTransform(Rt, -Rt @ self.translation)

    def __matmul__(self, other: RigidTransform) -> RigidTransform:
        """Composition: ``(A @ B).apply(x) == A.apply(B.apply(x))``."""
        return RigidTransform(
            self.rotation @ other.rotation, self.rotation @ other.translation + self.translation
        )
