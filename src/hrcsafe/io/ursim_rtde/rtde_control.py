"""``RTDEControlInterface`` of the stand-in: commands to the simulated UR controller."""

from __future__ import annotations

import math
import time as _time
import weakref
from collections.abc import Sequence

from hrcsafe.io.ur_rtde import N_JOINTS, UR_ACCELERATION_MAX
from hrcsafe.io.ursim import Msg, URSimError
from hrcsafe.io.ursim_rtde import LOST_S, READ_EVERY_S, Link, resolve

__all__ = ["RTDEControlInterface"]


class RTDEControlInterface:
    """ur_rtde's control interface, against the simulated controller.

    Building it "uploads the control script": the controller stops a running one and starts a
    new session once the arm is at rest.  As in ur_rtde:

    * ``speedJ`` and ``kickWatchdog`` are real-time: sent, not waited for; they return False
      without sending when the newest state says the program is not running (or runs another
      interface's script);
    * ``setWatchdog``, ``speedStop`` and ``stopScript`` wait for the controller's reply
      (``speedStop`` until the arm is at rest); no reply in time raises :class:`URSimError`,
      as ur_rtde raises on a lost connection;
    * ``speedJ`` raises ``ValueError`` for an acceleration outside [0, 40] rad/s^2 or NaN
      (ur_rtde's ``std::range_error`` / ``std::invalid_argument``);
    * every command raises :class:`URSimError` when no state came for ``LOST_S`` = 0.5 s.

    Parameters
    ----------
    hostname : str
        ``"127.0.0.1"``, ``"localhost"`` or ``"127.0.0.1:PORT"``.
    frequency, flags, ur_cap_port, rt_priority
        ur_rtde's arguments, accepted and not used.
    port : int, optional
        The controller's port (default: the host's, else :func:`~hrcsafe.io.ursim_rtde.use_port`).
    timeout_s : float
        Longest wait for a reply [s] (``speedStop``: plus the time to brake).

    Raises
    ------
    URSimError
        A host that is not loopback, no port, no reply, or the controller refused to start.
    """

    def __init__(
        self,
        hostname: str,
        frequency: float = -1.0,
        flags: int = 0,
        ur_cap_port: int = 50002,
        rt_priority: int = 0,
        *,
        port: int | None = None,
        timeout_s: float = 5.0,
    ) -> None:
        host, p = resolve(hostname, port)
        if not (math.isfinite(timeout_s) and timeout_s > 0.0):
            raise URSimError(f"timeout_s must be > 0 s, got {timeout_s!r}")
        self._timeout_s = float(timeout_s)
        self._link = Link(host, p, "ursim-rtde-control")
        self._finalizer = weakref.finalize(self, self._link.close)
        try:
            self._link.subscribe()
            reply = self._link.request(Msg.START, (), 0, self._timeout_s)
        except BaseException:
            self.disconnect()
            raise
        if not reply.values[0]:
            self.disconnect()
            raise URSimError(f"the simulated UR controller at {host}:{p} refused to start")
        self._session = int(reply.values[1])
        # the reply comes just before the first state of the new session: wait for that state,
        # so that a command right away is not refused on an older one
        deadline = _time.perf_counter() + self._timeout_s
        while not self._session_seen():
            if _time.perf_counter() > deadline:
                self.disconnect()
                raise URSimError(
                    f"no state of the new session from the simulated UR controller at {host}:{p}"
                )
            _time.sleep(0.001)

    # ------------------------------------------------------------------ real-time commands

    def speedJ(self, qd: Sequence[float], acceleration: float = 0.5, time: float = 0.0) -> bool:
        """Accelerate linearly in joint space to the speeds ``qd`` [rad/s], the leading joint
        at ``acceleration`` [rad/s^2]; ``time`` [s] as in ur_rtde (not used)."""
        a = float(acceleration)
        if math.isnan(a):
            raise ValueError("speedJ: the acceleration is not a number")
        if not 0.0 <= a <= UR_ACCELERATION_MAX:
            raise ValueError(f"speedJ: the acceleration {a} is not within [0;40]")
        values = [float(v) for v in qd]
        if len(values) != N_JOINTS:
            raise ValueError(f"speedJ: {len(values)} joint speeds, expected {N_JOINTS}")
        return self._realtime(Msg.SPEEDJ, (*values, a, float(time)))

    def kickWatchdog(self) -> bool:
        """An input update for the watchdog."""
        return self._realtime(Msg.KICK, ())

    # ------------------------------------------------------------------ waited for

    def setWatchdog(self, min_frequency: float = 10.0) -> bool:
        """Stop the program when no input comes within ``1 / min_frequency`` s [Hz]."""
        return self._waited(Msg.SET_WATCHDOG, (float(min_frequency),), self._timeout_s)

    def speedStop(self, a: float = 10.0) -> bool:
        """Brake to rest, the leading joint at ``a`` [rad/s^2]; returns once at rest."""
        a = float(a)
        state = self._link.state()
        braking = 0.0
        if state is not None and math.isfinite(a) and a > 0.0:
            braking = max(abs(v) for v in state.qd) / a
        return self._waited(Msg.SPEEDSTOP, (a,), self._timeout_s + braking)

    def stopScript(self) -> None:
        """Stop the control script (the arm brakes); nothing when it is not running."""
        if self._running():
            self._link.request(Msg.STOP_SCRIPT, (), self._session, self._timeout_s)

    # ------------------------------------------------------------------ status

    def isProgramRunning(self) -> bool:
        """This interface's control script runs."""
        return self._running()

    def isConnected(self) -> bool:
        """A state was received (read off the socket) within the last ``LOST_S`` = 0.5 s."""
        if self._link.closed:
            return False
        self._link.pump(READ_EVERY_S)
        return self._link.age() < LOST_S

    def disconnect(self) -> None:
        """Close the connection (the program keeps running until its watchdog or a stop)."""
        self._finalizer()

    @property
    def session(self) -> int:
        """The control session (script) this interface started (not in ur_rtde)."""
        return self._session

    # ------------------------------------------------------------------ helpers

    def _session_seen(self) -> bool:
        self._link.pump(READ_EVERY_S)
        state = self._link.state()
        return state is not None and state.session == self._session

    def _running(self) -> bool:
        self._link.pump(READ_EVERY_S)
        state = self._link.state()
        if state is None or self._link.age() > LOST_S:
            raise URSimError(
                "lost the connection to the simulated UR controller: no state for "
                f"{self._link.age():.3f} s"
            )
        return state.running and state.session == self._session

    def _realtime(self, kind: Msg, values: Sequence[float]) -> bool:
        if not self._running():
            return False
        self._link.send(kind, values, self._session)
        return True

    def _waited(self, kind: Msg, values: Sequence[float], timeout_s: float) -> bool:
        if not self._running():
            return False
        reply = self._link.request(kind, values, self._session, timeout_s)
        return bool(reply.values[0])
