"""Injected faults: what goes wrong in a real cell, reproduced in the closed loop.

A scenario's ``[faults]`` table (:class:`FaultSpec`) names one fault of the matrix
(:data:`FAULTS`) and when it happens, in loop time: from ``start_s`` for ``duration_s``.  The
simulator (:func:`hrcsafe.sim.loop.simulate`) puts it between the simulated parts and the
safety runtime, which sees it the way it would see the real thing:

=================  ==================================================================
``camera_lost``    one camera (``camera``; "" = the main one) delivers no frame
``cameras_lost``   no camera delivers a frame
``camera_stuck``   one camera repeats its last frame before the fault (new stamps)
``outlier_burst``  one camera's joints jump 0.3-1.0 m with probability 0.3 per joint
``clock_fast``     one camera's stamps run ``clock_offset_s`` ahead (from ``start_s``)
``clock_slow``     one camera's stamps run ``clock_offset_s`` behind (from ``start_s``)
``future_frame``   one frame of one camera is stamped 1000 s in the future
``latency_spike``  one camera's frames arrive ``latency_s`` late
``nan_frames``     one camera's frames carry NaN for every joint it sees
``overruns``       every safety cycle overruns its deadline: the loop's clock runs two
                   optimizer periods late, so ticks start late and are skipped
``solver_error``   the QP solver raises inside every safety cycle
``loop_dies``      the safety runtime stops at ``start_s`` (the world goes on; only the
                   robot's watchdog can stop the arm)
=================  ==================================================================

Camera faults act on the frames of the perception's sources (:class:`FaultySource`),
``overruns`` on the loop's clock (:class:`LateClock`), ``solver_error`` on the safety cycle
(:class:`FaultyCycle`); ``loop_dies`` is the simulator's.
"""

from __future__ import annotations

import heapq
import math
from dataclasses import dataclass, replace
from typing import Any, Literal, get_args

import numpy as np
from numpy.typing import NDArray

from hrcsafe.config import Settings, choice, number, text
from hrcsafe.control.nominal import NominalCommand, NominalPolicy
from hrcsafe.control.qp import QPProblem
from hrcsafe.control.solver import QPSolution
from hrcsafe.errors import SolverError
from hrcsafe.human.state import HumanState
from hrcsafe.runtime.clock import SimulatedClock
from hrcsafe.runtime.filter import Command, SafetyFilter
from hrcsafe.tracking.frames import SkeletonFrame
from hrcsafe.tracking.sources import SkeletonSource

FloatArray = NDArray[np.float64]

FaultKind = Literal[
    "none",
    "camera_lost",
    "cameras_lost",
    "camera_stuck",
    "outlier_burst",
    "clock_fast",
    "clock_slow",
    "future_frame",
    "latency_spike",
    "nan_frames",
    "overruns",
    "solver_error",
    "loop_dies",
]
#: The fault matrix (module docstring), in the order of the campaign's report.
FAULTS: tuple[str, ...] = get_args(FaultKind)[1:]
CAMERA_FAULTS = FAULTS[:9]


#: How far [s] a ``future_frame`` is stamped ahead.
FUTURE_STAMP_S = 1000.0
#: How long [s] after a fault ends a standstill still counts as its effect (the tracker's
#: timeout, 0.2 s by default, plus braking).
FAULT_EFFECT_S = 0.5
#: Outlier bursts: probability per joint and frame, jump length range [m].
BURST_PROBABILITY = 0.3
BURST_JUMP_M = (0.3, 1.0)


@dataclass(frozen=True)
class FaultSpec(Settings):
    """One injected fault (``[faults]``; module docstring).

    Attributes
    ----------
    kind : str
        ``"none"`` or one of :data:`FAULTS`.
    start_s, duration_s : float
        When the fault starts [s, loop time] and how long it lasts [s] (``future_frame``:
        the first frame captured in that window; ``loop_dies``: for ever).
    camera : str
        The camera of a one-camera fault ("": the main camera, the first one).
    clock_offset_s : float
        How far a ``clock_fast`` / ``clock_slow`` camera's clock is off [s].
    latency_s : float
        Extra delay [s] of a ``latency_spike``.
    """

    section = "faults"

    kind: FaultKind = choice("none", options=("none", *FAULTS))
    start_s: float = number(1.0, lo=0.0, hi=600.0, unit="s")
    duration_s: float = number(1.0, lo=0.0, hi=600.0, lo_open=True, unit="s")
    camera: str = text("", empty=True)
    clock_offset_s: float = number(0.5, lo=0.0, hi=10.0, lo_open=True, unit="s")
    latency_s: float = number(0.3, lo=0.0, hi=10.0, lo_open=True, unit="s")

    @property
    def end_s(self) -> float:
        """When the fault ends [s, loop time]."""
        if self.kind == "loop_dies":
            return math.inf
        return self.start_s + self.duration_s

    def active(self, t: float) -> bool:
        """Whether the fault acts at loop time ``t`` [s]."""
        return self.start_s <= t < self.end_s


class FaultySource:
    """A skeleton source with a camera fault (module docstring).

    Parameters
    ----------
    inner : SkeletonSource
        The camera.
    spec : FaultSpec
        The fault (a camera fault).
    sensor_offset_s : float
        Sensor time minus loop time [s] (the fault's window is in loop time).
    seed : int
        Seed of the outlier bursts.
    """

    def __init__(
        self, inner: SkeletonSource, spec: FaultSpec, sensor_offset_s: float, seed: int
    ) -> None:
        self.inner = inner
        self.spec = spec
        self.offset = float(sensor_offset_s)
        self._rng = np.random.default_rng(seed)
        self._last_good: SkeletonFrame | None = None
        self._future_sent = False
        self._held: list[tuple[float, int, SkeletonFrame]] = []
        self._n = 0

    def poll(self, t: float) -> list[SkeletonFrame]:
        out: list[SkeletonFrame] = []
        for f in self.inner.poll(t):
            g = self._apply(f)
            if g is None:
                continue
            if g.arrival > t:  # a latency spike: delivered later
                heapq.heappush(self._held, (g.arrival, self._n, g))
                self._n += 1
            else:
                out.append(g)
        while self._held and self._held[0][0] <= t:
            out.append(heapq.heappop(self._held)[2])
        return out

    def _apply(self, f: SkeletonFrame) -> SkeletonFrame | None:
        s = self.spec
        c = f.stamp - self.offset  # capture time in loop time
        kind = s.kind
        if not s.active(c):
            self._last_good = f
            return f
        if kind in ("camera_lost", "cameras_lost"):
            return None
        if kind == "camera_stuck":
            last = self._last_good
            if last is None:
                return None
            return replace(
                f,
                positions=last.positions.copy(),
                quaternions=last.quaternions.copy(),
                valid=last.valid.copy(),
            )
        if kind == "outlier_burst":
            n = f.positions.shape[0]
            jump = f.valid & (self._rng.random(n) < BURST_PROBABILITY)
            d = self._rng.standard_normal((n, 3))
            d *= (self._rng.uniform(*BURST_JUMP_M, n) / np.linalg.norm(d, axis=1))[:, None]
            return replace(f, positions=f.positions + np.where(jump[:, None], d, 0.0))
        if kind in ("clock_fast", "clock_slow"):
            sign = 1.0 if kind == "clock_fast" else -1.0
            return replace(f, stamp=f.stamp + sign * s.clock_offset_s)
        if kind == "future_frame":
            if self._future_sent:
                return f
            self._future_sent = True
            return replace(f, stamp=f.stamp + FUTURE_STAMP_S)
        if kind == "latency_spike":
            return replace(f, arrival=f.arrival + s.latency_s)
        if kind == "nan_frames":
            return replace(f, positions=np.where(f.valid[:, None], np.nan, f.positions))
        return f


class _RaisingSolver:
    """A QP solver that fails (the ``solver_error`` fault)."""

    name = "faulty"

    def solve(self, problem: QPProblem) -> QPSolution:
        raise SolverError("injected fault: the QP solver failed")


class FaultyCycle:
    """The safety cycle with the ``solver_error`` fault: the real filter runs every cycle, and
    within the fault's window its QP solver raises (the runtime's
    :class:`~hrcsafe.runtime.runtime.SafetyCycle`)."""

    def __init__(self, inner: SafetyFilter, spec: FaultSpec) -> None:
        self.inner = inner
        self.spec = spec
        self.settings = inner.settings
        self._raising = _RaisingSolver()

    def step(
        self,
        t: float,
        q: FloatArray,
        qd: FloatArray,
        human: HumanState,
        nominal: NominalCommand | NominalPolicy,
        *,
        speed_scale: float = 1.0,
    ) -> Command:
        f = self.inner
        if not self.spec.active(t):
            return f.step(t, q, qd, human, nominal, speed_scale=speed_scale)
        solver, f.solver = f.solver, self._raising
        try:
            return f.step(t, q, qd, human, nominal, speed_scale=speed_scale)
        finally:
            f.solver = solver


class LateClock:
    """A simulated clock that runs ``lateness_s`` late within the ``overruns`` fault's window:
    the runtime sees each of its ticks start late (an overrun of the safety cycle), skips ticks
    to catch up, and its deadline monitor stops the robot."""

    real_time = False

    def __init__(self, inner: SimulatedClock, spec: FaultSpec, lateness_s: float) -> None:
        self.inner = inner
        self.spec = spec
        self.lateness_s = float(lateness_s)

    def now(self) -> float:
        t = self.inner.now()
        return t + self.lateness_s if self.spec.active(t) else t

    def wait_until(self, t: float) -> None:
        self.inner.wait_until(t)


def fault_summary(
    spec: FaultSpec,
    t: FloatArray,
    qd: FloatArray,
    stopped_speed: float,
    *,
    watchdog_s: float,
    stop_deceleration: float,
) -> dict[str, Any]:
    """The run's ``fault`` object: ``kind``, ``start_s``, ``time_to_stop_s`` (the time [s]
    from the fault's start to the first instant ``t`` at which every joint of ``qd`` is below
    ``stopped_speed`` [rad/s], while the fault acts or within :data:`FAULT_EFFECT_S` after it;
    0 when the arm was at rest already, ``None`` when the arm rode the fault through) and, for
    ``loop_dies``, ``stop_bound_s``: the watchdog time plus the arm's stopping time
    from its fastest joint speed when the watchdog has fired,
    :math:`T_w + |\\dot q(t_0 + T_w)|_\\infty / a_{stop}` (plus two steps)."""
    speed = np.max(np.abs(qd), axis=1)
    during = (t >= spec.start_s) & (t <= spec.end_s + FAULT_EFFECT_S)
    after = np.flatnonzero(during & (speed < stopped_speed))
    out: dict[str, Any] = {
        "kind": spec.kind,
        "start_s": spec.start_s,
        "time_to_stop_s": float(max(0.0, t[after[0]] - spec.start_s)) if after.size else None,
    }
    if spec.kind == "loop_dies":
        # the watchdog fires within watchdog_s of the fault; from then every joint brakes at
        # stop_deceleration, so (linear braking) the arm is at rest by watchdog_s plus the
        # stopping time from its fastest joint speed at start_s + watchdog_s
        k = min(int(np.searchsorted(t, spec.start_s + watchdog_s)), len(t) - 1)
        step = float(t[1] - t[0]) if len(t) > 1 else 0.0
        out["stop_bound_s"] = watchdog_s + float(speed[k]) / stop_deceleration + 2.0 * step
    return out
