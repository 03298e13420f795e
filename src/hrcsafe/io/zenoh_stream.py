"""The live skeleton stream: ``hrcsafe_msgs/msg/Skeleton`` frames over Zenoh, the rmw_zenoh way.

A camera process publishes its frames with :class:`SkeletonPublisher`; the safety runtime reads
them with :class:`ZenohSkeletonSource`, a :class:`~hrcsafe.tracking.sources.SkeletonSource`.
On the wire everything is what rmw_zenoh (ROS 2 Jazzy) uses, so that ROS 2 nodes on
``rmw_zenoh_cpp`` see the topic (``ros2 topic list``, ``ros2 topic echo`` once the
``hrcsafe_msgs`` interface package is built) and a ROS 2 camera driver could publish to the
runtime:

data key
    ``<domain>/<topic without leading '/'>/hrcsafe_msgs::msg::dds_::Skeleton_/<RIHS01 hash>``
    (:func:`topic_key`).
payload
    CDR little-endian with the encapsulation header ``00 01 00 00``
    (:mod:`hrcsafe.io.skeleton_msg`).
attachment
    Zenoh serialization of ``(int64 sequence number, int64 source timestamp [ns, system
    clock], 16-byte gid)``: 8 + 8 + 1 (length 16) + 16 = 33 bytes (:func:`rmw_attachment`);
    rmw_zenoh drops samples without it.
liveliness tokens
    ``@ros2_lv/<domain>/<zid>/<nid>/<nid>/NN/<enclave>/<namespace>/<node>`` for the node and
    ``@ros2_lv/<domain>/<zid>/<nid>/<eid>/MP/<enclave>/<namespace>/<node>/<topic>/<type>/
    <hash>/<qos>`` for the publisher, ``/`` written ``%`` (:func:`liveliness_tokens`).

Sessions are Zenoh peers with multicast and gossip scouting off and explicit endpoints
(:func:`zenoh_config`): one side listens (the runtime, say ``tcp/127.0.0.1:7450``), the others
connect; endpoints are loopback-only unless ``allow_remote=True``.  A publisher that dies
(even by ``SIGKILL``) closes its TCP connection: the source then simply stops receiving.

Times: a frame's header stamp is its capture time on the system clock; the source maps it onto
the runtime's clock by subtracting ``clock_offset_s`` (the system time at the runtime clock's
time 0), and stamps each frame's arrival with the runtime clock when the sample is received.
The machines' system clocks must agree (NTP/PTP) when cameras run elsewhere.
"""

from __future__ import annotations

import ipaddress
import json
import math
import numbers
import re
import secrets
import threading
import time
from collections import deque
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import NamedTuple, Protocol

import zenoh
import zenoh.ext as zext

from hrcsafe._closing import Closing
from hrcsafe.errors import ConfigError, HrcsafeError, SensorFrameError
from hrcsafe.io.skeleton_msg import (
    camera_id_problem,
    check_joint_names,
    decode_frame,
    encode_frame,
    type_hash,
)
from hrcsafe.tracking.frames import SkeletonFrame

#: The message type as rmw_zenoh names it in keys and tokens.
RMW_TYPE_NAME = "hrcsafe_msgs::msg::dds_::Skeleton_"
#: The publisher's QoS in rmw_zenoh's token form: reliable, volatile, keep last 10 (fields equal
#: to rmw_zenoh's defaults are left empty, as rmw_zenoh writes them).
RMW_QOS = "::,10:,:,:,,"
#: Largest ROS 2 domain id.
MAX_DOMAIN_ID = 232
#: Default capacity [frames] of a source's queue (about 1.7 s of 5 cameras at 30 Hz).
DEFAULT_QUEUE_FRAMES = 256

_ENDPOINT = re.compile(
    r"^(?P<proto>tcp|udp)/(?P<host>\[[0-9A-Fa-f:.]+\]|[A-Za-z0-9.-]+):(?P<port>\d{1,5})$"
)
_TOPIC_TOKEN = re.compile(r"^[A-Za-z_][A-Za-z0-9_]*$")
_NODE_NAME = re.compile(r"^[A-Za-z_][A-Za-z0-9_]{0,254}$")
_MAX_TOPIC_CHARS = 255


class StreamError(HrcsafeError):
    """The Zenoh stream failed (a publication the session refused) or was used after
    ``close()``."""


class RmwAttachment(NamedTuple):
    """The attachment rmw_zenoh puts on every sample.

    Attributes
    ----------
    sequence_number : int
        The publisher's message count, from 1.
    source_timestamp_ns : int
        Publication time [ns] on the publisher's system clock.
    gid : bytes
        The publisher's 16-byte global id.
    """

    sequence_number: int
    source_timestamp_ns: int
    gid: bytes


class CameraStats(NamedTuple):
    """What a source received from one camera.

    Attributes
    ----------
    received : int
        Samples on the camera's topic.
    decoded : int
        Samples that were valid frames of this camera (queued for :meth:`poll`).
    rejected : int
        Samples refused: malformed payloads, another type hash, another camera id.
    dropped : int
        Decoded frames dropped unpolled because the queue was full (the oldest go first).
    last_error : str
        Why the last rejected sample was refused (``""`` when none was).
    """

    received: int
    decoded: int
    rejected: int
    dropped: int
    last_error: str


class RuntimeClock(Protocol):
    """The clock a source stamps arrivals with (the runtime's clock)."""

    def now(self) -> float:
        """The current time [s]."""
        ...


# ---- configuration ----------------------------------------------------------------------


def _check_endpoint(key: str, endpoint: object, allow_remote: bool) -> str:
    if not isinstance(endpoint, str):
        raise ConfigError(key, endpoint, "an endpoint string such as 'tcp/127.0.0.1:7450'")
    m = _ENDPOINT.match(endpoint)
    if m is None:
        raise ConfigError(
            key, endpoint, "a Zenoh locator 'tcp/<host>:<port>' or 'udp/<host>:<port>'"
        )
    port = int(m["port"])
    if not 1 <= port <= 65535:
        raise ConfigError(key, endpoint, "a port in 1..65535")
    host = m["host"]
    loopback = host == "localhost"
    if not loopback:
        try:
            ip = ipaddress.ip_address(host.strip("[]"))
        except ValueError:
            if host.startswith("["):
                raise ConfigError(key, endpoint, "a valid IPv6 address in brackets") from None
            ip = None  # a host name: not known to be loopback
        if ip is not None:
            if host.startswith("[") != (ip.version == 6):
                raise ConfigError(key, endpoint, "IPv6 addresses in brackets, IPv4 without")
            loopback = ip.is_loopback
    if not loopback and not allow_remote:
        raise ConfigError(
            key,
            endpoint,
            "a loopback endpoint (127.x.x.x, [::1], localhost); pass allow_remote=True to "
            "listen on or connect to other hosts",
        )
    return endpoint


def _check_endpoints(key: str, endpoints: object, allow_remote: bool) -> list[str]:
    if isinstance(endpoints, str) or not isinstance(endpoints, Sequence):
        raise ConfigError(key, endpoints, "a list of endpoints such as ['tcp/127.0.0.1:7450']")
    return [_check_endpoint(f"{key}[{k}]", e, allow_remote) for k, e in enumerate(endpoints)]


def zenoh_config(
    listen: Sequence[str] = (),
    connect: Sequence[str] = (),
    *,
    allow_remote: bool = False,
    connect_retry_s: float = 0.1,
) -> zenoh.Config:
    """A Zenoh peer configuration with explicit endpoints only.

    Parameters
    ----------
    listen : sequence of str
        Endpoints to listen on (``"tcp/127.0.0.1:7450"``); none: the session does not listen
        (Zenoh's default would listen on every interface).
    connect : sequence of str
        Endpoints to connect to; retried every ``connect_retry_s`` while unreachable.
    allow_remote : bool
        Accept endpoints that are not loopback addresses (other hosts, ``0.0.0.0``).
    connect_retry_s : float
        Period [s] of connection attempts, in ``[0.01, 60]``.

    Returns
    -------
    zenoh.Config
        Peer mode, multicast and gossip scouting off, the endpoints given.

    Raises
    ------
    ConfigError
        Naming the endpoint (``zenoh.listen[0]``) that is not a ``tcp/`` or ``udp/`` locator,
        not loopback while ``allow_remote`` is false, or when no endpoint is given.
    """
    if not isinstance(allow_remote, bool):
        raise ConfigError("zenoh.allow_remote", allow_remote, "true or false")
    lst = _check_endpoints("zenoh.listen", listen, allow_remote)
    con = _check_endpoints("zenoh.connect", connect, allow_remote)
    if not lst and not con:
        raise ConfigError(
            "zenoh.listen",
            list(listen),
            "at least one listen or connect endpoint (scouting is off)",
        )
    if (
        not isinstance(connect_retry_s, numbers.Real)
        or isinstance(connect_retry_s, bool)
        or not 0.01 <= connect_retry_s <= 60.0
    ):
        raise ConfigError("zenoh.connect_retry_s", connect_retry_s, "a period in [0.01, 60] s")
    retry_ms = max(10, round(float(connect_retry_s) * 1000))
    config = zenoh.Config()
    settings = {
        "mode": '"peer"',
        "scouting/multicast/enabled": "false",
        "scouting/gossip/enabled": "false",
        "listen/endpoints": json.dumps(lst),
        "connect/endpoints": json.dumps(con),
        "connect/retry": json.dumps(
            {"period_init_ms": retry_ms, "period_max_ms": retry_ms, "period_increase_factor": 1}
        ),
    }
    for k, v in settings.items():
        config.insert_json5(k, v)
    return config


def _open(config: zenoh.Config) -> zenoh.Session:
    if not isinstance(config, zenoh.Config):
        raise ConfigError("zenoh", config, "a zenoh.Config (see zenoh_config)")
    try:
        return zenoh.open(config)
    except zenoh.ZError as exc:
        raise ConfigError(
            "zenoh.listen", config.get_json("listen/endpoints"), f"endpoints Zenoh can open ({exc})"
        ) from exc


# ---- names and keys ---------------------------------------------------------------------


def check_topic(topic: object) -> str:
    """The fully qualified ROS 2 topic name (leading ``/``) of ``topic`` after checking it:
    ``/``-separated tokens of letters, digits and ``_``, none starting with a digit; else
    :class:`ConfigError` (``"topic"``)."""
    if not isinstance(topic, str):
        raise ConfigError("topic", topic, "a ROS 2 topic name such as '/hrcsafe/cam0/skeleton'")
    name = topic if topic.startswith("/") else "/" + topic
    tokens = name[1:].split("/")
    if len(name) > _MAX_TOPIC_CHARS or not all(_TOPIC_TOKEN.match(t) for t in tokens):
        raise ConfigError(
            "topic",
            topic,
            "a ROS 2 topic name: '/'-separated tokens of letters, digits and '_' that do not "
            f"start with a digit, at most {_MAX_TOPIC_CHARS} characters",
        )
    return name


def _check_domain(domain_id: object) -> int:
    if (
        not isinstance(domain_id, numbers.Integral)
        or isinstance(domain_id, bool)
        or not 0 <= int(domain_id) <= MAX_DOMAIN_ID
    ):
        raise ConfigError("zenoh.domain_id", domain_id, f"an integer in 0..{MAX_DOMAIN_ID}")
    return int(domain_id)


def _mangle(name: str) -> str:
    return name.replace("/", "%")


def _data_key(topic: str, domain_id: int, rmw_type: str, rihs01: str) -> str:
    return f"{domain_id}/{topic.strip('/')}/{rmw_type}/{rihs01}"


def topic_key(topic: str, domain_id: int = 0) -> str:
    """The Zenoh key expression rmw_zenoh uses for ``topic`` of type hrcsafe_msgs/msg/Skeleton.

    Parameters
    ----------
    topic : str
        ROS 2 topic name (``"/hrcsafe/cam0/skeleton"``; a name without leading ``/`` is taken
        as in the root namespace).
    domain_id : int
        ROS 2 domain id, ``0..232``.

    Returns
    -------
    str
        ``"<domain>/<topic without leading />/hrcsafe_msgs::msg::dds_::Skeleton_/RIHS01_..."``.
    """
    return _data_key(check_topic(topic), _check_domain(domain_id), RMW_TYPE_NAME, type_hash())


def liveliness_tokens(
    domain_id: int,
    zid: str,
    node_name: str,
    topic: str,
    *,
    rmw_type: str = RMW_TYPE_NAME,
    rihs01: str | None = None,
    node_id: int = 0,
    entity_id: int = 1,
    qos: str = RMW_QOS,
) -> tuple[str, str]:
    """The liveliness token keys of a node and its publisher, as rmw_zenoh declares them.

    Parameters
    ----------
    domain_id : int
        ROS 2 domain id.
    zid : str
        The Zenoh session id (``str(session.info.zid())``).
    node_name : str
        The node's name (root namespace, default enclave).
    topic : str
        The publisher's topic (fully qualified).
    rmw_type, rihs01 : str
        The type as rmw_zenoh names it and its RIHS01 hash (default: hrcsafe_msgs/msg/Skeleton).
    node_id, entity_id : int
        The node's and the publisher's ids within the session.
    qos : str
        The QoS in rmw_zenoh's token form.

    Returns
    -------
    tuple of str
        ``(node token, publisher token)``.
    """
    ns = enclave = _mangle("/")
    node = f"@ros2_lv/{domain_id}/{zid}/{node_id}/{node_id}/NN/{enclave}/{ns}/{node_name}"
    pub = (
        f"@ros2_lv/{domain_id}/{zid}/{node_id}/{entity_id}/MP/{enclave}/{ns}/{node_name}/"
        f"{_mangle(topic)}/{rmw_type}/{rihs01 or type_hash()}/{qos}"
    )
    return node, pub


def rmw_attachment(sequence_number: int, source_timestamp_ns: int, gid: bytes) -> bytes:
    """The 33-byte rmw_zenoh attachment (Zenoh serialization of int64, int64, 16 bytes).

    Parameters
    ----------
    sequence_number : int
        The publisher's message count.
    source_timestamp_ns : int
        Publication time [ns], system clock.
    gid : bytes
        The publisher's 16-byte global id.
    """
    if not isinstance(gid, bytes) or len(gid) != 16:
        raise ConfigError("gid", gid, "16 bytes")
    for key, v in (
        ("sequence_number", sequence_number),
        ("source_timestamp_ns", source_timestamp_ns),
    ):
        if not isinstance(v, int) or isinstance(v, bool) or not -(2**63) <= v < 2**63:
            raise ConfigError(key, v, "a 64-bit signed integer")
    payload = (zext.Int64(sequence_number), zext.Int64(source_timestamp_ns), gid)
    return zext.z_serialize(payload).to_bytes()


def parse_rmw_attachment(data: bytes) -> RmwAttachment:
    """The fields of an rmw_zenoh attachment; :class:`SensorFrameError` if ``data`` is not one."""
    try:
        seq, ts, gid = zext.z_deserialize(
            tuple[zext.Int64, zext.Int64, bytes], zenoh.ZBytes(bytes(data))
        )
    except Exception as exc:  # zenoh raises its own ZDeserializeError, or TypeError
        raise SensorFrameError(f"not an rmw_zenoh attachment: {exc}") from None
    if len(gid) != 16:
        raise SensorFrameError(f"rmw_zenoh attachment has a {len(gid)}-byte gid, expected 16")
    return RmwAttachment(int(seq), int(ts), bytes(gid))


# ---- publisher --------------------------------------------------------------------------


class SkeletonPublisher(Closing):
    """One camera's frames published on a topic, the way an rmw_zenoh node would.

    Parameters
    ----------
    topic : str
        ROS 2 topic name (``"/hrcsafe/cam0/skeleton"``).
    camera_id : str
        The camera; every published frame must be of it (it is ``header.frame_id``).
    joint_names : sequence of str
        The skeleton's joint names, in the frames' row order.
    config : zenoh.Config
        The session's configuration (:func:`zenoh_config`); the publisher opens its own session.
    domain_id : int
        ROS 2 domain id.
    node_name : str
        Name of the ROS 2 node the publisher appears as.

    Raises
    ------
    ConfigError
        For an invalid argument, or when the session cannot be opened (port in use).
    """

    def __init__(
        self,
        topic: str,
        camera_id: str,
        joint_names: Sequence[str],
        config: zenoh.Config,
        *,
        domain_id: int = 0,
        node_name: str = "hrcsafe_camera",
    ) -> None:
        self.topic = check_topic(topic)
        problem = camera_id_problem(camera_id)
        if problem is not None:
            raise ConfigError("camera_id", camera_id, f"a valid camera id: {problem}")
        self.camera_id = camera_id
        self.joint_names = check_joint_names(joint_names)
        self.domain_id = _check_domain(domain_id)
        if not isinstance(node_name, str) or not _NODE_NAME.match(node_name):
            raise ConfigError(
                "node_name", node_name, "a ROS 2 node name (letters, digits, '_'; no digit first)"
            )
        self.node_name = node_name
        self.key = topic_key(self.topic, self.domain_id)
        #: The publisher's random 16-byte global id (in every sample's attachment).
        self.gid = secrets.token_bytes(16)
        self._lock = threading.Lock()
        self._seq = 0
        self._closed = False
        self._session = _open(config)
        try:
            zid = str(self._session.info.zid())
            self.tokens = liveliness_tokens(self.domain_id, zid, node_name, self.topic)
            liveliness = self._session.liveliness()
            self._tokens = [liveliness.declare_token(t) for t in self.tokens]
            self._publisher = self._session.declare_publisher(
                self.key,
                reliability=zenoh.Reliability.RELIABLE,
                congestion_control=zenoh.CongestionControl.DROP,
                express=True,
            )
        except Exception:
            self._session.close()
            raise

    @property
    def matched(self) -> bool:
        """Whether a subscriber (a source) matches the publisher's key: frames published now
        reach it (``False`` after :meth:`close`)."""
        if self._closed:
            return False
        try:
            return bool(self._publisher.matching_status)
        except zenoh.ZError:
            return False

    @property
    def sequence_number(self) -> int:
        """Messages published so far (the last sample's sequence number)."""
        return self._seq

    def publish(self, frame: SkeletonFrame, stamp_ns: int) -> None:
        """Publish one frame of this camera.

        Parameters
        ----------
        frame : SkeletonFrame
            The frame (validated as :func:`~hrcsafe.io.skeleton_msg.encode_frame` does).
        stamp_ns : int
            Its capture time [ns] on the system clock (``time.time_ns()`` at capture).

        Raises
        ------
        SensorFrameError
            If the frame is of another camera or cannot be encoded.
        StreamError
            After :meth:`close`, or when Zenoh refuses the publication.
        """
        if frame.camera_id != self.camera_id:
            raise SensorFrameError(
                f"publisher of camera {self.camera_id!r} got a frame of camera {frame.camera_id!r}",
                str(frame.camera_id),
                float("nan"),
            )
        data = encode_frame(frame, self.joint_names, stamp_ns)
        with self._lock:
            if self._closed:
                raise StreamError(f"publisher of {self.topic} is closed")
            seq = self._seq + 1
            attachment = rmw_attachment(seq, time.time_ns(), self.gid)
            try:
                self._publisher.put(data, attachment=attachment)
            except zenoh.ZError as exc:
                raise StreamError(f"publishing on {self.topic} failed: {exc}") from exc
            self._seq = seq

    def close(self) -> None:
        """Undeclare the publisher and its liveliness tokens and close the session (again:
        nothing)."""
        with self._lock:
            if self._closed:
                return
            self._closed = True
        entities: list[zenoh.Publisher | zenoh.LivelinessToken] = [self._publisher, *self._tokens]
        for entity in entities:
            try:
                entity.undeclare()
            except zenoh.ZError:
                pass
        self._session.close()


# ---- source -----------------------------------------------------------------------------


@dataclass
class _Counts:
    """Mutable counters of one camera (behind the source's lock)."""

    received: int = 0
    decoded: int = 0
    rejected: int = 0
    dropped: int = 0
    last_error: str = ""

    def snapshot(self) -> CameraStats:
        return CameraStats(
            self.received, self.decoded, self.rejected, self.dropped, self.last_error
        )


class ZenohSkeletonSource(Closing):
    """Skeleton frames received over Zenoh, as a :class:`~hrcsafe.tracking.sources.SkeletonSource`.

    One subscriber per topic; its callback (in a Zenoh thread) decodes each sample
    (:func:`~hrcsafe.io.skeleton_msg.decode_frame`) and queues the frame with its arrival
    time ``clock.now()``; :meth:`poll` hands out the frames that arrived by then.  A malformed
    sample is counted (:attr:`stats`) and dropped; nothing raises out of the callback.

    Parameters
    ----------
    topics : mapping of str to str, or sequence of str
        Camera id -> topic name: each camera has its own topic, and a frame on it must carry
        that camera id (``header.frame_id``); or just the topic names, whose frames may be of
        any camera.
    joint_names : sequence of str
        The skeleton's joint names; frames with other names are rejected.
    config : zenoh.Config
        The session's configuration (:func:`zenoh_config`).
    clock : object with ``now() -> float``
        The runtime's clock [s]; arrivals are stamped with it (from Zenoh's threads).
    domain_id : int
        ROS 2 domain id.
    clock_offset_s : float, optional
        System time [s] at the clock's time 0 (frame stamps are header stamps minus this);
        default ``time.time() - clock.now()`` at construction.  It may be set later
        (:attr:`clock_offset_s`), before the cameras start.
    max_queue : int
        Frames kept until polled; when full, the oldest is dropped (and counted).

    Raises
    ------
    ConfigError
        For an invalid argument, or when the session cannot be opened (port in use).

    Notes
    -----
    :attr:`stats` counts per camera id: the camera of the topic (``topics`` a mapping), else the
    camera id the sample carries, else (a sample too broken to tell) the topic name.
    """

    joint_names: tuple[str, ...]
    domain_id: int
    topics: dict[str, str | None]
    keys: dict[str, str]
    _clock: RuntimeClock
    _offset: float
    _queue: deque[SkeletonFrame]
    _lock: threading.Lock
    _counts: dict[str, _Counts]
    _closed: bool
    _session: zenoh.Session
    _subscribers: list[zenoh.Subscriber[None]]

    def __init__(
        self,
        topics: Mapping[str, str] | Sequence[str],
        joint_names: Sequence[str],
        config: zenoh.Config,
        clock: RuntimeClock,
        *,
        domain_id: int = 0,
        clock_offset_s: float | None = None,
        max_queue: int = DEFAULT_QUEUE_FRAMES,
    ) -> None:
        self.joint_names = check_joint_names(joint_names)
        self.domain_id = _check_domain(domain_id)
        #: Topic name -> its camera id (``None``: any camera).
        self.topics = self._check_topics(topics)
        if not callable(getattr(clock, "now", None)):
            raise ConfigError("clock", clock, "a clock with now() -> time [s]")
        self._clock = clock
        self.clock_offset_s = (
            time.time() - float(clock.now()) if clock_offset_s is None else clock_offset_s
        )
        if (
            not isinstance(max_queue, numbers.Integral)
            or isinstance(max_queue, bool)
            or not 1 <= max_queue <= 1_000_000
        ):
            raise ConfigError("max_queue", max_queue, "an integer in 1..1000000")
        self._queue = deque(maxlen=int(max_queue))
        self._lock = threading.Lock()
        self._counts = {cid: _Counts() for cid in self.topics.values() if cid is not None}
        self._closed = False
        #: Topic name -> its rmw_zenoh data key.
        self.keys = {t: topic_key(t, self.domain_id) for t in self.topics}
        self._session = _open(config)
        try:
            self._subscribers = [
                self._session.declare_subscriber(
                    # any type hash, so that a publisher of another message version is counted
                    key.rpartition("/")[0] + "/*",
                    _direct(_SampleHandler(self, topic)),
                )
                for topic, key in self.keys.items()
            ]
        except Exception:
            self._session.close()
            raise

    @staticmethod
    def _check_topics(topics: object) -> dict[str, str | None]:
        out: dict[str, str | None] = {}
        if isinstance(topics, Mapping):
            pairs = [(f"topics[{c!r}]", c, t) for c, t in topics.items()]
        elif isinstance(topics, Sequence) and not isinstance(topics, str):
            pairs = [(f"topics[{k}]", None, t) for k, t in enumerate(topics)]
        else:
            pairs = []
        if not pairs:
            raise ConfigError(
                "topics", topics, "a non-empty mapping camera id -> topic, or a list of topics"
            )
        for key, cid, topic in pairs:
            if cid is not None:
                problem = camera_id_problem(cid)
                if problem is not None:
                    raise ConfigError(key, cid, f"a valid camera id: {problem}")
                if cid in out.values():
                    raise ConfigError(key, cid, "a camera listed once")
            try:
                name = check_topic(topic)
            except ConfigError as exc:
                raise exc.rekeyed("topic", key) from None
            if name in out:
                raise ConfigError(key, topic, "a topic listed once")
            out[name] = cid
        return out

    @property
    def clock_offset_s(self) -> float:
        """System time [s] at the runtime clock's time 0 (header stamp - this = frame stamp)."""
        return self._offset

    @clock_offset_s.setter
    def clock_offset_s(self, value: float) -> None:
        if (
            not isinstance(value, numbers.Real)
            or isinstance(value, bool)
            or not math.isfinite(value)
        ):
            raise ConfigError("clock_offset_s", value, "a finite time [s]")
        self._offset = float(value)

    def _count(self, key: str) -> _Counts:
        c = self._counts.get(key)
        if c is None:
            c = self._counts[key] = _Counts()
        return c

    def _reject(self, key: str, message: str) -> None:
        with self._lock:
            c = self._count(key)
            c.received += 1
            c.rejected += 1
            c.last_error = message

    def _on_sample(self, topic: str, sample: zenoh.Sample) -> None:
        arrival = float(self._clock.now())
        if self._closed:
            return
        camera = self.topics[topic]
        key = self.keys[topic]
        got_key = str(sample.key_expr)
        if got_key != key:
            self._reject(
                camera or topic,
                f"sample on {got_key!r}: another type or type hash than {key.rpartition('/')[2]}",
            )
            return
        try:
            frame = decode_frame(sample.payload.to_bytes(), self.joint_names, arrival, self._offset)
        except SensorFrameError as exc:
            self._reject(camera or exc.camera_id or topic, str(exc))
            return
        if camera is not None and frame.camera_id != camera:
            self._reject(
                camera, f"frame of camera {frame.camera_id!r} on {topic}, camera {camera!r}'s topic"
            )
            return
        with self._lock:
            q = self._queue
            if q.maxlen is not None and len(q) == q.maxlen:
                self._count(q[0].camera_id).dropped += 1
            q.append(frame)
            c = self._count(frame.camera_id)
            c.received += 1
            c.decoded += 1

    def poll(self, t: float) -> list[SkeletonFrame]:
        """The frames that arrived up to time ``t`` [s] (runtime clock) and were not returned
        before, by arrival."""
        with self._lock:
            q = self._queue
            if not q:
                return []
            out = [f for f in q if f.arrival <= t]
            if len(out) == len(q):
                q.clear()
            elif out:
                rest = [f for f in q if not f.arrival <= t]
                q.clear()
                q.extend(rest)
        out.sort(key=lambda f: f.arrival)
        return out

    @property
    def stats(self) -> dict[str, CameraStats]:
        """Counters per camera id (a snapshot; see the class notes for the keys)."""
        with self._lock:
            return {cid: c.snapshot() for cid, c in self._counts.items()}

    @property
    def pending(self) -> int:
        """Frames queued and not polled yet."""
        with self._lock:
            return len(self._queue)

    def close(self) -> None:
        """Undeclare the subscribers and close the session (again: nothing); frames already
        queued can still be polled."""
        with self._lock:
            if self._closed:
                return
            self._closed = True
        for sub in self._subscribers:
            try:
                sub.undeclare()
            except zenoh.ZError:
                pass
        self._session.close()


def _direct(callback: _SampleHandler) -> zenoh.handlers.Callback[zenoh.Sample] | _SampleHandler:
    """``callback`` run in Zenoh's own receiving thread.  (By default zenoh-python runs a
    Python callback in a Python thread of its own, which keeps an interpreter that exits
    without :meth:`ZenohSkeletonSource.close` from ever finishing.)"""
    try:
        return zenoh.handlers.Callback(callback, indirect=False)
    except TypeError:  # ``indirect`` is unstable in zenoh-python 1.x: the default then
        return callback


class _SampleHandler:
    """The subscriber callback of one topic: never lets an exception reach Zenoh."""

    def __init__(self, source: ZenohSkeletonSource, topic: str) -> None:
        self.source = source
        self.topic = topic

    def __call__(self, sample: zenoh.Sample) -> None:
        try:
            self.source._on_sample(self.topic, sample)
        except Exception as exc:  # a bug or a clock failure must not kill Zenoh's thread
            try:
                self.source._reject(
                    self.source.topics.get(self.topic) or self.topic,
                    f"{type(exc).__name__}: {exc}",
                )
            except Exception:
                pass
