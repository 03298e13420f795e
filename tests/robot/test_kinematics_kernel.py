"""The kinematics kernel against Pinocchio's own accessors."""

from __future__ import annotations

import numpy as np
import pinocchio as pin
import pytest

from assertions import assert_close
from hrcsafe.robot.model import RobotModel


def _reference_kinematics(robot: RobotModel, q: np.ndarray, qd: np.ndarray) -> dict:
    """The kinematics through Pinocchio's accessors (the implementation before the kernel)."""
    m, d = robot.model, robot.data
    pin.forwardKinematics(m, d, q, qd, np.zeros(robot.nv))
    pin.computeJointJacobians(m, d, q)
    pin.updateFramePlacement(m, d, robot._ee_id)
    ids = [int(j) for j in robot.capsules.joint_ids]
    R = np.stack([d.oMi[j].rotation for j in ids])
    o = np.stack([d.oMi[j].translation for j in ids])
    vl = np.stack([d.v[j].vector for j in ids])
    al = np.stack([d.a[j].vector for j in ids])
    w = np.einsum("kij,kj->ki", R, vl[:, 3:])
    v = np.einsum("kij,kj->ki", R, vl[:, :3])
    frame = pin.ReferenceFrame.LOCAL_WORLD_ALIGNED
    return {
        "capsule_a": np.einsum("kij,kj->ki", R, robot.capsules.a_local) + o,
        "capsule_b": np.einsum("kij,kj->ki", R, robot.capsules.b_local) + o,
        "link_origin": o,
        "link_omega": w,
        "link_velocity": v,
        "link_drift_origin": np.einsum("kij,kj->ki", R, al[:, :3]) + np.cross(w, v),
        "link_drift_alpha": np.einsum("kij,kj->ki", R, al[:, 3:]),
        "link_jacobian": np.where(robot.chain_mask[:, None, :], np.asarray(d.J)[None], 0.0),
        "ee_position": np.array(d.oMf[robot._ee_id].translation),
        "ee_rotation": np.array(d.oMf[robot._ee_id].rotation),
        "ee_jacobian": np.array(pin.getFrameJacobian(m, d, robot._ee_id, frame)),
        "ee_drift": np.array(pin.getFrameClassicalAcceleration(m, d, robot._ee_id, frame).vector),
    }


@pytest.mark.parametrize("name", ["ur5", "panda"])
def test_kinematics_match_pinocchio_accessors(name: str, request) -> None:
    robot: RobotModel = request.getfixturevalue(name)
    rng = np.random.default_rng(2)
    for _ in range(20):
        q, qd = rng.uniform(-2, 2, robot.nv), rng.uniform(-2, 2, robot.nv)
        kin = robot.kinematics(q, qd)
        for key, want in _reference_kinematics(robot, q, qd).items():
            assert_close(getattr(kin, key), want)
        a, b = robot.capsules_at(q)
        assert_close(a, kin.capsule_a)
        assert_close(b, kin.capsule_b)
    many = robot.capsules_at_many(np.stack([q, qd]))
    assert_close(many[0][0], robot.capsules_at(q)[0])
    assert_close(many[1][1], robot.capsules_at(qd)[1])


def test_copied_and_unpickled_models_read_their_own_pinocchio_data(ur5: RobotModel) -> None:
    """The kinematics kernel reads Pinocchio's memory directly: copies must not read the
    original's."""
    import copy
    import pickle

    q, qd = np.linspace(-1, 1, 6), np.linspace(0.1, 0.6, 6)
    for other in (pickle.loads(pickle.dumps(ur5)), copy.deepcopy(ur5)):
        ur5.kinematics(-q, qd)  # the original elsewhere
        got = other.kinematics(q, qd)
        for key, want in _reference_kinematics(other, q, qd).items():
            assert_close(getattr(got, key), want)


@pytest.mark.parametrize("name", ["ur5", "panda"])
def test_the_zero_copy_views_hold_and_the_copying_path_agrees(name: str, request) -> None:
    """The kernel reads Pinocchio's joint placements, velocities and accelerations straight
    from its memory (about 7x faster than the accessors, docs/performance.md); the layout it
    assumes is checked against the accessors when a model is loaded.  Guard: the check passes
    with the installed Pinocchio, and the copying fallback (used when it does not) gives the
    same numbers."""
    from hrcsafe.robot.model import _PinocchioViews

    robot: RobotModel = request.getfixturevalue(name)
    assert robot._views.zero_copy, "Pinocchio's memory layout changed: the kernel copies now"
    copying = RobotModel(robot.model, robot.capsules, robot.ee_frame, robot.name)
    views = copying._views
    views._placements = views._velocities = views._accelerations = None
    views.zero_copy = False
    assert isinstance(views, _PinocchioViews)
    rng = np.random.default_rng(7)
    for _ in range(10):
        q, qd = rng.uniform(-2, 2, robot.nv), rng.uniform(-2, 2, robot.nv)
        fast, slow = robot.kinematics(q, qd), copying.kinematics(q, qd)
        for key in fast._fields:
            np.testing.assert_array_equal(getattr(fast, key), getattr(slow, key))
        np.testing.assert_array_equal(robot.capsules_at(q)[0], copying.capsules_at(q)[0])
