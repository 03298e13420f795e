"""What the tracker bank (:mod:`hrcsafe.tracking.bank`) reports: the outcome of each frame
(:class:`FrameResult`, :class:`FrameStatus`, :class:`GateCounts`) and its cumulative counters
(:class:`TrackerCounters`)."""

from __future__ import annotations

import enum
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, fields
from types import MappingProxyType
from typing import NamedTuple

#: Reasons for which :meth:`~hrcsafe.tracking.bank.TrackerBank.process_or_drop` drops a frame
#: (keys of the counters).
DROP_REASONS = (
    "stamp",
    "shape",
    "non_finite",
    "range",
    "quaternion",
    "backwards",
    "future",
    "unknown_camera",
)


class FrameStatus(enum.Enum):
    """What :meth:`~hrcsafe.tracking.bank.TrackerBank.process` did with a frame."""

    #: Applied in capture order.
    APPLIED = "applied"
    #: Late (older than frames already applied): inserted, newer frames re-applied.
    REORDERED = "reordered"
    #: Too old to be inserted (``max_delay_s`` or history exceeded): ignored.
    DROPPED_LATE = "dropped_late"
    #: Malformed, ignored by :meth:`~hrcsafe.tracking.bank.TrackerBank.process_or_drop`.
    DROPPED_INVALID = "dropped_invalid"


class GateCounts(NamedTuple):
    """Number of joints of one frame that failed each gate (a joint may fail several)."""

    linear_velocity: int = 0
    linear_acceleration: int = 0
    position_mahalanobis: int = 0
    angular_velocity: int = 0
    angular_acceleration: int = 0
    orientation_mahalanobis: int = 0


class FrameResult(NamedTuple):
    """The outcome of one frame.

    Attributes
    ----------
    status : FrameStatus
        Applied, re-ordered or dropped.
    camera_id : str
        The frame's camera.
    stamp : float
        Its capture stamp [s].
    accepted : int
        Joints whose position and orientation were both used (update or (re-)initialisation).
    rejected : int
        Joints with a position or an orientation measurement rejected by a gate.
    accepted_positions, accepted_orientations : int
        Position / orientation measurements used (updates plus (re-)initialisations).
    rejected_positions, rejected_orientations : int
        Position / orientation measurements rejected by a gate.
    initialised : int
        Joints (re-)initialised from this frame (position or orientation).
    occluded : int
        Joints not valid in the frame.
    replayed : int
        Newer frames re-applied after inserting this (late) frame.
    gates : GateCounts
        Rejections by gate.
    drop_reason : str
        One of :data:`DROP_REASONS`, ``"late"``, or ``""`` when the frame was used.
    """

    status: FrameStatus
    camera_id: str
    stamp: float
    accepted: int = 0
    rejected: int = 0
    accepted_positions: int = 0
    accepted_orientations: int = 0
    rejected_positions: int = 0
    rejected_orientations: int = 0
    initialised: int = 0
    occluded: int = 0
    replayed: int = 0
    gates: GateCounts = GateCounts()
    drop_reason: str = ""


@dataclass(frozen=True)
class TrackerCounters:
    """Cumulative counters of a :class:`~hrcsafe.tracking.bank.TrackerBank` (tallied when a
    frame first arrives).

    Attributes
    ----------
    frames_received : int
        Frames passed to :meth:`~hrcsafe.tracking.bank.TrackerBank.process` /
        :meth:`~hrcsafe.tracking.bank.TrackerBank.process_or_drop`.
    frames_applied : int
        Frames used (in order or re-ordered).
    frames_reordered : int
        Late frames inserted into the history (out-of-order arrivals).
    frames_replayed : int
        Re-applications of newer frames caused by those insertions.
    frames_dropped_late : int
        Frames too old to be inserted.
    frames_dropped_invalid : int
        Malformed frames dropped by :meth:`~hrcsafe.tracking.bank.TrackerBank.process_or_drop`.
    drop_reasons : Mapping[str, int]
        Malformed frames by reason (:data:`DROP_REASONS`).
    positions_rejected, orientations_rejected : int
        Measurements rejected by a gate.
    gates : GateCounts
        Rejections by gate.
    initialisations : int
        Joint (re-)initialisations (position or orientation).
    """

    frames_received: int
    frames_applied: int
    frames_reordered: int
    frames_replayed: int
    frames_dropped_late: int
    frames_dropped_invalid: int
    drop_reasons: Mapping[str, int]
    positions_rejected: int
    orientations_rejected: int
    gates: GateCounts
    initialisations: int


def summed_counters(counters: Sequence[TrackerCounters]) -> TrackerCounters:
    """The counters of several banks (one per tracked person) added up."""
    if len(counters) == 1:
        return counters[0]
    reasons: dict[str, int] = {}
    for c in counters:
        for k, v in c.drop_reasons.items():
            reasons[k] = reasons.get(k, 0) + v
    gates = GateCounts(*(sum(col) for col in zip(*(c.gates for c in counters), strict=True)))
    ints = {
        f.name: sum(getattr(c, f.name) for c in counters)
        for f in fields(TrackerCounters)
        if f.name not in ("drop_reasons", "gates")
    }
    return TrackerCounters(drop_reasons=MappingProxyType(reasons), gates=gates, **ints)
