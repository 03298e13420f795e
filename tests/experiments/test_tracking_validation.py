"""Section 7.1 experiments: the PUMA arm emulator, the filter validation and the occlusion run."""

from __future__ import annotations

import math
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from hrcsafe.experiments.tracking_validation import (
    SIGNALS,
    FrozenFrameFilter,
    PumaArmEmulator,
    SwayingHuman,
    occlusion_experiment,
    paper_schedule,
    preset_process,
    validate_tracking,
)
from hrcsafe.geometry.transforms import quat_conjugate, quat_multiply, quat_to_matrix
from hrcsafe.human.bone_frames import bone_frames
from hrcsafe.human.skeleton import default_skeleton
from hrcsafe.tracking.frames import SkeletonFrame

SK = default_skeleton()
FIGURES = (
    "tracking_wrist_velocity.png",
    "tracking_wrist_acceleration.png",
    "tracking_elbow_angular_velocity.png",
    "tracking_elbow_angular_acceleration.png",
)


@pytest.fixture(scope="module")
def emulator() -> PumaArmEmulator:
    return PumaArmEmulator(paper_schedule(quick=True))


@pytest.fixture(scope="module")
def validation(tmp_path_factory: pytest.TempPathFactory) -> tuple[dict[str, Any], Path]:
    out = tmp_path_factory.mktemp("validation")
    return validate_tracking(out, seed=0, quick=True), out


@pytest.fixture(scope="module")
def occlusion(tmp_path_factory: pytest.TempPathFactory) -> tuple[dict[str, Any], Path]:
    out = tmp_path_factory.mktemp("occlusion")
    return occlusion_experiment(out, seed=0, quick=True), out


# ---------------------------------------------------------------------------- the emulator


def test_schedule_moves_each_joint_by_60_degrees() -> None:
    sched = paper_schedule()
    t = np.linspace(0.0, sched.duration, 4001)
    q, qd, _ = sched(t)
    dq = q[:, :3] - sched.q0[:3]
    np.testing.assert_allclose(dq.max(axis=0), math.radians(60.0), atol=1e-9)
    np.testing.assert_allclose(q[-1], sched.q0, atol=1e-12)  # back to the T-pose
    np.testing.assert_allclose(q[:, 3:], 0.0)  # the wrist stays still
    # exact derivatives
    h = t[1] - t[0]
    np.testing.assert_allclose(qd[1:-1], (q[2:] - q[:-2]) / (2 * h), atol=1e-4)


def test_emulator_is_a_t_pose_with_the_puma_arm(emulator: PumaArmEmulator) -> None:
    s = emulator.state(0.0)
    p = s.positions
    j = {n: SK.joint_index(n) for n in SK.joint_names}
    np.testing.assert_allclose(s.velocities, 0.0)
    # the PUMA shoulder is the right shoulder; the stretched arm points to the person's right
    left = emulator.axes[0]
    arm = p[j["r_wrist"]] - p[j["r_shoulder"]]
    assert arm @ -left == pytest.approx(16 * 0.0254)
    assert abs(arm[2]) < 1e-12  # horizontal
    # the left arm is stretched sideways as well (T-pose)
    assert (p[j["l_wrist"]] - p[j["l_shoulder"]]) @ left > 0.5
    # rest quaternions: the package's bone frames of the pose
    frames, _ = bone_frames(p, SK)
    np.testing.assert_allclose(quat_to_matrix(s.quaternions), frames, atol=1e-9)


@pytest.mark.parametrize("t", [2.7, 9.3])
def test_emulator_state_is_exact_and_consistent(emulator: PumaArmEmulator, t: float) -> None:
    h = 1e-4
    s = emulator.state(t)
    sm, sp = emulator.state(t - h), emulator.state(t + h)
    np.testing.assert_allclose(s.velocities, (sp.positions - sm.positions) / (2 * h), atol=1e-6)
    np.testing.assert_allclose(
        s.accelerations, (sp.positions - 2 * s.positions + sm.positions) / h**2, atol=1e-4
    )
    # omega from the quaternions (dq/dt = 1/2 omega x q, world frame): full rate, twist included
    dq = (sp.quaternions - sm.quaternions) / (2 * h)
    w = 2.0 * quat_multiply(dq, quat_conjugate(s.quaternions))[:, 1:]
    np.testing.assert_allclose(s.omega, w, atol=1e-6)
    np.testing.assert_allclose(s.alpha, (sp.omega - sm.omega) / (2 * h), atol=1e-5)
    # bone x-axes along the bones; the forearm's rate is PUMA link 3's
    frames = quat_to_matrix(s.quaternions)
    for name in ("r_elbow", "r_wrist", "r_hand"):
        k = SK.joint_index(name)
        d = s.positions[k] - s.positions[SK.parents[k]]
        np.testing.assert_allclose(frames[k][:, 0], d / np.linalg.norm(d), atol=1e-9)
    ref = emulator.reference(t)
    jw = SK.joint_index("r_wrist")
    np.testing.assert_allclose(s.omega[jw], ref["elbow_angular_velocity"], atol=1e-12)
    np.testing.assert_allclose(s.velocities[jw], ref["wrist_velocity"], atol=1e-12)
    assert np.linalg.norm(s.omega[jw]) > 0.1  # the arm moves at these times


def test_swaying_human_is_exact() -> None:
    person = SwayingHuman(10.0)
    h = 1e-4
    s, sm, sp = person.state(3.3), person.state(3.3 - h), person.state(3.3 + h)
    np.testing.assert_allclose(s.velocities, (sp.positions - sm.positions) / (2 * h), atol=1e-8)
    np.testing.assert_allclose(
        s.accelerations, (sp.positions - 2 * s.positions + sm.positions) / h**2, atol=1e-5
    )
    np.testing.assert_allclose(person.positions(3.3), s.positions)
    assert np.abs(s.positions - person.rest_positions).max() < 0.01  # nearly still


def test_frozen_frame_filter() -> None:
    rng = np.random.default_rng(0)
    p = rng.normal(size=(SK.n_joints, 3))
    q = np.tile([1.0, 0.0, 0.0, 0.0], (SK.n_joints, 1))
    v = np.ones(SK.n_joints, dtype=bool)
    det = FrozenFrameFilter()
    assert not det.is_frozen(SkeletonFrame("a", 0.0, p, q, v, 0.05))
    assert det.is_frozen(SkeletonFrame("a", 0.033, p.copy(), q, v, 0.08))
    assert not det.is_frozen(SkeletonFrame("b", 0.034, p.copy(), q, v, 0.08))  # other camera
    assert not det.is_frozen(SkeletonFrame("a", 0.066, p + 1e-9, q, v, 0.11))
    assert det.dropped == {"a": 1}
    # frames that see nobody are never repeats (nothing to compare): a live camera in an empty
    # cell sends them at every capture
    none = np.zeros(SK.n_joints, dtype=bool)
    z = np.zeros((SK.n_joints, 3))
    for k in range(3):
        assert not det.is_frozen(SkeletonFrame("a", 0.1 + 0.033 * k, z, q, none, 0.2))
    assert det.dropped == {"a": 1}


# ---------------------------------------------------------------------------- validation


def test_validation_reports_every_signal(validation: tuple[dict[str, Any], Path]) -> None:
    r, _ = validation
    for name in SIGNALS:
        entry = r[name]
        for key in ("rmse", "lag_s", "rmse_lag_compensated", "savgol_rmse", "peak_exact"):
            assert math.isfinite(entry[key]), (name, key)
        assert math.isfinite(entry["finite_difference_rmse"])
    assert math.isfinite(r["position_rmse_raw_m"])
    assert math.isfinite(r["position_rmse_filtered_m"])
    assert math.isfinite(r["position_rmse_filtered_at_stamp_m"])


def test_validation_accuracy_bounds(validation: tuple[dict[str, Any], Path]) -> None:
    r, _ = validation
    # the filter's accelerations and angular rates beat raw finite differences (the default
    # EKF, measured on recorded people, smooths less than the paper's Q: see the paper-preset
    # test); its linear velocity (paper LKF Q: little smoothing) stays within 15 % of the peak
    # speed
    for name in ("wrist_acceleration", "elbow_angular_acceleration"):
        assert r[name]["rmse"] < 0.5 * r[name]["finite_difference_rmse"], name
    assert (
        r["elbow_angular_velocity"]["rmse"]
        < 0.8 * r["elbow_angular_velocity"]["finite_difference_rmse"]
    )
    assert r["wrist_acceleration"]["rmse"] < 0.1 * r["wrist_acceleration"]["finite_difference_rmse"]
    assert r["wrist_velocity"]["rmse"] < 0.15 * r["wrist_velocity"]["peak_exact"]
    for name in SIGNALS:
        e = r[name]
        # most of the error is delay: once aligned, within 30 % of the signal's peak (the
        # default EKF's angular acceleration on these slow moves is noise more than delay:
        # within the peak, against 28 peaks for finite differences)
        assert e["rmse_lag_compensated"] <= e["rmse"] + 1e-12
        bound = 1.0 if name == "elbow_angular_acceleration" else 0.3
        assert e["rmse_lag_compensated"] < bound * e["peak_exact"], name
        # the non-causal Savitzky-Golay reference is better than the causal filter
        assert e["savgol_rmse"] < e["rmse"], name
    # limited delay: below 0.2 s for velocities; accelerations (more smoothed) below 0.6 s
    for name in ("wrist_velocity", "elbow_angular_velocity"):
        assert 0.0 < r[name]["lag_s"] < 0.2, name
    for name in ("wrist_acceleration", "elbow_angular_acceleration"):
        assert 0.0 < r[name]["lag_s"] < 0.6, name
    # raw positions carry the paper's R (sqrt(trace) = 2.06 mm); the filter at the frame
    # stamps is no worse, extrapolated over the latency it stays within a centimetre
    assert r["position_rmse_raw_m"] == pytest.approx(math.sqrt(3.2e-6 + 8.4e-7 + 1.91e-7), rel=0.2)
    assert r["position_rmse_filtered_at_stamp_m"] < 1.1 * r["position_rmse_raw_m"]
    assert r["position_rmse_filtered_m"] < 0.01
    assert r["counters"]["frames_dropped_late"] == 0


def test_paper_preset_smooths_the_orientation_rates_more(
    validation: tuple[dict[str, Any], Path],
) -> None:
    # the paper's EKF Q (100 times less angular noise) halves the elbow's rate errors on the
    # slow PUMA moves and lags more; the position filters are the same in both presets
    paper = validate_tracking(None, seed=0, quick=True, process=preset_process("paper"))
    default, _ = validation
    for name in ("elbow_angular_velocity", "elbow_angular_acceleration"):
        assert paper[name]["rmse"] < 0.5 * paper[name]["finite_difference_rmse"], name
        assert paper[name]["rmse_lag_compensated"] < 0.3 * paper[name]["peak_exact"], name
        assert paper[name]["rmse"] < default[name]["rmse"], name
        assert paper[name]["lag_s"] > default[name]["lag_s"], name
    for name in ("wrist_velocity", "wrist_acceleration"):
        assert paper[name]["rmse"] == pytest.approx(default[name]["rmse"], rel=1e-9), name


def test_validation_figures(validation: tuple[dict[str, Any], Path]) -> None:
    r, out = validation
    for name in FIGURES:
        assert (out / name).stat().st_size > 10_000
    assert sorted(Path(f).name for f in r["figures"]) == sorted(FIGURES)


def test_validation_without_figures_is_deterministic() -> None:
    a = validate_tracking(None, seed=3, quick=True)
    b = validate_tracking(None, seed=3, quick=True)
    assert a["figures"] == []
    for name in SIGNALS:
        assert a[name] == b[name]


# ---------------------------------------------------------------------------- occlusion


def test_occlusion_stuck_episode(occlusion: tuple[dict[str, Any], Path]) -> None:
    r, _ = occlusion
    s = r["stuck_episode"]
    assert s["camera"] == "secondary"
    # the stuck camera's stale data drift away from the swaying torso; the filter follows the
    # main camera
    assert s["filter_rmse_m"] < s["stuck_camera_rmse_m"]
    assert s["filter_rmse_at_stamp_m"] < 0.5 * s["stuck_camera_rmse_m"]
    assert s["filter_rmse_at_stamp_m"] < 1.3 * s["remaining_camera_raw_rmse_m"]
    assert r["counters"]["frames_dropped_frozen"] > 0


def test_occlusion_loss_episode(occlusion: tuple[dict[str, Any], Path]) -> None:
    r, _ = occlusion
    loss = r["loss_episode"]
    assert loss["camera"] == "main"
    # only the noisier, offset secondary camera: the filter stays within its noise (outliers of
    # 5-20 cm removed by the gates)
    bound = loss["remaining_camera_raw_rmse_inliers_m"]
    assert loss["filter_rmse_at_stamp_m"] < 1.2 * bound
    assert loss["filter_rmse_m"] < 2.0 * bound
    assert loss["filter_max_error_m"] < 0.05
    assert r["overall"]["tracker_invalid_s"] == 0.0
    assert r["counters"]["positions_rejected"] > 0  # the outliers


def test_occlusion_figure(occlusion: tuple[dict[str, Any], Path]) -> None:
    r, out = occlusion
    assert (out / "tracking_occlusion.png").stat().st_size > 10_000
    assert [Path(f).name for f in r["figures"]] == ["tracking_occlusion.png"]
    for group in ("stuck_episode", "loss_episode", "overall"):
        for key, value in r[group].items():
            if key.endswith("_m"):
                assert math.isfinite(value), (group, key)
