"""The safety runtime: the multi-rate loop of Fig. 7, on any clock, for any robot.

One :class:`SafetyRuntime` is the safety system of a cell.  On the steps of its
:class:`Schedule` it runs, in this order at a step where several are due:

1. **perception** (every ``perception_every`` steps): the human state at ``t`` from the
   perception (:class:`~hrcsafe.runtime.estimator.HumanStateEstimator` fed by skeleton sources,
   or the simulator's ground truth) for the robot's current joint positions;
2. **the safety filter** (every ``filter_every`` steps): the robot's joint state, the speed
   scale of an optional speed-scaling safety function (SSM), one
   :meth:`~hrcsafe.runtime.filter.SafetyFilter.step`; its command is latched;
3. **the bridge** (every ``bridge_every`` steps): the latched command goes to the robot
   (:class:`~hrcsafe.robot.interface.Robot`), which holds it until the next one.

Between steps the runtime waits on its clock (:mod:`hrcsafe.runtime.clock`): a wall clock
sleeps, the simulator's clock integrates the simulated arm.  Every safety decision (brake,
fallback, hidden body part, timeout) is taken in the filter and the estimator, so a simulated
and a real cell behave the same.

**Nothing stops the runtime but its end.**  An exception in the perception makes the human
state invalid (the filter brakes); one in the speed scaling makes the scale 0; the filter
never raises (it brakes); a filter cycle in mode ``stop`` (an unusable joint state) and any
exception from the robot call :meth:`~hrcsafe.robot.interface.Robot.stop`.  A **deadline
monitor** counts the filter cycles over their deadline (the lateness of the cycle's start or,
on a real-time clock, its compute time longer than the optimizer period); ``max_overruns``
consecutive ones stop the robot until a cycle is on time again.  Every such event is logged and
counted (:class:`RuntimeStats`).  If the runtime itself stalls or dies, the robot's watchdog
stops the arm (``LoopSettings.watchdog_s``).
"""

from __future__ import annotations

import logging
import math
from collections.abc import Callable
from typing import NamedTuple, Protocol

import numpy as np
from numpy.typing import NDArray

from hrcsafe.control.baselines import SpeedScaling
from hrcsafe.control.nominal import NominalCommand, NominalPolicy
from hrcsafe.human.state import HumanState
from hrcsafe.robot.interface import JointState, Robot
from hrcsafe.runtime.clock import Clock
from hrcsafe.runtime.filter import Command
from hrcsafe.settings import ControllerSettings, LoopSettings, check_rates

FloatArray = NDArray[np.float64]

log = logging.getLogger("hrcsafe.runtime")

#: An exception that repeats is logged with its traceback once, then every this many times.
ERROR_LOG_EVERY = 1000

#: ``on_cycle(t, command, human)``: called after every safety-filter cycle.
CycleObserver = Callable[[float, Command, HumanState], None]


class HumanPerception(Protocol):
    """Where the runtime gets the human state from."""

    def update(self, t: float, q: FloatArray) -> HumanState:
        """The human state at time ``t`` [s] for the robot at joint positions ``q`` [rad]."""
        ...


class SafetyCycle(Protocol):
    """What the runtime needs of its safety cycle (a :class:`~hrcsafe.runtime.filter.SafetyFilter`,
    or a wrapper of one)."""

    settings: ControllerSettings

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
        """One safety cycle (:meth:`SafetyFilter.step`); never raises."""
        ...


class Schedule(NamedTuple):
    """The runtime's steps and the period of each task, in steps.

    Attributes
    ----------
    step_s : float
        One step [s].
    perception_every, filter_every, bridge_every : int
        Periods of the perception, the safety filter and the bridge [steps].
    max_overruns : int
        Consecutive filter cycles over their deadline that stop the robot.
    """

    step_s: float
    perception_every: int
    filter_every: int
    bridge_every: int
    max_overruns: int = 3

    @staticmethod
    def of(loop: LoopSettings, controller: ControllerSettings) -> Schedule:
        """The schedule of loop and controller settings (checked by
        :func:`~hrcsafe.settings.check_rates`; ``tracker_period = 0``: every filter cycle)."""
        check_rates(loop, controller)
        dt = loop.sim_dt
        every_filter = round(controller.period / dt)
        every_track = round(loop.tracker_period / dt) if loop.tracker_period > 0 else every_filter
        return Schedule(
            dt, every_track, every_filter, round(loop.bridge_period / dt), loop.max_overruns
        )

    def next_step(self, k: int) -> int:
        """The first step after ``k`` at which a task is due."""
        return min(
            (k // self.perception_every + 1) * self.perception_every,
            (k // self.filter_every + 1) * self.filter_every,
            (k // self.bridge_every + 1) * self.bridge_every,
        )


class RuntimeStats(NamedTuple):
    """What a :meth:`SafetyRuntime.run` did.

    Attributes
    ----------
    steps : int
        Steps of the schedule covered.
    perception_updates, filter_cycles, bridge_ticks : int
        Task runs.
    modes : dict
        Filter cycles per mode (``qp``, ``fallback``, ``brake``, ``stop``).
    late_ticks : int
        Ticks that started more than one step after they were due (wall clock).
    skipped_steps : int
        Steps skipped to catch up with a wall clock after a late tick.
    overruns : int
        Filter cycles over their deadline.
    overrun_stops : int
        Times ``max_overruns`` consecutive overruns stopped the robot.
    robot_stops : int
        Calls of the robot's ``stop()`` (``stop`` cycles, overruns, robot errors).
    errors : dict
        Exceptions caught per task (``perception``, ``speed_scaling``, ``robot``; the filter's
        own are in ``SafetyFilter.errors``).
    """

    steps: int
    perception_updates: int
    filter_cycles: int
    bridge_ticks: int
    modes: dict[str, int]
    late_ticks: int
    skipped_steps: int
    overruns: int
    overrun_stops: int
    robot_stops: int
    errors: dict[str, int]


class SafetyRuntime:
    """The safety system of one cell (module docstring).

    Parameters
    ----------
    robot : Robot
        The arm (simulated or real).
    perception : HumanPerception
        Where the human state comes from.
    safety_filter : SafetyCycle
        The safety cycle (a :class:`~hrcsafe.runtime.filter.SafetyFilter`).
    nominal : NominalPolicy or NominalCommand
        The nominal motion: a policy (the built-in path tracker) or a fixed external command;
        :meth:`set_nominal` replaces it (a planner's stream).
    schedule : Schedule
        The tasks' periods.
    speed_scaling : SpeedScaling, optional
        A speed-scaling safety function (SSM, zones) whose scale the filter applies.
    on_cycle : CycleObserver, optional
        Called after every filter cycle (logging, a live display).
    """

    def __init__(
        self,
        robot: Robot,
        perception: HumanPerception,
        safety_filter: SafetyCycle,
        nominal: NominalPolicy | NominalCommand,
        schedule: Schedule,
        *,
        speed_scaling: SpeedScaling | None = None,
        on_cycle: CycleObserver | None = None,
    ) -> None:
        self.robot = robot
        self.perception = perception
        self.safety_filter = safety_filter
        self.nominal = nominal
        self.schedule = schedule
        self.speed_scaling = speed_scaling
        self.on_cycle = on_cycle
        self.human: HumanState | None = None
        self.command: Command | None = None
        self._pending: FloatArray | None = None
        self._counts = {"perception": 0, "filter": 0, "bridge": 0}
        self._modes = {"qp": 0, "fallback": 0, "brake": 0, "stop": 0}
        self._errors = {"perception": 0, "speed_scaling": 0, "robot": 0}
        self._late_s = 0.0
        self._real_time = True
        self._overrun_streak = 0
        self._overruns = 0
        self._overrun_stops = 0
        self._robot_stops = 0
        self._stopped = False
        self._logged: dict[str, int] = {}

    def set_nominal(self, nominal: NominalPolicy | NominalCommand) -> None:
        """Follow ``nominal`` from the next filter cycle on."""
        self.nominal = nominal

    def tick(self, k: int) -> None:
        """Run the tasks due at step ``k`` (time ``k * step_s``)."""
        sch = self.schedule
        t = k * sch.step_s
        perceive = k % sch.perception_every == 0
        control = k % sch.filter_every == 0
        js: JointState | None = None
        if perceive or control:  # one joint state for both tasks of this step
            try:
                js = self.robot.state()
            except Exception:
                self._robot_failed(t, "state")
        if perceive:
            self.human = (
                self._perceive(t, js.q)
                if js is not None
                else HumanState.invalid(t, 1, "the robot's state() failed")
            )
            self._counts["perception"] += 1
        if control and js is not None:
            self._filter(t, js)
        if k % sch.bridge_every == 0 and self._pending is not None:
            try:
                self.robot.command(self._pending)
                self._counts["bridge"] += 1
            except Exception:
                self._robot_failed(t, "command")

    def _perceive(self, t: float, q: FloatArray) -> HumanState:
        try:
            return self.perception.update(t, q)
        except Exception as exc:
            self._errors["perception"] += 1
            self._log_error("perception", "t=%.3f s: exception in the perception", t)
            return HumanState.invalid(t, 1, f"perception failed: {type(exc).__name__}: {exc}")

    def _filter(self, t: float, js: JointState) -> None:
        human = self.human
        if human is None:  # no perception yet: the filter brakes on it
            human = HumanState.invalid(t, 1, "no perception yet")
        scale = 1.0
        if self.speed_scaling is not None:
            try:
                scale = float(self.speed_scaling.scale(t, js.q, human))
            except Exception:
                self._errors["speed_scaling"] += 1
                self._log_error(
                    "speed_scaling", "t=%.3f s: exception in the speed scaling: scale 0", t
                )
                scale = 0.0
        cmd = self.safety_filter.step(t, js.q, js.qd, human, self.nominal, speed_scale=scale)
        self.command = cmd
        self._counts["filter"] += 1
        self._modes[cmd.mode] += 1
        if self._deadline_missed(t, cmd):
            self._pending = None
        elif cmd.mode == "stop":
            self._pending = None
            self._stop(t, cmd.reason)
        else:
            self._pending = cmd.qdd
            self._stopped = False
        if self.on_cycle is not None:
            self.on_cycle(t, cmd, human)

    def _deadline_missed(self, t: float, cmd: Command) -> bool:
        """Count an overrun (compute time or start lateness over the period); ``True`` while
        ``max_overruns`` consecutive ones hold the robot stopped."""
        period_us = self.safety_filter.settings.period * 1e6
        computed_late = self._real_time and cmd.cycle_us > period_us
        if computed_late or self._late_s * 1e6 > period_us:
            self._overruns += 1
            self._overrun_streak += 1
        else:
            self._overrun_streak = 0
        if self._overrun_streak < self.schedule.max_overruns:
            return False
        if self._overrun_streak == self.schedule.max_overruns:
            self._overrun_stops += 1
            self._stop(t, f"{self._overrun_streak} consecutive safety cycles over their deadline")
        return True

    def _stop(self, t: float, reason: str) -> None:
        if self._stopped:
            return
        log.warning("t=%.3f s: stopping the robot: %s", t, reason)
        self._robot_stops += 1
        self._stopped = True
        try:
            self.robot.stop()
        except Exception:  # nothing more the runtime can do: the robot's watchdog stops it
            self._errors["robot"] += 1
            self._log_error("stop", "t=%.3f s: the robot's stop() failed", t, logging.CRITICAL)

    def _robot_failed(self, t: float, call: str) -> None:
        self._errors["robot"] += 1
        self._log_error(call, f"t=%.3f s: exception in the robot's {call}()", t)
        self._pending = None
        self._stopped = False  # stop again: the robot may have resumed
        self._stop(t, f"the robot's {call}() failed")

    def _log_error(self, kind: str, message: str, t: float, level: int = logging.ERROR) -> None:
        """Log an exception of task ``kind``: the first with its traceback, then one line per
        :data:`ERROR_LOG_EVERY` occurrences (a failing robot fails at every tick; the counts
        are in :class:`RuntimeStats`)."""
        n = self._logged.get(kind, 0) + 1
        self._logged[kind] = n
        if n == 1:
            log.log(level, message, t, exc_info=True)
        elif n % ERROR_LOG_EVERY == 0:
            log.log(level, message + " (%d times so far)", t, n)

    def run(
        self,
        clock: Clock,
        duration_s: float,
        *,
        should_stop: Callable[[], bool] | None = None,
    ) -> RuntimeStats:
        """Run the schedule from step 0 for ``duration_s`` [s] on ``clock``, or until
        ``should_stop()`` (checked before every tick) is true; the stats count the steps run."""
        sch = self.schedule
        n = round(duration_s / sch.step_s)
        late = skipped = 0
        self._real_time = bool(clock.real_time)
        k = 0
        while k < n:
            if should_stop is not None and should_stop():
                n = k
                break
            self._late_s = clock.now() - k * sch.step_s
            if self._late_s > sch.step_s:
                late += 1
            self.tick(k)
            nxt = min(n, sch.next_step(k))
            behind = math.floor(clock.now() / sch.step_s)
            while nxt < min(n, behind):  # a wall clock ran past the next tick: catch up
                skipped += 1
                nxt = min(n, sch.next_step(nxt))
            clock.wait_until(nxt * sch.step_s)
            k = nxt
        c = self._counts
        return RuntimeStats(
            n,
            c["perception"],
            c["filter"],
            c["bridge"],
            dict(self._modes),
            late,
            skipped,
            self._overruns,
            self._overrun_stops,
            self._robot_stops,
            dict(self._errors),
        )
