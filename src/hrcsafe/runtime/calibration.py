"""The set-up of a cell (paper Sections 6.1, 6.3): cameras to the robot, the bone reference.

While the operator stands still in front of the cameras:

* every secondary camera's frame is related to the main camera's by minimising eq. 18 over the
  joint pairs both see (:func:`~hrcsafe.geometry.calibration.estimate_rigid_transform`);
* the main camera's pose in the robot frame comes from a marker on the table (eq. 20,
  :func:`~hrcsafe.geometry.calibration.camera_to_robot`);
* the Skeleton Bones reference lengths are the median bone lengths of the standing frames,
  seen through the calibrated main camera (the hidden-body-part rule bounds hidden joints by
  them; bones never seen count as unknown).

:func:`calibrate_cell` does this from recorded frames and the marker detection, whatever
produced them (the simulator's cameras, or a real cell's).
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence

import numpy as np

from hrcsafe.errors import CalibrationError
from hrcsafe.geometry.calibration import (
    CalibrationResult,
    camera_to_robot,
    estimate_rigid_transform,
)
from hrcsafe.geometry.transforms import RigidTransform
from hrcsafe.human.bones import BoneReference
from hrcsafe.human.skeleton import Skeleton
from hrcsafe.runtime.estimator import Calibration
from hrcsafe.tracking.frames import SkeletonFrame
from hrcsafe.tracking.settings import FusionCamera


def calibrate_cell(
    standing: Mapping[str, Sequence[SkeletonFrame]],
    main: str,
    marker_in_main: RigidTransform,
    marker_in_robot: RigidTransform,
    skeleton: Skeleton,
    variances: Mapping[str, tuple[tuple[float, float, float], tuple[float, float, float, float]]],
    body: np.ndarray | None = None,
) -> tuple[Calibration, dict[str, CalibrationResult]]:
    """The :class:`Calibration` of a cell from frames of the person standing still.

    Parameters
    ----------
    standing : Mapping[str, sequence of SkeletonFrame]
        Camera id -> its frames of the standing person (in capture order).
    main : str
        The main camera (:math:`K_A`): the one that sees the marker.
    marker_in_main, marker_in_robot : RigidTransform
        The marker's pose as the main camera detects it, and in the robot base frame (eq. 20).
    skeleton : Skeleton
        The tracked skeleton.
    variances : Mapping[str, (position_var, quaternion_var)]
        Each camera's measurement variances (camera frame; see
        :class:`~hrcsafe.tracking.settings.FusionCamera`).
    body : BoolArray, shape (J,), optional
        The joints the person's body has (the hidden-body-part rule bounds them when hidden;
        default: every joint).

    Returns
    -------
    calibration : Calibration
        Camera transforms and covariances, bone reference, joints seen.
    secondary : dict[str, CalibrationResult]
        Each non-main camera's eq. 18 result (transform to the main camera, residuals).

    Raises
    ------
    CalibrationError
        When a camera gave no frames, or eq. 18 has too few usable joint pairs.
    """
    main_frames = standing.get(main, ())
    if not main_frames:
        raise CalibrationError(f"the main camera {main!r} gave no frames of the standing person")
    main_to_robot = camera_to_robot(marker_in_main, marker_in_robot)
    transforms: dict[str, RigidTransform] = {main: main_to_robot}
    secondary: dict[str, CalibrationResult] = {}
    main_p = np.stack([f.positions for f in main_frames])
    main_v = np.stack([f.valid for f in main_frames])
    for cid, frames in standing.items():
        if cid == main:
            continue
        if not frames:
            raise CalibrationError(f"camera {cid!r} gave no frames of the standing person")
        n = min(len(frames), len(main_frames))
        sec_p = np.stack([f.positions for f in frames[:n]])
        sec_v = np.stack([f.valid for f in frames[:n]])
        cal = estimate_rigid_transform(sec_p, main_p[:n], valid=sec_v & main_v[:n])
        secondary[cid] = cal
        transforms[cid] = main_to_robot @ cal.transform
    robot_p = main_to_robot.apply(main_p)
    bones = BoneReference.from_standing(robot_p, main_v, skeleton, allow_unseen=True)
    tracked = np.asarray(main_v.any(axis=0), dtype=bool)
    cameras = {
        cid: FusionCamera(
            transform=transforms[cid],
            position_var=variances[cid][0],
            quaternion_var=variances[cid][1],
        )
        for cid in standing
    }
    if body is not None:
        body = np.asarray(body, dtype=bool)
        if body.shape != (skeleton.n_joints,):
            raise CalibrationError(
                f"body must be {skeleton.n_joints} booleans (one per joint), got {body.shape}"
            )
    return Calibration(cameras, bones, tracked, body), secondary
