"""The LKF's noise-level adaptation (``hrcsafe.tracking.lkf``) against ground truth: as smooth
as a stiff filter while a joint moves slowly, nearly as quick as an agile one in a reach."""

from __future__ import annotations

import numpy as np
import pytest

from hrcsafe.human.skeleton import default_skeleton
from hrcsafe.tracking.bank import TrackerBank
from hrcsafe.tracking.frames import SkeletonFrame
from hrcsafe.tracking.lkf import PAPER_LKF_R, LkfSettings
from hrcsafe.tracking.settings import FusionCamera, ProcessSettings

SK = default_skeleton()
RATE_HZ = 30.0
SLOW_S = (0.5, 3.0)  # a slow sway of every joint
REACH_S = (3.0, 3.8)  # then a 0.3 m reach in 0.8 s (minimum jerk: 0.7 m/s, 2.7 m/s^2 at most)


def _truth(t: float) -> tuple[np.ndarray, np.ndarray]:
    """Position [m] and velocity [m/s] of every joint at ``t`` [s]."""
    w = 2.0 * np.pi * 0.5
    p = np.array([0.02 * np.sin(w * t), 0.0, 0.0])
    v = np.array([0.02 * w * np.cos(w * t), 0.0, 0.0])
    t0, t1 = REACH_S
    s = np.clip((t - t0) / (t1 - t0), 0.0, 1.0)
    p = p + np.array([0.0, 0.3 * (10 * s**3 - 15 * s**4 + 6 * s**5), 0.0])
    if t0 < t < t1:
        v = v + np.array([0.0, 0.3 * (30 * s**2 - 60 * s**3 + 30 * s**4) / (t1 - t0), 0.0])
    base = np.linspace([0.0, 0.0, 0.0], [0.0, 0.0, 1.6], SK.n_joints)
    return base + p, np.tile(v, (SK.n_joints, 1))


def _errors(lkf: LkfSettings) -> tuple[float, float]:
    """RMS velocity error [m/s] in the slow phase and RMS position error [m] in the reach, of
    the estimate read at each frame's stamp (the same noisy frames for every filter)."""
    rng = np.random.default_rng(3)
    bank = TrackerBank(SK, {"cam": FusionCamera()}, process=ProcessSettings(lkf=lkf))
    sd = np.sqrt(np.asarray(PAPER_LKF_R))
    q = np.tile([1.0, 0.0, 0.0, 0.0], (SK.n_joints, 1))
    valid = np.ones(SK.n_joints, dtype=bool)
    slow, reach = [], []
    for k in range(int(4.2 * RATE_HZ)):
        t = k / RATE_HZ
        p, v = _truth(t)
        bank.process_or_drop(SkeletonFrame("cam", t, p + rng.normal(0.0, sd, p.shape), q, valid))
        est = bank.estimate(t)
        if SLOW_S[0] <= t < SLOW_S[1]:
            slow.append(est.velocities - v)
        elif REACH_S[0] <= t < REACH_S[1] + 0.1:
            reach.append(est.positions - p)
    rms = [float(np.sqrt(np.mean(np.sum(np.square(e), axis=-1)))) for e in (slow, reach)]
    return rms[0], rms[1]


@pytest.fixture(scope="module")
def errors() -> dict[str, tuple[float, float]]:
    return {
        "stiff": _errors(LkfSettings(model="white_jerk", jerk_psd=0.3)),
        "agile": _errors(LkfSettings(model="white_jerk", jerk_psd=100.0)),
        "adaptive": _errors(LkfSettings(model="white_jerk", jerk_psd=0.3, noise_level_max=1000.0)),
    }


def test_the_adaptive_filter_is_smooth_while_the_joint_moves_slowly(errors) -> None:
    stiff, agile, adaptive = errors["stiff"][0], errors["agile"][0], errors["adaptive"][0]
    assert stiff < agile  # the trade-off the adaptation is for
    # measured: 0.0226 m/s against 0.0204 (stiff) and 0.0728 (agile)
    assert adaptive < 1.25 * stiff and adaptive < 0.4 * agile, errors


def test_the_adaptive_filter_follows_a_quick_reach(errors) -> None:
    stiff, agile, adaptive = errors["stiff"][1], errors["agile"][1], errors["adaptive"][1]
    assert agile < stiff
    # measured: 3.45 mm against 5.26 (stiff) and 1.89 (agile)
    assert adaptive < 0.75 * stiff, errors


def test_without_adaptation_the_levels_stay_zero() -> None:
    bank = TrackerBank(SK, {"cam": FusionCamera()})
    p, _ = _truth(1.0)
    q = np.tile([1.0, 0.0, 0.0, 0.0], (SK.n_joints, 1))
    for k in range(10):
        bank.process_or_drop(SkeletonFrame("cam", k / 30, p + 0.01 * k, q, np.ones(17, bool)))
    assert not bank._state.level.any()
