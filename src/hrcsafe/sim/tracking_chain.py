"""The camera tracking chain in the loop: cameras -> calibration -> filters -> Skeleton Bones.

:class:`CameraPerception` is what the controller sees when a scenario's ``tracking.mode`` is
``"cameras"`` (Fig. 7, left half):

1. **Set-up, before t = 0** (the person stands still in front of the cameras, Sections 6.1, 6.3):
   both simulated cameras record the standing pose for ``calibration_s``; the secondary-to-main
   transform is estimated from the joint pairs by minimising eq. 18; the main camera's pose in
   the robot frame comes from a marker on the table (eq. 20, marker detection with
   ``marker_noise_m`` / ``marker_noise_deg`` noise); the Skeleton Bones reference lengths are the
   median bone lengths of the standing frames, seen through the calibrated main camera.
2. **Every tracker tick**: the frames that have *arrived* by then (from either camera, in arrival
   order, possibly out of capture order), less those that repeat their camera's previous frame
   exactly (a stuck camera, :mod:`hrcsafe.tracking.stuck`), go through the bank of Kalman filters
   (:class:`~hrcsafe.tracking.bank.TrackerBank`: per-camera covariances, gates, timeouts); the
   estimate at the tick's time is corrected by Skeleton Bones and handed to the controller.
3. **Safety rule for missing body parts**: the state is *invalid* (the controller brakes) when
   the bank says so (no frame for ``timeout_s``). A joint that was tracked at set-up but has
   timed out (hidden from every camera, e.g. the far arm behind the torso when one camera is
   lost) is bounded by the skeleton: it lies within the sum of the reference bone lengths
   (Skeleton Bones) from its nearest still-tracked ancestor. If that bound comes within
   ``ds + stop_margin_m`` of the robot, the state is invalid and the robot brakes; otherwise
   the joint's capsules are left out of this cycle's barriers (they cannot be near the robot).
   A body part that vanishes *near* the robot is never silently dropped.

Ground truth is used only to place the simulated cameras' measurements and to score
(``tracking_position_rmse_m``, ``tracker_invalid_s``).
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import NDArray

from hrcsafe.errors import ConfigError
from hrcsafe.geometry.calibration import (
    CalibrationResult,
    camera_to_robot,
    estimate_rigid_transform,
)
from hrcsafe.geometry.capsules import point_capsule_distance
from hrcsafe.geometry.transforms import RigidTransform
from hrcsafe.human.bones import BoneReference, correct_bones
from hrcsafe.human.motion import HumanMotion
from hrcsafe.human.skeleton import Skeleton
from hrcsafe.human.state import HumanState
from hrcsafe.robot.model import RobotModel
from hrcsafe.sim.humans import joint_positions_many
from hrcsafe.tracking.bank import FusionCamera, FusionSettings, GateSettings, TrackerBank
from hrcsafe.tracking.cameras import CameraConfig, SimulatedCamera, default_camera_pair, look_at
from hrcsafe.tracking.frames import SkeletonFrame
from hrcsafe.tracking.lkf import PAPER_LKF_R
from hrcsafe.tracking.qekf import PAPER_EKF_R
from hrcsafe.tracking.stuck import FrozenFrameFilter

FloatArray = NDArray[np.float64]

_TRACKING_KEYS = {
    "mode",
    "timeout_s",
    "bones_epsilon_m",
    "calibration_s",
    "marker_xyz",
    "marker_noise_m",
    "marker_noise_deg",
    "secondary_noise_factor",
    "cameras",
    "latency_s",
    "warmup_s",
    "reinit_after_s",
    "stop_margin_m",
}
_CAMERA_KEYS = {
    "id",
    "eye",
    "target",
    "rate_hz",
    "phase_s",
    "latency_s",
    "latency_jitter_s",
    "clock_jitter_s",
    "noise_factor",
    "loss_windows",
    "stuck_windows",
    "outlier_probability",
    "occlusion",
}


@dataclass(frozen=True)
class TrackingSetup:
    """The tracking chain's settings (a scenario's ``[tracking]`` table).

    Attributes
    ----------
    cameras : tuple of CameraConfig
        The simulated cameras; the first is the main camera (K_A).
    noise_factors : tuple of float
        Each camera's noise standard deviation relative to the paper's R (the bank is told the
        matching covariances: per-camera noise).
    timeout_s : float
        No frame for this long -> the human state is invalid and the robot brakes.
    bones_epsilon_m : float
        Skeleton Bones threshold :math:`\\epsilon` [m].
    calibration_s : float
        Duration [s] of the standing-still recording used for eq. 18 and the bone reference.
    marker_xyz : tuple of float
        Position [m] of the calibration marker in the robot base frame (axes aligned with it).
    marker_noise_m, marker_noise_deg : float
        Noise of the marker detection in the main camera (position [m], angle [deg]).
    warmup_s : float
        The cameras and filters run this long [s] before the robot starts (the person standing
        in its start pose), so that the controller has a converged estimate at t = 0.
    reinit_after_s : float
        A joint without an accepted measurement for this long [s] is re-initialised from its
        next measurement (must be shorter than ``timeout_s``, or a joint whose measurements a
        gate keeps rejecting would time out and stop the robot before it can recover).
    stop_margin_m : float
        Extra distance [m] beyond ``ds`` within which a hidden body part's bound stops the robot.
    """

    cameras: tuple[CameraConfig, ...]
    noise_factors: tuple[float, ...]
    timeout_s: float = 0.2
    bones_epsilon_m: float = 0.03
    calibration_s: float = 1.0
    marker_xyz: tuple[float, float, float] = (0.3, -0.3, 0.0)
    marker_noise_m: float = 0.002
    marker_noise_deg: float = 0.2
    warmup_s: float = 0.5
    reinit_after_s: float = 0.1
    stop_margin_m: float = 0.1


def _windows(value: Any, key: str) -> tuple[tuple[float, float], ...]:
    if not isinstance(value, list) or not all(isinstance(w, list) and len(w) == 2 for w in value):
        raise ConfigError(key, value, "a list of [t0, t1] windows [s]")
    return tuple((float(a), float(b)) for a, b in value)


def tracking_setup(table: dict[str, Any], seed: int) -> TrackingSetup:
    """Build and validate the tracking set-up from a scenario's ``[tracking]`` table."""
    from hrcsafe.sim.scenario import check_settings_table, number, vector

    check_settings_table(table, _TRACKING_KEYS, "tracking")
    factor2 = number(table, "secondary_noise_factor", "tracking", default=3.0, positive=True)
    main, secondary = default_camera_pair(seed=seed, secondary_noise_factor=factor2)
    cams: list[CameraConfig] = []
    factors: list[float] = []
    specs = table.get("cameras")
    if specs is None:
        cams, factors = [main, secondary], [1.0, factor2]
    else:
        if not isinstance(specs, list) or not specs:
            raise ConfigError("tracking.cameras", specs, "a list of [[tracking.cameras]] tables")
        defaults = [main, secondary]
        for k, spec in enumerate(specs):
            key = f"tracking.cameras[{k}]"
            if not isinstance(spec, dict):
                raise ConfigError(key, spec, "a table")
            check_settings_table(spec, _CAMERA_KEYS, key)
            base = defaults[min(k, 1)]
            f = number(spec, "noise_factor", key, default=1.0 if k == 0 else factor2, positive=True)
            pose = base.pose
            if "eye" in spec or "target" in spec:
                pose = look_at(
                    vector(spec, "eye", key, default=tuple(base.pose.translation)),
                    vector(spec, "target", key, default=(0.45, 0.0, 0.35)),
                )
            occl = spec.get("occlusion", True)
            if not isinstance(occl, bool):
                raise ConfigError(f"{key}.occlusion", occl, "true or false")
            cams.append(
                CameraConfig(
                    camera_id=str(spec.get("id", f"camera{k}")),
                    pose=pose,
                    rate_hz=number(spec, "rate_hz", key, default=base.rate_hz, positive=True),
                    phase_s=number(spec, "phase_s", key, default=base.phase_s, nonneg=True),
                    latency_s=number(spec, "latency_s", key, default=base.latency_s, nonneg=True),
                    latency_jitter_s=number(
                        spec, "latency_jitter_s", key, default=base.latency_jitter_s, nonneg=True
                    ),
                    clock_jitter_s=number(
                        spec, "clock_jitter_s", key, default=base.clock_jitter_s, nonneg=True
                    ),
                    position_cov=f * f * np.diag(PAPER_LKF_R),
                    quaternion_cov=f * f * np.diag(PAPER_EKF_R),
                    calibration_error=base.calibration_error,
                    loss_windows=_windows(spec.get("loss_windows", []), f"{key}.loss_windows"),
                    stuck_windows=_windows(spec.get("stuck_windows", []), f"{key}.stuck_windows"),
                    outlier_probability=number(
                        spec, "outlier_probability", key, default=0.0, nonneg=True
                    ),
                    occlusion=occl,
                    seed=seed + 11 * k,
                )
            )
            factors.append(f)
        ids = [c.camera_id for c in cams]
        if len(set(ids)) != len(ids):
            raise ConfigError("tracking.cameras", ids, "unique camera ids")
    timeout = number(table, "timeout_s", "tracking", default=0.2, positive=True)
    reinit = number(table, "reinit_after_s", "tracking", default=0.1, positive=True)
    if reinit >= timeout:
        raise ConfigError(
            "tracking.reinit_after_s", reinit, f"a time < tracking.timeout_s = {timeout} s"
        )
    return TrackingSetup(
        cameras=tuple(cams),
        noise_factors=tuple(factors),
        timeout_s=timeout,
        bones_epsilon_m=number(table, "bones_epsilon_m", "tracking", default=0.03, nonneg=True),
        calibration_s=number(table, "calibration_s", "tracking", default=1.0, positive=True),
        marker_xyz=vector(table, "marker_xyz", "tracking", default=(0.3, -0.3, 0.0)),  # type: ignore[arg-type]
        marker_noise_m=number(table, "marker_noise_m", "tracking", default=0.002, nonneg=True),
        marker_noise_deg=number(table, "marker_noise_deg", "tracking", default=0.2, nonneg=True),
        warmup_s=number(table, "warmup_s", "tracking", default=0.5, nonneg=True),
        reinit_after_s=reinit,
        stop_margin_m=number(table, "stop_margin_m", "tracking", default=0.1, nonneg=True),
    )


class _Delayed:
    """A motion seen ``warmup`` seconds late: at camera time τ the person is at ``motion(τ - W)``
    (held at its first pose before that)."""

    def __init__(self, motion: HumanMotion, warmup: float) -> None:
        self.motion = motion
        self.warmup = warmup
        self.duration = motion.duration + warmup

    def state(self, t: float) -> HumanState:
        return self.motion.state(max(0.0, t - self.warmup))


class _Frozen:
    """The first instant of a motion, held still (the set-up phase)."""

    def __init__(self, motion: HumanMotion, duration: float) -> None:
        s = motion.state(0.0)
        z = np.zeros_like(s.velocities)
        self._state = HumanState(
            0.0, True, s.positions, z, z.copy(), s.quaternions, z.copy(), z.copy(), s.joint_valid
        )
        self.duration = duration

    def state(self, t: float) -> HumanState:
        return self._state


@dataclass(frozen=True, eq=False)
class Calibration:
    """Result of the set-up phase.

    Attributes
    ----------
    camera_to_robot : dict
        Camera id -> estimated transform from its data frame to the robot base frame.
    secondary : dict
        Camera id -> eq. 18 result (transform to the main camera, residuals) for each
        non-main camera.
    bones : BoneReference
        Skeleton Bones reference lengths.
    tracked : NDArray[bool]
        Joints seen during set-up (the joints the controller relies on).
    """

    camera_to_robot: dict[str, RigidTransform]
    secondary: dict[str, CalibrationResult]
    bones: BoneReference
    tracked: NDArray[np.bool_]


def calibrate(
    setup: TrackingSetup, motion: HumanMotion, skeleton: Skeleton, seed: int
) -> Calibration:
    """Simulate the set-up: eq. 18 between cameras, eq. 20 through a marker, bone reference."""
    still = _Frozen(motion, setup.calibration_s)
    frames: dict[str, list[SkeletonFrame]] = {}
    for cfg in setup.cameras:
        cam = SimulatedCamera(cfg, still, None, skeleton)
        frames[cfg.camera_id] = cam.poll(setup.calibration_s + 1.0)
    main_id = setup.cameras[0].camera_id
    main = frames[main_id]
    if not main:
        raise ConfigError("tracking.cameras[0]", main_id, "a main camera that sees the person")
    rng = np.random.default_rng(seed + 1234)
    # eq. 20: the marker's pose as the main camera detects it (with noise), and as it sits on
    # the table in the robot frame
    marker_in_robot = RigidTransform(np.eye(3), np.asarray(setup.marker_xyz, dtype=float))
    main_pose = setup.cameras[0].pose
    true_marker_in_cam = main_pose.inverse() @ marker_in_robot
    noise_rot = RigidTransform.from_rpy_xyz(
        np.radians(rng.normal(0.0, setup.marker_noise_deg, 3)),
        rng.normal(0.0, setup.marker_noise_m, 3),
    )
    marker_in_cam = setup.cameras[0].calibration_error @ noise_rot @ true_marker_in_cam
    main_to_robot = camera_to_robot(marker_in_cam, marker_in_robot)
    result: dict[str, RigidTransform] = {main_id: main_to_robot}
    secondary: dict[str, CalibrationResult] = {}
    main_p = np.stack([f.positions for f in main])
    main_v = np.stack([f.valid for f in main])
    for cfg in setup.cameras[1:]:
        fr = frames[cfg.camera_id]
        if not fr:
            raise ConfigError(
                f"tracking camera {cfg.camera_id}",
                "no frames",
                "a camera that sees the standing person during set-up",
            )
        n = min(len(fr), len(main))
        sec_p = np.stack([f.positions for f in fr[:n]])
        sec_v = np.stack([f.valid for f in fr[:n]])
        cal = estimate_rigid_transform(sec_p, main_p[:n], valid=sec_v & main_v[:n])
        secondary[cfg.camera_id] = cal
        result[cfg.camera_id] = main_to_robot @ cal.transform
    robot_p = main_to_robot.apply(main_p)
    bones = BoneReference.from_standing(robot_p, main_v, skeleton, allow_unseen=True)
    tracked: NDArray[np.bool_] = np.asarray(main_v.any(axis=0), dtype=bool)
    return Calibration(result, secondary, bones, tracked)


def _chain_lengths(skeleton: Skeleton, bones: BoneReference) -> FloatArray:
    """Per joint, the reference length [m] of the bone ending at it (a generous 0.5 m where
    the reference is unknown)."""
    lengths = np.asarray(bones.lengths, dtype=float).copy()
    lengths[~np.isfinite(lengths)] = 0.5
    lengths[skeleton.parents < 0] = 0.0
    return lengths


class CameraPerception:
    """The controller's view of the person through simulated cameras (module docstring)."""

    mode = "cameras"

    def __init__(
        self,
        motion: HumanMotion,
        skeleton: Skeleton,
        robot: RobotModel,
        scenario: Any,
        ds: float,
    ) -> None:
        self.motion = motion
        self.skeleton = skeleton
        self.robot = robot
        self.setup = tracking_setup(dict(scenario.tracking), int(scenario.seed))
        self.calibration = calibrate(self.setup, motion, skeleton, int(scenario.seed))
        fusion_cams = {
            cfg.camera_id: FusionCamera(
                transform=self.calibration.camera_to_robot[cfg.camera_id],
                position_var=tuple(f * f * v for v in PAPER_LKF_R),  # type: ignore[arg-type]
                quaternion_var=tuple(f * f * v for v in PAPER_EKF_R),  # type: ignore[arg-type]
            )
            for cfg, f in zip(self.setup.cameras, self.setup.noise_factors, strict=True)
        }
        self.bank = TrackerBank(
            skeleton,
            fusion_cams,
            gates=GateSettings(reinit_after_s=self.setup.reinit_after_s),
            fusion=FusionSettings(timeout_s=self.setup.timeout_s),
        )
        # camera/filter time runs ``warmup_s`` ahead of the loop's time (see TrackingSetup)
        self._w = self.setup.warmup_s
        seen = _Delayed(motion, self._w)
        self._q: FloatArray = np.zeros(robot.nv)
        self._caps: tuple[FloatArray, FloatArray, FloatArray] | None = None
        self.cameras = [
            SimulatedCamera(cfg, seen, self._robot_capsules, skeleton) for cfg in self.setup.cameras
        ]
        self.ds = float(ds)  # the controller's D_s, for the hidden-part rule
        self._reach = _chain_lengths(skeleton, self.calibration.bones)
        self._hidden_brakes = 0
        self._frozen = FrozenFrameFilter()
        self._last_t = 0.0
        self._invalid_s = 0.0
        self._est_t: list[float] = []
        self._est_p: list[FloatArray] = []
        self._est_v: list[NDArray[np.bool_]] = []
        self._bones_corrected = 0
        self._frames = 0
        self._ticks = 0

    def _robot_capsules(self, t: float) -> tuple[FloatArray, FloatArray, FloatArray]:
        # the robot's configuration of this tick (every capture polled in it sees the same)
        if self._caps is None:
            a, b = self.robot.capsules_at(self._q)
            self._caps = (a, b, self.robot.capsules.radius)
        return self._caps

    def observe(self, t: float, q: FloatArray) -> HumanState:
        self._q = np.asarray(q, dtype=float)
        self._caps = None
        arrived: list[SkeletonFrame] = []
        tau = t + self._w
        for cam in self.cameras:
            arrived.extend(cam.poll(tau))
        arrived.sort(key=lambda f: f.arrival)
        for f in arrived:
            if not self._frozen.is_frozen(f):
                self.bank.process_or_drop(f)
        self._frames += len(arrived)
        est = dataclasses.replace(self.bank.estimate(tau), stamp=t)
        dt = max(0.0, t - self._last_t)
        self._last_t = t
        self._ticks += 1
        if est.valid:
            missing = self.calibration.tracked & ~est.joint_valid
            if missing.any() and self._hidden_part_near_robot(est, missing):
                self._hidden_brakes += 1
                est = HumanState.invalid(t, self.skeleton.n_joints)
        if not est.valid:
            self._invalid_s += dt
            return est
        pos, n_corr = correct_bones(
            est.positions, est.joint_valid, self.calibration.bones, self.setup.bones_epsilon_m
        )
        self._bones_corrected += n_corr
        out = HumanState(
            est.stamp,
            True,
            pos,
            est.velocities,
            est.accelerations,
            est.quaternions,
            est.omega,
            est.alpha,
            est.joint_valid,
        )
        # scored against the ground truth after the run (summary), all ticks at once
        self._est_t.append(t)
        self._est_p.append(out.positions)
        self._est_v.append(out.joint_valid)
        return out

    def _hidden_part_near_robot(self, est: HumanState, missing: NDArray[np.bool_]) -> bool:
        """Could a timed-out joint be within ``ds + stop_margin_m`` of the robot?"""
        sk = self.skeleton
        a, b = self.robot.capsules_at(self._q)
        r = self.robot.capsules.radius
        limit = self.ds + self.setup.stop_margin_m
        for j in np.flatnonzero(missing):
            reach = 0.0
            k = int(j)
            while k >= 0 and not est.joint_valid[k]:
                reach += float(self._reach[k])
                k = int(sk.parents[k])
            if k < 0:
                return True  # nothing of this branch is tracked: no bound
            d = point_capsule_distance(est.positions[k][None, :], a, b, r)
            if float(np.min(d)) - reach < limit:
                return True
        return False

    def truth_many(self, times: FloatArray) -> tuple[FloatArray, NDArray[np.bool_]] | None:
        return joint_positions_many(self.motion, times)

    def summary(self) -> dict[str, Any]:
        c = self.bank.counters
        rms = None
        if self._est_t:
            true_p, true_v = joint_positions_many(self.motion, np.asarray(self._est_t))
            m = true_v & np.asarray(self._est_v)
            if m.any():
                d = np.asarray(self._est_p)[m] - true_p[m]
                rms = math.sqrt(float(np.sum(d * d)) / int(m.sum()))
        sec = {k: v.rms_residual_m for k, v in self.calibration.secondary.items()}
        return {
            "tracking_position_rmse_m": rms,
            "tracker_invalid_s": self._invalid_s,
            "tracking_frames": self._frames,
            "tracking_counters": {
                "frames_received": c.frames_received,
                "frames_applied": c.frames_applied,
                "frames_reordered": c.frames_reordered,
                "frames_dropped_late": c.frames_dropped_late,
                "frames_dropped_invalid": c.frames_dropped_invalid,
                "positions_rejected": c.positions_rejected,
                "orientations_rejected": c.orientations_rejected,
                "initialisations": c.initialisations,
            },
            "calibration_rms_residual_m": sec,
            "bones_corrections": self._bones_corrected,
            "hidden_part_brake_ticks": self._hidden_brakes,
            "stuck_frames_dropped": dict(self._frozen.dropped),
        }
