"""MCAP logs of the safety runtime: what the filter saw and did, cycle by cycle.

:class:`McapLog` is an observer of the runtime (``on_cycle(t, command, human)``, the
:class:`~hrcsafe.runtime.runtime.SafetyRuntime` hook; :func:`hrcsafe.sim.loop.simulate` takes
it as ``observers``) that writes one MCAP file (the ``mcap`` library), JSON-encoded messages
with a JSON Schema each, so that Foxglove / Lichtblick open the file as it is:

========================= ============================ ==========================================
topic                     schema                       content
========================= ============================ ==========================================
``/joint_states``         ``sensor_msgs/msg/JointState`` the arm's joint positions [rad] and
                                                       velocities [rad/s] the cycle acted on
``/hrcsafe/command``      ``hrcsafe.Command``          the commanded joint accelerations
                                                       [rad/s^2], the mode and its reason
``/hrcsafe/human``        ``hrcsafe.HumanState``       the fused human state: joint names,
                                                       positions [m], valid joints, inflations
``/hrcsafe/barriers``     ``hrcsafe.BarrierRows``      per row: link, body capsule, distance
                                                       to its margin h [m], its rate [m/s]
``/hrcsafe/camera/<id>``  ``hrcsafe.SkeletonFrame``    each frame of camera ``<id>`` as it
                                                       reached the estimator (runs with
                                                       cameras in the loop)
``/hrcsafe/perception``   ``hrcsafe.PerceptionTick``   each update of the estimator: its time
                                                       [s], the joint positions [rad] it was
                                                       given, the frames it fused (written
                                                       just before, on the camera topics;
                                                       :meth:`McapLog.perception`)
``/hrcsafe/scene``        ``foxglove.SceneUpdate``     robot and human capsules (cylinders and
                                                       end spheres) and the closest pair (a
                                                       line), in frame ``base``, every
                                                       ``scene_period`` [s]
========================= ============================ ==========================================

Log times are the runtime's clock in nanoseconds (a simulation's time from 0; a live run's
monotonic clock).  Open a log in Foxglove or Lichtblick (*Open local file*): the 3-D panel
shows ``/hrcsafe/scene``, the plot panel any field (``/hrcsafe/barriers.h[0]``); read it in
Python with ``mcap.reader.make_reader`` (``tests/io/test_mcap_log.py`` does).
"""

from __future__ import annotations

import json
import math
from collections.abc import Sequence
from pathlib import Path
from typing import IO, Any

import numpy as np
from mcap.writer import CompressionType, Writer
from numpy.typing import NDArray

from hrcsafe._closing import Closing
from hrcsafe.errors import OutputError
from hrcsafe.human.skeleton import Skeleton
from hrcsafe.human.state import HumanState, inflated_radii
from hrcsafe.robot.model import RobotModel
from hrcsafe.runtime.filter import Command
from hrcsafe.tracking.frames import SkeletonFrame

FloatArray = NDArray[np.float64]

#: Period [s] of the 3-D scene messages (the other topics are written every cycle).
SCENE_PERIOD_S = 0.04

_XYZ = {
    "type": "object",
    "properties": {"x": {"type": "number"}, "y": {"type": "number"}, "z": {"type": "number"}},
}
_QUAT = {
    "type": "object",
    "properties": {k: {"type": "number"} for k in ("x", "y", "z", "w")},
}
_COLOR = {
    "type": "object",
    "properties": {k: {"type": "number"} for k in ("r", "g", "b", "a")},
}
_TIME = {
    "type": "object",
    "properties": {"sec": {"type": "integer"}, "nsec": {"type": "integer"}},
}
_POSE = {"type": "object", "properties": {"position": _XYZ, "orientation": _QUAT}}
_NUMBERS = {"type": "array", "items": {"type": "number"}}

#: JSON Schemas of the topics (Foxglove's ``foxglove.SceneUpdate`` as its JSON form, the
#: fields this log uses; ROS 2's ``sensor_msgs/msg/JointState`` in its JSON form).
SCHEMAS: dict[str, dict[str, Any]] = {
    "sensor_msgs/msg/JointState": {
        "type": "object",
        "properties": {
            "header": {
                "type": "object",
                "properties": {
                    "stamp": {
                        "type": "object",
                        "properties": {
                            "sec": {"type": "integer"},
                            "nanosec": {"type": "integer"},
                        },
                    },
                    "frame_id": {"type": "string"},
                },
            },
            "name": {"type": "array", "items": {"type": "string"}},
            "position": _NUMBERS,
            "velocity": _NUMBERS,
            "effort": _NUMBERS,
        },
    },
    "hrcsafe.Command": {
        "type": "object",
        "properties": {
            "t": {"type": "number"},
            "mode": {"type": "string", "enum": ["qp", "fallback", "brake", "stop"]},
            "reason": {"type": "string"},
            "qdd": _NUMBERS,
            "nominal": {
                "type": "object",
                "properties": {
                    "kind": {
                        "type": "string",
                        "enum": ["CartesianAcceleration", "JointAcceleration", "JointVelocity"],
                    },
                    "values": _NUMBERS,
                },
            },
            "cycle_us": {"type": "number"},
        },
    },
    "hrcsafe.HumanState": {
        "type": "object",
        "properties": {
            "t": {"type": "number"},
            "stamp": {"type": "number"},
            "valid": {"type": "boolean"},
            "reason": {"type": "string"},
            "joint_names": {"type": "array", "items": {"type": "string"}},
            "positions": {"type": "array", "items": _NUMBERS},
            "velocities": {"type": "array", "items": _NUMBERS},
            "accelerations": {"type": "array", "items": _NUMBERS},
            "quaternions": {"type": "array", "items": _NUMBERS},
            "omega": {"type": "array", "items": _NUMBERS},
            "alpha": {"type": "array", "items": _NUMBERS},
            "joint_valid": {"type": "array", "items": {"type": "boolean"}},
            "inflation": _NUMBERS,
        },
    },
    "hrcsafe.SkeletonFrame": {
        "type": "object",
        "properties": {
            "camera_id": {"type": "string"},
            "stamp": {"type": "number"},
            "arrival": {"type": "number"},
            "body": {"type": "integer"},
            "positions": {"type": "array", "items": _NUMBERS},
            "quaternions": {"type": "array", "items": _NUMBERS},
            "valid": {"type": "array", "items": {"type": "boolean"}},
        },
    },
    "hrcsafe.PerceptionTick": {
        "type": "object",
        "properties": {
            "t": {"type": "number"},
            "q": _NUMBERS,
            "frames": {"type": "integer"},
        },
    },
    "hrcsafe.BarrierRows": {
        "type": "object",
        "properties": {
            "t": {"type": "number"},
            "names": {"type": "array", "items": {"type": "string"}},
            "link": {"type": "array", "items": {"type": "integer"}},
            "human_capsule": {"type": "array", "items": {"type": "integer"}},
            "h": _NUMBERS,
            "hd": _NUMBERS,
            "distance": _NUMBERS,
            "ds": {"type": "number"},
        },
    },
    "foxglove.SceneUpdate": {
        "type": "object",
        "properties": {
            "deletions": {"type": "array"},
            "entities": {
                "type": "array",
                "items": {
                    "type": "object",
                    "properties": {
                        "timestamp": _TIME,
                        "frame_id": {"type": "string"},
                        "id": {"type": "string"},
                        "lifetime": _TIME,
                        "frame_locked": {"type": "boolean"},
                        "spheres": {
                            "type": "array",
                            "items": {
                                "type": "object",
                                "properties": {"pose": _POSE, "size": _XYZ, "color": _COLOR},
                            },
                        },
                        "cylinders": {
                            "type": "array",
                            "items": {
                                "type": "object",
                                "properties": {
                                    "pose": _POSE,
                                    "size": _XYZ,
                                    "bottom_scale": {"type": "number"},
                                    "top_scale": {"type": "number"},
                                    "color": _COLOR,
                                },
                            },
                        },
                        "lines": {
                            "type": "array",
                            "items": {
                                "type": "object",
                                "properties": {
                                    "type": {"type": "integer"},
                                    "pose": _POSE,
                                    "thickness": {"type": "number"},
                                    "scale_invariant": {"type": "boolean"},
                                    "points": {"type": "array", "items": _XYZ},
                                    "color": _COLOR,
                                },
                            },
                        },
                    },
                },
            },
        },
    },
}

#: The array fields of a human state, as logged (one row per joint).
HUMAN_ARRAYS = ("positions", "velocities", "accelerations", "quaternions", "omega", "alpha")

#: Topic -> schema name.
TOPICS: dict[str, str] = {
    "/joint_states": "sensor_msgs/msg/JointState",
    "/hrcsafe/command": "hrcsafe.Command",
    "/hrcsafe/human": "hrcsafe.HumanState",
    "/hrcsafe/barriers": "hrcsafe.BarrierRows",
    "/hrcsafe/scene": "foxglove.SceneUpdate",
}

_ROBOT_COLOR = {"r": 0.2, "g": 0.45, "b": 0.85, "a": 0.8}
_HUMAN_COLOR = {"r": 0.95, "g": 0.65, "b": 0.2, "a": 0.7}
_INFLATED_COLOR = {"r": 0.95, "g": 0.3, "b": 0.2, "a": 0.35}
_PAIR_COLOR = {"r": 1.0, "g": 0.1, "b": 0.1, "a": 1.0}
_IDENTITY = {"x": 0.0, "y": 0.0, "z": 0.0, "w": 1.0}
_ORIGIN = {"position": {"x": 0.0, "y": 0.0, "z": 0.0}, "orientation": _IDENTITY}


def _num(x: float) -> float | None:
    """A JSON number (``None`` for a non-finite one: JSON has no NaN)."""
    return float(x) if math.isfinite(x) else None


def _nums(a: Any) -> list[float | None]:
    return [_num(float(x)) for x in np.asarray(a, dtype=float).ravel()]


def _frame_payload(frame: SkeletonFrame) -> dict[str, Any]:
    """A camera frame as its ``hrcsafe.SkeletonFrame`` message (:meth:`McapLog.frame`)."""
    try:
        p = np.asarray(frame.positions, dtype=float)
        q = np.asarray(frame.quaternions, dtype=float)
        return {
            "camera_id": str(frame.camera_id),
            "stamp": _num(float(frame.stamp)),
            "arrival": _num(float(frame.arrival)),
            "body": int(frame.body),
            "positions": [_nums(r) for r in p.reshape(p.shape[0], -1)] if p.ndim == 2 else [],
            "quaternions": [_nums(r) for r in q.reshape(q.shape[0], -1)] if q.ndim == 2 else [],
            "valid": [bool(x) for x in np.asarray(frame.valid, dtype=bool).ravel()],
        }
    except (TypeError, ValueError, OverflowError):
        return {
            "camera_id": str(getattr(frame, "camera_id", "")),
            "stamp": None,
            "arrival": None,
            "body": 0,
            "positions": [],
            "quaternions": [],
            "valid": [],
        }


def _time(ns: int) -> dict[str, int]:
    return {"sec": ns // 1_000_000_000, "nsec": ns % 1_000_000_000}


def _xyz(p: FloatArray) -> dict[str, float]:
    return {"x": float(p[0]), "y": float(p[1]), "z": float(p[2])}


def _quat_z_to(axis: FloatArray) -> dict[str, float]:
    """The rotation taking +z onto the unit vector ``axis`` (x, y, z, w)."""
    z = np.array([0.0, 0.0, 1.0])
    c = float(np.dot(z, axis))
    if c < -1.0 + 1e-12:  # pointing down: half a turn about x
        return {"x": 1.0, "y": 0.0, "z": 0.0, "w": 0.0}
    v = np.cross(z, axis)
    q = np.array([v[0], v[1], v[2], 1.0 + c])
    q /= np.linalg.norm(q)
    return {"x": float(q[0]), "y": float(q[1]), "z": float(q[2]), "w": float(q[3])}


def capsule_primitives(
    a: FloatArray, b: FloatArray, radius: FloatArray, color: dict[str, float]
) -> tuple[list[dict[str, Any]], list[dict[str, Any]]]:
    """Capsules ``a``-``b`` (n, 3) [m] of radii (n,) [m] as Foxglove primitives: a cylinder per
    axis and a sphere at each end (the capsules with a non-finite end are left out)."""
    cylinders: list[dict[str, Any]] = []
    spheres: list[dict[str, Any]] = []
    for pa, pb, r in zip(np.asarray(a), np.asarray(b), np.asarray(radius), strict=True):
        if not (np.isfinite(pa).all() and np.isfinite(pb).all() and math.isfinite(r)):
            continue
        d = 2.0 * float(r)
        for p in (pa, pb):
            spheres.append(
                {
                    "pose": {"position": _xyz(p), "orientation": _IDENTITY},
                    "size": {"x": d, "y": d, "z": d},
                    "color": color,
                }
            )
        axis = pb - pa
        length = float(np.linalg.norm(axis))
        if length > 1e-9:
            cylinders.append(
                {
                    "pose": {
                        "position": _xyz(0.5 * (pa + pb)),
                        "orientation": _quat_z_to(axis / length),
                    },
                    "size": {"x": d, "y": d, "z": length},
                    "bottom_scale": 1.0,
                    "top_scale": 1.0,
                    "color": color,
                }
            )
    return cylinders, spheres


class McapLog(Closing):
    """An ``on_cycle`` observer writing the runtime's cycles to an MCAP file (module
    docstring).

    Parameters
    ----------
    path : str or Path
        The file to write (replaced if it exists).
    robot : RobotModel
        The arm (joint names, capsules).
    skeleton : Skeleton
        The human model (joint names, capsules; several people stacked as the filter sees
        them).
    scene_period : float
        Period [s] of the ``/hrcsafe/scene`` messages (> 0).
    metadata : dict of str, optional
        Written as the file's ``hrcsafe`` metadata record (scenario name, controller...).

    Raises
    ------
    OutputError
        When the file cannot be opened for writing.
    """

    def __init__(
        self,
        path: str | Path,
        robot: RobotModel,
        skeleton: Skeleton,
        scene_period: float = SCENE_PERIOD_S,
        metadata: dict[str, str] | None = None,
    ) -> None:
        if not (math.isfinite(scene_period) and scene_period > 0.0):
            raise ValueError(f"scene_period must be a finite number > 0 [s], not {scene_period}")
        self.path = Path(path)
        try:
            self._file: IO[bytes] = open(self.path, "wb")  # closed in close()
        except OSError as exc:
            raise OutputError(str(self.path), exc.strerror or str(exc)) from exc
        self.robot = robot
        self.skeleton = skeleton
        self.scene_period = float(scene_period)
        self._writer = Writer(self._file, compression=CompressionType.ZSTD)
        self._writer.start(profile="", library="hrcsafe")
        self._channels: dict[str, int] = {}
        for topic, schema in TOPICS.items():
            sid = self._writer.register_schema(
                name=schema, encoding="jsonschema", data=json.dumps(SCHEMAS[schema]).encode()
            )
            self._channels[topic] = self._writer.register_channel(
                topic=topic, message_encoding="json", schema_id=sid
            )
        if metadata:
            self._writer.add_metadata("hrcsafe", {str(k): str(v) for k, v in metadata.items()})
        self._joint_names = [str(n) for n in robot.model.names[1:]]
        self._next_scene = -math.inf
        self._lazy_schemas: dict[str, int] = {}
        self._seq = 0
        self.messages = 0
        self._closed = False

    # ------------------------------------------------------------------ writing

    def _write(self, topic: str, ns: int, payload: dict[str, Any]) -> None:
        self._writer.add_message(
            channel_id=self._channels[topic],
            log_time=ns,
            publish_time=ns,
            sequence=self._seq,
            data=json.dumps(payload, allow_nan=False, separators=(",", ":")).encode(),
        )
        self._seq += 1
        self.messages += 1

    def add_metadata(self, name: str, data: dict[str, str]) -> None:
        """Add a metadata record ``name`` (string keys and values) to the file."""
        if self._closed:
            raise OutputError(str(self.path), "the MCAP log is closed")
        self._writer.add_metadata(name, {str(k): str(v) for k, v in data.items()})

    def _lazy_channel(self, topic: str, schema: str) -> None:
        """Register ``topic`` (schema ``schema``) at its first message."""
        if topic in self._channels:
            return
        sid = self._lazy_schemas.get(schema)
        if sid is None:
            sid = self._lazy_schemas[schema] = self._writer.register_schema(
                name=schema, encoding="jsonschema", data=json.dumps(SCHEMAS[schema]).encode()
            )
        self._channels[topic] = self._writer.register_channel(
            topic=topic, message_encoding="json", schema_id=sid
        )

    def perception(self, t: float, q: FloatArray, frames: Sequence[SkeletonFrame]) -> None:
        """Log one update of the estimator at runtime time ``t`` [s] (the
        :class:`~hrcsafe.runtime.estimator.PerceptionRecorder` interface): each frame it fuses,
        in that order (:meth:`frame`), then ``/hrcsafe/perception`` with ``t``, the joint
        positions ``q`` [rad] and the number of frames."""
        for f in frames:
            self.frame(t, f)
        self._lazy_channel("/hrcsafe/perception", "hrcsafe.PerceptionTick")
        self._write(
            "/hrcsafe/perception",
            max(0, round(float(t) * 1e9)),
            {"t": float(t), "q": _nums(q), "frames": len(frames)},
        )

    def frame(self, t: float, frame: SkeletonFrame) -> None:
        """Log one camera frame as it reached the estimator at runtime time ``t`` [s], on
        ``/hrcsafe/camera/<camera id>`` (schema ``hrcsafe.SkeletonFrame``: its capture
        ``stamp`` and ``arrival`` on the sensors' clock [s], camera-frame positions [m],
        quaternions, valid joints; a non-finite value as ``null``; a frame whose values are
        not numbers at all as an empty one, which the estimator drops as malformed)."""
        if self._closed:
            raise OutputError(str(self.path), "the MCAP log is closed")
        topic = f"/hrcsafe/camera/{frame.camera_id}"
        self._lazy_channel(topic, "hrcsafe.SkeletonFrame")
        self._write(topic, max(0, round(float(t) * 1e9)), _frame_payload(frame))

    def __call__(self, t: float, cmd: Command, human: HumanState) -> None:
        """Log one cycle: the command ``cmd`` computed at runtime time ``t`` [s] from the
        human state ``human``."""
        if self._closed:
            raise OutputError(str(self.path), "the MCAP log is closed")
        ns = max(0, round(float(t) * 1e9))
        kin = cmd.kinematics
        if kin is not None:
            self._write(
                "/joint_states",
                ns,
                {
                    "header": {
                        "stamp": {"sec": ns // 1_000_000_000, "nanosec": ns % 1_000_000_000},
                        "frame_id": "base",
                    },
                    "name": self._joint_names,
                    "position": _nums(kin.q),
                    "velocity": _nums(kin.qd),
                    "effort": [],
                },
            )
        nominal = cmd.nominal
        self._write(
            "/hrcsafe/command",
            ns,
            {
                "t": float(t),
                "mode": str(cmd.mode),
                "reason": str(cmd.reason),
                "qdd": _nums(cmd.qdd),
                "nominal": {"kind": type(nominal).__name__, "values": _nums(nominal[0])},
                "cycle_us": _num(float(cmd.cycle_us)),
            },
        )
        self._write(
            "/hrcsafe/human",
            ns,
            {
                "t": float(t),
                "stamp": _num(float(human.stamp)),
                "valid": bool(human.valid),
                "reason": str(human.reason),
                "joint_names": self._human_joint_names(human.positions.shape[0]),
                **{
                    key: [_nums(p) for p in np.asarray(getattr(human, key))] for key in HUMAN_ARRAYS
                },
                "joint_valid": [bool(v) for v in np.asarray(human.joint_valid)],
                "inflation": [] if human.inflation is None else _nums(human.inflation),
            },
        )
        rows = cmd.rows[0] if cmd.rows else None
        if rows is not None:
            self._write(
                "/hrcsafe/barriers",
                ns,
                {
                    "t": float(t),
                    "names": list(rows.names),
                    "link": [int(x) for x in rows.links],
                    "human_capsule": [int(x) for x in rows.human_capsule],
                    "h": _nums(rows.h),
                    "hd": _nums(rows.hd),
                    "distance": _nums(rows.distance),
                    "ds": _num(float(rows.ds)),
                },
            )
        if t >= self._next_scene and kin is not None:
            self._next_scene = float(t) + self.scene_period
            self._write(
                "/hrcsafe/scene", ns, self._scene(ns, kin.capsule_a, kin.capsule_b, human, rows)
            )

    def _human_joint_names(self, n: int) -> list[str]:
        names = list(self.skeleton.joint_names)
        people = max(1, n // len(names))
        if people == 1:
            return names
        return [f"{k}:{name}" for k in range(people) for name in names]

    def _scene(
        self, ns: int, ra: FloatArray, rb: FloatArray, human: HumanState, rows: Any
    ) -> dict[str, Any]:
        stamp = _time(ns)
        cyl, sph = capsule_primitives(ra, rb, self.robot.capsules.radius, _ROBOT_COLOR)
        entities = [self._entity("robot", stamp, cyl, sph, [])]
        if human.valid:
            prox, dist, radius = self.skeleton.stacked_capsules(human.positions.shape[0])
            grown = inflated_radii(radius, prox, dist, human)
            ok = human.joint_valid[prox] & human.joint_valid[dist]
            p = np.asarray(human.positions, dtype=float)
            a, b = p[prox[ok]], p[dist[ok]]
            cyl, sph = capsule_primitives(a, b, radius[ok], _HUMAN_COLOR)
            inflated = grown[ok] > radius[ok] + 1e-12
            if inflated.any():
                c2, s2 = capsule_primitives(
                    a[inflated], b[inflated], grown[ok][inflated], _INFLATED_COLOR
                )
                cyl, sph = cyl + c2, sph + s2
            lines = []
            if rows is not None and rows.n:
                k = int(np.argmin(rows.distance))
                pts = [rows.control_point[k], rows.human_point[k]]
                if all(np.isfinite(q).all() for q in pts):
                    lines.append(
                        {
                            "type": 0,
                            "pose": _ORIGIN,
                            "thickness": 3.0,
                            "scale_invariant": True,
                            "points": [_xyz(q) for q in pts],
                            "color": _PAIR_COLOR,
                            "colors": [],
                            "indices": [],
                        }
                    )
            entities.append(self._entity("human", stamp, cyl, sph, lines))
        return {"deletions": [], "entities": entities}

    @staticmethod
    def _entity(
        name: str,
        stamp: dict[str, int],
        cylinders: list[dict[str, Any]],
        spheres: list[dict[str, Any]],
        lines: list[dict[str, Any]],
    ) -> dict[str, Any]:
        return {
            "timestamp": stamp,
            "frame_id": "base",
            "id": name,
            "lifetime": {"sec": 0, "nsec": 0},
            "frame_locked": False,
            "metadata": [],
            "arrows": [],
            "cubes": [],
            "spheres": spheres,
            "cylinders": cylinders,
            "lines": lines,
            "triangles": [],
            "texts": [],
            "models": [],
        }

    # ------------------------------------------------------------------ closing

    def close(self) -> None:
        """Finish the file (its summary and index); idempotent."""
        if self._closed:
            return
        self._closed = True
        try:
            self._writer.finish()
        finally:
            self._file.close()
