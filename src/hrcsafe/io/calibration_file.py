"""A cell's calibration as a JSON document: camera transforms and covariances, bone reference.

The :class:`~hrcsafe.runtime.estimator.Calibration` the estimator is built from (paper
Sections 6.1, 6.3), written once by the set-up of a cell and read by every run of it (and
stored in an MCAP log, so that :func:`hrcsafe.io.mcap_replay.replay` rebuilds the very
estimator of the run).  The document::

    {
      "format": "hrcsafe.calibration", "version": 1,
      "joint_names": ["pelvis", ...],              # the skeleton's, in its order
      "cameras": {
        "main": {
          "translation": [x, y, z],                # camera origin in the robot base frame [m]
          "quaternion": [w, x, y, z],              # camera -> base rotation (unit)
          "rotation": [[..], [..], [..]],          # its matrix (optional; exact on reading)
          "position_var": [vx, vy, vz],            # [m^2], camera axes
          "quaternion_var": [vw, vx, vy, vz]
        }, ...
      },
      "bone_lengths": [null, 0.21, ...],           # [m] per joint (null: root, unmeasured)
      "tracked": [true, ...],                      # joints seen during the set-up
      "body": [true, ...] or null                  # joints the person has (null: all)
    }

Every value is checked on reading (:func:`calibration_from_dict`): a bad one (an unknown key
included) is a :class:`~hrcsafe.errors.ConfigError` that names its key (``cameras.main.
quaternion``, ``bone_lengths[4]``) and says what would be valid.  Floats
are written in their shortest round-trip form, so a document read back gives the same
calibration bit for bit.
"""

from __future__ import annotations

import json
import math
from pathlib import Path
from typing import Any

import numpy as np

from hrcsafe.config import MAX_SETTINGS_FILE_BYTES, from_table, read_limited
from hrcsafe.errors import ConfigError, GeometryError, OutputError
from hrcsafe.geometry.transforms import RigidTransform, quat_to_matrix
from hrcsafe.human.bones import BoneReference
from hrcsafe.human.skeleton import Skeleton
from hrcsafe.runtime.estimator import Calibration
from hrcsafe.tracking.settings import FusionCamera

FORMAT = "hrcsafe.calibration"
VERSION = 1

#: How far from 1 a written quaternion's norm may be (it is normalised on reading).
QUATERNION_NORM_TOL = 1e-6
#: Largest calibration file read [bytes] (one of 16 cameras is a few kB).
MAX_CALIBRATION_FILE_BYTES = MAX_SETTINGS_FILE_BYTES


def calibration_to_dict(calibration: Calibration, skeleton: Skeleton) -> dict[str, Any]:
    """``calibration`` as the JSON document of the module docstring."""
    cams: dict[str, Any] = {}
    for cid, cam in calibration.cameras.items():
        tf = cam.transform
        cams[str(cid)] = {
            "translation": [float(x) for x in tf.translation],
            "quaternion": [float(x) for x in tf.quaternion],
            # the rotation matrix too: the quaternion alone does not give it back bit for bit
            "rotation": [[float(x) for x in row] for row in tf.rotation],
            "position_var": [float(x) for x in cam.position_var],
            "quaternion_var": [float(x) for x in cam.quaternion_var],
        }
    lengths = [float(x) if math.isfinite(x) else None for x in calibration.bones.lengths]
    body = calibration.body
    return {
        "format": FORMAT,
        "version": VERSION,
        "joint_names": list(skeleton.joint_names),
        "cameras": cams,
        "bone_lengths": lengths,
        "tracked": [bool(x) for x in calibration.tracked],
        "body": None if body is None else [bool(x) for x in body],
    }


#: The keys of a document, and of one of its cameras.
DOCUMENT_KEYS = ("format", "version", "joint_names", "cameras", "bone_lengths", "tracked", "body")
CAMERA_KEYS = ("translation", "quaternion", "rotation", "position_var", "quaternion_var")


def _is_real(x: Any) -> bool:
    """A JSON number (not a boolean) that is finite as a float."""
    if isinstance(x, bool) or not isinstance(x, (int, float)):
        return False
    try:
        return math.isfinite(float(x))
    except OverflowError:  # an integer beyond the float range
        return False


def _numbers(value: Any, key: str, n: int) -> np.ndarray:
    """``value`` as ``n`` finite floats, or a :class:`ConfigError` naming ``key``."""
    if not (isinstance(value, list) and len(value) == n and all(_is_real(x) for x in value)):
        raise ConfigError(key, value, f"a list of {n} finite numbers")
    return np.array(value, dtype=float)


def _flags(doc: dict[str, Any], key: str, n: int) -> np.ndarray:
    v = doc.get(key)
    if not (isinstance(v, list) and len(v) == n and all(isinstance(x, bool) for x in v)):
        raise ConfigError(key, v, f"a list of {n} booleans (one per joint)")
    return np.array(v, dtype=bool)


def _known_keys(doc: dict[str, Any], where: str, keys: tuple[str, ...]) -> None:
    for k in doc:
        if k not in keys:
            name = f"{where}.{k}" if where else str(k)
            raise ConfigError(name, doc[k], f"one of the keys {', '.join(keys)}")


def _camera(cid: str, doc: Any) -> FusionCamera:
    where = f"cameras.{cid}"
    if not isinstance(doc, dict):
        raise ConfigError(where, doc, "a table with translation, quaternion and variances")
    _known_keys(doc, where, CAMERA_KEYS)
    t = _numbers(doc.get("translation"), f"{where}.translation", 3)
    if np.abs(t).max() > 100.0:
        raise ConfigError(f"{where}.translation", t.tolist(), "a position within 100 m [m]")
    q = _numbers(doc.get("quaternion"), f"{where}.quaternion", 4)
    # (components beyond 2 are no unit quaternion: refused before a norm could overflow)
    norm = float(np.linalg.norm(q)) if np.abs(q).max() <= 2.0 else math.inf
    if abs(norm - 1.0) > QUATERNION_NORM_TOL:
        raise ConfigError(f"{where}.quaternion", q.tolist(), "a unit quaternion (w, x, y, z)")
    R = quat_to_matrix(q / norm)
    if "rotation" in doc:
        rows = doc["rotation"]
        if not (isinstance(rows, list) and len(rows) == 3):
            raise ConfigError(f"{where}.rotation", rows, "3 rows of 3 finite numbers")
        Rm = np.stack([_numbers(r, f"{where}.rotation", 3) for r in rows])
        if not np.allclose(Rm, R, atol=1e-6):
            raise ConfigError(
                f"{where}.rotation", Rm.tolist(), "the rotation matrix of the quaternion"
            )
        R = Rm
    try:
        transform = RigidTransform(R, t)
    except GeometryError as exc:
        raise ConfigError(f"{where}.rotation", R.tolist(), str(exc)) from exc
    # numbers first (an integer beyond the float range is refused here), then their ranges
    table = {
        k: _numbers(doc[k], f"{where}.{k}", n).tolist()
        for k, n in (("position_var", 3), ("quaternion_var", 4))
        if k in doc
    }
    base = from_table(FusionCamera, table, where)
    return base.replace(transform=transform)


def calibration_from_dict(doc: Any, skeleton: Skeleton) -> Calibration:
    """The :class:`Calibration` of a document (module docstring), every value checked.

    Raises
    ------
    ConfigError
        Naming the first bad key: another format or version, joint names that are not the
        skeleton's, a camera without a valid transform or variances, a non-positive bone
        length, flags that are not one boolean per joint.
    """
    if not isinstance(doc, dict):
        raise ConfigError("calibration", type(doc).__name__, "a JSON object")
    if doc.get("format") != FORMAT:
        raise ConfigError("format", doc.get("format"), repr(FORMAT))
    version = doc.get("version")
    if type(version) is not int or version != VERSION:  # true == 1 in Python: not here
        raise ConfigError("version", version, f"{VERSION} (the version this package reads)")
    _known_keys(doc, "", DOCUMENT_KEYS)
    names = list(skeleton.joint_names)
    if doc.get("joint_names") != names:
        raise ConfigError("joint_names", doc.get("joint_names"), f"the skeleton's: {names}")
    cams = doc.get("cameras")
    if not (isinstance(cams, dict) and cams):
        raise ConfigError("cameras", cams, "a table of at least one camera id")
    for cid in cams:
        if not (isinstance(cid, str) and cid.strip()):
            raise ConfigError("cameras", cid, "non-empty camera ids")
    cameras = {cid: _camera(cid, c) for cid, c in cams.items()}
    J = len(names)
    raw = doc.get("bone_lengths")
    if not (isinstance(raw, list) and len(raw) == J):
        raise ConfigError("bone_lengths", raw, f"a list of {J} lengths [m] or null")
    lengths = np.full(J, np.nan)
    for j, x in enumerate(raw):
        if x is None:
            continue
        if not (_is_real(x) and 0.0 < x < 2.0):
            raise ConfigError(f"bone_lengths[{j}]", x, "a length in (0, 2) m or null")
        lengths[j] = float(x)
    try:
        bones = BoneReference(lengths, skeleton)
    except GeometryError as exc:
        raise ConfigError("bone_lengths", raw, str(exc)) from exc
    tracked = _flags(doc, "tracked", J)
    body = None if doc.get("body") is None else _flags(doc, "body", J)
    return Calibration(cameras, bones, tracked, body)


def write_calibration(path: str | Path, calibration: Calibration, skeleton: Skeleton) -> None:
    """Write ``calibration`` to ``path`` (JSON, module docstring)."""
    text = json.dumps(calibration_to_dict(calibration, skeleton), indent=2, allow_nan=False)
    try:
        Path(path).write_text(text + "\n", encoding="utf-8")
    except OSError as exc:
        raise OutputError(str(path), exc.strerror or str(exc)) from exc


def read_calibration(path: str | Path, skeleton: Skeleton) -> Calibration:
    """The calibration written by :func:`write_calibration` (every value checked).

    Raises
    ------
    ConfigError
        The file cannot be read (key ``calibration file``; larger than
        :data:`MAX_CALIBRATION_FILE_BYTES` included), is not a JSON document, or has a bad
        value (:func:`calibration_from_dict`).
    """
    try:
        text = read_limited(path, MAX_CALIBRATION_FILE_BYTES).decode("utf-8")
    except OSError as exc:
        raise ConfigError("calibration file", str(path), f"a readable file ({exc})") from exc
    except UnicodeDecodeError as exc:
        raise ConfigError("calibration file", str(path), f"a UTF-8 text file ({exc})") from exc
    try:
        doc = json.loads(text)
    except (ValueError, RecursionError) as exc:
        raise ConfigError("calibration file", str(path), f"a JSON document ({exc})") from exc
    return calibration_from_dict(doc, skeleton)
