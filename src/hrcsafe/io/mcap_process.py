"""An MCAP log written by a process of its own, so that logging does not delay the safety cycle.

:class:`~hrcsafe.io.mcap_log.McapLog` encodes every cycle as JSON and compresses it in the
caller's thread: in a 500 Hz wall-clock loop that is most of the cycle's time (measured on the
live loop-back, 2 cores: with the log in the loop the period's p99 was 12.5 ms against 3.9 ms
without).  :class:`McapLogProcess` has the same observer interface (``log(t, cmd, human)``,
``log.frame(t, frame)``, ``log.perception(t, q, frames)``, ``log.add_metadata``, a context
manager); in the loop it only copies what the log needs (the joint state, the command, the
human state, the barrier rows, the capsules, the frames: a few kB of arrays) into a bounded
queue.  A child process (``spawn``) holds the :class:`McapLog` and writes the
same file as the in-loop log would, message for message.

The child is started with ``multiprocessing``'s ``spawn`` method, which imports the caller's
main module again: a script that builds a :class:`McapLogProcess` (or calls
:func:`hrcsafe.cell.live.run_live` with a log) must keep its top-level code under
``if __name__ == "__main__":`` (the ``hrcsafe`` command does).

When the writer falls behind and the queue is full, the record is dropped and counted
(:attr:`McapLogProcess.dropped`, also written to the file's ``hrcsafe_end`` metadata record at
the end): a log never blocks the loop.
"""

from __future__ import annotations

import dataclasses
import multiprocessing as mp
import queue
from collections.abc import Sequence
from pathlib import Path
from typing import Any, NamedTuple, cast

import numpy as np
from numpy.typing import NDArray

from hrcsafe._closing import Closing
from hrcsafe.errors import OutputError
from hrcsafe.human.state import HumanState
from hrcsafe.runtime.filter import Command
from hrcsafe.tracking.frames import SkeletonFrame

FloatArray = NDArray[np.float64]

#: Records the queue holds before new ones are dropped: at 500 Hz a cycle and an estimator
#: update each, 10 s of backlog (a few kB each: tens of MB at most).  A writer that falls
#: behind for less than that (a loaded machine: the runtime at a real-time priority, the writer
#: niced) catches up, at the latest when the log is closed.
QUEUE_RECORDS = 10000
#: The writer process's niceness increment (lower CPU priority than the runtime's).
WRITER_NICENESS = 10
#: How long [s] :meth:`McapLogProcess.close` waits for the writer to finish the file.
CLOSE_TIMEOUT_S = 60.0


class _Kinematics(NamedTuple):
    """What the log reads of :class:`~hrcsafe.robot.model.RobotKinematics`."""

    q: FloatArray
    qd: FloatArray
    capsule_a: FloatArray
    capsule_b: FloatArray


class _Cycle(NamedTuple):
    """What the log reads of a :class:`~hrcsafe.runtime.filter.Command` (copied)."""

    qdd: FloatArray
    mode: str
    reason: str
    nominal: Any
    rows: tuple[Any, ...]
    kinematics: _Kinematics | None
    cycle_us: float


def _copy(x: Any) -> Any:
    return np.array(x, copy=True) if isinstance(x, np.ndarray) else x


def _snapshot(cmd: Command) -> _Cycle:
    kin = cmd.kinematics
    k = (
        None
        if kin is None
        else _Kinematics(
            np.array(kin.q), np.array(kin.qd), np.array(kin.capsule_a), np.array(kin.capsule_b)
        )
    )
    rows = tuple(type(r)(*(_copy(v) for v in r)) for r in cmd.rows[:1])
    nominal = type(cmd.nominal)(*(_copy(v) for v in cmd.nominal))
    return _Cycle(
        np.array(cmd.qdd), str(cmd.mode), str(cmd.reason), nominal, rows, k, float(cmd.cycle_us)
    )


def _run_writer(
    records: Any,
    ready: Any,
    path: str,
    robot_name: str,
    capsule_file: str,
    scene_period: float,
    metadata: dict[str, str] | None,
) -> None:  # pragma: no cover - runs in the child process (tested through its file)
    """The child: a :class:`McapLog` fed from ``records`` until the ``end`` record."""
    import os

    from hrcsafe.human.skeleton import default_skeleton
    from hrcsafe.io.mcap_log import McapLog
    from hrcsafe.robot.model import RobotModel

    # the log may lag; the safety cycle and the cameras may not: the writer yields the CPU
    os.nice(WRITER_NICENESS)
    try:
        robot = RobotModel.load(robot_name, capsule_file or None)
        log = McapLog(path, robot, default_skeleton(), scene_period, metadata)
    except Exception as exc:
        ready.put(("error", f"{type(exc).__name__}: {exc}"))
        return
    with log:
        ready.put(("ready",))
        while True:
            item = records.get()
            if item[0] == "cycle":
                _, t, cyc, human = item
                log(t, cast(Command, cyc), human)
            elif item[0] == "frame":
                log.frame(item[1], item[2])
            elif item[0] == "perception":
                log.perception(item[1], item[2], item[3])
            elif item[0] == "metadata":
                log.add_metadata(item[1], item[2])
            else:  # "end"
                log.add_metadata("hrcsafe_end", {"dropped_records": str(item[1])})
                return


class McapLogProcess(Closing):
    """:class:`~hrcsafe.io.mcap_log.McapLog` in a child process (module docstring).

    Parameters
    ----------
    path : str or Path
        The MCAP file.
    robot_name, capsule_file : str
        The arm's model (the child loads it for the scene's capsules and the joint names).
    scene_period : float
        Period [s] of the 3-D scene messages.
    metadata : dict, optional
        The ``hrcsafe`` metadata record (replay reads it).

    Raises
    ------
    OutputError
        The child could not open the file, or did not start within its timeout.
    """

    def __init__(
        self,
        path: str | Path,
        robot_name: str,
        capsule_file: str = "",
        scene_period: float = 0.04,
        metadata: dict[str, str] | None = None,
    ) -> None:
        self.path = Path(path)
        ctx = mp.get_context("spawn")
        self._queue: Any = ctx.Queue(QUEUE_RECORDS)
        self._ready: Any = ctx.Queue()
        self._proc = ctx.Process(
            target=_run_writer,
            args=(self._queue, self._ready, str(self.path), robot_name, capsule_file,
                  float(scene_period), metadata),
            name="hrcsafe-mcap-writer",
            daemon=True,
        )  # fmt: skip
        self._proc.start()
        try:
            msg = self._ready.get(timeout=CLOSE_TIMEOUT_S)
        except queue.Empty:
            self._proc.kill()
            raise OutputError(str(self.path), "the MCAP writer process did not start") from None
        if msg[0] != "ready":
            self._proc.join(5.0)
            raise OutputError(str(self.path), str(msg[1]))
        self.dropped = 0
        self.records = 0
        self._closed = False

    def _put(self, item: tuple[Any, ...]) -> None:
        if self._closed:
            raise OutputError(str(self.path), "the MCAP log is closed")
        try:
            self._queue.put_nowait(item)
            self.records += 1
        except queue.Full:
            self.dropped += 1

    def __call__(self, t: float, cmd: Command, human: HumanState) -> None:
        """Queue one cycle (copies of what the log writes; never blocks)."""
        h = dataclasses.replace(
            human, **{f.name: _copy(getattr(human, f.name)) for f in dataclasses.fields(human)}
        )
        self._put(("cycle", float(t), _snapshot(cmd), h))

    def frame(self, t: float, frame: SkeletonFrame) -> None:
        """Queue one camera frame (never blocks)."""
        self._put(("frame", float(t), frame))

    def perception(self, t: float, q: FloatArray, frames: Sequence[SkeletonFrame]) -> None:
        """Queue one update of the estimator (:meth:`McapLog.perception`; never blocks)."""
        self._put(("perception", float(t), np.array(q, dtype=float), list(frames)))

    def add_metadata(self, name: str, data: dict[str, str]) -> None:
        """Queue a metadata record (:meth:`McapLog.add_metadata`)."""
        self._put(("metadata", str(name), {str(k): str(v) for k, v in data.items()}))

    def close(self) -> None:
        """Let the writer finish the file (waits up to :data:`CLOSE_TIMEOUT_S`); idempotent."""
        if self._closed:
            return
        self._closed = True
        try:
            self._queue.put(("end", self.dropped), timeout=CLOSE_TIMEOUT_S)
        except queue.Full:  # pragma: no cover - a writer stuck for a minute
            self._proc.kill()
        self._proc.join(CLOSE_TIMEOUT_S)
        if self._proc.is_alive():  # pragma: no cover
            self._proc.kill()
            raise OutputError(str(self.path), "the MCAP writer did not finish in time")
        if self._proc.exitcode != 0:
            raise OutputError(
                str(self.path), f"the MCAP writer failed (exit code {self._proc.exitcode})"
            )
