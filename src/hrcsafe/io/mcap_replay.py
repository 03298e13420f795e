"""Replay an MCAP log (:mod:`hrcsafe.io.mcap_log`) through the estimator and the safety filter.

Each logged cycle holds what the safety filter acted on (its time, the joint state, the fused
human state, the nominal command) and what it commanded.  A run with cameras in the loop also
logs the estimator's inputs: every camera frame it fused and every update (``/hrcsafe/
perception``: the time and the joint positions), and what the estimator was built with (the
``hrcsafe.perception`` metadata record: the cell's calibration, the estimator's settings, the
sensors' clock offset; :func:`record_perception`).

:func:`replay` builds the filter of the log's controller and settings (the ``hrcsafe``
metadata record) and, for a log with the estimator's inputs, the estimator of the run; it runs
the estimator on the logged frames at the logged updates, the filter on the human state that
comes out of it (``perception = "estimator"``) or on the logged human state (``"logged"``, the
only choice for a log without frames), and compares both with the log: with the same
controller and settings the largest differences are 0 (the log stores every float exactly,
JSON's shortest round-trip form; the filters, DAQP and the kernels are deterministic).  With
another controller or other settings it shows what those would have commanded on the same
inputs.

What a log does not replay: the nominal policy (its commands are replayed as logged, so a
speed-scaling function such as ``ssm`` does not act), cycles without a joint state (mode
``stop``: counted in ``skipped``), and the records a live run's log process dropped when it
fell behind (the ``hrcsafe_end`` record counts them; a replay of such a log can differ).
"""

from __future__ import annotations

import dataclasses
import json
import math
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
from hrcsafe.io.calibration_file import calibration_from_dict, calibration_to_dict
from hrcsafe.io.mcap_log import HUMAN_ARRAYS
from hrcsafe.robot.model import RobotModel
from hrcsafe.runtime.controllers import build_controller
from hrcsafe.runtime.estimator import HumanStateEstimator, PerceptionRecorder
from hrcsafe.runtime.settings import EstimatorSettings
from hrcsafe.runtime.stale_parts import StalePartBound
from hrcsafe.settings import ControllerSettings
from hrcsafe.tracking.frames import SkeletonFrame

FloatArray = NDArray[np.float64]

#: The metadata record of what the estimator was built with (:func:`record_perception`).
PERCEPTION_RECORD = "hrcsafe.perception"

#: ``replay``'s sources of the filter's human state.
PERCEPTIONS = ("auto", "estimator", "logged")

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
    perception : {"estimator", "logged"}
        Where the replayed filter's human state came from: the estimator re-run on the logged
        frames, or the logged human state.
    human_max_abs_diff : float or None
        Largest difference [m] between a replayed and the logged human state's joint
        positions (``inf`` when their validity differs; ``None``: the estimator not re-run).
    human_mismatches : int
        Cycles whose replayed human state differs from the logged one at all.
    estimator_updates : int
        Estimator updates replayed.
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
    perception: str = "logged"
    human_max_abs_diff: float | None = None
    human_mismatches: int = 0
    estimator_updates: int = 0


def _array(values: Any) -> FloatArray:
    """JSON numbers (``null`` for a non-finite value) as a float array."""
    return np.array(values, dtype=float)


def metadata(path: str | Path, name: str = "hrcsafe") -> dict[str, str]:
    """The log's metadata record ``name`` (:class:`LogError` when it has none)."""
    try:
        with open(path, "rb") as f:
            for record in make_reader(f).iter_metadata():
                if record.name == name:
                    return dict(record.metadata)
    except (OSError, ValueError, McapError) as exc:
        raise LogError(str(path), str(exc) or type(exc).__name__) from exc
    raise LogError(str(path), f"no {name!r} metadata record")


def cycles(path: str | Path) -> Iterator[LoggedCycle | None]:
    """The logged cycles in time order (``None`` for a cycle without a joint state)."""
    for _, cyc in _timed_cycles(path):
        yield cyc


def _timed_cycles(path: str | Path) -> Iterator[tuple[int, LoggedCycle | None]]:
    """:func:`cycles` with each cycle's log time [ns]."""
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
            yield ns, None
            continue
        kind = cmd["nominal"]["kind"]
        if kind not in _NOMINALS:
            raise LogError(str(path), f"unknown nominal command {kind!r}")
        yield (
            ns,
            LoggedCycle(
                float(cmd["t"]),
                _array(js["position"]),
                _array(js["velocity"]),
                _human(human),
                _NOMINALS[kind](_array(cmd["nominal"]["values"])),
                _array(cmd["qdd"]),
                str(cmd["mode"]),
            ),
        )


def _human(msg: dict[str, Any]) -> HumanState:
    """A logged ``hrcsafe.HumanState`` message as the state it was."""
    infl = msg["inflation"]
    arrays = {
        key: _array(msg[key]).reshape(-1, 4 if key == "quaternions" else 3) for key in HUMAN_ARRAYS
    }
    return HumanState(
        stamp=float("nan") if msg["stamp"] is None else float(msg["stamp"]),
        valid=bool(msg["valid"]),
        positions=arrays["positions"],
        velocities=arrays["velocities"],
        accelerations=arrays["accelerations"],
        quaternions=arrays["quaternions"],
        omega=arrays["omega"],
        alpha=arrays["alpha"],
        joint_valid=np.array(msg["joint_valid"], dtype=bool),
        reason=str(msg["reason"]),
        inflation=_array(infl) if infl else None,
    )


class LoggedUpdate(NamedTuple):
    """One logged update of the estimator: its runtime time [s], the joint positions [rad] it
    was given and the frames it fused, in order (log time ``ns``)."""

    ns: int
    t: float
    q: FloatArray
    frames: tuple[SkeletonFrame, ...]


def _frame(msg: dict[str, Any]) -> SkeletonFrame:
    """A logged ``hrcsafe.SkeletonFrame`` message as the frame it was (``null`` -> NaN)."""

    def num(x: Any) -> float:
        return float("nan") if x is None else float(x)

    return SkeletonFrame(
        camera_id=str(msg["camera_id"]),
        stamp=num(msg["stamp"]),
        positions=_array(msg["positions"]).reshape(-1, 3),
        quaternions=_array(msg["quaternions"]).reshape(-1, 4),
        valid=np.array(msg["valid"], dtype=bool),
        arrival=num(msg["arrival"]),
        body=int(msg["body"]),
    )


def updates(path: str | Path) -> list[LoggedUpdate]:
    """The estimator's logged updates (``/hrcsafe/perception``) in the order they ran, each
    with the camera frames logged for it (empty for a log without them)."""
    records: list[tuple[int, int, str, dict[str, Any]]] = []
    try:
        with open(path, "rb") as f:
            for _, channel, message in make_reader(f).iter_messages(log_time_order=False):
                topic = channel.topic
                if topic == "/hrcsafe/perception" or topic.startswith("/hrcsafe/camera/"):
                    records.append(
                        (message.log_time, message.sequence, topic, json.loads(message.data))
                    )
    except (OSError, ValueError, McapError) as exc:
        raise LogError(str(path), str(exc) or type(exc).__name__) from exc
    records.sort(key=lambda r: (r[0], r[1]))
    out: list[LoggedUpdate] = []
    pending: list[SkeletonFrame] = []
    try:
        for ns, _, topic, msg in records:
            if topic != "/hrcsafe/perception":
                pending.append(_frame(msg))
                continue
            if int(msg["frames"]) != len(pending):
                raise LogError(
                    str(path),
                    f"the estimator update at {ns} ns fused {msg['frames']} frames, "
                    f"{len(pending)} are logged for it",
                )
            out.append(LoggedUpdate(ns, float(msg["t"]), _array(msg["q"]), tuple(pending)))
            pending = []
    except (KeyError, TypeError, ValueError) as exc:
        if isinstance(exc, LogError):
            raise
        raise LogError(str(path), f"a malformed perception record ({exc})") from exc
    return out


def record_perception(estimator: HumanStateEstimator, recorder: PerceptionRecorder) -> None:
    """Make ``recorder`` (an MCAP log) record ``estimator``'s inputs: what it was built with
    (the ``hrcsafe.perception`` metadata record: the calibration, the settings, the sensors'
    clock offset [s], :math:`D_s` [m], the stale-part bound) now, every update's frames from
    then on."""
    recorder.add_metadata(
        PERCEPTION_RECORD,
        {
            "calibration": json.dumps(
                calibration_to_dict(estimator.calibration, estimator.skeleton)
            ),
            "estimator_settings": json.dumps(dataclasses.asdict(estimator.settings)),
            "sensor_offset_s": repr(float(estimator.sensor_offset_s)),
            "ds": repr(float(estimator.ds)),
            "stale_parts": json.dumps(
                None
                if (b := estimator.stale_parts) is None
                else {"human_speed": b.human_speed, "trusted_age_s": b.trusted_age_s}
            ),
        },
    )
    estimator.recorder = recorder


def estimator_of(meta: dict[str, str], robot: RobotModel) -> HumanStateEstimator:
    """The estimator a log's ``hrcsafe.perception`` record describes (no sources: it is fed
    the logged frames)."""
    skeleton = default_skeleton()
    try:
        calibration = calibration_from_dict(json.loads(meta["calibration"]), skeleton)
        table = json.loads(meta["estimator_settings"])
        settings = from_table(EstimatorSettings, table)
        if isinstance(table, dict) and "mirror_bone_tolerance" not in table:
            # logs written before the mirror-bone bound counted a bone never measured at its
            # adult maximum: the same skeleton without mirrors does
            skeleton = dataclasses.replace(skeleton, mirror=None)
        offset = float(meta["sensor_offset_s"])
        ds = float(meta["ds"])
        # logs written before the stale-part bound had none
        stale = json.loads(meta.get("stale_parts", "null"))
        stale_parts = None if stale is None else StalePartBound(**stale)
    except (KeyError, ValueError, TypeError) as exc:
        if isinstance(exc, ConfigError):
            raise
        raise ConfigError(
            PERCEPTION_RECORD,
            sorted(meta),
            "calibration, estimator_settings, sensor_offset_s, ds and optionally stale_parts "
            "(null or {human_speed, trusted_age_s}, numbers >= 0)",
        ) from exc
    return HumanStateEstimator(
        skeleton,
        robot,
        calibration,
        settings,
        ds,
        sensor_offset_s=offset,
        stale_parts=stale_parts,
    )


def human_difference(a: HumanState, b: HumanState) -> float:
    """Largest difference [m, or the arrays' units] between two human states' arrays at their
    valid joints (0 for two invalid states; ``inf`` when validity, shapes or valid joints
    differ)."""
    if a.valid != b.valid:
        return math.inf
    if not a.valid:
        return 0.0
    if a.positions.shape != b.positions.shape or not np.array_equal(a.joint_valid, b.joint_valid):
        return math.inf
    if (a.inflation is None) != (b.inflation is None):
        return math.inf
    v = a.joint_valid
    worst = 0.0
    for key in HUMAN_ARRAYS:
        x, y = np.asarray(getattr(a, key))[v], np.asarray(getattr(b, key))[v]
        worst = max(worst, float(np.max(np.abs(x - y), initial=0.0)))
    if a.inflation is not None and b.inflation is not None:
        worst = max(worst, float(np.max(np.abs(a.inflation - b.inflation), initial=0.0)))
    return worst if math.isfinite(worst) else math.inf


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
    perception: str = "auto",
) -> ReplayResult:
    """Run the estimator and the safety filter on the log's inputs and compare what they give
    with the log (module docstring).

    Parameters
    ----------
    path : str or Path
        The MCAP log.
    controller : str, optional
        Another controller than the log's (``cbf``, ``ssm``, ``zones``, ``none``).
    overrides : dict, optional
        ``[controller]`` keys changed from the log's settings.
    perception : {"auto", "estimator", "logged"}
        The filter's human state: the estimator re-run on the logged frames, the logged human
        state, or (``auto``) the first when the log has the estimator's inputs.

    Raises
    ------
    LogError
        When the file is not a readable hrcsafe log, or ``perception = "estimator"`` for a log
        without the estimator's inputs.
    ConfigError
        For an unknown controller, a bad setting or an unknown ``perception``.
    """
    if perception not in PERCEPTIONS:
        raise ConfigError("perception", perception, " or ".join(repr(p) for p in PERCEPTIONS))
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
    estimator: HumanStateEstimator | None = None
    ups: list[LoggedUpdate] = []
    if perception != "logged":
        try:
            est_meta = metadata(path, PERCEPTION_RECORD)
        except LogError:
            if perception == "estimator":
                raise
        else:
            ups = updates(path)
            if ups:
                estimator = estimator_of(est_meta, robot)
        if estimator is None and perception == "estimator":
            raise LogError(str(path), "no estimator updates logged (a run without cameras)")
    n = skipped = mismatches = human_mismatches = 0
    worst = 0.0
    human_worst: float | None = None if estimator is None else 0.0
    first: float | None = None
    modes: dict[str, int] = {}
    k = 0
    human: HumanState | None = None
    for ns, cyc in _timed_cycles(path):
        if estimator is not None:
            # the updates due by this cycle, in the order they ran (one at the cycle's own
            # step comes before the filter, as in the runtime)
            while k < len(ups) and ups[k].ns <= ns:
                human = _update(estimator, ups[k])
                k += 1
        if cyc is None:
            skipped += 1
            continue
        used = cyc.human
        if estimator is not None:
            used = human if human is not None else HumanState.invalid(cyc.t, 1, "no perception yet")
            d = human_difference(used, cyc.human)
            human_worst = max(human_worst or 0.0, d)
            human_mismatches += d > 0.0
        out = filt.step(cyc.t, cyc.q, cyc.qd, used, cyc.nominal)
        n += 1
        modes[out.mode] = modes.get(out.mode, 0) + 1
        diff = float(np.max(np.abs(out.qdd - cyc.qdd), initial=0.0))
        worst = max(worst, diff)
        if out.mode != cyc.mode:
            mismatches += 1
        if first is None and (diff > 0.0 or out.mode != cyc.mode):
            first = cyc.t
    return ReplayResult(
        n,
        skipped,
        worst,
        mismatches,
        first,
        name,
        modes,
        "logged" if estimator is None else "estimator",
        human_worst,
        human_mismatches,
        k,
    )


def _update(estimator: HumanStateEstimator, up: LoggedUpdate) -> HumanState:
    """One logged update replayed as the runtime ran it (an exception: an invalid state)."""
    try:
        estimator.process(up.frames, up.t + estimator.sensor_offset_s)
        return estimator.estimate(up.t, up.q)
    except Exception as exc:  # as SafetyRuntime._perceive
        return HumanState.invalid(up.t, 1, f"perception failed: {type(exc).__name__}: {exc}")
