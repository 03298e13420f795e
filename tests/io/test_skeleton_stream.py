"""The live skeleton stream: the hrcsafe_msgs/msg/Skeleton codec and its Zenoh transport.

Codec: encode/decode round trips (property test), and every kind of malformed payload (cut,
other joints, non-finite or out-of-range values, wrong sizes, random bytes) is refused with
SensorFrameError and nothing else.  Wire format: the rmw_zenoh key, liveliness tokens and
attachment against the example recorded with rmw_zenoh's format (the transport study).
Transport: publisher -> source across two sessions on 127.0.0.1 (a free port per test,
scouting off), counters, a bounded queue, and a publisher process killed with SIGKILL.
"""

from __future__ import annotations

import math
import os
import signal
import socket
import struct
import subprocess
import sys
import textwrap
import time
from collections.abc import Callable, Iterator
from importlib import resources
from typing import Any

import numpy as np
import pytest
import zenoh  # the live stream's dependencies: in the test extras, never skipped
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from rosbags.typesys import Stores, get_types_from_msg, get_typestore

from hrcsafe.errors import ConfigError, HrcsafeError, SensorFrameError
from hrcsafe.human.skeleton import default_skeleton
from hrcsafe.io.skeleton_msg import (
    CDR_LE_HEADER,
    MAX_MESSAGE_BYTES,
    MSG_DEFINITION,
    MSG_TEXT,
    TYPE_NAME,
    decode_frame,
    encode_frame,
    size_window,
    type_hash,
)
from hrcsafe.io.zenoh_stream import (
    RMW_QOS,
    RMW_TYPE_NAME,
    SkeletonPublisher,
    StreamError,
    ZenohSkeletonSource,
    liveliness_tokens,
    parse_rmw_attachment,
    rmw_attachment,
    topic_key,
    zenoh_config,
)
from hrcsafe.runtime.clock import WallClock
from hrcsafe.tracking.frames import SkeletonFrame

NAMES = default_skeleton().joint_names
J = len(NAMES)
#: RIHS01 hash of hrcsafe_msgs/msg/Skeleton (rosbags' Jazzy algorithm; it changes only when a
#: field's name or type does).
SKELETON_HASH = "RIHS01_345e74ba56a74bf7d68341b6b17717ea70e62d4a3f07f7b146015cf57754ab3e"
T0_NS = 1_700_000_000_123_456_789
SETTINGS = settings(
    max_examples=150, deadline=None, suppress_health_check=[HealthCheck.too_slow], derandomize=True
)

# ---- the example recorded in the transport study (rmw_compat.py selftest, PoseArray) -------
EXAMPLE_ZID = "8f3490ac5b2e7a04337627994ea56a13"
EXAMPLE_POSEARRAY = "geometry_msgs::msg::dds_::PoseArray_"
EXAMPLE_POSEARRAY_HASH = "RIHS01_af0cc36d190e104d546d168d6b39df04fa4b4ccecf59cb4c9ed328d3d5004aa0"
EXAMPLE_DATA_KEY = (
    "0/hrcsafe/skeleton/geometry_msgs::msg::dds_::PoseArray_/"
    "RIHS01_af0cc36d190e104d546d168d6b39df04fa4b4ccecf59cb4c9ed328d3d5004aa0"
)
EXAMPLE_TOKENS = (
    "@ros2_lv/0/8f3490ac5b2e7a04337627994ea56a13/0/0/NN/%/%/hrcsafe_camera",
    "@ros2_lv/0/8f3490ac5b2e7a04337627994ea56a13/0/1/MP/%/%/hrcsafe_camera/%hrcsafe%skeleton/"
    "geometry_msgs::msg::dds_::PoseArray_/"
    "RIHS01_af0cc36d190e104d546d168d6b39df04fa4b4ccecf59cb4c9ed328d3d5004aa0/::,10:,:,:,,",
)
EXAMPLE_GID = "cfbfa12da767fcebeb8383b88768065f"
#: int64 LE 31 | int64 LE 1_700_000_000_123_456_789 | length 16 | the gid: 33 bytes.
EXAMPLE_ATTACHMENT_HEX = "1f0000000000000015cd853dfe9c971710cfbfa12da767fcebeb8383b88768065f"


# ---- helpers ------------------------------------------------------------------------------


def unit_quaternions(rng: np.random.Generator, n: int) -> np.ndarray:
    q = rng.normal(size=(n, 4))
    return q / np.linalg.norm(q, axis=1, keepdims=True)


def make_frame(
    rng: np.random.Generator | None = None,
    camera: str = "cam0",
    valid: np.ndarray | None = None,
    body: int = 0,
    stamp: float = 0.0,
) -> SkeletonFrame:
    rng = rng or np.random.default_rng(0)
    v = np.ones(J, dtype=bool) if valid is None else valid
    return SkeletonFrame(
        camera, stamp, rng.uniform(-3.0, 3.0, (J, 3)), unit_quaternions(rng, J), v, body=body
    )


def raw_store() -> Any:
    """A typestore of the test's own, to write any message (also ones the encoder refuses)."""
    store = get_typestore(Stores.ROS2_JAZZY)
    store.register(get_types_from_msg(MSG_TEXT, TYPE_NAME))
    return store


STORE = raw_store()
T = STORE.types


def raw_message(
    names: list[str] | None = None,
    poses: np.ndarray | None = None,
    confidence: np.ndarray | None = None,
    frame_id: str = "cam0",
    sec: int = 1_700_000_000,
    nanosec: int = 5,
) -> bytes:
    """A payload with the given fields; ``poses`` rows ``(x, y, z, qx, qy, qz, qw)`` (ROS order)."""
    names = list(NAMES) if names is None else names
    if poses is None:
        poses = np.zeros((len(names), 7))
        poses[:, 6] = 1.0
    conf = np.ones(len(names), np.float32) if confidence is None else confidence
    msg = T[TYPE_NAME](
        header=T["std_msgs/msg/Header"](
            stamp=T["builtin_interfaces/msg/Time"](sec=sec, nanosec=nanosec), frame_id=frame_id
        ),
        body=0,
        joint_names=names,
        poses=[
            T["geometry_msgs/msg/Pose"](
                position=T["geometry_msgs/msg/Point"](x=p[0], y=p[1], z=p[2]),
                orientation=T["geometry_msgs/msg/Quaternion"](x=p[3], y=p[4], z=p[5], w=p[6]),
            )
            for p in poses.tolist()
        ],
        confidence=np.asarray(conf, np.float32),
    )
    return bytes(STORE.serialize_cdr(msg, TYPE_NAME, little_endian=True))


def decode(data: Any) -> SkeletonFrame:
    return decode_frame(data, NAMES, 1.0, 0.0)


def free_endpoint() -> str:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return f"tcp/127.0.0.1:{s.getsockname()[1]}"


def wait_for(cond: Callable[[], bool], timeout: float = 3.0) -> bool:
    end = time.monotonic() + timeout
    while time.monotonic() < end:
        if cond():
            return True
        time.sleep(0.002)
    return cond()


class ManualClock:
    def __init__(self, t: float = 0.0) -> None:
        self.t = t

    def now(self) -> float:
        return self.t


@pytest.fixture
def endpoint() -> str:
    return free_endpoint()


@pytest.fixture
def stream(endpoint: str) -> Iterator[tuple[ZenohSkeletonSource, SkeletonPublisher, WallClock]]:
    """A source listening on a free loopback port, a publisher of cam0 connected to it."""
    clock = WallClock()
    source = ZenohSkeletonSource(
        {"cam0": "/hrcsafe/cam0/skeleton"}, NAMES, zenoh_config(listen=[endpoint]), clock
    )
    pub = SkeletonPublisher(
        "/hrcsafe/cam0/skeleton", "cam0", NAMES, zenoh_config(connect=[endpoint])
    )
    try:
        assert wait_for(lambda: pub.matched), "publisher never matched the source"
        yield source, pub, clock
    finally:
        pub.close()
        source.close()


# ---- the codec --------------------------------------------------------------------------


@st.composite
def frames(draw: st.DrawFn) -> tuple[SkeletonFrame, int]:
    seed = draw(st.integers(0, 2**32 - 1))
    rng = np.random.default_rng(seed)
    valid = np.array(draw(st.lists(st.booleans(), min_size=J, max_size=J)), dtype=bool)
    p = rng.uniform(-20.0, 20.0, (J, 3))
    q = unit_quaternions(rng, J)
    if draw(st.booleans()):  # hidden joints may hold anything
        p[~valid] = np.nan
        q[~valid] = np.inf
    cam = draw(
        st.text(st.characters(codec="ascii", categories=["L", "N"]), min_size=1, max_size=20)
    )
    body = draw(st.integers(0, 2**32 - 1))
    stamp_ns = draw(st.integers(0, 2**31 * 10**9 - 1))
    return SkeletonFrame(cam, 0.0, p, q, valid, body=body), stamp_ns


@SETTINGS
@given(frames(), st.floats(-1e9, 1e9, allow_nan=False), st.floats(0.0, 1e6))
def test_encode_decode_round_trip(
    case: tuple[SkeletonFrame, int], offset: float, arrival: float
) -> None:
    frame, stamp_ns = case
    data = encode_frame(frame, NAMES, stamp_ns)
    assert data[:4] == CDR_LE_HEADER
    lo, hi = size_window(NAMES)
    assert lo <= len(data) <= hi
    got = decode_frame(data, NAMES, arrival, offset)
    assert got.camera_id == frame.camera_id and got.body == frame.body
    assert got.arrival == arrival
    assert got.stamp == pytest.approx(stamp_ns / 1e9 - offset, abs=1e-6)
    np.testing.assert_array_equal(got.valid, frame.valid)
    v = frame.valid
    np.testing.assert_array_equal(got.positions[v], frame.positions[v])
    np.testing.assert_array_equal(got.quaternions[v], frame.quaternions[v])
    assert np.isfinite(got.positions).all() and np.isfinite(got.quaternions).all()


def test_hidden_non_finite_joints_are_sent_as_origin_and_identity() -> None:
    frame = make_frame(valid=np.arange(J) % 2 == 0)
    frame.positions[1] = np.nan
    frame.quaternions[1] = np.nan
    got = decode(encode_frame(frame, NAMES, T0_NS))
    np.testing.assert_array_equal(got.positions[1], [0.0, 0.0, 0.0])
    np.testing.assert_array_equal(got.quaternions[1], [1.0, 0.0, 0.0, 0.0])
    np.testing.assert_array_equal(got.positions[3], frame.positions[3])  # finite: kept


def test_stamp_is_the_header_stamp_on_the_runtime_clock() -> None:
    data = encode_frame(make_frame(), NAMES, T0_NS)
    sec, nsec = struct.unpack_from("<iI", data, 4)
    assert (sec, nsec) == (1_700_000_000, 123_456_789)
    got = decode_frame(data, NAMES, 7.5, 1_700_000_000.0 - 2.0)
    assert got.stamp == pytest.approx(2.123456789, abs=1e-9) and got.arrival == 7.5


def test_message_schema_and_shipped_interface_package() -> None:
    assert TYPE_NAME == "hrcsafe_msgs/msg/Skeleton"
    assert type_hash() == SKELETON_HASH
    pkg = resources.files("hrcsafe.io").joinpath("msg").joinpath("hrcsafe_msgs")
    msg = pkg.joinpath("msg").joinpath("Skeleton.msg").read_text(encoding="utf-8")
    assert msg == MSG_TEXT
    fields = [ln.split("#")[0].split() for ln in msg.splitlines()]
    assert [f for f in fields if f] == [
        ["std_msgs/Header", "header"],
        ["uint32", "body"],
        ["string[]", "joint_names"],
        ["geometry_msgs/Pose[]", "poses"],
        ["float32[]", "confidence"],
    ]
    xml = pkg.joinpath("package.xml").read_text(encoding="utf-8")
    assert "<name>hrcsafe_msgs</name>" in xml and "rosidl_interface_packages" in xml
    cmake = pkg.joinpath("CMakeLists.txt").read_text(encoding="utf-8")
    assert "rosidl_generate_interfaces" in cmake and '"msg/Skeleton.msg"' in cmake
    # the MCAP ros2msg schema: the message, then each dependency after a separator line
    assert MSG_DEFINITION.startswith(msg.rstrip("\n") + "\n" + "=" * 80 + "\nMSG: ")
    for dep in ("std_msgs/Header", "builtin_interfaces/Time", "geometry_msgs/Pose"):
        assert f"\nMSG: {dep}\n" in MSG_DEFINITION
    assert "\nMSG: geometry_msgs/Quaternion\nfloat64 x\nfloat64 y\nfloat64 z\nfloat64 w\n" in (
        MSG_DEFINITION
    )


def test_default_skeleton_message_size() -> None:
    data = encode_frame(make_frame(), NAMES, T0_NS)
    assert len(data) == 1276  # 17 joints, camera "cam0"
    assert size_window(NAMES)[1] < MAX_MESSAGE_BYTES


# ---- malformed payloads -------------------------------------------------------------------


GOOD = encode_frame(make_frame(), NAMES, T0_NS)


def assert_refused(data: Any, match: str | None = None) -> SensorFrameError:
    with pytest.raises(SensorFrameError, match=match) as info:
        decode(data)
    return info.value


@SETTINGS
@given(st.integers(0, len(GOOD) - 1))
def test_truncated_payloads_are_refused(n: int) -> None:
    assert_refused(GOOD[:n])


def test_trailing_bytes_are_refused() -> None:
    assert_refused(GOOD + b"\0" * 8)
    assert_refused(GOOD + b"\0" * 400, match="bytes")
    assert_refused(b"\0" * (MAX_MESSAGE_BYTES + 1), match=f"larger than {MAX_MESSAGE_BYTES}")
    assert_refused(b"")


@pytest.mark.parametrize(
    ("names", "match"),
    [
        (["pelvis_x", *NAMES[1:]], r"joint 0 is 'pelvis_x', expected 'pelvis'"),
        ([NAMES[1], NAMES[0], *NAMES[2:]], "another order"),
        (list(NAMES[:-1]), r"16 joint names, expected 17; missing \['r_ankle'\]"),
        ([*NAMES, "tail"], r"unexpected \['tail'\]"),
        ([n.upper() for n in NAMES], "joint 0 is 'PELVIS'"),
    ],
)
def test_other_joint_names_are_refused_naming_the_difference(names: list[str], match: str) -> None:
    data = raw_message(names=names)
    err = assert_refused(data, match=match)
    assert err.camera_id == "cam0"


def test_non_finite_and_out_of_range_values_are_refused() -> None:
    def poses(**rows: Any) -> np.ndarray:
        p = np.zeros((J, 7))
        p[:, 2] = 1.0
        p[:, 6] = 1.0
        for k, row in rows.items():
            p[int(k[1:])] = row
        return p

    assert_refused(raw_message(poses=poses(j3=[np.nan, 0, 1, 0, 0, 0, 1])), "non-finite positions")
    assert_refused(raw_message(poses=poses(j3=[np.inf, 0, 1, 0, 0, 0, 1])), "non-finite positions")
    assert_refused(raw_message(poses=poses(j5=[0, 0, 21.0, 0, 0, 0, 1])), "beyond 20.0 m")
    assert_refused(raw_message(poses=poses(j2=[0, 0, 1, 0, 0, 0, 2.0])), "non-unit quaternions")
    assert_refused(raw_message(poses=poses(j2=[0, 0, 1, np.nan, 0, 0, 1])), "non-unit quaternions")
    # a hidden joint (confidence 0) may hold anything
    conf = np.ones(J, np.float32)
    conf[3] = 0.0
    got = decode(raw_message(poses=poses(j3=[np.nan, 0, 1, 0, 0, 0, 7.0]), confidence=conf))
    assert not got.valid[3] and got.valid.sum() == J - 1
    for bad in (np.nan, np.inf, -0.5, 1.5):
        conf = np.ones(J, np.float32)
        conf[4] = bad
        assert_refused(raw_message(confidence=conf), "confidences outside")


def test_wrong_sizes_and_fields_are_refused() -> None:
    assert_refused(raw_message(confidence=np.ones(J - 1, np.float32)), "16 confidences")
    p = np.zeros((J + 1, 7))
    p[:, 6] = 1.0
    assert_refused(raw_message(poses=p), "18 poses")
    assert_refused(raw_message(frame_id=""), "camera id")
    assert_refused(raw_message(frame_id="cam\n0"), "not printable")
    assert_refused(raw_message(nanosec=10**9), "nanosec")
    assert_refused(raw_message(sec=-1), "sec >= 0")
    assert_refused(b"\x02\x00\x00\x00" + GOOD[4:], "encapsulation")
    assert_refused(GOOD.decode("latin-1"), "must be bytes")
    assert_refused(None, "must be bytes")


@SETTINGS
@given(st.binary(max_size=2000))
def test_random_bytes_are_refused(data: bytes) -> None:
    assert_refused(data)


@SETTINGS
@given(st.binary(min_size=len(GOOD) - 64, max_size=len(GOOD) + 64))
def test_random_bytes_with_a_plausible_size_and_header_are_refused(data: bytes) -> None:
    assert_refused(CDR_LE_HEADER + data[4:])


@SETTINGS
@given(st.lists(st.tuples(st.integers(0, len(GOOD) - 1), st.integers(0, 255)), max_size=8))
def test_mutated_payloads_decode_or_raise_sensor_frame_error(flips: list[tuple[int, int]]) -> None:
    data = bytearray(GOOD)
    for at, value in flips:
        data[at] = value
    try:
        frame = decode(bytes(data))
    except SensorFrameError:
        return
    assert frame.positions.shape == (J, 3) and math.isfinite(frame.stamp)


def test_encode_refuses_what_cannot_be_sent() -> None:
    frame = make_frame()
    bad = make_frame()
    bad.positions[2] = np.nan
    with pytest.raises(SensorFrameError, match="non-finite positions"):
        encode_frame(bad, NAMES, T0_NS)
    for stamp in (-1, 2**31 * 10**9, 1.5, True, "1"):
        with pytest.raises(SensorFrameError, match="stamp_ns"):
            encode_frame(frame, NAMES, stamp)  # type: ignore[arg-type]
    for cam in ("", "a" * 129, "cam\t0"):
        with pytest.raises(SensorFrameError, match="camera id"):
            encode_frame(make_frame(camera=cam), NAMES, T0_NS)
    with pytest.raises(SensorFrameError, match="body id"):
        encode_frame(make_frame(body=-1), NAMES, T0_NS)
    with pytest.raises(SensorFrameError, match="shapes"):
        encode_frame(frame, NAMES[:-1], T0_NS)
    with pytest.raises(SensorFrameError, match="SkeletonFrame"):
        encode_frame(None, NAMES, T0_NS)  # type: ignore[arg-type]
    for v in (np.ones(J, dtype=int), [True] * J):
        odd = SkeletonFrame("c", 0.0, frame.positions, frame.quaternions, v)  # type: ignore[arg-type]
        with pytest.raises(SensorFrameError, match="boolean array"):
            encode_frame(odd, NAMES, 0)
    for names in ("pelvis", [], ["a", "a"], ["a", ""], [1, 2], [["a"]], ["x" * 65]):
        with pytest.raises(ConfigError, match="joint_names"):
            encode_frame(frame, names, T0_NS)  # type: ignore[arg-type]
    with pytest.raises(ConfigError, match="clock_offset_s"):
        decode_frame(GOOD, NAMES, 0.0, math.nan)


# ---- wire format: keys, tokens, attachment -------------------------------------------------


def test_topic_key_is_the_rmw_zenoh_key_of_the_recorded_example() -> None:
    ours = EXAMPLE_DATA_KEY.replace(
        f"{EXAMPLE_POSEARRAY}/{EXAMPLE_POSEARRAY_HASH}", f"{RMW_TYPE_NAME}/{SKELETON_HASH}"
    )
    assert topic_key("/hrcsafe/skeleton") == ours
    assert topic_key("hrcsafe/skeleton") == ours
    assert topic_key("/hrcsafe/skeleton", domain_id=42).startswith("42/hrcsafe/skeleton/")
    assert RMW_TYPE_NAME == "hrcsafe_msgs::msg::dds_::Skeleton_"
    for topic in ("", "/", "/a//b", "/a/", "/1cam", "/a b", "/a/**", "/a/$*", 7):
        with pytest.raises(ConfigError, match="topic"):
            topic_key(topic)  # type: ignore[arg-type]
    for domain in (-1, 233, True, 1.0):
        with pytest.raises(ConfigError, match=r"zenoh\.domain_id"):
            topic_key("/a", domain)  # type: ignore[arg-type]


def test_liveliness_tokens_match_the_recorded_example() -> None:
    tokens = liveliness_tokens(
        0,
        EXAMPLE_ZID,
        "hrcsafe_camera",
        "/hrcsafe/skeleton",
        rmw_type=EXAMPLE_POSEARRAY,
        rihs01=EXAMPLE_POSEARRAY_HASH,
    )
    assert tokens == EXAMPLE_TOKENS
    node, pub = liveliness_tokens(3, EXAMPLE_ZID, "cam_node", "/hrcsafe/cam0/skeleton")
    assert node == f"@ros2_lv/3/{EXAMPLE_ZID}/0/0/NN/%/%/cam_node"
    assert pub.endswith(f"/%hrcsafe%cam0%skeleton/{RMW_TYPE_NAME}/{SKELETON_HASH}/{RMW_QOS}")


def test_attachment_bytes_match_the_recorded_example() -> None:
    data = rmw_attachment(31, T0_NS, bytes.fromhex(EXAMPLE_GID))
    assert len(data) == 33
    assert data.hex() == EXAMPLE_ATTACHMENT_HEX
    att = parse_rmw_attachment(bytes.fromhex(EXAMPLE_ATTACHMENT_HEX))
    assert att == (31, T0_NS, bytes.fromhex(EXAMPLE_GID))
    for bad in (b"", b"\x01\x02", data[:-1], data[:16] + b"\x0f" + data[17:32]):
        with pytest.raises(SensorFrameError):
            parse_rmw_attachment(bad)
    with pytest.raises(ConfigError, match="gid"):
        rmw_attachment(1, 0, b"short")


# ---- zenoh configuration ------------------------------------------------------------------


def test_zenoh_config_is_a_loopback_peer_without_scouting() -> None:
    cfg = zenoh_config(listen=["tcp/127.0.0.1:7450"], connect=["udp/[::1]:7451"])
    assert cfg.get_json("mode") == '"peer"'
    assert cfg.get_json("scouting/multicast/enabled") == "false"
    assert cfg.get_json("scouting/gossip/enabled") == "false"
    assert cfg.get_json("listen/endpoints") == '["tcp/127.0.0.1:7450"]'
    assert cfg.get_json("connect/endpoints") == '["udp/[::1]:7451"]'
    assert zenoh_config(connect=["tcp/localhost:7450"]).get_json("listen/endpoints") == "[]"
    remote = zenoh_config(listen=["tcp/0.0.0.0:7450"], allow_remote=True)
    assert remote.get_json("listen/endpoints") == '["tcp/0.0.0.0:7450"]'


@pytest.mark.parametrize(
    ("kwargs", "key"),
    [
        ({"listen": ["tcp/192.168.1.5:7450"]}, "zenoh.listen[0]"),
        ({"listen": ["tcp/0.0.0.0:7450"]}, "zenoh.listen[0]"),
        ({"connect": ["tcp/127.0.0.1:1", "tcp/camera-host:7450"]}, "zenoh.connect[1]"),
        ({"connect": ["quic/127.0.0.1:7450"]}, "zenoh.connect[0]"),
        ({"connect": ["tcp/127.0.0.1"]}, "zenoh.connect[0]"),
        ({"connect": ["tcp/127.0.0.1:0"]}, "zenoh.connect[0]"),
        ({"connect": ["tcp/127.0.0.1:70000"]}, "zenoh.connect[0]"),
        ({"connect": ["tcp/[127.0.0.1]:7450"]}, "zenoh.connect[0]"),
        ({"connect": ["tcp/127.0.0.1:7450?x=1"]}, "zenoh.connect[0]"),
        ({"connect": "tcp/127.0.0.1:7450"}, "zenoh.connect"),
        ({"connect": [7450]}, "zenoh.connect[0]"),
        ({}, "zenoh.listen"),
        ({"connect": ["tcp/127.0.0.1:7450"], "connect_retry_s": 0.0}, "zenoh.connect_retry_s"),
    ],
)
def test_zenoh_config_refuses_bad_endpoints_naming_the_key(kwargs: Any, key: str) -> None:
    with pytest.raises(ConfigError) as info:
        zenoh_config(**kwargs)
    assert info.value.key == key


def test_an_endpoint_in_use_is_a_config_error(endpoint: str) -> None:
    with ZenohSkeletonSource(["/a"], NAMES, zenoh_config(listen=[endpoint]), WallClock()):
        with pytest.raises(ConfigError, match=r"zenoh\.listen"):
            ZenohSkeletonSource(["/a"], NAMES, zenoh_config(listen=[endpoint]), WallClock())


# ---- transport ----------------------------------------------------------------------------


def test_publisher_to_source_across_two_sessions(
    stream: tuple[ZenohSkeletonSource, SkeletonPublisher, WallClock],
) -> None:
    source, pub, clock = stream
    rng = np.random.default_rng(1)
    sent: list[tuple[SkeletonFrame, int]] = []
    for k in range(20):
        f = make_frame(rng, body=k)
        stamp_ns = time.time_ns()
        pub.publish(f, stamp_ns)
        sent.append((f, stamp_ns))
        time.sleep(0.002)
    assert wait_for(lambda: source.pending == 20)
    assert source.poll(-1.0) == []  # nothing arrived before time -1 s
    got = source.poll(clock.now())
    assert source.poll(clock.now()) == []
    assert [g.body for g in got] == list(range(20))  # in publication (= arrival) order
    arrivals = [g.arrival for g in got]
    assert arrivals == sorted(arrivals)
    latencies = []
    for (f, stamp_ns), g in zip(sent, got, strict=True):
        assert g.camera_id == "cam0"
        assert g.stamp == pytest.approx(stamp_ns / 1e9 - source.clock_offset_s, abs=1e-6)
        np.testing.assert_array_equal(g.positions, f.positions)
        np.testing.assert_array_equal(g.quaternions, f.quaternions)
        latencies.append(g.arrival - g.stamp)
    # same host, same clocks: arrival after capture, within a generous bound on a busy machine
    assert min(latencies) > -1e-3 and float(np.median(latencies)) < 0.1
    print(f"loopback latency (capture -> arrival): median {np.median(latencies) * 1e3:.3f} ms")
    assert pub.sequence_number == 20
    assert source.stats["cam0"] == (20, 20, 0, 0, "")


def test_samples_carry_the_rmw_attachment_and_tokens_are_visible(endpoint: str) -> None:
    """What an rmw_zenoh node would see: a subscriber on the data key and the graph tokens."""
    with zenoh.open(zenoh_config(listen=[endpoint])) as session:
        samples: list[zenoh.Sample] = []
        key = topic_key("/hrcsafe/cam0/skeleton")
        sub = session.declare_subscriber(key, samples.append)
        with SkeletonPublisher(
            "/hrcsafe/cam0/skeleton", "cam0", NAMES, zenoh_config(connect=[endpoint])
        ) as pub:
            assert wait_for(lambda: pub.matched)
            before = time.time_ns()
            for _ in range(3):
                pub.publish(make_frame(), T0_NS)
            assert wait_for(lambda: len(samples) == 3)
            tokens = {str(r.ok.key_expr) for r in session.liveliness().get("@ros2_lv/0/**") if r.ok}
            assert set(pub.tokens) <= tokens
            zid = pub.tokens[0].split("/")[2]
            assert pub.tokens == liveliness_tokens(0, zid, "hrcsafe_camera", pub.topic)
        sub.undeclare()
    atts = [parse_rmw_attachment(s.attachment.to_bytes()) for s in samples if s.attachment]
    assert [a.sequence_number for a in atts] == [1, 2, 3]
    assert all(a.gid == pub.gid for a in atts) and len(pub.gid) == 16
    assert all(before <= a.source_timestamp_ns <= time.time_ns() for a in atts)
    assert [str(s.key_expr) for s in samples] == [key] * 3
    assert decode(samples[0].payload.to_bytes()).camera_id == "cam0"


def test_source_counters_and_rejections(endpoint: str) -> None:
    clock = ManualClock(5.0)
    topics = {"cam0": "/hrcsafe/cam0/skeleton", "cam1": "/hrcsafe/cam1/skeleton"}
    with ZenohSkeletonSource(topics, NAMES, zenoh_config(listen=[endpoint]), clock) as source:
        assert source.stats == {c: (0, 0, 0, 0, "") for c in topics}
        with zenoh.open(zenoh_config(connect=[endpoint])) as raw:
            key0 = topic_key(topics["cam0"])
            p0 = raw.declare_publisher(key0)
            other_hash = raw.declare_publisher(key0.rpartition("/")[0] + "/RIHS01_" + "0" * 64)
            assert wait_for(lambda: p0.matching_status and other_hash.matching_status)
            p0.put(GOOD)  # a valid cam0 frame
            p0.put(GOOD[:100])  # cut
            p0.put(raw_message(names=list(NAMES[:-1])))  # another skeleton
            p0.put(encode_frame(make_frame(camera="cam1"), NAMES, T0_NS))  # cam1 on cam0's topic
            other_hash.put(GOOD)  # another version of the message
            assert wait_for(lambda: source.stats["cam0"].received == 5)
        stats = source.stats
        assert stats["cam0"][:4] == (5, 1, 4, 0)
        assert "another type or type hash" in stats["cam0"].last_error
        assert stats["cam1"] == (0, 0, 0, 0, "")
        (frame,) = source.poll(5.0)
        assert frame.arrival == 5.0 and frame.camera_id == "cam0"


def test_rejections_name_the_problem(endpoint: str) -> None:
    with ZenohSkeletonSource(
        ["/hrcsafe/any"], NAMES, zenoh_config(listen=[endpoint]), ManualClock()
    ) as source:
        with zenoh.open(zenoh_config(connect=[endpoint])) as raw:
            p = raw.declare_publisher(topic_key("/hrcsafe/any"))
            assert wait_for(lambda: p.matching_status)
            p.put(b"garbage")
            assert wait_for(lambda: "/hrcsafe/any" in source.stats)
            assert "skeleton message of 7 bytes" in source.stats["/hrcsafe/any"].last_error
            p.put(raw_message(names=["x", *NAMES[1:]], frame_id="camX"))
            assert wait_for(lambda: "camX" in source.stats)  # the camera is known: its counter
            assert "joint 0 is 'x', expected 'pelvis'" in source.stats["camX"].last_error
            p.put(encode_frame(make_frame(camera="cam7"), NAMES, T0_NS))
            assert wait_for(lambda: "cam7" in source.stats)
        assert source.stats["cam7"] == (1, 1, 0, 0, "")
        assert source.stats["/hrcsafe/any"][:3] == (1, 0, 1)


def test_the_queue_is_bounded_and_drops_the_oldest(endpoint: str) -> None:
    clock = ManualClock()
    with (
        ZenohSkeletonSource(
            {"cam0": "/c0"}, NAMES, zenoh_config(listen=[endpoint]), clock, max_queue=3
        ) as source,
        SkeletonPublisher("/c0", "cam0", NAMES, zenoh_config(connect=[endpoint])) as pub,
    ):
        assert wait_for(lambda: pub.matched)

        def received(n: int) -> Callable[[], bool]:
            return lambda: source.stats["cam0"].received == n

        for k in range(5):
            clock.t = float(k)
            pub.publish(make_frame(body=k), T0_NS)
            assert wait_for(received(k + 1))
        assert source.stats["cam0"] == (5, 5, 0, 2, "")
        assert source.poll(1.5) == []  # frames 0 and 1 were dropped
        assert [f.body for f in source.poll(3.0)] == [2, 3]
        assert [f.body for f in source.poll(10.0)] == [4]


def test_a_source_hears_its_own_ros_domain_only(endpoint: str) -> None:
    """The domain id is part of every key expression: a domain-7 source gets a domain-7
    publisher's frames and never a domain-0 one's on the same topic."""
    clock = ManualClock()
    cfg = zenoh_config(connect=[endpoint])
    with (
        ZenohSkeletonSource(
            {"cam0": "/c0"}, NAMES, zenoh_config(listen=[endpoint]), clock, domain_id=7
        ) as source,
        SkeletonPublisher("/c0", "cam0", NAMES, cfg, domain_id=7) as same,
        SkeletonPublisher("/c0", "cam0", NAMES, cfg, domain_id=0) as other,
    ):
        assert wait_for(lambda: same.matched)
        other.publish(make_frame(body=1), T0_NS)
        same.publish(make_frame(body=2), T0_NS)
        assert wait_for(lambda: source.stats["cam0"].received >= 1)
        time.sleep(0.2)  # time for a stray domain-0 sample to arrive, if it could
        assert source.stats["cam0"].received == 1
        assert [f.body for f in source.poll(1.0)] == [2]


def test_a_failing_clock_never_raises_out_of_the_callback(endpoint: str) -> None:
    class BrokenClock:
        def __init__(self) -> None:
            self.calls = 0

        def now(self) -> float:
            self.calls += 1
            if self.calls > 1:  # the construction's call works
                raise RuntimeError("clock died")
            return 0.0

    with (
        ZenohSkeletonSource(
            {"cam0": "/c0"}, NAMES, zenoh_config(listen=[endpoint]), BrokenClock()
        ) as source,
        SkeletonPublisher("/c0", "cam0", NAMES, zenoh_config(connect=[endpoint])) as pub,
    ):
        assert wait_for(lambda: pub.matched)
        pub.publish(make_frame(), T0_NS)
        assert wait_for(lambda: source.stats["cam0"].rejected == 1)
        assert "RuntimeError: clock died" in source.stats["cam0"].last_error
        assert source.poll(math.inf) == []


def test_publisher_and_source_refuse_bad_use(endpoint: str) -> None:
    cfg = zenoh_config(connect=[endpoint])
    with pytest.raises(ConfigError, match="camera_id"):
        SkeletonPublisher("/c0", "", NAMES, cfg)
    with pytest.raises(ConfigError, match="node_name"):
        SkeletonPublisher("/c0", "cam0", NAMES, cfg, node_name="1node")
    with pytest.raises(ConfigError, match="zenoh"):
        SkeletonPublisher("/c0", "cam0", NAMES, {"mode": "peer"})  # type: ignore[arg-type]
    for topics, key in (({}, "topics"), ("/c0", "topics"), ({"cam0": "/c 0"}, "topics['cam0']")):
        with pytest.raises(ConfigError) as info:
            ZenohSkeletonSource(topics, NAMES, cfg, WallClock())
        assert info.value.key == key
    with pytest.raises(ConfigError, match="a topic listed once"):
        ZenohSkeletonSource({"a": "/c0", "b": "/c0"}, NAMES, cfg, WallClock())
    with pytest.raises(ConfigError, match="clock"):
        ZenohSkeletonSource(["/c0"], NAMES, cfg, object())  # type: ignore[arg-type]
    with pytest.raises(ConfigError, match="max_queue"):
        ZenohSkeletonSource(["/c0"], NAMES, cfg, WallClock(), max_queue=0)
    with pytest.raises(ConfigError, match="clock_offset_s"):
        ZenohSkeletonSource(["/c0"], NAMES, cfg, WallClock(), clock_offset_s=math.inf)
    pub = SkeletonPublisher("/c0", "cam0", NAMES, cfg)
    with pytest.raises(SensorFrameError, match="got a frame of camera 'cam1'"):
        pub.publish(make_frame(camera="cam1"), T0_NS)
    pub.close()
    pub.close()
    assert not pub.matched
    with pytest.raises(StreamError, match="closed"):
        pub.publish(make_frame(), T0_NS)
    assert issubclass(StreamError, HrcsafeError)


def test_clock_offset_defaults_to_system_time_at_clock_zero(endpoint: str) -> None:
    clock = ManualClock(100.0)
    before = time.time()
    with ZenohSkeletonSource(["/c0"], NAMES, zenoh_config(listen=[endpoint]), clock) as source:
        assert before - 100.0 <= source.clock_offset_s <= time.time() - 100.0
        source.clock_offset_s = 1_700_000_000.0
        assert source.clock_offset_s == 1_700_000_000.0
        with pytest.raises(ConfigError, match="clock_offset_s"):
            source.clock_offset_s = math.nan


CHILD = textwrap.dedent(
    """
    import sys, time
    import numpy as np
    from hrcsafe.human.skeleton import default_skeleton
    from hrcsafe.io.zenoh_stream import SkeletonPublisher, zenoh_config
    from hrcsafe.tracking.frames import SkeletonFrame
    names = default_skeleton().joint_names
    q = np.zeros((len(names), 4)); q[:, 0] = 1.0
    frame = SkeletonFrame("cam0", 0.0, np.ones((len(names), 3)), q, np.ones(len(names), bool))
    pub = SkeletonPublisher("/c0", "cam0", names, zenoh_config(connect=[sys.argv[1]]))
    print("ready", flush=True)
    while True:
        pub.publish(frame, time.time_ns())
        time.sleep(0.01)
    """
)


@pytest.mark.slow
def test_a_killed_publisher_process_just_stops_the_stream(endpoint: str) -> None:
    clock = WallClock()
    with ZenohSkeletonSource(
        {"cam0": "/c0"}, NAMES, zenoh_config(listen=[endpoint]), clock
    ) as source:
        env = {**os.environ, "PYTHONUNBUFFERED": "1"}
        child = subprocess.Popen(
            [sys.executable, "-c", CHILD, endpoint], stdout=subprocess.PIPE, env=env
        )
        try:
            assert wait_for(lambda: source.stats["cam0"].decoded >= 10, timeout=60.0), (
                "no frames from the child publisher"
            )
            child.send_signal(signal.SIGKILL)
            child.wait(timeout=10)
        finally:
            if child.poll() is None:
                child.kill()
                child.wait()
        time.sleep(0.3)
        assert source.poll(clock.now())  # what had arrived
        n = source.stats["cam0"].received
        time.sleep(0.5)
        assert source.poll(clock.now()) == []
        assert source.stats["cam0"].received == n
        assert source.stats["cam0"].rejected == 0


UNCLOSED = textwrap.dedent(
    """
    import sys
    from hrcsafe.human.skeleton import default_skeleton
    from hrcsafe.io.zenoh_stream import SkeletonPublisher, ZenohSkeletonSource, zenoh_config
    from hrcsafe.runtime.clock import WallClock
    names = default_skeleton().joint_names
    source = ZenohSkeletonSource(["/c0"], names, zenoh_config(listen=[sys.argv[1]]), WallClock())
    pub = SkeletonPublisher("/c0", "cam0", names, zenoh_config(connect=[sys.argv[1]]))
    raise SystemExit(3)  # neither is closed
    """
)


@pytest.mark.slow
def test_a_process_that_forgets_close_still_exits(endpoint: str) -> None:
    """zenoh-python runs Python callbacks in a thread of its own by default, which would keep
    the interpreter from exiting; the source's callbacks run in Zenoh's thread."""
    done = subprocess.run([sys.executable, "-c", UNCLOSED, endpoint], timeout=30, check=False)
    assert done.returncode == 3


def test_a_heartbeat_message_round_trips_as_a_frame_without_a_valid_joint() -> None:
    from hrcsafe.human.skeleton import default_skeleton
    from hrcsafe.io.skeleton_msg import decode_frame, encode_frame
    from hrcsafe.tracking.frames import SkeletonFrame

    names = default_skeleton().joint_names
    J = len(names)
    beat = SkeletonFrame(
        "main", 2.5, np.zeros((J, 3)), np.tile([1.0, 0.0, 0.0, 0.0], (J, 1)),
        np.zeros(J, dtype=bool), 2.5, 7,
    )  # fmt: skip
    back = decode_frame(encode_frame(beat, names, 2_500_000_000), names, 2.6, 0.0)
    assert back.camera_id == "main" and back.body == 7 and not back.valid.any()
    assert back.stamp == pytest.approx(2.5, abs=1e-9)
