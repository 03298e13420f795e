"""Eq. 22: velocity and acceleration of a point of a rigid link, against finite differences."""

from __future__ import annotations

import numpy as np
import pytest
from barrier_reference import point_motion


def _rz(a: float) -> np.ndarray:
    c, s = np.cos(a), np.sin(a)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


def _ry(b: float) -> np.ndarray:
    c, s = np.cos(b), np.sin(b)
    return np.array([[c, 0.0, s], [0.0, 1.0, 0.0], [-s, 0.0, c]])


# a rigid body R(t) = Rz(a(t)) Ry(b(t)), origin c(t): rotation about a moving axis
def _a(t: float) -> tuple[float, float, float]:
    return 0.7 * np.sin(1.3 * t), 0.91 * np.cos(1.3 * t), -1.183 * np.sin(1.3 * t)


def _b(t: float) -> tuple[float, float, float]:
    return 0.5 * t + 0.2 * t * t, 0.5 + 0.4 * t, 0.4


def _rotation(t: float) -> np.ndarray:
    return _rz(_a(t)[0]) @ _ry(_b(t)[0])


def _origin(t: float) -> np.ndarray:
    return np.array([np.sin(t), t * t, np.cos(2 * t)])


def _omega_alpha(t: float) -> tuple[np.ndarray, np.ndarray]:
    """Known world-frame angular velocity and acceleration of the body."""
    a, da, dda = _a(t)
    _, db, ddb = _b(t)
    z = np.array([0.0, 0.0, 1.0])
    y_rot = _rz(a) @ np.array([0.0, 1.0, 0.0])
    omega = da * z + db * y_rot
    alpha = dda * z + ddb * y_rot + db * da * np.cross(z, y_rot)
    return omega, alpha


def _point(t: float, r_body: np.ndarray) -> np.ndarray:
    return _origin(t) + _rotation(t) @ r_body


def test_known_omega_is_the_body_rate() -> None:
    t, h = 0.8, 1e-6
    Rdot = (_rotation(t + h) - _rotation(t - h)) / (2 * h)
    W = Rdot @ _rotation(t).T
    omega, alpha = _omega_alpha(t)
    np.testing.assert_allclose([W[2, 1], W[0, 2], W[1, 0]], omega, atol=1e-8)
    w_fd = (_omega_alpha(t + h)[0] - _omega_alpha(t - h)[0]) / (2 * h)
    np.testing.assert_allclose(w_fd, alpha, atol=1e-7)


@pytest.mark.parametrize("t", [0.0, 0.8, 2.3])
def test_eq22_matches_finite_differences_of_a_rigid_body_point(t: float) -> None:
    r_a = np.array([0.1, -0.2, 0.05])  # J_a in the body frame [m]
    r_h = np.array([0.35, 0.1, -0.3])  # the closest point x_h, same body
    h1, h2 = 1e-5, 1e-4

    def vel(r: np.ndarray) -> np.ndarray:
        return (_point(t + h1, r) - _point(t - h1, r)) / (2 * h1)

    def acc(r: np.ndarray) -> np.ndarray:
        return (_point(t + h2, r) - 2 * _point(t, r) + _point(t - h2, r)) / h2**2

    omega, alpha = _omega_alpha(t)
    v_h, a_h = point_motion(_point(t, r_h), _point(t, r_a), vel(r_a), acc(r_a), omega, alpha)
    np.testing.assert_allclose(v_h, vel(r_h), atol=1e-8)
    np.testing.assert_allclose(a_h, acc(r_h), atol=1e-5)
    # the rotation terms matter here: dropping them is far off
    assert np.linalg.norm(a_h - acc(r_a)) > 0.1


def test_is_vectorised_and_broadcasts() -> None:
    rng = np.random.default_rng(20)
    x_h = rng.normal(size=(5, 12, 3))
    x_a, v_a, a_a = (rng.normal(size=(12, 3)) for _ in range(3))
    omega, alpha = rng.normal(size=(12, 3)), rng.normal(size=3)
    v_h, a_h = point_motion(x_h, x_a, v_a, a_a, omega, alpha)
    assert v_h.shape == a_h.shape == (5, 12, 3)
    i, j = 3, 7
    d = x_h[i, j] - x_a[j]
    np.testing.assert_allclose(v_h[i, j], v_a[j] + np.cross(omega[j], d), atol=1e-14)
    expected = a_a[j] + np.cross(omega[j], np.cross(omega[j], d)) + np.cross(alpha, d)
    np.testing.assert_allclose(a_h[i, j], expected, atol=1e-14)
    # a point at J_a moves with J_a
    v0, a0 = point_motion(x_a, x_a, v_a, a_a, omega, omega)
    np.testing.assert_array_equal(v0, v_a)
    np.testing.assert_array_equal(a0, a_a)
