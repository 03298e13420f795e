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
from hrcsafe.sim.scenario import TrackingSpec
from hrcsafe.tracking.bank import TrackerBank
from hrcsafe.tracking.cameras import (
    DEFAULT_CAMERA_TARGET,
    SECONDARY_NOISE_FACTOR,
    CameraConfig,
    SimulatedCamera,
    default_camera_pair,
    look_at,
)
from hrcsafe.tracking.frames import SkeletonFrame
from hrcsafe.tracking.lkf import PAPER_LKF_R
from hrcsafe.tracking.qekf import PAPER_EKF_R
from hrcsafe.tracking.settings import FusionCamera
from hrcsafe.tracking.stuck import FrozenFrameFilter

FloatArray = NDArray[np.float64]


@dataclass(frozen=True)
class TrackingSetup:
    """The tracking chain of a run: the scenario's ``[tracking]`` table with its cameras made.

    Attributes
    ----------
    spec : TrackingSpec
        The ``[tracking]`` table (set-up, marker, warm-up, the estimator's settings).
    cameras : tuple of CameraConfig
        The simulated cameras; the first is the main camera (K_A).
    noise_factors : tuple of float
        Each camera's noise standard deviation relative to the paper's R (the bank is told the
        matching covariances: per-camera noise).
    """

    spec: TrackingSpec
    cameras: tuple[CameraConfig, ...]
    noise_factors: tuple[float, ...]


def tracking_setup(spec: TrackingSpec, seed: int) -> TrackingSetup:
    """The simulated cameras of a ``[tracking]`` table (unset camera values: the default pair's,
    the first table the main camera's, the others the secondary's)."""
    factor2 = (
        SECONDARY_NOISE_FACTOR
        if spec.secondary_noise_factor is None
        else spec.secondary_noise_factor
    )
    main, secondary = default_camera_pair(seed=seed, secondary_noise_factor=factor2)
    if spec.cameras is None:
        return TrackingSetup(spec, (main, secondary), (1.0, factor2))
    cams: list[CameraConfig] = []
    factors: list[float] = []
    defaults = [main, secondary]
    for k, cam in enumerate(spec.cameras):
        base = defaults[min(k, 1)]
        f = cam.noise_factor if cam.noise_factor is not None else (1.0 if k == 0 else factor2)
        pose = base.pose
        if cam.eye is not None or cam.target is not None:
            pose = look_at(
                cam.eye if cam.eye is not None else tuple(base.pose.translation),
                cam.target if cam.target is not None else DEFAULT_CAMERA_TARGET,
            )

        def pick(value: float | None, default: float) -> float:
            return default if value is None else value

        cams.append(
            CameraConfig(
                camera_id=cam.id or f"camera{k}",
                pose=pose,
                rate_hz=pick(cam.rate_hz, base.rate_hz),
                phase_s=pick(cam.phase_s, base.phase_s),
                latency_s=pick(cam.latency_s, base.latency_s),
                latency_jitter_s=pick(cam.latency_jitter_s, base.latency_jitter_s),
                clock_jitter_s=pick(cam.clock_jitter_s, base.clock_jitter_s),
                position_cov=f * f * np.diag(PAPER_LKF_R),
                quaternion_cov=f * f * np.diag(PAPER_EKF_R),
                calibration_error=base.calibration_error,
                loss_windows=cam.loss_windows,
                stuck_windows=cam.stuck_windows,
                outlier_probability=cam.outlier_probability,
                occlusion=cam.occlusion,
                seed=seed + 11 * k,
            )
        )
        factors.append(f)
    return TrackingSetup(spec, tuple(cams), tuple(factors))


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
    still = _Frozen(motion, setup.spec.calibration_s)
    frames: dict[str, list[SkeletonFrame]] = {}
    for cfg in setup.cameras:
        cam = SimulatedCamera(cfg, still, None, skeleton)
        frames[cfg.camera_id] = cam.poll(setup.spec.calibration_s + 1.0)
    main_id = setup.cameras[0].camera_id
    main = frames[main_id]
    if not main:
        raise ConfigError("tracking.cameras[0]", main_id, "a main camera that sees the person")
    rng = np.random.default_rng(seed + 1234)
    # eq. 20: the marker's pose as the main camera detects it (with noise), and as it sits on
    # the table in the robot frame
    marker_in_robot = RigidTransform(np.eye(3), np.asarray(setup.spec.marker_xyz, dtype=float))
    main_pose = setup.cameras[0].pose
    true_marker_in_cam = main_pose.inverse() @ marker_in_robot
    noise_rot = RigidTransform.from_rpy_xyz(
        np.radians(rng.normal(0.0, setup.spec.marker_noise_deg, 3)),
        rng.normal(0.0, setup.spec.marker_noise_m, 3),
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
        self.setup = tracking_setup(scenario.tracking, int(scenario.seed))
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
            process=self.setup.spec.estimator.process,
            gates=self.setup.spec.estimator.gates,
            fusion=self.setup.spec.estimator.fusion,
        )
        # camera/filter time runs ``warmup_s`` ahead of the loop's time (see TrackingSetup)
        self._w = self.setup.spec.warmup_s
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
            est.positions,
            est.joint_valid,
            self.calibration.bones,
            self.setup.spec.estimator.bones_epsilon_m,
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
        limit = self.ds + self.setup.spec.estimator.stop_margin_m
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
