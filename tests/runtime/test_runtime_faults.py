"""Fault handling of the safety runtime (``hrcsafe.runtime.runtime``) and the simulated arm's
watchdog (``hrcsafe.sim.robot``): nothing stops the runtime but its end, and if the runtime
itself dies the arm stops by itself.

Every test runs the runtime on a :class:`SimulatedClock` whose ``advance`` integrates a
:class:`SimulatedRobot` (1 ms steps, the default preset: filter, perception and bridge every
2 ms), with faults injected in time windows.
"""

from __future__ import annotations

import logging
import math
from collections.abc import Callable

import numpy as np
import pytest

from hrcsafe.control.barriers import barrier_from_settings
from hrcsafe.control.nominal import JointVelocity
from hrcsafe.human.skeleton import default_skeleton
from hrcsafe.human.state import HumanState
from hrcsafe.robot.interface import JointState
from hrcsafe.robot.model import RobotModel
from hrcsafe.runtime.clock import SimulatedClock
from hrcsafe.runtime.filter import Command, SafetyFilter
from hrcsafe.runtime.runtime import RuntimeStats, SafetyRuntime, Schedule
from hrcsafe.settings import LoopSettings, controller_settings
from hrcsafe.sim.robot import SimulatedRobot

SK = default_skeleton()
J = SK.n_joints
NV = 6
Q0 = np.array([0.0, -1.8, 1.8, -1.57, -1.57, 0.0])
QD_DES = np.array([0.3, -0.2, 0.2, 0.4, -0.3, 0.25])
LOOP = LoopSettings()  # 1 ms steps, bridge every 2 ms, watchdog 20 ms, 3 overruns
DT = LOOP.sim_dt
#: Slack [s] of a comparison of step times (k * DT) with a window's ends.
EPS = 1e-9

Window = Callable[[float], bool]


def window(t0: float, t1: float) -> Window:
    """``t0 <= t < t1`` (on the step grid)."""
    return lambda t: t0 - EPS <= t < t1 - EPS


def never(t: float) -> bool:
    return False


def person(stamp: float) -> HumanState:
    """A still person 3 m from the robot: the filter is in qp mode."""
    pos = np.array([3.0, 3.0, 0.0]) + np.linspace([0.0, 0.0, 0.0], [0.0, 0.0, 1.6], J)
    z = np.zeros((J, 3))
    quats = np.tile([1.0, 0.0, 0.0, 0.0], (J, 1))
    return HumanState(stamp, True, pos, z, z.copy(), quats, z.copy(), z.copy(), np.ones(J, bool))


class Perception:
    """A perception that sees a far person, and raises while ``fails(t)``."""

    def __init__(self, fails: Window = never) -> None:
        self.fails = fails
        self.calls = 0

    def update(self, t: float, q: np.ndarray) -> HumanState:
        self.calls += 1
        if self.fails(t):
            raise RuntimeError("camera gone")
        return person(t)


class Scaling:
    """A speed scaling of 0.5 that raises while ``fails(t)``."""

    name = "stub"

    def __init__(self, fails: Window) -> None:
        self.fails = fails

    def scale(self, t: float, q: np.ndarray, human: HumanState) -> float:
        if self.fails(t):
            raise ZeroDivisionError("scaling broke")
        return 0.5


class FaultyRobot(SimulatedRobot):
    """The simulated arm with faults injected in time windows and every call recorded."""

    def __init__(self, ur5: RobotModel, watchdog_s: float = math.inf) -> None:
        super().__init__(Q0, ur5.q_lower, ur5.q_upper, ur5.qd_limit, watchdog_s=watchdog_s)
        self.now: Callable[[], float] = lambda: 0.0
        self.state_fails: Window = never
        self.command_fails: Window = never
        self.stop_fails: Window = never
        self.nan_state: Window = never
        self.commands: list[tuple[float, np.ndarray]] = []
        self.stops: list[float] = []

    def state(self) -> JointState:
        t = self.now()
        if self.state_fails(t):
            raise ConnectionError("RTDE read failed")
        js = super().state()
        if self.nan_state(t):
            q = js.q.copy()
            q[1] = np.nan
            return JointState(q, js.qd)
        return js

    def command(self, qdd: np.ndarray) -> None:
        t = self.now()
        if self.command_fails(t):
            raise ConnectionError("RTDE write failed")
        super().command(qdd)
        self.commands.append((t, np.array(qdd, dtype=float)))

    def stop(self) -> None:
        t = self.now()
        self.stops.append(t)
        if self.stop_fails(t):
            raise ConnectionError("RTDE stop failed")
        super().stop()


class RecordingFilter(SafetyFilter):
    """The safety filter recording each cycle.  With ``slow`` (cycle indices, 0-based) it
    reports its compute time as a fast machine would: a tenth of the period, but ten periods
    for the cycles listed (over their deadline on a real-time clock)."""

    def __init__(self, *args, slow: frozenset[int] | None = None, **kwargs) -> None:
        super().__init__(*args, **kwargs)
        self.slow = slow
        self.cycles: list[tuple[float, float, Command]] = []

    def step(self, t, q, qd, human, nominal, *, speed_scale=1.0) -> Command:
        cmd = super().step(t, q, qd, human, nominal, speed_scale=speed_scale)
        if self.slow is not None:
            factor = 10.0 if len(self.cycles) in self.slow else 0.1
            cmd = cmd._replace(cycle_us=factor * self.settings.period * 1e6)
        self.cycles.append((t, speed_scale, cmd))
        return cmd


class RealTimeSimulatedClock(SimulatedClock):
    """Simulated time on which compute time counts (as on a wall clock): a cycle whose
    ``cycle_us`` exceeds the period is over its deadline."""

    real_time = True


class LateClock(SimulatedClock):
    """Simulated time whose ``now()`` runs ``late[k]`` seconds behind schedule at step ``k``
    (a tick that starts late, as on a loaded machine)."""

    def __init__(self, step_s: float, advance: Callable[[int, int], None]) -> None:
        super().__init__(step_s, advance)
        self.late: dict[int, float] = {}

    def now(self) -> float:
        return self.k * self.step_s + self.late.get(self.k, 0.0)


class Cell:
    """A runtime on a simulated clock that integrates a :class:`FaultyRobot`; the arm's
    trajectory is logged at every step."""

    def __init__(
        self,
        ur5: RobotModel,
        duration_s: float,
        *,
        perception: Perception | None = None,
        speed_scaling: Scaling | None = None,
        slow: frozenset[int] | None = None,
        clock_cls: type[SimulatedClock] = SimulatedClock,
        max_overruns: int = LOOP.max_overruns,
        watchdog_s: float = math.inf,
        runtime_cls: type[SafetyRuntime] = SafetyRuntime,
        **runtime_kwargs: object,
    ) -> None:
        s = controller_settings("default")
        self.settings = s
        self.robot = FaultyRobot(ur5, watchdog_s)
        self.filter = RecordingFilter(ur5, s, [barrier_from_settings(ur5, SK, s)], slow=slow)
        self.perception = perception or Perception()
        self.n = round(duration_s / DT)
        self.q = np.empty((self.n, NV))
        self.qd = np.empty((self.n, NV))
        self.clock = clock_cls(DT, self._advance)
        self.robot.now = lambda: self.clock.k * DT  # the tick's time, late or not
        schedule = Schedule.of(LOOP, s)._replace(max_overruns=max_overruns)
        assert (schedule.perception_every, schedule.filter_every, schedule.bridge_every) == (
            2,
            2,
            2,
        )
        self.runtime = runtime_cls(
            self.robot,
            self.perception,
            self.filter,
            JointVelocity(QD_DES),
            schedule,
            speed_scaling=speed_scaling,
            **runtime_kwargs,  # type: ignore[arg-type]
        )
        self.duration_s = duration_s

    def _advance(self, k0: int, k1: int) -> None:
        self.robot.advance(k1 - k0, DT, self.q[k0:k1], self.qd[k0:k1])

    def run(self) -> RuntimeStats:
        return self.runtime.run(self.clock, self.duration_s)

    def modes(self) -> list[tuple[float, str, str]]:
        return [(t, c.mode, c.reason) for t, _, c in self.filter.cycles]

    def command_times(self) -> np.ndarray:
        return np.array([t for t, _ in self.robot.commands])

    def speed(self, t: float) -> float:
        """Largest joint speed [rad/s] after the step that ends at ``t``."""
        return float(np.max(np.abs(self.qd[round(t / DT) - 1])))


def _ticks(t0: float, t1: float, every: int = 2) -> int:
    """Task ticks in ``[t0, t1)`` for a task every ``every`` steps."""
    return sum(1 for k in range(round(t0 / DT), round(t1 / DT)) if k % every == 0)


@pytest.fixture(autouse=True)
def _quiet_runtime_log():
    """The runtime logs every caught exception with a traceback."""
    logger = logging.getLogger("hrcsafe.runtime")
    level = logger.level
    logger.setLevel(logging.CRITICAL + 1)
    yield
    logger.setLevel(level)


# ------------------------------------------------------------------------- perception


def test_a_failing_perception_makes_the_filter_brake_and_the_runtime_goes_on(
    ur5: RobotModel,
) -> None:
    seen: list[HumanState] = []
    cell = Cell(
        ur5,
        0.4,
        perception=Perception(window(0.1, 0.2)),
        on_cycle=lambda t, cmd, human: seen.append(human),
    )
    stats = cell.run()
    assert stats.errors["perception"] == _ticks(0.1, 0.2) == 50
    assert stats.errors["robot"] == stats.errors["speed_scaling"] == 0
    # the runtime kept running: every task ran at every tick
    assert stats.filter_cycles == stats.perception_updates == stats.bridge_ticks == 200
    for (t, mode, reason), human in zip(cell.modes(), seen, strict=True):
        if 0.1 - EPS <= t < 0.2 - EPS:
            assert mode == "brake" and not human.valid
            assert "perception failed: RuntimeError: camera gone" in reason
        else:
            assert mode == "qp" and human.valid
    assert stats.modes == {"qp": 150, "fallback": 0, "brake": 50, "stop": 0}
    # braking commands are commands: the bridge sent one every tick, and the arm slowed down
    assert len(cell.robot.commands) == 200 and cell.robot.stops == []
    assert cell.speed(0.2) < 0.1 * cell.speed(0.1)
    np.testing.assert_allclose(cell.qd[-1], QD_DES, atol=1e-3)  # and went on afterwards


# ---------------------------------------------------------------------- speed scaling


def test_a_failing_speed_scaling_gives_scale_zero_and_is_counted(ur5: RobotModel) -> None:
    cell = Cell(ur5, 0.2, speed_scaling=Scaling(window(0.05, 0.08)))
    stats = cell.run()
    assert stats.errors["speed_scaling"] == _ticks(0.05, 0.08) == 15
    for t, scale, cmd in cell.filter.cycles:
        assert scale == (0.0 if 0.05 - EPS <= t < 0.08 - EPS else 0.5)
        assert cmd.mode == "qp"  # a scale of 0 holds a policy; it is no reason to brake
    assert stats.filter_cycles == stats.bridge_ticks == 100


# ------------------------------------------------------------------------- the robot


def test_a_failing_robot_state_stops_the_robot_and_the_runtime_goes_on(ur5: RobotModel) -> None:
    cell = Cell(ur5, 0.3)
    cell.robot.state_fails = window(0.1, 0.12)
    stats = cell.run()
    n_fail = _ticks(0.1, 0.12)
    assert n_fail == 10
    assert stats.errors["robot"] == n_fail
    # every failed read stops the robot (it may have resumed since the last one)
    np.testing.assert_allclose(cell.robot.stops, np.arange(100, 120, 2) * DT, atol=EPS)
    assert stats.robot_stops == n_fail
    # no filter cycle and no command while the state cannot be read, then normal operation
    assert stats.filter_cycles == 150 - n_fail
    times = cell.command_times()
    assert not np.any((times > 0.1 - EPS) & (times < 0.12 - EPS))
    assert np.any(np.isclose(times, 0.12)) and len(times) == 150 - n_fail
    assert cell.speed(0.12) < cell.speed(0.1)  # the arm braked
    np.testing.assert_allclose(cell.qd[-1], QD_DES, atol=1e-3)


def test_a_failing_robot_command_stops_the_robot_and_the_runtime_goes_on(
    ur5: RobotModel,
) -> None:
    cell = Cell(ur5, 0.3)
    cell.robot.command_fails = window(0.1, 0.12)
    stats = cell.run()
    n_fail = _ticks(0.1, 0.12)
    assert stats.errors["robot"] == n_fail == 10
    np.testing.assert_allclose(cell.robot.stops, np.arange(100, 120, 2) * DT, atol=EPS)
    assert stats.robot_stops == n_fail
    assert stats.filter_cycles == 150  # the filter ran on
    assert stats.bridge_ticks == len(cell.robot.commands) == 150 - n_fail
    assert cell.speed(0.12) < cell.speed(0.1)
    np.testing.assert_allclose(cell.qd[-1], QD_DES, atol=1e-3)


def test_a_failing_robot_stop_is_counted_and_the_runtime_goes_on(ur5: RobotModel) -> None:
    cell = Cell(ur5, 0.2)
    cell.robot.command_fails = window(0.1, 0.104)
    cell.robot.stop_fails = window(0.0, 1.0)
    stats = cell.run()
    # two failed commands, each followed by a stop() that failed too
    assert stats.errors["robot"] == 4 and len(cell.robot.stops) == 2
    assert stats.filter_cycles == 100


def test_an_unusable_joint_state_stops_the_robot_until_a_good_one(ur5: RobotModel) -> None:
    cell = Cell(ur5, 0.4)
    bad = [(0.1, 0.15), (0.25, 0.26)]
    cell.robot.nan_state = lambda t: any(window(a, b)(t) for a, b in bad)
    stats = cell.run()
    # one stop() per unusable stretch (the runtime does not repeat it), at its first cycle
    np.testing.assert_allclose(cell.robot.stops, [0.1, 0.25], atol=EPS)
    assert stats.robot_stops == 2
    n_bad = sum(_ticks(a, b) for a, b in bad)
    assert stats.modes["stop"] == n_bad == 30
    for t, mode, reason in cell.modes():
        inside = any(a - EPS <= t < b - EPS for a, b in bad)
        assert (mode == "stop") == inside
        if inside:
            assert "not finite" in reason
    # no command while the state is unusable; commands resume with the first good state
    times = cell.command_times()
    for a, b in bad:
        assert not np.any((times > a - EPS) & (times < b - EPS))
        assert np.any(np.isclose(times, b))
    assert len(times) == 200 - n_bad
    # the arm braked by itself meanwhile (SimulatedRobot.stop) and then followed the command
    assert cell.speed(0.15) < 0.1 * cell.speed(0.1)
    np.testing.assert_allclose(cell.qd[-1], QD_DES, atol=1e-3)


# -------------------------------------------------------------------- deadline monitor

FIRST_LATE = 20  # the first late cycle (t = 0.04 s)
#: How late [s] a late tick starts: more than the period (2 ms), less than the next step.
LATENESS_S = 2.5e-3


def _late_cell(ur5: RobotModel, how: str, late: frozenset[int], max_overruns: int) -> Cell:
    """A cell whose filter cycles ``late`` (0-based) miss their deadline: ``compute``, they
    report a compute time beyond the period on a real-time clock; ``start``, their tick starts
    later than the period."""
    if how == "compute":
        return Cell(ur5, 0.2, slow=late, clock_cls=RealTimeSimulatedClock,
                    max_overruns=max_overruns)  # fmt: skip
    cell = Cell(ur5, 0.2, clock_cls=LateClock, max_overruns=max_overruns)
    assert isinstance(cell.clock, LateClock)
    cell.clock.late = {2 * i: LATENESS_S for i in late}
    return cell


@pytest.mark.parametrize("how", ["compute", "start"])
@pytest.mark.parametrize(
    "max_overruns, n_late",
    [(3, 1), (3, 2), (3, 3), (3, 5), (1, 1), (1, 4), (5, 4), (5, 5), (5, 9)],
)
def test_consecutive_overruns_stop_the_robot_until_a_cycle_is_on_time(
    ur5: RobotModel, how: str, max_overruns: int, n_late: int
) -> None:
    late = frozenset(range(FIRST_LATE, FIRST_LATE + n_late))
    cell = _late_cell(ur5, how, late, max_overruns)
    stats = cell.run()
    stops = n_late >= max_overruns
    assert stats.overruns == n_late
    assert stats.late_ticks == (n_late if how == "start" else 0)
    assert stats.overrun_stops == stats.robot_stops == int(stops)
    # the late cycles before the max_overruns-th one still command; from it on none do
    held = range(FIRST_LATE + max_overruns - 1, FIRST_LATE + n_late)
    cycle_t = np.array([t for t, _, _ in cell.filter.cycles])
    assert len(cycle_t) == stats.filter_cycles == 100 and stats.skipped_steps == 0
    sent = cell.command_times()
    assert len(sent) == len(cycle_t) - len(held) == stats.bridge_ticks
    for i, t in enumerate(cycle_t):
        assert bool(np.any(np.isclose(sent, t))) == (i not in held), (i, t)
    if stops:
        # stop() once, at the max_overruns-th consecutive overrun ...
        np.testing.assert_allclose(cell.robot.stops, [cycle_t[held[0]]], atol=EPS)
        # ... and commands resume at the first cycle on time
        assert np.any(np.isclose(sent, cycle_t[FIRST_LATE + n_late]))
        resumed = cycle_t[FIRST_LATE + n_late]
        assert cell.speed(resumed) < cell.speed(cycle_t[held[0]]) - 0.01  # it braked
    else:
        assert cell.robot.stops == []
    assert stats.modes["qp"] == 100


@pytest.mark.parametrize("how", ["compute", "start"])
def test_overruns_that_are_not_consecutive_never_stop_the_robot(ur5: RobotModel, how: str) -> None:
    late = frozenset({20, 21, 23, 24, 26, 27, 29})  # at most two in a row
    cell = _late_cell(ur5, how, late, 3)
    stats = cell.run()
    assert stats.overruns == 7 and stats.overrun_stops == 0 and cell.robot.stops == []
    assert len(cell.robot.commands) == 100


@pytest.mark.parametrize("how", ["compute", "start"])
def test_every_streak_of_overruns_stops_the_robot_once(ur5: RobotModel, how: str) -> None:
    late = frozenset({20, 21, 22, 23, 30, 31, 32})  # two streaks of at least three
    cell = _late_cell(ur5, how, late, 3)
    stats = cell.run()
    assert stats.overruns == 7 and stats.overrun_stops == 2
    cycle_t = [t for t, _, _ in cell.filter.cycles]
    np.testing.assert_allclose(cell.robot.stops, [cycle_t[22], cycle_t[32]], atol=EPS)
    assert len(cell.robot.commands) == 100 - 3  # cycles 22, 23 and 32 sent nothing


def test_compute_time_is_no_overrun_on_a_simulated_clock(ur5: RobotModel) -> None:
    """On the simulator's clock computing takes no simulated time: a slow cycle (a loaded
    test machine) is not late."""
    cell = Cell(ur5, 0.2, slow=frozenset(range(20, 40)), max_overruns=3)
    assert cell.clock.real_time is False
    stats = cell.run()
    assert stats.overruns == 0 and cell.robot.stops == [] and len(cell.robot.commands) == 100


# -------------------------------------------------------------------- the arm's watchdog

LOWER, UPPER = np.full(NV, -10.0), np.full(NV, 10.0)
QD_LIMIT = np.full(NV, 3.0)


def _arm(watchdog_s: float = 0.02, stop_deceleration: float = 50.0) -> SimulatedRobot:
    return SimulatedRobot(
        np.zeros(NV), LOWER, UPPER, QD_LIMIT, stop_deceleration=stop_deceleration,
        watchdog_s=watchdog_s,
    )  # fmt: skip


def _advance(arm: SimulatedRobot, n: int, chunks: list[int] | None = None) -> np.ndarray:
    """Advance ``n`` steps (in ``chunks``), returning the velocity trace."""
    qd = np.empty((n, NV))
    q = np.empty((n, NV))
    k = 0
    for m in chunks or [n]:
        arm.advance(m, DT, q[k : k + m], qd[k : k + m])
        k += m
    assert k == n
    return qd


def _cruising(arm: SimulatedRobot, v: np.ndarray) -> None:
    """Bring ``arm`` to the velocity ``v`` in one step, then hold it (zero acceleration)."""
    arm.command(v / DT)
    _advance(arm, 1)
    np.testing.assert_allclose(arm.qd, v, rtol=1e-12)
    arm.command(np.zeros(NV))


V = np.array([1.0, -0.5, 0.25, 2.0, -2.0, 0.0])


@pytest.mark.parametrize("chunks", [None, [1] * 100, [3, 7, 10, 1, 19, 60], [20, 80], [19, 2, 79]])
def test_the_watchdog_brakes_an_arm_that_gets_no_more_commands(chunks: list[int] | None) -> None:
    """Cruising at up to 2 rad/s, then no command: held for watchdog_s, then braked at
    stop_deceleration (50 rad/s^2: at rest 40 ms later), whatever the integration chunks."""
    arm = _arm(watchdog_s=0.02)
    _cruising(arm, V)
    qd = _advance(arm, 100, chunks)
    held = round(0.02 / DT)
    # the command is held for watchdog_s ...
    np.testing.assert_allclose(qd[:held], np.tile(V, (held, 1)), rtol=1e-12, atol=0.0)
    # ... then every joint brakes at stop_deceleration to rest, and stays there
    for j in range(NV):
        speed = np.abs(qd[held - 1 :, j])
        steps = math.ceil(abs(V[j]) / (arm.stop_deceleration * DT) - 1e-9)
        expect = np.maximum(abs(V[j]) - arm.stop_deceleration * DT * np.arange(len(speed)), 0.0)
        np.testing.assert_allclose(speed, expect, rtol=0.0, atol=1e-12)
        assert steps + 1 < len(speed)
        assert np.all(speed[steps:] <= 1e-12) and np.all(speed[steps + 1 :] == 0.0)
    assert np.all(np.sign(qd) * np.sign(V) >= 0)  # never reverses
    assert arm.watchdog_stops == 1
    _advance(arm, 50)  # still at rest, and counted once
    assert arm.watchdog_stops == 1 and np.all(arm.qd == 0.0)


def test_an_arm_commanded_every_bridge_period_never_trips_the_watchdog() -> None:
    arm = _arm(watchdog_s=LOOP.watchdog_s)
    every = round(LOOP.bridge_period / DT)
    qdd = np.array([0.5, -0.5, 0.2, 0.1, -0.1, 0.3])
    for _ in range(500):  # 1 s
        arm.command(qdd)
        _advance(arm, every)
    assert arm.watchdog_stops == 0
    np.testing.assert_allclose(arm.qd, qdd * 500 * every * DT, rtol=1e-9)
    # a command every watchdog_s exactly is still in time; one step later is not
    arm = _arm(watchdog_s=0.02)
    for _ in range(10):
        arm.command(np.zeros(NV))
        _advance(arm, 20)
    assert arm.watchdog_stops == 0
    for _ in range(10):
        arm.command(np.zeros(NV))
        _advance(arm, 21)
    assert arm.watchdog_stops == 10


def test_after_a_stop_or_the_watchdog_a_new_command_resumes_motion() -> None:
    arm = _arm(watchdog_s=0.02)
    _cruising(arm, V)
    _advance(arm, 100)
    assert arm.watchdog_stops == 1 and np.all(arm.qd == 0.0)
    qdd = np.array([1.0, 2.0, -1.0, 0.5, 0.0, -3.0])
    arm.command(qdd)
    qd = _advance(arm, 10)
    np.testing.assert_allclose(qd, np.outer(np.arange(1, 11) * DT, qdd), rtol=1e-9, atol=1e-15)
    # an explicit stop() brakes too (not a watchdog stop) ...
    arm.stop()
    qd = _advance(arm, 30)
    assert np.all(qd[-1] == 0.0) and arm.watchdog_stops == 1
    # ... and a command after it moves the arm again, with the watchdog armed again
    arm.command(qdd)
    qd = _advance(arm, 10)
    np.testing.assert_allclose(qd, np.outer(np.arange(1, 11) * DT, qdd), rtol=1e-9, atol=1e-15)
    _advance(arm, 40)
    assert arm.watchdog_stops == 2 and np.all(arm.qd == 0.0)


# ------------------------------------------------------------------------- the loop dies


class DyingRuntime(SafetyRuntime):
    """A runtime that stops doing anything at ``t_die`` (a hung or killed process), while the
    world goes on."""

    t_die = math.inf

    def tick(self, k: int) -> None:
        if k * self.schedule.step_s >= self.t_die - EPS:
            return
        super().tick(k)


@pytest.mark.parametrize("t_die", [0.3, 0.3011, 0.4])
def test_when_the_loop_dies_the_watchdog_stops_the_arm(ur5: RobotModel, t_die: float) -> None:
    cell = Cell(ur5, 0.8, watchdog_s=LOOP.watchdog_s, runtime_cls=DyingRuntime)
    cell.runtime.t_die = t_die  # type: ignore[attr-defined]
    cell.run()
    k_die = math.ceil(t_die / DT - EPS)  # the first step the runtime misses
    v_die = float(np.max(np.abs(cell.qd[k_die - 1])))
    assert v_die > 0.2  # the arm was moving when the loop died
    np.testing.assert_allclose(cell.qd[k_die - 1], QD_DES, atol=1e-3)  # cruising
    at_rest_by = t_die + LOOP.watchdog_s + v_die / cell.robot.stop_deceleration + DT
    k_rest = math.ceil(at_rest_by / DT)
    assert np.max(np.abs(cell.qd[k_rest - 1 :])) < 1e-9
    # not before the watchdog: the last command was held until then
    k_watchdog = round((t_die - 2 * DT) / DT) + round(LOOP.watchdog_s / DT)
    assert np.max(np.abs(cell.qd[k_watchdog - 10])) > 0.2
    assert cell.robot.watchdog_stops == 1
    assert max(t for t, _ in cell.robot.commands) < t_die


def test_without_a_watchdog_an_arm_whose_loop_died_keeps_moving(ur5: RobotModel) -> None:
    """The control for the test above: the watchdog is what stops the arm."""
    cell = Cell(ur5, 0.8, watchdog_s=math.inf, runtime_cls=DyingRuntime)
    cell.runtime.t_die = 0.3  # type: ignore[attr-defined]
    cell.run()
    np.testing.assert_allclose(cell.qd[-1], QD_DES, atol=1e-3)
    assert cell.robot.watchdog_stops == 0
