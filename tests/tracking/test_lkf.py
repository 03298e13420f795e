"""Joint-position LKFs (the NumPy reference forms of ``filter_reference``): model matrices, Joseph
update, tracking accuracy and NEES consistency."""

from __future__ import annotations

import numpy as np
import pytest
from filter_reference import (
    LinearKalmanBank,
    inv_batch,
    joseph_update,
    lkf_extrapolate,
    lkf_initialise,
    lkf_innovation,
    lkf_predict,
    lkf_process_noise,
    transition_matrix,
)
from scipy.integrate import quad_vec
from scipy.stats import chi2

from hrcsafe.errors import ConfigError
from hrcsafe.tracking.lkf import PAPER_LKF_Q, PAPER_LKF_R, LkfSettings

R_PAPER = np.diag(PAPER_LKF_R)
WHITE_JERK = LkfSettings(model="white_jerk", jerk_psd=2.5)


def test_transition_and_scaled_noise_reproduce_the_paper_at_its_period() -> None:
    dt = np.array([0.0, 0.04, 0.02])
    F = transition_matrix(dt)
    np.testing.assert_array_equal(F[0], np.eye(9))
    I3 = np.eye(3)
    expected = np.block(
        [[I3, 0.04 * I3, 0.0008 * I3], [0 * I3, I3, 0.04 * I3], [0 * I3, 0 * I3, I3]]
    )
    np.testing.assert_allclose(F[1], expected, rtol=0, atol=1e-15)
    Q = lkf_process_noise(dt, LkfSettings())
    np.testing.assert_array_equal(Q[0], np.zeros((9, 9)))
    np.testing.assert_allclose(Q[1], np.diag(np.repeat(PAPER_LKF_Q, 3)), rtol=1e-12)
    # the variance injected per second does not depend on the step
    np.testing.assert_allclose(2 * Q[2], Q[1], rtol=1e-12)


def test_white_jerk_noise_is_the_exact_discretisation() -> None:
    s = LkfSettings(model="white_jerk", jerk_psd=2.5)
    dt = 0.037
    Q = lkf_process_noise(np.array([dt]), s)[0]

    def integrand(tau: float) -> np.ndarray:
        phi = transition_matrix(np.array([tau]))[0]
        g = np.zeros((9, 3))
        g[6:9] = np.eye(3)
        return phi @ g @ (s.jerk_psd * np.eye(3)) @ g.T @ phi.T

    Q_num, _ = quad_vec(integrand, 0.0, dt, epsabs=1e-16, epsrel=1e-12)
    np.testing.assert_allclose(Q, Q_num, rtol=1e-9, atol=1e-18)
    assert np.all(np.linalg.eigvalsh(Q) > 0)
    # default spectral density matches the paper's acceleration variance at 0.04 s
    Q_ref = lkf_process_noise(np.array([0.04]), LkfSettings(model="white_jerk"))[0]
    assert Q_ref[6, 6] == pytest.approx(PAPER_LKF_Q[2], rel=1e-12)


def test_batched_predict_equals_one_filter_at_a_time() -> None:
    rng = np.random.default_rng(1)
    b = 6
    x = rng.normal(size=(b, 9))
    A = rng.normal(size=(b, 9, 9))
    P = A @ A.transpose(0, 2, 1) + np.eye(9)
    dt = rng.uniform(0.0, 0.1, b)
    dt[2] = 0.0
    for model in ("scaled", "white_jerk"):
        s = LkfSettings(model=model)
        xb, Pb = x.copy(), P.copy()
        lkf_predict(xb, Pb, dt, s)
        for i in range(b):
            F = transition_matrix(dt[i : i + 1])[0]
            Q = lkf_process_noise(dt[i : i + 1], s)[0]
            np.testing.assert_allclose(xb[i], F @ x[i], rtol=1e-13, atol=1e-13)
            np.testing.assert_allclose(Pb[i], F @ P[i] @ F.T + Q, rtol=1e-12, atol=1e-12)
        np.testing.assert_array_equal(xb[2], x[2])
        np.testing.assert_array_equal(Pb[2], P[2])


def test_extrapolate_is_the_mean_prediction_and_does_not_modify() -> None:
    rng = np.random.default_rng(2)
    x = rng.normal(size=(4, 9))
    x0 = x.copy()
    dt = np.array([0.0, 0.1, -0.05, 1.0])
    out = lkf_extrapolate(x, dt)
    np.testing.assert_array_equal(x, x0)
    F = transition_matrix(dt)
    np.testing.assert_allclose(out, np.einsum("bij,bj->bi", F, x), rtol=1e-14, atol=1e-14)


def test_joseph_update_is_the_kalman_update_and_respects_the_mask() -> None:
    rng = np.random.default_rng(3)
    b = 5
    x = rng.normal(size=(b, 9))
    A = rng.normal(size=(b, 9, 9))
    P = A @ A.transpose(0, 2, 1) + 0.1 * np.eye(9)
    z = rng.normal(size=(b, 3))
    R = np.diag([0.3, 0.2, 0.1])
    r, S = lkf_innovation(x, P, z, R)
    S_inv = inv_batch(S)
    mask = np.array([True, False, True, True, False])
    x1, P1 = x.copy(), P.copy()
    joseph_update(x1, P1, r, S_inv, R, mask)
    H = np.hstack([np.eye(3), np.zeros((3, 6))])
    for i in range(b):
        if not mask[i]:
            np.testing.assert_array_equal(x1[i], x[i])
            np.testing.assert_array_equal(P1[i], P[i])
            continue
        K = P[i] @ H.T @ np.linalg.inv(H @ P[i] @ H.T + R)
        np.testing.assert_allclose(x1[i], x[i] + K @ (z[i] - H @ x[i]), rtol=1e-10, atol=1e-12)
        np.testing.assert_allclose(P1[i], (np.eye(9) - K @ H) @ P[i], rtol=1e-9, atol=1e-10)
        np.testing.assert_array_equal(P1[i], P1[i].T)


def _simulate_sinusoids(
    rng: np.random.Generator, n: int, steps: int, dt: float
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """True positions and velocities ``(steps, n, 3)`` of sinusoidal motions, and times."""
    t = np.arange(steps) * dt
    amp = rng.uniform(0.05, 0.2, (n, 3))
    freq = rng.uniform(0.2, 0.8, (n, 3))
    phase = rng.uniform(0, 2 * np.pi, (n, 3))
    w = 2 * np.pi * freq
    arg = w[None] * t[:, None, None] + phase[None]
    pos = amp[None] * np.sin(arg) + rng.uniform(-1, 1, (n, 3))[None]
    vel = amp[None] * w[None] * np.cos(arg)
    return t, pos, vel


@pytest.mark.parametrize(
    ("settings", "pos_ratio", "vel_ratio"),
    [
        # the paper's Q (position variance 1e-5 m^2 per step, above R) follows the data closely:
        # a modest but systematic improvement (0.94 and 0.83 for this seed)
        (LkfSettings(), 0.97, 0.9),
        # a white-jerk model tuned to the motion smooths more (0.86 and 0.50)
        (LkfSettings(model="white_jerk", jerk_psd=10.0), 0.9, 0.6),
    ],
)
def test_tracks_sinusoidal_motion_better_than_raw_measurements(
    settings: LkfSettings, pos_ratio: float, vel_ratio: float
) -> None:
    rng = np.random.default_rng(4)
    n, steps, dt = 17, 300, 1.0 / 30.0
    _, pos, vel = _simulate_sinusoids(rng, n, steps, dt)
    noise = rng.normal(size=(steps, n, 3)) * np.sqrt(PAPER_LKF_R)
    z = pos + noise
    bank = LinearKalmanBank(n, settings)
    est_p = np.empty_like(pos)
    est_v = np.empty_like(vel)
    for k in range(steps):
        if k:
            bank.predict(dt)
        bank.update(z[k], R_PAPER)
        est_p[k], est_v[k] = bank.x[:, 0:3], bank.x[:, 3:6]
    burn = 30
    err_p = np.sqrt(np.mean((est_p[burn:] - pos[burn:]) ** 2))
    raw_p = np.sqrt(np.mean(noise[burn:] ** 2))
    assert err_p < pos_ratio * raw_p, (err_p, raw_p)
    # velocity: better than differencing the measurements, and small in absolute terms
    fd_v = np.diff(z, axis=0) / dt
    raw_v = np.sqrt(np.mean((fd_v[burn:] - vel[burn + 1 :]) ** 2))
    err_v = np.sqrt(np.mean((est_v[burn:] - vel[burn:]) ** 2))
    assert err_v < vel_ratio * raw_v, (err_v, raw_v)
    assert err_v < 0.05, err_v  # [m/s], for peak speeds up to 1 m/s
    assert np.all(np.abs(bank.P - bank.P.transpose(0, 2, 1)) == 0)
    assert np.all(np.linalg.eigvalsh(bank.P) > 0)


def _run_mc(
    settings_filter: LkfSettings,
    runs: int,
    steps: int,
    seed: int,
    truth_settings: LkfSettings = WHITE_JERK,
) -> tuple[float, float]:
    """Average NEES (9 dof) and NIS (3 dof) of a Monte Carlo with jittered steps (20-50 ms).

    The truth is sampled from the discrete model of ``truth_settings`` (white jerk by default).
    """
    rng = np.random.default_rng(seed)
    R = np.diag([1e-4, 4e-5, 2e-5])
    sv, sa = settings_filter.init_velocity_std, settings_filter.init_acceleration_std
    x = np.zeros((runs, 9))
    x[:, 0:3] = rng.normal(size=(runs, 3))
    x[:, 3:6] = sv * rng.normal(size=(runs, 3))
    x[:, 6:9] = sa * rng.normal(size=(runs, 3))
    Lr = np.linalg.cholesky(R)
    bank = LinearKalmanBank(runs, settings_filter)
    nees, nis = [], []
    for k in range(steps):
        if k:
            dt = rng.uniform(0.02, 0.05)
            d = np.full(runs, dt)
            Q = lkf_process_noise(d[:1], truth_settings)[0]
            w = rng.normal(size=(runs, 9)) @ np.linalg.cholesky(Q).T
            x = np.einsum("ij,bj->bi", transition_matrix(d[:1])[0], x) + w
            bank.predict(d)
        z = x[:, 0:3] + rng.normal(size=(runs, 3)) @ Lr.T
        d2 = bank.update(z, R)
        if k:
            nis.append(d2)
        e = x - bank.x
        nees.append(np.einsum("bi,bij,bj->b", e, np.linalg.inv(bank.P), e))
    return float(np.mean(nees)), float(np.mean(nis))


@pytest.mark.parametrize("model", ["white_jerk", "scaled"])
def test_nees_is_consistent_for_a_correctly_modelled_motion(model: str) -> None:
    runs, steps = 100, 80
    s = LkfSettings(model=model, jerk_psd=2.5)  # type: ignore[arg-type]
    anees, anis = _run_mc(s, runs, steps, seed=5, truth_settings=s)
    # chi-square interval of a one-step average over the runs (conservative for the time average)
    lo, hi = chi2.ppf([0.0005, 0.9995], 9 * runs) / runs
    assert lo < anees < hi, (lo, anees, hi)
    lo3, hi3 = chi2.ppf([0.0005, 0.9995], 3 * runs) / runs
    assert lo3 < anis < hi3, (lo3, anis, hi3)


def test_nees_detects_a_wrongly_modelled_filter() -> None:
    # a filter that believes the jerk is 100 times smaller is overconfident: the test can fail
    anees, _ = _run_mc(LkfSettings(model="white_jerk", jerk_psd=0.025), 100, 80, seed=6)
    assert anees > chi2.ppf(0.9995, 900) / 100


def test_initialise_sets_the_measured_position_and_large_covariance() -> None:
    x = np.ones((3, 9))
    P = np.tile(np.eye(9), (3, 1, 1))
    z = np.arange(9.0).reshape(3, 3)
    s = LkfSettings(init_velocity_std=2.0, init_acceleration_std=4.0)
    lkf_initialise(x, P, z, R_PAPER, np.array([False, True, False]), s)
    np.testing.assert_array_equal(x[1], [3, 4, 5, 0, 0, 0, 0, 0, 0])
    np.testing.assert_array_equal(x[0], np.ones(9))
    np.testing.assert_allclose(np.diag(P[1]), [*PAPER_LKF_R, 4, 4, 4, 16, 16, 16])
    np.testing.assert_array_equal(P[2], np.eye(9))


@pytest.mark.parametrize(
    ("kwargs", "key"),
    [
        ({"q_step": (1e-5, -1.0, 1e-1)}, "tracking.process.lkf.q_step"),
        ({"q_step": (1e-5, 1e-2)}, "tracking.process.lkf.q_step"),
        ({"dt_ref": 0.0}, "tracking.process.lkf.dt_ref"),
        ({"model": "brownian"}, "tracking.process.lkf.model"),
        ({"jerk_psd": float("nan")}, "tracking.process.lkf.jerk_psd"),
        ({"init_velocity_std": 0.0}, "tracking.process.lkf.init_velocity_std"),
    ],
)
def test_settings_are_validated(kwargs: dict[str, object], key: str) -> None:
    with pytest.raises(ConfigError) as info:
        LkfSettings(**kwargs)  # type: ignore[arg-type]
    assert info.value.key == key
