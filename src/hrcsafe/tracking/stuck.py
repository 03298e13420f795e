"""Stuck-camera detection (the paper's Fig. 15: a camera that keeps repeating its last frame).

The bank of Kalman filters cannot tell a repeated, stale frame from a live one: it would fuse
the frozen value as a fresh measurement and pull the estimate toward it.  A real skeleton
tracker's noisy output never repeats bit for bit, a frozen driver does; so a frame equal to the
previous frame of its camera is dropped before the filters.
"""

from __future__ import annotations

import numpy as np

from hrcsafe.tracking.frames import SkeletonFrame

__all__ = ["FrozenFrameFilter"]


class FrozenFrameFilter:
    """Recognises a stuck camera: a frame that repeats the previous one of its camera exactly.

    A real tracker's noisy output never repeats bit for bit; a frozen driver does (the
    secondary camera of Fig. 15).  :meth:`is_frozen` compares the valid mask, the valid joints'
    positions and quaternions with the previous frame of the same camera.  A frame without a
    valid joint (a camera that sees nobody) is never a repeat: there is nothing to compare,
    and a stuck camera that saw nobody cannot be told from a live one by its frames.
    """

    def __init__(self) -> None:
        self._last: dict[str, SkeletonFrame] = {}
        self.dropped: dict[str, int] = {}

    def is_frozen(self, frame: SkeletonFrame) -> bool:
        """True when ``frame`` repeats its camera's previous frame (which it then replaces)."""
        try:
            prev = self._last.get(frame.camera_id)
            self._last[frame.camera_id] = frame
            if prev is None or not np.array_equal(prev.valid, frame.valid):
                return False
            v = frame.valid
            if not v.any():
                return False  # a frame that sees nobody has nothing to repeat
            same = np.array_equal(prev.positions[v], frame.positions[v]) and np.array_equal(
                prev.quaternions[v], frame.quaternions[v]
            )
        except (TypeError, ValueError, IndexError, AttributeError):
            return False  # a malformed frame: the bank refuses and counts it
        if same:
            self.dropped[frame.camera_id] = self.dropped.get(frame.camera_id, 0) + 1
        return same
