"""The safety runtime without the simulator: a wall clock, a stand-in robot, replayed frames."""

from __future__ import annotations

import numpy as np
import pytest

from hrcsafe.control.barriers import barrier_from_settings
from hrcsafe.human.bones import BoneReference
from hrcsafe.human.skeleton import default_skeleton
from hrcsafe.robot.interface import JointState
from hrcsafe.robot.model import RobotModel
from hrcsafe.runtime import (
    Calibration,
    EstimatorSettings,
    FrameReplay,
    HumanStateEstimator,
    JointVelocity,
    SafetyFilter,
    SafetyRuntime,
    Schedule,
    SimulatedClock,
    WallClock,
)
from hrcsafe.settings import DEFAULT_LOOP, controller_settings
from hrcsafe.tracking.frames import SkeletonFrame
from hrcsafe.tracking.settings import FusionCamera

SK = default_skeleton()
Q0 = np.array([0.0, -1.8, 1.8, -1.57, -1.57, 0.0])


class StandInRobot:
    """A robot that integrates the held command in the caller's time and records every call."""

    def __init__(self, clock) -> None:
        self.clock = clock
        self.q = Q0.copy()
        self.qd = np.zeros(6)
        self.qdd = np.zeros(6)
        self.t = clock.now()
        self.commands: list[tuple[float, np.ndarray]] = []
        self.stops = 0

    def _advance(self) -> None:
        now = self.clock.now()
        dt = max(0.0, now - self.t)
        self.qd = self.qd + self.qdd * dt
        self.q = self.q + self.qd * dt
        self.t = now

    def state(self) -> JointState:
        self._advance()
        return JointState(self.q.copy(), self.qd.copy())

    def command(self, qdd: np.ndarray) -> None:
        self._advance()
        assert qdd.shape == (6,) and np.isfinite(qdd).all()
        self.qdd = np.asarray(qdd, dtype=float).copy()
        self.commands.append((self.clock.now(), self.qdd))

    def stop(self) -> None:
        self.stops += 1


def _standing_person(offset: np.ndarray) -> np.ndarray:
    """Joint positions of a person standing ``offset`` away from the robot (robot frame)."""
    rng = np.random.default_rng(0)
    base = np.linspace([0.0, 0.0, 0.0], [0.0, 0.0, 1.6], SK.n_joints)
    return base + offset + rng.normal(0.0, 0.05, base.shape)


def _frames(positions: np.ndarray, t_end: float, rate: float = 30.0) -> list[SkeletonFrame]:
    """One camera (its frame is the robot's) delivering ``positions`` with 2 mm of noise and a
    40 ms latency, from t = 0 to ``t_end``."""
    rng = np.random.default_rng(1)
    quats = np.tile([1.0, 0.0, 0.0, 0.0], (SK.n_joints, 1))
    out = []
    for k in range(int(t_end * rate)):
        t = k / rate
        p = positions + rng.normal(0.0, 0.002, positions.shape)
        out.append(SkeletonFrame("cam", t, p, quats, np.ones(SK.n_joints, bool), t + 0.04))
    return out


def _estimator(ur5: RobotModel, frames: list[SkeletonFrame], ds: float) -> HumanStateEstimator:
    standing = np.stack([f.positions for f in frames[:10]])
    calibration = Calibration(
        {"cam": FusionCamera()},
        BoneReference.from_standing(standing, skeleton=SK),
        np.ones(SK.n_joints, bool),
    )
    return HumanStateEstimator(SK, ur5, calibration, EstimatorSettings(), ds, [FrameReplay(frames)])


def test_two_seconds_on_a_wall_clock_with_an_external_command(ur5: RobotModel) -> None:
    """A planner asks for joint velocities; the camera delivers for 1 s, then stops: the runtime
    follows the command, then brakes to rest after the tracker's timeout."""
    s = controller_settings("default")
    clock = WallClock()
    robot = StandInRobot(clock)
    frames = _frames(_standing_person(np.array([1.6, 0.0, 0.0])), t_end=1.0)
    estimator = _estimator(ur5, frames, s.ds)
    safety = SafetyFilter(ur5, s, [barrier_from_settings(ur5, SK, s)])
    qd_des = np.array([0.2, -0.1, 0.1, 0.0, 0.2, 0.0])
    modes: list[tuple[float, str, np.ndarray]] = []
    runtime = SafetyRuntime(
        robot,
        estimator,
        safety,
        JointVelocity(qd_des),
        Schedule.of(DEFAULT_LOOP, s),
        on_cycle=lambda t, cmd, human: modes.append((t, cmd.mode, cmd.kinematics.qd)),
    )
    clock.restart()
    robot.t = 0.0
    stats = runtime.run(clock, 2.0)
    assert 1.9 <= clock.now() <= 2.6  # ran in real time
    # every task ran (a loaded machine may skip some ticks: they are counted)
    expected = 1000
    assert stats.filter_cycles + stats.skipped_steps // 2 >= 0.5 * expected
    assert stats.bridge_ticks == len(robot.commands) >= 0.5 * expected
    c = estimator.counters
    assert c.bank.frames_applied == len(frames) == c.frames
    t = np.array([m[0] for m in modes])
    mode = np.array([m[1] for m in modes])
    # brake until the first frame has arrived (nobody known yet), then follow the command
    # while the person is seen (qp), and brake after the tracker's timeout
    first = frames[0].arrival
    assert (mode[t < first] == "brake").all()
    assert (mode[(t > first + 0.01) & (t < 0.9)] == "qp").all()
    timeout = EstimatorSettings().fusion.timeout_s
    last_stamp = frames[-1].stamp
    assert (mode[t > last_stamp + timeout + 0.05] == "brake").all()
    assert stats.modes["brake"] > 0 and stats.modes["qp"] > 0
    # the robot reached the planner's velocity, and then was braked to rest
    last_qp = max(k for k, m in enumerate(mode) if m == "qp")
    np.testing.assert_allclose(modes[last_qp][2], qd_des, atol=1e-3)
    np.testing.assert_allclose(robot.qd, 0.0, atol=1e-9)


def test_the_same_runtime_on_a_simulated_clock_is_deterministic(ur5: RobotModel) -> None:
    """The simulated clock advances the world only when the runtime waits on it: two runs give
    the same commands, bit for bit, and the schedule visits only the tasks' ticks."""

    def run() -> tuple[list[np.ndarray], object]:
        s = controller_settings("default")
        waits: list[tuple[int, int]] = []
        clock = SimulatedClock(DEFAULT_LOOP.sim_dt, lambda a, b: waits.append((a, b)))
        robot = StandInRobot(clock)
        frames = _frames(_standing_person(np.array([1.4, 0.3, 0.0])), t_end=1.0)
        runtime = SafetyRuntime(
            robot,
            _estimator(ur5, frames, s.ds),
            SafetyFilter(ur5, s, [barrier_from_settings(ur5, SK, s)]),
            JointVelocity(np.full(6, 0.1)),
            Schedule.of(DEFAULT_LOOP, s),
        )
        stats = runtime.run(clock, 0.5)
        assert waits[0] == (0, 2) and all(b - a == 2 for a, b in waits)
        return [c for _, c in robot.commands], stats

    a, stats_a = run()
    b, stats_b = run()
    assert len(a) == len(b) == 250
    for x, y in zip(a, b, strict=True):
        np.testing.assert_array_equal(x, y)
    assert stats_a == stats_b


def test_the_schedule_refuses_rates_that_do_not_fit() -> None:
    from hrcsafe.errors import ConfigError
    from hrcsafe.settings import LoopSettings

    s = controller_settings("default", {"period": 0.004})
    with pytest.raises(ConfigError, match="bridge_period"):
        Schedule.of(LoopSettings(bridge_period=0.008), s)  # a bridge slower than the optimizer
    with pytest.raises(ConfigError, match="multiple of"):
        Schedule.of(LoopSettings(sim_dt=0.003), s)
    sch = Schedule.of(LoopSettings(bridge_period=0.002, tracker_period=0.01), s)
    assert (sch.perception_every, sch.filter_every, sch.bridge_every) == (10, 4, 2)
    assert [sch.next_step(k) for k in (0, 1, 2, 3, 9)] == [2, 2, 4, 4, 10]
