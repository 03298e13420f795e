"""Human-tracking experiments of Section 7.1: filter validation (Figs. 13-14), occlusion (Fig. 15).

:func:`validate_tracking` (Section 7.1.1)
-----------------------------------------
The paper put a PUMA 260 into the sleeve of a sweatshirt: at rest the assembly is the upper body
of a person in a T-pose; when the robot moves it is the person's right arm.  Here:

* **The emulator** (:class:`PumaArmEmulator`): a still T-pose upper body of our 17-joint skeleton
  (:class:`~hrcsafe.human.scripted.BodyDimensions`, legs straight, left arm stretched
  sideways) whose right arm is a PUMA 260 (:mod:`hrcsafe.experiments.puma260`) standing upright,
  its shoulder (frame 1's origin, axes 1 and 2) at the person's right shoulder, the stretched arm
  (``q = (0, 0, -90°, 0, 0, 0)``) pointing to the person's right.  Joint mapping:
  ``r_shoulder`` = frame 1's origin, ``r_elbow`` = frame 2's origin (on the elbow axis),
  ``r_wrist`` = the spherical wrist's centre (frame 4's origin), ``r_hand`` = the flange centre
  (frame 6's origin, 63.5 mm beyond the wrist).  The PUMA's shoulder and elbow offsets
  (2 x 63.5 mm) put the elbow and the wrist slightly in front of the shoulder line.
* **Joint motion** (:func:`paper_schedule`): the base joint (the emulated shoulder's horizontal
  swing), the second joint (raising the arm) and the third joint (the elbow), each by 60°, first
  one at a time, then all three together; every move goes out and back with the minimum-jerk
  profile (``move_s`` = 3 s each way, ``hold_s`` = 0.5 s at the turn), with 1 s rests between.
  The wrist joints 4-6 stay at 0.  Peaks: wrist 0.49 m/s and 0.68 m/s^2, forearm 1.46 rad/s
  and 1.5 rad/s^2 (combined move).
* **Ground truth**: positions, velocities and accelerations of the right-arm joints are the
  PUMA's exact ones (recursive propagation, no numerical differentiation).  **Twist choice**: the
  orientation of each right-arm bone is a frame rigidly attached to the PUMA link that carries it
  (upper arm ``r_shoulder -> r_elbow``: link 2; forearm ``r_elbow -> r_wrist``: link 3; hand
  ``r_wrist -> r_hand``: link 6, rigid with link 3 as the wrist is still), equal to the
  package's bone frame (:func:`~hrcsafe.human.bone_frames.bone_frames`) in the stretched pose.  Its
  angular velocity and acceleration are therefore the link's *full* ones, twist about the bone
  included, and the EKF, which differentiates the quaternions the cameras report, estimates the
  same quantity: the comparison is of full 3-D vectors, with no projection.  (The package's
  position-based motions carry swing rates only; see :mod:`hrcsafe.human.bone_frames`.)  The paper's
  "elbow orientation = the third link" is the bone ending at ``r_wrist``: the elbow's bone is
  the forearm, and its rates are reported at joint ``r_wrist`` of the filter bank.
* **Cameras**: two :class:`~hrcsafe.sim.cameras.SimulatedCamera` at 30 Hz, asynchronous, with
  the latencies, clock jitter, noise and calibration error of
  :func:`~hrcsafe.sim.cameras.default_camera_pair` (main: the paper's R; secondary: standard
  deviations 3 times larger, 60 ± 10 ms latency, 1 cm / 0.5° calibration error), re-placed to
  look at the emulator: the main one 3 m in front of it (as the paper's D415), the secondary
  front-right and higher.  Line-of-sight occlusion is on (the arm stays visible).
* **Fusion**: :class:`~hrcsafe.tracking.bank.TrackerBank` with the paper's Q and each camera's R,
  the Table 1 gates, ``reinit_after_s = 0.1 s`` and ``timeout_s = 0.2 s`` (as the loop's
  tracking chain).  Camera -> robot transforms: the main camera's **true pose** (eq. 20 with a
  perfect marker), the secondary's from the **eq. 18 calibration** against the main camera on
  the emulator at rest (:func:`hrcsafe.sim.perception.simulate_setup`, 1 s of frames), which
  removes most of the secondary's calibration error.  The bank is read every ``tick_s``
  (0.04 s, Table 1) at the tick's time.

Outputs (all RMSEs are of the error *vector's* norm, :math:`\\sqrt{\\mathrm{mean}\\,\\|e\\|^2}`, in
SI units, over ``t >= eval_start_s``):

* per signal (``wrist_velocity`` [m/s], ``wrist_acceleration`` [m/s^2],
  ``elbow_angular_velocity`` [rad/s], ``elbow_angular_acceleration`` [rad/s^2]): ``rmse`` (filter
  vs exact at the ticks), ``lag_s`` (the shift :math:`\\tau \\in [0, 0.8]` s, 5 ms steps,
  minimising the RMSE of filter(t) against exact(t - τ)), ``rmse_lag_compensated`` (that
  minimum), ``savgol_rmse`` (a non-causal Savitzky-Golay differentiation,
  :func:`scipy.signal.savgol_filter`, of the main camera's measurements in the robot frame,
  against exact at the capture stamps), ``finite_difference_rmse`` (3-point central differences
  of the same measurements), ``peak_exact`` (largest norm of the exact signal);
* ``position_rmse_raw_m`` (main camera's wrist, robot frame, vs truth at the stamps),
  ``position_rmse_filtered_m`` (filter's wrist at the ticks vs truth at the ticks: the estimate
  extrapolated over the latency) and ``position_rmse_filtered_at_stamp_m`` (the filter's wrist at
  the newest applied frame stamp of each tick, vs truth there).

Angular rates from the measured quaternions (Savitzky-Golay and finite differences): the
quaternions, made sign-continuous, are differentiated component-wise and
:math:`\\omega = 2\\,\\mathrm{vec}(\\dot q \\otimes \\bar q)`,
:math:`\\alpha = 2\\,\\mathrm{vec}(\\ddot q \\otimes \\bar q + \\dot q \\otimes \\dot{\\bar q})`.

:func:`occlusion_experiment` (Section 7.1.2)
--------------------------------------------
A person stands nearly still (:class:`SwayingHuman`: the rest pose of
:class:`~hrcsafe.human.scripted.StandingHuman` translated by a slow sway of a few mm).  The
paper's *torso* joint is the spine centre; we report our skeleton's **pelvis** (the root joint,
the lower end of the torso capsule): like the paper's torso it is the most stable joint, and the
fusion treats every joint alike.  The cameras are those of the validation, placed the same way
relative to the person (both see the pelvis), with the secondary's 1 cm / 0.5° calibration error
left **uncorrected** (the bank uses the true camera poses), which gives the small offset between
the cameras of Fig. 15, and 2 % outliers of 5-20 cm on the secondary that the gates must remove.
Two episodes: first the secondary camera is *stuck* (a ``stuck_windows`` window: it keeps sending
its last frame with new stamps), then the main camera is *lost* (a ``loss_windows`` window: no
frames).  Errors are of the pelvis position against the truth: the filter's at the ticks
(``filter_rmse_m``, what the controller gets: the estimate extrapolated over the latency to the
tick's time) and at the newest applied frame stamp (``filter_rmse_at_stamp_m``, no
extrapolation, comparable with the raw data), a camera's at its frames' capture stamps (also
without its outliers, the raw errors above :data:`OUTLIER_ERROR_M`: ``*_inliers_m``).

The bank itself does not recognise a stuck camera (the stale data are plausible); like the
paper's system, which "detected" the episode, the experiment drops frames whose valid joints'
positions and quaternions repeat the previous frame of the same camera bit for bit
(:class:`FrozenFrameFilter`; noisy real data never do).  The filter's error is reported with
this detector and, for comparison, without it (``filter_rmse_no_detector_m``).

Both experiments are deterministic for a seed; ``quick=True`` shortens the sequences (tests).
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Iterable, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray
from scipy.signal import savgol_filter

from hrcsafe.config import from_table
from hrcsafe.errors import ConfigError
from hrcsafe.experiments.puma260 import (
    PUMA260_DH,
    PUMA260_STRETCHED,
    WRIST_CENTRE_FRAME,
    LinkKinematics,
    Puma260,
)
from hrcsafe.geometry.transforms import (
    RigidTransform,
    matrix_to_quat,
    quat_conjugate,
    quat_multiply,
)
from hrcsafe.human.bone_frames import bone_frames, bone_orientations
from hrcsafe.human.scripted import BodyDimensions, StandingHuman, min_jerk
from hrcsafe.human.skeleton import Skeleton, default_skeleton
from hrcsafe.human.state import HumanState
from hrcsafe.runtime.settings import tracking_table
from hrcsafe.sim.cameras import CameraConfig, SimulatedCamera, default_camera_pair, look_at
from hrcsafe.sim.perception import TrackingSetup, simulate_setup
from hrcsafe.sim.scenario import TrackingSpec
from hrcsafe.tracking.bank import TrackerBank
from hrcsafe.tracking.frames import SkeletonFrame
from hrcsafe.tracking.lkf import PAPER_LKF_R
from hrcsafe.tracking.qekf import PAPER_EKF_R
from hrcsafe.tracking.settings import FusionCamera, FusionSettings, GateSettings, ProcessSettings
from hrcsafe.tracking.stuck import FrozenFrameFilter

FloatArray = NDArray[np.float64]
BoolArray = NDArray[np.bool_]

__all__ = [
    "SIGNALS",
    "FrozenFrameFilter",
    "JointMove",
    "JointSchedule",
    "PumaArmEmulator",
    "SwayingHuman",
    "occlusion_experiment",
    "paper_schedule",
    "tracking_experiments",
    "validate_tracking",
]

#: The four compared signals of Section 7.1.1 and their units.
SIGNALS: dict[str, str] = {
    "wrist_velocity": "m/s",
    "wrist_acceleration": "m/s^2",
    "elbow_angular_velocity": "rad/s",
    "elbow_angular_acceleration": "rad/s^2",
}
#: Ratio of the secondary camera's noise standard deviations to the main camera's.
SECONDARY_NOISE_FACTOR = 3.0
#: Outliers of the secondary camera in the occlusion experiment: probability per joint and frame,
#: jump range [m].
OUTLIER_PROBABILITY = 0.02
OUTLIER_JUMP_M = (0.05, 0.2)
#: Raw errors above this [m] count as outliers in the occlusion experiment's inlier RMSEs.
OUTLIER_ERROR_M = 0.035
#: Update period [s] at which the bank is read (Table 1).
TICK_S = 0.04
#: Lags [s] searched for the best alignment of filter and exact signals.
_LAGS = np.arange(0.0, 0.8 + 1e-9, 0.005)
#: Puma frame whose origin / rotation gives each right-arm joint / bone.
_ARM_POINT_FRAME = {"r_shoulder": 1, "r_elbow": 2, "r_wrist": WRIST_CENTRE_FRAME, "r_hand": 6}
_ARM_BONE_FRAME = {"r_elbow": 2, "r_wrist": 3, "r_hand": 6}


# --------------------------------------------------------------------------------------------
# joint trajectory
# --------------------------------------------------------------------------------------------


@dataclass(frozen=True)
class JointMove:
    """One minimum-jerk joint move: ``q += delta * s((t - start_s) / duration_s)``.

    Attributes
    ----------
    start_s, duration_s : float
        Start time and duration [s].
    delta : tuple of 6 float
        Joint displacement [rad] of the move.
    """

    start_s: float
    duration_s: float
    delta: tuple[float, ...]

    def __post_init__(self) -> None:
        if not (math.isfinite(self.start_s) and math.isfinite(self.duration_s)):
            raise ConfigError("move.start_s/duration_s", (self.start_s, self.duration_s), "finite")
        if not self.duration_s > 0:
            raise ConfigError("move.duration_s", self.duration_s, "a duration > 0 s")
        if len(self.delta) != 6 or not all(math.isfinite(d) for d in self.delta):
            raise ConfigError("move.delta", self.delta, "6 finite joint displacements [rad]")


class JointSchedule:
    """A joint trajectory: a start configuration plus a sum of minimum-jerk moves.

    Parameters
    ----------
    q0 : ArrayLike, shape (6,)
        Configuration [rad] before the first move.
    moves : sequence of JointMove
        The moves (they may overlap; their displacements add).
    end_rest_s : float
        Rest [s] after the last move; :attr:`duration` is the end of it.
    """

    def __init__(self, q0: ArrayLike, moves: Sequence[JointMove], end_rest_s: float = 1.0) -> None:
        self.q0 = np.asarray(q0, dtype=float)
        if self.q0.shape != (6,):
            raise ConfigError("schedule.q0", self.q0.shape, "6 joint angles [rad]")
        self.moves = tuple(moves)
        self._start = np.array([m.start_s for m in self.moves])
        self._dur = np.array([m.duration_s for m in self.moves])
        self._delta = np.array([m.delta for m in self.moves]).reshape(-1, 6)
        last = max((m.start_s + m.duration_s for m in self.moves), default=0.0)
        self.duration = float(last + end_rest_s)

    def __call__(self, t: ArrayLike) -> tuple[FloatArray, FloatArray, FloatArray]:
        """Joint angles [rad], velocities [rad/s], accelerations [rad/s^2] at ``t`` (..., 6)."""
        ta = np.asarray(t, dtype=float)[..., None]  # (..., 1) against the moves
        s, ds, dds = min_jerk((ta - self._start) / self._dur)
        q = self.q0 + s @ self._delta
        qd = (ds / self._dur) @ self._delta
        qdd = (dds / self._dur**2) @ self._delta
        return q, qd, qdd


def paper_schedule(
    quick: bool = False,
    amplitude_deg: float = 60.0,
    move_s: float = 3.0,
    hold_s: float = 0.5,
    rest_s: float = 1.0,
    start_s: float = 1.5,
) -> JointSchedule:
    """The Section 7.1.1 sequence: joints 1, 2, 3 by ``amplitude_deg`` one at a time, then all.

    Each move goes out (``move_s``), holds (``hold_s``), comes back (``move_s``) and rests
    (``rest_s``); the first starts at ``start_s``.  ``quick`` keeps joint 2 alone and the
    combined move (for tests).  Signs: joint 1 swings the arm forward, joint 2 raises it,
    joint 3 bends the elbow upward.

    Returns
    -------
    JointSchedule
        Starting from the stretched arm :data:`~hrcsafe.experiments.puma260.PUMA260_STRETCHED`.
    """
    a = math.radians(amplitude_deg)
    patterns = [(a, 0.0, 0.0), (0.0, a, 0.0), (0.0, 0.0, a), (a, a, a)]
    if quick:
        patterns = [patterns[1], patterns[3]]
    moves: list[JointMove] = []
    t = start_s
    for p in patterns:
        d = (*p, 0.0, 0.0, 0.0)
        moves.append(JointMove(t, move_s, d))
        moves.append(JointMove(t + move_s + hold_s, move_s, tuple(-x for x in d)))
        t += 2 * move_s + hold_s + rest_s
    return JointSchedule(PUMA260_STRETCHED, moves, end_rest_s=rest_s)


# --------------------------------------------------------------------------------------------
# ground-truth motions
# --------------------------------------------------------------------------------------------


def _axes(yaw: float) -> tuple[FloatArray, FloatArray, FloatArray]:
    """Left, up, forward unit vectors of a person facing ``yaw`` [rad]."""
    f = np.array([math.cos(yaw), math.sin(yaw), 0.0])
    u = np.array([0.0, 0.0, 1.0])
    return np.cross(u, f), u, f


class PumaArmEmulator:
    """The Section 7.1.1 emulator: a still T-pose body whose right arm is a PUMA 260.

    A :class:`~hrcsafe.human.motion.HumanMotion` (module docstring for the joint mapping and the
    bone frames).  World = robot base frame, z up; the person faces ``yaw``.

    Parameters
    ----------
    schedule : JointSchedule
        The PUMA's joint trajectory.
    pelvis : tuple of float
        Pelvis position [m].
    yaw : float
        Facing direction [rad] about world z.
    body : BodyDimensions, optional
        Segment lengths of the still body (the right arm is the PUMA's).
    skeleton : Skeleton, optional
        Default :func:`~hrcsafe.human.skeleton.default_skeleton`.
    """

    def __init__(
        self,
        schedule: JointSchedule,
        pelvis: tuple[float, float, float] = (0.9, 0.0, 0.15),
        yaw: float = math.pi,
        body: BodyDimensions | None = None,
        skeleton: Skeleton | None = None,
    ) -> None:
        self.schedule = schedule
        self.skeleton = sk = skeleton or default_skeleton()
        b = body or BodyDimensions()
        left, up, fwd = _axes(yaw)
        self.axes = (left, up, fwd)
        p0 = np.asarray(pelvis, dtype=float)
        pts: dict[str, FloatArray] = {"pelvis": p0}
        pts["neck"] = p0 + b.pelvis_neck * up
        pts["head"] = pts["neck"] + b.neck_head * up
        for side, out in (("l", left), ("r", -left)):
            sh = pts["neck"] + b.shoulder_offset * out - b.shoulder_drop * up
            pts[f"{side}_shoulder"] = sh
            pts[f"{side}_elbow"] = sh + b.upper_arm * out
            pts[f"{side}_wrist"] = sh + (b.upper_arm + b.forearm) * out
            pts[f"{side}_hand"] = sh + b.arm_length * out
            hip = p0 + b.hip_offset * out - b.hip_drop * up
            pts[f"{side}_hip"] = hip
            pts[f"{side}_knee"] = hip - b.thigh * up
            pts[f"{side}_ankle"] = hip - (b.thigh + b.shank) * up
        names = sk.joint_names
        missing = [n for n in names if n not in pts] + [
            n for n in _ARM_POINT_FRAME if n not in names
        ]
        if missing:
            raise ConfigError("skeleton", names, f"the 17 standard joints (unknown: {missing})")
        # PUMA base: z0 up, x0 to the person's right (the stretched arm), y0 forward; frame 1's
        # origin (the PUMA shoulder) at the right shoulder
        d1 = PUMA260_DH[0].d
        base = RigidTransform(np.stack([-left, fwd, up], axis=1), pts["r_shoulder"] - d1 * up)
        self.puma = Puma260(base)
        self._idx = {n: names.index(n) for n in _ARM_POINT_FRAME}
        static = np.stack([pts[n] for n in names])
        kin0 = self.puma.kinematics(schedule.q0, np.zeros(6), np.zeros(6))
        for n, k in _ARM_POINT_FRAME.items():
            static[self._idx[n]] = kin0.origins[k]
        self.rest_positions = static
        frames0, _ = bone_frames(static, sk)
        self._rest_quats = bone_orientations(static, sk)
        # constant link -> bone frame offsets, so that the bone frames equal the package's bone
        # frames in the stretched pose and move rigidly with their links
        self._bone_offset = {
            n: kin0.rotations[k].T @ frames0[self._idx[n]] for n, k in _ARM_BONE_FRAME.items()
        }

    @property
    def duration(self) -> float:
        """End [s] of the joint schedule."""
        return self.schedule.duration

    def arm_kinematics(self, t: ArrayLike) -> LinkKinematics:
        """Exact PUMA link kinematics (world frame) at time(s) ``t`` [s], shape (...)."""
        q, qd, qdd = self.schedule(t)
        return self.puma.kinematics(q, qd, qdd)

    def reference(self, t: ArrayLike) -> dict[str, FloatArray]:
        """Exact signals at ``t`` (...): wrist position/velocity/acceleration, link 3's rates.

        Returns
        -------
        dict
            ``wrist_position`` [m], ``wrist_velocity`` [m/s], ``wrist_acceleration`` [m/s^2]
            (the wrist centre), ``elbow_angular_velocity`` [rad/s] and
            ``elbow_angular_acceleration`` [rad/s^2] (link 3, the forearm), each (..., 3).
        """
        kin = self.arm_kinematics(t)
        k = WRIST_CENTRE_FRAME
        return {
            "wrist_position": kin.origins[..., k, :],
            "wrist_velocity": kin.velocities[..., k, :],
            "wrist_acceleration": kin.accelerations[..., k, :],
            "elbow_angular_velocity": kin.omega[..., 3, :],
            "elbow_angular_acceleration": kin.alpha[..., 3, :],
        }

    def state(self, t: float) -> HumanState:
        """True state at ``t`` [s] (world frame; exact rates of the right-arm joints and bones)."""
        kin = self.arm_kinematics(float(t))
        n = self.skeleton.n_joints
        p = self.rest_positions.copy()
        v = np.zeros((n, 3))
        a = np.zeros((n, 3))
        w = np.zeros((n, 3))
        dw = np.zeros((n, 3))
        q = self._rest_quats.copy()
        for name, k in _ARM_POINT_FRAME.items():
            j = self._idx[name]
            p[j], v[j], a[j] = kin.origins[k], kin.velocities[k], kin.accelerations[k]
        for name, k in _ARM_BONE_FRAME.items():
            j = self._idx[name]
            qj = matrix_to_quat(kin.rotations[k] @ self._bone_offset[name])
            q[j] = qj if float(qj @ self._rest_quats[j]) >= 0.0 else -qj
            w[j], dw[j] = kin.omega[k], kin.alpha[k]
        return HumanState(float(t), True, p, v, a, q, w, dw, np.ones(n, dtype=bool))


class SwayingHuman:
    """A person standing nearly still: the rest pose translated by a slow sway (exact rates).

    The offset is :math:`d(t) = \\sum_i A_i \\sin(2\\pi f_i t + \\varphi_i)` per world axis, so the
    velocities and accelerations are exact and the bone orientations constant (zero rates).

    Parameters
    ----------
    duration : float
        Length [s] of the motion.
    amplitude_m, frequency_hz, phase_rad : tuple of 3 float
        Sway per world axis x, y, z.
    pelvis, yaw : as for :class:`~hrcsafe.human.scripted.StandingHuman`.
    skeleton : Skeleton, optional
        Default :func:`~hrcsafe.human.skeleton.default_skeleton`.
    """

    def __init__(
        self,
        duration: float,
        amplitude_m: tuple[float, float, float] = (0.008, 0.005, 0.0015),
        frequency_hz: tuple[float, float, float] = (0.21, 0.13, 0.35),
        phase_rad: tuple[float, float, float] = (0.0, 1.0, 2.0),
        pelvis: tuple[float, float, float] = (0.9, 0.0, 0.15),
        yaw: float = math.pi,
        skeleton: Skeleton | None = None,
    ) -> None:
        if not (math.isfinite(duration) and duration > 0):
            raise ConfigError("duration", duration, "a finite duration > 0 s")
        self.duration = float(duration)
        self._base = StandingHuman(pelvis=pelvis, yaw=yaw, duration=duration, skeleton=skeleton)
        self.axes = _axes(yaw)
        self.rest_positions = self._base.positions
        self._amp = np.asarray(amplitude_m, dtype=float)
        self._w = 2.0 * math.pi * np.asarray(frequency_hz, dtype=float)
        self._phi = np.asarray(phase_rad, dtype=float)

    def offset(self, t: ArrayLike) -> tuple[FloatArray, FloatArray, FloatArray]:
        """Sway offset [m], its velocity [m/s] and acceleration [m/s^2] at ``t`` (..., 3)."""
        ta = np.asarray(t, dtype=float)[..., None]
        arg = self._w * ta + self._phi
        s, c = np.sin(arg), np.cos(arg)
        return self._amp * s, self._amp * self._w * c, -self._amp * self._w**2 * s

    def positions(self, t: ArrayLike) -> FloatArray:
        """Joint positions [m] at ``t`` (...,), shape (..., J, 3)."""
        d, _, _ = self.offset(t)
        return self._base.positions + d[..., None, :]

    def state(self, t: float) -> HumanState:
        """True state at ``t`` [s]."""
        s = self._base.state(t)
        d, dv, da = self.offset(float(t))
        n = s.n_joints
        return dataclasses.replace(
            s,
            positions=s.positions + d,
            velocities=np.tile(dv, (n, 1)),
            accelerations=np.tile(da, (n, 1)),
        )


# --------------------------------------------------------------------------------------------
# simulation: cameras -> (stuck detector) -> bank
# --------------------------------------------------------------------------------------------


@dataclass(frozen=True, eq=False)
class _Raw:
    """One camera's frames in the robot frame (NaN where a joint was not seen)."""

    stamps: FloatArray  # (N,)
    positions: FloatArray  # (N, J, 3)
    quaternions: FloatArray  # (N, J, 4)
    valid: BoolArray  # (N, J)


@dataclass(frozen=True, eq=False)
class _Track:
    """The bank's estimates at the ticks, and at the newest applied frame stamp of each tick."""

    t: FloatArray  # (T,) tick times [s]
    valid: BoolArray  # (T,)
    joint_valid: BoolArray  # (T, J)
    positions: FloatArray  # (T, J, 3), at the ticks
    velocities: FloatArray
    accelerations: FloatArray
    omega: FloatArray
    alpha: FloatArray
    stamp: FloatArray  # (T,) newest applied capture stamp (-inf before the first frame)
    stamp_positions: FloatArray  # (T, J, 3) estimate at ``stamp`` (no latency extrapolation)
    counters: dict[str, int]


def _fusion_cameras(
    configs: Sequence[CameraConfig], factors: Sequence[float]
) -> dict[str, FusionCamera]:
    """The bank's cameras: the true poses as camera -> robot transforms, each camera's R."""
    return {
        c.camera_id: FusionCamera(
            transform=c.pose,
            position_var=(f * f * PAPER_LKF_R[0], f * f * PAPER_LKF_R[1], f * f * PAPER_LKF_R[2]),
            quaternion_var=(
                f * f * PAPER_EKF_R[0],
                f * f * PAPER_EKF_R[1],
                f * f * PAPER_EKF_R[2],
                f * f * PAPER_EKF_R[3],
            ),
        )
        for c, f in zip(configs, factors, strict=True)
    }


def _calibrated_fusion(
    configs: Sequence[CameraConfig],
    factors: Sequence[float],
    motion: Any,
    skeleton: Skeleton,
    seed: int,
) -> dict[str, FusionCamera]:
    """Bank cameras: the main camera's true pose, the others calibrated by eq. 18 against it.

    :func:`hrcsafe.sim.perception.simulate_setup` on the first instant of ``motion`` held
    still (1 s of frames), with a perfect marker (no noise) for the main camera (eq. 20).
    """
    setup = TrackingSetup(
        spec=TrackingSpec(marker_noise_m=0.0, marker_noise_deg=0.0),
        cameras=tuple(configs),
        noise_factors=tuple(factors),
    )
    cal, _ = simulate_setup(setup, motion, skeleton, seed)
    return {
        k: dataclasses.replace(v, transform=cal.cameras[k].transform)
        for k, v in _fusion_cameras(configs, factors).items()
    }


def _record(
    motion: Any, configs: Sequence[CameraConfig], t_end: float, skeleton: Skeleton
) -> list[SkeletonFrame]:
    """Every frame the cameras capture up to ``t_end`` [s], in arrival order."""
    frames: list[SkeletonFrame] = []
    for cfg in configs:
        cam = SimulatedCamera(cfg, motion, None, skeleton)
        frames.extend(f for f in cam.poll(t_end + 1.0) if f.stamp <= t_end)
    frames.sort(key=lambda f: f.arrival)
    return frames


def _raw(frames: Iterable[SkeletonFrame], camera: str, to_robot: RigidTransform) -> _Raw:
    """One camera's frames in the robot frame, in stamp order."""
    own = sorted((f for f in frames if f.camera_id == camera), key=lambda f: f.stamp)
    if not own:
        raise ConfigError(f"camera {camera}", "no frames", "a camera that sees the person")
    v = np.stack([f.valid for f in own])
    p = to_robot.apply(np.stack([f.positions for f in own]))
    q = to_robot.apply_quat(np.stack([f.quaternions for f in own]))
    return _Raw(
        np.array([f.stamp for f in own]),
        np.where(v[..., None], p, np.nan),
        np.where(v[..., None], q, np.nan),
        v,
    )


def _track(
    frames: Sequence[SkeletonFrame],
    fusion: dict[str, FusionCamera],
    ticks: FloatArray,
    skeleton: Skeleton,
    drop_frozen: bool,
    process: ProcessSettings | None = None,
) -> _Track:
    """Feed the frames to a bank as they arrive and read it at every tick."""
    bank = TrackerBank(
        skeleton,
        fusion,
        process=process,
        gates=GateSettings(reinit_after_s=0.1),
        fusion=FusionSettings(timeout_s=0.2),
    )
    frozen = FrozenFrameFilter()
    n, J = len(ticks), skeleton.n_joints
    out = {k: np.full((n, J, 3), np.nan) for k in ("p", "v", "a", "w", "dw", "ps")}
    valid = np.zeros(n, dtype=bool)
    jvalid = np.zeros((n, J), dtype=bool)
    stamp = np.full(n, -np.inf)
    i = 0
    for k, t in enumerate(ticks):
        while i < len(frames) and frames[i].arrival <= t:
            f = frames[i]
            i += 1
            if drop_frozen and frozen.is_frozen(f):
                continue
            bank.process_or_drop(f)
        est = bank.estimate(float(t))
        valid[k] = est.valid
        jvalid[k] = est.joint_valid
        out["p"][k], out["v"][k], out["a"][k] = est.positions, est.velocities, est.accelerations
        out["w"][k], out["dw"][k] = est.omega, est.alpha
        if np.isfinite(bank.time):
            stamp[k] = bank.time
            out["ps"][k] = bank.estimate(bank.time).positions
    c = bank.counters
    counters = {
        "frames_received": c.frames_received,
        "frames_applied": c.frames_applied,
        "frames_reordered": c.frames_reordered,
        "frames_dropped_late": c.frames_dropped_late,
        "frames_dropped_invalid": c.frames_dropped_invalid,
        "frames_dropped_frozen": sum(frozen.dropped.values()),
        "positions_rejected": c.positions_rejected,
        "orientations_rejected": c.orientations_rejected,
        "initialisations": c.initialisations,
    }
    return _Track(
        ticks, valid, jvalid, out["p"], out["v"], out["a"], out["w"], out["dw"], stamp,
        out["ps"], counters,
    )  # fmt: skip


# --------------------------------------------------------------------------------------------
# numerical differentiation of measurements
# --------------------------------------------------------------------------------------------


def _runs(stamps: FloatArray, ok: BoolArray, max_gap: float) -> list[NDArray[np.intp]]:
    """Index arrays of the runs of ``ok`` samples without a gap longer than ``max_gap`` [s]."""
    idx = np.flatnonzero(ok)
    if idx.size == 0:
        return []
    cut = np.flatnonzero(np.diff(stamps[idx]) > max_gap) + 1
    return [r for r in np.split(idx, cut) if r.size]


def _continuous(q: FloatArray) -> FloatArray:
    """Quaternion sequence ``(N, 4)`` with signs flipped to agree with the previous sample."""
    out = q.copy()
    for k in range(1, len(out)):
        if float(out[k] @ out[k - 1]) < 0.0:
            out[k] = -out[k]
    return out


def _quat_rates(q: FloatArray, dq: FloatArray, ddq: FloatArray) -> tuple[FloatArray, FloatArray]:
    """World angular velocity and acceleration from a quaternion and its derivatives."""
    n = q / np.linalg.norm(q, axis=-1, keepdims=True)
    nc = quat_conjugate(n)
    w = 2.0 * quat_multiply(dq, nc)[..., 1:]
    dw = 2.0 * (quat_multiply(ddq, nc) + quat_multiply(dq, quat_conjugate(dq)))[..., 1:]
    return w, dw


def _sg(x: FloatArray, window: int, polyorder: int, deriv: int, h: float) -> FloatArray:
    """Savitzky-Golay derivative of order ``deriv`` along axis 0 (sample spacing ``h`` [s])."""
    return np.asarray(savgol_filter(x, window, polyorder, deriv=deriv, delta=h, axis=0), float)


def _central(t: FloatArray, x: FloatArray) -> tuple[FloatArray, FloatArray]:
    """3-point first and second derivatives of ``x`` (N, ...) on the stamps ``t`` (N,).

    Non-uniform spacing; values at ``t[1:-1]``.
    """
    shape = (-1,) + (1,) * (x.ndim - 1)
    h0 = (t[1:-1] - t[:-2]).reshape(shape)
    h1 = (t[2:] - t[1:-1]).reshape(shape)
    b0 = (x[1:-1] - x[:-2]) / h0
    b1 = (x[2:] - x[1:-1]) / h1
    return (x[2:] - x[:-2]) / (h0 + h1), 2.0 * (b1 - b0) / (h0 + h1)


def _differentiate(
    raw: _Raw, joint: int, rate_hz: float, window: int | None, polyorder: int = 3
) -> dict[str, tuple[FloatArray, FloatArray]]:
    """Velocities / accelerations and angular rates of one joint from its measurements.

    ``window`` given: Savitzky-Golay (non-causal, on the nominal sample spacing ``1 / rate_hz``);
    ``None``: 3-point central differences on the actual stamps.  Runs of consecutive frames
    (no gap over 1.5 periods) are differentiated separately; runs too short are skipped, and
    so are the samples within half a window (one sample) of a run's ends.
    """
    ok = raw.valid[:, joint]
    parts: dict[str, list[FloatArray]] = {k: [] for k in (*SIGNALS, "t")}
    for r in _runs(raw.stamps, ok, 1.5 / rate_hz):
        t = raw.stamps[r]
        p = raw.positions[r, joint]
        q = _continuous(raw.quaternions[r, joint])
        if window is not None:
            if r.size < window:
                continue
            # the outputs within half a window of a run's ends have no full window: dropped
            e = slice(window // 2, r.size - window // 2)
            h = 1.0 / rate_hz
            v, a = (_sg(p, window, polyorder, d, h)[e] for d in (1, 2))
            qs, dq, ddq = (_sg(q, window, polyorder, d, h)[e] for d in (0, 1, 2))
            ts = t[e]
        else:
            if r.size < 3:
                continue
            v, a = _central(t, p)
            dq, ddq = _central(t, q)
            qs, ts = q[1:-1], t[1:-1]
        w, dw = _quat_rates(qs, dq, ddq)
        for key, val in zip((*SIGNALS, "t"), (v, a, w, dw, ts), strict=True):
            parts[key].append(val)
    if not parts["t"]:
        raise ConfigError("measurements", "too few consecutive frames", "a longer sequence")
    t_all = np.concatenate(parts["t"])
    return {k: (t_all, np.concatenate(parts[k])) for k in SIGNALS}


def _rmse(err: FloatArray) -> float:
    """Root mean square of the error vectors' norms (NaN rows ignored)."""
    e2 = np.sum(err * err, axis=-1)
    e2 = e2[np.isfinite(e2)]
    return float(math.sqrt(float(np.mean(e2)))) if e2.size else float("nan")


# --------------------------------------------------------------------------------------------
# figures
# --------------------------------------------------------------------------------------------


def _plot_signal(
    path: Path,
    title: str,
    unit: str,
    t: FloatArray,
    exact: FloatArray,
    estimate: FloatArray,
    sg_t: FloatArray,
    sg: FloatArray,
    lag: float,
) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(3, 1, figsize=(8, 6.5), sharex=True)
    for k, (ax, lab) in enumerate(zip(axes, "xyz", strict=True)):
        ax.plot(
            sg_t, sg[:, k], color="tab:green", lw=0.8, ls="--", alpha=0.9,
            label="Savitzky-Golay of main camera (non-causal)",
        )  # fmt: skip
        ax.plot(t, exact[:, k], color="tab:blue", lw=1.6, label="PUMA 260 kinematics (exact)")
        ax.plot(t, estimate[:, k], color="tab:red", lw=1.2, label="Kalman filter bank")
        ax.set_ylabel(f"{lab} [{unit}]")
        ax.grid(alpha=0.3)
    axes[0].legend(loc="upper left", fontsize=7)
    axes[0].set_title(f"{title}; filter lag ≈ {lag * 1000:.0f} ms", fontsize=10)
    axes[-1].set_xlabel("time [s]")
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def _gapped(t: FloatArray, x: FloatArray, max_gap: float) -> tuple[FloatArray, FloatArray]:
    """Insert a NaN sample into each gap longer than ``max_gap`` [s] (lines break there)."""
    cut = np.flatnonzero(np.diff(t) > max_gap) + 1
    tt = np.insert(t, cut, np.nan)
    xx = np.insert(x, cut, np.nan, axis=0)
    return tt, xx


def _plot_occlusion(
    path: Path,
    t: FloatArray,
    est: FloatArray,
    at_stamp: tuple[FloatArray, FloatArray],
    truth: FloatArray,
    main: tuple[FloatArray, FloatArray],
    secondary: tuple[FloatArray, FloatArray],
    stuck: tuple[float, float],
    loss: tuple[float, float],
    joint: str,
) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    main = _gapped(*main, 0.1)
    secondary = _gapped(*secondary, 0.1)
    fig, axes = plt.subplots(3, 1, figsize=(8, 7), sharex=True)
    for k, (ax, lab) in enumerate(zip(axes, "xyz", strict=True)):
        ax.axvspan(*stuck, color="tab:orange", alpha=0.18, lw=0, label="secondary camera stuck")
        ax.axvspan(*loss, color="0.5", alpha=0.22, lw=0, label="main camera lost")
        ax.plot(main[0], main[1][:, k], ls="--", color="tab:blue", lw=1.0, label="main camera")
        ax.plot(
            secondary[0], secondary[1][:, k], ls=":", color="tab:green", lw=1.2,
            label="secondary camera",
        )  # fmt: skip
        ax.plot(
            at_stamp[0], at_stamp[1][:, k], color="tab:red", lw=1.5,
            label="filter output (at the frame stamps)",
        )  # fmt: skip
        ax.plot(
            t, est[:, k], color="tab:pink", lw=0.8, alpha=0.8,
            label="filter extrapolated to the 0.04 s ticks",
        )  # fmt: skip
        ax.plot(t, truth[:, k], color="k", lw=0.7, alpha=0.6, label="truth")
        ok = np.isfinite(est[:, k])
        lo = float(min(np.nanmin(est[ok, k]), truth[:, k].min())) - 0.015
        hi = float(max(np.nanmax(est[ok, k]), truth[:, k].max())) + 0.015
        ax.set_ylim(lo, hi)
        ax.set_ylabel(f"{lab} [m]")
        ax.grid(alpha=0.3)
    axes[0].legend(loc="upper right", fontsize=6.5, ncol=3)
    axes[0].set_title(
        f"Joint {joint}: camera data vs data fusion (cf. paper Fig. 15; outliers off-axis)"
    )
    axes[-1].set_xlabel("time [s]")
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


# --------------------------------------------------------------------------------------------
# the experiments
# --------------------------------------------------------------------------------------------


def _cameras_facing(
    positions: FloatArray,
    axes: tuple[FloatArray, FloatArray, FloatArray],
    skeleton: Skeleton,
    seed: int,
) -> tuple[CameraConfig, CameraConfig]:
    """:func:`default_camera_pair`, re-placed to watch a person: main 3 m in front, slightly to
    the person's left, at chest height; secondary front-right (2.3 m ahead, 1.4 m to the right),
    0.6 m higher.  Both look at a point 0.25 m to the right of the chest."""
    left, up, fwd = axes
    chest = positions[skeleton.joint_index("neck")] - 0.15 * up
    target = chest - 0.25 * left
    main, secondary = default_camera_pair(seed=seed, secondary_noise_factor=SECONDARY_NOISE_FACTOR)
    main = dataclasses.replace(main, pose=look_at(chest + 3.0 * fwd + 0.3 * left, target))
    secondary = dataclasses.replace(
        secondary, pose=look_at(chest + 2.3 * fwd - 1.4 * left + 0.6 * up, target)
    )
    return main, secondary


def validate_tracking(
    out_dir: Path | None,
    seed: int = 0,
    quick: bool = False,
    tick_s: float = TICK_S,
    eval_start_s: float = 1.0,
    savgol_window: int = 15,
    savgol_polyorder: int = 3,
    move_s: float = 3.0,
    process: ProcessSettings | None = None,
) -> dict[str, Any]:
    """Section 7.1.1: the filter bank's velocities and accelerations against a PUMA 260.

    See the module docstring for the set-up and the definitions of the outputs.

    Parameters
    ----------
    out_dir : Path or None
        Folder for the four PNG figures (created if needed); ``None``: no figures.
    seed : int
        Seed of the cameras (main ``seed``, secondary ``seed + 1``).
    quick : bool
        Shorter sequence (joint 2 alone and the combined move; for tests).
    tick_s : float
        Period [s] at which the bank is read.
    eval_start_s : float
        Metrics use ``t >= eval_start_s`` [s] (the filters converge from rest before it).
    savgol_window, savgol_polyorder : int
        Savitzky-Golay window (samples, odd) and polynomial order.
    move_s : float
        Duration [s] of each 60° move, out and back (:func:`paper_schedule`); shorter is faster.

    Returns
    -------
    dict
        JSON-ready: one entry per signal of :data:`SIGNALS` (``rmse``, ``lag_s``,
        ``rmse_lag_compensated``, ``savgol_rmse``, ``finite_difference_rmse``, ``peak_exact``,
        ``unit``), ``position_rmse_raw_m``, ``position_rmse_filtered_m``,
        ``position_rmse_filtered_at_stamp_m``, ``figures`` (paths written), ``settings`` and
        ``counters`` (the bank's).
    """
    sk = default_skeleton()
    emu = PumaArmEmulator(paper_schedule(quick=quick, move_s=move_s), skeleton=sk)
    configs = _cameras_facing(emu.rest_positions, emu.axes, sk, seed)
    fusion = _calibrated_fusion(configs, (1.0, SECONDARY_NOISE_FACTOR), emu, sk, seed)
    t_end = emu.duration
    frames = _record(emu, configs, t_end, sk)
    ticks = np.arange(0.0, t_end + 1e-9, tick_s)
    track = _track(frames, fusion, ticks, sk, drop_frozen=True, process=process)
    jw = sk.joint_index("r_wrist")
    main = configs[0]
    raw = _raw(frames, main.camera_id, fusion[main.camera_id].transform)

    m = (ticks >= eval_start_s) & track.joint_valid[:, jw]
    te = ticks[m]
    exact = emu.reference(te)
    est = {
        "wrist_velocity": track.velocities[m, jw],
        "wrist_acceleration": track.accelerations[m, jw],
        "elbow_angular_velocity": track.omega[m, jw],
        "elbow_angular_acceleration": track.alpha[m, jw],
    }
    shifted = emu.reference(te[:, None] - _LAGS[None, :])
    sg = _differentiate(raw, jw, main.rate_hz, savgol_window, savgol_polyorder)
    fd = _differentiate(raw, jw, main.rate_hz, None)
    result: dict[str, Any] = {}
    for name, unit in SIGNALS.items():
        e = est[name]
        by_lag = [_rmse(e - shifted[name][:, i]) for i in range(len(_LAGS))]
        best = int(np.argmin(by_lag))
        entry: dict[str, Any] = {"unit": unit, "rmse": _rmse(e - exact[name])}
        entry["lag_s"] = float(_LAGS[best])
        entry["rmse_lag_compensated"] = float(by_lag[best])
        for key, series in (("savgol_rmse", sg[name]), ("finite_difference_rmse", fd[name])):
            ts, val = series
            keep = ts >= eval_start_s
            entry[key] = _rmse(val[keep] - emu.reference(ts[keep])[name])
        entry["peak_exact"] = float(np.max(np.linalg.norm(exact[name], axis=-1)))
        result[name] = entry
    keep = raw.valid[:, jw] & (raw.stamps >= eval_start_s)
    truth_raw = emu.reference(raw.stamps[keep])["wrist_position"]
    result["position_rmse_raw_m"] = _rmse(raw.positions[keep, jw] - truth_raw)
    result["position_rmse_filtered_m"] = _rmse(track.positions[m, jw] - exact["wrist_position"])
    ms = m & np.isfinite(track.stamp)
    result["position_rmse_filtered_at_stamp_m"] = _rmse(
        track.stamp_positions[ms, jw] - emu.reference(track.stamp[ms])["wrist_position"]
    )
    figures: list[str] = []
    if out_dir is not None:
        out = Path(out_dir)
        out.mkdir(parents=True, exist_ok=True)
        titles = {
            "wrist_velocity": ("tracking_wrist_velocity.png", "Linear velocity of the wrist"),
            "wrist_acceleration": (
                "tracking_wrist_acceleration.png",
                "Linear acceleration of the wrist",
            ),
            "elbow_angular_velocity": (
                "tracking_elbow_angular_velocity.png",
                "Angular velocity of the elbow (forearm = PUMA link 3)",
            ),
            "elbow_angular_acceleration": (
                "tracking_elbow_angular_acceleration.png",
                "Angular acceleration of the elbow (forearm = PUMA link 3)",
            ),
        }
        for name, (fname, title) in titles.items():
            ts, val = sg[name]
            ts, val = ts[ts >= eval_start_s], val[ts >= eval_start_s]
            _plot_signal(
                out / fname, title, SIGNALS[name], te, exact[name], est[name], ts, val,
                result[name]["lag_s"],
            )  # fmt: skip
            figures.append(str(out / fname))
    result["figures"] = figures
    result["settings"] = {
        "seed": seed,
        "quick": quick,
        "duration_s": t_end,
        "tick_s": tick_s,
        "eval_start_s": eval_start_s,
        "savgol_window": savgol_window,
        "savgol_polyorder": savgol_polyorder,
        "move_s": move_s,
        "camera_to_robot": "main: true pose; secondary: eq. 18 calibration against main",
        "secondary_noise_factor": SECONDARY_NOISE_FACTOR,
        "bone_rates": "full link rates (twist included), filter joint r_wrist vs PUMA link 3",
    }
    result["counters"] = track.counters
    return result


def occlusion_experiment(
    out_dir: Path | None,
    seed: int = 0,
    quick: bool = False,
    tick_s: float = TICK_S,
    process: ProcessSettings | None = None,
) -> dict[str, Any]:
    """Section 7.1.2 / Fig. 15: a stuck secondary camera, then a lost main camera.

    See the module docstring.  Episode windows are capture times [s]: full run 22 s, stuck
    6-10 s, loss 14-18 s; quick run 12 s, stuck 3-5.5 s, loss 7.5-10 s.  Errors are RMSEs [m] of
    the pelvis position against the truth over ``t >= 0.5`` s (inside a window for the episode
    entries): the filter's at the ticks and at the newest applied stamp, a camera's at its
    frames' stamps (robot frame, through the camera's true pose).

    Parameters
    ----------
    out_dir : Path or None
        Folder for ``tracking_occlusion.png``; ``None``: no figure.
    seed : int
        Seed of the cameras (main ``seed``, secondary ``seed + 1``).
    quick : bool
        Shorter run (for tests).
    tick_s : float
        Period [s] at which the bank is read.

    Returns
    -------
    dict
        JSON-ready: ``joint``, ``stuck_episode``, ``loss_episode``, ``overall``, ``counters``,
        ``figures``, ``settings``.
    """
    if quick:
        t_end, stuck, loss = 12.0, (3.0, 5.5), (7.5, 10.0)
    else:
        t_end, stuck, loss = 22.0, (6.0, 10.0), (14.0, 18.0)
    sk = default_skeleton()
    person = SwayingHuman(t_end, skeleton=sk)
    main, secondary = _cameras_facing(person.rest_positions, person.axes, sk, seed)
    main = dataclasses.replace(main, loss_windows=(loss,))
    secondary = dataclasses.replace(
        secondary,
        stuck_windows=(stuck,),
        outlier_probability=OUTLIER_PROBABILITY,
        outlier_jump_m=OUTLIER_JUMP_M,
    )
    configs = (main, secondary)
    fusion = _fusion_cameras(configs, (1.0, SECONDARY_NOISE_FACTOR))
    frames = _record(person, configs, t_end, sk)
    ticks = np.arange(0.0, t_end + 1e-9, tick_s)
    track = _track(frames, fusion, ticks, sk, drop_frozen=True, process=process)
    naive = _track(frames, fusion, ticks, sk, drop_frozen=False, process=process)
    j = sk.joint_index("pelvis")
    raws = {c.camera_id: _raw(frames, c.camera_id, fusion[c.camera_id].transform) for c in configs}
    truth_ticks = person.positions(ticks)[:, j]
    truth_stamp = person.positions(np.where(np.isfinite(track.stamp), track.stamp, 0.0))[:, j]

    def window(t: FloatArray, w: tuple[float, float] | None) -> BoolArray:
        m = t >= 0.5
        return m if w is None else m & (t >= w[0]) & (t < w[1])

    def filt(tr: _Track, w: tuple[float, float] | None = None) -> dict[str, float]:
        m = tr.joint_valid[:, j] & window(ticks, w)
        err = tr.positions[m, j] - truth_ticks[m]
        mx = float(np.max(np.linalg.norm(err, axis=-1))) if err.size else float("nan")
        return {
            "filter_rmse_m": _rmse(err),
            "filter_max_error_m": mx,
            "filter_rmse_at_stamp_m": _rmse(tr.stamp_positions[m, j] - truth_stamp[m]),
        }

    def cam_err(cid: str, w: tuple[float, float] | None = None) -> FloatArray:
        r = raws[cid]
        m = r.valid[:, j] & window(r.stamps, w)
        return np.asarray(r.positions[m, j] - person.positions(r.stamps[m])[:, j])

    def cam(cid: str, w: tuple[float, float] | None = None) -> float:
        return _rmse(cam_err(cid, w))

    def inliers(cid: str, w: tuple[float, float] | None = None) -> tuple[float, int]:
        e = cam_err(cid, w)
        out = np.linalg.norm(e, axis=-1) > OUTLIER_ERROR_M
        return _rmse(e[~out]), int(np.count_nonzero(out))

    loss_in, loss_out = inliers(secondary.camera_id, loss)
    all_in, all_out = inliers(secondary.camera_id)

    invalid = ~(track.valid & track.joint_valid[:, j]) & (ticks >= 0.5)
    result: dict[str, Any] = {
        "joint": "pelvis",
        "stuck_episode": {
            "window_s": list(stuck),
            "camera": secondary.camera_id,
            **filt(track, stuck),
            "filter_rmse_no_detector_m": filt(naive, stuck)["filter_rmse_m"],
            "remaining_camera_raw_rmse_m": cam(main.camera_id, stuck),
            "stuck_camera_rmse_m": cam(secondary.camera_id, stuck),
        },
        "loss_episode": {
            "window_s": list(loss),
            "camera": main.camera_id,
            **filt(track, loss),
            "remaining_camera_raw_rmse_m": cam(secondary.camera_id, loss),
            "remaining_camera_raw_rmse_inliers_m": loss_in,
            "remaining_camera_outliers": loss_out,
            "remaining_camera_noise_std_m": float(
                SECONDARY_NOISE_FACTOR * math.sqrt(sum(PAPER_LKF_R))
            ),
        },
        "overall": {
            **filt(track),
            "filter_rmse_no_detector_m": filt(naive)["filter_rmse_m"],
            "main_raw_rmse_m": cam(main.camera_id),
            "secondary_raw_rmse_m": cam(secondary.camera_id),
            "secondary_raw_rmse_inliers_m": all_in,
            "secondary_outliers": all_out,
            "tracker_invalid_s": float(np.count_nonzero(invalid) * tick_s),
        },
        "counters": track.counters,
    }
    figures: list[str] = []
    if out_dir is not None:
        out = Path(out_dir)
        out.mkdir(parents=True, exist_ok=True)
        path = out / "tracking_occlusion.png"
        rm, rs = raws[main.camera_id], raws[secondary.camera_id]
        ok = np.isfinite(track.stamp)
        _, first = np.unique(track.stamp[ok], return_index=True)
        at_stamp = (track.stamp[ok][first], track.stamp_positions[ok][first][:, j])
        _plot_occlusion(
            path, ticks, track.positions[:, j], at_stamp, truth_ticks,
            (rm.stamps, rm.positions[:, j]),
            (rs.stamps, rs.positions[:, j]), stuck, loss, "pelvis (torso)",
        )  # fmt: skip
        figures.append(str(path))
    result["figures"] = figures
    result["settings"] = {
        "seed": seed,
        "quick": quick,
        "duration_s": t_end,
        "tick_s": tick_s,
        "camera_to_robot": "true camera poses (the secondary's calibration error uncorrected)",
        "secondary_noise_factor": SECONDARY_NOISE_FACTOR,
        "secondary_outlier_probability": OUTLIER_PROBABILITY,
        "secondary_outlier_jump_m": list(OUTLIER_JUMP_M),
        "stuck_detector": "drop frames repeating the camera's previous frame exactly",
    }
    return result


def preset_process(
    preset: str = "default", process: dict[str, Any] | None = None
) -> ProcessSettings:
    """The filters' process models of a settings preset (``default``: the measured Q;
    ``paper``: the paper's, :data:`hrcsafe.runtime.settings.PRESET_TRACKING`) with the
    ``[tracking.process]`` keys of ``process`` over them (checked, errors name the key)."""
    table = tracking_table(preset, {"process": process or {}}).get("process", {})
    return from_table(ProcessSettings, table, "tracking.process")


def tracking_experiments(
    out_dir: Path | None = None,
    seed: int = 0,
    quick: bool = False,
    preset: str = "default",
    process: dict[str, Any] | None = None,
) -> dict[str, Any]:
    """Both experiments with the filters of ``preset`` (and the ``[tracking.process]`` keys
    of ``process`` over them): ``{"validation": validate_tracking(...), "occlusion": ...,
    "preset": preset, "process": the process settings}``."""
    settings = preset_process(preset, process)
    return {
        "validation": validate_tracking(out_dir, seed=seed, quick=quick, process=settings),
        "occlusion": occlusion_experiment(out_dir, seed=seed, quick=quick, process=settings),
        "preset": preset,
        "process": dataclasses.asdict(settings),
    }
