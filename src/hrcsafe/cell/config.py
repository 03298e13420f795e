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

Camera transforms come from the scenario's simulated set-up (``calibration = "scenario"``:
eq. 18 and eq. 20 on simulated standing frames, as :func:`hrcsafe.sim.loop.simulate` does),
so the camera ids must be the scenario's.  The loop runs at the bridge period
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
    Settings,
    choice,
    custom,
    instance,
    integer,
    number,
    read_limited,
    sequence,
    text,
)
from hrcsafe.errors import ConfigError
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
        The camera id (a camera of the scenario's ``[tracking]`` set-up).
    topic : str
        Its topic ("" : ``hrcsafe/skeleton/<id>``).
    """

    section = "cameras"

    id: str = text()
    topic: str = text("", empty=True)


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
    robot, ur, transport, cameras, publishers, log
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

    def scenario_path(self) -> str:
        """The scenario as :func:`~hrcsafe.sim.scenario.load_scenario` takes it: a built-in
        name, or a path resolved against the configuration file's folder."""
        s = self.scenario
        if s.endswith(".toml") and self.source not in ("", "<string>"):
            p = Path(s)
            if not p.is_absolute():
                return str(Path(self.source).resolve().parent / p)
        return s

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
