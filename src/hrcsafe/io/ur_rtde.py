"""A real UR robot behind the :class:`~hrcsafe.robot.interface.Robot` protocol, through ``ur_rtde``.

The controller commands joint accelerations held for one period; a UR controller takes joint
*velocity* targets with an acceleration (``speedJ``).  :class:`URRTDERobot` is a thin adapter
between the two, and nothing in it switches a safety measure off:

* its settings (:class:`URSettings`, section ``ur``) are validated where they are built; a NaN,
  an infinity, a wrong type or a value out of its documented range raises
  :class:`~hrcsafe.errors.ConfigError` naming ``ur.<field>``;
* it arms the controller's RTDE **watchdog** when it connects; every ``speedJ`` is an input
  update for it, and a state poll kicks it whenever the last input went out a quarter of
  ``watchdog_time`` ago or more (a loop that polls without commanding, after a stop, keeps the
  program running; a loop that commands at every period sends no kicks besides): when the
  runtime stalls or dies, the controller stops the arm on its own after at most
  ``watchdog_time`` (default 0.02 s, ten 500 Hz periods) from its last input;
* **any failure stops the arm**: an exception of ``ur_rtde`` (in :meth:`~URRTDERobot.state`,
  :meth:`~URRTDERobot.command`, the watchdog calls), a command ``ur_rtde`` answers ``False``
  (the control script is not running, the arm is protective- or emergency-stopped), a state that
  is not 6 finite numbers, a lost connection, or a command that is not 6 finite numbers: it
  calls ``speedStop`` (best effort, itself guarded) and raises
  :class:`~hrcsafe.errors.RobotConnectionError` with the cause chained.  The failure is latched:
  afterwards every ``state()`` and ``command()`` stops again and raises, and the watchdog is not
  kicked any more, so a caller that catches the error cannot restart the arm by mistake (build a
  new adapter after fixing the cause);
* **the command contract**: the acceleration is capped per joint at ``acceleration_cap``; the
  velocity target ``qd + qdd * period`` is clipped to the per-joint speed limits ``qd_limit``;
  the acceleration given to ``speedJ`` (the rate at which the arm goes from its speed to the
  target) is ``|qdd|`` of the leading joint, but at least ``stop_deceleration`` whenever a
  moving joint is not speeding up (braking, reversing, or ``qdd = 0`` while moving) or no joint
  speeds up at all, so that a braking or holding command really brakes instead of creeping at a
  tiny acceleration; nothing non-finite or above a limit is ever sent.

What ``ur_rtde`` provides (read in its sources, ``ur_rtde`` 1.5.8, SDU Robotics, MIT,
https://gitlab.com/sdurobotics/ur_rtde, as mirrored at github.com/medra-ai/ur_rtde commit
5a02a9a: ``include/ur_rtde/rtde_control_interface.h``, ``src/rtde_control_interface.cpp``,
``src/rtde_python_bindings.cpp``, ``scripts/rtde_control.script``):

``RTDEControlInterface(hostname)``
    Connects and uploads the control script.
``setWatchdog(min_frequency=10.0)``
    "Enable a watchdog for the communication with a specified minimum frequency [Hz] for which
    an input update is expected to arrive"; the script runs
    ``rtde_set_watchdog("input_int_register_0", min_frequency, "stop")``, i.e. the controller
    *stops the program* when no input update arrives within ``1 / min_frequency`` s.  ur_rtde
    advises calling it right after constructing the interface.  The URScript manual
    (``rtde_set_watchdog``) adds: "All watchdogs are removed on program stop".
``kickWatchdog()``
    "Normally you would kick the watchdog in your control loop"; a real-time command (sent, not
    waited for).
``speedJ(qd, acceleration=0.5, time=0.0)``
    "Accelerate linearly in joint space and continue with constant joint speed": ``qd`` the
    joint speeds [rad/s], ``acceleration`` [rad/s^2] that of the *leading* axis, ``time`` [s]
    before the function returns.  It refuses an acceleration outside [0, 40] rad/s^2
    (``UR_JOINT_ACCELERATION_MAX = 40``: ``std::range_error``, a NaN ``std::invalid_argument``);
    the speeds are not checked.  Real-time: sent, not waited for.
``speedStop(a=10.0)``
    "Stop speed mode and decelerate the robot": ``a`` the deceleration of the leading axis
    [rad/s^2] after ``speedJ`` (the script runs ``stopj(a)``).  Not real-time: it returns when
    the script has finished the stop.
``stopScript()``
    Terminates the control script.
``RTDEReceiveInterface(hostname)``: ``getActualQ()``, ``getActualQd()``, ``isConnected()``
    The joint positions [rad] and speeds [rad/s] of the last package received (the receive
    thread keeps the last values when the connection drops, hence the ``isConnected()`` check).

Every command returns a ``bool``; ``False`` (the control script is not running, the arm is
protective- or emergency-stopped, the controller did not get ready in time) counts as a failure
here.  ``None`` (a binding without a return value) does not.

Watchdog time: the controller stops the program when no RTDE input update arrived for
``watchdog_time`` s; then the arm decelerates with the controller's own program-stop braking
and the script must be restarted (a new adapter).  Build the adapter right before the loop
starts: an idle adapter trips its watchdog too.  :meth:`URRTDERobot.stop` therefore brakes
with a real-time ``speedJ`` to zero speed (the loop goes on polling and kicking while the arm
brakes); only :meth:`~URRTDERobot.close` and the stop after a failure use ``speedStop``, which
waits for the stop to finish (longer than the watchdog time from a high speed, so the program
may end during it; either way the arm is at rest).

``ur_rtde`` is not a dependency of hrcsafe: install it next to hrcsafe on the robot's computer
(``pip install ur_rtde``).  The adapter is tested against a stand-in of the two RTDE interfaces
that records every call (``tests/io/test_ur_rtde.py``) and against the simulated UR controller
of :mod:`hrcsafe.io.ursim`, a process with the semantics above that the live runtime's ``sim``
backend drives (``tests/io/test_ursim.py``).
"""

from __future__ import annotations

import importlib
import ipaddress
import math
import re
import time
from collections.abc import Iterator, Mapping
from contextlib import contextmanager
from dataclasses import dataclass
from typing import Any, NoReturn

import numpy as np
from numpy.typing import NDArray

from hrcsafe.config import Settings, custom, from_table, number, numbers
from hrcsafe.errors import ConfigError, HrcsafeError, RobotConnectionError
from hrcsafe.robot.interface import JointState

FloatArray = NDArray[np.float64]

#: Joints of a UR arm.
N_JOINTS = 6
#: The largest ``speedJ`` acceleration ur_rtde accepts [rad/s^2] (``UR_JOINT_ACCELERATION_MAX``).
UR_ACCELERATION_MAX = 40.0
#: The fastest joint of any UR arm [rad/s]: 360 deg/s, the wrists of the UR3 (CB3 and e-Series).
UR_SPEED_MAX = 2.0 * math.pi
#: A state poll kicks the watchdog when the last input (``speedJ`` or a kick) went out this
#: share of ``watchdog_time`` ago or more.
KICK_SHARE = 0.25

_LABEL = re.compile(r"(?!-)[A-Za-z0-9-]{1,63}(?<!-)")
_HOST_EXPECTED = "a host name or an IP address (a string; empty: given to URRTDERobot)"


def _host(key: str, value: Any) -> str:
    """A host name (RFC 1123 labels) or an IPv4/IPv6 address; ``""``: not set here."""
    if not isinstance(value, str):
        raise ConfigError(key, value, _HOST_EXPECTED)
    if value == "":
        return value
    try:
        ipaddress.ip_address(value)
        return value
    except ValueError:
        pass
    name = value[:-1] if value.endswith(".") else value
    if len(name) <= 253 and all(_LABEL.fullmatch(p) for p in name.split(".")):
        return value
    raise ConfigError(key, value, _HOST_EXPECTED)


@dataclass(frozen=True)
class URSettings(Settings):
    """Settings of the UR adapter (section ``ur``).

    Attributes
    ----------
    host : str
        The robot's host name or IP address ("" here: the ``host`` argument of
        :class:`URRTDERobot`, which must then be set).
    period : float
        Time between two :meth:`URRTDERobot.command` calls [s], in [0.002, 0.1]: the runtime's
        bridge period (``loop.bridge_period``).  Each command asks for the speed the arm must
        have one period later.  0.002 s is the 500 Hz of an e-Series RTDE interface; a CB3
        reads inputs at 125 Hz, so use at least 0.008 s there.
    qd_limit : tuple of 6 floats
        Per-joint speed limits [rad/s] every velocity target is clipped to, each in
        (0, 2 pi]: 2 pi rad/s = 360 deg/s is the fastest joint of any UR arm (the wrists of the
        UR3); the default 3.15 rad/s is the UR5's (its manual: 180 deg/s for every joint).  Set
        the arm's own limits or lower ones (UR10/UR10e: 120 deg/s = 2.09 rad/s for the base
        and the shoulder).
    acceleration_cap : float
        Largest joint acceleration [rad/s^2] ever commanded, in [2, 40]: 40 rad/s^2 is the
        most ``speedJ`` accepts (ur_rtde's ``UR_JOINT_ACCELERATION_MAX``; UR does not publish
        joint acceleration limits).  Keep the controller's ``max_deceleration`` at or below it,
        or its braking is capped here.
    stop_deceleration : float
        Braking deceleration [rad/s^2] of :meth:`URRTDERobot.stop` (``speedJ`` to zero; of
        ``speedStop`` in :meth:`URRTDERobot.close` and after a failure) and the
        least acceleration of every command that does not speed the arm up, in [2, 40] and at
        most ``acceleration_cap``: a joint at speed ``v`` stands still after ``v / a`` s and
        ``v^2 / (2 a)`` rad (the UR5 at 3.15 rad/s: 0.32 s and 0.50 rad at the default 10, at
        most 1.6 s and 2.5 rad at 2 rad/s^2, ur_rtde's ``stopJ`` default).
    watchdog_time : float
        Longest time [s] without a kick before the controller stops the program, in
        [0.004, 0.2] and at least two periods; ``setWatchdog`` gets ``1 / watchdog_time`` Hz
        (default 0.02 s = 50 Hz, ten 500 Hz periods).  A joint moves at most
        ``qd_limit * watchdog_time`` (0.063 rad at the defaults) before the program stops.
    """

    section = "ur"

    host: str = custom(
        "",
        _host,
        _HOST_EXPECTED,
        bad={
            "nan": math.nan,
            "inf": math.inf,
            "wrong_type": 10.0,
            "out_of_range": "no host!",
        },
    )
    period: float = number(0.002, lo=0.002, hi=0.1, unit="s")
    qd_limit: tuple[float, ...] = numbers(
        (3.15,) * N_JOINTS, n=N_JOINTS, lo=0.0, hi=UR_SPEED_MAX, lo_open=True, unit="rad/s"
    )
    acceleration_cap: float = number(
        UR_ACCELERATION_MAX, lo=2.0, hi=UR_ACCELERATION_MAX, unit="rad/s^2"
    )
    stop_deceleration: float = number(10.0, lo=2.0, hi=UR_ACCELERATION_MAX, unit="rad/s^2")
    watchdog_time: float = number(0.02, lo=0.004, hi=0.2, unit="s")

    def check(self) -> None:
        if self.stop_deceleration > self.acceleration_cap:
            raise ConfigError(
                self.key("stop_deceleration"),
                self.stop_deceleration,
                f"at most ur.acceleration_cap = {self.acceleration_cap:g} rad/s^2",
            )
        if self.watchdog_time < 2.0 * self.period:
            raise ConfigError(
                self.key("watchdog_time"),
                self.watchdog_time,
                f"at least two periods, 2 * ur.period = {2.0 * self.period:g} s",
            )

    @property
    def watchdog_frequency(self) -> float:
        """The ``min_frequency`` of ``setWatchdog`` [Hz]."""
        return 1.0 / self.watchdog_time


DEFAULT_UR = URSettings()


class URRTDERobot:
    """A UR arm driven by ``speedJ`` at the bridge period, guarded by the RTDE watchdog.

    Parameters
    ----------
    host : str
        The robot's host name or IP address ("" : ``settings.host``); checked as ``ur.host``.
    settings : URSettings or mapping
        The adapter's settings (a mapping is read as the ``[ur]`` table).
    rtde_module : str
        Package providing ``rtde_control`` / ``rtde_receive`` ("" : ur_rtde's own modules; a
        stand-in in tests).

    Raises
    ------
    ConfigError
        A setting is invalid (``ur.<field>``), or no host is given.
    HrcsafeError
        ``ur_rtde`` is not installed.
    RobotConnectionError
        Connecting or arming the watchdog failed (after a best-effort stop).
    """

    def __init__(
        self,
        host: str = "",
        settings: URSettings | Mapping[str, Any] = DEFAULT_UR,
        rtde_module: str = "",
    ) -> None:
        if isinstance(settings, Mapping):
            settings = from_table(URSettings, settings)
        elif not isinstance(settings, URSettings):
            raise ConfigError("ur", settings, "a URSettings or a [ur] table")
        settings = settings.replace(host=host if host != "" else settings.host)
        if settings.host == "":
            raise ConfigError("ur.host", "", "a host name or an IP address (it is missing)")
        self.settings = settings
        self._qd_limit = np.asarray(settings.qd_limit, dtype=float)
        self._fault: str | None = None
        self._ctrl: Any = None
        self._last_input = -math.inf  # perf_counter of the last input the watchdog counts [s]
        self._kick_after = KICK_SHARE * settings.watchdog_time
        prefix = f"{rtde_module}." if rtde_module else ""
        try:
            control = importlib.import_module(f"{prefix}rtde_control")
            receive = importlib.import_module(f"{prefix}rtde_receive")
        except ImportError as exc:
            raise HrcsafeError(
                "the UR adapter needs the ur_rtde package (pip install ur_rtde) on the robot's "
                f"computer: {exc}"
            ) from None
        try:
            self._ctrl = control.RTDEControlInterface(settings.host)
        except Exception as exc:
            raise RobotConnectionError(
                f"cannot connect the RTDE control interface to {settings.host!r}: {exc!r}"
            ) from exc
        with self._guard("connecting the RTDE receive interface"):
            self._recv: Any = receive.RTDEReceiveInterface(settings.host)
        # the watchdog last, so that connecting does not eat its time; from here on the loop
        # must poll within watchdog_time
        with self._guard("setWatchdog"):
            ok = self._ctrl.setWatchdog(settings.watchdog_frequency)
        if ok is False:
            self._fail(f"setWatchdog({settings.watchdog_frequency:g}) was refused by ur_rtde")
        self._kick()

    @property
    def fault(self) -> str | None:
        """The latched failure (``None``: none): once set, the arm is stopped for good and
        every call raises; build a new adapter after fixing the cause."""
        return self._fault

    # ------------------------------------------------------------------ the Robot protocol

    def state(self) -> JointState:
        """The measured joint state (``getActualQ``, ``getActualQd``); kicks the watchdog when
        its last input went out :data:`KICK_SHARE` of ``watchdog_time`` ago or more."""
        js = self._read()
        if time.perf_counter() - self._last_input >= self._kick_after:
            self._kick()
        return js

    def _read(self) -> JointState:
        """The checked joint state, without an input for the watchdog."""
        self._check_fault()
        with self._guard("reading the joint state"):
            connected = self._recv.isConnected()
            q_raw = self._recv.getActualQ()
            qd_raw = self._recv.getActualQd()
        if connected is False:
            self._fail("the RTDE receive interface lost its connection to the robot")
        try:
            q = np.array(q_raw, dtype=float)
            qd = np.array(qd_raw, dtype=float)
        except Exception as exc:
            self._fail(f"robot reported an invalid joint state q={q_raw!r}, qd={qd_raw!r}", exc)
        if (
            q.shape != (N_JOINTS,)
            or qd.shape != (N_JOINTS,)
            or not (np.isfinite(q).all() and np.isfinite(qd).all())
        ):
            self._fail(f"robot reported an invalid joint state q={q!r}, qd={qd!r}")
        return JointState(q, qd)

    def command(self, qdd: FloatArray) -> None:
        """Send the velocity target of joint accelerations ``qdd`` [rad/s^2] (``speedJ``).

        The acceleration is capped at ``acceleration_cap`` per joint; the target
        ``qd + qdd * period`` is clipped to ``qd_limit``; ``speedJ`` gets the capped ``|qdd|``
        of the leading joint, at least ``stop_deceleration`` unless the command only speeds
        joints up.  A command that is not 6 finite numbers stops the arm and raises.
        """
        self._check_fault()
        try:
            a = np.array(qdd, dtype=float)
        except Exception as exc:
            self._fail(f"refusing to send a non-finite or mis-shaped command {qdd!r}", exc)
        if a.shape != (N_JOINTS,) or not np.isfinite(a).all():
            self._fail(f"refusing to send a non-finite or mis-shaped command {a!r}")
        qd = self._read().qd  # the command itself is the watchdog's input
        target, acc = self._speedj_arguments(qd, a)
        s = self.settings
        if not (
            np.isfinite(target).all()
            and (np.abs(target) <= self._qd_limit).all()
            and 0.0 <= acc <= s.acceleration_cap
        ):  # pragma: no cover - guarded by construction; never send it
            self._fail(f"internal error: speedJ({target!r}, {acc!r}) out of its limits")
        with self._guard("speedJ"):
            ok = self._ctrl.speedJ(target.tolist(), acc, s.period)
        if ok is False:
            self._fail("speedJ was refused by ur_rtde (control script not running or arm stopped)")
        self._last_input = time.perf_counter()

    def stop(self) -> None:
        """Brake to rest at ``stop_deceleration`` and hold: ``speedJ`` to zero speed at that
        deceleration.

        A real-time command (sent, not waited for), so that the loop goes on polling the
        state, and kicking the watchdog, while the arm brakes; ``speedStop`` would block for
        the whole stop, longer than the watchdog time from any speed above
        ``watchdog_time * stop_deceleration``, and the controller would end the program.  The
        arm then holds zero speed until the next command.  After a failure (latched) it falls
        back to ``speedStop`` and raises.

        Raises
        ------
        RobotConnectionError
            ``ur_rtde`` raises or refuses (the adapter then latches the failure and tries
            ``speedStop``; the watchdog stops the program when nothing kicks it any more), or
            an earlier failure is latched.
        """
        self._check_fault()
        a = self.settings.stop_deceleration
        with self._guard(f"speedJ to rest at {a:g} rad/s^2"):
            ok = self._ctrl.speedJ([0.0] * N_JOINTS, a, self.settings.period)
        if ok is False:
            self._fail(f"speedJ to rest at {a:g} rad/s^2 was refused by ur_rtde")
        self._last_input = time.perf_counter()

    def _speed_stop(self) -> None:
        """``speedStop`` at ``stop_deceleration`` (blocking until the arm is at rest)."""
        a = self.settings.stop_deceleration
        try:
            ok = self._ctrl.speedStop(a)
        except Exception as exc:
            self._latch(f"speedStop({a:g}) failed: {exc!r}")
            raise RobotConnectionError(f"speedStop({a:g}) failed: {exc!r}") from exc
        if ok is False:
            self._latch(f"speedStop({a:g}) was refused by ur_rtde")
            raise RobotConnectionError(f"speedStop({a:g}) was refused by ur_rtde")

    def close(self) -> None:
        """Stop the arm (``speedStop``, waiting until it is at rest), then the control script
        (``stopScript``), even when the stop fails."""
        errors: list[tuple[str, BaseException]] = []
        try:
            self._speed_stop()
        except Exception as exc:
            errors.append(("stop", exc))
        try:
            self._ctrl.stopScript()
        except Exception as exc:
            errors.append(("stopScript", exc))
        self._latch("the adapter was closed")
        if errors:
            text = "; ".join(f"{what}: {exc}" for what, exc in errors)
            raise RobotConnectionError(f"closing the UR adapter failed: {text}") from errors[0][1]

    # ------------------------------------------------------------------ helpers

    def _speedj_arguments(self, qd: FloatArray, qdd: FloatArray) -> tuple[FloatArray, float]:
        """The velocity target [rad/s] and the acceleration [rad/s^2] of ``speedJ``."""
        s = self.settings
        qdd = np.clip(qdd, -s.acceleration_cap, s.acceleration_cap)
        target = np.clip(qd + qdd * s.period, -self._qd_limit, self._qd_limit)
        faster = (np.abs(target) > np.abs(qd)) & (np.sign(target) * np.sign(qd) >= 0.0)
        moving = qd != 0.0
        acc = float(np.max(np.abs(qdd)))
        if (moving & ~faster).any() or not faster.any():
            acc = max(acc, s.stop_deceleration)
        return target, min(acc, s.acceleration_cap)

    def _kick(self) -> None:
        with self._guard("kickWatchdog"):
            ok = self._ctrl.kickWatchdog()
        if ok is False:
            self._fail("kickWatchdog was refused by ur_rtde (control script not running)")
        self._last_input = time.perf_counter()

    @contextmanager
    def _guard(self, what: str) -> Iterator[None]:
        """Turn an exception of ``ur_rtde`` into a stop and a :class:`RobotConnectionError`."""
        try:
            yield
        except RobotConnectionError:
            raise
        except Exception as exc:
            self._fail(f"{what} failed: {exc!r}", exc)
        except BaseException:  # KeyboardInterrupt, SystemExit: stop, then let it through
            self._latch(f"{what} was interrupted")
            self._stop_quietly()
            raise

    def _fail(self, message: str, cause: BaseException | None = None) -> NoReturn:
        """Latch the fault, stop the arm (best effort) and raise."""
        self._latch(message)
        stop_error = self._stop_quietly()
        if stop_error is not None:
            message += f" (and stopping the arm failed too: {stop_error!r})"
        raise RobotConnectionError(message) from cause

    def _latch(self, message: str) -> None:
        if self._fault is None:
            self._fault = message

    def _check_fault(self) -> None:
        if self._fault is not None:
            self._fail(
                f"the UR adapter stopped the arm after an earlier failure ({self._fault}); "
                "build a new one"
            )

    def _stop_quietly(self) -> BaseException | None:
        """``speedStop`` that never raises: the exception it raised, if any."""
        if self._ctrl is None:
            return None
        try:
            ok = self._ctrl.speedStop(self.settings.stop_deceleration)
        except Exception as exc:
            return exc
        if ok is False:
            return RobotConnectionError("speedStop was refused by ur_rtde")
        return None
