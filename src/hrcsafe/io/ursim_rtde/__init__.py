"""A stand-in for ur_rtde's ``rtde_control`` and ``rtde_receive``, for the simulated controller.

:class:`~hrcsafe.io.ur_rtde.URRTDERobot` imports ``<rtde_module>.rtde_control`` and
``<rtde_module>.rtde_receive``; with ``rtde_module="hrcsafe.io.ursim_rtde"`` it gets the classes
of this package, which talk over UDP on the loopback interface to the process of
:mod:`hrcsafe.io.ursim` (the datagram format is documented there)::

    from hrcsafe.io import ursim_rtde
    from hrcsafe.io.ursim import start_ursim
    from hrcsafe.io.ur_rtde import URRTDERobot

    proc = start_ursim(q0=[0.0, -1.57, 1.57, -1.57, -1.57, 0.0])
    ursim_rtde.use_port(proc.port)
    robot = URRTDERobot("127.0.0.1", rtde_module="hrcsafe.io.ursim_rtde")

The port
    ur_rtde's interfaces take a host name only (RTDE has one fixed port, 30004), and
    ``URRTDERobot`` checks ``ur.host`` as a host name or an IP address, so
    ``"127.0.0.1:PORT"`` cannot pass through it.  The interfaces built without a port therefore
    talk to the port set by :func:`use_port` (one simulated controller per process at a time);
    built directly, they also take ``port=`` or a ``"127.0.0.1:PORT"`` host.
    :func:`~hrcsafe.io.ursim.start_ursim` sets that port (``make_default=True``).  Only loopback
    hosts are accepted: every command carries the sender's ``perf_counter`` as its input time,
    which only means something on the controller's own machine.

Each interface owns one UDP socket and a daemon thread that renews the state subscription (the
controller streams the state at every step) and reads the socket every
:data:`THREAD_PERIOD_S`; the caller's reads read it too (:meth:`Link.pump`), at most once
every :data:`READ_EVERY_S`, and a request reads it while it waits for its reply.  So the
newest state is what a read returns, and the thread wakes 100 times a second instead of at
every datagram: a Python thread that wakes for each state would take the interpreter's lock
from the control loop 500 times a second (ur_rtde receives in a C++ thread).  The thread ends
when the interface is disconnected or garbage collected.
"""

from __future__ import annotations

import ipaddress
import math
import socket
import threading
import time
from collections import deque
from collections.abc import Sequence

from hrcsafe.errors import ConfigError
from hrcsafe.io.ursim import (
    MAX_REPLY,
    SERVER_TYPES,
    Datagram,
    DatagramError,
    Msg,
    URSimError,
    URSimState,
    check_port,
    decode,
    default_port,
    encode,
    state_from_datagram,
    use_port,
)

__all__ = ["Link", "default_port", "resolve", "use_port"]

#: A receive interface is connected while its last state is younger than this [s].
STALE_S = 0.1
#: A control interface raises when its last state is older than this [s] (lost connection).
LOST_S = 0.5
#: How often the state subscription is renewed [s] (the controller holds it for 1 s).
RENEW_S = 0.25
#: How often the receiving thread reads the socket [s].
THREAD_PERIOD_S = 0.01
#: A read within this long [s] of the last one takes the state that one found.
READ_EVERY_S = 5e-4


def resolve(hostname: str, port: int | None = None) -> tuple[str, int]:
    """The loopback IPv4 address and port of ``hostname`` (``"127.0.0.1"``, ``"localhost"``,
    ``"127.0.0.1:PORT"``); the port: ``port``, else the host's, else :func:`default_port`.

    Raises
    ------
    URSimError
        Not a loopback host, a bad port, or no port at all.
    """
    if not isinstance(hostname, str):
        raise URSimError(f"host {hostname!r}: expected a string")
    host, sep, port_text = hostname.rpartition(":") if ":" in hostname else (hostname, "", "")
    if sep and not port_text.isdigit():
        raise URSimError(f"host {hostname!r}: the port after ':' is not a number")
    if host == "localhost":
        host = "127.0.0.1"
    try:
        loopback = ipaddress.IPv4Address(host).is_loopback
    except ValueError:
        loopback = False
    if not loopback:
        raise URSimError(
            f"host {hostname!r}: the simulated UR controller is reached on 127.0.0.1 only"
        )
    chosen = port if port is not None else int(port_text) if sep else default_port()
    try:
        if check_port(chosen) == 0:
            raise URSimError(f"port {chosen!r}: expected an integer in [1, 65535]")
    except ConfigError as exc:
        raise URSimError(str(exc)) from None
    return host, chosen


class Link:
    """One UDP socket to the controller and a daemon thread that receives from it.

    It keeps the newest state (by stamp), routes replies to the requests waiting for them, and
    renews the state subscription.  Datagrams that do not decode are dropped and counted
    (:attr:`bad_datagrams`).

    Parameters
    ----------
    host, port : str, int
        The controller.
    name : str
        The thread's name.
    record : int
        Keep the last ``record`` states with their arrival times (0: none).
    """

    def __init__(self, host: str, port: int, name: str, record: int = 0) -> None:
        if isinstance(record, bool) or not isinstance(record, int) or record < 0:
            raise URSimError(f"record must be an integer >= 0, got {record!r}")
        self.address = (host, port)
        self.bad_datagrams = 0
        self._sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        try:
            self._sock.connect(self.address)  # only the controller's datagrams come in
        except OSError as exc:
            self._sock.close()
            raise URSimError(f"cannot open a UDP socket to {host}:{port}: {exc}") from exc
        self._sock.setblocking(False)  # both threads read without waiting
        self._cond = threading.Condition()
        self._state: URSimState | None = None
        self._rx = -math.inf
        self._replies: dict[int, Datagram] = {}
        self._waiting: set[int] = set()
        self._seq = 0
        self._refused = False  # an ICMP "port unreachable" came since the last datagram
        self._pumped = -math.inf
        self._closed = threading.Event()
        self._history: deque[tuple[float, URSimState]] | None = (
            deque(maxlen=record) if record else None
        )
        self._thread = threading.Thread(target=self._run, name=name, daemon=True)
        self._thread.start()

    # ------------------------------------------------------------------ sending

    def send(self, kind: Msg, values: Sequence[float] = (), session: int = 0) -> int:
        """Send a datagram stamped now; its request number.

        Raises
        ------
        URSimError
            The socket failed (the controller is gone) or the link is closed.
        """
        with self._cond:
            self._seq = (self._seq + 1) & 0xFFFFFFFF
            seq = self._seq
        self._send(kind, values, session, seq)
        return seq

    def _send(self, kind: Msg, values: Sequence[float], session: int, seq: int) -> None:
        if self._closed.is_set():
            raise URSimError("the interface is disconnected")
        data = encode(kind, seq, session, time.perf_counter(), values)
        try:
            self._sock.send(data)
        except OSError as exc:
            raise URSimError(
                f"lost the connection to the simulated UR controller at {self._where}: {exc!r}"
            ) from exc

    def request(
        self, kind: Msg, values: Sequence[float] = (), session: int = 0, timeout_s: float = 5.0
    ) -> Datagram:
        """Send and wait for the reply (ACK or STATS_REPLY).

        Raises
        ------
        URSimError
            No reply within ``timeout_s`` [s], no state for ``LOST_S`` while waiting, the
            controller's port refused, or the socket failed.
        """
        with self._cond:
            self._seq = (self._seq + 1) & 0xFFFFFFFF
            seq = self._seq
            self._waiting.add(seq)
        try:
            sent = time.perf_counter()
            self._send(kind, values, session, seq)
            deadline = sent + timeout_s
            with self._cond:
                while seq not in self._replies:
                    now = time.perf_counter()
                    left = deadline - now
                    silent = now - max(self._rx, sent)
                    if left <= 0.0 or self._closed.is_set() or self._refused or silent > LOST_S:
                        raise URSimError(
                            f"no reply to {kind.name} from the simulated UR controller at "
                            f"{self._where} (lost connection: waited {timeout_s - left:.3f} s, "
                            f"no state for {silent:.3f} s)"
                        )
                    self._cond.wait(min(left, 0.001))
                    self.pump()
                return self._replies.pop(seq)
        finally:
            with self._cond:
                self._waiting.discard(seq)
                self._replies.pop(seq, None)

    # ------------------------------------------------------------------ state

    def state(self) -> URSimState | None:
        """The newest state received (None before the first)."""
        with self._cond:
            return self._state

    def age(self) -> float:
        """Time since the newest state arrived [s] (inf before the first)."""
        with self._cond:
            return time.perf_counter() - self._rx

    def history(self) -> list[tuple[float, URSimState]]:
        """The recorded states with their arrival times [s] (``perf_counter``)."""
        with self._cond:
            return list(self._history) if self._history is not None else []

    def pump(self, every: float = 0.0) -> None:
        """Read what is waiting on the socket in the calling thread (the newest state even when
        the receiving thread has not run lately); nothing when the last read was less than
        ``every`` [s] ago."""
        now = time.perf_counter()
        if now - self._pumped < every:
            return
        self._pumped = now
        for _ in range(1024):
            try:
                data = self._sock.recv(MAX_REPLY + 1)
            except BlockingIOError:  # nothing waiting
                return
            except OSError:  # an ICMP error: the controller's port is closed
                self._note_refused()
                return
            self._accept(data)

    def subscribe(self) -> None:
        """Ask for the state stream now (the thread renews it)."""
        self._send(Msg.SUBSCRIBE, (), 0, 0)

    # ------------------------------------------------------------------ the thread

    def _run(self) -> None:
        renew = 0.0
        while not self._closed.is_set():
            now = time.perf_counter()
            if now >= renew:
                renew = now + RENEW_S
                try:
                    self._sock.send(encode(Msg.SUBSCRIBE, 0, 0, now))
                except OSError:
                    pass  # the controller is not there (yet): the state goes stale
            try:
                self.pump()
            except ValueError:  # pragma: no cover - the socket was closed under the read
                return
            self._closed.wait(THREAD_PERIOD_S)

    def _note_refused(self) -> None:
        with self._cond:
            self._refused = True
            self._cond.notify_all()

    def _accept(self, data: bytes) -> None:
        arrival = time.perf_counter()
        try:
            msg = decode(data, SERVER_TYPES)
            state = state_from_datagram(msg) if msg.kind is Msg.STATE else None
        except DatagramError:
            with self._cond:
                self.bad_datagrams += 1
            return
        with self._cond:
            self._refused = False
            if state is not None:
                if self._state is None or state.stamp > self._state.stamp:
                    self._state = state
                    self._rx = arrival
                    if self._history is not None:
                        self._history.append((arrival, state))
            elif msg.seq in self._waiting:
                self._replies[msg.seq] = msg
                self._cond.notify_all()

    def close(self) -> None:
        """Unsubscribe (best effort), end the thread, close the socket."""
        if self._closed.is_set():
            return
        try:
            self._sock.send(encode(Msg.UNSUBSCRIBE, 0, 0, time.perf_counter()))
        except OSError:
            pass
        self._closed.set()
        with self._cond:
            self._cond.notify_all()
        if self._thread is not threading.current_thread():
            self._thread.join(1.0)
        self._sock.close()

    @property
    def closed(self) -> bool:
        return self._closed.is_set()

    @property
    def _where(self) -> str:
        return f"{self.address[0]}:{self.address[1]}"
