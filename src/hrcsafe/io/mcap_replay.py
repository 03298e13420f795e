"""Replay an MCAP log (:mod:`hrcsafe.io.mcap_log`) through the safety filter.

Each logged cycle holds what the safety filter acted on (its time, the joint state, the fused
human state, the nominal command) and what it commanded.  :func:`replay` builds the filter of
the log's controller and settings (the file's ``hrcsafe`` metadata record), runs it on those
inputs in order and compares its commands with the logged ones: with the same controller and
settings the largest difference is 0 (the log stores every float exactly, JSON's shortest
round-trip form; DAQP and the kernels are deterministic).  With another controller or other
settings it shows what those would have commanded on the same inputs.

What a log does not replay: the perception (the camera frames are not logged yet: the human
state is replayed as fused), the nominal policy (its commands are replayed as logged, so a
speed-scaling function such as ``ssm`` does not act), and cycles without a joint state (mode
``stop``: counted in ``skipped``).
"""

from __future__ import annotations

import dataclasses
import json
from collections.abc import Iterator
from pathlib import Path
from typing import Any, NamedTuple

import numpy as np
from mcap.exceptions import McapError
from mcap.reader import make_reader
from numpy.typing import NDArray

from hrcsafe.config import from_table
from hrcsafe.control.nominal import (
    CartesianAcceleration,
    JointAcceleration,
    JointVelocity,
    NominalCommand,
)
from hrcsafe.errors import ConfigError, HrcsafeError
from hrcsafe.human.skeleton import default_skeleton
from hrcsafe.human.state import HumanState
from hrcsafe.io.mcap_log import HUMAN_ARRAYS
from hrcsafe.robot.model import RobotModel
from hrcsafe.runtime.controllers import build_controller
from hrcsafe.settings import ControllerSettings

FloatArray = NDArray[np.float64]

_NOMINALS: dict[str, type[Any]] = {
    "CartesianAcceleration": CartesianAcceleration,
    "JointAcceleration": JointAcceleration,
    "JointVelocity": JointVelocity,
}


class LogError(HrcsafeError):
    """An MCAP log that is not a readable hrcsafe log.

    Attributes
    ----------
    path : str
        The file.
    reason : str
        What is wrong with it.
    """

    def __init__(self, path: str, reason: str) -> None:
        self._init_args = (path, reason)
        self.path = path
        self.reason = reason
        super().__init__(f"{path} is not a replayable hrcsafe log: {reason}")


class LoggedCycle(NamedTuple):
    """One logged safety cycle: the filter's inputs and its command."""

    t: float
    q: FloatArray
    qd: FloatArray
    human: HumanState
    nominal: NominalCommand
    qdd: FloatArray
    mode: str


class ReplayResult(NamedTuple):
    """The outcome of :func:`replay`.

    Attributes
    ----------
    cycles : int
        Cycles replayed.
    skipped : int
        Logged cycles without a joint state (not replayable).
    max_abs_diff : float
        Largest difference [rad/s^2] between a replayed and the logged joint acceleration.
    mode_mismatches : int
        Cycles whose replayed mode differs from the logged one.
    first_mismatch_t : float or None
        Time [s] of the first cycle that differs at all (``None``: none).
    controller : str
        The controller replayed.
    modes : dict of str to int
        Cycles per replayed mode.
    """

    cycles: int
    skipped: int
    max_abs_diff: float
    mode_mismatches: int
    first_mismatch_t: float | None
    controller: str
    modes: dict[str, int]


def _array(values: Any) -> FloatArray:
    """JSON numbers (``null`` for a non-finite value) as a float array."""
    return np.array(values, dtype=float)


def metadata(path: str | Path) -> dict[str, str]:
    """The log's ``hrcsafe`` metadata record."""
    try:
        with open(path, "rb") as f:
            for record in make_reader(f).iter_metadata():
                if record.name == "hrcsafe":
                    return dict(record.metadata)
    except (OSError, ValueError, McapError) as exc:
        raise LogError(str(path), str(exc) or type(exc).__name__) from exc
    raise LogError(str(path), "no 'hrcsafe' metadata record")


def cycles(path: str | Path) -> Iterator[LoggedCycle | None]:
    """The logged cycles in time order (``None`` for a cycle without a joint state)."""
    by_time: dict[int, dict[str, Any]] = {}
    topics = ["/joint_states", "/hrcsafe/command", "/hrcsafe/human"]
    try:
        with open(path, "rb") as f:
            for _, channel, message in make_reader(f).iter_messages(
                topics=topics, log_time_order=True
            ):
                by_time.setdefault(message.log_time, {})[channel.topic] = json.loads(message.data)
    except (OSError, ValueError, McapError) as exc:
        raise LogError(str(path), str(exc) or type(exc).__name__) from exc
    for ns in sorted(by_time):
        rec = by_time[ns]
        cmd, human = rec.get("/hrcsafe/command"), rec.get("/hrcsafe/human")
        if cmd is None or human is None:
            raise LogError(str(path), f"the cycle at {ns} ns lacks its command or human state")
        js = rec.get("/joint_states")
        if js is None:
            yield None
            continue
        kind = cmd["nominal"]["kind"]
        if kind not in _NOMINALS:
            raise LogError(str(path), f"unknown nominal command {kind!r}")
        infl = human["inflation"]
        arrays = {
            key: _array(human[key]).reshape(-1, 4 if key == "quaternions" else 3)
            for key in HUMAN_ARRAYS
        }
        state = HumanState(
            stamp=float("nan") if human["stamp"] is None else float(human["stamp"]),
            valid=bool(human["valid"]),
            positions=arrays["positions"],
            velocities=arrays["velocities"],
            accelerations=arrays["accelerations"],
            quaternions=arrays["quaternions"],
            omega=arrays["omega"],
            alpha=arrays["alpha"],
            joint_valid=np.array(human["joint_valid"], dtype=bool),
            reason=str(human["reason"]),
            inflation=_array(infl) if infl else None,
        )
        yield LoggedCycle(
            float(cmd["t"]),
            _array(js["position"]),
            _array(js["velocity"]),
            state,
            _NOMINALS[kind](_array(cmd["nominal"]["values"])),
            _array(cmd["qdd"]),
            str(cmd["mode"]),
        )


def settings_of(meta: dict[str, str]) -> ControllerSettings:
    """The controller settings a log was written with (checked as any settings)."""
    try:
        table = json.loads(meta["controller_settings"])
    except (KeyError, ValueError) as exc:
        raise ConfigError(
            "controller_settings",
            meta.get("controller_settings"),
            "the log's controller settings (a JSON object)",
        ) from exc
    return from_table(ControllerSettings, table)


def settings_record(settings: ControllerSettings) -> str:
    """``settings`` as the JSON of the log's ``controller_settings`` metadata."""
    return json.dumps(dataclasses.asdict(settings))


def run_metadata(
    scenario: Any, controller: str, preset: str, settings: ControllerSettings
) -> dict[str, str]:
    """The ``hrcsafe`` metadata record :func:`replay` reads: the scenario's name, robot and
    capsule file, the path speed [m/s], the controller, the preset and its settings."""
    return {
        "scenario": str(scenario.name),
        "controller": controller,
        "preset": preset,
        "robot": str(scenario.robot.name),
        "capsule_file": str(scenario.robot.capsule_file or ""),
        "path_speed": repr(float(scenario.path.speed)),
        "controller_settings": settings_record(settings),
    }


def replay(
    path: str | Path,
    controller: str | None = None,
    overrides: dict[str, Any] | None = None,
) -> ReplayResult:
    """Run the safety filter on the log's inputs and compare its commands (module docstring).

    Parameters
    ----------
    path : str or Path
        The MCAP log.
    controller : str, optional
        Another controller than the log's (``cbf``, ``ssm``, ``zones``, ``none``).
    overrides : dict, optional
        ``[controller]`` keys changed from the log's settings.

    Raises
    ------
    LogError
        When the file is not a readable hrcsafe log.
    ConfigError
        For an unknown controller or a bad setting.
    """
    meta = metadata(path)
    settings = settings_of(meta)
    if overrides:
        settings = from_table(ControllerSettings, overrides, base=settings)
    name = controller or meta.get("controller", "cbf")
    robot = RobotModel.load(meta.get("robot", "ur5"), meta.get("capsule_file") or None)
    filt, _ = build_controller(
        name,
        robot,
        default_skeleton(),
        settings,
        path_speed=float(meta.get("path_speed", "0.5")),
    )
    n = skipped = mismatches = 0
    worst = 0.0
    first: float | None = None
    modes: dict[str, int] = {}
    for cyc in cycles(path):
        if cyc is None:
            skipped += 1
            continue
        out = filt.step(cyc.t, cyc.q, cyc.qd, cyc.human, cyc.nominal)
        n += 1
        modes[out.mode] = modes.get(out.mode, 0) + 1
        diff = float(np.max(np.abs(out.qdd - cyc.qdd), initial=0.0))
        worst = max(worst, diff)
        if out.mode != cyc.mode:
            mismatches += 1
        if first is None and (diff > 0.0 or out.mode != cyc.mode):
            first = cyc.t
    return ReplayResult(n, skipped, worst, mismatches, first, name, modes)
