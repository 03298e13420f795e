"""The skeleton message of the live runtime: ``hrcsafe_msgs/msg/Skeleton`` in ROS 2 terms.

One message carries one :class:`~hrcsafe.tracking.frames.SkeletonFrame`::

    std_msgs/Header header            # stamp: capture time (system clock); frame_id: camera id
    uint32 body                       # the person's body id
    string[] joint_names              # the skeleton's joint names, in order
    geometry_msgs/Pose[] poses        # per joint: position [m] and orientation, camera frame
    float32[] confidence              # per joint in [0, 1]; 0: not tracked (pose ignored)

The definition ships with the package (``hrcsafe/io/msg/hrcsafe_msgs``: the ``.msg`` file, a
``package.xml`` and a ``CMakeLists.txt``, an ament_cmake interface package that a ROS 2 user can
build in a workspace); this module reads it from there and encodes with the typestore of
``rosbags`` (ROS 2 Jazzy's standard types plus this one): CDR little-endian with the 4-byte
encapsulation header ``00 01 00 00``, the payload rmw_zenoh puts on the wire.

Decoding is the package's entry point for frames from the network, so it trusts nothing: the
size is checked before decoding (at most :data:`MAX_MESSAGE_BYTES`, sequences of at most
:data:`MAX_JOINTS` elements) and must be one that the expected joint names allow (the error
names the joints that differ when the message can be read), the joint names must be the
receiver's skeleton's exactly, every value passes
:func:`~hrcsafe.tracking.frames.validate_frame`, and whatever is wrong with a payload raises
:class:`~hrcsafe.errors.SensorFrameError` (never another exception).

Orientation order: ROS quaternions are ``(x, y, z, w)``, a frame's are ``(w, x, y, z)``; the
conversion is done here.  A joint that is not valid in the frame is sent with confidence ``0``
(its pose as it is when finite, else position ``0`` and the identity orientation); a received
joint is valid when its confidence is ``> 0``.  A message with every confidence ``0`` is a
camera's capture that saw nobody (a heartbeat: what the estimator's monitored zone,
``tracking.exit_radius_m``, needs to tell a camera that sees nobody from a dead one).
"""

from __future__ import annotations

import math
import numbers
from collections.abc import Sequence
from functools import lru_cache
from importlib import resources
from typing import Any

import numpy as np
from rosbags.typesys import Stores, get_types_from_msg, get_typestore
from rosbags.typesys.store import Typestore

from hrcsafe.errors import ConfigError, SensorFrameError
from hrcsafe.tracking.frames import FloatArray, SkeletonFrame, as_float64, validate_frame

#: The message type, ROS 2 style.
TYPE_NAME = "hrcsafe_msgs/msg/Skeleton"
#: Largest accepted payload [bytes] (a 17-joint frame has about 1.3 kB).
MAX_MESSAGE_BYTES = 65536
#: Most joints a skeleton may have.
MAX_JOINTS = 256
#: Longest joint name [bytes, UTF-8].
MAX_JOINT_NAME_BYTES = 64
#: Longest camera id (``header.frame_id``) [bytes, UTF-8].
MAX_CAMERA_ID_BYTES = 128
#: Largest header stamp [ns] (``builtin_interfaces/Time.sec`` is an int32).
MAX_STAMP_NS = 2**31 * 10**9 - 1
#: The CDR encapsulation header rmw_zenoh sends (CDR little-endian, no options).
CDR_LE_HEADER = b"\x00\x01\x00\x00"

_MSG_PARTS = ("msg", "hrcsafe_msgs", "msg", "Skeleton.msg")
_SEPARATOR = "=" * 80


def _read_msg_text() -> str:
    """The shipped ``Skeleton.msg`` (package data of ``hrcsafe.io``)."""
    path = resources.files("hrcsafe.io")
    for part in _MSG_PARTS:
        path = path.joinpath(part)
    return path.read_text(encoding="utf-8")


def _make_store() -> Typestore:
    store = get_typestore(Stores.ROS2_JAZZY)
    store.register(get_types_from_msg(_read_msg_text(), TYPE_NAME))
    store.max_sequence_length = MAX_JOINTS  # a decoded sequence never grows beyond this
    return store


#: The ``.msg`` text of the message (comments included).
MSG_TEXT = _read_msg_text()
_STORE = _make_store()
_TYPES: dict[str, Any] = dict(_STORE.types)  # the message classes (rosbags' dataclasses)
_Skeleton = _TYPES[TYPE_NAME]
_Header = _TYPES["std_msgs/msg/Header"]
_Time = _TYPES["builtin_interfaces/msg/Time"]
_Pose = _TYPES["geometry_msgs/msg/Pose"]
_Point = _TYPES["geometry_msgs/msg/Point"]
_Quaternion = _TYPES["geometry_msgs/msg/Quaternion"]
_TYPE_HASH: str = _STORE.hash_rihs01(TYPE_NAME)


def _msg_definition() -> str:
    deps = _STORE.generate_msgdef(TYPE_NAME, ros_version=2)[0].split(_SEPARATOR, 1)
    tail = _SEPARATOR + deps[1] if len(deps) == 2 else ""
    return MSG_TEXT.rstrip("\n") + "\n" + tail


#: The message definition as MCAP stores it (``ros2msg`` schema encoding): the ``.msg`` text,
#: then each dependency after a line of 80 ``=`` and ``MSG: <package>/<Name>``.
MSG_DEFINITION = _msg_definition()


def type_hash() -> str:
    """The RIHS01 type hash of ``hrcsafe_msgs/msg/Skeleton`` (``RIHS01_<64 hex digits>``), as
    ROS 2 Jazzy computes it; part of the rmw_zenoh key expression."""
    return _TYPE_HASH


# ---- argument checks --------------------------------------------------------------------


def check_joint_names(joint_names: Sequence[str]) -> tuple[str, ...]:
    """``joint_names`` as a tuple after checking it: 1 to :data:`MAX_JOINTS` unique non-empty
    strings of at most :data:`MAX_JOINT_NAME_BYTES` bytes; else :class:`ConfigError`."""
    if isinstance(joint_names, str) or not isinstance(joint_names, Sequence):
        raise ConfigError("joint_names", joint_names, "a sequence of joint names")
    names = tuple(joint_names)
    for k, n in enumerate(names):
        if not isinstance(n, str):
            raise ConfigError(f"joint_names[{k}]", n, "a joint name (a string)")
    return _checked_names(names)


@lru_cache(maxsize=32)
def _checked_names(names: tuple[str, ...]) -> tuple[str, ...]:
    if not 1 <= len(names) <= MAX_JOINTS:
        raise ConfigError("joint_names", names, f"1 to {MAX_JOINTS} joint names")
    for k, n in enumerate(names):
        if not n or not n.isprintable() or len(n.encode("utf-8", "replace")) > MAX_JOINT_NAME_BYTES:
            raise ConfigError(
                f"joint_names[{k}]",
                n,
                f"a non-empty printable name of at most {MAX_JOINT_NAME_BYTES} bytes",
            )
    if len(set(names)) != len(names):
        dup = sorted({n for n in names if names.count(n) > 1})
        raise ConfigError("joint_names", names, f"unique names (repeated: {dup})")
    return names


def camera_id_problem(camera_id: object) -> str | None:
    """What is wrong with ``camera_id`` as a ``header.frame_id`` (``None`` when nothing): it
    must be a non-empty printable string of at most :data:`MAX_CAMERA_ID_BYTES` bytes."""
    if not isinstance(camera_id, str):
        return f"the camera id must be a string, got {type(camera_id).__name__}"
    if not camera_id or not camera_id.isprintable():
        return f"the camera id {camera_id[:MAX_CAMERA_ID_BYTES]!r} is empty or not printable"
    if len(camera_id.encode("utf-8", "replace")) > MAX_CAMERA_ID_BYTES:
        return f"the camera id {camera_id[:40]!r}... is longer than {MAX_CAMERA_ID_BYTES} bytes"
    return None


def _real(value: object) -> bool:
    return isinstance(value, numbers.Real) and not isinstance(value, bool)


# ---- encoding ---------------------------------------------------------------------------


def _serialize(
    camera_id: str,
    stamp_ns: int,
    body: int,
    names: tuple[str, ...],
    poses: FloatArray,
    confidence: Any,
) -> bytes:
    """CDR of one message; ``poses`` has rows ``(x, y, z, qw, qx, qy, qz)``."""
    sec, nanosec = divmod(stamp_ns, 10**9)
    msg = _Skeleton(
        header=_Header(stamp=_Time(sec=sec, nanosec=nanosec), frame_id=camera_id),
        body=body,
        joint_names=list(names),
        poses=[
            _Pose(
                position=_Point(x=x, y=y, z=z),
                orientation=_Quaternion(x=qx, y=qy, z=qz, w=qw),
            )
            for x, y, z, qw, qx, qy, qz in poses.tolist()
        ],
        confidence=np.asarray(confidence, dtype=np.float32),
    )
    return bytes(_STORE.serialize_cdr(msg, TYPE_NAME, little_endian=True))


def encode_frame(frame: SkeletonFrame, joint_names: Sequence[str], stamp_ns: int) -> bytes:
    """One frame as the CDR payload of a ``hrcsafe_msgs/msg/Skeleton`` message.

    Parameters
    ----------
    frame : SkeletonFrame
        The frame; its camera id becomes ``header.frame_id``, its body id ``body``; its
        stamp is not used (the capture time on the wire is ``stamp_ns``).
    joint_names : sequence of str
        The skeleton's joint names, in the order of the frame's rows.
    stamp_ns : int
        Capture time [ns] on the system clock (``time.time_ns()`` at capture), in
        ``[0, MAX_STAMP_NS]``.

    Returns
    -------
    bytes
        ``00 01 00 00`` and the CDR little-endian message.

    Raises
    ------
    ConfigError
        If the joint names are not a valid skeleton.
    SensorFrameError
        If the frame does not pass :func:`validate_frame` for this skeleton, or its camera id,
        body id or ``stamp_ns`` cannot be sent.
    """
    names = check_joint_names(joint_names)
    if not isinstance(frame, SkeletonFrame):
        raise SensorFrameError(f"expected a SkeletonFrame to send, got {type(frame).__name__}")
    f = as_float64(frame)
    valid = f.valid
    if not isinstance(valid, np.ndarray) or valid.dtype != np.bool_:
        raise SensorFrameError(
            f"frame from {f.camera_id!r}: valid must be a boolean array, got "
            f"{getattr(valid, 'dtype', type(valid).__name__)}",
            str(f.camera_id)[:40],
            f.stamp,
        )
    f = validate_frame(f, len(names))
    cid = f.camera_id
    problem = camera_id_problem(cid)
    if problem is not None:
        raise SensorFrameError(f"frame cannot be sent: {problem}", str(cid)[:40], f.stamp)
    if not isinstance(stamp_ns, numbers.Integral) or isinstance(stamp_ns, bool):
        raise SensorFrameError(
            f"frame from {cid!r}: stamp_ns must be an integer [ns], got {stamp_ns!r}", cid, f.stamp
        )
    if not 0 <= stamp_ns <= MAX_STAMP_NS:
        raise SensorFrameError(
            f"frame from {cid!r}: stamp_ns = {stamp_ns} is outside [0, {MAX_STAMP_NS}] ns "
            "(a system-clock time in nanoseconds)",
            cid,
            f.stamp,
        )
    body = f.body
    if not isinstance(body, numbers.Integral) or isinstance(body, bool) or not 0 <= body < 2**32:
        raise SensorFrameError(
            f"frame from {cid!r}: body id {body!r} is not an integer in [0, 2^32)", cid, f.stamp
        )
    poses = np.empty((len(names), 7))
    poses[:, :3] = f.positions
    poses[:, 3:] = f.quaternions
    hidden = ~valid
    bad_p = hidden & ~np.isfinite(f.positions).all(axis=1)
    bad_q = hidden & ~np.isfinite(f.quaternions).all(axis=1)
    poses[bad_p, :3] = 0.0
    poses[bad_q, 3:] = (1.0, 0.0, 0.0, 0.0)
    return _serialize(cid, int(stamp_ns), int(body), names, poses, valid.astype(np.float32))


# ---- decoding ---------------------------------------------------------------------------


@lru_cache(maxsize=32)
def size_window(names: tuple[str, ...]) -> tuple[int, int]:
    """Smallest and largest payload [bytes] of a message with these joint names (over all
    camera id lengths up to :data:`MAX_CAMERA_ID_BYTES`)."""
    J = len(names)
    poses = np.zeros((J, 7))
    conf = np.zeros(J, dtype=np.float32)

    def size(n: int) -> int:
        return len(_serialize("c" * n, 0, 0, names, poses, conf))

    short = [size(n) for n in range(1, 9)]
    long = [size(n) for n in range(MAX_CAMERA_ID_BYTES - 7, MAX_CAMERA_ID_BYTES + 1)]
    return min(short), max(long)


def _short_list(items: Sequence[str], n: int = 5) -> str:
    shown = ", ".join(repr(s[:MAX_JOINT_NAME_BYTES]) for s in items[:n])
    return f"[{shown}{', ...' if len(items) > n else ''}]"


def _names_difference(got: Sequence[str], expected: tuple[str, ...]) -> str:
    """What differs between the received joint names and the expected ones."""
    if len(got) != len(expected):
        missing = [n for n in expected if n not in got]
        extra = [n for n in got if n not in expected]
        parts = [f"{len(got)} joint names, expected {len(expected)}"]
        if missing:
            parts.append(f"missing {_short_list(missing)}")
        if extra:
            parts.append(f"unexpected {_short_list(extra)}")
        return "; ".join(parts)
    k = next(i for i, (a, b) in enumerate(zip(got, expected, strict=True)) if a != b)
    same_set = sorted(got) == sorted(expected)
    return f"joint {k} is {got[k][:MAX_JOINT_NAME_BYTES]!r}, expected {expected[k]!r}" + (
        " (the same names in another order)" if same_set else ""
    )


def decode_frame(
    data: bytes | bytearray | memoryview,
    joint_names: Sequence[str],
    arrival: float,
    clock_offset_s: float,
) -> SkeletonFrame:
    """A received ``hrcsafe_msgs/msg/Skeleton`` payload as a validated frame.

    Parameters
    ----------
    data : bytes-like
        The payload: CDR encapsulation header and message.
    joint_names : sequence of str
        The receiver's skeleton's joint names; the message's must be exactly these.
    arrival : float
        Time [s] on the runtime's clock the payload arrived (``nan`` when unknown).
    clock_offset_s : float
        System time [s] at the runtime clock's time 0: the frame's stamp is the header stamp
        [s] minus this (the capture time on the runtime's clock).

    Returns
    -------
    SkeletonFrame
        Camera id ``header.frame_id``, valid joints those with confidence ``> 0``.

    Raises
    ------
    SensorFrameError
        For any payload that is not a valid frame of this skeleton: wrong size, not CDR,
        truncated, other joint names, a bad camera id or stamp, confidences outside
        ``[0, 1]``, values that :func:`validate_frame` refuses.
    ConfigError
        If ``joint_names``, ``arrival`` or ``clock_offset_s`` are not valid arguments.
    """
    names = check_joint_names(joint_names)
    if not _real(arrival):
        raise ConfigError("arrival", arrival, "a time [s] (nan when unknown)")
    if not _real(clock_offset_s) or not math.isfinite(float(clock_offset_s)):
        raise ConfigError("clock_offset_s", clock_offset_s, "a finite time [s]")
    if not isinstance(data, bytes | bytearray | memoryview):
        raise SensorFrameError(f"skeleton payload must be bytes, got {type(data).__name__}")
    try:
        raw = bytes(data)
    except (TypeError, ValueError, BufferError) as exc:
        raise SensorFrameError(f"skeleton payload is not readable as bytes: {exc}") from None
    try:
        return _decode(raw, names, float(arrival), float(clock_offset_s))
    except SensorFrameError:
        raise
    except Exception as exc:  # the decoder is the network's entry point: nothing else escapes
        raise SensorFrameError(f"malformed skeleton message: {type(exc).__name__}: {exc}") from exc


def _decode(raw: bytes, names: tuple[str, ...], arrival: float, offset: float) -> SkeletonFrame:
    n = len(raw)
    if n > MAX_MESSAGE_BYTES:
        raise SensorFrameError(
            f"skeleton message of {n} bytes is larger than {MAX_MESSAGE_BYTES} bytes"
        )
    lo, hi = size_window(names)
    size_error = (
        None
        if lo <= n <= hi
        else f"skeleton message of {n} bytes: a message with the skeleton's {len(names)} "
        f"joints has {lo} to {hi} bytes (truncated, or another skeleton)"
    )
    if raw[:2] not in (b"\x00\x01", b"\x00\x00"):
        raise SensorFrameError(
            size_error
            or f"skeleton message starts with {raw[:4].hex()}, not a CDR encapsulation header "
            f"({CDR_LE_HEADER.hex()})"
        )
    try:  # at most MAX_MESSAGE_BYTES, sequences of at most MAX_JOINTS elements
        msg: Any = _STORE.deserialize_cdr(raw, TYPE_NAME)
    except Exception as exc:
        raise SensorFrameError(size_error or f"undecodable skeleton message: {exc}") from None
    cid = msg.header.frame_id
    problem = camera_id_problem(cid)
    if problem is not None:
        raise SensorFrameError(f"skeleton message refused: {problem}")
    sec, nsec = int(msg.header.stamp.sec), int(msg.header.stamp.nanosec)
    if sec < 0 or nsec >= 10**9:
        raise SensorFrameError(
            f"frame from {cid!r}: header stamp {sec} s {nsec} ns is not a system-clock time "
            "(sec >= 0, nanosec < 1e9)",
            cid,
        )
    stamp = (sec - offset) + nsec * 1e-9
    got = list(msg.joint_names)
    if tuple(got) != names:
        raise SensorFrameError(
            f"frame from {cid!r} at t={stamp:.3f}s has other joints than the skeleton: "
            f"{_names_difference(got, names)}",
            cid,
            stamp,
        )
    if size_error is not None:
        raise SensorFrameError(size_error, cid, stamp)
    J = len(names)
    conf = np.asarray(msg.confidence, dtype=np.float64)
    if len(msg.poses) != J or conf.shape != (J,):
        raise SensorFrameError(
            f"frame from {cid!r} at t={stamp:.3f}s has {len(msg.poses)} poses and "
            f"{conf.shape[0] if conf.ndim == 1 else conf.shape} confidences for {J} joints",
            cid,
            stamp,
        )
    if not (np.isfinite(conf).all() and (conf >= 0.0).all() and (conf <= 1.0).all()):
        bad = np.flatnonzero(~((conf >= 0.0) & (conf <= 1.0)))
        raise SensorFrameError(
            f"frame from {cid!r} at t={stamp:.3f}s has confidences outside [0, 1] for joints "
            f"{bad.tolist()}",
            cid,
            stamp,
        )
    pq = np.array(
        [
            (
                p.position.x,
                p.position.y,
                p.position.z,
                p.orientation.w,
                p.orientation.x,
                p.orientation.y,
                p.orientation.z,
            )
            for p in msg.poses
        ],
        dtype=np.float64,
    ).reshape(J, 7)
    frame = SkeletonFrame(
        camera_id=cid,
        stamp=float(stamp),
        positions=np.ascontiguousarray(pq[:, :3]),
        quaternions=np.ascontiguousarray(pq[:, 3:]),
        valid=conf > 0.0,
        arrival=arrival,
        body=int(msg.body),
    )
    return validate_frame(frame, J)


# generate rosbags' CDR functions now, not concurrently in the first Zenoh callbacks
_STORE.deserialize_cdr(
    _serialize("c", 0, 0, ("j",), np.zeros((1, 7)), np.zeros(1, np.float32)), TYPE_NAME
)
