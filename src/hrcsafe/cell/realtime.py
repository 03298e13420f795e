"""Real-time scheduling of the live runtime: the safety loop before the cameras and the log.

On a shared computer the safety loop competes with the skeleton publishers, the log writer and
everything else for the CPU.  Linux gives a thread two ways ahead of that:

* **a real-time policy**: ``SCHED_FIFO`` at a priority in 1..99 runs the thread as soon as it
  is ready, before every normal (``SCHED_OTHER``) thread; it needs the ``CAP_SYS_NICE``
  capability or an ``rtprio`` limit (``/etc/security/limits.conf``: ``@realtime - rtprio 90``),
  as on a PREEMPT_RT robot computer set up for ur_rtde;
* **CPU affinity**: the thread runs only on the CPUs given (one kept free of other work:
  ``isolcpus``), so that no other process shares its caches.

:func:`apply_realtime` asks for both for the calling thread (the loop's: call it from the
thread that runs :meth:`~hrcsafe.runtime.runtime.SafetyRuntime.run`, after the threads that
must not inherit them, such as the transport's, have started) and says what it got: a cell
whose computer refuses is still run (normal scheduling, reported), never silently.  The child
processes a live run starts (publishers, the log writer) run at a lower CPU priority
(:data:`CHILD_NICENESS`).
"""

from __future__ import annotations

import os
from typing import NamedTuple

#: The niceness increment of the processes a live run starts (publishers; the log writer has
#: its own, :data:`hrcsafe.io.mcap_process.WRITER_NICENESS`).
CHILD_NICENESS = 5


class RealtimeResult(NamedTuple):
    """What :func:`apply_realtime` got.

    Attributes
    ----------
    policy : str
        ``"fifo"`` (``SCHED_FIFO``) or ``"other"`` (normal scheduling).
    priority : int
        The real-time priority (0 with ``"other"``).
    cpus : tuple of int
        The CPUs the thread may run on.
    problems : tuple of str
        What was asked for and refused, and why (empty: everything applied).
    """

    policy: str
    priority: int
    cpus: tuple[int, ...]
    problems: tuple[str, ...]

    def as_dict(self) -> dict[str, object]:
        """The result for a JSON summary."""
        return {
            "policy": self.policy,
            "priority": self.priority,
            "cpus": list(self.cpus),
            "problems": list(self.problems),
        }


def apply_realtime(priority: int, cpus: tuple[int, ...] = ()) -> RealtimeResult:
    """Run the calling thread with ``SCHED_FIFO`` at ``priority`` (0: leave the policy) on
    ``cpus`` (empty: leave the affinity); what cannot be applied is reported, not raised.

    Parameters
    ----------
    priority : int
        0 or a real-time priority in [1, 99].
    cpus : tuple of int
        CPU numbers (each must be one this process may use).

    Raises
    ------
    ValueError
        For a priority outside [0, 99] or a negative CPU number (a programming error: the
        live configuration checks its values before).
    """
    if not (isinstance(priority, int) and not isinstance(priority, bool) and 0 <= priority <= 99):
        raise ValueError(f"priority must be an integer in [0, 99], not {priority!r}")
    if any(not isinstance(c, int) or c < 0 for c in cpus):
        raise ValueError(f"cpus must be CPU numbers >= 0, not {cpus!r}")
    problems: list[str] = []
    if cpus:
        try:
            os.sched_setaffinity(0, set(cpus))
        except (OSError, AttributeError) as exc:
            problems.append(f"CPU affinity {sorted(cpus)} refused: {exc}")
    policy, prio = "other", 0
    if priority:
        try:
            os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(priority))
            policy, prio = "fifo", priority
        except (OSError, AttributeError) as exc:
            problems.append(
                f"SCHED_FIFO priority {priority} refused ({exc}): give the user CAP_SYS_NICE "
                "or an rtprio limit, or set [realtime] priority = 0"
            )
    try:
        got = tuple(sorted(os.sched_getaffinity(0)))
    except AttributeError:  # not Linux
        got = ()
    return RealtimeResult(policy, prio, got, tuple(problems))


def normal_scheduling() -> None:
    """Give the calling thread normal scheduling back (the end of a live run in a process
    that goes on, a test)."""
    try:
        os.sched_setscheduler(0, os.SCHED_OTHER, os.sched_param(0))
    except (OSError, AttributeError):
        pass
