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
   lengths of the valid joints.  A joint whose track was just (re-)initialised is *tentative*
   until ``gates.warmup_updates`` gated measurements have confirmed it
   (:meth:`~hrcsafe.tracking.bank.TrackerBank.confirmed`): the initialising measurement is not
   gated, and an outlier can start a track far from the body.  A tentative joint is treated as
   hidden (step 4), so that Skeleton Bones never moves the confirmed joints of its subtree to
   it (measured on an ``around`` run: a pelvis re-initialised 0.82 m off moved the whole upper
   body 0.68 m, and the arm started moving into the hand it no longer saw).  A person with no
   confirmed joint at all (just seen, or every track restarted) is taken as the tentative
   joints give them, without Skeleton Bones: there is nothing else to bound them from, and a
   person who appears next to the robot must not be invisible until the gates have confirmed
   them.
4. **Hidden body parts** (:mod:`hrcsafe.runtime.hidden_parts`).  A joint of the person's body
   that no camera gives (hidden from every camera, e.g. the far arm behind the torso when one
   camera is lost, or never seen at all) is placed at its nearest tracked joint and inflated
   by the bone lengths between them: the barrier keeps the robot away from wherever it can
   be.  A body part that vanishes is never silently dropped, and never stops the robot by
   itself either.
5. **Stale body parts** (:mod:`hrcsafe.runtime.stale_parts`, with ``stale_parts``).  A tracked
   joint whose last accepted position is older than the controller's ``reaction_time`` (the
   age its braking check and separation rows trust) is inflated by how far the person may
   have moved since then; a hidden joint bounded from it (step 4) carries that along.

Several people: frames carry the person's body id (:attr:`SkeletonFrame.body`); each person
has a bank, a bone-length tracker and a hidden-part bound of their own, started by their first
frame (the bone reference starts from the set-up person's; the first body seen is the set-up
person, whatever its id) and the estimate stacks the people
in body order (``P * J`` joints, the barriers' layout).  A person whose track times out makes
the whole estimate invalid (the filter brakes): somebody the cameras lost may be anywhere.  A
body id is any integer in :math:`[0, 2^{32})` (the ROS 2 message's; a body-tracking SDK numbers
the people it sees as it likes), and at most :data:`MAX_PEOPLE` bodies are tracked.  A frame
of a body that cannot be tracked (a further one, an id that is not such an integer, or a new
body whose first frame the bank drops as malformed) is dropped and counted, and makes the
estimate invalid for ``fusion.timeout_s`` after it: a person the estimator does not track is a
person the filter cannot keep clear of.  A new body's frame without a valid joint starts
nobody.

People who leave (``exit_radius_m`` > 0, off by default).  A person whose track times out is
*forgotten*, not a reason to brake, when their last estimate lay wholly outside the monitored
zone (every valid joint, grown by its inflation and the largest body capsule's radius, farther
than ``exit_radius_m`` from the robot base frame's z axis by :math:`c` at :math:`t_c`, and
:math:`c - v_H (t - t_c) > 0`: taken from the estimate that showed them farthest out, since
the joints they leave the view with bound the others loosely) and every calibrated camera has sent
a well-formed frame within ``fusion.timeout_s`` (a frame without a valid joint when it sees
nobody: a heartbeat).  With nobody left the estimate is valid and holds nobody while every
camera keeps sending; a dead camera makes it invalid.  This rests on the cell: the cameras see
the whole zone (anyone inside it is seen by a camera unless hidden by another body or the arm),
and their heartbeats come from the sensor's captures (a camera stuck while it saw nobody
cannot be told from a live one by its frames).  A person lost *inside* the zone still makes
the estimate invalid: they may be hidden next to the arm.  The radius must be at least the
arm's reach (:attr:`RobotModel.reach_bound`) plus :data:`EXIT_MARGIN_M`, so that somebody who
comes back is seen again before they can reach a moving link.

No ground truth enters here; the simulator scores the estimates after the run.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Iterable, Mapping, Sequence
from types import MappingProxyType
from typing import NamedTuple, Protocol, runtime_checkable

import numpy as np
from numpy.typing import NDArray

from hrcsafe.errors import ConfigError
from hrcsafe.human.bones import BoneLengthTracker, BoneReference, correct_bones
from hrcsafe.human.skeleton import Skeleton
from hrcsafe.human.state import HumanState
from hrcsafe.robot.model import RobotModel
from hrcsafe.runtime.hidden_parts import HiddenPartBound
from hrcsafe.runtime.settings import EstimatorSettings
from hrcsafe.runtime.stale_parts import StalePartBound
from hrcsafe.tracking.bank import TrackerBank
from hrcsafe.tracking.frames import SkeletonFrame
from hrcsafe.tracking.results import (
    FrameResult,
    FrameStatus,
    TrackerCounters,
    summed_counters,
)
from hrcsafe.tracking.settings import FusionCamera
from hrcsafe.tracking.sources import SkeletonSource
from hrcsafe.tracking.stuck import FrozenFrameFilter

FloatArray = NDArray[np.float64]
BoolArray = NDArray[np.bool_]

#: Largest number of people (distinct body ids) the estimator tracks.
MAX_PEOPLE = 8
#: Body ids are unsigned 32-bit integers (``hrcsafe_msgs/msg/Skeleton``'s ``body``).
MAX_BODY_ID = 2**32 - 1
#: Least distance [m] between the arm's reach and the monitored zone's edge
#: (``exit_radius_m``): a person coming back at 2.0 m/s needs 0.5 s from there, more than the
#: tracker needs to see them again (one frame, the latency) and the arm to stop.
EXIT_MARGIN_M = 1.0
#: Speed bound [m/s] of a body part after the estimate that placed a person outside the zone
#: (ISO 13855's 2.0 m/s; the controller's ``human_speed`` when the estimator has it, through
#: its stale-part bound).
EXIT_HUMAN_SPEED = 2.0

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


@runtime_checkable
class PerceptionRecorder(Protocol):
    """What records the estimator's inputs (an MCAP log): ``perception(t, q, frames)`` is
    called at every :meth:`HumanStateEstimator.update` with the runtime time ``t`` [s], the
    joint positions ``q`` [rad] and the frames taken, in the order they are fused; with these,
    :func:`hrcsafe.io.mcap_replay.replay` runs the same estimator again."""

    def perception(self, t: float, q: FloatArray, frames: Sequence[SkeletonFrame]) -> None:
        """Record one update's inputs."""

    def add_metadata(self, name: str, data: dict[str, str]) -> None:
        """Record what the estimator was built with (once, before the first update)."""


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
    people : int
        People tracked (body ids seen).
    frames_dropped_body : int
        Frames dropped for a body that cannot be tracked (an id that is not an integer in
        ``[0, 2^32)``, or a body beyond :data:`MAX_PEOPLE`); each makes the estimate invalid
        for ``fusion.timeout_s``.
    tentative_joints : int
        Joint estimates treated as hidden because their track was (re-)initialised and not yet
        confirmed (summed over estimates; :meth:`TrackerBank.confirmed`).
    stale_part_estimates : int
        Valid estimates (per person) in which a tracked joint older than the trusted age was
        inflated (:mod:`hrcsafe.runtime.stale_parts`).
    people_left : int
        People forgotten after they left the monitored zone (``exit_radius_m``).
    """

    frames: int
    bank: TrackerCounters
    stuck_frames_dropped: Mapping[str, int]
    hidden_part_estimates: int
    bones_corrections: int
    invalid_s: float
    people: int = 1
    frames_dropped_body: int = 0
    tentative_joints: int = 0
    stale_part_estimates: int = 0
    people_left: int = 0


class _Person:
    """What the estimator keeps per tracked person."""

    def __init__(
        self, skeleton: Skeleton, calibration: Calibration, settings: EstimatorSettings
    ) -> None:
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
            skeleton,
            calibration.bones,
            body,
            settings.hidden_part_margin_m,
            settings.mirror_bone_tolerance,
        )
        self.bone_lengths = BoneLengthTracker(calibration.bones)
        self.frozen = FrozenFrameFilter()
        # how far [m] beyond the monitored zone the person was at least, and when [s]
        self.clearance = -math.inf
        self.clearance_t = 0.0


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
    recorder : PerceptionRecorder, optional
        Told every update's inputs (:attr:`recorder`; an MCAP log).
    stale_parts : StalePartBound, optional
        Inflates tracked joints older than the controller trusts (step 5;
        :meth:`StalePartBound.from_controller`); ``None``: no such inflation (a controller
        that relies on no reaction time, the ``paper`` preset).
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
        recorder: PerceptionRecorder | None = None,
        stale_parts: StalePartBound | None = None,
    ) -> None:
        self.skeleton = skeleton
        self.robot = robot
        self.calibration = calibration
        self.settings = settings
        self.ds = float(ds)
        self.sources = tuple(sources)
        self.sensor_offset_s = float(sensor_offset_s)
        self.recorder = recorder
        self.stale_parts = stale_parts
        # body id -> person; the set-up person from the start, under the id of the first body
        # seen (a body-tracking SDK may number its first person 1, or 4711)
        self._setup = _Person(skeleton, calibration, settings)
        self._setup_used = False
        self._people: dict[int, _Person] = {}
        exit_r = float(settings.exit_radius_m)
        least = float(np.max(robot.reach_bound)) + EXIT_MARGIN_M
        if exit_r and exit_r < least:
            raise ConfigError(
                "tracking.exit_radius_m",
                exit_r,
                f"0 (nobody is forgotten) or at least {least:.2f} m (the arm's reach "
                f"{least - EXIT_MARGIN_M:.2f} m plus {EXIT_MARGIN_M} m)",
            )
        # the monitored zone: sensors' time [s] of each camera's newest well-formed frame
        self._exit_r = exit_r
        self._body_r = float(np.max(skeleton.capsule_radius))
        self._exit_speed = EXIT_HUMAN_SPEED if stale_parts is None else stale_parts.human_speed
        self._alive = dict.fromkeys(calibration.cameras, -math.inf)
        self._left = 0
        self._gone: list[TrackerCounters] = []
        self._last_t = 0.0
        self._invalid_s = 0.0
        self._frames = 0
        self._hidden_bounded = 0
        self._bones_corrected = 0
        self._tentative = 0
        self._bad_body = 0
        # sensors' time [s] of the last frame of a body that could not be tracked, and its id
        self._untracked_at = -math.inf
        self._untracked_body: object = None
        self._stale_inflated = 0

    @property
    def bank(self) -> TrackerBank:
        """The filter bank of the set-up person (the first body seen)."""
        return self._setup.bank

    @property
    def bone_lengths(self) -> BoneLengthTracker:
        """The bone-length tracker of the set-up person (the first body seen)."""
        return self._setup.bone_lengths

    @property
    def people(self) -> tuple[int, ...]:
        """The body ids tracked, in the order the estimate stacks them (none before the first
        frame)."""
        return tuple(sorted(self._people))

    @property
    def counters(self) -> EstimatorCounters:
        """A snapshot of the cumulative counters."""
        people = [self._people[b] for b in self.people]
        stuck: dict[str, int] = {}
        for p in people:
            for cam, n in p.frozen.dropped.items():
                stuck[cam] = stuck.get(cam, 0) + n
        return EstimatorCounters(
            frames=self._frames,
            bank=summed_counters([*self._gone, *(p.bank.counters for p in people)]),
            stuck_frames_dropped=MappingProxyType(stuck),
            hidden_part_estimates=self._hidden_bounded,
            bones_corrections=self._bones_corrected,
            invalid_s=self._invalid_s,
            people=len(people) + self._left,
            frames_dropped_body=self._bad_body,
            tentative_joints=self._tentative,
            stale_part_estimates=self._stale_inflated,
            people_left=self._left,
        )

    def process(self, frames: Iterable[SkeletonFrame], now: float | None = None) -> None:
        """Fuse ``frames`` in the order given (stuck, malformed, out-of-order frames dropped,
        counted; with ``now`` [s, sensors' clock] frames stamped after it by more than
        ``tracking.fusion.future_tolerance_s`` are dropped too)."""
        for f in frames:
            self._frames += 1
            body = getattr(f, "body", 0)
            ok = type(body) is int and 0 <= body <= MAX_BODY_ID
            person = self._people.get(body) if ok else None
            if person is not None:
                if not person.frozen.is_frozen(f):
                    self._alive_from(person.bank.process_or_drop(f, now))
                continue
            valid = getattr(f, "valid", None)
            if ok and isinstance(valid, np.ndarray) and valid.dtype == bool and not valid.any():
                # a new body without a joint seen: nobody yet (a camera's heartbeat)
                if self._exit_r and not self._setup.bank.frame_problem(f, now):
                    self._alive_at(f.camera_id, float(f.stamp))
                continue
            # a new body: the set-up person (the first body seen, whatever its id), or a
            # person of their own (also after the set-up person left: a fresh one); started
            # only by a frame the bank takes
            first = not self._setup_used
            if ok and first:
                new = self._setup
            elif ok and len(self._people) < MAX_PEOPLE:
                new = _Person(self.skeleton, self.calibration, self.settings)
            else:
                self._untracked(f, body, now)
                continue
            result = new.bank.process_or_drop(f, now)
            if result.status is FrameStatus.DROPPED_INVALID:
                self._untracked(f, body, now)
                continue
            self._alive_from(result)
            self._people[body] = new
            self._setup_used = True

    def _alive_from(self, result: FrameResult) -> None:
        """A frame the bank took shows that its camera captures (the monitored zone)."""
        if result.status is not FrameStatus.DROPPED_INVALID:
            self._alive_at(result.camera_id, result.stamp)

    def _alive_at(self, camera_id: str, stamp: float) -> None:
        """Camera ``camera_id`` captured at ``stamp`` [s, sensors' clock]."""
        if camera_id in self._alive:
            self._alive[camera_id] = max(self._alive[camera_id], stamp)

    def _cameras_alive(self, tau: float) -> bool:
        """Every calibrated camera sent a well-formed frame within the timeout of ``tau``
        [s, sensors' clock]."""
        timeout = self.settings.fusion.timeout_s
        return all(tau - s <= timeout for s in self._alive.values())

    def _nobody(self, t: float) -> HumanState:
        """A valid state without anybody in it (every joint invalid)."""
        empty = HumanState.invalid(t, self.skeleton.n_joints, "nobody in the monitored zone")
        return dataclasses.replace(empty, valid=True)

    def _untracked(self, frame: object, body: object, now: float | None) -> None:
        """Count a frame of a body that cannot be tracked (a further one, a malformed id or
        first frame) and make the estimate invalid for the timeout after it."""
        self._bad_body += 1
        when = now if now is not None else getattr(frame, "stamp", math.nan)
        if isinstance(when, float | int) and math.isfinite(when):
            self._untracked_at = max(self._untracked_at, float(when))
        self._untracked_body = body

    def update(self, t: float, q: FloatArray) -> HumanState:
        """Take the frames that have arrived by runtime time ``t`` [s] from every source (in
        arrival order), fuse them and return the estimate at ``t`` for the robot at ``q``."""
        tau = t + self.sensor_offset_s
        arrived: list[SkeletonFrame] = []
        for src in self.sources:
            arrived.extend(src.poll(tau))
        arrived.sort(key=lambda f: f.arrival)
        if self.recorder is not None:
            self.recorder.perception(t, q, arrived)
        self.process(arrived, tau)
        return self.estimate(t, q)

    def estimate(self, t: float, q: FloatArray) -> HumanState:
        """The human state at runtime time ``t`` [s] (steps 2-4 of the module docstring;
        ``q``, the robot's joint positions [rad], is part of the perception interface)."""
        dt = max(0.0, t - self._last_t)
        self._last_t = t
        timeout = self.settings.fusion.timeout_s
        if t + self.sensor_offset_s - self._untracked_at <= timeout:
            self._invalid_s += dt
            return HumanState.invalid(
                t,
                self.skeleton.n_joints * len(self._people),
                f"a body the estimator cannot track (id {self._untracked_body!r}; at most "
                f"{MAX_PEOPLE} people, ids integers in [0, 2^32)) was seen within {timeout} s",
            )
        tau = t + self.sensor_offset_s
        states = []
        for body in self.people:
            person = self._people[body]
            state = self._estimate_person(person, t)
            if not state.valid and self._exit_r and self._left_zone(person, t):
                # left the monitored zone while every camera kept capturing: forgotten
                self._gone.append(person.bank.counters)
                del self._people[body]
                self._left += 1
                continue
            if not state.valid:
                self._invalid_s += dt
                reason = (
                    state.reason if len(self._people) == 1 else f"person {body}: {state.reason}"
                )
                return HumanState.invalid(t, self.skeleton.n_joints * len(self._people), reason)
            states.append(state)
        if not states:
            if self._exit_r and self._cameras_alive(tau):
                return self._nobody(t)
            self._invalid_s += dt
            reason = "tracker: no frame yet" if not self._left else "a camera sends no frames"
            return HumanState.invalid(t, self.skeleton.n_joints, reason)
        return states[0] if len(states) == 1 else stack_people(states)

    def _estimate_person(self, person: _Person, t: float) -> HumanState:
        """One person's state at runtime time ``t`` (steps 2-4 of the module docstring)."""
        tau = t + self.sensor_offset_s
        est = person.bank.estimate(tau)
        if not est.valid:
            return HumanState.invalid(t, self.skeleton.n_joints, est.reason)
        # a tentative joint (re-initialised, not yet confirmed by the gated measurements that
        # follow) is treated as hidden: its track may have started on an outlier, and Skeleton
        # Bones would move the confirmed joints of its subtree to it
        confirmed = est.joint_valid & person.bank.confirmed()
        fresh = confirmed & person.bank.fresh(tau, BONE_SAMPLE_AGE_S)
        reference = person.bone_lengths.update(t, est.positions, fresh)
        if confirmed.any():
            tracked = confirmed
            pos, n_corr = correct_bones(
                est.positions, tracked, reference, self.settings.bones_epsilon_m
            )
        else:
            # nobody confirmed yet (a person just seen, or every track restarted): the
            # tentative joints are all there is of them, as measured (hiding them would let
            # the robot run into a person who appears next to it; Skeleton Bones would drag
            # the others to an outlier among them)
            tracked, pos, n_corr = est.joint_valid, est.positions, 0
        self._tentative += int(np.count_nonzero(est.joint_valid & ~tracked))
        self._bones_corrected += n_corr
        inflation = None
        bound = self.stale_parts
        ages = person.bank.position_ages(tau) if bound is not None or self._exit_r else None
        if bound is not None and ages is not None:
            stale = bound.stale(ages, tracked)
            if stale.any():
                trusted = person.bank.positions_at(bound.trusted_times(tau, ages, stale))
                inflation = bound.inflation(ages, stale, pos, trusted)
                self._stale_inflated += 1
        state = HumanState(
            t,
            True,
            pos,
            est.velocities,
            est.accelerations,
            est.quaternions,
            est.omega,
            est.alpha,
            tracked,
            inflation=inflation,
        )
        bounded = person.hidden_parts.bound(state)
        if bounded is not state:
            self._hidden_bounded += 1
        if self._exit_r and ages is not None:
            c = self._zone_clearance(bounded, float(np.max(ages[tracked])))
            if c >= person.clearance - self._exit_speed * (t - person.clearance_t):
                person.clearance, person.clearance_t = c, t
        return bounded

    def _zone_clearance(self, state: HumanState, age: float) -> float:
        """How far [m] the person of ``state`` is at least beyond ``exit_radius_m`` from the
        base's z axis (``-inf`` without a valid joint), when its tracked data are at most
        ``age`` [s] old: each valid joint grown by its inflation, the largest body capsule
        radius, how far the person may have moved since the data (:math:`v_H a`) and how far
        the filter's constant-acceleration mean carried it (:math:`|\\hat v| a + \\tfrac32
        |\\hat a| a^2`: the speed at the data's time is at most :math:`|\\hat v| + |\\hat a| a`).
        """
        jv = state.joint_valid
        if not jv.any() or not math.isfinite(age):
            return -math.inf
        p = state.positions[jv]
        speed = np.linalg.norm(state.velocities[jv], axis=1)
        accel = np.linalg.norm(state.accelerations[jv], axis=1)
        grow = self._body_r + (self._exit_speed + speed) * age + 1.5 * accel * age * age
        if state.inflation is not None:
            grow = grow + state.inflation[jv]
        return float(np.min(np.hypot(p[:, 0], p[:, 1]) - grow)) - self._exit_r

    def _left_zone(self, person: _Person, t: float) -> bool:
        """``person`` (whose track timed out) is outside the zone at runtime time ``t`` [s]:
        beyond it by :math:`c` at :math:`t_c` (the estimate that showed it farthest out, less
        what a body part at the speed bound covers since), while every camera captures."""
        since = max(0.0, t - person.clearance_t)
        return person.clearance - self._exit_speed * since > 0.0 and self._cameras_alive(
            t + self.sensor_offset_s
        )


def stack_people(states: Sequence[HumanState]) -> HumanState:
    """Several people's states as one (joints stacked in order; the barriers' layout)."""
    cat = np.concatenate
    if all(s.inflation is None for s in states):
        inflation = None
    else:
        inflation = cat(
            [np.zeros(s.positions.shape[0]) if s.inflation is None else s.inflation for s in states]
        )
    return HumanState(
        states[0].stamp,
        all(s.valid for s in states),
        cat([s.positions for s in states]),
        cat([s.velocities for s in states]),
        cat([s.accelerations for s in states]),
        cat([s.quaternions for s in states]),
        cat([s.omega for s in states]),
        cat([s.alpha for s in states]),
        cat([s.joint_valid for s in states]),
        "; ".join(s.reason for s in states if s.reason),
        inflation,
    )
