"""Skeleton publishers: a recorded person played as one or more cameras, in real time.

:func:`publish_skeletons` is what ``hrcsafe publish-skeleton`` runs in its own process: the
scenario's person (a Vicon recording, a scripted person) is watched by the scenario's
simulated cameras (:class:`~hrcsafe.sim.cameras.SimulatedCamera`: noise, latency, clock
jitter, dropouts, outliers; no robot in the way), and each frame is published on its camera's
topic (:class:`~hrcsafe.io.zenoh_stream.SkeletonPublisher`) when it *arrives*, i.e. at wall
time ``epoch + arrival``, stamped with its capture time ``epoch + stamp`` (system clock).

Time line (the live runtime's, :mod:`hrcsafe.cell.live`): the cameras' time 0 is the system
time ``epoch`` [s since 1970]; the person holds the first pose of the motion for ``warmup_s``
(the scenario's ``tracking.warmup_s``) and then moves (:class:`~hrcsafe.sim.perception.
DelayedMotion`), so the runtime, whose time 0 is ``epoch + warmup_s``, sees at its time ``t`` the
person the simulator would at ``t``.  Frames whose arrival has already passed when the
publisher is ready are skipped and counted (a publisher started late).
"""

from __future__ import annotations

import time
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from hrcsafe.errors import ConfigError
from hrcsafe.human.skeleton import Skeleton, default_skeleton
from hrcsafe.human.vicon import RecordingRegistry
from hrcsafe.sim.cameras import SimulatedCamera
from hrcsafe.sim.humans import build_human, people_of
from hrcsafe.sim.perception import DelayedMotion, tracking_setup
from hrcsafe.sim.scenario import Scenario, load_scenario
from hrcsafe.tracking.frames import SkeletonFrame

#: The scenario that places a recording given alone (``hrcsafe publish-skeleton RECORDING``).
RECORDING_SCENARIO = "handover"
#: Topic of camera ``<id>``: ``<prefix>/<id>``.
DEFAULT_TOPIC_PREFIX = "hrcsafe/skeleton"


def camera_topic(camera_id: str, prefix: str = DEFAULT_TOPIC_PREFIX) -> str:
    """The topic camera ``camera_id`` publishes on (``<prefix>/<camera_id>``)."""
    return f"{prefix.strip('/')}/{camera_id}"


def source_scenario(source: str) -> Scenario:
    """The scenario of a publisher: a scenario (built-in name or ``.toml``), or a Vicon
    recording (a shipped recording's name, or a ``.csv`` / ``.csv.gz`` file) placed as in the
    ``handover`` scenario.

    Raises
    ------
    ConfigError
        Neither a scenario nor a recording.
    """
    p = Path(source)
    is_csv = p.name.endswith((".csv", ".csv.gz"))
    if not is_csv:
        try:
            return load_scenario(source)
        except ConfigError:
            if source not in RecordingRegistry.discover().names:
                raise ConfigError(
                    "publish-skeleton.source",
                    source,
                    "a scenario (built-in name or .toml file), a shipped recording "
                    f"({', '.join(RecordingRegistry.discover().names)}) or a Vicon .csv file",
                ) from None
    base = load_scenario(RECORDING_SCENARIO)
    human = dict(base.raw["human"])
    if is_csv:
        if not p.is_file():
            raise ConfigError("publish-skeleton.source", source, "an existing Vicon .csv file")
        human["recording"] = p.name.removesuffix(".gz").removesuffix(".csv")
        human["data_dir"] = str(p.resolve().parent)
    else:
        human["recording"] = source
    return base.with_changes(human=human)


@dataclass(frozen=True)
class PlayedFrames:
    """What a publisher plays: each camera's frames in arrival order.

    Attributes
    ----------
    frames : tuple of SkeletonFrame
        Every camera's frames (capture ``stamp`` and ``arrival`` on the cameras' clock, 0 at
        ``epoch``), sorted by arrival.
    duration_s : float
        The cameras' time [s] the frames cover (the scenario's duration plus the warm-up).
    warmup_s : float
        The warm-up [s] (the person holds still).
    """

    frames: tuple[SkeletonFrame, ...]
    duration_s: float
    warmup_s: float


def camera_frames(
    scenario: Scenario, cameras: Sequence[str], skeleton: Skeleton | None = None
) -> PlayedFrames:
    """The frames the scenario's simulated cameras ``cameras`` (their ids) capture of its
    person over its duration (and the warm-up before it), without a robot in the way.

    Raises
    ------
    ConfigError
        A camera id the scenario does not have.
    """
    sk = skeleton or default_skeleton()
    setup = tracking_setup(scenario.tracking, int(scenario.seed))
    by_id = {c.camera_id: c for c in setup.cameras}
    for cid in cameras:
        if cid not in by_id:
            raise ConfigError(
                "publish-skeleton.camera", cid, f"a camera of the scenario ({', '.join(by_id)})"
            )
    warmup = float(setup.spec.warmup_s)
    duration = float(scenario.duration_s) + warmup
    motion = build_human(
        scenario.human, sk, scenario.robot.base.inverse(), until_s=scenario.duration_s
    )
    person = people_of(motion)[0]
    frames: list[SkeletonFrame] = []
    for cid in cameras:
        cam = SimulatedCamera(by_id[cid], DelayedMotion(person, warmup), None, sk)
        frames.extend(f for f in cam.poll(duration + 1.0) if f.stamp <= duration)
    frames.sort(key=lambda f: f.arrival)
    return PlayedFrames(tuple(frames), duration, warmup)


@dataclass(frozen=True)
class PublishStats:
    """What :func:`publish_skeletons` did: frames published and skipped per camera, and the
    lateness of the publications [s] (median, largest)."""

    published: dict[str, int]
    skipped_late: dict[str, int]
    lateness_median_s: float
    lateness_max_s: float

    def as_dict(self) -> dict[str, Any]:
        return {
            "published": dict(self.published),
            "skipped_late": dict(self.skipped_late),
            "lateness_median_s": self.lateness_median_s,
            "lateness_max_s": self.lateness_max_s,
        }


#: A frame published later than this after its arrival time [s] is skipped instead (the
#: runtime would see it as a camera with a latency it does not have).
MAX_LATENESS_S = 0.05


def publish_skeletons(
    played: PlayedFrames,
    publish: Callable[[SkeletonFrame, int], None],
    epoch: float,
    *,
    sleep: Callable[[float], None] = time.sleep,
    now: Callable[[], float] = time.time,
    should_stop: Callable[[], bool] = lambda: False,
) -> PublishStats:
    """Publish ``played`` in real time: each frame at system time ``epoch + arrival`` [s]
    (``publish(frame, stamp_ns)``, the capture time ``epoch + stamp`` in ns since 1970).

    A frame more than :data:`MAX_LATENESS_S` late is skipped and counted.
    """
    published: dict[str, int] = {}
    skipped: dict[str, int] = {}
    late: list[float] = []
    for f in played.frames:
        if should_stop():
            break
        due = epoch + f.arrival
        wait = due - now()
        if wait > 0.0:
            sleep(wait)
        lateness = now() - due
        if lateness > MAX_LATENESS_S:
            skipped[f.camera_id] = skipped.get(f.camera_id, 0) + 1
            continue
        publish(f, round((epoch + f.stamp) * 1e9))
        published[f.camera_id] = published.get(f.camera_id, 0) + 1
        late.append(max(0.0, lateness))
    late.sort()
    return PublishStats(
        published,
        skipped,
        late[len(late) // 2] if late else 0.0,
        late[-1] if late else 0.0,
    )


def run_publisher(
    source: str,
    cameras: Sequence[str] = (),
    *,
    connect: Sequence[str] = (),
    listen: Sequence[str] = (),
    topic_prefix: str = DEFAULT_TOPIC_PREFIX,
    topics: Mapping[str, str] | None = None,
    domain_id: int = 0,
    epoch: float | None = None,
    read_epoch: Callable[[], float] | None = None,
    ready: Callable[[], None] = lambda: None,
    should_stop: Callable[[], bool] = lambda: False,
) -> PublishStats:
    """``hrcsafe publish-skeleton``: play ``source`` as the cameras ``cameras`` (default: all
    the scenario's) over Zenoh, each on ``<topic_prefix>/<camera id>`` (or its topic in
    ``topics``, camera id -> topic) in ROS 2 domain ``domain_id``.

    The frames are computed first; then ``ready()`` is called and the cameras' time 0 is
    ``epoch`` (system time [s]), or what ``read_epoch()`` returns (the live runtime sends it),
    or now.
    """
    from hrcsafe.io.zenoh_stream import SkeletonPublisher, zenoh_config

    scenario = source_scenario(source)
    sk = default_skeleton()
    ids = list(cameras) or [c.camera_id for c in tracking_setup(scenario.tracking, 0).cameras]
    chosen = dict(topics or {})
    unknown = sorted(set(chosen) - set(ids))
    if unknown:
        raise ConfigError(
            "publish-skeleton.topic", unknown, f"topics of the cameras played ({', '.join(ids)})"
        )
    played = camera_frames(scenario, ids, sk)
    config = zenoh_config(listen=tuple(listen), connect=tuple(connect))
    pubs: dict[str, Any] = {}
    try:
        for cid in ids:
            topic = chosen.get(cid) or camera_topic(cid, topic_prefix)
            pubs[cid] = SkeletonPublisher(topic, cid, sk.joint_names, config, domain_id=domain_id)
        ready()
        t0 = epoch if epoch is not None else (read_epoch() if read_epoch else time.time())

        def publish(frame: SkeletonFrame, stamp_ns: int) -> None:
            pubs[frame.camera_id].publish(frame, stamp_ns)

        return publish_skeletons(played, publish, t0, should_stop=should_stop)
    finally:
        for p in pubs.values():
            p.close()
