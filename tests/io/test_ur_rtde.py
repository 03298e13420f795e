"""The UR adapter against a stand-in of ur_rtde's two interfaces.

The stand-in records every call it gets (in order, in ``fake.calls``), answers what
``fake.state`` holds, and raises ``fake.raises[name]`` or returns ``fake.returns[name]`` for the
method ``name`` when set (ur_rtde's methods return ``True``, ``False`` when refused).
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

import hrcsafe.io.ur_rtde as ur_rtde_module
from hrcsafe.errors import ConfigError, HrcsafeError, RobotConnectionError
from hrcsafe.io.ur_rtde import URRTDERobot, URSettings

HOST = "10.0.0.2"
QD0 = [0.5, 0.0, 0.0, 0.0, 0.0, -0.5]


@dataclass
class FakeRTDE:
    calls: list[tuple[Any, ...]] = field(default_factory=list)
    state: dict[str, Any] = field(default_factory=dict)
    raises: dict[str, BaseException] = field(default_factory=dict)
    returns: dict[str, Any] = field(default_factory=dict)

    def reset(self, q: Any = None, qd: Any = None) -> None:
        self.calls.clear()
        self.raises.clear()
        self.returns.clear()
        self.state.update(q=[0.0] * 6 if q is None else q, qd=list(QD0) if qd is None else qd)
        self.state["connected"] = True

    def call(self, name: str, *args: Any) -> Any:
        self.calls.append((name, *args))
        if name in self.raises:
            raise self.raises[name]
        return self.returns.get(name, True)

    def names(self) -> list[str]:
        return [c[0] for c in self.calls]

    def of(self, name: str) -> list[tuple[Any, ...]]:
        return [c for c in self.calls if c[0] == name]


@pytest.fixture
def fake(install_rtde: Callable[[str, type, type], None]) -> FakeRTDE:
    f = FakeRTDE()
    f.reset()

    class Control:
        def __init__(self, host: str) -> None:
            f.call("connect_control", host)

        def setWatchdog(self, min_frequency: float = 10.0) -> Any:
            return f.call("setWatchdog", min_frequency)

        def kickWatchdog(self) -> Any:
            return f.call("kickWatchdog")

        def speedJ(self, qd: Any, acceleration: float = 0.5, time: float = 0.0) -> Any:
            return f.call("speedJ", list(qd), acceleration, time)

        def speedStop(self, a: float = 10.0) -> Any:
            return f.call("speedStop", a)

        def stopScript(self) -> Any:
            return f.call("stopScript")

    class Receive:
        def __init__(self, host: str) -> None:
            f.call("connect_receive", host)

        def isConnected(self) -> Any:
            f.call("isConnected")
            return f.state["connected"]

        def getActualQ(self) -> Any:
            f.call("getActualQ")
            return f.state["q"]

        def getActualQd(self) -> Any:
            f.call("getActualQd")
            return f.state["qd"]

    install_rtde("fakeur", Control, Receive)
    return f


def _robot(**settings: Any) -> URRTDERobot:
    return URRTDERobot(HOST, URSettings(**settings), rtde_module="fakeur")


def _last_speedj(fake: FakeRTDE) -> tuple[list[float], float, float]:
    _, target, acc, t = fake.of("speedJ")[-1]
    return target, acc, t


def _stopped_after_failure(fake: FakeRTDE, start: int = 0) -> bool:
    """A ``speedStop`` came after the last ``speedJ`` (from ``start`` on)."""
    names = fake.names()[start:]
    if "speedStop" not in names:
        return False
    last_stop = len(names) - 1 - names[::-1].index("speedStop")
    return "speedJ" not in names[last_stop:]


# ----------------------------------------------------------------------------- 1. settings

GOOD = URSettings()

#: Invalid values of every field: NaN, inf, 0, negative, huge, wrong types.
NUMBER_BAD = [math.nan, math.inf, -math.inf, 0.0, -1.0, -5.0, 1e9, "1", None, True, [0.01]]
BAD_VALUES: list[tuple[str, Any]] = [
    *(("period", v) for v in [*NUMBER_BAD, 0.001, 0.2]),
    *(("acceleration_cap", v) for v in [*NUMBER_BAD, 1e308, 41.0]),
    *(("stop_deceleration", v) for v in [*NUMBER_BAD, 1.0, 41.0]),
    *(("watchdog_time", v) for v in [*NUMBER_BAD, 0.001, 1.0]),
    *(
        ("qd_limit", v)
        for v in [
            (math.nan,) * 6,
            (3.15,) * 5 + (math.inf,),
            (0.0,) * 6,
            (-1.0,) * 6,
            (1e9,) * 6,
            (3.15,) * 5 + (7.0,),
            (3.15,) * 5,
            (3.15,) * 7,
            3.15,
            "3.15",
            None,
            ("a",) * 6,
        ]
    ),
    *(
        ("host", v)
        for v in [
            math.nan,
            math.inf,
            1.0,
            None,
            ["10.0.0.2"],
            "no host!",
            "a..b",
            "robot\n",
            "-ur5",
        ]
    ),
]


@pytest.mark.parametrize(("name", "value"), BAD_VALUES)
def test_every_bad_setting_is_refused_with_its_key(name: str, value: Any) -> None:
    with pytest.raises(ConfigError) as info:
        URSettings(**{name: value})
    assert info.value.key == f"ur.{name}"
    assert f"ur.{name}" in str(info.value)


@pytest.mark.parametrize(("name", "value"), BAD_VALUES)
def test_the_adapter_refuses_bad_settings_before_connecting(name: str, value: Any) -> None:
    # no stand-in installed: a valid setting would fail on the missing library instead
    with pytest.raises(ConfigError, match=rf"ur\.{name}"):
        URRTDERobot(HOST, {name: value}, rtde_module="no_such_module_here")


def test_settings_defaults_and_rules_between_fields() -> None:
    assert GOOD.period == 0.002 and GOOD.qd_limit == (3.15,) * 6
    assert GOOD.acceleration_cap == 40.0 and GOOD.stop_deceleration == 10.0
    assert GOOD.watchdog_frequency == pytest.approx(50.0)
    with pytest.raises(ConfigError, match=r"ur\.stop_deceleration"):
        URSettings(acceleration_cap=5.0, stop_deceleration=10.0)
    with pytest.raises(ConfigError, match=r"ur\.watchdog_time"):
        URSettings(period=0.01, watchdog_time=0.015)
    assert URSettings(period=0.1, watchdog_time=0.2).watchdog_time == 0.2
    for host in ("10.0.0.2", "ur5-cell.local", "::1", "robot"):
        assert URSettings(host=host).host == host


def test_the_host_is_required_and_checked(fake: FakeRTDE) -> None:
    with pytest.raises(ConfigError, match=r"ur\.host"):
        URRTDERobot("", rtde_module="fakeur")
    with pytest.raises(ConfigError, match=r"ur\.host"):
        URRTDERobot(float("nan"), rtde_module="fakeur")  # type: ignore[arg-type]
    with pytest.raises(ConfigError, match=r"ur\.host"):
        URRTDERobot("bad host", rtde_module="fakeur")
    with pytest.raises(ConfigError, match=r"^setting 'ur'"):
        URRTDERobot(HOST, settings=42, rtde_module="fakeur")  # type: ignore[arg-type]
    assert fake.calls == []
    robot = URRTDERobot("", URSettings(host="192.168.1.5"), rtde_module="fakeur")
    assert robot.settings.host == "192.168.1.5"
    assert ("connect_control", "192.168.1.5") in fake.calls


def test_the_old_unchecked_values_are_refused() -> None:
    for kwargs in (
        {"qd_limit": (math.nan,) * 6},
        {"qd_limit": (-1.0,) * 6},
        {"qd_limit": (1e9,) * 6},
        {"stop_deceleration": math.nan},
        {"stop_deceleration": 0.0},
        {"stop_deceleration": -5.0},
        {"period": math.inf},
    ):
        with pytest.raises(ConfigError):
            URSettings(**kwargs)


# ----------------------------------------------------------------------------- 2. watchdog


def test_the_watchdog_is_armed_at_construction(fake: FakeRTDE) -> None:
    _robot(watchdog_time=0.05)
    names = fake.names()
    assert names[:3] == ["connect_control", "connect_receive", "setWatchdog"]
    assert fake.of("setWatchdog") == [("setWatchdog", pytest.approx(20.0))]
    assert names[3] == "kickWatchdog"  # kicked at once
    assert "speedJ" not in names


class _Clock:
    """``time`` for the adapter: ``perf_counter`` returns ``t`` [s], moved by the test."""

    def __init__(self) -> None:
        self.t = 100.0

    def perf_counter(self) -> float:
        return self.t


def test_the_watchdog_gets_an_input_within_a_quarter_of_its_time(
    fake: FakeRTDE, monkeypatch: pytest.MonkeyPatch
) -> None:
    clock = _Clock()
    monkeypatch.setattr(ur_rtde_module, "time", clock)
    robot = _robot(watchdog_time=0.02)
    fake.calls.clear()
    # a loop that commands at every period: every speedJ is an input, no kicks besides, and
    # the command reads the state without kicking either
    for k in range(20):
        clock.t += 0.002
        robot.state()
        robot.command(np.full(6, 0.1 * k))
        assert fake.names()[-2:] == ["getActualQd", "speedJ"]
    assert len(fake.of("speedJ")) == 20 and not fake.of("kickWatchdog")
    # a loop that polls without commanding (after a stop, itself an input): a kick as soon as
    # the last input is a quarter of the watchdog time old
    robot.stop()
    inputs = [clock.t]
    for _ in range(60):
        clock.t += 0.001
        n = len(fake.calls)
        robot.state()
        if "kickWatchdog" in fake.names()[n:]:
            inputs.append(clock.t)
    gaps = np.diff(inputs)
    assert len(inputs) >= 11
    assert gaps.max() <= 0.25 * 0.02 + 0.001 + 1e-12
    assert gaps.min() >= 0.25 * 0.02 - 1e-12  # no kick while the last input is recent


def test_a_refused_watchdog_stops_and_raises(fake: FakeRTDE) -> None:
    fake.returns["setWatchdog"] = False
    with pytest.raises(RobotConnectionError, match="setWatchdog"):
        _robot()
    assert fake.names()[-1] == "speedStop"


def test_a_failing_watchdog_at_construction_stops_and_raises(fake: FakeRTDE) -> None:
    boom = RuntimeError("RTDE connection lost")
    fake.raises["setWatchdog"] = boom
    with pytest.raises(RobotConnectionError) as info:
        _robot()
    assert info.value.__cause__ is boom
    assert fake.names()[-1] == "speedStop"


# ----------------------------------------------------------------------------- 3. exceptions


@pytest.mark.parametrize("method", ["isConnected", "getActualQ", "getActualQd"])
@pytest.mark.parametrize("call", ["state", "command"])
def test_an_exception_in_a_state_poll_stops_the_arm(fake: FakeRTDE, method: str, call: str) -> None:
    robot = _robot()
    boom = RuntimeError(f"{method} broke")
    fake.raises[method] = boom
    n = len(fake.calls)
    with pytest.raises(HrcsafeError) as info:
        robot.state() if call == "state" else robot.command(np.zeros(6))
    assert isinstance(info.value, RobotConnectionError)
    assert info.value.__cause__ is boom
    assert fake.names()[-1] == "speedStop"
    assert fake.calls[-1] == ("speedStop", 10.0)
    assert not fake.of("speedJ")
    assert _stopped_after_failure(fake, n)


@pytest.mark.parametrize("failure", ["raises", "refuses"])
def test_a_failing_kick_in_a_state_poll_stops_the_arm(
    fake: FakeRTDE, monkeypatch: pytest.MonkeyPatch, failure: str
) -> None:
    clock = _Clock()
    monkeypatch.setattr(ur_rtde_module, "time", clock)
    robot = _robot(watchdog_time=0.02)
    clock.t += 0.006  # the kick is due (the last input 6 ms old)
    boom = RuntimeError("kickWatchdog broke")
    if failure == "raises":
        fake.raises["kickWatchdog"] = boom
    else:
        fake.returns["kickWatchdog"] = False
    n = len(fake.calls)
    with pytest.raises(RobotConnectionError, match="kickWatchdog") as info:
        robot.state()
    if failure == "raises":
        assert info.value.__cause__ is boom
    assert fake.calls[-1] == ("speedStop", 10.0)
    assert _stopped_after_failure(fake, n)


def test_an_exception_in_speedj_stops_the_arm(fake: FakeRTDE) -> None:
    robot = _robot()
    boom = ValueError("The value is not within [0;40]")
    fake.raises["speedJ"] = boom
    with pytest.raises(RobotConnectionError, match="speedJ") as info:
        robot.command(np.zeros(6))
    assert info.value.__cause__ is boom
    assert fake.names()[-2:] == ["speedJ", "speedStop"]


def test_a_refused_command_stops_the_arm(fake: FakeRTDE) -> None:
    robot = _robot()
    fake.returns["speedJ"] = False
    with pytest.raises(RobotConnectionError, match="speedJ was refused"):
        robot.command(np.zeros(6))
    assert fake.names()[-1] == "speedStop"


def test_a_lost_connection_stops_the_arm(fake: FakeRTDE) -> None:
    robot = _robot()
    fake.state["connected"] = False
    with pytest.raises(RobotConnectionError, match="lost its connection"):
        robot.state()
    assert fake.names()[-1] == "speedStop"


@pytest.mark.parametrize(
    ("q", "qd"),
    [
        ([0.0] * 5, QD0),
        ([0.0] * 6, [math.nan] * 6),
        ([math.inf] + [0.0] * 5, QD0),
        ([0.0] * 6, [*QD0, 0.0]),
        ([[0.0] * 6], QD0),
        (None, QD0),
        (["a"] * 6, QD0),
        ([0.0] * 6, [[0.0], [1.0, 2.0]]),
    ],
)
def test_a_bad_state_stops_the_arm(fake: FakeRTDE, q: Any, qd: Any) -> None:
    robot = _robot()
    fake.state.update(q=q, qd=qd)
    with pytest.raises(RobotConnectionError, match="invalid joint state"):
        robot.state()
    assert fake.names()[-1] == "speedStop"


def test_a_failing_stop_while_failing_still_raises_the_first_error(fake: FakeRTDE) -> None:
    robot = _robot()
    boom = RuntimeError("receive thread died")
    fake.raises["getActualQ"] = boom
    fake.raises["speedStop"] = RuntimeError("socket closed")
    with pytest.raises(RobotConnectionError, match="stopping the arm failed too") as info:
        robot.state()
    assert info.value.__cause__ is boom


def test_a_failure_is_latched(fake: FakeRTDE) -> None:
    robot = _robot()
    fake.raises["getActualQd"] = RuntimeError("glitch")
    with pytest.raises(RobotConnectionError):
        robot.command(np.zeros(6))
    fake.raises.clear()  # the cause went away: the adapter still refuses to move the arm
    n = len(fake.calls)
    for call in (robot.state, lambda: robot.command(np.zeros(6))):
        with pytest.raises(RobotConnectionError, match="earlier failure"):
            call()
    assert fake.names()[n:] == ["speedStop", "speedStop"]  # no speedJ, no kick


def test_an_interrupt_stops_the_arm_and_goes_through(fake: FakeRTDE) -> None:
    robot = _robot()
    fake.raises["speedJ"] = KeyboardInterrupt()
    with pytest.raises(KeyboardInterrupt):
        robot.command(np.zeros(6))
    assert fake.names()[-1] == "speedStop"


def test_stop_brakes_with_a_real_time_speedj_and_raises_when_ur_rtde_fails(
    fake: FakeRTDE,
) -> None:
    robot = _robot(stop_deceleration=12.0, period=0.004)
    robot.stop()
    # not speedStop, which blocks for the whole stop while nothing kicks the watchdog
    assert fake.calls[-1] == ("speedJ", [0.0] * 6, 12.0, 0.004)
    robot.state()  # the loop goes on
    fake.returns["speedJ"] = False
    with pytest.raises(RobotConnectionError, match="refused"):
        robot.stop()
    assert fake.names()[-1] == "speedStop"  # the failure's own stop
    robot2 = _robot()
    boom = RuntimeError("x")
    fake.returns.clear()
    fake.raises["speedJ"] = boom
    with pytest.raises(RobotConnectionError) as info:
        robot2.stop()
    assert info.value.__cause__ is boom
    with pytest.raises(RobotConnectionError, match="earlier failure"):
        robot2.stop()  # latched


def test_close_stops_the_arm_then_the_script(fake: FakeRTDE) -> None:
    robot = _robot(stop_deceleration=20.0)
    fake.calls.clear()
    robot.close()
    assert fake.calls == [("speedStop", 20.0), ("stopScript",)]
    with pytest.raises(RobotConnectionError):
        robot.command(np.zeros(6))


def test_close_stops_the_script_even_when_the_stop_fails(fake: FakeRTDE) -> None:
    robot = _robot()
    fake.calls.clear()
    fake.raises["speedStop"] = RuntimeError("socket closed")
    with pytest.raises(RobotConnectionError, match="closing"):
        robot.close()
    assert fake.names() == ["speedStop", "stopScript"]


def test_missing_library_is_explained() -> None:
    with pytest.raises(HrcsafeError, match="ur_rtde"):
        URRTDERobot(HOST, rtde_module="no_such_module_here")


# ----------------------------------------------------------------------------- 4. commands


def test_commands_become_speedj_velocity_targets(fake: FakeRTDE) -> None:
    robot = _robot(period=0.002)
    s = robot.state()
    np.testing.assert_allclose(s.qd, QD0)
    robot.command(np.array([10.0, 0, 0, 0, 0, -5.0]))
    target, acc, t = _last_speedj(fake)
    assert t == 0.002 and acc == pytest.approx(10.0)
    np.testing.assert_allclose(target, [0.52, 0, 0, 0, 0, -0.51])


def test_an_accelerating_command_keeps_its_acceleration(fake: FakeRTDE) -> None:
    robot = _robot()
    robot.command(np.array([1.0, 0, 0, 0, 0, -2.0]))  # both moving joints speed up
    target, acc, _ = _last_speedj(fake)
    assert acc == pytest.approx(2.0)
    np.testing.assert_allclose(target, [0.502, 0, 0, 0, 0, -0.504])
    fake.state["qd"] = [0.0] * 6  # from rest
    robot.command(np.array([0, 3.0, 0, 0, 0, 0]))
    assert _last_speedj(fake)[1] == pytest.approx(3.0)


@pytest.mark.parametrize(
    ("qdd", "expected"),
    [
        ([0.0] * 6, 10.0),  # hold while moving: brakes to the measured speed at once
        ([-1.0, 0, 0, 0, 0, 1.0], 10.0),  # opposing, gently
        ([-1.0, 0, 0, 0, 0, -1.0], 10.0),  # one joint speeds up, the other brakes
        ([1e-9, 0, 0, 0, 0, 1e-9], 10.0),  # a tiny floor would never slow the arm down
        ([-30.0, 0, 0, 0, 0, 30.0], 30.0),  # harder braking than the floor: kept
        ([-1e308, 0, 0, 0, 0, 0], 40.0),  # capped
    ],
)
def test_zero_and_opposing_accelerations_brake(
    fake: FakeRTDE, qdd: list[float], expected: float
) -> None:
    robot = _robot()
    robot.command(np.array(qdd))
    target, acc, _ = _last_speedj(fake)
    assert acc == pytest.approx(expected)
    assert all(abs(v) <= 3.15 for v in target)


def test_holding_still_at_rest_uses_the_braking_deceleration(fake: FakeRTDE) -> None:
    fake.state["qd"] = [0.0] * 6
    robot = _robot(stop_deceleration=15.0)
    robot.command(np.zeros(6))
    target, acc, _ = _last_speedj(fake)
    assert target == [0.0] * 6 and acc == 15.0


def test_targets_are_clipped_and_the_acceleration_capped(fake: FakeRTDE) -> None:
    limits = (3.15, 3.15, 3.15, 2.0, 2.0, 1.0)
    robot = _robot(qd_limit=limits, acceleration_cap=20.0, stop_deceleration=5.0, period=0.01)
    fake.state["qd"] = [3.14, 0, 0, 1.99, -1.99, 0.95]
    robot.command(np.array([1e308, 100.0, -100.0, 5.0, -5.0, 1e300]))
    target, acc, t = _last_speedj(fake)
    assert acc == 20.0 and t == 0.01
    np.testing.assert_allclose(target, [3.15, 0.2, -0.2, 2.0, -2.0, 1.0])
    fake.state["qd"] = [3.3, 0, 0, 0, 0, 0]  # measured above the limit: brought back
    robot.command(np.array([1.0, 0, 0, 0, 0, 0]))
    target, acc, _ = _last_speedj(fake)
    assert target[0] == 3.15 and acc == 5.0


@pytest.mark.parametrize(
    "qdd",
    [
        [math.nan, 0, 0, 0, 0, 0],
        [math.inf, 0, 0, 0, 0, 0],
        [0.0] * 5,
        [[0.0] * 6],
        "fast",
        None,
        [0.0, 0.0, 0.0, 0.0, 0.0, "x"],
    ],
)
def test_bad_commands_stop_the_robot(fake: FakeRTDE, qdd: Any) -> None:
    robot = _robot()
    with pytest.raises(RobotConnectionError, match="non-finite or mis-shaped"):
        robot.command(qdd)
    assert fake.names()[-1] == "speedStop"
    assert not fake.of("speedJ")


# ----------------------------------------------------------------------------- property

_SPECIAL = st.sampled_from([math.nan, math.inf, -math.inf, 1e308, -1e308, 0.0, -0.0, 5e-324])
_NUMBER = st.one_of(
    _SPECIAL,
    st.floats(allow_nan=True, allow_infinity=True),
    st.floats(-50.0, 50.0),
)
_VECTOR = st.one_of(
    st.lists(_NUMBER, min_size=6, max_size=6),
    st.lists(st.floats(-5.0, 5.0), min_size=6, max_size=6),
    st.lists(_NUMBER, min_size=0, max_size=8),
    st.lists(st.lists(st.floats(-1.0, 1.0), min_size=6, max_size=6), min_size=1, max_size=2),
    st.sampled_from([None, "qdd", 1.0, [None] * 6]),
)
_GOOD6 = st.lists(st.floats(-5.0, 5.0), min_size=6, max_size=6)


def _mix(good: st.SearchStrategy[Any], bad: st.SearchStrategy[Any], bad_in: int) -> Any:
    """``bad`` one time in ``bad_in``, else ``good``."""
    pick = st.tuples(st.integers(1, bad_in), good, bad)
    return pick.map(lambda t: t[2] if t[0] == 1 else t[1])


#: States: mostly valid (so that many commands get through), else anything.
_STATE = _mix(_GOOD6, st.one_of(st.lists(_NUMBER, min_size=6, max_size=6), _VECTOR), 5)
#: Commands: valid, with huge and special numbers, or anything.
_COMMAND = _mix(_GOOD6, st.one_of(st.lists(_NUMBER, min_size=6, max_size=6), _VECTOR), 2)
_LIMITS = st.lists(st.floats(0.1, 2 * math.pi), min_size=6, max_size=6).map(tuple)


def _finite6(v: Any) -> bool:
    try:
        a = np.array(v, dtype=float)
    except (TypeError, ValueError):
        return False
    return a.shape == (6,) and bool(np.isfinite(a).all())


@settings(
    max_examples=400, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture]
)
@given(qdd=_COMMAND, q=_STATE, qd=_STATE, limits=_LIMITS, period=st.floats(0.002, 0.1))
def test_nothing_unsafe_ever_reaches_the_arm(
    fake: FakeRTDE, qdd: Any, q: Any, qd: Any, limits: tuple[float, ...], period: float
) -> None:
    fake.reset()
    s = URSettings(qd_limit=limits, period=period, watchdog_time=0.2)
    robot = URRTDERobot(HOST, s, rtde_module="fakeur")
    fake.state.update(q=q, qd=qd)
    valid = _finite6(qdd) and _finite6(q) and _finite6(qd)
    try:
        robot.command(qdd)
    except HrcsafeError:
        assert not valid
        assert _stopped_after_failure(fake)
        assert not fake.of("speedJ")
    else:
        assert valid
        assert len(fake.of("speedJ")) == 1
    for _, target, acc, t in fake.of("speedJ"):
        assert len(target) == 6 and all(math.isfinite(v) for v in target)
        assert all(abs(v) <= lim for v, lim in zip(target, limits, strict=True))
        assert math.isfinite(acc) and 0.0 < acc <= s.acceleration_cap
        assert t == s.period
        measured = np.array(qd, dtype=float)
        if not (np.abs(np.array(target)) > np.abs(measured)).any():  # nothing speeds up
            assert acc >= s.stop_deceleration
    for _, a in fake.of("speedStop"):
        assert a == s.stop_deceleration
    for _, f in fake.of("setWatchdog"):
        assert f == pytest.approx(1.0 / 0.2)
