"""Where skeleton frames come from: the :class:`SkeletonSource` protocol and a replay source.

A source is polled by the human-state estimator (:mod:`hrcsafe.runtime.estimator`) at each of
its ticks; it returns the frames that have *arrived* by then (each camera's frames in its own
order; the estimator sorts all sources' frames by arrival).  The simulated cameras
(:class:`hrcsafe.sim.cameras.SimulatedCamera`), a replay of recorded frames
(:class:`FrameReplay`) and a live camera stream all are sources.
"""

from __future__ import annotations

import math
from collections.abc import Iterable
from typing import Protocol

from hrcsafe.tracking.frames import SkeletonFrame


class SkeletonSource(Protocol):
    """A stream of skeleton frames (one or more cameras)."""

    def poll(self, t: float) -> list[SkeletonFrame]:
        """The frames that arrived up to time ``t`` [s] and were not returned before."""
        ...


class FrameReplay:
    """Recorded frames delivered again at their arrival times.

    Parameters
    ----------
    frames : iterable of SkeletonFrame
        The frames; a frame without an arrival time (``nan``) arrives at its capture stamp.
    time_offset_s : float
        Added to every arrival time (to replay a recording at another time).
    """

    def __init__(self, frames: Iterable[SkeletonFrame], time_offset_s: float = 0.0) -> None:
        def arrival(f: SkeletonFrame) -> float:
            return (f.stamp if math.isnan(f.arrival) else f.arrival) + time_offset_s

        self._frames = sorted(((arrival(f), k, f) for k, f in enumerate(frames)))
        self._next = 0

    def __len__(self) -> int:
        return len(self._frames)

    @property
    def remaining(self) -> int:
        """Frames not delivered yet."""
        return len(self._frames) - self._next

    def poll(self, t: float) -> list[SkeletonFrame]:
        out: list[SkeletonFrame] = []
        frames = self._frames
        while self._next < len(frames) and frames[self._next][0] <= t:
            out.append(frames[self._next][2])
            self._next += 1
        return out
