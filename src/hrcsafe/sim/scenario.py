"""Scenarios: a TOML file naming the robot, the nominal path, the human and the settings.

The format is documented in ``docs/scenarios.md``.  Built-in scenarios are TOML files shipped in
``hrcsafe/scenarios/``; :func:`load_scenario` accepts a built-in name or a file path.  Every
table is parsed strictly when the file is read, whatever the run will use of it: each table is
a validated settings class (:mod:`hrcsafe.config`), so an unknown key, a missing required value
or a value of the wrong type or out of range raises :class:`~hrcsafe.errors.ScenarioError`
naming the full key (``tracking.cameras[1].rate_hz``) and what would be valid.
"""

from __future__ import annotations

import copy
import math
import tomllib
from collections.abc import Mapping
from dataclasses import dataclass
from importlib import resources
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from hrcsafe.config import (
    MAX_SETTINGS_FILE_BYTES,
    Instance,
    Settings,
    choice,
    custom,
    flag,
    from_table,
    instance,
    integer,
    number,
    numbers,
    optional,
    points,
    read_limited,
    sequence,
    split_table,
    text,
    windows,
)
from hrcsafe.control.baselines import SsmSettings, ZoneSettings
from hrcsafe.errors import ConfigError, ScenarioError
from hrcsafe.geometry.transforms import RigidTransform
from hrcsafe.runtime.settings import EstimatorSettings
from hrcsafe.settings import DEFAULT_CONTROLLER, DEFAULT_LOOP, ControllerSettings, LoopSettings
from hrcsafe.sim.faults import FaultSpec

FloatArray = NDArray[np.float64]

#: Largest extent [m] of any position in a scenario (a sanity bound for files).
WORKSPACE_M = 10.0
#: Longest simulated run [s] (the run's logs are kept in memory at 1 ms).
MAX_DURATION_S = 600.0


@dataclass(frozen=True)
class RobotSpec(Settings):
    """``[robot]``: which arm, where, and the IK seed for the start of the path.

    Attributes
    ----------
    name : str
        A robot with a capsule file (``hrcsafe.robot.model.available_robots()``).
    capsule_file : str
        Your own capsule file ("" for the packaged one).
    base_xyz : tuple of 3 float
        The base's position in the world [m].
    base_rpy_deg : tuple of 3 float
        The base's orientation in the world, roll-pitch-yaw [deg].
    q_seed : tuple of float
        IK seed for the first path point [rad] (empty: mid-range).
    """

    section = "robot"

    name: str = text("ur5")
    capsule_file: str = text("", empty=True)
    base_xyz: tuple[float, ...] = numbers(
        (0.0, 0.0, 0.0), n=3, lo=-WORKSPACE_M, hi=WORKSPACE_M, unit="m"
    )
    base_rpy_deg: tuple[float, ...] = numbers((0.0, 0.0, 0.0), n=3, lo=-360, hi=360, unit="deg")
    q_seed: tuple[float, ...] = numbers((), lo=-10.0, hi=10.0, n_max=32, unit="rad")

    @property
    def base(self) -> RigidTransform:
        """Base -> world transform."""
        return RigidTransform.from_rpy_xyz(np.radians(self.base_rpy_deg), self.base_xyz)


@dataclass(frozen=True, kw_only=True)
class PathSpec(Settings):
    """``[path]``: the nominal end-effector path (world frame).

    Attributes
    ----------
    waypoints : FloatArray, shape (n, 3)
        At least two points [m]; a C2 spline runs through them.
    orientation_rpy_deg : tuple of 3 float
        Fixed tool orientation [deg] (default: pointing down).
    speed : float
        Cruise speed along the path [m/s].
    ramp_s : float
        Acceleration and deceleration ramps [s].
    """

    section = "path"

    waypoints: FloatArray = points(lo=-WORKSPACE_M, hi=WORKSPACE_M, n_min=2)
    orientation_rpy_deg: tuple[float, ...] = numbers(
        (180.0, 0.0, 0.0), n=3, lo=-360, hi=360, unit="deg"
    )
    speed: float = number(lo=1e-3, hi=5.0, unit="m/s")
    ramp_s: float = number(0.5, lo=0.0, hi=10.0, lo_open=True, unit="s")

    @property
    def orientation_rpy(self) -> tuple[float, float, float]:
        """The orientation in radians."""
        r, p, y = (math.radians(v) for v in self.orientation_rpy_deg)
        return (r, p, y)


@dataclass(frozen=True)
class NoHumanSpec(Settings):
    """``[human] kind = "none"``: an empty workspace."""

    section = "human"

    kind: str = choice("none", options=("none",))


@dataclass(frozen=True)
class WalkPointSpec(Settings):
    """One ``[[human.walk]]`` table: a waypoint of the person's walk on the floor
    (:class:`~hrcsafe.human.walk.WalkPath`).

    Attributes
    ----------
    xy : tuple of 2 float
        Where the person's reference point (a scripted person's ``pelvis_xyz``, a recording's
        ``offset_xyz``) is at this waypoint [m], world frame.
    speed : float
        Peak speed of the walk from the previous waypoint [m/s] (a minimum-jerk walk that
        starts and ends at rest; required except for the first waypoint).
    wait_s : float
        How long the person stays here before walking on [s] (at the first waypoint: before
        the walk starts).
    """

    section = "human.walk"

    xy: tuple[float, ...] = numbers(n=2, lo=-WORKSPACE_M, hi=WORKSPACE_M, unit="m")
    speed: float | None = optional(number(lo=0.0, hi=3.0, lo_open=True, unit="m/s"))
    wait_s: float = number(0.0, lo=0.0, hi=MAX_DURATION_S, unit="s")


@dataclass(frozen=True, kw_only=True)
class ScriptedHumanSpec(Settings):
    """``[human] kind = "scripted"``: a standing person reaching with one hand
    (:class:`~hrcsafe.human.scripted.ScriptedReach`; unset values take its defaults).

    Attributes
    ----------
    kind : {"scripted"}
        This kind of person.
    pelvis_xyz : tuple of 3 float
        Where the person stands (the pelvis) [m], world frame.
    target_xyz : tuple of 3 float
        The point the hand reaches [m], world frame.
    hand : {"right", "left"}
        The hand that reaches.
    yaw_deg : float
        Facing direction [deg] (180: facing the robot at the origin).
    start_s : float
        When the reach starts [s].
    reach_s : float
        Duration of the reach [s] (unset: from ``peak_speed``, or a 1.0 m/s peak).
    peak_speed : float
        Peak hand speed of the reach [m/s] instead of ``reach_s`` (the motion allows up to
        3 m/s).
    hold_s : float
        How long the hand holds at the target [s].
    withdraw_s : float
        Duration of the withdrawal [s] (unset: as the reach).
    repeats : int
        Number of reaches.
    pause_s : float
        Rest between reaches [s].
    walk : tuple of WalkPointSpec
        ``[[human.walk]]``: a walk on the floor that carries the person along (empty: the
        person stays where they are; see :class:`WalkPointSpec`).  The whole body translates
        and keeps its heading.
    """

    section = "human"

    kind: str = choice("scripted", options=("scripted",))
    pelvis_xyz: tuple[float, ...] = numbers(n=3, lo=-WORKSPACE_M, hi=WORKSPACE_M, unit="m")
    target_xyz: tuple[float, ...] = numbers(n=3, lo=-WORKSPACE_M, hi=WORKSPACE_M, unit="m")
    hand: str = choice("right", options=("right", "left"))
    yaw_deg: float | None = optional(number(lo=-360.0, hi=360.0, unit="deg"))
    start_s: float | None = optional(number(lo=0.0, hi=MAX_DURATION_S, unit="s"))
    reach_s: float | None = optional(number(lo=0.0, hi=60.0, lo_open=True, unit="s"))
    peak_speed: float | None = optional(number(lo=0.0, hi=10.0, lo_open=True, unit="m/s"))
    hold_s: float | None = optional(number(lo=0.0, hi=MAX_DURATION_S, unit="s"))
    withdraw_s: float | None = optional(number(lo=0.0, hi=60.0, lo_open=True, unit="s"))
    repeats: int | None = optional(integer(lo=1, hi=1000))
    pause_s: float | None = optional(number(lo=0.0, hi=MAX_DURATION_S, unit="s"))
    walk: tuple[WalkPointSpec, ...] = sequence(Instance(WalkPointSpec), n_max=256)

    def check(self) -> None:
        _check_walk(self.walk)


def _check_walk(walk: tuple[WalkPointSpec, ...]) -> None:
    """Every waypoint after the first has its speed."""
    for k, row in enumerate(walk[1:], 1):
        if row.speed is None:
            raise ConfigError(
                f"human.walk[{k}].speed", None, "a peak speed [m/s] (every waypoint but the first)"
            )


@dataclass(frozen=True, kw_only=True)
class ViconHumanSpec(Settings):
    """``[human] kind = "vicon"``: a recorded person (:mod:`hrcsafe.human.vicon`).

    Attributes
    ----------
    kind : {"vicon"}
        This kind of person.
    recording : str
        A file name (without ``.csv``) in the data directory.
    data_dir : str
        The data directory ("" to search the default places, ``$HRCSAFE_DATA_DIR`` first).
    offset_xyz, offset_rpy_deg : tuple of 3 float
        Where the recording's origin sits in the world [m, deg].
    start_s : float
        Start this far into the recording [s].
    speed : float
        Time scaling of the motion.
    smoothing : float
        Smoothing-spline parameter of :class:`~hrcsafe.human.motion.SampledMotion` (0:
        interpolate the raw data exactly).  The raw 100 Hz marker data differentiated twice
        give accelerations of hundreds of m/s^2 and, at gap edges and marker glitches, speeds
        of up to 9 m/s.
    end_s : float
        Play the recording up to this time [s] of it (0: to its end); after it the person
        holds the last pose, or with ``loop`` starts again at ``start_s``.
    loop : bool
        Play ``start_s`` .. ``end_s`` over and over: each repetition blends into the next over
        ``loop_blend_s`` (the joints move from the end's pose to the start's along a smooth
        step), until the run ends.
    loop_blend_s : float
        Length of that blend [s] (recording time).
    walk : tuple of WalkPointSpec
        ``[[human.walk]]``: a walk on the floor that carries the person along (empty: the
        person stays where they are; see :class:`WalkPointSpec`).  The whole body translates
        and keeps its heading.
    """

    section = "human"

    kind: str = choice("vicon", options=("vicon",))
    recording: str = text()
    data_dir: str = text("", empty=True)
    offset_xyz: tuple[float, ...] = numbers(
        (0.0, 0.0, 0.0), n=3, lo=-WORKSPACE_M, hi=WORKSPACE_M, unit="m"
    )
    offset_rpy_deg: tuple[float, ...] = numbers(
        (0.0, 0.0, 0.0), n=3, lo=-360.0, hi=360.0, unit="deg"
    )
    start_s: float = number(0.0, lo=0.0, hi=3600.0, unit="s")
    speed: float = number(1.0, lo=0.0, hi=10.0, lo_open=True)
    smoothing: float = number(1e-3, lo=0.0, hi=1.0)
    end_s: float = number(0.0, lo=0.0, hi=3600.0, unit="s (0: the recording's end)")
    loop: bool = flag(False)
    loop_blend_s: float = number(0.5, lo=0.0, hi=10.0, lo_open=True, unit="s")
    walk: tuple[WalkPointSpec, ...] = sequence(Instance(WalkPointSpec), n_max=256)

    def check(self) -> None:
        _check_walk(self.walk)
        if self.end_s and self.end_s <= self.start_s:
            raise ConfigError(
                "human.end_s", self.end_s, f"a time after start_s = {self.start_s} s (or 0)"
            )


PersonSpec = NoHumanSpec | ScriptedHumanSpec | ViconHumanSpec


@dataclass(frozen=True)
class CrowdSpec:
    """``[[human]]`` (an array of tables): several people, each a ``[human]`` table of its own
    (``human[k]``), perceived as body ``k``.

    Attributes
    ----------
    people : tuple of PersonSpec
        The people, in body order (at least 2; the first one is the person of the set-up).
    """

    people: tuple[PersonSpec, ...]
    kind: str = "crowd"


#: Most people a scenario may have (the estimator's ``MAX_PEOPLE``).
MAX_SCENARIO_PEOPLE = 8

HumanSpec = NoHumanSpec | ScriptedHumanSpec | ViconHumanSpec | CrowdSpec
_HUMAN_KINDS: dict[str, type[Settings]] = {
    "none": NoHumanSpec,
    "scripted": ScriptedHumanSpec,
    "vicon": ViconHumanSpec,
}


def _human(key: str, value: Any) -> HumanSpec:
    if isinstance(value, NoHumanSpec | ScriptedHumanSpec | ViconHumanSpec | CrowdSpec):
        return value
    if isinstance(value, list | tuple):
        if not 2 <= len(value) <= MAX_SCENARIO_PEOPLE:
            raise ConfigError(
                key, value, f"2 to {MAX_SCENARIO_PEOPLE} [[human]] tables (or one [human] table)"
            )
        people = []
        for k, person in enumerate(value):
            spec = _human(f"{key}[{k}]", person)
            if isinstance(spec, CrowdSpec):
                raise ConfigError(f"{key}[{k}]", person, "one person's table")
            people.append(spec)
        return CrowdSpec(tuple(people))
    if not isinstance(value, Mapping):
        raise ConfigError(key, value, "a [human] table")
    kind = value.get("kind", "none")
    cls = _HUMAN_KINDS.get(kind) if isinstance(kind, str) else None
    if cls is None:
        raise ConfigError(f"{key}.kind", kind, f"one of {', '.join(map(repr, _HUMAN_KINDS))}")
    return from_table(cls, value, key)  # type: ignore[return-value]


@dataclass(frozen=True)
class CameraSpec(Settings):
    """One ``[[tracking.cameras]]`` table: a simulated skeleton camera.  Unset values take
    those of the default camera pair (:func:`hrcsafe.sim.cameras.default_camera_pair`: the
    first table the main camera's, the others the secondary's).

    Attributes
    ----------
    id : str
        Camera name (default ``camera<k>``).
    eye, target : tuple of 3 float
        Camera position and the point it looks at [m], in the robot base frame.
    rate_hz, phase_s : float
        Capture rate [Hz] and time of the first capture [s].
    latency_s, latency_jitter_s, clock_jitter_s : float
        Latency from capture to arrival, its standard deviation, and the capture-time jitter
        [s].
    noise_factor : float
        Noise standard deviations relative to the paper's R (the main camera 1, the others
        ``tracking.secondary_noise_factor``).
    loss_windows, stuck_windows : list of [t0, t1]
        Capture-time windows [s] without frames / with repeated frames.
    outlier_probability : float
        Probability per joint and frame of an outlier jump.
    occlusion : bool
        Hide joints by line of sight.
    max_range_m : float
        Joints farther than this [m] from the camera are not seen (0: no limit).
    heartbeat : bool
        At a capture that sees nobody, send a frame without a valid joint instead of nothing
        (what ``tracking.exit_radius_m`` needs).
    """

    section = "tracking.camera"

    id: str | None = optional(text())
    eye: tuple[float, ...] | None = optional(
        numbers(n=3, lo=-2 * WORKSPACE_M, hi=2 * WORKSPACE_M, unit="m")
    )
    target: tuple[float, ...] | None = optional(
        numbers(n=3, lo=-WORKSPACE_M, hi=WORKSPACE_M, unit="m")
    )
    rate_hz: float | None = optional(number(lo=0.0, hi=1000.0, lo_open=True, unit="Hz"))
    phase_s: float | None = optional(number(lo=0.0, hi=10.0, unit="s"))
    latency_s: float | None = optional(number(lo=0.0, hi=1.0, unit="s"))
    latency_jitter_s: float | None = optional(number(lo=0.0, hi=0.5, unit="s"))
    clock_jitter_s: float | None = optional(number(lo=0.0, hi=0.5, unit="s"))
    noise_factor: float | None = optional(number(lo=0.0, hi=100.0, lo_open=True))
    loss_windows: tuple[tuple[float, float], ...] = windows(hi=MAX_DURATION_S + 60.0)
    stuck_windows: tuple[tuple[float, float], ...] = windows(hi=MAX_DURATION_S + 60.0)
    outlier_probability: float = number(0.0, lo=0.0, hi=1.0)
    occlusion: bool = flag(True)
    max_range_m: float = number(0.0, lo=0.0, hi=20.0, unit="m (0: no limit)")
    heartbeat: bool = flag(False)


@dataclass(frozen=True)
class TrackingSpec(Settings):
    """``[tracking]``: how the controller perceives the person.

    Attributes
    ----------
    mode : {"ground_truth", "cameras"}
        The true human state, or the simulated camera tracking chain
        (:mod:`hrcsafe.sim.perception`).
    latency_s : float
        Delay [s] of the ground-truth perception.
    cameras : tuple of CameraSpec or None
        The simulated cameras (``None``: the default pair); the first is the main camera.
    secondary_noise_factor : float or None
        Noise standard deviation of the non-main cameras relative to the paper's R (``None``:
        :data:`hrcsafe.sim.cameras.SECONDARY_NOISE_FACTOR`).
    calibration_s : float
        Duration [s] of the standing-still recording used for eq. 18 and the bone reference.
    marker_xyz : tuple of 3 float
        Position [m] of the calibration marker in the robot base frame (axes aligned with it).
    marker_noise_m, marker_noise_deg : float
        Noise of the marker detection in the main camera (position [m], angle [deg]).
    warmup_s : float
        The cameras and filters run this long [s] before the robot starts (the person standing
        in its start pose), so that the controller has a converged estimate at t = 0.
    estimator : EstimatorSettings
        The runtime's estimator (its keys share the ``[tracking]`` table:
        ``bones_epsilon_m``, ``hidden_part_margin_m``, ``mirror_bone_tolerance``,
        ``[tracking.fusion]``, ``[tracking.gates]``, ``[tracking.process]``).
    """

    section = "tracking"

    mode: str = choice("ground_truth", options=("ground_truth", "cameras"))
    latency_s: float = number(0.0, lo=0.0, hi=1.0, unit="s")
    cameras: tuple[CameraSpec, ...] | None = optional(
        sequence(Instance(CameraSpec), n_min=1, n_max=16)
    )
    secondary_noise_factor: float | None = optional(number(lo=0.0, hi=100.0, lo_open=True))
    calibration_s: float = number(1.0, lo=0.0, hi=60.0, lo_open=True, unit="s")
    marker_xyz: tuple[float, ...] = numbers(
        (0.3, -0.3, 0.0), n=3, lo=-WORKSPACE_M, hi=WORKSPACE_M, unit="m"
    )
    marker_noise_m: float = number(0.002, lo=0.0, hi=0.1, unit="m")
    marker_noise_deg: float = number(0.2, lo=0.0, hi=10.0, unit="deg")
    warmup_s: float = number(0.5, lo=0.0, hi=10.0, unit="s")
    estimator: EstimatorSettings = instance(EstimatorSettings, factory=EstimatorSettings)

    def check(self) -> None:
        if self.cameras is not None:
            ids = [c.id or f"camera{k}" for k, c in enumerate(self.cameras)]
            if len(set(ids)) != len(ids):
                raise ConfigError("tracking.cameras", ids, "unique camera ids")


def _tracking(key: str, value: Any) -> TrackingSpec:
    if isinstance(value, TrackingSpec):
        return value
    own, est = split_table(value, key, TrackingSpec, EstimatorSettings)
    own.pop("estimator", None)
    if "estimator" in est:
        raise ConfigError(f"{key}.estimator", est["estimator"], "the estimator's own keys")
    estimator = from_table(EstimatorSettings, est, key)
    return from_table(TrackingSpec, own, key, extra={"estimator": estimator})


def _overrides(cls: type[Settings], base: Settings) -> Any:
    def convert(key: str, value: Any) -> dict[str, Any]:
        from_table(cls, value, key, base=base)  # raises on any bad key or value
        return dict(value)

    return convert


@dataclass(frozen=True, eq=False, kw_only=True)
class Scenario(Settings):
    """A parsed scenario (one TOML file; see the module docstring and ``docs/scenarios.md``).

    Attributes
    ----------
    name : str
        The scenario's name.
    description : str
        One line shown by ``hrcsafe scenarios``.
    duration_s : float
        Simulated time [s].
    seed : int
        Seed for everything random in the run (camera noise, faults).
    robot : RobotSpec
    path : PathSpec
    human : NoHumanSpec, ScriptedHumanSpec or ViconHumanSpec
    controller, loop : dict
        Overrides of the preset's :class:`~hrcsafe.settings.ControllerSettings` and
        :class:`~hrcsafe.settings.LoopSettings` (checked when read; the preset is chosen when
        the scenario runs).
    tracking : TrackingSpec
    ssm, zones : SsmSettings, ZoneSettings
        The baselines' settings (``[ssm]``, ``[zones]``).
    faults : FaultSpec
        An injected fault (``[faults]``; :mod:`hrcsafe.sim.faults`), none by default.
    source : str
        Where it was read from.
    raw : dict
        The file's data as read (for :meth:`to_toml` and :meth:`with_changes`).
    """

    section = ""

    name: str = text()
    duration_s: float = number(lo=0.0, hi=MAX_DURATION_S, lo_open=True, unit="s")
    path: PathSpec = instance(PathSpec)
    description: str = text("", empty=True)
    seed: int = integer(0, lo=0, hi=2**32 - 1)
    robot: RobotSpec = instance(RobotSpec, factory=RobotSpec)
    human: HumanSpec = custom(
        NoHumanSpec(),
        _human,
        'a [human] table (kind = "none", "scripted" or "vicon"), or [[human]] tables',
        bad={"nan": math.nan, "inf": math.inf, "wrong_type": 1, "out_of_range": {"kind": "x"}},
    )
    controller: dict[str, Any] = custom(
        None,
        _overrides(ControllerSettings, DEFAULT_CONTROLLER),
        "a [controller] table (hrcsafe.settings.ControllerSettings)",
        bad={"nan": math.nan, "inf": math.inf, "wrong_type": 1, "out_of_range": {"alpha": -1}},
        factory=dict,
    )
    loop: dict[str, Any] = custom(
        None,
        _overrides(LoopSettings, DEFAULT_LOOP),
        "a [loop] table (hrcsafe.settings.LoopSettings)",
        bad={"nan": math.nan, "inf": math.inf, "wrong_type": 1, "out_of_range": {"sim_dt": 1}},
        factory=dict,
    )
    tracking: TrackingSpec = custom(
        None,
        _tracking,
        "a [tracking] table",
        bad={"nan": math.nan, "inf": math.inf, "wrong_type": 1, "out_of_range": {"mode": "x"}},
        factory=TrackingSpec,
    )
    ssm: SsmSettings = instance(SsmSettings, factory=SsmSettings)
    zones: ZoneSettings = instance(ZoneSettings, factory=ZoneSettings)
    faults: FaultSpec = instance(FaultSpec, factory=FaultSpec)
    source: str = text("<string>", empty=True)
    raw: dict[str, Any] = custom(
        None,
        lambda key, v: dict(v) if isinstance(v, Mapping) else _not_a_table(key, v),
        "the file's data (a table)",
        bad={"nan": math.nan, "inf": math.inf, "wrong_type": 1},
        factory=dict,
    )

    def to_toml(self, header: str = "") -> str:
        """The scenario as TOML text (``parse_scenario(s.to_toml())`` gives it back)."""
        from hrcsafe.io.toml_writer import dumps

        return dumps(self.raw, header)

    def with_changes(self, **tables: Any) -> Scenario:
        """A copy with top-level keys (``duration_s=4.5``) or whole tables
        (``tracking={"mode": "cameras"}``) replaced, parsed and checked again."""
        data = copy.deepcopy(self.raw)
        data.update(copy.deepcopy(tables))
        return parse_data(data, self.source)


def _not_a_table(key: str, value: Any) -> dict[str, Any]:
    raise ConfigError(key, value, "a table")


def builtin_scenarios() -> list[str]:
    """Names of the scenarios shipped with the package."""
    root = resources.files("hrcsafe").joinpath("scenarios")
    return sorted(p.name[:-5] for p in root.iterdir() if p.name.endswith(".toml"))


def load_scenario(name_or_path: str | Path) -> Scenario:
    """A built-in scenario by name, or a scenario file by path."""
    p = Path(name_or_path)
    name = str(name_or_path)
    # a bare built-in name is the built-in scenario, whatever the working directory holds (a
    # run's output folder called "demo", say); anything else is a path
    builtin = name in builtin_scenarios() and len(p.parts) == 1 and not p.suffix
    if not builtin and (p.suffix == ".toml" or p.exists()):
        if not p.is_file():
            raise ScenarioError(
                "scenario",
                str(p),
                f"an existing .toml file or a built-in name ({', '.join(builtin_scenarios())})",
            )
        try:
            text_ = read_limited(p, MAX_SETTINGS_FILE_BYTES).decode("utf-8")
        except (OSError, UnicodeDecodeError) as exc:
            raise ScenarioError("scenario", str(p), f"a readable UTF-8 TOML file ({exc})") from None
        return parse_scenario(text_, str(p))
    if name not in builtin_scenarios():
        raise ScenarioError(
            "scenario",
            name,
            f"a built-in scenario ({', '.join(builtin_scenarios())}) or a file path",
        )
    data = resources.files("hrcsafe").joinpath(f"scenarios/{name}.toml").read_text()
    return parse_scenario(data, f"builtin:{name}")


def parse_scenario(text_: str, source: str = "<string>") -> Scenario:
    """Parse and validate scenario TOML text."""
    try:
        data = tomllib.loads(text_)
    except tomllib.TOMLDecodeError as exc:
        raise ScenarioError("scenario", source, f"valid TOML ({exc})") from None
    return parse_data(data, source)


def parse_data(data: dict[str, Any], source: str = "<string>") -> Scenario:
    """A :class:`Scenario` from the data of a TOML file (every table checked)."""
    for reserved in ("source", "raw"):
        if reserved in data:
            raise ScenarioError(reserved, data[reserved], "not a key of a scenario file")
    try:
        return from_table(Scenario, data, "", extra={"source": source, "raw": data})
    except ScenarioError:
        raise
    except ConfigError as exc:
        raise ScenarioError(exc.key, exc.value, exc.expected) from None
