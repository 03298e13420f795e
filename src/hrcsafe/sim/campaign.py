"""Monte Carlo safety campaigns: many randomised variants of a scenario, every controller on each.

Each variant ``i`` of a campaign with seed ``s`` is drawn from ``np.random.default_rng([s, i])``
alone, and each run is a pure function of its variant's scenario text, so the results are the
same whatever the number of workers or the backend (local processes, or a Dask cluster).

What a variant randomises (see :func:`make_variant`):

* the person: for a scripted reach, where the person stands (±5 cm), the hand's target (±6 cm
  per axis), when the reach starts, how long the hand holds, and the peak hand speed (0.4 to
  2.0 m/s, so that the campaign also probes speeds beyond ISO 13855's 1.6 m/s); for a quarter of
  the variants instead a Vicon recording (which one, which part of it, where the person stands,
  a speed scaling of 0.8-1.2) placed facing the robot;
* the cameras: their positions (±0.2 m), the scenario seed (all noise), a camera loss window
  (20 % of the variants), a stuck-value window (10 %), outliers (up to 1 % of joints).

The built-in scenario ``around`` draws its variants from a family of its own
(:data:`FAMILIES`).  Three quarters are scripted people: a point on a random robot link (any
of its capsules, at a random time of the nominal path, where the link then is), a person
standing at a random azimuth 0.3-0.5 m from it (outside the robot's base), facing it and
reaching for it with either hand, the target on the link's surface up to 5 cm inside the
robot's way, at 0.4-2.0 m/s, holding 0.3-2.0 s, the reach starting before the link gets there.
A quarter are recorded people: 4-8 s of any recording, the pelvis 0.55-0.9 m from the base at
any azimuth, heading up to 60 degrees off facing it.  Half of the people walk up first (from
1.5-2.2 m away, arriving just before they act, later when the walk takes longer), 80 % walk
away afterwards (to at least 2 m from the base), at 1.0-2.0 m/s; a draw with the person within
5 cm of the robot at the start is drawn again.  Two cameras stand in front of the person
(40-70 degrees to either side, 2.5-3 m away); each run lasts until the task could be done at
nominal speed after the person left (or, for one who stays, after their motion), plus 1 s.
The report then breaks the runs down per robot link (``by_robot_link``: the link closest at
the smallest separation), lists the variants with robot-caused contact
(``robot_caused_variants``: replay them from ``--out``) and gives the completion of the runs
in which the person left (``task_completion_rate_person_left``) and the median delay
(``task_delay_s_median``: task time minus the nominal).

Every run with a contact or a QP failure is saved as a standalone scenario file (``--out``) that
``hrcsafe run FILE --controller NAME`` replays exactly.
"""

from __future__ import annotations

import copy
import itertools
import math
from collections.abc import Callable, Sequence
from concurrent.futures import ProcessPoolExecutor
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from hrcsafe.errors import ConfigError
from hrcsafe.sim.faults import FAULTS
from hrcsafe.sim.loop import simulate
from hrcsafe.sim.scenario import Scenario, parse_scenario

BACKENDS = ("process", "dask")

#: The default camera positions of :func:`hrcsafe.sim.cameras.default_camera_pair`.
_CAMERA_EYES = ((-1.2, -2.3, 1.6), (-0.6, 2.5, 0.9))

#: Built-in scenarios whose campaign variants are drawn by a family of their own: ``around``,
#: people all around the robot (:func:`_around_person`).
FAMILIES = ("around",)
_AROUND_CACHE: dict[str, dict[str, Any]] = {}

#: Human-speed buckets [m/s] of the contact report.
SPEED_BUCKETS = (0.0, 1.0, 1.6, 2.0, math.inf)


@dataclass(frozen=True)
class RunRecord:
    """One variant's results: per controller the run summary, plus what was drawn."""

    index: int
    scenario_toml: str
    drawn: dict[str, Any]
    summaries: dict[str, dict[str, Any]]
    fault: str = "none"


def _vicon_placement(
    name: str,
    data_dir: Any,
    rng: np.random.Generator,
    pelvis_xy: Any = None,
    facing_yaw: float = math.pi,
) -> dict[str, Any]:
    """A ``[human]`` table placing a recording's person, facing ``facing_yaw`` [rad] (default:
    the robot's -x, facing a robot in front of them) with the recording's mean pelvis at
    ``pelvis_xy`` [m] (default: 0.95-1.15 m in front of the robot, +-0.2 m sideways)."""
    from hrcsafe.human.skeleton import default_skeleton
    from hrcsafe.human.vicon import RecordingRegistry

    rec = RecordingRegistry.discover(data_dir).load(name)
    sk = default_skeleton()
    p, v = rec.positions, rec.valid
    pel, ls, rs = (sk.joint_index(n) for n in ("pelvis", "l_shoulder", "r_shoulder"))
    ok = v[:, pel] & v[:, ls] & v[:, rs]
    pelvis = np.mean(p[ok, pel], axis=0)
    left = np.mean(p[ok, ls] - p[ok, rs], axis=0)
    forward = np.cross(left, [0.0, 0.0, 1.0])
    yaw_forward = math.atan2(forward[1], forward[0])
    yaw = facing_yaw - yaw_forward  # turn the person's forward onto the facing direction
    c, s = math.cos(yaw), math.sin(yaw)
    if pelvis_xy is None:
        target = np.array([rng.uniform(0.95, 1.15), rng.uniform(-0.2, 0.2), 0.2])
    else:
        target = np.array([float(pelvis_xy[0]), float(pelvis_xy[1]), 0.2])
    rotated = np.array([c * pelvis[0] - s * pelvis[1], s * pelvis[0] + c * pelvis[1], pelvis[2]])
    offset = target - rotated
    speed = float(rng.uniform(0.8, 1.2))
    start = float(rng.uniform(0.0, max(0.0, rec.duration - 6.0 * speed)))
    return {
        "kind": "vicon",
        "recording": name,
        "offset_xyz": [float(x) for x in offset],
        "offset_rpy_deg": [0.0, 0.0, math.degrees(yaw)],
        "start_s": start,
        "speed": speed,
    }


# ------------------------------------------------------------------------ the ``around`` family

#: How long the person of an ``around`` variant stays away after the reach at least [s]: the
#: run lasts until the robot could finish its task at nominal speed after the person left (or,
#: for a person who stays, after the person's motion ended), plus 1 s.
AROUND_TAIL_S = 1.0
#: How far beyond a capsule's surface the hand's target lies (on the robot's way) [m].
AROUND_TARGET_GAP_M = (0.0, 0.05)
#: Shares of the ``around`` family's people: recorded (the others scripted), walking up to
#: where they act, walking away afterwards (the others stay).
AROUND_RECORDED = 0.25
AROUND_WALK_IN = 0.5
AROUND_LEAVE = 0.8
#: Peak walking speed [m/s] of the ``around`` family's people (ISO 13855: 1.6 m/s walking,
#: 2.0 m/s for the body near a machine).
AROUND_WALK_SPEED = (1.0, 2.0)
#: How far a walking person of the ``around`` family comes from / goes to [m] (from where
#: they act), and the least distance from the robot's base of where they go [m].
AROUND_WALK_LENGTH = (1.5, 2.2)
AROUND_EXIT_RADIUS = 2.0
#: A recorded person of the ``around`` family: distance of the pelvis from the robot's base
#: axis [m], heading off facing the base [deg], length of the recording's part played
#: [s, recording time].
AROUND_RECORDED_RADIUS = (0.55, 0.9)
AROUND_RECORDED_HEADING_DEG = 60.0
AROUND_CLIP_S = (4.0, 8.0)


def _path_configurations(base: Scenario, n: int = 25) -> tuple[Any, Any, list[Any]]:
    """The robot, its nominal path and the joint configurations at ``n`` equally spaced path
    times (IK along the path, each solve seeded with the previous one)."""
    from hrcsafe.geometry.transforms import RigidTransform
    from hrcsafe.robot.model import RobotModel
    from hrcsafe.sim.loop import build_path

    robot = RobotModel.load(base.robot.name)
    path, q0 = build_path(base, robot)
    R_world = RigidTransform.from_rpy_xyz(base.path.orientation_rpy, (0, 0, 0)).rotation
    R = base.robot.base.inverse().rotation @ R_world
    qs, q = [], q0
    for tau in np.linspace(0.0, path.duration, n):
        q = robot.inverse_kinematics(path.reference(float(tau)).position, R, q)
        qs.append(q)
    return robot, path, qs


def _path_configurations_cached(base: Scenario) -> tuple[Any, Any, list[Any]]:
    """:func:`_path_configurations` of ``base``, computed once per process."""
    cache = _AROUND_CACHE.setdefault(base.name, {})
    if "path" not in cache:
        cache["path"] = _path_configurations(base)
    path: tuple[Any, Any, list[Any]] = cache["path"]
    return path


def _around_person(
    base: Scenario, rng: np.random.Generator
) -> tuple[dict[str, Any], dict[str, Any]]:
    """A scripted person anywhere around the robot reaching with either hand for a point of
    any robot link at the time the link is there on its nominal path: ``(human table,
    drawn)``."""
    robot, path, qs = _path_configurations_cached(base)
    k = int(rng.integers(len(qs)))
    tau = path.duration * k / (len(qs) - 1)
    a, b = robot.capsules_at(qs[k])
    link = int(rng.integers(robot.capsules.n))
    p = a[link] + rng.uniform(0.0, 1.0) * (b[link] - a[link])
    # the person stands anywhere around that point, outside the robot's base
    for _ in range(50):
        phi = rng.uniform(-math.pi, math.pi)
        d = rng.uniform(0.3, 0.5)
        pelvis = p + d * np.array([math.cos(phi), math.sin(phi), 0.0])
        if math.hypot(pelvis[0], pelvis[1]) > 0.45:
            break
    pelvis[2] = float(np.clip(p[2] - rng.uniform(0.1, 0.35), -0.4, 0.4))
    # the target: on the link's surface toward the person, a little inside the robot's way
    toward = pelvis - p
    toward[2] = 0.0
    toward /= max(float(np.linalg.norm(toward)), 1e-9)
    gap = rng.uniform(*AROUND_TARGET_GAP_M)
    target = p + toward * (robot.capsules.radius[link] + gap)
    yaw = math.degrees(math.atan2(p[1] - pelvis[1], p[0] - pelvis[0]))
    peak = float(rng.uniform(0.4, 2.0))
    hold = float(rng.uniform(0.3, 2.0))
    start = float(rng.uniform(0.0, max(0.0, tau - 0.3)))
    hand = "right" if rng.uniform() < 0.5 else "left"
    human = {
        "kind": "scripted",
        "hand": hand,
        "pelvis_xyz": [float(x) for x in base.robot.base.apply(pelvis)],
        "yaw_deg": yaw,
        "target_xyz": [float(x) for x in base.robot.base.apply(target)],
        "start_s": start,
        "hold_s": hold,
        "peak_speed": peak,
    }
    drawn = {
        "peak_hand_speed": peak,
        "hand": hand,
        "link": robot.capsules.names[link],
        "azimuth_deg": round(math.degrees(phi), 1),
        "acts_at_s": start,
        "stands_at_xy": [float(pelvis[0]), float(pelvis[1])],
    }
    return human, drawn


def _around_recorded(
    base: Scenario, rng: np.random.Generator, data_dir: Any
) -> tuple[dict[str, Any], dict[str, Any]]:
    """A recorded person at a random place around the robot (pelvis 0.55-0.9 m from the
    base's axis) and heading (up to 60 degrees off facing the base), playing 4-8 s of a
    recording: ``(human table, drawn)``."""
    from hrcsafe.human.vicon import RecordingRegistry

    registry = RecordingRegistry.discover(data_dir)
    names = registry.names
    name = str(names[int(rng.integers(len(names)))])
    phi = rng.uniform(-math.pi, math.pi)
    r = rng.uniform(*AROUND_RECORDED_RADIUS)
    pelvis = np.array([r * math.cos(phi), r * math.sin(phi), 0.0])
    facing = phi + math.pi + math.radians(rng.uniform(-1.0, 1.0) * AROUND_RECORDED_HEADING_DEG)
    world = base.robot.base.apply(pelvis)
    world_yaw = facing + math.atan2(base.robot.base.rotation[1, 0], base.robot.base.rotation[0, 0])
    human = _vicon_placement(name, data_dir, rng, world[:2], world_yaw)
    duration = registry.load(name).duration
    clip = float(rng.uniform(*AROUND_CLIP_S))
    start = float(rng.uniform(0.0, max(0.0, duration - clip)))
    human["start_s"] = start
    human["end_s"] = min(duration, start + clip)
    drawn = {
        "recording": name,
        "human_speed_scale": human["speed"],
        "azimuth_deg": round(math.degrees(phi), 1),
        "acts_at_s": float(rng.uniform(1.0, 3.0)),
        "stands_at_xy": [float(pelvis[0]), float(pelvis[1])],
    }
    return human, drawn


def _away(base: Scenario, ref: list[float], where: Any, rng: np.random.Generator) -> list[float]:
    """A floor point (world frame) for reference point ``ref`` that puts a person standing at
    ``where`` (robot frame) 1.5-2.2 m away, outward +-60 degrees, at least 2 m from the base."""
    where = np.asarray(where, dtype=float)[:2]
    outward = math.atan2(where[1], where[0])
    length = float(rng.uniform(*AROUND_WALK_LENGTH))
    for _ in range(20):
        ang = outward + math.radians(rng.uniform(-60.0, 60.0))
        delta = length * np.array([math.cos(ang), math.sin(ang), 0.0])
        if float(np.linalg.norm(where + delta[:2])) >= AROUND_EXIT_RADIUS:
            break
        length += 0.2
    world = base.robot.base.apply_vector(delta)
    return [ref[0] + float(world[0]), ref[1] + float(world[1])]


def _reference(human: dict[str, Any]) -> list[float]:
    """The floor point a walk moves: a scripted person's pelvis, a recording's origin."""
    key = "pelvis_xyz" if human["kind"] == "scripted" else "offset_xyz"
    return [float(x) for x in human[key][:2]]


def _around_walk_in(
    base: Scenario, human: dict[str, Any], where: Any, rng: np.random.Generator, acts_at: float
) -> tuple[list[dict[str, Any]], float]:
    """The first ``[[human.walk]]`` rows of an ``around`` person who acts at ``acts_at`` [s]
    standing at ``where`` (x, y) [m, robot frame]: half of them walk up from 1.5-2.2 m away at
    1.0-2.0 m/s and arrive 0-0.5 s before they act, which is later when the walk takes longer;
    and when they act [s]."""
    here = _reference(human)
    if rng.uniform() >= AROUND_WALK_IN:
        return [{"xy": here, "wait_s": 0.0}], acts_at
    start = _away(base, here, where, rng)
    v_in = float(rng.uniform(*AROUND_WALK_SPEED))
    t_walk = 15.0 / 8.0 * float(np.linalg.norm(np.subtract(start, here))) / v_in
    slack = float(rng.uniform(0.0, 0.5))
    begin = max(0.0, acts_at - slack - t_walk)
    rows = [{"xy": start, "wait_s": begin}, {"xy": here, "speed": v_in, "wait_s": 0.0}]
    return rows, max(acts_at, begin + t_walk + slack)


def _around_walk_out(
    base: Scenario,
    human: dict[str, Any],
    where: Any,
    rng: np.random.Generator,
    rows: list[dict[str, Any]],
    done_at: float,
) -> tuple[list[dict[str, Any]], float | None]:
    """The whole ``[[human.walk]]`` of an ``around`` person (``rows``: from
    :func:`_around_walk_in`) done acting at ``done_at`` [s]: 80 % walk away 0-0.5 s later
    (1.5-2.2 m, outward +-60 degrees, to at least 2 m from the base, at 1.0-2.0 m/s); and when
    they have left [s] (``None``: they stay).  No rows: the person stays where they are."""
    walks_in = len(rows) > 1
    if rng.uniform() >= AROUND_LEAVE:
        return (rows if walks_in else []), None
    rows = [dict(r) for r in rows]
    leave_at = done_at + float(rng.uniform(0.0, 0.5))
    rows[-1]["wait_s"] = max(0.0, leave_at - _arrival(rows))
    v_out = float(rng.uniform(*AROUND_WALK_SPEED))
    exit_point = _away(base, _reference(human), where, rng)
    rows.append({"xy": exit_point, "speed": v_out, "wait_s": 0.0})
    return rows, _arrival(rows)


#: Least clearance [m] between the person and the robot at the start of an ``around`` run
#: (nobody stands inside the arm): a closer draw is drawn again.
AROUND_START_CLEARANCE_M = 0.05


def _check_start_clearance(base: Scenario, motion: Any, drawn: dict[str, Any]) -> None:
    """Refuse (:class:`ConfigError`, so the draw is repeated) a person who would stand inside
    or against the robot at ``t = 0`` (its start configuration on the path)."""
    from hrcsafe.geometry.capsules import min_capsule_distances
    from hrcsafe.human.skeleton import default_skeleton
    from hrcsafe.sim.humans import joint_positions

    robot, _, qs = _path_configurations_cached(base)
    sk = default_skeleton()
    pos, valid = joint_positions(motion, 0.0)
    ra, rb = robot.capsules_at(qs[0])
    hv = valid[sk.capsule_proximal] & valid[sk.capsule_distal]
    ha = np.where(hv[:, None], pos[sk.capsule_proximal], 0.0)
    hb = np.where(hv[:, None], pos[sk.capsule_distal], 0.0)
    d = min_capsule_distances(
        ra[None], rb[None], robot.capsules.radius, ha[None], hb[None], sk.capsule_radius, hv[None]
    )[0]
    if float(d[0]) < AROUND_START_CLEARANCE_M:
        raise ConfigError(
            "campaign variant",
            drawn.get("stands_at_xy"),
            f"a person at least {AROUND_START_CLEARANCE_M} m from the robot at the start "
            f"(this draw: {float(d[0]):.3f} m)",
        )


def _arrival(rows: list[dict[str, Any]]) -> float:
    """When a walk of ``rows`` arrives at its last waypoint [s]."""
    t = 0.0
    for k, row in enumerate(rows):
        if k:
            length = float(np.linalg.norm(np.subtract(row["xy"], rows[k - 1]["xy"])))
            t += 15.0 / 8.0 * length / float(row["speed"])
        if k < len(rows) - 1:
            t += float(row["wait_s"])
    return t


def _around_cameras(pelvis_world: Any, rng: np.random.Generator) -> list[dict[str, Any]]:
    """Two cameras in front of the person (between the person and the robot and beyond, 40-70
    degrees to either side), 2.5-3 m away and 1.2-1.8 m up, looking at the chest."""
    pel = np.asarray(pelvis_world, dtype=float)
    facing = math.atan2(-pel[1], -pel[0])  # toward the robot's base
    cams = []
    for k, side in enumerate((-1.0, 1.0)):
        ang = facing + side * math.radians(rng.uniform(40.0, 70.0))
        r = rng.uniform(2.5, 3.0)
        eye = pel + np.array([r * math.cos(ang), r * math.sin(ang), 0.0])
        eye[2] = rng.uniform(1.2, 1.8)
        cams.append(
            {
                "id": "main" if k == 0 else "secondary",
                "eye": [float(x) for x in eye],
                "target": [float(pel[0]), float(pel[1]), float(pel[2] + 0.4)],
                "outlier_probability": float(rng.uniform(0.0, 0.01)),
            }
        )
    return cams


def make_variant(
    base: Scenario, seed: int, index: int, perception: str = "cameras", data_dir: Any = None
) -> tuple[Scenario, dict[str, Any]]:
    """Variant ``index`` of ``base`` for campaign seed ``seed`` (module docstring).

    A draw that gives an impossible person (a hand target out of the arm's reach) is redrawn,
    deterministically (attempt ``k`` uses ``default_rng([seed, index, k])``).
    """
    from hrcsafe.human.skeleton import default_skeleton
    from hrcsafe.sim.humans import build_human

    last: ConfigError | None = None
    for attempt in range(20):
        try:
            scenario, drawn = _draw_variant(base, seed, index, attempt, perception, data_dir)
            build_human(scenario.human, default_skeleton(), scenario.robot.base.inverse())
        except ConfigError as exc:
            last = exc
            continue
        return scenario, drawn
    raise ConfigError(
        "campaign variant", index, f"a drawable variant of {base.name!r} (last error: {last})"
    )


def _draw_variant(
    base: Scenario, seed: int, index: int, attempt: int, perception: str, data_dir: Any
) -> tuple[Scenario, dict[str, Any]]:
    rng = np.random.default_rng([seed, index] if attempt == 0 else [seed, index, attempt])
    raw = copy.deepcopy(base.raw)
    raw["name"] = f"{base.name}-campaign{seed}-{index:04d}"
    raw["seed"] = int(rng.integers(0, 2**31 - 1))
    drawn: dict[str, Any] = {}
    walk_in: list[dict[str, Any]] = []
    crowd = isinstance(raw.get("human"), list)  # several people: they stay as written
    human: Any = raw.get("human") if crowd else dict(raw.get("human", {"kind": "none"}))
    around = base.name in FAMILIES
    use_vicon = not (around or crowd) and (
        human.get("kind") == "vicon" or (human.get("kind") == "scripted" and rng.uniform() < 0.25)
    )
    if around:
        if rng.uniform() < AROUND_RECORDED:
            human, drawn_person = _around_recorded(base, rng, data_dir)
        else:
            human, drawn_person = _around_person(base, rng)
        drawn.update(drawn_person)
        walk_in, acts_at = _around_walk_in(
            base, human, drawn["stands_at_xy"], rng, drawn["acts_at_s"]
        )
        if human["kind"] == "scripted":
            human["start_s"] = acts_at
        drawn["acts_at_s"] = acts_at
        drawn["walks_in"] = len(walk_in) > 1
    elif use_vicon:
        from hrcsafe.human.vicon import RecordingRegistry

        names = RecordingRegistry.discover(data_dir).names
        name = str(names[int(rng.integers(len(names)))])
        human = _vicon_placement(name, data_dir, rng)
        drawn.update(recording=name, human_speed_scale=human["speed"], start_s=human["start_s"])
    elif not crowd and human.get("kind") == "scripted":
        shift = np.zeros(3)
        shift[:2] = rng.uniform(-0.05, 0.05, 2)
        pelvis = np.asarray(human["pelvis_xyz"], dtype=float) + shift
        target = np.asarray(human["target_xyz"], dtype=float) + rng.uniform(-0.06, 0.06, 3)
        human.update(
            pelvis_xyz=[float(x) for x in pelvis],
            target_xyz=[float(x) for x in target],
            start_s=float(rng.uniform(0.0, 1.5)),
            hold_s=float(rng.uniform(0.3, 2.0)),
            peak_speed=float(rng.uniform(0.4, 2.0)),
        )
        human.pop("reach_s", None)
        human.pop("withdraw_s", None)
        drawn.update(peak_hand_speed=human["peak_speed"])
    raw["human"] = human
    tracking = dict(raw.get("tracking", {}))
    tracking["mode"] = perception
    cams = []
    if around:
        stands = base.robot.base.apply(np.array([*drawn["stands_at_xy"], 0.3]))
        cams = _around_cameras(stands, rng)
    for k, eye in enumerate(() if around else _CAMERA_EYES):
        cam: dict[str, Any] = {
            "id": "main" if k == 0 else "secondary",
            "eye": [float(x) for x in np.asarray(eye) + rng.uniform(-0.2, 0.2, 3)],
            "outlier_probability": float(rng.uniform(0.0, 0.01)),
        }
        cams.append(cam)
    if rng.uniform() < 0.2:
        t0 = float(rng.uniform(0.0, max(0.1, base.duration_s - 1.0)))
        cams[int(rng.integers(2))]["loss_windows"] = [[t0, t0 + float(rng.uniform(0.3, 1.0))]]
        drawn["camera_loss"] = True
    if rng.uniform() < 0.1:
        t0 = float(rng.uniform(0.0, max(0.1, base.duration_s - 1.0)))
        cams[int(rng.integers(2))]["stuck_windows"] = [[t0, t0 + float(rng.uniform(0.2, 0.6))]]
        drawn["camera_stuck"] = True
    tracking["cameras"] = cams
    raw["tracking"] = tracking
    scenario = parse_scenario(_toml(raw), f"campaign:{raw['name']}")
    if not (around or crowd or use_vicon) and human.get("kind") == "scripted":
        # a scripted person withdraws: the run lasts until the task could be done at nominal
        # speed after that (a robot that waits for the person can still complete it)
        from hrcsafe.human.skeleton import default_skeleton
        from hrcsafe.sim.humans import build_human

        motion = build_human(scenario.human, default_skeleton(), scenario.robot.base.inverse())
        _, path, _ = _path_configurations_cached(base)
        done = float(motion.duration)
        drawn["person_done_s"] = round(done, 3)
        drawn["person_left_s"] = round(done, 3)
        raw["duration_s"] = max(base.duration_s, done + path.duration + AROUND_TAIL_S)
        scenario = parse_scenario(_toml(raw), f"campaign:{raw['name']}")
    if around:
        # walking up and away, and long enough for the task at nominal speed after the person
        # has left (or, staying, after the person's motion)
        from hrcsafe.human.skeleton import default_skeleton
        from hrcsafe.sim.humans import build_human

        motion = build_human(scenario.human, default_skeleton(), scenario.robot.base.inverse())
        _, path, _ = _path_configurations_cached(base)
        done = float(motion.duration)
        rows, left = _around_walk_out(base, human, drawn["stands_at_xy"], rng, walk_in, done)
        if rows:
            raw["human"] = {**human, "walk": rows}
        end = done if left is None else left
        raw["duration_s"] = max(base.duration_s, end + path.duration + AROUND_TAIL_S)
        drawn["person_done_s"] = round(done, 3)
        _check_start_clearance(base, motion, drawn)
        if left is not None:
            drawn["person_left_s"] = round(left, 3)
        scenario = parse_scenario(_toml(raw), f"campaign:{raw['name']}")
    return scenario, drawn


def _toml(raw: dict[str, Any]) -> str:
    from hrcsafe.io.toml_writer import dumps

    return dumps(raw)


Payload = tuple[int, str, dict[str, Any], tuple[str, ...], str, str]


def run_variant(payload: Payload) -> RunRecord:
    """Run one variant (a picklable top-level function for worker processes and Dask)."""
    index, text, drawn, controllers, preset, fault = payload
    scenario = parse_scenario(text, f"campaign variant {index}")
    summaries = {c: simulate(scenario, c, preset).summary for c in controllers}
    return RunRecord(index, text, drawn, summaries, fault)


def fault_table(base: Scenario, seed: int, index: int, kind: str) -> dict[str, Any]:
    """The ``[faults]`` table of fault ``kind`` for variant ``index``: a start drawn in the
    run's middle (after the set-up's first half second, at least 1.5 s before the end), a
    duration of 0.5-1.5 s, the main or the secondary camera (from
    ``default_rng([seed, index, 1000 + k])``, ``k`` the fault's place in :data:`FAULTS`)."""
    rng = np.random.default_rng([seed, index, 1000 + FAULTS.index(kind)])
    latest = max(0.5, base.duration_s - 1.5)
    return {
        "kind": kind,
        "start_s": float(rng.uniform(0.5, latest)),
        "duration_s": float(rng.uniform(0.5, 1.5)),
        "camera": "main" if rng.uniform() < 0.5 else "secondary",
    }


def _quantiles(x: Sequence[float]) -> dict[str, float | None]:
    a = np.asarray([v for v in x if v is not None and np.isfinite(v)], dtype=float)
    if not a.size:
        return {"min": None, "p01": None, "median": None}
    return {"min": float(a.min()), "p01": float(np.percentile(a, 1)), "median": float(np.median(a))}


def _speed_of(record: RunRecord, summary: dict[str, Any]) -> float:
    return float(summary.get("max_human_speed_mps") or 0.0)


def aggregate(records: Sequence[RunRecord], controllers: Sequence[str]) -> dict[str, Any]:
    """Per-controller campaign statistics (the ``controllers`` object of the JSON)."""
    out: dict[str, Any] = {}
    for c in controllers:
        sums = [r.summaries[c] for r in records]
        contact = [s["contact_steps"] > 0 for s in sums]
        robot = [s.get("robot_caused_contact_steps", 0) > 0 for s in sums]
        done = [bool(s["task_completed"]) for s in sums]
        ratios = [s["task_time_s"] / s["nominal_task_time_s"] for s in sums if s["task_completed"]]
        delays = [s["task_time_s"] - s["nominal_task_time_s"] for s in sums if s["task_completed"]]
        buckets: dict[str, dict[str, int]] = {}
        for lo, hi in itertools.pairwise(SPEED_BUCKETS):
            key = f"{lo:.1f}-{hi:.1f}" if math.isfinite(hi) else f">{lo:.1f}"
            idx = [k for k, r in enumerate(records) if lo <= _speed_of(r, sums[k]) < hi]
            buckets[key] = {
                "runs": len(idx),
                "contact_runs": sum(contact[k] for k in idx),
                "robot_caused_contact_runs": sum(robot[k] for k in idx),
            }
        links: dict[str, dict[str, int]] = {}
        for k, summ in enumerate(sums):
            name = summ.get("min_separation_link") or "none"
            e = links.setdefault(
                name, {"runs": 0, "contact_runs": 0, "robot_caused_contact_runs": 0}
            )
            e["runs"] += 1
            e["contact_runs"] += int(contact[k])
            e["robot_caused_contact_runs"] += int(robot[k])
        # the runs in which the person withdraws with time left for the task at nominal speed
        # (the around family's scripted people, by construction)
        left = [k for k, r in enumerate(records) if r.drawn.get("person_left_s") is not None]
        out[c] = {
            "runs": len(sums),
            "contact_runs": int(sum(contact)),
            "robot_caused_contact_runs": int(sum(robot)),
            "min_separation_m": _quantiles([s["min_separation_m"] for s in sums]),
            "task_completion_rate": float(np.mean(done)) if done else None,
            "task_time_ratio_median": float(np.median(ratios)) if ratios else None,
            "task_delay_s_median": float(np.median(delays)) if delays else None,
            "stopped_s_total": float(sum(s["stopped_s"] for s in sums)),
            "qp_failure_runs": int(sum(s["qp_failures"] > 0 for s in sums)),
            "by_human_speed_mps": buckets,
            "by_robot_link": dict(sorted(links.items())),
            "robot_caused_variants": [r.index for k, r in enumerate(records) if robot[k]],
            "person_left_runs": len(left),
            "task_completion_rate_person_left": (
                float(np.mean([done[k] for k in left])) if left else None
            ),
        }
    return out


def _run_all(
    payloads: Sequence[Payload],
    workers: int,
    backend: str,
    address: str | None,
    progress: Callable[[int, int], None] | None,
) -> list[RunRecord]:
    """Every payload's record, on the backend (in payload order)."""
    records: list[RunRecord] = []
    total = len(payloads)

    def done(rec: RunRecord) -> None:
        records.append(rec)
        if progress is not None:
            progress(len(records), total)

    if backend == "dask":
        from dask.distributed import Client, as_completed

        with Client(address) as client:
            futures = client.map(run_variant, payloads, pure=False)
            for fut in as_completed(futures):
                done(fut.result())
    elif workers == 1:
        for p in payloads:
            done(run_variant(p))
    else:
        with ProcessPoolExecutor(max_workers=workers) as pool:
            for rec in pool.map(run_variant, payloads, chunksize=1):
                done(rec)
    order = {(p[5], p[0]): k for k, p in enumerate(payloads)}
    records.sort(key=lambda r: order[(r.fault, r.index)])
    return records


def run_campaign(
    base: Scenario,
    runs: int,
    controllers: Sequence[str] = ("cbf", "ssm"),
    *,
    seed: int = 0,
    workers: int = 1,
    preset: str = "default",
    perception: str = "cameras",
    backend: str = "process",
    address: str | None = None,
    out_dir: Path | None = None,
    progress: Callable[[int, int], None] | None = None,
    faults: bool = False,
) -> dict[str, Any]:
    """Run ``runs`` variants of ``base`` with each controller and aggregate (module docstring).

    Parameters
    ----------
    backend : {"process", "dask"}
        Local worker processes (``workers`` of them), or a Dask cluster at ``address``
        (``pip install hrcsafe[dask]``).
    faults : bool
        Run the fault matrix instead (:data:`~hrcsafe.sim.faults.FAULTS`): every variant
        once with each fault (:func:`fault_table`); the result's ``faults`` object has, per
        fault and controller, :func:`aggregate_faults`.  Camera faults need
        ``perception = "cameras"``.
    """
    if runs < 1:
        raise ConfigError("runs", runs, "an integer >= 1")
    if workers < 1:
        raise ConfigError("workers", workers, "an integer >= 1")
    if backend not in BACKENDS:
        raise ConfigError("backend", backend, f"one of {', '.join(BACKENDS)}")
    if backend == "dask" and not address:
        raise ConfigError("address", address, "the scheduler address of a Dask cluster")
    if faults and perception != "cameras":
        raise ConfigError("perception", perception, '"cameras" for a fault campaign')
    payloads: list[Payload] = []
    for i in range(runs):
        sc, drawn = make_variant(base, seed, i, perception)
        if not faults:
            payloads.append((i, sc.to_toml(), drawn, tuple(controllers), preset, "none"))
            continue
        for kind in FAULTS:
            fault = fault_table(base, seed, i, kind)
            text = sc.with_changes(faults=fault).to_toml()
            payloads.append((i, text, {**drawn, "fault": fault}, tuple(controllers), preset, kind))
    records = _run_all(payloads, workers, backend, address, progress)
    result: dict[str, Any] = {
        "scenario": base.name,
        "runs": runs,
        "seed": seed,
        "preset": preset,
        "perception": perception,
    }
    if faults:
        result["faults"] = {
            kind: aggregate_faults([r for r in records if r.fault == kind], controllers)
            for kind in FAULTS
        }
    else:
        result["controllers"] = aggregate(records, controllers)
    if out_dir is not None:
        result["saved_scenarios"] = save_failures(records, controllers, out_dir, preset)
    return result


def aggregate_faults(
    records: Sequence[RunRecord], controllers: Sequence[str]
) -> dict[str, dict[str, Any]]:
    """Per controller, the runs of one fault: ``runs``, ``contact_runs``,
    ``robot_caused_contact_runs``, ``time_to_stop_s`` (``median``, ``max`` over the runs that
    stopped after the fault), ``never_stopped_runs``, ``stopped_s_total``, and for
    ``loop_dies`` ``within_stop_bound_runs`` (runs at rest within the watchdog time plus the
    arm's stopping time)."""
    out: dict[str, dict[str, Any]] = {}
    for c in controllers:
        sums = [r.summaries[c] for r in records]
        stops = [s["fault"]["time_to_stop_s"] for s in sums]
        times = [x for x in stops if x is not None]
        entry: dict[str, Any] = {
            "runs": len(sums),
            "contact_runs": int(sum(s["contact_steps"] > 0 for s in sums)),
            "robot_caused_contact_runs": int(
                sum(s.get("robot_caused_contact_steps", 0) > 0 for s in sums)
            ),
            "time_to_stop_s": {
                "median": float(np.median(times)) if times else None,
                "max": float(np.max(times)) if times else None,
            },
            "never_stopped_runs": int(sum(x is None for x in stops)),
            "stopped_s_total": float(sum(s["stopped_s"] for s in sums)),
        }
        bounds = [s["fault"].get("stop_bound_s") for s in sums]
        if any(b is not None for b in bounds):
            entry["within_stop_bound_runs"] = int(
                sum(
                    x is not None and b is not None and x <= b
                    for x, b in zip(stops, bounds, strict=True)
                )
            )
        out[c] = entry
    return out


def save_failures(
    records: Sequence[RunRecord], controllers: Sequence[str], out_dir: Path, preset: str = "default"
) -> list[str]:
    """Write each variant that had a contact or a QP failure as a standalone scenario file."""
    out_dir = Path(out_dir) / "failing"
    saved = []
    for r in records:
        bad = [
            c
            for c in controllers
            if r.summaries[c]["contact_steps"] > 0 or r.summaries[c]["qp_failures"] > 0
        ]
        if not bad:
            continue
        out_dir.mkdir(parents=True, exist_ok=True)
        stem = f"variant_{r.index:04d}" + ("" if r.fault == "none" else f"_{r.fault}")
        path = out_dir / f"{stem}.toml"
        notes = [
            f"campaign variant {r.index}: replay with "
            f"`hrcsafe run {path.name} --controller NAME --preset {preset}`"
        ]
        for c in bad:
            s = r.summaries[c]
            notes.append(
                f"{c}: contact_steps={s['contact_steps']}, "
                f"robot_caused_contact_steps={s.get('robot_caused_contact_steps', 0)}, "
                f"qp_failures={s['qp_failures']}, min_separation_m={s['min_separation_m']}"
            )
        notes.append(f"drawn: {r.drawn}")
        path.write_text("\n".join(f"# {n}" for n in notes) + "\n" + r.scenario_toml)
        saved.append(str(path))
    return saved
