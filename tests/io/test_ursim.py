"""The simulated UR controller (``hrcsafe.io.ursim``) and its ur_rtde stand-in (``ursim_rtde``).

Two kinds of tests:

* the arm model stepped by hand (:class:`SimulatedURController`): exact, no clock;
* the controller in its own process on the wall clock, on 127.0.0.1, driven through the
  stand-in interfaces and through :class:`URRTDERobot` itself.  The arm follows the wall clock
  in *its* time (every state carries the time of its step, every command the time it was sent),
  so the dynamics are checked exactly on the states' stamps; what the test process observes
  (when a state arrives) is checked with generous margins: the machine is shared and busy.

The timings measured are printed (``pytest -s``): watchdog trip delays, stopping times.
"""

from __future__ import annotations

import itertools
import math
import os
import select
import signal
import socket
import subprocess
import sys
import time
from collections.abc import Callable, Iterator
from typing import Any

import numpy as np
import pytest

from hrcsafe.errors import ConfigError, HrcsafeError, RobotConnectionError
from hrcsafe.io import ursim, ursim_rtde
from hrcsafe.io.ur_rtde import URRTDERobot, URSettings
from hrcsafe.io.ursim import (
    HEADER,
    MAGIC,
    PAYLOADS,
    SERVER_TYPES,
    DatagramError,
    Msg,
    SimulatedURController,
    URSimError,
    URSimProcess,
    URSimServer,
    URSimSettings,
    URSimState,
    decode,
    encode,
    request_stats,
    start_ursim,
)
from hrcsafe.io.ursim_rtde import THREAD_PERIOD_S
from hrcsafe.io.ursim_rtde.rtde_control import RTDEControlInterface
from hrcsafe.io.ursim_rtde.rtde_receive import RTDEReceiveInterface

Q0 = (0.0, -1.57, 1.57, -1.57, -1.57, 0.0)
DT = 0.002
A_STOP = 10.0  # the controller's program-stop deceleration (default)
MODULE = "hrcsafe.io.ursim_rtde"
#: Extra wall-clock time allowed for what the test process observes [s] (busy 2-core machine).
SLACK_S = 0.5


def _wait(cond: Callable[[], bool], timeout_s: float, what: str) -> float:
    """Poll ``cond`` until it holds; the ``perf_counter`` when it did."""
    deadline = time.perf_counter() + timeout_s
    while not cond():
        if time.perf_counter() > deadline:
            raise AssertionError(f"timed out after {timeout_s} s waiting for {what}")
        time.sleep(0.001)
    return time.perf_counter()


def _events(port: int, kind: str) -> list[dict[str, Any]]:
    return [e for e in request_stats(port)["events"] if e["kind"] == kind]


@pytest.fixture
def sim() -> Iterator[URSimProcess]:
    proc = start_ursim(q0=Q0)
    try:
        yield proc
    finally:
        assert proc.close() == 0  # SIGTERM: a clean exit


@pytest.fixture
def recv(sim: URSimProcess) -> Iterator[RTDEReceiveInterface]:
    r = RTDEReceiveInterface("127.0.0.1", record=20_000)
    yield r
    r.disconnect()


@pytest.fixture
def ctrl(sim: URSimProcess) -> Iterator[RTDEControlInterface]:
    c = RTDEControlInterface("127.0.0.1")
    yield c
    c.disconnect()


# ============================================================================ the arm model


def _controller(**settings: Any) -> SimulatedURController:
    c = SimulatedURController(URSimSettings(**{"q0": Q0, **settings}))
    assert c.start_script()
    return c


def _steps(c: SimulatedURController, n: int) -> None:
    for _ in range(n):
        c.step()


def test_speedj_leads_at_the_acceleration_and_all_joints_arrive_together() -> None:
    c = _controller()
    target = np.array([1.0, -0.5, 0.25, 0.0, 0.0, 0.1])
    assert c.speed_j(target, 2.0)
    _steps(c, 125)  # half way: 0.25 s at 2 rad/s^2
    np.testing.assert_allclose(c.qd, target / 2, atol=1e-12)
    _steps(c, 124)
    assert c.qd[0] < 1.0  # one step short
    c.step()  # 250 steps = 0.5 s = 1.0 / 2.0
    np.testing.assert_allclose(c.qd, target, atol=1e-12)
    # the position is the integral of the linear speed: v^2 / (2 a) on the ramp
    assert c.q[0] == pytest.approx(Q0[0] + 1.0**2 / (2 * 2.0), abs=1e-9)
    _steps(c, 100)  # then constant speed
    np.testing.assert_allclose(c.qd, target, atol=1e-12)
    assert c.q[0] == pytest.approx(Q0[0] + 0.25 + 100 * DT * 1.0, abs=1e-9)
    assert c.counters["speedj"] == 1


def test_speedj_refuses_bad_accelerations_and_targets() -> None:
    c = _controller()
    good = [0.1] * 6
    for a in (-1.0, 40.0001, math.nan, math.inf, "1", None):
        assert c.speed_j(good, a) is False  # type: ignore[arg-type]
    for qd in ([math.nan] + [0.0] * 5, [math.inf] * 6, [0.0] * 5, [[0.0] * 6], "fast", None):
        assert c.speed_j(qd, 1.0) is False  # type: ignore[arg-type]
    assert c.speed_j(good, 1.0, t=math.nan) is False
    assert c.counters["refused_speedj"] == 13 and c.counters["speedj"] == 0
    _steps(c, 10)
    assert c.at_rest and c.mode == "idle"
    assert c.speed_j(good, 0.0) and c.speed_j(good, 40.0)  # both ends of [0, 40]


def test_targets_above_the_speed_limit_are_clipped() -> None:
    c = _controller(qd_limit=(1.0, 2.0, 3.15, 3.15, 3.15, 3.15))
    assert c.speed_j([5.0, -5.0, 0, 0, 0, 0], 40.0)
    _steps(c, 50)
    np.testing.assert_allclose(c.qd[:2], [1.0, -2.0])
    assert c.counters["speedj_clipped"] == 1


def test_a_joint_at_its_position_limit_is_clipped_and_stopped() -> None:
    upper = (2.0,) + (2 * math.pi,) * 5
    c = _controller(q0=(1.9, *Q0[1:]), q_upper=upper)
    assert c.speed_j([1.0, 0.5, 0, 0, 0, 0], 40.0)
    _steps(c, 200)  # 0.4 s: joint 0 needs 0.1 s to the limit
    assert c.q[0] == 2.0 and c.qd[0] == 0.0
    assert c.qd[1] == pytest.approx(0.5)  # the others go on
    assert [e.value for e in c.events if e.kind == "joint_limit"] == [0.0]
    assert c.speed_j([-1.0, 0, 0, 0, 0, 0], 40.0)  # away from the limit: free
    _steps(c, 10)
    assert c.q[0] < 2.0 and c.qd[0] < 0.0


def test_speed_stop_brakes_linearly_at_the_leading_deceleration() -> None:
    c = _controller()
    assert c.speed_j([1.0, -0.5, 0, 0, 0, 0], 40.0)
    _steps(c, 20)
    assert c.speed_stop(4.0) and c.mode == "stop"
    _steps(c, 62)  # 0.124 s of the 0.25 s
    np.testing.assert_allclose(c.qd[:2], [1.0 - 4.0 * 0.124, -(1.0 - 4.0 * 0.124) / 2], atol=1e-12)
    _steps(c, 62)
    assert not c.at_rest
    c.step()  # 125 steps = 0.25 s = 1.0 / 4.0
    assert c.at_rest and c.mode == "idle"
    for a in (0.0, -1.0, 41.0, math.nan):
        assert c.speed_stop(a) is False


def test_the_watchdog_trips_and_the_program_stop_brakes() -> None:
    c = _controller()
    assert c.set_watchdog(50.0)  # 0.02 s
    assert c.speed_j([1.0, 0.5, 0, 0, 0, 0], 40.0)
    for _ in range(100):  # kicked every step: keeps running
        c.step()
        assert c.kick_watchdog()
    assert c.running and not c.tripped
    last = c.time
    _steps(c, 10)  # 0.02 s without an input: not yet
    assert c.running
    c.step()  # the first step past 0.02 s
    assert c.tripped and not c.running and c.mode == "program_stop"
    (trip,) = [e for e in c.events if e.kind == "watchdog_trip"]
    assert trip.value == pytest.approx(11 * DT) and trip.t - last == pytest.approx(11 * DT)
    # brakes at the program-stop deceleration: 1.0 rad/s in 0.1 s, the others scaled
    _steps(c, 25)
    np.testing.assert_allclose(c.qd[:2], [0.5, 0.25], atol=1e-12)
    _steps(c, 25)
    assert c.at_rest and c.mode == "idle"
    # every command is refused until a new script starts
    n = c.counters["refused"]
    assert not c.speed_j([0.1] * 6, 1.0)
    assert not c.kick_watchdog() and not c.set_watchdog(50.0)
    assert not c.speed_stop(10.0) and not c.stop_script()
    assert c.counters["refused"] == n + 5
    assert c.start_script() and c.session == 2 and not c.tripped
    assert c.speed_j([0.1] * 6, 1.0)


def test_stop_script_brakes_and_a_moving_arm_cannot_start_a_script() -> None:
    c = _controller()
    assert c.speed_j([0.5] * 6, 40.0)
    _steps(c, 10)
    assert c.stop_script() and not c.running and not c.tripped
    assert not c.start_script()  # still moving
    _steps(c, 25)  # 0.5 rad/s at 10 rad/s^2: 0.05 s
    assert c.at_rest and c.start_script()


def test_settings_are_checked() -> None:
    for kwargs in (
        {"q0": (0.0,) * 5},
        {"q0": (math.nan,) * 6},
        {"q_lower": (1.0,) * 6, "q_upper": (0.5,) * 6, "q0": (0.7,) * 6},
        {"q0": (7.0,) * 6},  # outside the default +-2 pi
        {"step_s": 0.0},
        {"program_stop_deceleration": 0.0},
        {"qd_limit": (0.0,) * 6},
    ):
        with pytest.raises(ConfigError, match=r"ursim\."):
            URSimSettings(**kwargs)


# ============================================================================ datagrams


def test_datagrams_round_trip_and_every_malformation_is_named() -> None:
    data = encode(Msg.SPEEDJ, 7, 3, 12.5, [0.1] * 6 + [2.0, 0.002])
    assert len(data) == HEADER.size + 64
    msg = decode(data, ursim.CLIENT_TYPES)
    assert (msg.kind, msg.seq, msg.session, msg.stamp) == (Msg.SPEEDJ, 7, 3, 12.5)
    assert msg.values == pytest.approx((0.1,) * 6 + (2.0, 0.002))
    head = HEADER.pack(MAGIC, 1, int(Msg.KICK), 1, 1, 1.0)
    cases = {
        b"": "short",
        head[:-1]: "short",
        head + b"\0" * 600: "long",
        b"XYZ" + head[3:]: "magic",
        HEADER.pack(MAGIC, 2, int(Msg.KICK), 1, 1, 1.0): "version",
        HEADER.pack(MAGIC, 1, 200, 1, 1, 1.0): "type",
        HEADER.pack(MAGIC, 1, int(Msg.STATE), 1, 1, 1.0): "direction",
        head + b"\0": "size",
        HEADER.pack(MAGIC, 1, int(Msg.KICK), 1, 1, math.nan): "stamp",
        HEADER.pack(MAGIC, 1, int(Msg.KICK), 1, 1, -1.0): "stamp",
    }
    for bad, reason in cases.items():
        with pytest.raises(DatagramError) as info:
            decode(bad, ursim.CLIENT_TYPES, ursim.MAX_DATAGRAM)
        assert info.value.reason == reason, bad
    with pytest.raises(DatagramError):
        encode(Msg.SPEEDJ, values=[0.0] * 3)
    st = decode(encode(Msg.STATE, 9, 1, 3.0, (*Q0, *([0.0] * 6), 5)), SERVER_TYPES)
    assert ursim.state_from_datagram(st).running and ursim.state_from_datagram(st).armed
    for flags in (8, 255):
        with pytest.raises(DatagramError):
            ursim.state_from_datagram(
                decode(encode(Msg.STATE, 9, 1, 3.0, (*Q0, *([0.0] * 6), flags)), SERVER_TYPES)
            )
    assert set(PAYLOADS) == set(Msg)


def test_the_server_listens_on_loopback_only_unless_allowed() -> None:
    for host in ("10.0.0.2", "0.0.0.0", "::1", "localhost", 127):
        with pytest.raises(ConfigError, match=r"ursim\.host"):
            URSimServer(host=host)  # type: ignore[arg-type]
    for port in (-1, 65536, 1.5, True):
        with pytest.raises(ConfigError, match=r"ursim\.port"):
            URSimServer(port=port)  # type: ignore[arg-type]
    with pytest.raises(ConfigError, match=r"ursim\.host"):
        start_ursim(host="0.0.0.0")
    server = URSimServer(host="127.0.0.2")  # all of 127/8 is loopback
    server.close()


# ============================================================================ the stand-in's host


def test_urrtderobot_refuses_a_host_with_a_port_so_the_stand_in_takes_it_apart() -> None:
    with pytest.raises(ConfigError, match=r"ur\.host"):
        URSettings(host="127.0.0.1:30004")
    assert ursim_rtde.resolve("127.0.0.1:5000") == ("127.0.0.1", 5000)
    assert ursim_rtde.resolve("localhost", 7) == ("127.0.0.1", 7)
    assert ursim_rtde.resolve("127.0.0.1:5000", 6) == ("127.0.0.1", 6)
    for host in ("10.0.0.2", "ur5.local", "127.0.0.1:abc", "127.0.0.1:0", "127.0.0.1:70000"):
        with pytest.raises(URSimError):
            ursim_rtde.resolve(host)


def test_without_a_port_the_stand_in_says_what_to_do(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setattr(ursim, "_stand_in_port", None)
    with pytest.raises(URSimError, match="use_port"):
        RTDEReceiveInterface("127.0.0.1")
    with pytest.raises(RobotConnectionError, match="use_port"):
        URRTDERobot("127.0.0.1", rtde_module=MODULE)
    for port in (0, -1, 70000, "1"):
        with pytest.raises(ConfigError):
            ursim_rtde.use_port(port)  # type: ignore[arg-type]


# ============================================================================ the process


def test_speedj_reaches_its_speed_at_the_commanded_acceleration(
    recv: RTDEReceiveInterface, ctrl: RTDEControlInterface
) -> None:
    target = (1.0, 0.5, -0.25, 0.0, 0.0, 0.0)
    a = 2.0  # 0.5 s to the target
    t_send = time.perf_counter()
    assert ctrl.speedJ(list(target), a, 0.002)
    t_sent = time.perf_counter()
    t_seen = _wait(lambda: recv.latest().qd[0] >= 1.0, 0.5 + 5 * SLACK_S, "the target speed")
    states = [s for _, s in recv.history() if s.stamp > t_send - DT]
    moving = [s for s in states if s.qd[0] > 0.0]
    first = moving[0]
    reached = next(s for s in moving if s.qd[0] >= 1.0)
    # the arm's time: the command acts from the step after it was sent
    assert t_send < first.stamp <= t_sent + 2 * DT + 1e-6
    ramp = reached.stamp - first.stamp + DT
    assert abs(ramp - 1.0 / a) <= DT + 1e-9
    np.testing.assert_allclose(reached.qd, target, atol=1e-9)
    for s0, s1 in itertools.pairwise(moving):  # linear at a, the others in ratio
        if s1.qd[0] < 1.0:
            assert (s1.qd[0] - s0.qd[0]) / (s1.stamp - s0.stamp) == pytest.approx(a, rel=1e-6)
        assert s1.qd[1] == pytest.approx(s1.qd[0] / 2, abs=1e-12)
        assert s1.qd[2] == pytest.approx(-s1.qd[0] / 4, abs=1e-12)
    # what the test process saw
    print(
        f"\nspeedJ 0 -> 1 rad/s at 2 rad/s^2: {ramp:.4f} s of arm time (expected 0.5), "
        f"seen after {t_seen - t_send:.4f} s"
    )
    assert 1.0 / a - DT - 1e-3 <= t_seen - t_send <= 1.0 / a + SLACK_S
    # the ur_rtde side refuses what ur_rtde refuses
    for bad in (-0.1, 40.5, math.nan):
        with pytest.raises(ValueError):
            ctrl.speedJ(list(target), bad)
    with pytest.raises(ValueError):
        ctrl.speedJ([0.0] * 5, 1.0)


def test_speed_stop_returns_once_at_rest(
    recv: RTDEReceiveInterface, ctrl: RTDEControlInterface
) -> None:
    assert ctrl.speedJ([1.0, -0.5, 0, 0, 0, 0], 40.0)
    _wait(lambda: recv.latest().qd[0] >= 1.0, 5 * SLACK_S, "the speed")
    t0 = time.perf_counter()
    assert ctrl.speedStop(4.0) is True  # 0.25 s
    t1 = time.perf_counter()
    assert recv.isConnected() and recv.latest().at_rest  # the state at rest came first
    braking = [s for _, s in recv.history() if s.stamp > t0 and 0.0 < s.qd[0] < 1.0]
    rest = next(s for _, s in recv.history() if s.stamp > t0 and s.at_rest)
    stop_time = rest.stamp - braking[0].stamp + DT
    print(
        f"\nspeedStop(4) from 1 rad/s: {stop_time:.4f} s of arm time (expected 0.25), "
        f"returned after {t1 - t0:.4f} s"
    )
    assert abs(stop_time - 0.25) <= DT + 1e-9
    for s in braking:
        assert s.qd[1] == pytest.approx(-s.qd[0] / 2, abs=1e-12)
    assert 0.25 - 2 * DT <= t1 - t0 <= 0.25 + SLACK_S
    assert ctrl.speedStop(4.0) is True  # at rest already: at once
    assert ctrl.isProgramRunning()


def test_the_watchdog_trips_when_the_kicks_stop_and_the_arm_brakes(
    sim: URSimProcess, recv: RTDEReceiveInterface, ctrl: RTDEControlInterface
) -> None:
    watchdog = 0.05  # 20 Hz: the test process must kick within it on a busy machine
    assert ctrl.setWatchdog(1.0 / watchdog) is True
    assert ctrl.speedJ([1.0, 0.5, 0, 0, 0, 0], 20.0)
    t_last = time.perf_counter()
    end = t_last + 0.2
    while t_last < end:  # kicked every ~2 ms
        assert ctrl.kickWatchdog() is True, "the watchdog tripped while kicked (machine stall?)"
        t_last = time.perf_counter()  # just after the last kick was sent
        time.sleep(0.002)
    _wait(lambda: recv.latest().tripped, watchdog + SLACK_S, "the watchdog")
    t_rest_seen = _wait(lambda: recv.latest().at_rest, 0.1 + SLACK_S, "the arm at rest")
    (trip,) = _events(sim.port, "watchdog_trip")
    after_kick = trip["t"] - t_last
    rest = next(s for _, s in recv.history() if s.stamp > trip["t"] and s.at_rest)
    stop_time = rest.stamp - trip["t"]
    print(
        f"\nwatchdog {watchdog} s: tripped {trip['value']:.4f} s after the last input "
        f"({after_kick:.4f} s after the last kick returned); at rest {stop_time:.4f} s later "
        f"(expected 1.0 / {A_STOP} = 0.1); seen at rest {t_rest_seen - t_last:.4f} s after the "
        "last kick"
    )
    assert watchdog < trip["value"] <= watchdog + DT + 1e-6
    assert watchdog - 1e-3 < after_kick <= watchdog + DT + 1e-6
    assert abs(stop_time - 1.0 / A_STOP) <= DT + 1e-9
    assert rest.stamp - t_last <= watchdog + 1.0 / A_STOP + 2 * DT
    assert t_rest_seen - t_last <= watchdog + 1.0 / A_STOP + SLACK_S
    braking = [s for _, s in recv.history() if trip["t"] < s.stamp <= rest.stamp]
    for s in braking:  # the program stop keeps the ratio too
        assert s.qd[1] == pytest.approx(s.qd[0] / 2, abs=1e-12)


def test_after_a_trip_every_command_is_refused_until_a_new_script(
    sim: URSimProcess, recv: RTDEReceiveInterface, ctrl: RTDEControlInterface
) -> None:
    assert ctrl.setWatchdog(50.0) and ctrl.speedJ([0.3] * 6, 10.0)
    _wait(lambda: recv.latest().tripped, SLACK_S, "the watchdog")  # nobody kicks
    _wait(lambda: recv.latest().at_rest, SLACK_S, "the arm at rest")
    assert ctrl.isProgramRunning() is False
    assert ctrl.speedJ([0.3] * 6, 10.0) is False
    assert ctrl.kickWatchdog() is False
    assert ctrl.setWatchdog(50.0) is False
    assert ctrl.speedStop(10.0) is False
    ctrl.stopScript()  # nothing to stop: no error (ur_rtde's stopScript returns nothing)
    # datagrams of the old session are refused by the controller itself
    before = request_stats(sim.port)["controller"].get("refused", 0)
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as raw:
        for kind, values in ((Msg.SPEEDJ, [0.3] * 6 + [10.0, 0.0]), (Msg.KICK, [])):
            raw.sendto(encode(kind, 1, ctrl.session, 0.0, values), ("127.0.0.1", sim.port))
    time.sleep(0.05)
    assert request_stats(sim.port)["controller"]["refused"] == before + 2
    assert recv.latest().at_rest
    # a new control interface uploads the script again
    again = RTDEControlInterface("127.0.0.1")
    try:
        assert again.session == ctrl.session + 1 and again.isProgramRunning()
        _wait(lambda: not recv.latest().tripped, SLACK_S, "the state of the new script")
        assert again.speedJ([0.1] * 6, 10.0) is True
        assert ctrl.speedJ([0.3] * 6, 10.0) is False  # the old one stays refused
        _wait(lambda: recv.latest().qd[0] > 0.05, SLACK_S, "the new script moving the arm")
        assert again.speedStop(10.0) is True
    finally:
        again.disconnect()


CHILD = r"""
import sys, time
import numpy as np
from hrcsafe.io import ursim_rtde
from hrcsafe.io.ur_rtde import URRTDERobot, URSettings

port, watchdog, speed = int(sys.argv[1]), float(sys.argv[2]), float(sys.argv[3])
ursim_rtde.use_port(port)
robot = URRTDERobot(
    "127.0.0.1", URSettings(period=0.004, watchdog_time=watchdog), rtde_module=sys.argv[4]
)
said = False
t_next = time.perf_counter()
end = t_next + 20.0
while time.perf_counter() < end:
    qd = robot.state().qd
    qdd = np.zeros(6)
    qdd[0] = np.clip((speed - qd[0]) / 0.05, -5.0, 5.0)
    qdd[1] = -qdd[0] / 2
    robot.command(qdd)
    if not said and abs(qd[0] - speed) < 0.02:
        print("moving", flush=True)
        said = True
    t_next += 0.004
    time.sleep(max(0.0, t_next - time.perf_counter()))
"""


def test_killing_the_process_that_drives_urrtderobot_stops_the_arm(
    sim: URSimProcess, recv: RTDEReceiveInterface
) -> None:
    watchdog, speed = 0.1, 1.0
    child = subprocess.Popen(
        [sys.executable, "-c", CHILD, str(sim.port), str(watchdog), str(speed), MODULE],
        stdin=subprocess.DEVNULL,
        stdout=subprocess.PIPE,
    )
    try:
        assert child.stdout is not None
        ready, _, _ = select.select([child.stdout], [], [], 10.0)
        assert ready and child.stdout.readline() == b"moving\n", "the child did not get moving"
        assert child.poll() is None and recv.latest().running
        time.sleep(0.05)
        t_kill = time.perf_counter()
        os.kill(child.pid, signal.SIGKILL)
        child.wait(5.0)
        t_dead = time.perf_counter()  # no kick after this
    finally:
        if child.poll() is None:
            child.kill()
            child.wait()
        if child.stdout is not None:
            child.stdout.close()
    assert child.returncode == -signal.SIGKILL
    _wait(lambda: recv.latest().tripped, watchdog + SLACK_S, "the watchdog")
    t_rest_seen = _wait(lambda: recv.latest().at_rest, speed / A_STOP + SLACK_S, "rest")
    (trip,) = _events(sim.port, "watchdog_trip")
    rest = next(s for _, s in recv.history() if s.stamp > trip["t"] and s.at_rest)
    at_trip = max((s for _, s in recv.history() if s.stamp <= trip["t"]), key=lambda s: s.stamp)
    print(
        f"\nchild killed: watchdog {watchdog} s tripped {trip['value']:.4f} s after the last "
        f"kick, {trip['t'] - t_kill:.4f} s after the SIGKILL; at rest {rest.stamp - trip['t']:.4f}"
        f" s after the trip (from {at_trip.qd[0]:.3f} rad/s at {A_STOP} rad/s^2), "
        f"{rest.stamp - t_kill:.4f} s after the kill; seen {t_rest_seen - t_kill:.4f} s after"
    )
    assert watchdog < trip["value"] <= watchdog + DT + 1e-6
    assert trip["t"] <= t_dead + watchdog + DT + 1e-6  # the last kick came before the death
    assert abs(at_trip.qd[0] - speed) < 0.05
    stop_time = watchdog + speed / A_STOP
    assert rest.stamp - t_dead <= stop_time + 3 * DT
    assert t_rest_seen - t_kill <= stop_time + SLACK_S
    moved = rest.q[0] - at_trip.q[0]
    assert 0.0 < moved <= at_trip.qd[0] ** 2 / (2 * A_STOP) + at_trip.qd[0] * 2 * DT


# ============================================================================ URRTDERobot


def test_urrtderobot_end_to_end(sim: URSimProcess, recv: RTDEReceiveInterface) -> None:
    settings = URSettings(period=0.004, watchdog_time=0.2)
    robot = URRTDERobot(sim.host, settings, rtde_module=MODULE)
    s = robot.state()
    np.testing.assert_allclose(s.q, Q0)
    np.testing.assert_allclose(s.qd, 0.0)
    qdd = np.array([2.0, -1.0, 0.0, 0.0, 0.5, 0.0])
    t_next = time.perf_counter()
    for _ in range(50):
        robot.command(qdd)
        t_next += settings.period
        time.sleep(max(0.0, t_next - time.perf_counter()))
    qd = robot.state().qd
    assert 0.05 < qd[0] <= 50 * 2.0 * settings.period + 1e-9
    np.testing.assert_allclose(qd[[1, 4]], [-qd[0] / 2, qd[0] / 4], atol=1e-9)
    assert robot.state().q[0] > Q0[0]
    t0 = time.perf_counter()
    robot.stop()  # real time: braking at 10 rad/s^2 while the loop goes on polling
    _wait(lambda: bool(np.all(robot.state().qd == 0.0)), qd[0] / 10.0 + SLACK_S, "rest")
    assert time.perf_counter() - t0 <= qd[0] / 10.0 + SLACK_S
    assert recv.latest().running and not recv.latest().tripped
    robot.close()
    _wait(lambda: not recv.latest().running, SLACK_S, "the script to stop")
    assert not recv.latest().tripped and recv.latest().at_rest
    with pytest.raises(RobotConnectionError):
        robot.command(qdd)
    assert _events(sim.port, "program_stop")[-1]["detail"] == "stopScript"


def test_stop_brakes_in_real_time_and_close_ends_the_program(
    sim: URSimProcess, recv: RTDEReceiveInterface
) -> None:
    # braking from 1 rad/s at 2 rad/s^2 takes 0.5 s, longer than the 0.2 s watchdog: stop()
    # (speedJ to rest) keeps the program running while the loop polls; close() (speedStop,
    # not real-time, nothing kicks while it waits, as in ur_rtde) ends it, the arm at rest
    settings = URSettings(period=0.004, watchdog_time=0.2, stop_deceleration=2.0)
    robot = URRTDERobot("127.0.0.1", settings, rtde_module=MODULE)

    def spin_up() -> None:
        t_end = time.perf_counter() + 3.0
        while robot.state().qd[0] < 0.95 and time.perf_counter() < t_end:
            robot.command(np.array([10.0, 0, 0, 0, 0, 0]))
            time.sleep(settings.period)
        assert robot.state().qd[0] >= 0.95

    spin_up()
    robot.stop()
    t_end = time.perf_counter() + 0.5 + SLACK_S
    while robot.state().qd[0] > 0.0 and time.perf_counter() < t_end:
        time.sleep(settings.period)
    assert robot.state().qd[0] == 0.0
    assert recv.latest().running and not recv.latest().tripped
    assert not _events(sim.port, "watchdog_trip")
    spin_up()
    with pytest.raises(RobotConnectionError, match="speedStop"):
        robot.close()
    _wait(lambda: recv.latest().at_rest, SLACK_S, "the arm at rest")
    (trip,) = _events(sim.port, "watchdog_trip")
    assert 0.2 < trip["value"] <= 0.2 + DT + 1e-6
    with pytest.raises(RobotConnectionError):
        robot.state()  # latched


def test_a_dead_controller_is_a_lost_connection(sim: URSimProcess) -> None:
    robot = URRTDERobot("127.0.0.1", URSettings(watchdog_time=0.2), rtde_module=MODULE)
    recv = RTDEReceiveInterface("127.0.0.1")
    robot.state()
    assert sim.close() == 0
    _wait(lambda: not recv.isConnected(), 0.1 + SLACK_S, "isConnected() to turn False")
    # the robot's own interface may have read its last state up to a thread period later
    time.sleep(THREAD_PERIOD_S)
    with pytest.raises(RobotConnectionError, match="lost its connection"):
        robot.state()
    recv.disconnect()
    t0 = time.perf_counter()
    with pytest.raises(URSimError, match="lost"):
        RTDEControlInterface("127.0.0.1", timeout_s=2.0)
    assert time.perf_counter() - t0 < 2.0


# ============================================================================ robustness


def test_bad_datagrams_are_ignored_and_counted(
    sim: URSimProcess, recv: RTDEReceiveInterface, ctrl: RTDEControlInterface
) -> None:
    rng = np.random.default_rng(7)
    head = HEADER.pack(MAGIC, 1, int(Msg.KICK), 1, 1, 0.0)
    bad = [
        b"",
        b"x",
        head[:-1],
        head + b"\0",
        head + b"\0" * 1000,
        b"XYZ" + head[3:],
        HEADER.pack(MAGIC, 9, int(Msg.KICK), 1, 1, 0.0),
        HEADER.pack(MAGIC, 1, 99, 1, 1, 0.0),
        HEADER.pack(MAGIC, 1, int(Msg.ACK), 1, 1, 0.0) + b"\0" * 5,
        HEADER.pack(MAGIC, 1, int(Msg.KICK), 1, 1, math.inf),
        HEADER.pack(MAGIC, 1, int(Msg.SPEEDJ), 1, 1, 0.0) + b"\0" * 63,
        *(rng.bytes(int(n)) for n in rng.integers(0, 700, 300)),
    ]
    # well formed but with bad values: refused by the controller
    nan_speedj = [math.nan] + [0.0] * 5 + [1.0, 0.0]
    refused = [
        encode(Msg.SPEEDJ, 1, ctrl.session, 0.0, nan_speedj),
        encode(Msg.SPEEDJ, 1, ctrl.session, 0.0, [1e308] * 6 + [math.nan, 0.0]),
        encode(Msg.SET_WATCHDOG, 1, ctrl.session, 0.0, [math.nan]),
        encode(Msg.SPEEDSTOP, 1, ctrl.session, 0.0, [-1.0]),
        encode(Msg.SPEEDJ, 1, ctrl.session + 5, 0.0, [0.1] * 6 + [1.0, 0.0]),
    ]
    before = request_stats(sim.port)
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as raw:
        for data in bad + refused:
            raw.sendto(data, ("127.0.0.1", sim.port))
            time.sleep(0.0002)
    time.sleep(0.1)
    after = request_stats(sim.port)
    assert after["server"]["bad_datagrams"] - before["server"].get("bad_datagrams", 0) == len(bad)
    assert after["controller"]["refused"] - before["controller"].get("refused", 0) == len(refused)
    print(
        f"\nbad datagrams by reason: { {k: v for k, v in after['server'].items() if 'bad_' in k} }"
    )
    # the controller did not move and still works
    assert recv.isConnected() and recv.latest().at_rest and recv.latest().running
    assert ctrl.speedJ([0.2] + [0.0] * 5, 10.0)
    _wait(lambda: recv.latest().qd[0] >= 0.2, SLACK_S, "the arm to move")
    assert ctrl.speedStop(10.0)


def test_the_stand_in_drops_bad_datagrams_from_the_controller_side() -> None:
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as fake:
        fake.bind(("127.0.0.1", 0))
        fake.settimeout(2.0)
        port = fake.getsockname()[1]
        link = ursim_rtde.Link("127.0.0.1", port, "test-link")
        try:
            _, client = fake.recvfrom(100)  # its SUBSCRIBE
            nan_state = (*Q0, math.nan, *([0.0] * 5), 1)
            for data in (
                b"junk",
                encode(Msg.STATE, 1, 1, 1.0, nan_state),
                encode(Msg.START, 1, 1, 1.0),
            ):
                fake.sendto(data, client)
            fake.sendto(encode(Msg.STATE, 2, 1, 2.0, (*Q0, *([0.0] * 6), 1)), client)
            _wait(lambda: link.state() is not None, 2.0, "the good state")
            assert link.bad_datagrams == 3
            state = link.state()
            assert isinstance(state, URSimState) and state.q == Q0 and state.running
        finally:
            link.close()


def test_the_process_exits_cleanly_on_sigint_and_sigterm() -> None:
    for sig in (signal.SIGINT, signal.SIGTERM):
        proc = start_ursim(make_default=False)
        try:
            request_stats(proc.port)  # it answers
            proc.send_signal(sig)
            assert proc.wait(5.0) == 0
        finally:
            proc.close()


def test_start_ursim_reports_a_process_that_does_not_get_ready(sim: URSimProcess) -> None:
    with pytest.raises(RobotConnectionError, match="exited with status 2"):
        start_ursim(port=sim.port, make_default=False)  # the port is taken
    with pytest.raises(RobotConnectionError, match="did not report ready"):
        start_ursim(timeout_s=1e-4, make_default=False)
    with pytest.raises(ConfigError, match=r"ursim\.q0"):
        start_ursim(q0=[0.0] * 5)
    with pytest.raises(ConfigError, match=r"ursim\.timeout_s"):
        start_ursim(timeout_s=math.nan)
    bad_args = [sys.executable, "-m", "hrcsafe.io.ursim", "--q0=1,2,nan,4,5,6"]
    out = subprocess.run(bad_args, capture_output=True, text=True, timeout=30, check=False)
    assert out.returncode == 2 and "ursim.q0" in out.stderr and out.stdout == ""


def test_start_ursim_takes_the_arm_of_a_robot_model_as_arrays() -> None:
    lower, upper = np.full(6, -3.0), np.full(6, 3.0)
    with start_ursim(
        q0=np.array(Q0),
        q_lower=lower,
        q_upper=upper,
        qd_limit=np.full(6, 2.0),
        program_stop_deceleration=20.0,
    ) as proc:
        assert ursim.default_port() == proc.port and proc.host == "127.0.0.1"
        recv = RTDEReceiveInterface(proc.host)
        try:
            np.testing.assert_allclose(recv.getActualQ(), Q0)
            assert recv.getActualQd() == [0.0] * 6 and recv.isConnected()
        finally:
            recv.disconnect()
    assert proc.returncode == 0


def test_errors_are_hrcsafe_errors() -> None:
    assert issubclass(URSimError, HrcsafeError)
    assert not issubclass(URSimError, RobotConnectionError)  # the adapter must stop on it
    assert issubclass(DatagramError, URSimError)
