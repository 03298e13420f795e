"""How the simulated safety runtime perceives the person: ground truth, or simulated cameras.

A :class:`Perception` gives the runtime the :class:`HumanState` at each of its perception ticks
(``update(t, q)``: the runtime's :class:`~hrcsafe.runtime.HumanPerception`) and the simulator
the ground truth for scoring after the run:

``ground_truth`` (:class:`GroundTruthPerception`)
    The true state of the scripted or recorded motion (optionally delayed).
``cameras`` (:class:`CameraPerception`)
    The paper's whole chain (Fig. 7, left half):

    1. **Set-up, before t = 0** (the person stands still in front of the cameras, Sections
       6.1, 6.3): every simulated camera records the standing pose for ``calibration_s``; the
       marker on the table is detected by the main camera with ``marker_noise_m`` /
       ``marker_noise_deg`` noise; :func:`hrcsafe.runtime.calibration.calibrate_cell` gives the
       camera transforms (eqs. 18, 20) and the bone reference.
    2. **In the loop**: the simulated cameras are the sources of the runtime's
       :class:`~hrcsafe.runtime.estimator.HumanStateEstimator` (stuck-frame filter, bank of
       Kalman filters, hidden-body-part rule, Skeleton Bones, timeout).  The cameras and the
       filters run ``warmup_s`` before the robot starts (the person standing in its start
       pose), so the controller has a converged estimate at t = 0: the sensors' clock runs
       ``warmup_s`` ahead of the loop's.

Ground truth is used only to place the simulated cameras' measurements and to score
(``tracking_position_rmse_m``, ``tracker_invalid_s``).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any, Protocol

import numpy as np
from numpy.typing import NDArray

from hrcsafe.errors import CalibrationError, ConfigError
from hrcsafe.geometry.calibration import CalibrationResult
from hrcsafe.geometry.transforms import RigidTransform
from hrcsafe.human.motion import HumanMotion
from hrcsafe.human.skeleton import Skeleton
from hrcsafe.human.state import HumanState
from hrcsafe.robot.model import RobotModel
from hrcsafe.runtime.calibration import calibrate_cell
from hrcsafe.runtime.estimator import Calibration, HumanStateEstimator
from hrcsafe.runtime.stale_parts import StalePartBound
from hrcsafe.sim.cameras import (
    DEFAULT_CAMERA_TARGET,
    SECONDARY_NOISE_FACTOR,
    CameraConfig,
    SimulatedCamera,
    default_camera_pair,
    look_at,
)
from hrcsafe.sim.faults import FaultSpec, FaultySource
from hrcsafe.sim.humans import NoHuman, joint_positions_many, people_of
from hrcsafe.sim.scenario import Scenario, TrackingSpec
from hrcsafe.tracking.frames import SkeletonFrame
from hrcsafe.tracking.lkf import PAPER_LKF_R
from hrcsafe.tracking.qekf import PAPER_EKF_R

FloatArray = NDArray[np.float64]
BoolArray = NDArray[np.bool_]


class Perception(Protocol):
    """How the runtime learns about the human, and what the simulator scores against."""

    mode: str

    def update(self, t: float, q: FloatArray) -> HumanState:
        """The human state available to the controller at time ``t`` (robot at ``q``)."""
        ...

    def truth_many(self, times: FloatArray) -> tuple[FloatArray, BoolArray] | None:
        """True joint positions ``(N, J, 3)`` [m] and where they are known ``(N, J)``, at each
        of ``times`` (N,) [s], for scoring after the run (``None`` when there is no human)."""
        ...

    def summary(self) -> dict[str, Any]:
        """Extra keys for the run summary."""
        ...


class GroundTruthPerception:
    """The controller sees the true human state (optionally delayed by ``latency_s``)."""

    mode = "ground_truth"

    def __init__(self, motion: HumanMotion, latency_s: float = 0.0) -> None:
        self.motion = motion
        self.latency_s = latency_s
        self._is_empty = isinstance(motion, NoHuman)

    def update(self, t: float, q: FloatArray) -> HumanState:
        return self.motion.state(max(0.0, t - self.latency_s))

    def truth_many(self, times: FloatArray) -> tuple[FloatArray, BoolArray] | None:
        return None if self._is_empty else joint_positions_many(self.motion, times)

    def summary(self) -> dict[str, Any]:
        return {}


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

    def variances(
        self,
    ) -> dict[str, tuple[tuple[float, float, float], tuple[float, float, float, float]]]:
        """Each camera's measurement variances as the bank is told them (camera frame)."""
        out = {}
        for cfg, f in zip(self.cameras, self.noise_factors, strict=True):
            p = tuple(f * f * v for v in PAPER_LKF_R)
            q = tuple(f * f * v for v in PAPER_EKF_R)
            out[cfg.camera_id] = (p, q)
        return out  # type: ignore[return-value]


def tracking_setup(spec: TrackingSpec, seed: int) -> TrackingSetup:
    """The simulated cameras of a ``[tracking]`` table (unset camera values: the default pair's,
    the first table the main camera's, the others the secondary's)."""
    factor2 = spec.secondary_noise_factor
    if factor2 is None:
        factor2 = SECONDARY_NOISE_FACTOR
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
                max_range_m=cam.max_range_m,
                heartbeat=cam.heartbeat,
                seed=seed + 11 * k,
            )
        )
        factors.append(f)
    return TrackingSetup(spec, tuple(cams), tuple(factors))


class DelayedMotion:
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


def simulate_setup(
    setup: TrackingSetup, motion: HumanMotion, skeleton: Skeleton, seed: int
) -> tuple[Calibration, dict[str, CalibrationResult]]:
    """Simulate the set-up (module docstring, step 1) and calibrate from it."""
    spec = setup.spec
    motion = people_of(motion)[0]  # the set-up person
    still = _Frozen(motion, spec.calibration_s)
    frames: dict[str, list[SkeletonFrame]] = {}
    for cfg in setup.cameras:
        cam = SimulatedCamera(cfg, still, None, skeleton)
        frames[cfg.camera_id] = cam.poll(spec.calibration_s + 1.0)
    main = setup.cameras[0]
    rng = np.random.default_rng(seed + 1234)
    # eq. 20: the marker's pose as the main camera detects it (with noise), and as it sits on
    # the table in the robot frame
    marker_in_robot = RigidTransform(np.eye(3), np.asarray(spec.marker_xyz, dtype=float))
    true_marker_in_cam = main.pose.inverse() @ marker_in_robot
    noise = RigidTransform.from_rpy_xyz(
        np.radians(rng.normal(0.0, spec.marker_noise_deg, 3)),
        rng.normal(0.0, spec.marker_noise_m, 3),
    )
    marker_in_cam = main.calibration_error @ noise @ true_marker_in_cam
    # the joints this person has (an upper-body recording has no legs): the model of the body
    _, known = joint_positions_many(motion, np.linspace(0.0, min(motion.duration, 600.0), 101))
    try:
        return calibrate_cell(
            frames,
            main.camera_id,
            marker_in_cam,
            marker_in_robot,
            skeleton,
            setup.variances(),
            body=np.asarray(known.any(axis=0), dtype=bool),
        )
    except CalibrationError as exc:
        raise ConfigError(
            "tracking.cameras",
            [c.camera_id for c in setup.cameras],
            f"cameras that see the standing person at set-up ({exc})",
        ) from None


#: Seed offset of person ``k``'s camera noise (``seed + k * stride``).
PERSON_SEED_STRIDE = 7919


class CameraPerception:
    """The controller's view of the person through simulated cameras (module docstring).

    Parameters
    ----------
    motion : HumanMotion
        The true motion (robot base frame).
    skeleton : Skeleton
        The human model.
    robot : RobotModel
        The arm (occludes the cameras; bounds hidden body parts).
    scenario : Scenario
        Its ``[tracking]`` table and seed.
    ds : float
        The controller's :math:`D_s` [m] (for the hidden-body-part rule).
    stale_parts : StalePartBound, optional
        The estimator's inflation of stale joints (the controller's trusted age;
        :meth:`StalePartBound.from_controller`).
    """

    mode = "cameras"

    def __init__(
        self,
        motion: HumanMotion,
        skeleton: Skeleton,
        robot: RobotModel,
        scenario: Scenario,
        ds: float,
        stale_parts: StalePartBound | None = None,
    ) -> None:
        self.motion = motion
        self.robot = robot
        seed = int(scenario.seed)
        self.setup = tracking_setup(scenario.tracking, seed)
        self.calibration, self.secondary = simulate_setup(self.setup, motion, skeleton, seed)
        self._q: FloatArray = np.zeros(robot.nv)
        self._caps: tuple[FloatArray, FloatArray, FloatArray] | None = None
        warmup = self.setup.spec.warmup_s
        # one camera object per camera and person (body k: person k); each person's noise
        # draws from a seed of its own
        self.cameras = [
            SimulatedCamera(
                cfg if k == 0 else cfg.replace(seed=cfg.seed + PERSON_SEED_STRIDE * k),
                DelayedMotion(person, warmup),
                self._robot_capsules,
                skeleton,
                body=k,
            )
            for k, person in enumerate(people_of(motion))
            for cfg in self.setup.cameras
        ]
        self.estimator = HumanStateEstimator(
            skeleton,
            robot,
            self.calibration,
            self.setup.spec.estimator,
            ds,
            self.cameras,
            sensor_offset_s=warmup,
            stale_parts=stale_parts,
        )
        self._n_all = skeleton.n_joints * len(people_of(motion))  # everybody tracked
        self._est_t: list[float] = []
        self._est_p: list[FloatArray] = []
        self._est_v: list[BoolArray] = []

    def inject(self, fault: FaultSpec, seed: int) -> None:
        """Put a camera fault (:mod:`hrcsafe.sim.faults`) between the cameras and the estimator:
        on every camera for ``cameras_lost``, else on ``fault.camera`` ("" = the main one)."""
        ids = [c.camera_id for c in self.setup.cameras]
        if fault.kind == "cameras_lost":
            hit = set(ids)
        else:
            cid = fault.camera or ids[0]
            if cid not in ids:
                raise ConfigError("faults.camera", fault.camera, f"one of {', '.join(ids)}")
            hit = {cid}
        offset = self.estimator.sensor_offset_s
        self.estimator.sources = tuple(
            FaultySource(cam, fault, offset, seed + k) if cam.camera_id in hit else cam
            for k, cam in enumerate(self.cameras)
        )

    def _robot_capsules(self, t: float) -> tuple[FloatArray, FloatArray, FloatArray]:
        # the robot's configuration of this tick (every capture polled in it sees the same)
        if self._caps is None:
            a, b = self.robot.capsules_at(self._q)
            self._caps = (a, b, self.robot.capsules.radius)
        return self._caps

    def update(self, t: float, q: FloatArray) -> HumanState:
        self._q = np.asarray(q, dtype=float)
        self._caps = None
        est = self.estimator.update(t, self._q)
        if est.valid and est.positions.shape[0] == self._n_all:
            # scored against the ground truth after the run (summary), all ticks at once
            self._est_t.append(t)
            self._est_p.append(est.positions)
            measured = est.joint_valid if est.inflation is None else est.inflation == 0.0
            self._est_v.append(est.joint_valid & measured)
        return est

    def truth_many(self, times: FloatArray) -> tuple[FloatArray, BoolArray] | None:
        return joint_positions_many(self.motion, times)

    def summary(self) -> dict[str, Any]:
        c = self.estimator.counters
        b = c.bank
        rms = None
        if self._est_t:
            true_p, true_v = joint_positions_many(self.motion, np.asarray(self._est_t))
            m = true_v & np.asarray(self._est_v)
            if m.any():
                d = np.asarray(self._est_p)[m] - true_p[m]
                rms = math.sqrt(float(np.sum(d * d)) / int(m.sum()))
        return {
            "tracking_position_rmse_m": rms,
            "tracker_invalid_s": c.invalid_s,
            "tracked_people": c.people,
            "tracking_frames": c.frames,
            "tracking_counters": {
                "frames_received": b.frames_received,
                "frames_applied": b.frames_applied,
                "frames_reordered": b.frames_reordered,
                "frames_dropped_late": b.frames_dropped_late,
                "frames_dropped_invalid": b.frames_dropped_invalid,
                "frames_dropped_by_reason": {k: v for k, v in b.drop_reasons.items() if v},
                "positions_rejected": b.positions_rejected,
                "orientations_rejected": b.orientations_rejected,
                "initialisations": b.initialisations,
            },
            "calibration_rms_residual_m": {k: v.rms_residual_m for k, v in self.secondary.items()},
            "bones_corrections": c.bones_corrections,
            "hidden_part_estimates": c.hidden_part_estimates,
            "tentative_joints": c.tentative_joints,
            "stale_part_estimates": c.stale_part_estimates,
            "people_left": c.people_left,
            "stuck_frames_dropped": dict(c.stuck_frames_dropped),
        }


def build_perception(
    mode: str,
    motion: HumanMotion,
    skeleton: Skeleton,
    robot: RobotModel,
    scenario: Scenario,
    ds: float,
    stale_parts: StalePartBound | None = None,
) -> Perception:
    """``ground_truth`` or ``cameras`` perception for a run (``ds``: the controller's D_s [m];
    ``stale_parts``: the estimator's inflation of stale joints, cameras only)."""
    if mode == "ground_truth":
        return GroundTruthPerception(motion, scenario.tracking.latency_s)
    if mode == "cameras":
        return CameraPerception(motion, skeleton, robot, scenario, ds, stale_parts)
    raise ConfigError("tracking.mode", mode, '"ground_truth" or "cameras"')
