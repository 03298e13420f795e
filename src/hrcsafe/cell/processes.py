"""The processes a live run or a calibration starts, and the clock they share with it.

A loop-back cell (``[[publishers]]`` in the live configuration) plays its cameras with
``hrcsafe publish-skeleton`` processes (:mod:`hrcsafe.cell.publisher`):
:func:`start_publishers` starts them (at a lower CPU priority than the safety loop,
:data:`~hrcsafe.cell.realtime.CHILD_NICENESS`) and stops them on exit, :func:`wait_ready` waits
until each has computed its frames, and :func:`start_epoch` tells them the system time of
their cameras' time 0, on which the runtime's :class:`SensorClock` reads the frames' stamps.
"""

from __future__ import annotations

import contextlib
import math
import os
import subprocess
import sys
import time
from collections.abc import Iterator, Mapping, Sequence
from contextlib import contextmanager
from typing import TYPE_CHECKING

from hrcsafe.cell.config import LiveConfig
from hrcsafe.cell.realtime import CHILD_NICENESS
from hrcsafe.errors import ConfigError, HrcsafeError
from hrcsafe.human.skeleton import Skeleton

if TYPE_CHECKING:  # the live extra's transport, imported when a stream is opened
    from hrcsafe.io.zenoh_stream import ZenohSkeletonSource

#: How long [s] the runtime waits for its publisher processes to be ready (they import the
#: package and compute their frames first).
PUBLISHER_READY_S = 120.0
#: Time [s] between the publishers being ready and their cameras' time 0.
EPOCH_LEAD_S = 0.5


def open_stream(config: LiveConfig, skeleton: Skeleton) -> tuple[ZenohSkeletonSource, SensorClock]:
    """The configuration's skeleton stream: one subscription per ``[[cameras]]`` entry (its
    topic, the ``[transport]`` endpoints and ROS 2 domain), on a :class:`SensorClock` whose
    epoch the caller sets (and ``source.clock_offset_s``, the stamps' system time of 0)."""
    from hrcsafe.io.zenoh_stream import ZenohSkeletonSource, zenoh_config

    clock = SensorClock()
    source = ZenohSkeletonSource(
        {c.id: config.topic(c) for c in config.cameras},
        skeleton.joint_names,
        zenoh_config(listen=config.transport.listen, connect=config.transport.connect),
        clock,
        clock_offset_s=0.0,
        domain_id=config.transport.domain_id,
    )
    return source, clock


class SensorClock:
    """The cameras' clock: system time [s] since their ``epoch`` (``-inf`` before it is set)."""

    def __init__(self) -> None:
        self.epoch = math.inf

    def now(self) -> float:
        return time.time() - self.epoch


def publisher_command(
    source: str,
    cameras: Sequence[str],
    endpoint: str,
    domain_id: int = 0,
    topics: Mapping[str, str] | None = None,
) -> list[str]:
    """The command line of a ``hrcsafe publish-skeleton`` process (``topics``: camera id ->
    topic, for cameras on another topic than the default)."""
    cmd = [sys.executable, "-m", "hrcsafe", "publish-skeleton", source, "--connect", endpoint]
    cmd += ["--domain-id", str(int(domain_id))]
    for cid in cameras:
        cmd += ["--camera", cid]
    for cid, topic in (topics or {}).items():
        cmd += ["--topic", f"{cid}={topic}"]
    cmd += ["--wait-epoch", "--quiet"]
    return cmd


def publisher_commands(config: LiveConfig, scenario_source: str) -> list[list[str]]:
    """The command lines of the ``[[publishers]]`` processes: each plays its cameras into the
    first ``[transport] listen`` endpoint, in the configuration's ROS 2 domain, every camera on
    the topic the runtime subscribes to."""
    endpoint = config.transport.listen[0] if config.transport.listen else ""
    out = []
    for pub in config.publishers:
        if not endpoint:
            raise ConfigError("transport.listen", [], "an endpoint the publishers connect to")
        topics = {c.id: config.topic(c) for c in config.cameras if c.id in pub.cameras}
        out.append(
            publisher_command(
                pub.source or scenario_source,
                pub.cameras,
                endpoint,
                config.transport.domain_id,
                topics,
            )
        )
    return out


@contextmanager
def start_publishers(
    config: LiveConfig, scenario_source: str
) -> Iterator[list[subprocess.Popen[str]]]:
    """Start the ``[[publishers]]`` processes (:func:`publisher_commands`); stop them on exit."""
    procs: list[subprocess.Popen[str]] = []
    try:
        for cmd in publisher_commands(config, scenario_source):
            proc = subprocess.Popen(
                cmd,
                stdin=subprocess.PIPE,
                stdout=subprocess.PIPE,
                text=True,
                env={**os.environ, "HRCSAFE_QUIET_COMPILE": "1"},
            )
            procs.append(proc)
            # the cameras may wait for the safety loop, never the loop for them
            with contextlib.suppress(OSError):
                os.setpriority(os.PRIO_PROCESS, proc.pid, os.nice(0) + CHILD_NICENESS)
        yield procs
    finally:
        for p in procs:
            if p.poll() is None:
                p.terminate()
        for p in procs:
            try:
                p.wait(timeout=5.0)
            except subprocess.TimeoutExpired:
                p.kill()


def wait_ready(procs: Sequence[subprocess.Popen[str]], timeout: float) -> None:
    """Wait until every publisher has said ``ready`` (it has computed its frames), at most
    ``timeout`` [s] in all; :class:`~hrcsafe.errors.HrcsafeError` for one that did not."""
    deadline = time.monotonic() + timeout
    for p in procs:
        if p.stdout is None:
            raise HrcsafeError("a skeleton publisher was started without a pipe")
        line = ""
        while time.monotonic() < deadline:
            line = p.stdout.readline()
            if line.startswith("ready") or not line:
                break
        if not line.startswith("ready"):
            raise HrcsafeError(
                f"the skeleton publisher {p.args!r} did not get ready (exit code {p.poll()})"
            )


def start_epoch(procs: Sequence[subprocess.Popen[str]], epoch: float) -> None:
    """Tell every publisher the system time [s] of its cameras' time 0 (``epoch <t>``)."""
    for p in procs:
        if p.stdin is None:
            raise HrcsafeError("a skeleton publisher was started without a pipe")
        p.stdin.write(f"epoch {epoch!r}\n")
        p.stdin.flush()
