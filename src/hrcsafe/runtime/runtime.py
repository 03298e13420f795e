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
"""

from __future__ import annotations

import math
from collections.abc import Callable
from typing import NamedTuple, Protocol

import numpy as np
from numpy.typing import NDArray

from hrcsafe.control.baselines import SpeedScaling
from hrcsafe.control.nominal import NominalCommand, NominalPolicy
from hrcsafe.human.state import HumanState
from hrcsafe.robot.interface import Robot
from hrcsafe.runtime.clock import Clock
from hrcsafe.runtime.filter import Command, SafetyFilter
from hrcsafe.settings import ControllerSettings, LoopSettings, check_rates

FloatArray = NDArray[np.float64]

#: ``on_cycle(t, command, human)``: called after every safety-filter cycle.
CycleObserver = Callable[[float, Command, HumanState], None]


class HumanPerception(Protocol):
    """Where the runtime gets the human state from."""

    def update(self, t: float, q: FloatArray) -> HumanState:
        """The human state at time ``t`` [s] for the robot at joint positions ``q`` [rad]."""
        ...


class Schedule(NamedTuple):
    """The runtime's steps and the period of each task, in steps.

    Attributes
    ----------
    step_s : float
        One step [s].
    perception_every, filter_every, bridge_every : int
        Periods of the perception, the safety filter and the bridge [steps].
    """

    step_s: float
    perception_every: int
    filter_every: int
    bridge_every: int

    @staticmethod
    def of(loop: LoopSettings, controller: ControllerSettings) -> Schedule:
        """The schedule of loop and controller settings (checked by
        :func:`~hrcsafe.settings.check_rates`; ``tracker_period = 0``: every filter cycle)."""
        check_rates(loop, controller)
        dt = loop.sim_dt
        every_filter = round(controller.period / dt)
        every_track = round(loop.tracker_period / dt) if loop.tracker_period > 0 else every_filter
        return Schedule(dt, every_track, every_filter, round(loop.bridge_period / dt))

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
        Filter cycles per mode (``qp``, ``fallback``, ``brake``).
    late_ticks : int
        Ticks that started more than one step after they were due (wall clock).
    skipped_steps : int
        Steps skipped to catch up with a wall clock after a late tick.
    """

    steps: int
    perception_updates: int
    filter_cycles: int
    bridge_ticks: int
    modes: dict[str, int]
    late_ticks: int
    skipped_steps: int


class SafetyRuntime:
    """The safety system of one cell (module docstring).

    Parameters
    ----------
    robot : Robot
        The arm (simulated or real).
    perception : HumanPerception
        Where the human state comes from.
    safety_filter : SafetyFilter
        The safety cycle.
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
        safety_filter: SafetyFilter,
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
        self._modes = {"qp": 0, "fallback": 0, "brake": 0}

    def set_nominal(self, nominal: NominalPolicy | NominalCommand) -> None:
        """Follow ``nominal`` from the next filter cycle on."""
        self.nominal = nominal

    def tick(self, k: int) -> None:
        """Run the tasks due at step ``k`` (time ``k * step_s``)."""
        sch = self.schedule
        t = k * sch.step_s
        if k % sch.perception_every == 0:
            self.human = self.perception.update(t, self.robot.state().q)
            self._counts["perception"] += 1
        if k % sch.filter_every == 0:
            human = self.human
            if human is None:  # no perception yet: the filter brakes on it
                human = HumanState.invalid(t, 1)
            js = self.robot.state()
            scale = 1.0 if self.speed_scaling is None else self.speed_scaling.scale(t, js.q, human)
            cmd = self.safety_filter.step(t, js.q, js.qd, human, self.nominal, speed_scale=scale)
            self.command = cmd
            self._pending = cmd.qdd
            self._counts["filter"] += 1
            self._modes[cmd.mode] += 1
            if self.on_cycle is not None:
                self.on_cycle(t, cmd, human)
        if k % sch.bridge_every == 0 and self._pending is not None:
            self.robot.command(self._pending)
            self._counts["bridge"] += 1

    def run(self, clock: Clock, duration_s: float) -> RuntimeStats:
        """Run the schedule from step 0 for ``duration_s`` [s] on ``clock``."""
        sch = self.schedule
        n = round(duration_s / sch.step_s)
        late = skipped = 0
        k = 0
        while k < n:
            if clock.now() - k * sch.step_s > sch.step_s:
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
            n, c["perception"], c["filter"], c["bridge"], dict(self._modes), late, skipped
        )
