"""``RTDEReceiveInterface`` of the stand-in: the latest state of the simulated UR controller."""

from __future__ import annotations

import math
import time
import weakref
from collections.abc import Sequence

from hrcsafe.io.ursim import URSimError, URSimState
from hrcsafe.io.ursim_rtde import READ_EVERY_S, STALE_S, Link, resolve

__all__ = ["RTDEReceiveInterface"]


class RTDEReceiveInterface:
    """The joint state streamed by the simulated controller (ur_rtde's receive interface).

    A daemon thread keeps the newest state; :meth:`isConnected` is False when none arrived for
    ``STALE_S`` = 0.1 s.  The getters return the newest state's values (ur_rtde's too keep the
    last values after the connection drops).

    Parameters
    ----------
    hostname : str
        ``"127.0.0.1"``, ``"localhost"`` or ``"127.0.0.1:PORT"``.
    frequency, variables, verbose, use_upper_range_registers, rt_priority
        ur_rtde's arguments, accepted and not used (the controller streams every step).
    port : int, optional
        The controller's port (default: the host's, else :func:`~hrcsafe.io.ursim_rtde.use_port`).
    record : int
        Keep the last ``record`` states for :meth:`history` (0: none).
    connect_timeout_s : float
        Longest wait for the first state [s].

    Raises
    ------
    URSimError
        A host that is not loopback, no port, or no state within ``connect_timeout_s``.
    """

    def __init__(
        self,
        hostname: str,
        frequency: float = -1.0,
        variables: Sequence[str] | None = None,
        verbose: bool = False,
        use_upper_range_registers: bool = False,
        rt_priority: int = 0,
        *,
        port: int | None = None,
        record: int = 0,
        connect_timeout_s: float = 2.0,
    ) -> None:
        host, p = resolve(hostname, port)
        if not (math.isfinite(connect_timeout_s) and connect_timeout_s > 0.0):
            raise URSimError(f"connect_timeout_s must be > 0 s, got {connect_timeout_s!r}")
        self._link = Link(host, p, "ursim-rtde-receive", record)
        self._finalizer = weakref.finalize(self, self._link.close)
        deadline = time.perf_counter() + connect_timeout_s
        while self._link.state() is None:
            if time.perf_counter() > deadline:
                self.disconnect()
                raise URSimError(
                    f"no state from the simulated UR controller at {host}:{p} within "
                    f"{connect_timeout_s:g} s"
                )
            time.sleep(0.002)
            self._link.pump()

    def isConnected(self) -> bool:
        """A state was received (read off the socket) within the last 0.1 s."""
        if self._link.closed:
            return False
        self._link.pump(READ_EVERY_S)
        return self._link.age() < STALE_S

    def getActualQ(self) -> list[float]:
        """Joint positions [rad] of the newest state."""
        return list(self.latest().q)

    def getActualQd(self) -> list[float]:
        """Joint speeds [rad/s] of the newest state."""
        return list(self.latest().qd)

    def disconnect(self) -> None:
        """Stop receiving (the thread ends, the socket closes)."""
        self._finalizer()

    # ------------------------------------------------------------------ not in ur_rtde

    def latest(self) -> URSimState:
        """The newest state (with its stamp and the program flags).

        Raises
        ------
        URSimError
            No state yet (cannot happen after the constructor).
        """
        state = self._link.state()
        if state is None:  # pragma: no cover - the constructor waits for one
            raise URSimError("no state received from the simulated UR controller")
        return state

    def history(self) -> list[tuple[float, URSimState]]:
        """The last ``record`` states with their arrival times [s] (``perf_counter``)."""
        return self._link.history()

    @property
    def bad_datagrams(self) -> int:
        """Datagrams received that did not decode (dropped)."""
        return self._link.bad_datagrams
