"""The estimator keeps Skeleton Bones' reference lengths up to date (``BoneLengthTracker``): a
set-up that measured the upper arm wrong stops pulling the tracked arm off once the arm has
been tracked for a moment."""

from __future__ import annotations

import numpy as np

from hrcsafe.human.bones import BoneReference, bone_lengths
from hrcsafe.human.scripted import StandingHuman
from hrcsafe.human.skeleton import default_skeleton
from hrcsafe.robot.model import RobotModel
from hrcsafe.runtime.calibration import Calibration
from hrcsafe.runtime.estimator import HumanStateEstimator
from hrcsafe.runtime.settings import EstimatorSettings
from hrcsafe.tracking.frames import SkeletonFrame
from hrcsafe.tracking.settings import FusionCamera

SK = default_skeleton()


def test_a_wrong_set_up_bone_length_is_replaced_while_tracking() -> None:
    ur5 = RobotModel.load("ur5")
    rest = StandingHuman().positions + np.array([2.0, 0.0, 0.0])
    el, sh = SK.joint_index("r_elbow"), SK.joint_index("r_shoulder")
    true_ref = bone_lengths(rest)
    wrong = true_ref.copy()
    wrong[el] = 2.0 * true_ref[el]  # the set-up frame saw the elbow far off
    cal = Calibration({"cam": FusionCamera()}, BoneReference(wrong, SK), np.ones(SK.n_joints, bool))
    est = HumanStateEstimator(SK, ur5, cal, EstimatorSettings(), 0.1)
    rng = np.random.default_rng(0)
    quat = np.tile([1.0, 0.0, 0.0, 0.0], (SK.n_joints, 1))
    errors = []
    for k in range(90):  # 3 s of a 30 Hz camera, the person standing
        t = k / 30
        p = rest + rng.normal(0.0, 0.002, rest.shape)
        est.process(
            [SkeletonFrame("cam", t, p, quat, np.ones(SK.n_joints, bool), t + 0.03)], t + 0.03
        )
        s = est.estimate(t + 0.03, np.zeros(6))
        errors.append(float(np.linalg.norm(s.positions[el] - rest[el])))
    # at first Skeleton Bones pulls the elbow to the wrong length; at the end it does not
    assert max(errors[:5]) > 0.2
    assert max(errors[-30:]) < 0.02
    np.testing.assert_allclose(est.bone_lengths.reference.lengths[el], true_ref[el], atol=0.01)
    assert np.linalg.norm(rest[el] - rest[sh]) == true_ref[el]
