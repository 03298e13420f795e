"""Trajectory generator and PD law (eq. 21)."""

from __future__ import annotations

import numpy as np
import pytest

from hrcsafe.control.nominal import PathTracker
from hrcsafe.control.pd import orientation_error, pd_acceleration
from hrcsafe.control.trajectory import CartesianPath
from hrcsafe.errors import ConfigError
from hrcsafe.settings import controller_settings

WPS = [[0.35, 0.0, 0.4], [0.45, -0.4, 0.3], [0.55, 0.0, 0.35], [0.45, 0.4, 0.3]]


@pytest.fixture(scope="module")
def path() -> CartesianPath:
    return CartesianPath(WPS, np.eye(3), speed=0.5, ramp_s=0.4)


def test_path_passes_through_waypoints_and_starts_and_ends_at_rest(path: CartesianPath) -> None:
    samples = path.sample_positions(4000)
    for w in WPS:
        assert np.min(np.linalg.norm(samples - np.asarray(w), axis=1)) < 2e-3
    for t in (0.0, path.duration):
        ref = path.exact_reference(t)
        np.testing.assert_allclose(ref.velocity, 0.0, atol=1e-12)
    np.testing.assert_allclose(path.reference(0.0).position, WPS[0], atol=1e-9)
    np.testing.assert_allclose(path.reference(path.duration).position, WPS[-1], atol=1e-9)
    assert path.reference(path.duration).done and not path.reference(0.5).done


def test_velocity_and_acceleration_are_derivatives_and_continuous(path: CartesianPath) -> None:
    h = 1e-5
    ts = np.linspace(0.01, path.duration - 0.01, 97)
    speeds = []
    for t in ts:
        r, rp, rm = (
            path.exact_reference(t),
            path.exact_reference(t + h),
            path.exact_reference(t - h),
        )
        np.testing.assert_allclose(r.velocity, (rp.position - rm.position) / (2 * h), atol=1e-5)
        np.testing.assert_allclose(r.acceleration, (rp.velocity - rm.velocity) / (2 * h), atol=2e-3)
        speeds.append(np.linalg.norm(r.velocity))
    assert max(speeds) == pytest.approx(0.5, rel=1e-3)

    # continuity: the largest step between samples halves when the sampling doubles (a jump
    # would not shrink)
    def max_steps(n: int) -> tuple[float, float]:
        t = np.linspace(0.0, path.duration, n)
        v = np.array([path.exact_reference(x).velocity for x in t])
        a = np.array([path.exact_reference(x).acceleration for x in t])
        dv = np.max(np.linalg.norm(np.diff(v, axis=0), axis=1))
        da = np.max(np.linalg.norm(np.diff(a, axis=0), axis=1))
        return float(dv), float(da)

    (dv1, da1), (dv2, da2) = max_steps(2000), max_steps(4000)
    assert dv2 < 0.6 * dv1 and da2 < 0.75 * da1


def test_tabulated_reference_matches_the_splines(path: CartesianPath) -> None:
    for t in np.linspace(0.0, path.duration, 313):
        a, b = path.reference(t), path.exact_reference(t)
        np.testing.assert_allclose(a.position, b.position, atol=1e-5)
        np.testing.assert_allclose(a.velocity, b.velocity, atol=1e-3)


@pytest.mark.parametrize(
    "bad",
    [
        {"waypoints": [[0, 0, 0]]},
        {"speed": -1.0},
        {"speed": 0.0},
        {"waypoints": [[0, 0, 0], [0, 0, 0]]},
    ],
)
def test_bad_paths_are_rejected(bad: dict) -> None:
    kw = {"waypoints": WPS, "speed": 0.5}
    kw.update(bad)
    with pytest.raises(ConfigError):
        CartesianPath(kw["waypoints"], np.eye(3), kw["speed"])


def test_pd_law_eq21() -> None:
    path = CartesianPath(WPS, np.eye(3), 0.5)
    ref = path.reference(1.0)
    kp = np.array([20, 20, 20, 10, 10, 10.0])
    kd = np.array([20, 20, 20, 10, 10, 10.0])
    x = ref.position + np.array([0.01, -0.02, 0.03])
    tw = np.array([0.1, 0.0, -0.1, 0.0, 0.2, 0.0])
    out = pd_acceleration(ref, x, np.eye(3), tw, kp, kd, feedforward=False)
    np.testing.assert_allclose(
        out[:3], kp[:3] * (ref.position - x) + kd[:3] * (ref.velocity - tw[:3])
    )
    np.testing.assert_allclose(out[3:], -kd[3:] * tw[3:])
    ff = pd_acceleration(ref, x, np.eye(3), tw, kp, kd, feedforward=True)
    np.testing.assert_allclose(ff[:3] - out[:3], ref.acceleration)
    # orientation error is the rotation vector from R to R_ref
    from scipy.spatial.transform import Rotation

    R = Rotation.from_rotvec([0.1, -0.2, 0.05]).as_matrix()
    np.testing.assert_allclose(orientation_error(np.eye(3), R), [-0.1, 0.2, -0.05], atol=1e-12)


def test_governor_holds_the_reference_when_the_robot_lags() -> None:
    path = CartesianPath(WPS, np.eye(3), 0.5)
    s = controller_settings("default")
    tr = PathTracker(path, s)

    class K:  # a robot that stays where it is
        ee_position = np.asarray(WPS[0], dtype=float)
        ee_rotation = np.eye(3)
        ee_jacobian = np.zeros((6, 6))
        qd = np.zeros(6)

    for k in range(2000):
        tr.command(0.002 * k, K())  # type: ignore[arg-type]
    # the reference moved at most governor_error away from the stuck robot, then waited
    assert np.linalg.norm(tr.reference.position - K.ee_position) <= s.governor_error + 1e-9
    assert tr.tau < 0.5 * path.duration
