"""A simulated UR controller in its own process, on the wall clock, behind ur_rtde's interfaces.

The ``sim`` backend of the live runtime drives the same :class:`~hrcsafe.io.ur_rtde.URRTDERobot`
adapter as a real arm: the adapter imports the stand-in package :mod:`hrcsafe.io.ursim_rtde`
(``rtde_module="hrcsafe.io.ursim_rtde"``) instead of ur_rtde, and the stand-in talks over UDP on
127.0.0.1 to the process started here (``python -m hrcsafe.io.ursim``, or :func:`start_ursim`).
Killing the process that drives the adapter then does to the simulated arm what it does to a
real one: the watchdog stops the program and the arm brakes.

The arm (:class:`SimulatedURController`)
    Six joints, positions ``q`` [rad] and speeds ``qd`` [rad/s]; a joint reaching a position
    limit is clipped there and its speed into the limit zeroed; every speed target is clipped
    to the joint's speed limit ``qd_limit``.  Each step of ``step_s`` (default 0.002 s, the
    500 Hz of an e-Series) moves every joint speed linearly toward its target and integrates the
    position exactly for that linear speed (trapezoid).  Semantics as on a UR controller under
    ur_rtde's control script (see :mod:`hrcsafe.io.ur_rtde` for the sources):

    * ``speedJ(qd, a, t)``: "accelerate linearly in joint space": the leading joint (the largest
      speed change) at ``a`` [rad/s^2], the others scaled so that all arrive at the same time,
      then constant speed.  Refused (``False``) when ``a`` is outside [0, 40] or NaN, a target is
      not finite, or ``t`` is not a finite number >= 0 (``t`` is otherwise not used: the speed
      is held until the next command, the watchdog or a stop);
    * ``speedStop(a)``: brake to rest, leading joint at ``a`` in (0, 40], the same scaling; not
      real-time: the reply comes when the arm is at rest (``False`` when the program stops or
      another command comes first);
    * ``setWatchdog(f)``: when no input (every accepted command, ``kickWatchdog`` included)
      arrives within ``1 / f`` [s], the program stops (URScript's
      ``rtde_set_watchdog(..., "stop")``);
    * a program stop (the watchdog, ``stopScript``, a new script replacing the running one)
      brakes the arm at ``program_stop_deceleration`` (leading joint, same scaling), removes the
      watchdog ("all watchdogs are removed on program stop"), and every later command is refused
      until a new control connection uploads the script again (a new session, as ur_rtde's
      ``RTDEControlInterface`` does when it is built; it waits until the arm is at rest).

    Refused commands are counted and logged; they do not count as inputs for the watchdog
    (stricter than the controller, where any RTDE input update counts).

Time
    :class:`URSimServer` runs the steps on the wall clock (:func:`time.perf_counter`,
    ``CLOCK_MONOTONIC`` on Linux, the same clock in every process): step ``k`` ends at
    ``t0 + k * step_s``; the server sleeps until then, and when it falls behind it catches up
    with as many steps of ``step_s`` as are due (never a longer one).  Every command datagram
    carries the sender's ``perf_counter`` at sending; the server takes it, clamped to
    ``[arrival - 0.5 s, arrival]`` (``arrival`` when it is 0), as the input's time, and applies
    inputs at the first step ending at or after it.  So the simulated arm follows the wall clock
    even when the machine is busy: a late server does not trip its watchdog on kicks that came
    in time, nor late; only its replies and state packets come late.

Datagrams (version 1, little-endian, at most 512 bytes from clients)
    A 21-byte header ``<3sBBIId``: the magic ``b"URS"``, the version ``1``, the type, ``seq``
    (uint32: the client's request number; a state's step number), ``session`` (uint32: the
    control script the command is for; the server's running session in its replies), ``stamp``
    (float64: the sender's ``perf_counter`` [s], 0 = unknown; a state's step time).  Then the
    payload of the type, of exactly this size:

    ====  ==============  ===============================  =====================================
    type  name            payload                          reply
    ====  ==============  ===============================  =====================================
    1     START           none                             ACK (value: the new session), at rest
    2     SET_WATCHDOG    ``<d`` min_frequency [Hz]        ACK
    3     KICK            none                             none (real-time)
    4     SPEEDJ          ``<8d`` qd[6] [rad/s], a, t      none (real-time)
    5     SPEEDSTOP       ``<d`` a [rad/s^2]               ACK when at rest
    6     STOP_SCRIPT     none                             ACK
    7     SUBSCRIBE       none                             STATE at every step for 1 s (renew)
    8     UNSUBSCRIBE     none                             none
    9     STATS           none                             STATS_REPLY
    64    ACK             ``<BI`` ok, value                (server to client)
    65    STATE           ``<12dB`` q[6], qd[6], flags     (flags: 1 running, 2 watchdog tripped,
                                                           4 watchdog armed)
    66    STATS_REPLY     UTF-8 JSON (counters, events)    (server to client)
    ====  ==============  ===============================  =====================================

    A datagram that is too short or too long, has another magic, version or type, a payload of
    the wrong size or a stamp that is not a finite number >= 0 is ignored and counted
    (``bad_datagrams`` and ``bad_<reason>``); a well-formed command with bad values (a NaN
    target) or for another session is refused and counted (``refused``): nothing a datagram
    holds can crash the controller.

The process listens on 127.0.0.1 only unless ``allow_remote`` is given (a remote client's stamps
are not on this machine's clock: send 0).  ``python -m hrcsafe.io.ursim --port P --q0 ...``
prints one line ``ready <port>`` on stdout once it listens and exits with status 0 on SIGTERM
or SIGINT.
"""

from __future__ import annotations

import argparse
import heapq
import ipaddress
import json
import math
import numbers as _numbers
import os
import select
import signal
import socket
import struct
import subprocess
import sys
import threading
import time
from collections import Counter, deque
from collections.abc import Callable, Mapping, Sequence
from dataclasses import asdict, dataclass
from enum import IntEnum
from types import TracebackType
from typing import Any, Literal

import numpy as np
from numpy.typing import ArrayLike, NDArray

from hrcsafe.config import Settings, from_table, number, numbers
from hrcsafe.errors import ConfigError, HrcsafeError, RobotConnectionError
from hrcsafe.io.ur_rtde import N_JOINTS, UR_ACCELERATION_MAX, UR_SPEED_MAX

FloatArray = NDArray[np.float64]

#: The widest joint range accepted [rad]: two turns each way.
JOINT_RANGE = 4.0 * math.pi


class URSimError(HrcsafeError):
    """The simulated UR controller or its stand-in interfaces failed: no reply in time, a lost
    connection, a port that cannot be opened.

    Deliberately not a :class:`~hrcsafe.errors.RobotConnectionError`: the stand-in raises it
    where ur_rtde raises, and :class:`~hrcsafe.io.ur_rtde.URRTDERobot` turns it (as any driver
    exception) into a stop and a ``RobotConnectionError``.
    """


class DatagramError(URSimError):
    """A datagram is malformed.

    Attributes
    ----------
    reason : str
        One word (``"short"``, ``"long"``, ``"magic"``, ``"version"``, ``"type"``,
        ``"direction"``, ``"size"``, ``"stamp"``, ``"value"``): the counter ``bad_<reason>``.
    """

    def __init__(self, reason: str, message: str) -> None:
        self._init_args = (reason, message)
        self.reason = reason
        super().__init__(message)


# ----------------------------------------------------------------------------- settings


@dataclass(frozen=True)
class URSimSettings(Settings):
    """The simulated arm (section ``ursim``).

    Attributes
    ----------
    q0 : tuple of 6 floats
        Initial joint positions [rad], within the limits.
    q_lower, q_upper : tuple of 6 floats
        Joint position limits [rad], each in [-4 pi, 4 pi], ``q_lower < q_upper`` (UR joints:
        +-2 pi, the default).
    qd_limit : tuple of 6 floats
        Joint speed limits [rad/s] every target is clipped to, in (0, 2 pi] (default 3.15, the
        UR5's 180 deg/s).
    step_s : float
        Integration step [s], in [0.0005, 0.01] (0.002: 500 Hz, an e-Series; 0.008: a CB3).
    program_stop_deceleration : float
        Braking deceleration of the leading joint when the program stops [rad/s^2], in [1, 40].
    """

    section = "ursim"

    q0: tuple[float, ...] = numbers(
        (0.0,) * N_JOINTS, n=N_JOINTS, lo=-JOINT_RANGE, hi=JOINT_RANGE, unit="rad"
    )
    q_lower: tuple[float, ...] = numbers(
        (-2.0 * math.pi,) * N_JOINTS, n=N_JOINTS, lo=-JOINT_RANGE, hi=JOINT_RANGE, unit="rad"
    )
    q_upper: tuple[float, ...] = numbers(
        (2.0 * math.pi,) * N_JOINTS, n=N_JOINTS, lo=-JOINT_RANGE, hi=JOINT_RANGE, unit="rad"
    )
    qd_limit: tuple[float, ...] = numbers(
        (3.15,) * N_JOINTS, n=N_JOINTS, lo=0.0, hi=UR_SPEED_MAX, lo_open=True, unit="rad/s"
    )
    step_s: float = number(0.002, lo=0.0005, hi=0.01, unit="s")
    program_stop_deceleration: float = number(10.0, lo=1.0, hi=UR_ACCELERATION_MAX, unit="rad/s^2")

    def check(self) -> None:
        for j in range(N_JOINTS):
            if not self.q_lower[j] < self.q_upper[j]:
                raise ConfigError(
                    self.key("q_upper"), self.q_upper, "above ursim.q_lower for every joint"
                )
            if not self.q_lower[j] <= self.q0[j] <= self.q_upper[j]:
                raise ConfigError(
                    self.key("q0"), self.q0, "within [ursim.q_lower, ursim.q_upper] for every joint"
                )


DEFAULT_URSIM = URSimSettings()


def _settings(
    settings: URSimSettings | Mapping[str, Any], **overrides: ArrayLike | float | None
) -> URSimSettings:
    """``settings`` (a mapping: the ``[ursim]`` table) with the ``overrides`` that are not None,
    validated (a 1-D array is a list of numbers)."""
    if isinstance(settings, Mapping):
        s = from_table(URSimSettings, settings)
    elif isinstance(settings, URSimSettings):
        s = settings
    else:
        raise ConfigError("ursim", settings, "a URSimSettings or a [ursim] table")
    changes = {k: v for k, v in overrides.items() if v is not None}
    return s.replace(**changes) if changes else s


# ----------------------------------------------------------------------------- datagrams

MAGIC = b"URS"
#: Version of the datagram format.
VERSION = 1
HEADER = struct.Struct("<3sBBIId")
#: Largest datagram a client may send [bytes].
MAX_DATAGRAM = 512
#: Largest datagram the server sends (a STATS_REPLY) [bytes].
MAX_REPLY = 60_000
_UINT32 = 0xFFFFFFFF


class Msg(IntEnum):
    """Datagram types (see the module docstring)."""

    START = 1
    SET_WATCHDOG = 2
    KICK = 3
    SPEEDJ = 4
    SPEEDSTOP = 5
    STOP_SCRIPT = 6
    SUBSCRIBE = 7
    UNSUBSCRIBE = 8
    STATS = 9
    ACK = 64
    STATE = 65
    STATS_REPLY = 66


#: Payload layout of each type (``None``: free-form bytes).
PAYLOADS: dict[Msg, struct.Struct | None] = {
    Msg.START: struct.Struct("<"),
    Msg.SET_WATCHDOG: struct.Struct("<d"),
    Msg.KICK: struct.Struct("<"),
    Msg.SPEEDJ: struct.Struct("<8d"),
    Msg.SPEEDSTOP: struct.Struct("<d"),
    Msg.STOP_SCRIPT: struct.Struct("<"),
    Msg.SUBSCRIBE: struct.Struct("<"),
    Msg.UNSUBSCRIBE: struct.Struct("<"),
    Msg.STATS: struct.Struct("<"),
    Msg.ACK: struct.Struct("<BI"),
    Msg.STATE: struct.Struct("<12dB"),
    Msg.STATS_REPLY: None,
}
#: What a client sends; what the server sends.
CLIENT_TYPES = frozenset(m for m in Msg if m < Msg.ACK)
SERVER_TYPES = frozenset(m for m in Msg if m >= Msg.ACK)

FLAG_RUNNING = 1
FLAG_TRIPPED = 2
FLAG_ARMED = 4


@dataclass(frozen=True)
class Datagram:
    """One decoded datagram.

    Attributes
    ----------
    kind : Msg
        Its type.
    seq : int
        Request number (a state's step number).
    session : int
        Control session.
    stamp : float
        Sender's ``perf_counter`` [s] (0: unknown).
    values : tuple
        The payload's numbers.
    body : bytes
        A free-form payload (STATS_REPLY).
    """

    kind: Msg
    seq: int
    session: int
    stamp: float
    values: tuple[float, ...] = ()
    body: bytes = b""


def encode(
    kind: Msg,
    seq: int = 0,
    session: int = 0,
    stamp: float = 0.0,
    values: Sequence[float] = (),
    body: bytes = b"",
) -> bytes:
    """The datagram of ``kind`` with the header fields and the payload ``values`` (``body`` for
    a free-form type).

    Raises
    ------
    DatagramError
        The values do not fit the type's layout.
    """
    layout = PAYLOADS[kind]
    try:
        head = HEADER.pack(MAGIC, VERSION, int(kind), seq & _UINT32, session & _UINT32, stamp)
        payload = body if layout is None else layout.pack(*values)
    except struct.error as exc:
        raise DatagramError("value", f"cannot encode {kind.name} {values!r}: {exc}") from None
    return head + payload


def decode(data: bytes, accept: frozenset[Msg], max_size: int = MAX_REPLY) -> Datagram:
    """The datagram in ``data``, of one of the types ``accept``.

    Raises
    ------
    DatagramError
        Too short or too long, another magic, version or type, a payload of the wrong size, a
        stamp that is not a finite number >= 0.
    """
    if len(data) < HEADER.size:
        raise DatagramError("short", f"{len(data)} bytes, fewer than the {HEADER.size} of a header")
    if len(data) > max_size:
        raise DatagramError("long", f"{len(data)} bytes, more than {max_size}")
    magic, version, kind_id, seq, session, stamp = HEADER.unpack_from(data)
    if magic != MAGIC:
        raise DatagramError("magic", f"magic {magic!r}, expected {MAGIC!r}")
    if version != VERSION:
        raise DatagramError("version", f"version {version}, expected {VERSION}")
    try:
        kind = Msg(kind_id)
    except ValueError:
        raise DatagramError("type", f"unknown type {kind_id}") from None
    if kind not in accept:
        raise DatagramError("direction", f"{kind.name} is not accepted here")
    if not (math.isfinite(stamp) and stamp >= 0.0):
        raise DatagramError("stamp", f"stamp {stamp!r}: expected a finite number >= 0")
    layout = PAYLOADS[kind]
    payload = data[HEADER.size :]
    if layout is None:
        return Datagram(kind, seq, session, stamp, (), bytes(payload))
    if len(payload) != layout.size:
        raise DatagramError(
            "size", f"{kind.name} payload of {len(payload)} bytes, expected {layout.size}"
        )
    return Datagram(kind, seq, session, stamp, tuple(layout.unpack(payload)))


# ----------------------------------------------------------------------------- the arm

Mode = Literal["idle", "speed", "stop", "program_stop"]


@dataclass(frozen=True)
class URSimEvent:
    """One entry of the controller's log.

    Attributes
    ----------
    t : float
        When [s] (controller clock: ``perf_counter`` in the process; the input's time for a
        command).
    kind : str
        ``"start"``, ``"set_watchdog"``, ``"kick"``, ``"speedj"``, ``"speed_stop"``,
        ``"stop_script"``, ``"watchdog_trip"``, ``"program_stop"``, ``"at_rest"``,
        ``"joint_limit"``, ``"lag"``.
    ok : bool
        Accepted (False: refused).
    value : float
        The main number: a command's acceleration [rad/s^2] or frequency [Hz], a trip's time
        since the last input [s], a joint's index, a lag [s].
    detail : str
        Why it was refused, what stopped the program.
    """

    t: float
    kind: str
    ok: bool = True
    value: float = 0.0
    detail: str = ""


@dataclass(frozen=True)
class URSimState:
    """The state the controller streams.

    Attributes
    ----------
    stamp : float
        Time of the step [s] (``perf_counter`` clock of the controller).
    step : int
        Step number (mod 2^32 over the wire).
    q, qd : tuple of 6 floats
        Joint positions [rad] and speeds [rad/s].
    running : bool
        The control script (program) is running.
    tripped : bool
        The watchdog stopped the program (until a new script starts).
    armed : bool
        A watchdog is set.
    session : int
        The control session the program runs for.
    """

    stamp: float
    step: int
    q: tuple[float, ...]
    qd: tuple[float, ...]
    running: bool
    tripped: bool
    armed: bool
    session: int

    @property
    def at_rest(self) -> bool:
        """Every joint speed is 0."""
        return not any(self.qd)

    @property
    def flags(self) -> int:
        return (
            (FLAG_RUNNING if self.running else 0)
            | (FLAG_TRIPPED if self.tripped else 0)
            | (FLAG_ARMED if self.armed else 0)
        )


def state_from_datagram(msg: Datagram) -> URSimState:
    """The state of a STATE datagram.

    Raises
    ------
    DatagramError
        Not a STATE, a joint value that is not finite, unknown flag bits.
    """
    if msg.kind is not Msg.STATE:
        raise DatagramError("type", f"{msg.kind.name} is not a STATE")
    numbers6 = msg.values[:12]
    flags = int(msg.values[12])
    if not all(math.isfinite(v) for v in numbers6):
        raise DatagramError("value", "a joint value is not finite")
    if flags & ~(FLAG_RUNNING | FLAG_TRIPPED | FLAG_ARMED):
        raise DatagramError("value", f"unknown flags {flags:#x}")
    return URSimState(
        msg.stamp,
        msg.seq,
        tuple(numbers6[:6]),
        tuple(numbers6[6:]),
        bool(flags & FLAG_RUNNING),
        bool(flags & FLAG_TRIPPED),
        bool(flags & FLAG_ARMED),
        msg.session,
    )


def _number(value: Any) -> float:
    """``value`` as a float, NaN when it is not a real number (a bool or a string is not)."""
    if isinstance(value, bool | np.bool_) or not isinstance(value, _numbers.Real):
        return math.nan
    return float(value)


class SimulatedURController:
    """The arm and the control script of a UR controller, stepped by :meth:`step`.

    Commands take effect from the next step; their optional ``stamp`` [s] is the input's time
    for the watchdog (default: the controller's current time).  The wall-clock pacing is
    :class:`URSimServer`'s; here the clock is ``t0 + steps * step_s``.

    Parameters
    ----------
    settings : URSimSettings or mapping
        The arm (a mapping is read as the ``[ursim]`` table).
    t0 : float
        The clock at step 0 [s].
    max_events : int
        Length of the event log kept (the oldest entries are dropped).

    Attributes
    ----------
    q, qd : FloatArray, shape (6,)
        Joint positions [rad] and speeds [rad/s].
    mode : str
        ``"idle"`` (at rest, no motion), ``"speed"`` (speedJ), ``"stop"`` (speedStop),
        ``"program_stop"`` (braking after a program stop).
    running, tripped : bool
        The program runs; the watchdog stopped it.
    session : int
        Number of scripts started (the running one's).
    watchdog_period : float or None
        The armed watchdog's time [s].
    last_input : float
        Time of the last accepted command [s].
    counters : Counter
        Accepted commands by name, ``refused`` and ``refused_<name>``, ``watchdog_trips``,
        ``program_stops``, ``speedj_clipped`` (targets above the speed limit),
        ``limit_steps`` (steps with a joint at a position limit).
    events : deque of URSimEvent
        The log.
    """

    def __init__(
        self,
        settings: URSimSettings | Mapping[str, Any] = DEFAULT_URSIM,
        t0: float = 0.0,
        max_events: int = 10_000,
    ) -> None:
        s = _settings(settings)
        if not math.isfinite(_number(t0)):
            raise URSimError(f"t0 must be a finite time [s], got {t0!r}")
        if isinstance(max_events, bool) or not isinstance(max_events, int) or max_events < 1:
            raise URSimError(f"max_events must be an integer >= 1, got {max_events!r}")
        self.settings = s
        self.dt = s.step_s
        self._t0 = float(t0)
        self._k = 0
        self.q: FloatArray = np.array(s.q0, dtype=float)
        self.qd: FloatArray = np.zeros(N_JOINTS)
        self._lower = np.array(s.q_lower, dtype=float)
        self._upper = np.array(s.q_upper, dtype=float)
        self._vmax = np.array(s.qd_limit, dtype=float)
        self._target: FloatArray = np.zeros(N_JOINTS)
        self._rate: FloatArray = np.zeros(N_JOINTS)
        self._at_limit = np.zeros(N_JOINTS, dtype=bool)
        self.mode: Mode = "idle"
        self.running = False
        self.tripped = False
        self.session = 0
        self.watchdog_period: float | None = None
        self.last_input = self._t0
        self.counters: Counter[str] = Counter()
        self.events: deque[URSimEvent] = deque(maxlen=max_events)

    # ------------------------------------------------------------------ clock and state

    @property
    def time(self) -> float:
        """The end of the last step [s]."""
        return self._t0 + self._k * self.dt

    @property
    def steps(self) -> int:
        return self._k

    @property
    def at_rest(self) -> bool:
        return not self.qd.any()

    def align(self, t0: float) -> None:
        """Set the clock of step 0 to ``t0`` [s] (before the first step only)."""
        if self._k != 0:
            raise URSimError("the clock can only be aligned before the first step")
        if not math.isfinite(_number(t0)):
            raise URSimError(f"t0 must be a finite time [s], got {t0!r}")
        self._t0 = float(t0)
        self.last_input = self._t0

    def state(self) -> URSimState:
        return URSimState(
            self.time,
            self._k,
            tuple(float(v) for v in self.q),
            tuple(float(v) for v in self.qd),
            self.running,
            self.tripped,
            self.watchdog_period is not None,
            self.session,
        )

    # ------------------------------------------------------------------ commands

    def start_script(self, stamp: float | None = None) -> bool:
        """Start a new control script (a new session); refused while the arm moves.

        A running script is stopped first (its session's commands are refused from then on).
        """
        t = self._stamp(stamp)
        if not self.at_rest:
            return self.refuse("start", "the arm is moving", t)
        if self.running:
            self.stop_program("replaced by a new script")
        self.session += 1
        self.running = True
        self.tripped = False
        self.watchdog_period = None
        self.mode = "idle"
        self._target = np.zeros(N_JOINTS)
        self._rate = np.zeros(N_JOINTS)
        self.last_input = max(self.last_input, t)
        self.counters["start"] += 1
        self.events.append(URSimEvent(t, "start", True, float(self.session)))
        return True

    def set_watchdog(self, min_frequency: float, stamp: float | None = None) -> bool:
        """Arm the watchdog: stop the program when no input comes within ``1 / min_frequency``
        [s] (``min_frequency`` [Hz], finite and > 0)."""
        f = _number(min_frequency)
        if not (math.isfinite(f) and f > 0.0):
            return self.refuse("set_watchdog", f"min_frequency {min_frequency!r} Hz", stamp)
        if not self.running:
            return self.refuse("set_watchdog", "the program is not running", stamp)
        self._input("set_watchdog", stamp, f)
        self.watchdog_period = 1.0 / f
        return True

    def kick_watchdog(self, stamp: float | None = None) -> bool:
        """An input update without a command."""
        if not self.running:
            return self.refuse("kick", "the program is not running", stamp)
        self._input("kick", stamp)
        return True

    def speed_j(self, qd: ArrayLike, a: float, t: float = 0.0, stamp: float | None = None) -> bool:
        """Move every joint speed linearly to ``qd`` [rad/s] (clipped to ``qd_limit``), the
        leading joint at ``a`` [rad/s^2] in [0, 40], the others scaled to arrive with it."""
        try:
            target = np.array(qd, dtype=float)
        except (TypeError, ValueError):
            return self.refuse("speedj", "the target is not 6 numbers", stamp)
        acc, hold = _number(a), _number(t)
        if target.shape != (N_JOINTS,) or not np.isfinite(target).all():
            return self.refuse("speedj", "the target is not 6 finite numbers", stamp)
        if not 0.0 <= acc <= UR_ACCELERATION_MAX:  # NaN too
            return self.refuse("speedj", f"acceleration {a!r} outside [0, 40] rad/s^2", stamp)
        if not (math.isfinite(hold) and hold >= 0.0):
            return self.refuse("speedj", f"time {t!r} s is not a finite number >= 0", stamp)
        if not self.running:
            return self.refuse("speedj", "the program is not running", stamp)
        self._input("speedj", stamp, acc)
        clipped = np.clip(target, -self._vmax, self._vmax)
        if (clipped != target).any():
            self.counters["speedj_clipped"] += 1
        self._ramp(clipped, acc)
        self.mode = "speed"
        return True

    def speed_stop(self, a: float = 10.0, stamp: float | None = None) -> bool:
        """Brake every joint to rest, the leading joint at ``a`` [rad/s^2] in (0, 40]."""
        acc = _number(a)
        if not 0.0 < acc <= UR_ACCELERATION_MAX:
            return self.refuse("speed_stop", f"deceleration {a!r} outside (0, 40] rad/s^2", stamp)
        if not self.running:
            return self.refuse("speed_stop", "the program is not running", stamp)
        self._input("speed_stop", stamp, acc)
        self._ramp(np.zeros(N_JOINTS), acc)
        self.mode = "idle" if self.at_rest else "stop"
        return True

    def stop_script(self, stamp: float | None = None) -> bool:
        """Stop the program (the arm brakes at ``program_stop_deceleration``)."""
        if not self.running:
            return self.refuse("stop_script", "the program is not running", stamp)
        self._input("stop_script", stamp)
        self.stop_program("stopScript")
        return True

    def refuse(self, command: str, reason: str, stamp: float | None = None) -> bool:
        """Count and log a refused command; ``False``."""
        self.counters["refused"] += 1
        self.counters[f"refused_{command}"] += 1
        self.events.append(URSimEvent(self._stamp(stamp), command, False, 0.0, reason))
        return False

    def stop_program(self, reason: str) -> None:
        """Stop the program: brake at ``program_stop_deceleration``, remove the watchdog."""
        self.running = False
        self.watchdog_period = None
        self._ramp(np.zeros(N_JOINTS), self.settings.program_stop_deceleration)
        self.mode = "idle" if self.at_rest else "program_stop"
        self.counters["program_stops"] += 1
        self.events.append(URSimEvent(self.time, "program_stop", True, 0.0, reason))

    # ------------------------------------------------------------------ stepping

    def step(self) -> None:
        """One step: :meth:`integrate`, then :meth:`check_watchdog`."""
        self.integrate()
        self.check_watchdog()

    def integrate(self) -> None:
        """Advance the arm by ``step_s``: speeds toward their targets at their rates, positions
        by the trapezoid of the speeds, clipped to the limits (speed into a limit zeroed)."""
        dt = self.dt
        self._k += 1
        v0 = self.qd
        change = self._rate * dt
        v1 = v0 + np.clip(self._target - v0, -change, change)
        q1 = self.q + 0.5 * (v0 + v1) * dt
        over = q1 > self._upper
        under = q1 < self._lower
        limit = over | under
        if limit.any():
            q1 = np.clip(q1, self._lower, self._upper)
            v1 = np.where((over & (v1 > 0.0)) | (under & (v1 < 0.0)), 0.0, v1)
            self.counters["limit_steps"] += 1
            for j in np.flatnonzero(limit & ~self._at_limit):
                self.events.append(URSimEvent(self.time, "joint_limit", True, float(j)))
        self._at_limit = limit
        self.q, self.qd = q1, v1
        if self.mode in ("stop", "program_stop") and not v1.any():
            self.mode = "idle"
            self.events.append(URSimEvent(self.time, "at_rest"))

    def check_watchdog(self) -> None:
        """Stop the program when the watchdog's time passed without an input."""
        if self.running and self.watchdog_period is not None:
            since = self.time - self.last_input
            if since > self.watchdog_period + 1e-9:
                self.tripped = True
                self.counters["watchdog_trips"] += 1
                self.events.append(
                    URSimEvent(
                        self.time,
                        "watchdog_trip",
                        True,
                        since,
                        f"no input for {since:.4f} s (watchdog {self.watchdog_period:.4f} s)",
                    )
                )
                self.stop_program("watchdog")

    # ------------------------------------------------------------------ helpers

    def _stamp(self, stamp: float | None) -> float:
        return self.time if stamp is None else float(stamp)

    def _input(self, command: str, stamp: float | None, value: float = 0.0) -> None:
        t = self._stamp(stamp)
        self.last_input = max(self.last_input, t)
        self.counters[command] += 1
        self.events.append(URSimEvent(t, command, True, value))

    def _ramp(self, target: FloatArray, a: float) -> None:
        """Speeds toward ``target``: the leading joint at ``a``, all arriving together."""
        change = np.abs(target - self.qd)
        lead = float(change.max())
        self._target = target
        self._rate = change * (a / lead) if lead > 0.0 else np.zeros(N_JOINTS)


# ----------------------------------------------------------------------------- the server

#: How long a SUBSCRIBE holds [s]; clients renew it.
LEASE_S = 1.0
#: Most state subscribers at once.
MAX_SUBSCRIBERS = 16
#: Most datagrams read per wake-up, commands waiting for their step, replies waiting.
MAX_PER_DRAIN = 1024
MAX_PENDING = 4096
MAX_WAITERS = 64
#: Most steps caught up before the socket is read again.
MAX_CATCHUP = 500
#: Oldest input time accepted, before the arrival [s]; a lag logged as an event [s].
MAX_STAMP_AGE_S = 0.5
LAG_EVENT_S = 0.02
#: Events sent in a STATS_REPLY.
STATS_EVENTS = 32

_Address = tuple[str, int]


def check_host(host: Any, allow_remote: bool = False) -> str:
    """An IPv4 address to listen on: a loopback one unless ``allow_remote``.

    Raises
    ------
    ConfigError
        Not an IPv4 address, or not loopback without ``allow_remote``.
    """
    expected = "an IPv4 loopback address such as 127.0.0.1 (others need allow_remote)"
    if not isinstance(host, str):
        raise ConfigError("ursim.host", host, expected)
    try:
        address = ipaddress.IPv4Address(host)
    except ValueError:
        raise ConfigError("ursim.host", host, expected) from None
    if not (address.is_loopback or allow_remote):
        raise ConfigError("ursim.host", host, expected)
    return host


def check_port(port: Any) -> int:
    """A UDP port in [0, 65535] (0: any free one)."""
    if isinstance(port, bool) or not isinstance(port, int) or not 0 <= port <= 65535:
        raise ConfigError("ursim.port", port, "an integer in [0, 65535] (0: a free port)")
    return port


class URSimServer:
    """The controller behind a UDP socket, stepped on the wall clock (:meth:`run`).

    Parameters
    ----------
    settings : URSimSettings or mapping
        The arm.
    host : str
        IPv4 address to listen on (loopback unless ``allow_remote``).
    port : int
        UDP port (0: a free one; :attr:`port` says which).
    allow_remote : bool
        Allow a non-loopback address.

    Raises
    ------
    ConfigError
        A bad setting, host or port.
    URSimError
        The socket cannot be opened.
    """

    def __init__(
        self,
        settings: URSimSettings | Mapping[str, Any] = DEFAULT_URSIM,
        host: str = "127.0.0.1",
        port: int = 0,
        *,
        allow_remote: bool = False,
    ) -> None:
        s = _settings(settings)
        host = check_host(host, allow_remote)
        port = check_port(port)
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        try:
            self.sock.bind((host, port))
        except OSError as exc:
            self.sock.close()
            raise URSimError(f"cannot listen on {host}:{port}: {exc}") from exc
        self.sock.setblocking(False)
        self.host = host
        self.port: int = self.sock.getsockname()[1]
        self.controller = SimulatedURController(s, t0=time.perf_counter())
        self.counters: Counter[str] = Counter()
        self.max_lag_s = 0.0
        self._pending: list[tuple[float, int, Datagram, _Address]] = []
        self._order = 0
        self._subscribers: dict[_Address, float] = {}
        self._stops: list[tuple[_Address, int, int]] = []
        self._starts: list[tuple[_Address, int, float]] = []
        self._outbox: list[tuple[bytes, _Address]] = []

    # ------------------------------------------------------------------ the loop

    def run(self, stop: threading.Event) -> None:
        """Step on the wall clock until ``stop`` is set."""
        c = self.controller
        if c.steps == 0:
            c.align(time.perf_counter())
        dt = c.dt
        while not stop.is_set():
            wait = c.time + dt - time.perf_counter()
            if wait > 0.0:
                select.select([self.sock], [], [], wait)
            now = time.perf_counter()  # before reading: what comes later is for later steps
            self._drain()
            n = 0
            first = c.time + dt
            while c.time + dt <= now and n < MAX_CATCHUP:
                c.integrate()
                self._apply(c.time)
                c.check_watchdog()
                self._resolve()
                n += 1
            if n:
                lag = now - first
                if n > 1:
                    self.counters["late_steps"] += n - 1
                if lag > self.max_lag_s:
                    self.max_lag_s = lag
                if lag > LAG_EVENT_S:
                    c.events.append(URSimEvent(now, "lag", True, lag, f"{n} steps caught up"))
                self._publish(now)
            # the replies after the state they are about (a stop's reply after the state at rest)
            for data, addr in self._outbox:
                self._send(data, addr)
            self._outbox.clear()

    def close(self) -> None:
        self.sock.close()

    # ------------------------------------------------------------------ input

    def _drain(self) -> None:
        for _ in range(MAX_PER_DRAIN):
            try:
                data, addr = self.sock.recvfrom(MAX_DATAGRAM + 1)
            except (BlockingIOError, InterruptedError):
                return
            except OSError:
                self.counters["recv_errors"] += 1
                return
            arrival = time.perf_counter()
            self.counters["datagrams"] += 1
            try:
                msg = decode(data, CLIENT_TYPES, MAX_DATAGRAM)
            except DatagramError as exc:
                self.counters["bad_datagrams"] += 1
                self.counters[f"bad_{exc.reason}"] += 1
                continue
            self._receive(msg, addr, arrival)

    def _receive(self, msg: Datagram, addr: _Address, arrival: float) -> None:
        if msg.kind is Msg.SUBSCRIBE:
            if addr in self._subscribers or len(self._subscribers) < MAX_SUBSCRIBERS:
                self._subscribers[addr] = arrival + LEASE_S
            else:
                self.counters["subscribers_refused"] += 1
        elif msg.kind is Msg.UNSUBSCRIBE:
            self._subscribers.pop(addr, None)
        elif msg.kind is Msg.STATS:
            body = json.dumps(self.stats()).encode("utf-8")
            self._send(encode(Msg.STATS_REPLY, msg.seq, 0, self.controller.time, body=body), addr)
        elif len(self._pending) >= MAX_PENDING:
            self.counters["dropped_commands"] += 1
        else:
            if msg.stamp == 0.0:
                stamp = arrival
            else:
                stamp = min(msg.stamp, arrival)
                if stamp < arrival - MAX_STAMP_AGE_S:
                    self.counters["old_stamps"] += 1
                    stamp = arrival - MAX_STAMP_AGE_S
            self._order += 1
            heapq.heappush(self._pending, (stamp, self._order, msg, addr))

    def _apply(self, upto: float) -> None:
        """The commands stamped up to ``upto`` [s], in time order."""
        while self._pending and self._pending[0][0] <= upto:
            stamp, _, msg, addr = heapq.heappop(self._pending)
            self._command(msg, addr, stamp)

    def _command(self, msg: Datagram, addr: _Address, stamp: float) -> None:
        c = self.controller
        kind = msg.kind
        if kind is Msg.START:
            if c.running:
                c.stop_program("replaced by a new script")
            if len(self._starts) < MAX_WAITERS:
                self._starts.append((addr, msg.seq, stamp))
            else:
                self._ack(addr, msg.seq, False)
            return
        name = {
            Msg.SET_WATCHDOG: "set_watchdog",
            Msg.KICK: "kick",
            Msg.SPEEDJ: "speedj",
            Msg.SPEEDSTOP: "speed_stop",
            Msg.STOP_SCRIPT: "stop_script",
        }[kind]
        v = msg.values
        if not c.running:
            ok = c.refuse(name, "the program is not running", stamp)
        elif msg.session != c.session:
            ok = c.refuse(name, f"session {msg.session}, running {c.session}", stamp)
        elif kind is Msg.SET_WATCHDOG:
            ok = c.set_watchdog(v[0], stamp)
        elif kind is Msg.KICK:
            ok = c.kick_watchdog(stamp)
        elif kind is Msg.SPEEDJ:
            ok = c.speed_j(v[:6], v[6], v[7], stamp)
        elif kind is Msg.SPEEDSTOP:
            ok = c.speed_stop(v[0], stamp)
        else:
            ok = c.stop_script(stamp)
        if kind in (Msg.KICK, Msg.SPEEDJ):
            return  # real-time: no reply
        if kind is Msg.SPEEDSTOP and ok and c.mode == "stop":
            if len(self._stops) < MAX_WAITERS:
                self._stops.append((addr, msg.seq, msg.session))
                return
            ok = False
        self._ack(addr, msg.seq, ok)

    def _resolve(self) -> None:
        """Reply to the stops that finished and start the scripts that can start."""
        c = self.controller
        if self._stops:
            waiting = []
            for addr, seq, session in self._stops:
                if not c.running or c.session != session or c.mode not in ("stop", "idle"):
                    self._ack(addr, seq, False)
                elif c.mode == "idle":
                    self._ack(addr, seq, True)
                else:
                    waiting.append((addr, seq, session))
            self._stops = waiting
        if self._starts and c.at_rest and not c.running:
            for addr, seq, stamp in self._starts:
                ok = c.start_script(stamp)
                self._ack(addr, seq, ok, c.session if ok else 0)
            self._starts = []

    # ------------------------------------------------------------------ output

    def _ack(self, addr: _Address, seq: int, ok: bool, value: int = 0) -> None:
        c = self.controller
        self._outbox.append((encode(Msg.ACK, seq, c.session, c.time, (int(ok), value)), addr))

    def _send(self, data: bytes, addr: _Address) -> None:
        try:
            self.sock.sendto(data, addr)
        except OSError:
            self.counters["send_errors"] += 1

    def _publish(self, now: float) -> None:
        st = self.controller.state()
        data = encode(Msg.STATE, st.step, st.session, st.stamp, (*st.q, *st.qd, st.flags))
        for addr, until in list(self._subscribers.items()):
            if until < now:
                del self._subscribers[addr]
                self.counters["subscribers_expired"] += 1
            else:
                self._send(data, addr)
        self.counters["states_sent"] += 1

    def stats(self) -> dict[str, Any]:
        """Counters, the state and the last notable events (not speedj or kick), as JSON."""
        c = self.controller
        events: list[dict[str, Any]] = []
        for e in reversed(c.events):
            if e.kind not in ("speedj", "kick"):
                events.append(asdict(e))
                if len(events) == STATS_EVENTS:
                    break
        return {
            "version": VERSION,
            "time": c.time,
            "steps": c.steps,
            "session": c.session,
            "running": c.running,
            "tripped": c.tripped,
            "mode": c.mode,
            "q": c.q.tolist(),
            "qd": c.qd.tolist(),
            "max_lag_s": self.max_lag_s,
            "subscribers": len(self._subscribers),
            "server": dict(self.counters),
            "controller": dict(c.counters),
            "events": events[::-1],
        }


_stand_in_port: int | None = None
_stand_in_lock = threading.Lock()


def use_port(port: int) -> None:
    """The controller's UDP port for the stand-in's interfaces built without one (those of
    ``URRTDERobot``); :func:`start_ursim` sets it.  Also :func:`hrcsafe.io.ursim_rtde.use_port`.

    Raises
    ------
    ConfigError
        Not an integer in [1, 65535].
    """
    global _stand_in_port
    if check_port(port) == 0:
        raise ConfigError("ursim.port", port, "an integer in [1, 65535]")
    with _stand_in_lock:
        _stand_in_port = port


def default_port() -> int:
    """The port set by :func:`use_port`.

    Raises
    ------
    URSimError
        None was set.
    """
    with _stand_in_lock:
        port = _stand_in_port
    if port is None:
        raise URSimError(
            "no port for the simulated UR controller: call hrcsafe.io.ursim_rtde.use_port(port) "
            "(or start it with start_ursim), or pass port= or a '127.0.0.1:PORT' host"
        )
    return port


def request_stats(port: int, host: str = "127.0.0.1", timeout_s: float = 2.0) -> dict[str, Any]:
    """The STATS of the controller at ``host:port`` (counters, state, the last events).

    Raises
    ------
    URSimError
        No valid reply within ``timeout_s`` [s].
    """
    port = check_port(port)
    host = check_host(host, allow_remote=True)
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as sock:
        sock.connect((host, port))
        seq = int.from_bytes(os.urandom(4), "little")
        deadline = time.perf_counter() + timeout_s
        try:
            sock.send(encode(Msg.STATS, seq, 0, time.perf_counter()))
            while (left := deadline - time.perf_counter()) > 0.0:
                sock.settimeout(left)
                try:
                    msg = decode(sock.recv(MAX_REPLY + 1), SERVER_TYPES)
                except DatagramError:
                    continue
                if msg.kind is Msg.STATS_REPLY and msg.seq == seq:
                    out: dict[str, Any] = json.loads(msg.body.decode("utf-8"))
                    return out
        except (OSError, ValueError) as exc:
            raise URSimError(
                f"no STATS from the simulated controller at {host}:{port}: {exc}"
            ) from exc
    raise URSimError(f"no STATS from the simulated controller at {host}:{port} in {timeout_s} s")


# ----------------------------------------------------------------------------- the process


def serve(
    host: str = "127.0.0.1",
    port: int = 0,
    q0: ArrayLike | None = None,
    settings: URSimSettings | Mapping[str, Any] = DEFAULT_URSIM,
    *,
    q_lower: ArrayLike | None = None,
    q_upper: ArrayLike | None = None,
    qd_limit: ArrayLike | None = None,
    step_s: float | None = None,
    program_stop_deceleration: float | None = None,
    allow_remote: bool = False,
    ready: Callable[[int], None] | None = None,
    stop: threading.Event | None = None,
    handle_signals: bool = True,
) -> None:
    """Run the simulated controller on ``host:port`` until ``stop`` is set (or SIGTERM/SIGINT).

    Parameters
    ----------
    host, port : str, int
        Where to listen (loopback only unless ``allow_remote``; port 0: a free one).
    q0 : array_like of 6 floats, optional
        Initial joint positions [rad] (default: ``settings.q0``).
    settings : URSimSettings or mapping
        The arm.
    q_lower, q_upper, qd_limit, step_s, program_stop_deceleration : optional
        Fields of ``settings`` given here instead ([rad], [rad], [rad/s], [s], [rad/s^2]).
    allow_remote : bool
        Allow a non-loopback address.
    ready : callable, optional
        Called with the port once the socket listens.
    stop : threading.Event, optional
        Set it to end the loop.
    handle_signals : bool
        In the main thread, SIGTERM and SIGINT set ``stop`` (the previous handlers come back
        afterwards).

    Raises
    ------
    ConfigError
        A bad setting, host or port.
    URSimError
        The socket cannot be opened.
    """
    s = _settings(
        settings,
        q0=q0,
        q_lower=q_lower,
        q_upper=q_upper,
        qd_limit=qd_limit,
        step_s=step_s,
        program_stop_deceleration=program_stop_deceleration,
    )
    server = URSimServer(s, host, port, allow_remote=allow_remote)
    stop_event = stop if stop is not None else threading.Event()
    previous: dict[signal.Signals, Any] = {}
    try:
        if handle_signals and threading.current_thread() is threading.main_thread():
            for sig in (signal.SIGTERM, signal.SIGINT):
                previous[sig] = signal.signal(sig, lambda *_: stop_event.set())
        if ready is not None:
            ready(server.port)
        server.run(stop_event)
    finally:
        server.close()
        for sig, handler in previous.items():
            signal.signal(sig, handler)


def _six(text: str) -> tuple[float, ...]:
    try:
        return tuple(float(v) for v in text.split(","))
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r}: expected comma-separated numbers") from None


def main(argv: Sequence[str] | None = None) -> int:
    """``python -m hrcsafe.io.ursim``: prints ``ready <port>`` once listening; 0 on SIGTERM or
    SIGINT, 2 on a bad argument or a port that cannot be opened."""
    parser = argparse.ArgumentParser(
        prog="python -m hrcsafe.io.ursim",
        description="A simulated UR controller for hrcsafe.io.ursim_rtde (UDP, 500 Hz).",
    )
    parser.add_argument("--host", default="127.0.0.1", help="IPv4 address (default 127.0.0.1)")
    parser.add_argument("--port", type=int, default=0, help="UDP port (0: a free one)")
    parser.add_argument("--allow-remote", action="store_true", help="allow a non-loopback host")
    for name, unit in (
        ("q0", "rad"),
        ("q-lower", "rad"),
        ("q-upper", "rad"),
        ("qd-limit", "rad/s"),
    ):
        parser.add_argument(f"--{name}", type=_six, help=f"6 comma-separated numbers [{unit}]")
    parser.add_argument("--step-s", type=float, help="integration step [s] (default 0.002)")
    parser.add_argument("--program-stop-deceleration", type=float, help="[rad/s^2] (default 10)")
    args = parser.parse_args(argv)
    table = {
        k: v
        for k, v in {
            "q0": args.q0,
            "q_lower": args.q_lower,
            "q_upper": args.q_upper,
            "qd_limit": args.qd_limit,
            "step_s": args.step_s,
            "program_stop_deceleration": args.program_stop_deceleration,
        }.items()
        if v is not None
    }

    def ready(port: int) -> None:
        print(f"ready {port}", flush=True)

    try:
        serve(
            args.host,
            args.port,
            settings=from_table(URSimSettings, table),
            allow_remote=args.allow_remote,
            ready=ready,
        )
    except HrcsafeError as exc:
        print(f"ursim: {exc}", file=sys.stderr)
        return 2
    return 0


class URSimProcess(subprocess.Popen[bytes]):
    """The controller's process (:func:`start_ursim`).

    Attributes
    ----------
    host, port : str, int
        Where it listens (give ``host`` to ``URRTDERobot``; :func:`start_ursim` makes ``port``
        the stand-in's default, else call :func:`use_port` with it).
    """

    host: str = "127.0.0.1"
    port: int = 0

    def close(self, timeout_s: float = 5.0) -> int:
        """SIGTERM, wait up to ``timeout_s`` [s] (then SIGKILL); the exit status."""
        if self.poll() is None:
            self.terminate()
            try:
                self.wait(timeout_s)
            except subprocess.TimeoutExpired:
                self.kill()
                self.wait()
        if self.stdout is not None:
            self.stdout.close()
        return int(self.returncode)

    def __exit__(
        self,
        exc_type: type[BaseException] | None,
        exc: BaseException | None,
        tb: TracebackType | None,
    ) -> None:
        self.close()
        super().__exit__(exc_type, exc, tb)


def _wait_ready(proc: URSimProcess, timeout_s: float) -> int:
    if proc.stdout is None:  # pragma: no cover - start_ursim opens it
        raise RobotConnectionError("the simulated UR controller's stdout is not a pipe")
    fd = proc.stdout.fileno()
    deadline = time.perf_counter() + timeout_s
    text = b""
    while b"\n" not in text:
        left = deadline - time.perf_counter()
        if left <= 0.0:
            raise RobotConnectionError(
                f"the simulated UR controller did not report ready within {timeout_s:g} s"
            )
        readable, _, _ = select.select([fd], [], [], left)
        if readable:
            chunk = os.read(fd, 256)
            if not chunk:
                code = proc.wait(timeout_s)
                raise RobotConnectionError(
                    f"the simulated UR controller exited with status {code} before it was "
                    "ready (its stderr says why)"
                )
            text += chunk
    line = text.split(b"\n", 1)[0].decode("ascii", "replace").strip()
    word, _, number_text = line.partition(" ")
    if word != "ready" or not number_text.isdigit() or not 0 < int(number_text) <= 65535:
        raise RobotConnectionError(f"the simulated UR controller said {line!r}, not 'ready <port>'")
    return int(number_text)


def start_ursim(
    port: int = 0,
    q0: ArrayLike | None = None,
    settings: URSimSettings | Mapping[str, Any] = DEFAULT_URSIM,
    *,
    q_lower: ArrayLike | None = None,
    q_upper: ArrayLike | None = None,
    qd_limit: ArrayLike | None = None,
    step_s: float | None = None,
    program_stop_deceleration: float | None = None,
    host: str = "127.0.0.1",
    allow_remote: bool = False,
    timeout_s: float = 10.0,
    python: str = sys.executable,
    make_default: bool = True,
) -> URSimProcess:
    """Start ``python -m hrcsafe.io.ursim`` and wait until it listens.

    Parameters
    ----------
    port : int
        UDP port (0: a free one, chosen by the process; see ``.port``).
    q0 : array_like of 6 floats, optional
        Initial joint positions [rad] (default ``settings.q0``).
    settings : URSimSettings or mapping
        The arm.
    q_lower, q_upper, qd_limit, step_s, program_stop_deceleration : optional
        Fields of ``settings`` given here instead ([rad], [rad], [rad/s], [s], [rad/s^2]).
    host, allow_remote : str, bool
        Where it listens (loopback unless ``allow_remote``).
    timeout_s : float
        Longest wait for its ``ready`` line [s] (> 0).
    python : str
        The interpreter.
    make_default : bool
        Make its port the stand-in's default (:func:`use_port`), so that
        ``URRTDERobot(proc.host, rtde_module="hrcsafe.io.ursim_rtde")`` reaches it.

    Returns
    -------
    URSimProcess
        The running process (a :class:`subprocess.Popen`); stop it with ``.close()``.

    Raises
    ------
    ConfigError
        A bad setting, host, port or timeout (before anything starts).
    RobotConnectionError
        The process did not report ready in time or exited (it is killed).
    """
    s = _settings(
        settings,
        q0=q0,
        q_lower=q_lower,
        q_upper=q_upper,
        qd_limit=qd_limit,
        step_s=step_s,
        program_stop_deceleration=program_stop_deceleration,
    )
    check_host(host, allow_remote)
    check_port(port)
    t = _number(timeout_s)
    if not (math.isfinite(t) and t > 0.0):
        raise ConfigError("ursim.timeout_s", timeout_s, "a finite number > 0 [s]")

    def csv(values: tuple[float, ...]) -> str:
        return ",".join(repr(v) for v in values)

    args = [
        python,
        "-m",
        "hrcsafe.io.ursim",
        f"--host={host}",
        f"--port={port}",
        f"--q0={csv(s.q0)}",
        f"--q-lower={csv(s.q_lower)}",
        f"--q-upper={csv(s.q_upper)}",
        f"--qd-limit={csv(s.qd_limit)}",
        f"--step-s={s.step_s!r}",
        f"--program-stop-deceleration={s.program_stop_deceleration!r}",
    ]
    if allow_remote:
        args.append("--allow-remote")
    try:
        proc = URSimProcess(args, stdin=subprocess.DEVNULL, stdout=subprocess.PIPE)
    except OSError as exc:
        raise RobotConnectionError(f"cannot start the simulated UR controller: {exc}") from exc
    try:
        proc.port = _wait_ready(proc, t)
    except BaseException:
        proc.kill()
        proc.close()
        raise
    proc.host = host
    if make_default:
        use_port(proc.port)
    return proc


if __name__ == "__main__":
    raise SystemExit(main())
