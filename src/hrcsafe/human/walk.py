r"""A person who walks: a pelvis path on the floor (waypoints, speeds, waits) that carries any
motion along (:class:`WalkPath`, :class:`Walking`).

The path moves the person's reference point (where a scripted person stands, where a
recording's origin sits) through floor waypoints :math:`w_0 \dots w_{K-1}` (x, y) [m].  The
person starts at :math:`w_0`, waits there ``waits[0]``, walks to :math:`w_1` with a
minimum-jerk profile of peak speed ``speeds[0]``, waits ``waits[1]``, and so on; after the last
waypoint they stay.  Segment :math:`k` of length :math:`L_k` lasts
:math:`T_k = \tfrac{15}{8} L_k / v_k` (the minimum-jerk profile's peak speed is
:math:`\tfrac{15}{8}` times its mean):

.. math::

    p(t) = w_k + (w_{k+1} - w_k)\, s\!\left(\frac{t - t_k}{T_k}\right), \qquad
    s(\tau) = 10\tau^3 - 15\tau^4 + 6\tau^5 .

The body translates without turning (it keeps its heading): every joint moves by the same
displacement :math:`p(t) - p_{ref}`, its velocity gains :math:`\dot p(t)` and its acceleration
:math:`\ddot p(t)`; bone orientations and angular rates are unchanged.  So a walking person's
state is exact, not re-sampled, and a motion that holds still (a standing person between
reaches) walks with exact velocities.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from hrcsafe.errors import ConfigError
from hrcsafe.human.motion import HumanMotion
from hrcsafe.human.scripted import _min_jerk, min_jerk
from hrcsafe.human.state import HumanState

FloatArray = NDArray[np.float64]
BoolArray = NDArray[np.bool_]

__all__ = ["MAX_WALK_SPEED", "WalkPath", "Walking"]

#: Largest peak walking speed [m/s] a path may ask for (a fast walk is about 2 m/s; ISO 13855
#: takes 1.6 m/s for a walking approach and 2.0 m/s for a body part's).
MAX_WALK_SPEED = 3.0
#: The minimum-jerk profile's peak speed over its mean speed.
_PEAK_OVER_MEAN = 15.0 / 8.0


@dataclass(frozen=True, eq=False)
class WalkPath:
    """Floor waypoints, the peak speed into each and the wait at each (module docstring).

    Parameters
    ----------
    waypoints : ArrayLike, shape (K, 2)
        Positions (x, y) [m] of the reference point, world frame; K >= 1.
    speeds : ArrayLike, shape (K - 1,)
        Peak speed [m/s] of the walk into waypoint ``k + 1`` (0 < v <= :data:`MAX_WALK_SPEED`).
    waits : ArrayLike, shape (K,)
        How long the person stays at each waypoint before walking on [s] (>= 0); the first is
        the time before the walk starts.

    Raises
    ------
    ConfigError
        For non-finite values, a wrong count, a speed out of range or a negative wait.
    """

    waypoints: FloatArray
    speeds: FloatArray
    waits: FloatArray
    _starts: FloatArray = field(init=False, repr=False)
    _durations: FloatArray = field(init=False, repr=False)

    def __post_init__(self) -> None:
        w = np.asarray(self.waypoints, dtype=float)
        if w.ndim != 2 or w.shape[1] != 2 or w.shape[0] < 1 or not np.isfinite(w).all():
            raise ConfigError("walk.waypoints", self.waypoints, "K >= 1 finite (x, y) points [m]")
        k = w.shape[0]
        v = np.asarray(self.speeds, dtype=float).reshape(-1)
        if v.shape != (k - 1,) or not (np.isfinite(v).all() and (v > 0).all()):
            raise ConfigError("walk.speeds", self.speeds, f"{k - 1} finite speeds > 0 [m/s]")
        if (v > MAX_WALK_SPEED).any():
            raise ConfigError("walk.speeds", self.speeds, f"speeds <= {MAX_WALK_SPEED} m/s")
        s = np.asarray(self.waits, dtype=float).reshape(-1)
        if s.shape != (k,) or not (np.isfinite(s).all() and (s >= 0).all()):
            raise ConfigError("walk.waits", self.waits, f"{k} finite waits >= 0 [s]")
        lengths = np.linalg.norm(np.diff(w, axis=0), axis=1)
        durations = _PEAK_OVER_MEAN * lengths / v
        starts = np.cumsum(s[:-1]) + np.concatenate(([0.0], np.cumsum(durations)[:-1]))
        for name, value in (("waypoints", w), ("speeds", v), ("waits", s)):
            value.flags.writeable = False
            object.__setattr__(self, name, value)
        object.__setattr__(self, "_starts", starts)
        object.__setattr__(self, "_durations", durations)

    @classmethod
    def standing(cls, xy: ArrayLike) -> WalkPath:
        """A path that stays at ``xy`` (no walk)."""
        return cls(np.asarray(xy, dtype=float).reshape(1, 2), np.empty(0), np.zeros(1))

    @property
    def duration(self) -> float:
        """When the person arrives at the last waypoint [s] (0 for a single waypoint)."""
        if not self._durations.size:
            return 0.0
        return float(self._starts[-1] + self._durations[-1])

    def at(self, t: float) -> tuple[FloatArray, FloatArray, FloatArray]:
        """Position [m], velocity [m/s] and acceleration [m/s^2] (3,) of the reference point
        on the floor (z = 0) at ``t`` [s]."""
        w = self.waypoints
        p, v, a = np.zeros(3), np.zeros(3), np.zeros(3)
        k = int(np.searchsorted(self._starts, t, side="right")) - 1
        if k < 0:
            p[:2] = w[0]
            return p, v, a
        dur = float(self._durations[k])
        if dur <= 0.0 or t >= self._starts[k] + dur:
            p[:2] = w[k + 1]
            return p, v, a
        s, ds, dds = _min_jerk((t - float(self._starts[k])) / dur)
        delta = w[k + 1] - w[k]
        p[:2] = w[k] + s * delta
        v[:2] = ds / dur * delta
        a[:2] = dds / dur**2 * delta
        return p, v, a

    def positions(self, times: ArrayLike) -> FloatArray:
        """Positions ``(N, 3)`` [m] at ``times`` (N,) [s], vectorised."""
        t = np.asarray(times, dtype=float).reshape(-1)
        w = self.waypoints
        out = np.zeros((t.size, 3))
        out[:, :2] = w[0]
        for k in range(self._durations.size):
            dur = max(float(self._durations[k]), 1e-12)
            s = min_jerk((t - float(self._starts[k])) / dur)[0]
            on = t >= self._starts[k]
            out[on, :2] = w[k] + s[on, None] * (w[k + 1] - w[k])
        return out


class Walking:
    """``motion`` carried along a :class:`WalkPath` (module docstring).

    Parameters
    ----------
    motion : HumanMotion
        The person's own motion, world frame, placed with its reference point at
        ``reference``.
    path : WalkPath
        Where the reference point goes.
    reference : ArrayLike, shape (2,) or (3,)
        The reference point's (x, y) [m] in ``motion`` (z is ignored: people walk on the
        floor).
    """

    def __init__(self, motion: HumanMotion, path: WalkPath, reference: ArrayLike) -> None:
        ref = np.asarray(reference, dtype=float).reshape(-1)
        if ref.size not in (2, 3) or not np.isfinite(ref).all():
            raise ConfigError("walk.reference", reference, "a finite (x, y) point [m]")
        self.motion = motion
        self.path = path
        self._reference = np.array([ref[0], ref[1], 0.0])
        self.duration = max(float(motion.duration), path.duration)

    def state(self, t: float) -> HumanState:
        """The motion's state at ``t`` [s], translated by the walk (module docstring)."""
        s = self.motion.state(t)
        p, v, a = self.path.at(t)
        if not (v.any() or a.any() or (p != self._reference).any()):
            return s
        return HumanState(
            s.stamp,
            s.valid,
            s.positions + (p - self._reference),
            s.velocities + v,
            s.accelerations + a,
            s.quaternions,
            s.omega,
            s.alpha,
            s.joint_valid,
            s.reason,
            s.inflation,
        )

    def joint_positions(self, t: float) -> tuple[FloatArray, BoolArray]:
        """Joint positions ``(J, 3)`` [m] and validity at ``t`` [s]."""
        pos, valid = self._own_positions(t)
        return pos + (self.path.at(t)[0] - self._reference), valid

    def _own_positions(self, t: float) -> tuple[FloatArray, BoolArray]:
        """The motion's own joint positions and validity at ``t`` [s] (without the walk)."""
        fast = getattr(self.motion, "joint_positions", None)
        if fast is not None:
            pos, valid = fast(t)
            return np.asarray(pos, dtype=float), np.asarray(valid, dtype=bool)
        s = self.motion.state(t)
        return s.positions, s.joint_valid

    def joint_positions_many(self, times: ArrayLike) -> tuple[FloatArray, BoolArray]:
        """Joint positions ``(N, J, 3)`` [m] and validity at ``times`` (N,) [s]."""
        ts = np.asarray(times, dtype=float).reshape(-1)
        fast = getattr(self.motion, "joint_positions_many", None)
        if fast is not None:
            pos, valid = fast(ts)
        else:
            pairs = [self._own_positions(float(t)) for t in ts]
            pos = np.stack([p for p, _ in pairs])
            valid = np.stack([v for _, v in pairs])
        return pos + (self.path.positions(ts) - self._reference)[:, None, :], valid


def walk_path_from_table(rows: Sequence[Any]) -> WalkPath:
    """A :class:`WalkPath` from ``[[human.walk]]`` rows (objects with ``xy``, ``speed``,
    ``wait_s``; the first row's speed is not used)."""
    if not rows:
        raise ConfigError("human.walk", rows, "at least one waypoint")
    missing = [k for k, r in enumerate(rows[1:], 1) if r.speed is None]
    if missing:
        raise ConfigError(
            f"human.walk[{missing[0]}].speed",
            None,
            "a peak speed [m/s] for every waypoint after the first",
        )
    return WalkPath(
        np.array([r.xy for r in rows], dtype=float),
        np.array([float(r.speed) for r in rows[1:]]),
        np.array([float(r.wait_s) for r in rows]),
    )
