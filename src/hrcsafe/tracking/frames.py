"""Skeleton frames: what one RGB-D skeleton camera delivers (paper Section 6.1).

A frame is validated where it enters the package (:func:`validate_frame`): shapes, real
dtypes (converted to contiguous float64 by :func:`as_float64`), finite values of the valid
joints within :data:`MAX_CAMERA_RANGE_M` of the camera, unit quaternions, known camera.
Invalid joints may hold anything.
"""

from __future__ import annotations

import math
import numbers
from dataclasses import dataclass, replace

import numpy as np
from numpy.typing import NDArray

from hrcsafe.errors import SensorFrameError

FloatArray = NDArray[np.float64]
BoolArray = NDArray[np.bool_]

#: Largest accepted deviation of a valid joint's quaternion norm from 1.
QUATERNION_NORM_TOLERANCE = 1e-3
#: Largest coordinate [m] of a valid joint in its camera's frame (body-tracking RGB-D cameras
#: see people up to about 10 m away; anything beyond 20 m is a sensor or unit error).
MAX_CAMERA_RANGE_M = 20.0


@dataclass(frozen=True, eq=False)
class SkeletonFrame:
    """One skeleton measurement of one camera.

    Attributes
    ----------
    camera_id : str
        Name of the camera that produced the frame.
    stamp : float
        Capture time [s] on the common clock (not the arrival time).
    positions : FloatArray, shape (J, 3)
        Joint positions [m] in the camera's own frame.
    quaternions : FloatArray, shape (J, 4)
        Orientation (w, x, y, z) of the bone ending at each joint, camera frame.
    valid : BoolArray, shape (J,)
        Joints the camera saw in this frame (occluded joints are ``False``).
    arrival : float
        Time [s] the frame reached the tracker (``stamp`` plus latency); frames are processed in
        arrival order and may arrive out of capture order.
    body : int
        The person's body id (body-tracking cameras give each person an id; ``0`` for one
        person).  Ids are the same across cameras once the cell is set up (the simulated
        cameras and the ROS 2 bridge give the person's index).
    """

    camera_id: str
    stamp: float
    positions: FloatArray
    quaternions: FloatArray
    valid: BoolArray
    arrival: float = float("nan")
    body: int = 0


def as_float64(frame: SkeletonFrame) -> SkeletonFrame:
    """``frame`` with C-contiguous float64 positions and quaternions and a float stamp (itself
    when they already are); arrays of other real dtypes are converted, anything else raises
    :class:`SensorFrameError`."""
    p, q = frame.positions, frame.quaternions
    if (
        type(p) is np.ndarray
        and type(q) is np.ndarray
        and p.dtype == np.float64
        and q.dtype == np.float64
        and p.flags.c_contiguous
        and q.flags.c_contiguous
        and type(frame.stamp) is float
    ):
        return frame
    cid = frame.camera_id
    try:
        if not isinstance(frame.stamp, numbers.Real):  # float("0.1") would parse a string
            raise TypeError(type(frame.stamp).__name__)
        t = float(frame.stamp)
    except (TypeError, ValueError, OverflowError):
        raise SensorFrameError(
            f"frame from {cid!r} has a stamp that is not a number: {frame.stamp!r}", cid, math.nan
        ) from None
    arrays = []
    for name, a in (("positions", p), ("quaternions", q)):
        if not isinstance(a, np.ndarray) or a.dtype.kind not in "fiu":
            raise SensorFrameError(
                f"frame from {cid!r} at t={t:.3f}s: {name} must be a numpy array of real "
                f"numbers, got {getattr(a, 'dtype', type(a).__name__)}",
                cid,
                t,
            )
        arrays.append(np.ascontiguousarray(a, dtype=np.float64))
    return replace(frame, stamp=t, positions=arrays[0], quaternions=arrays[1])


def validate_frame(frame: SkeletonFrame, n_joints: int) -> SkeletonFrame:
    """Check a frame's shapes and values; raise :class:`SensorFrameError` naming the problem.

    Returns the frame unchanged (so that it can be used inline).
    """
    cid, t = frame.camera_id, frame.stamp
    if not np.isfinite(t):
        raise SensorFrameError(f"frame from {cid!r} has a non-finite timestamp {t!r}", cid, t)
    p, q, v = frame.positions, frame.quaternions, frame.valid
    if p.shape != (n_joints, 3) or q.shape != (n_joints, 4) or v.shape != (n_joints,):
        raise SensorFrameError(
            f"frame from {cid!r} at t={t:.3f}s has shapes positions {p.shape}, quaternions "
            f"{q.shape}, valid {v.shape}; expected ({n_joints}, 3), ({n_joints}, 4), ({n_joints},)",
            cid,
            t,
        )
    if not np.isfinite(p[v]).all():
        bad = np.flatnonzero(v & ~np.isfinite(p).all(axis=1))
        raise SensorFrameError(
            f"frame from {cid!r} at t={t:.3f}s has non-finite positions for valid joints "
            f"{bad.tolist()}; mark them invalid instead",
            cid,
            t,
        )
    if not (np.abs(p[v]) <= MAX_CAMERA_RANGE_M).all():
        bad = np.flatnonzero(v & ~(np.abs(p) <= MAX_CAMERA_RANGE_M).all(axis=1))
        raise SensorFrameError(
            f"frame from {cid!r} at t={t:.3f}s has valid joints {bad.tolist()} beyond "
            f"{MAX_CAMERA_RANGE_M} m of the camera (positions are in metres)",
            cid,
            t,
        )
    norms = np.linalg.norm(q[v], axis=1)
    if not (np.isfinite(norms).all() and (np.abs(norms - 1.0) <= QUATERNION_NORM_TOLERANCE).all()):
        raise SensorFrameError(
            f"frame from {cid!r} at t={t:.3f}s has non-unit quaternions (norms "
            f"{np.round(norms, 4).tolist()}); expected |q| = 1 within {QUATERNION_NORM_TOLERANCE}",
            cid,
            t,
        )
    return frame
