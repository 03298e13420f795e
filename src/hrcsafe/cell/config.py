"""The configuration of a live cell (``hrcsafe live CONFIG``): a TOML file, validated.

A live configuration names a **scenario** (a built-in name or a ``.toml`` path, relative to
the configuration file) for everything a simulated run also needs: the robot model, the
nominal path, the controller and loop settings, the estimator's settings (``[tracking]``)
and, for a loop-back test, the person and the simulated cameras the publishers play.  Its own
tables say what is live:

.. code-block:: toml

    scenario = "handover"      # robot, path, [controller], [loop], [tracking]
    preset = "default"         # or "paper"
    duration_s = 20.0          # 0: until Ctrl-C (or --duration)
    status_period_s = 0.5      # the status line on stderr

    [robot]
    backend = "sim"            # "sim": a simulated UR controller process; "ur": a UR arm
    host = ""                  # "ur": the robot's address

    [ur]                       # the UR adapter (hrcsafe.io.ur_rtde.URSettings), both backends
    watchdog_time = 0.02

    [transport]                # the skeleton stream (Zenoh, hrcsafe.io.zenoh_stream)
    listen = ["tcp/127.0.0.1:7450"]
    connect = []
    domain_id = 0

    [[cameras]]                # one per camera the runtime subscribes to
    id = "main"                # topic "hrcsafe/skeleton/main" unless `topic` is given

    [[publishers]]             # loop-back: processes the runtime starts (publish-skeleton)
    cameras = ["main"]         # the scenario's simulated cameras this process plays

    [log]
    mcap = "live.mcap"         # "" : no log; relative to the working directory

    [calibration]              # the cell's calibration (hrcsafe calibrate writes the file)
    file = "cell-calibration.json"   # relative to the configuration file
    main = "main"              # the camera that sees the marker
    marker_in_main = {xyz = [0.1, 0.2, 1.5], rpy = [0.0, 3.14, 0.0]}   # [m], [rad]
    marker_in_robot = {xyz = [0.3, -0.3, 0.0], rpy = [0.0, 0.0, 0.0]}
    standing_s = 3.0           # how long the person stands still for ``hrcsafe calibrate``

Camera transforms, covariances and the Skeleton Bones reference come from the calibration
file (``[calibration] file``, :mod:`hrcsafe.io.calibration_file`, written by ``hrcsafe
calibrate``: eq. 18 and eq. 20 on frames of the person standing still); without one, from the
scenario's simulated set-up (as :func:`hrcsafe.sim.loop.simulate` does: right for a loop-back,
and then the camera ids must be the scenario's).  The loop runs at the bridge period
(``loop.bridge_period``, which is also the UR adapter's ``ur.period``).
"""

from __future__ import annotations

import math
import tomllib
from dataclasses import MISSING, dataclass
from pathlib import Path
from typing import Any

from hrcsafe.config import (
    MAX_SETTINGS_FILE_BYTES,
    Instance,
    Number,
    Numbers,
    Settings,
    choice,
    custom,
    instance,
    integer,
    number,
    numbers,
    optional,
    read_limited,
    sequence,
    text,
)
from hrcsafe.errors import ConfigError, GeometryError
from hrcsafe.geometry.transforms import RigidTransform
from hrcsafe.settings import PRESETS

#: Longest live run [s] (a day); ``duration_s = 0`` runs until interrupted.
MAX_LIVE_S = 86400.0


#: Bad examples of a list-of-strings field (the settings tests try each).
_BAD_STRINGS = {
    "nan": math.nan,
    "inf": math.inf,
    "wrong_type": "tcp/127.0.0.1:7450",
    "out_of_range": [""],
}


def _strings(key: str, value: Any) -> tuple[str, ...]:
    if not isinstance(value, list | tuple) or not all(isinstance(v, str) and v for v in value):
        raise ConfigError(key, value, "a list of non-empty strings")
    if len(value) > 16:
        raise ConfigError(key, value, "at most 16 entries")
    return tuple(value)


@dataclass(frozen=True)
class LiveRobot(Settings):
    """``[robot]``: the arm the runtime drives.

    Attributes
    ----------
    backend : {"sim", "ur"}
        ``sim``: a simulated UR controller in its own process on the wall clock
        (:mod:`hrcsafe.io.ursim`), driven through the same adapter as a real arm; ``ur``: a UR
        arm through ``ur_rtde`` (:class:`~hrcsafe.io.ur_rtde.URRTDERobot`).
    host : str
        The robot's address (``ur``; ``sim`` runs on 127.0.0.1).
    program_stop_deceleration : float
        ``sim``: the simulated controller's braking when its program stops (watchdog, script
        stopped) [rad/s^2].
    """

    section = "robot"

    backend: str = choice("sim", options=("sim", "ur"))
    host: str = text("", empty=True)
    program_stop_deceleration: float = number(10.0, lo=1.0, hi=40.0, unit="rad/s^2")


@dataclass(frozen=True)
class LiveTransport(Settings):
    """``[transport]``: the Zenoh session of the skeleton stream.

    Attributes
    ----------
    listen, connect : list of str
        Zenoh endpoints (``tcp/127.0.0.1:7450``) the runtime listens on / connects to;
        multicast scouting is always off.
    domain_id : int
        The ROS 2 domain of the topics' key expressions (rmw_zenoh).
    """

    section = "transport"

    listen: tuple[str, ...] = custom(
        ("tcp/127.0.0.1:7450",), _strings, "a list of Zenoh endpoints", bad=_BAD_STRINGS
    )
    connect: tuple[str, ...] = custom((), _strings, "a list of Zenoh endpoints", bad=_BAD_STRINGS)
    domain_id: int = integer(0, lo=0, hi=232)


@dataclass(frozen=True)
class LiveCamera(Settings):
    """``[[cameras]]``: one camera the runtime subscribes to.

    Attributes
    ----------
    id : str
        The camera id (a camera of the calibration file; without one, of the scenario's
        ``[tracking]`` set-up).
    topic : str
        Its topic ("" : ``hrcsafe/skeleton/<id>``).
    position_var : tuple of 3 float, optional
        The variances [m^2] of its joint positions along its own axes, which ``hrcsafe
        calibrate`` writes into the calibration file (unset: the paper's,
        :class:`~hrcsafe.tracking.settings.FusionCamera`).
    quaternion_var : tuple of 4 float, optional
        The variances of its joint quaternions (w, x, y, z), likewise.
    """

    section = "cameras"

    id: str = text()
    topic: str = text("", empty=True)
    position_var: tuple[float, float, float] | None = optional(
        numbers(n=3, lo=0.0, hi=1.0, lo_open=True, unit="m^2")
    )
    quaternion_var: tuple[float, float, float, float] | None = optional(
        numbers(n=4, lo=0.0, hi=1.0, lo_open=True)
    )


@dataclass(frozen=True)
class LivePublisher(Settings):
    """``[[publishers]]``: a ``publish-skeleton`` process the runtime starts (loop-back).

    Attributes
    ----------
    cameras : list of str
        The scenario's simulated cameras this process plays.
    source : str
        What it plays ("" : the scenario itself; else a scenario or a recording, as
        ``hrcsafe publish-skeleton`` takes it).
    """

    section = "publishers"

    cameras: tuple[str, ...] = custom(MISSING, _strings, "a list of camera ids", bad=_BAD_STRINGS)
    source: str = text("", empty=True)


@dataclass(frozen=True)
class LiveLog(Settings):
    """``[log]``: what the run writes.

    Attributes
    ----------
    mcap : str
        MCAP log file ("" : none).
    """

    section = "log"

    mcap: str = text("", empty=True)


@dataclass(frozen=True)
class LiveRealtime(Settings):
    """``[realtime]``: how the safety loop's thread is scheduled
    (:mod:`hrcsafe.cell.realtime`; what the computer refuses is reported in the summary's
    ``realtime``, and the run goes on with normal scheduling).

    Attributes
    ----------
    priority : int
        ``SCHED_FIFO`` priority of the loop's thread (1..99; 0: normal scheduling).  Needs
        ``CAP_SYS_NICE`` or an ``rtprio`` limit.
    cpus : tuple of int
        CPUs the loop's thread may run on (empty: any).
    """

    section = "realtime"

    priority: int = integer(0, lo=0, hi=99)
    cpus: tuple[int, ...] = sequence(Number(0, 4095, integer=True), n_max=64)


#: Largest coordinate [m] of a marker position (a cell is a few metres across).
MARKER_RANGE_M = 20.0
#: Largest roll, pitch or yaw [rad] of a marker pose.
MARKER_ANGLE_RAD = 2.0 * math.pi
_POSE = "a table {xyz = [x, y, z] m, rpy = [roll, pitch, yaw] rad}"


def _marker_pose(key: str, value: Any) -> RigidTransform | None:
    """A marker pose table ``{xyz = [..], rpy = [..]}`` as a :class:`RigidTransform`
    (``RigidTransform.from_rpy_xyz``); ``None`` stays unset."""
    if value is None or isinstance(value, RigidTransform):
        return value
    if not isinstance(value, dict):
        raise ConfigError(key, value, _POSE)
    for k in value:
        if k not in ("xyz", "rpy"):
            raise ConfigError(f"{key}.{k}", value[k], "one of the keys rpy, xyz")
    parts = []
    for k, hi, unit in (("xyz", MARKER_RANGE_M, "m"), ("rpy", MARKER_ANGLE_RAD, "rad")):
        if k not in value:
            raise ConfigError(f"{key}.{k}", None, f"3 numbers [{unit}] (it is missing)")
        check = Numbers(Number(-hi, hi, unit=unit), n=3)
        parts.append(check(f"{key}.{k}", value[k]))
    xyz, rpy = parts
    try:
        return RigidTransform.from_rpy_xyz(rpy, xyz)
    except GeometryError as exc:  # pragma: no cover - finite 3-vectors always make one
        raise ConfigError(key, value, str(exc)) from None


_BAD_POSE = {
    "nan": {"xyz": [math.nan, 0.0, 0.0], "rpy": [0.0, 0.0, 0.0]},
    "inf": {"xyz": [0.0, 0.0, 0.0], "rpy": [math.inf, 0.0, 0.0]},
    "wrong_type": [0.0, 0.0, 0.0],
    "out_of_range": {"xyz": [1e3, 0.0, 0.0], "rpy": [0.0, 0.0, 0.0]},
}


@dataclass(frozen=True)
class LiveCalibration(Settings):
    """``[calibration]``: where the cell's calibration comes from, and how ``hrcsafe
    calibrate`` makes it.

    Attributes
    ----------
    file : str
        The calibration document (:mod:`hrcsafe.io.calibration_file`), relative to the
        configuration file; "" : the scenario's simulated set-up (a loop-back; a real cell
        must give a file).
    main : str
        The camera that sees the marker (eq. 20; "" : the first of ``[[cameras]]``).
    marker_in_main : RigidTransform, optional
        The marker's pose as the main camera detects it, :math:`T^{K_A}_{A}` (a table
        ``{xyz = [..] m, rpy = [..] rad}``, ``RigidTransform.from_rpy_xyz``); unset on a
        loop-back: the scenario's.
    marker_in_robot : RigidTransform, optional
        The marker's pose in the robot base frame, :math:`T^{R}_{A}` (likewise).
    standing_s : float
        How long [s] ``hrcsafe calibrate`` records the person standing still.
    """

    section = "calibration"

    file: str = text("", empty=True)
    main: str = text("", empty=True)
    marker_in_main: RigidTransform | None = custom(None, _marker_pose, _POSE, bad=_BAD_POSE)
    marker_in_robot: RigidTransform | None = custom(None, _marker_pose, _POSE, bad=_BAD_POSE)
    standing_s: float = number(3.0, lo=0.5, hi=60.0, lo_open=True, unit="s")

    def check(self) -> None:
        given = (self.marker_in_main is not None, self.marker_in_robot is not None)
        if given[0] != given[1]:
            missing = "marker_in_robot" if given[0] else "marker_in_main"
            raise ConfigError(
                f"calibration.{missing}", None, f"{_POSE}: both marker poses or neither"
            )


@dataclass(frozen=True)
class LiveConfig(Settings):
    """A live cell (module docstring).

    Attributes
    ----------
    scenario : str
        A built-in scenario or a ``.toml`` path (relative to the configuration file).
    preset : {"default", "paper"}
        The settings preset (the scenario's tables override it).
    controller : {"cbf", "ssm", "zones", "none"}
        The safety function.
    duration_s : float
        How long to run [s] (0: until interrupted).
    status_period_s : float
        Period [s] of the status line on stderr.
    robot, ur, transport, cameras, publishers, log, calibration, realtime
        The tables above (``ur``: :class:`~hrcsafe.io.ur_rtde.URSettings` keys).
    source : str
        Where the configuration was read from.
    """

    section = ""

    scenario: str = text()
    preset: str = choice("default", options=PRESETS)
    controller: str = choice("cbf", options=("cbf", "ssm", "zones", "none"))
    duration_s: float = number(0.0, lo=0.0, hi=MAX_LIVE_S, unit="s")
    status_period_s: float = number(0.5, lo=0.05, hi=60.0, unit="s")
    robot: LiveRobot = instance(LiveRobot, factory=LiveRobot)
    ur: dict[str, Any] = custom(
        None,
        lambda key, v: dict(v) if isinstance(v, dict) else _not_table(key, v),
        "a [ur] table (hrcsafe.io.ur_rtde.URSettings)",
        bad={"nan": math.nan, "inf": math.inf, "wrong_type": 1},
        factory=dict,
    )
    transport: LiveTransport = instance(LiveTransport, factory=LiveTransport)
    cameras: tuple[LiveCamera, ...] = sequence(Instance(LiveCamera), n_min=1, n_max=16)
    publishers: tuple[LivePublisher, ...] = sequence(Instance(LivePublisher), n_max=16)
    log: LiveLog = instance(LiveLog, factory=LiveLog)
    calibration: LiveCalibration = instance(LiveCalibration, factory=LiveCalibration)
    realtime: LiveRealtime = instance(LiveRealtime, factory=LiveRealtime)
    source: str = text("<string>", empty=True)

    def check(self) -> None:
        ids = [c.id for c in self.cameras]
        if len(set(ids)) != len(ids):
            raise ConfigError("cameras", ids, "unique camera ids")
        played = [cid for p in self.publishers for cid in p.cameras]
        for cid in played:
            if cid not in ids:
                raise ConfigError("publishers.cameras", cid, f"one of the cameras {ids}")
        if len(set(played)) != len(played):
            raise ConfigError("publishers.cameras", played, "each camera played once")
        if self.robot.backend == "ur" and not (self.robot.host or self.ur.get("host")):
            raise ConfigError("robot.host", "", "the UR arm's address (backend = 'ur')")
        if self.calibration.main and self.calibration.main not in ids:
            raise ConfigError(
                "calibration.main", self.calibration.main, f"one of the cameras {ids}"
            )

    def scenario_path(self) -> str:
        """The scenario as :func:`~hrcsafe.sim.scenario.load_scenario` takes it: a built-in
        name, or a path resolved against the configuration file's folder."""
        s = self.scenario
        if s.endswith(".toml") and self.source not in ("", "<string>"):
            p = Path(s)
            if not p.is_absolute():
                return str(Path(self.source).resolve().parent / p)
        return s

    def main_camera(self) -> str:
        """The camera that sees the marker (``calibration.main``, else the first camera)."""
        return self.calibration.main or self.cameras[0].id

    def calibration_path(self) -> str:
        """The calibration file (``calibration.file``) resolved against the configuration
        file's folder ("" : none)."""
        return self._relative(self.calibration.file)

    def _relative(self, name: str) -> str:
        p = Path(name)
        if name and not p.is_absolute() and self.source not in ("", "<string>"):
            return str(Path(self.source).resolve().parent / p)
        return name

    def topic(self, camera: LiveCamera) -> str:
        """Camera ``camera``'s topic."""
        from hrcsafe.cell.publisher import camera_topic

        return camera.topic or camera_topic(camera.id)


def _not_table(key: str, value: Any) -> dict[str, Any]:
    raise ConfigError(key, value, "a table")


def parse_live_config(text_: str, source: str = "<string>") -> LiveConfig:
    """A :class:`LiveConfig` from TOML text (every table checked, errors naming the key)."""
    from hrcsafe.config import from_table

    try:
        data = tomllib.loads(text_)
    except tomllib.TOMLDecodeError as exc:
        raise ConfigError("live", source, f"valid TOML ({exc})") from None
    if "source" in data:
        raise ConfigError("source", data["source"], "not a key of a live configuration")
    return from_table(LiveConfig, data, "", extra={"source": source})


def load_live_config(path: str | Path) -> LiveConfig:
    """Read and validate a live configuration file."""
    p = Path(path)
    try:
        text_ = read_limited(p, MAX_SETTINGS_FILE_BYTES).decode("utf-8")
    except (OSError, UnicodeDecodeError) as exc:
        raise ConfigError("live", str(p), f"a readable UTF-8 TOML file ({exc})") from None
    return parse_live_config(text_, str(p))
