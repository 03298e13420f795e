"""The human-state estimator of Fig. 7 (left half): skeleton frames in, a :class:`HumanState` out.

:class:`HumanStateEstimator` is what turns the frames of any number of skeleton cameras
(:class:`~hrcsafe.tracking.sources.SkeletonSource`) into the human state the safety filter
acts on, at the runtime's time ``t``:

1. **Frames** that have arrived (from every source, in arrival order, possibly out of capture
   order) less those that repeat their camera's previous frame exactly (a stuck camera,
   :mod:`hrcsafe.tracking.stuck`) go through the bank of Kalman filters
   (:class:`~hrcsafe.tracking.bank.TrackerBank`: each camera's transform from calibration and
   its covariances, gates, re-ordering, timeouts).  Malformed frames are dropped and counted.
2. **The estimate** at ``t`` (frames are stamped on the sensors' clock, ``sensor_offset_s``
   ahead of the runtime's) is *invalid* when the bank says so: no frame for
   ``fusion.timeout_s``; the filter then brakes.
3. **Skeleton Bones** (:func:`~hrcsafe.human.bones.correct_bones`) restores the reference bone
   lengths of the valid joints.
4. **Hidden body parts** (:mod:`hrcsafe.runtime.hidden_parts`).  A joint of the person's body
   that no camera gives (hidden from every camera, e.g. the far arm behind the torso when one
   camera is lost, or never seen at all) is placed at its nearest tracked joint and inflated
   by the bone lengths between them: the barrier keeps the robot away from wherever it can
   be.  A body part that vanishes is never silently dropped, and never stops the robot by
   itself either.

No ground truth enters here; the simulator scores the estimates after the run.
"""

from __future__ import annotations

from collections.abc import Iterable, Mapping, Sequence
from types import MappingProxyType
from typing import NamedTuple

import numpy as np
from numpy.typing import NDArray

from hrcsafe.human.bones import BoneLengthTracker, BoneReference, correct_bones
from hrcsafe.human.skeleton import Skeleton
from hrcsafe.human.state import HumanState
from hrcsafe.robot.model import RobotModel
from hrcsafe.runtime.hidden_parts import HiddenPartBound
from hrcsafe.runtime.settings import EstimatorSettings
from hrcsafe.tracking.bank import TrackerBank
from hrcsafe.tracking.frames import SkeletonFrame
from hrcsafe.tracking.results import TrackerCounters
from hrcsafe.tracking.settings import FusionCamera
from hrcsafe.tracking.sources import SkeletonSource
from hrcsafe.tracking.stuck import FrozenFrameFilter

FloatArray = NDArray[np.float64]
BoolArray = NDArray[np.bool_]

#: A joint counts as confident for the bone-length tracker when a camera frame captured at most
#: this long ago [s] updated its position (a 30 Hz camera with 60 ms of latency: 93 ms).
BONE_SAMPLE_AGE_S = 0.1


class Calibration(NamedTuple):
    """What the set-up of a cell gives the estimator.

    Attributes
    ----------
    cameras : Mapping[str, FusionCamera]
        Camera id -> its transform to the robot base frame (eqs. 18, 20) and its measurement
        covariances.
    bones : BoneReference
        Skeleton Bones reference lengths.
    tracked : BoolArray, shape (J,)
        Joints seen during set-up.
    body : BoolArray, shape (J,), optional
        The joints the person's body has, bounded when hidden (default: every joint of the
        skeleton; an upper-body recording has no legs).
    """

    cameras: Mapping[str, FusionCamera]
    bones: BoneReference
    tracked: BoolArray
    body: BoolArray | None = None


class EstimatorCounters(NamedTuple):
    """Cumulative counters of a :class:`HumanStateEstimator`.

    Attributes
    ----------
    frames : int
        Frames taken from the sources (stuck ones included).
    bank : TrackerCounters
        The filter bank's counters (received, applied, dropped, rejected...).
    stuck_frames_dropped : Mapping[str, int]
        Per camera, frames dropped as repeats of the previous one.
    hidden_part_estimates : int
        Valid estimates in which the hidden-body-part rule bounded a hidden joint.
    bones_corrections : int
        Bones corrected by Skeleton Bones.
    invalid_s : float
        Runtime time [s] during which the estimate was invalid.
    """

    frames: int
    bank: TrackerCounters
    stuck_frames_dropped: Mapping[str, int]
    hidden_part_estimates: int
    bones_corrections: int
    invalid_s: float


class HumanStateEstimator:
    """Skeleton frames -> the human state of the safety filter (module docstring).

    Parameters
    ----------
    skeleton : Skeleton
        The tracked skeleton.
    robot : RobotModel
        The arm.
    calibration : Calibration
        Camera transforms and covariances, bone reference, tracked joints.
    settings : EstimatorSettings
        Skeleton Bones, the hidden-part margin, the bank's timing, gates and process models.
    ds : float
        The safety filter's :math:`D_s` [m] (kept for the callers' symmetry with the filter).
    sources : sequence of SkeletonSource
        Where :meth:`update` takes frames from.
    sensor_offset_s : float
        Sensor time minus runtime time [s]: frames are stamped and polled on the sensors' clock.
    """

    def __init__(
        self,
        skeleton: Skeleton,
        robot: RobotModel,
        calibration: Calibration,
        settings: EstimatorSettings,
        ds: float,
        sources: Sequence[SkeletonSource] = (),
        *,
        sensor_offset_s: float = 0.0,
    ) -> None:
        self.skeleton = skeleton
        self.robot = robot
        self.calibration = calibration
        self.settings = settings
        self.ds = float(ds)
        self.sources = tuple(sources)
        self.sensor_offset_s = float(sensor_offset_s)
        self.bank = TrackerBank(
            skeleton,
            calibration.cameras,
            process=settings.process,
            gates=settings.gates,
            fusion=settings.fusion,
        )
        body = calibration.body
        if body is None:
            body = np.ones(skeleton.n_joints, dtype=bool)
        self.hidden_parts = HiddenPartBound(
            skeleton, calibration.bones, body, settings.hidden_part_margin_m
        )
        self.bone_lengths = BoneLengthTracker(calibration.bones)
        self._frozen = FrozenFrameFilter()
        self._last_t = 0.0
        self._invalid_s = 0.0
        self._frames = 0
        self._hidden_bounded = 0
        self._bones_corrected = 0

    @property
    def counters(self) -> EstimatorCounters:
        """A snapshot of the cumulative counters."""
        return EstimatorCounters(
            frames=self._frames,
            bank=self.bank.counters,
            stuck_frames_dropped=MappingProxyType(dict(self._frozen.dropped)),
            hidden_part_estimates=self._hidden_bounded,
            bones_corrections=self._bones_corrected,
            invalid_s=self._invalid_s,
        )

    def process(self, frames: Iterable[SkeletonFrame], now: float | None = None) -> None:
        """Fuse ``frames`` in the order given (stuck, malformed, out-of-order frames dropped,
        counted; with ``now`` [s, sensors' clock] frames stamped after it by more than
        ``tracking.fusion.future_tolerance_s`` are dropped too)."""
        for f in frames:
            self._frames += 1
            if not self._frozen.is_frozen(f):
                self.bank.process_or_drop(f, now)

    def update(self, t: float, q: FloatArray) -> HumanState:
        """Take the frames that have arrived by runtime time ``t`` [s] from every source (in
        arrival order), fuse them and return the estimate at ``t`` for the robot at ``q``."""
        tau = t + self.sensor_offset_s
        arrived: list[SkeletonFrame] = []
        for src in self.sources:
            arrived.extend(src.poll(tau))
        arrived.sort(key=lambda f: f.arrival)
        self.process(arrived, tau)
        return self.estimate(t, q)

    def estimate(self, t: float, q: FloatArray) -> HumanState:
        """The human state at runtime time ``t`` [s] (steps 2-4 of the module docstring;
        ``q``, the robot's joint positions [rad], is part of the perception interface)."""
        est = self.bank.estimate(t + self.sensor_offset_s)
        dt = max(0.0, t - self._last_t)
        self._last_t = t
        if not est.valid:
            self._invalid_s += dt
            return HumanState.invalid(t, self.skeleton.n_joints, est.reason)
        fresh = est.joint_valid & self.bank.fresh(t + self.sensor_offset_s, BONE_SAMPLE_AGE_S)
        reference = self.bone_lengths.update(t, est.positions, fresh)
        pos, n_corr = correct_bones(
            est.positions, est.joint_valid, reference, self.settings.bones_epsilon_m
        )
        self._bones_corrected += n_corr
        state = HumanState(
            t,
            True,
            pos,
            est.velocities,
            est.accelerations,
            est.quaternions,
            est.omega,
            est.alpha,
            est.joint_valid,
        )
        bounded = self.hidden_parts.bound(state)
        if bounded is not state:
            self._hidden_bounded += 1
        return bounded
