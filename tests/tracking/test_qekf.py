"""Bone-orientation quaternion EKFs (the NumPy reference forms of ``filter_reference``): process
model, analytic Jacobian, tracking, sign handling."""

from __future__ import annotations

import numpy as np
import pytest
from filter_reference import (
    QuaternionEkfBank,
    ekf_initialise,
    ekf_innovation,
    ekf_predict,
    ekf_update,
    inv_batch,
    make_continuous,
    process_jacobian,
    process_model,
    right_matrix,
    rotation_angle,
)

from hrcsafe.errors import ConfigError
from hrcsafe.geometry.transforms import quat_conjugate, quat_exp, quat_log, quat_multiply
from hrcsafe.tracking.qekf import DEFAULT_EKF_Q, PAPER_EKF_Q, PAPER_EKF_R, EkfSettings, left_matrix

R_PAPER = np.diag(PAPER_EKF_R)


def _random_states(rng: np.random.Generator, n: int, w_scale: float) -> np.ndarray:
    x = np.zeros((n, 10))
    q = rng.normal(size=(n, 4))
    x[:, 0:4] = q / np.linalg.norm(q, axis=1, keepdims=True)
    x[:, 4:7] = w_scale * rng.normal(size=(n, 3))
    x[:, 7:10] = w_scale * rng.normal(size=(n, 3))
    return x


def test_multiplication_matrices_match_the_hamilton_product() -> None:
    rng = np.random.default_rng(10)
    p, q = rng.normal(size=(7, 4)), rng.normal(size=(7, 4))
    pq = quat_multiply(p, q)
    np.testing.assert_allclose(np.einsum("bij,bj->bi", left_matrix(p), q), pq, atol=1e-15)
    np.testing.assert_allclose(np.einsum("bij,bj->bi", right_matrix(q), p), pq, atol=1e-15)


def test_process_model_is_the_exponential_map_with_world_frame_omega() -> None:
    rng = np.random.default_rng(11)
    x = _random_states(rng, 8, 2.0)
    dt = rng.uniform(0.0, 0.3, 8)
    fx = process_model(x, dt)
    d = dt[:, None]
    phi = d * x[:, 4:7] + 0.5 * d * d * x[:, 7:10]
    np.testing.assert_allclose(fx[:, 0:4], quat_multiply(quat_exp(phi), x[:, 0:4]), atol=1e-14)
    np.testing.assert_allclose(fx[:, 4:7], x[:, 4:7] + d * x[:, 7:10], atol=1e-14)
    np.testing.assert_array_equal(fx[:, 7:10], x[:, 7:10])
    np.testing.assert_allclose(np.linalg.norm(fx[:, 0:4], axis=1), 1.0, atol=1e-14)
    # constant omega: q(t) = exp(omega t) ⊗ q0, so dq/dt = 0.5 [0, omega] ⊗ q (world frame)
    x[:, 7:10] = 0.0
    h = 1e-6
    qdot = (process_model(x, np.full(8, h)) - process_model(x, np.full(8, -h)))[:, :4]
    omega_q = np.concatenate([np.zeros((8, 1)), x[:, 4:7]], axis=1)
    np.testing.assert_allclose(qdot / (2 * h), 0.5 * quat_multiply(omega_q, x[:, :4]), atol=1e-8)


@pytest.mark.parametrize(
    ("w_scale", "dt_max"),
    [(2.0, 0.1), (5.0, 0.5), (1e-5, 0.04), (0.0, 0.04)],
    ids=["moderate", "large-angle", "small-angle", "zero-rate"],
)
def test_process_jacobian_matches_finite_differences(w_scale: float, dt_max: float) -> None:
    rng = np.random.default_rng(12)
    n = 9
    x = _random_states(rng, n, w_scale)
    dt = rng.uniform(0.0, dt_max, n)
    dt[0] = 0.0
    F = process_jacobian(x, dt)
    h = 1e-6
    F_num = np.empty_like(F)
    for k in range(10):
        e = np.zeros(10)
        e[k] = h
        F_num[:, :, k] = (process_model(x + e, dt) - process_model(x - e, dt)) / (2 * h)
    np.testing.assert_allclose(F, F_num, rtol=0, atol=1e-8)
    np.testing.assert_array_equal(F[0], np.eye(10))


def _rotation_measurements(
    rng: np.random.Generator, n: int, steps: int, dt: float
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """True quaternions ``(steps, n, 4)`` of constant world-frame rates, noisy measurements."""
    omega = rng.uniform(-2.0, 2.0, (n, 3))
    q0 = rng.normal(size=(n, 4))
    q0 /= np.linalg.norm(q0, axis=1, keepdims=True)
    t = np.arange(steps) * dt
    q = quat_multiply(quat_exp(t[:, None, None] * omega[None]), q0[None])
    z = q + rng.normal(size=q.shape) * np.sqrt(PAPER_EKF_R)
    z /= np.linalg.norm(z, axis=-1, keepdims=True)
    return q, z, omega


def _angle(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    return np.linalg.norm(quat_log(quat_multiply(a, quat_conjugate(b))), axis=-1)


@pytest.mark.parametrize(
    ("q_step", "w_bound", "a_bound"),
    [
        # the paper's Q: 0.035 rad/s and 0.08 rad/s^2 here
        (PAPER_EKF_Q, 0.08, 0.3),
        # the default (100 times the rate noise, measured on recorded people): 0.12 and 1.9
        (DEFAULT_EKF_Q, 0.2, 3.0),
    ],
    ids=["paper", "default"],
)
def test_tracks_a_constant_angular_velocity(
    q_step: tuple[float, float, float], w_bound: float, a_bound: float
) -> None:
    rng = np.random.default_rng(13)
    n, steps, dt = 17, 240, 1.0 / 30.0
    q_true, z, omega = _rotation_measurements(rng, n, steps, dt)
    bank = QuaternionEkfBank(n, EkfSettings(q_step=q_step))
    est = np.empty((steps, n, 10))
    for k in range(steps):
        if k:
            bank.predict(dt)
        bank.update(z[k], R_PAPER)
        est[k] = bank.x
        np.testing.assert_allclose(np.linalg.norm(bank.x[:, 0:4], axis=1), 1.0, atol=1e-12)
    burn = 60
    w_err = np.sqrt(np.mean((est[burn:, :, 4:7] - omega[None]) ** 2))
    assert w_err < w_bound, w_err  # [rad/s] for rates up to 2 rad/s per axis
    a_err = np.sqrt(np.mean(est[burn:, :, 7:10] ** 2))
    assert a_err < a_bound, a_err  # [rad/s^2] (true: 0)
    ang_est = _angle(est[burn:, :, 0:4], q_true[burn:])
    ang_raw = _angle(z[burn:], q_true[burn:])
    # smoother than the raw measurements (0.60 of their angle error here)
    assert np.sqrt(np.mean(ang_est**2)) < 0.8 * np.sqrt(np.mean(ang_raw**2))
    P = bank.P
    np.testing.assert_array_equal(P, P.transpose(0, 2, 1))
    assert np.all(np.linalg.eigvalsh(P) > 0)


def test_measurement_sign_flips_do_not_change_the_estimate() -> None:
    rng = np.random.default_rng(14)
    n, steps, dt = 5, 90, 1.0 / 30.0
    _, z, _ = _rotation_measurements(rng, n, steps, dt)
    flip = np.where(rng.random((steps, n, 1)) < 0.5, -1.0, 1.0)
    a, b = QuaternionEkfBank(n), QuaternionEkfBank(n)
    for k in range(steps):
        if k:
            a.predict(dt)
            b.predict(dt)
        d2a = a.update(z[k], R_PAPER)
        d2b = b.update(flip[k] * z[k], R_PAPER)
        if k:
            np.testing.assert_allclose(d2a, d2b, rtol=1e-9)
        # the same rotation: equal up to the overall sign fixed by the first measurement
        s = np.sign(np.sum(a.x[:, :4] * b.x[:, :4], axis=1))[:, None]
        np.testing.assert_allclose(b.x[:, :4] * s, a.x[:, :4], atol=1e-12)
        np.testing.assert_allclose(b.x[:, 4:], a.x[:, 4:], atol=1e-10)
    # without the sign handling a flipped measurement would be a 2-unit innovation
    x = a.x.copy()
    r, _ = ekf_innovation(x, a.P, -x[:, 0:4], R_PAPER)
    np.testing.assert_allclose(r, 0.0, atol=1e-15)


def test_rotation_angle_of_the_innovation() -> None:
    rng = np.random.default_rng(15)
    q = rng.normal(size=(6, 4))
    q /= np.linalg.norm(q, axis=1, keepdims=True)
    angles = np.array([0.0, 1e-4, 0.1, 1.0, 2.5, np.pi])
    axes = rng.normal(size=(6, 3))
    axes /= np.linalg.norm(axes, axis=1, keepdims=True)
    z = -quat_multiply(quat_exp(angles[:, None] * axes), q)  # sign flipped on purpose
    r = make_continuous(z, q) - q
    np.testing.assert_allclose(rotation_angle(r), angles, atol=1e-7)


def test_update_respects_the_mask_and_initialise_sets_state() -> None:
    rng = np.random.default_rng(16)
    x = _random_states(rng, 4, 1.0)
    P = np.tile(np.eye(10) * 0.01, (4, 1, 1))
    z = _random_states(rng, 4, 0.0)[:, 0:4]
    mask = np.array([True, False, True, False])
    x1, P1 = x.copy(), P.copy()
    r, S = ekf_innovation(x1, P1, z, R_PAPER)
    ekf_update(x1, P1, r, inv_batch(S), R_PAPER, mask)
    np.testing.assert_allclose(x1[~mask], x[~mask], atol=1e-15)
    np.testing.assert_array_equal(P1[~mask], P[~mask])
    assert np.all(np.abs(x1[mask] - x[mask]).max(axis=1) > 1e-3)
    np.testing.assert_allclose(np.linalg.norm(x1[:, :4], axis=1), 1.0, atol=1e-14)
    s = EkfSettings(init_omega_std=2.0, init_alpha_std=3.0)
    ekf_initialise(x1, P1, 2.0 * z, R_PAPER, ~mask, s)
    np.testing.assert_allclose(x1[~mask, :4], z[~mask], atol=1e-15)
    np.testing.assert_array_equal(x1[~mask, 4:], 0.0)
    np.testing.assert_allclose(np.diag(P1[1]), [*PAPER_EKF_R, 4, 4, 4, 9, 9, 9])


def test_scaled_process_noise_reproduces_the_paper_at_its_period() -> None:
    x = np.zeros((1, 10))
    x[0, 0] = 1.0
    P = np.zeros((1, 10, 10))
    ekf_predict(x, P, np.array([0.04]), EkfSettings(q_step=PAPER_EKF_Q))
    np.testing.assert_allclose(P[0], np.diag([1e-5] * 4 + [1e-4] * 3 + [1e-2] * 3), rtol=1e-12)
    # and the default's per-step values over one step of 0.02 s: half of them
    P[:] = 0.0
    ekf_predict(x, P, np.array([0.02]), EkfSettings())
    np.testing.assert_allclose(
        P[0], 0.5 * np.diag([1e-5] * 4 + [1e-2] * 3 + [1.0] * 3), rtol=1e-12, atol=1e-15
    )


@pytest.mark.parametrize(
    ("kwargs", "key"),
    [
        ({"q_step": (1e-5, 0.0, 1e-2)}, "tracking.process.ekf.q_step"),
        ({"q_step": (1e-5,)}, "tracking.process.ekf.q_step"),
        ({"dt_ref": -1.0}, "tracking.process.ekf.dt_ref"),
        ({"init_omega_std": float("inf")}, "tracking.process.ekf.init_omega_std"),
    ],
)
def test_settings_are_validated(kwargs: dict[str, object], key: str) -> None:
    with pytest.raises(ConfigError) as info:
        EkfSettings(**kwargs)  # type: ignore[arg-type]
    assert info.value.key == key
