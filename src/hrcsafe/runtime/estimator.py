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
3. **Hidden body parts.**  A joint that was tracked at set-up but has timed out (hidden from
   every camera, e.g. the far arm behind the torso when one camera is lost) is bounded by the
   skeleton: it lies within the sum of the reference bone lengths (Skeleton Bones) from its
   nearest still-tracked ancestor.  If that bound comes within ``ds + stop_margin_m`` of the
   robot, the state is invalid and the robot brakes; otherwise the joint's capsules are left
   out of this cycle's barriers (they cannot be near the robot).  A body part that vanishes
   *near* the robot is never silently dropped.
4. **Skeleton Bones** (:func:`~hrcsafe.human.bones.correct_bones`) restores the reference bone
   lengths of the valid joints.

No ground truth enters here; the simulator scores the estimates after the run.
"""

from __future__ import annotations

from collections.abc import Iterable, Mapping, Sequence
from types import MappingProxyType
from typing import NamedTuple

import numpy as np
from numpy.typing import NDArray

from hrcsafe.geometry.capsules import point_capsule_distance
from hrcsafe.human.bones import BoneReference, correct_bones
from hrcsafe.human.skeleton import Skeleton
from hrcsafe.human.state import HumanState
from hrcsafe.robot.model import RobotModel
from hrcsafe.runtime.settings import EstimatorSettings
from hrcsafe.tracking.bank import TrackerBank
from hrcsafe.tracking.frames import SkeletonFrame
from hrcsafe.tracking.results import TrackerCounters
from hrcsafe.tracking.settings import FusionCamera
from hrcsafe.tracking.sources import SkeletonSource
from hrcsafe.tracking.stuck import FrozenFrameFilter

FloatArray = NDArray[np.float64]
BoolArray = NDArray[np.bool_]

#: Reach [m] assumed for a bone whose reference length is unknown (never seen at set-up), in the
#: hidden-body-part bound.
UNKNOWN_BONE_REACH_M = 0.5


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
        Joints seen during set-up (the joints the hidden-body-part rule watches).
    """

    cameras: Mapping[str, FusionCamera]
    bones: BoneReference
    tracked: BoolArray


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
    hidden_part_brake_ticks : int
        Estimates made invalid by the hidden-body-part rule.
    bones_corrections : int
        Bones corrected by Skeleton Bones.
    invalid_s : float
        Runtime time [s] during which the estimate was invalid.
    """

    frames: int
    bank: TrackerCounters
    stuck_frames_dropped: Mapping[str, int]
    hidden_part_brake_ticks: int
    bones_corrections: int
    invalid_s: float


def hidden_part_reach(skeleton: Skeleton, bones: BoneReference) -> FloatArray:
    """Per joint, the reference length [m] of the bone ending at it
    (:data:`UNKNOWN_BONE_REACH_M` where the reference is unknown; 0 at the root)."""
    lengths = np.asarray(bones.lengths, dtype=float).copy()
    lengths[~np.isfinite(lengths)] = UNKNOWN_BONE_REACH_M
    lengths[skeleton.parents < 0] = 0.0
    return lengths


class HumanStateEstimator:
    """Skeleton frames -> the human state of the safety filter (module docstring).

    Parameters
    ----------
    skeleton : Skeleton
        The tracked skeleton.
    robot : RobotModel
        The arm (its capsules bound hidden body parts).
    calibration : Calibration
        Camera transforms and covariances, bone reference, tracked joints.
    settings : EstimatorSettings
        Skeleton Bones, the hidden-part margin, the bank's timing, gates and process models.
    ds : float
        The safety filter's :math:`D_s` [m] (the hidden-body-part rule's margin adds to it).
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
        self._reach = hidden_part_reach(skeleton, calibration.bones)
        self._frozen = FrozenFrameFilter()
        self._last_t = 0.0
        self._invalid_s = 0.0
        self._frames = 0
        self._hidden_brakes = 0
        self._bones_corrected = 0

    @property
    def counters(self) -> EstimatorCounters:
        """A snapshot of the cumulative counters."""
        return EstimatorCounters(
            frames=self._frames,
            bank=self.bank.counters,
            stuck_frames_dropped=MappingProxyType(dict(self._frozen.dropped)),
            hidden_part_brake_ticks=self._hidden_brakes,
            bones_corrections=self._bones_corrected,
            invalid_s=self._invalid_s,
        )

    def process(self, frames: Iterable[SkeletonFrame]) -> None:
        """Fuse ``frames`` in the order given (stuck and malformed frames dropped, counted)."""
        for f in frames:
            self._frames += 1
            if not self._frozen.is_frozen(f):
                self.bank.process_or_drop(f)

    def update(self, t: float, q: FloatArray) -> HumanState:
        """Take the frames that have arrived by runtime time ``t`` [s] from every source (in
        arrival order), fuse them and return the estimate at ``t`` for the robot at ``q``."""
        tau = t + self.sensor_offset_s
        arrived: list[SkeletonFrame] = []
        for src in self.sources:
            arrived.extend(src.poll(tau))
        arrived.sort(key=lambda f: f.arrival)
        self.process(arrived)
        return self.estimate(t, q)

    def estimate(self, t: float, q: FloatArray) -> HumanState:
        """The human state at runtime time ``t`` [s] for the robot at joint positions ``q``
        (steps 2-4 of the module docstring)."""
        est = self.bank.estimate(t + self.sensor_offset_s)
        dt = max(0.0, t - self._last_t)
        self._last_t = t
        if est.valid:
            missing = self.calibration.tracked & ~est.joint_valid
            if missing.any() and self._hidden_part_near_robot(est, missing, q):
                self._hidden_brakes += 1
                return self._invalid(t, dt)
        if not est.valid:
            return self._invalid(t, dt)
        pos, n_corr = correct_bones(
            est.positions, est.joint_valid, self.calibration.bones, self.settings.bones_epsilon_m
        )
        self._bones_corrected += n_corr
        return HumanState(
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

    def _invalid(self, t: float, dt: float) -> HumanState:
        self._invalid_s += dt
        return HumanState.invalid(t, self.skeleton.n_joints)

    def _hidden_part_near_robot(self, est: HumanState, missing: BoolArray, q: FloatArray) -> bool:
        """Could a timed-out joint be within ``ds + stop_margin_m`` of the robot?"""
        sk = self.skeleton
        a, b = self.robot.capsules_at(q)
        r = self.robot.capsules.radius
        limit = self.ds + self.settings.stop_margin_m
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
