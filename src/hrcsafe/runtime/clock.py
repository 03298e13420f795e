"""The clocks the safety runtime runs on: real time, or a simulation that advances when waited on.

The runtime (:class:`~hrcsafe.runtime.runtime.SafetyRuntime`) asks its clock for the time and
waits for its next tick; what waiting means is the clock's business:

:class:`WallClock`
    Real time (``time.perf_counter``): waiting sleeps.
:class:`SimulatedClock`
    Simulated time in steps of ``step_s``: waiting advances the simulated world (the simulator
    integrates the robot up to the next tick) and returns at once.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from typing import Protocol

from hrcsafe.errors import ConfigError

#: A :class:`WallClock` sleeps until this long [s] before a deadline, then spins.
SPIN_S = 2e-4


class Clock(Protocol):
    """What the runtime needs of a clock.

    ``real_time`` says whether compute time passes on this clock: on a wall clock a safety
    cycle that computes longer than its period overruns its deadline; on a simulated clock
    computing takes no time (only a late tick, ``now()`` beyond the tick's time, is one).
    """

    real_time: bool

    def now(self) -> float:
        """The current time [s]."""
        ...

    def wait_until(self, t: float) -> None:
        """Return at time ``t`` [s] (at once when it has passed)."""
        ...


class WallClock:
    """Real time since the clock was made (or :meth:`restart`)."""

    real_time = True

    def __init__(self) -> None:
        self._t0 = time.perf_counter()

    def restart(self, at: float = 0.0) -> None:
        """Make now time ``at`` [s] (a run whose time 0 has just passed starts late and
        catches up)."""
        self._t0 = time.perf_counter() - float(at)

    def now(self) -> float:
        return time.perf_counter() - self._t0

    def wait_until(self, t: float) -> None:
        remaining = t - self.now()
        if remaining > SPIN_S:
            time.sleep(remaining - SPIN_S)
        while self.now() < t:
            pass


class SimulatedClock:
    """Simulated time ``k * step_s``; :meth:`wait_until` calls ``advance(k_from, k_to)``.

    Parameters
    ----------
    step_s : float
        The step [s] (the simulator's integration step).
    advance : callable, optional
        ``advance(k_from, k_to)``: move the simulated world from step ``k_from`` to ``k_to``.
    """

    real_time = False

    def __init__(self, step_s: float, advance: Callable[[int, int], None] | None = None) -> None:
        if not step_s > 0:
            raise ConfigError("clock.step_s", step_s, "a step > 0 s")
        self.step_s = float(step_s)
        self.advance = advance
        self.k = 0

    def now(self) -> float:
        return self.k * self.step_s

    def wait_until(self, t: float) -> None:
        k = round(t / self.step_s)
        if k > self.k:
            if self.advance is not None:
                self.advance(self.k, k)
            self.k = k
