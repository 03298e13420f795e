"""Robot model: capsules, point Jacobians and drifts against finite differences."""

from __future__ import annotations

import numpy as np
import pytest

from hrcsafe.errors import RobotModelError, UnreachableTargetError
from hrcsafe.robot.model import RobotModel, available_robots


def _points_fixed_on_links(model: RobotModel, q: np.ndarray, frac: float) -> np.ndarray:
    a, b = model.capsules_at(q)
    return (1 - frac) * a + frac * b


@pytest.mark.parametrize("name", ["ur5", "panda"])
def test_point_jacobian_and_drift_match_finite_differences(name: str, request) -> None:
    model: RobotModel = request.getfixturevalue(name)
    rng = np.random.default_rng(1)
    for _ in range(5):
        q = rng.uniform(-1.5, 1.5, model.nv)
        q = np.clip(q, model.q_lower + 0.1, model.q_upper - 0.1)
        qd = rng.uniform(-1.0, 1.0, model.nv)
        qdd = rng.uniform(-2.0, 2.0, model.nv)
        frac = rng.uniform()
        kin = model.kinematics(q, qd)
        pts = (1 - frac) * kin.capsule_a + frac * kin.capsule_b
        J = kin.point_jacobians(pts)
        # velocity along q(t) = q + qd t
        h = 1e-6
        v_fd = (
            _points_fixed_on_links(model, q + h * qd, frac)
            - _points_fixed_on_links(model, q - h * qd, frac)
        ) / (2 * h)
        np.testing.assert_allclose(np.einsum("kij,j->ki", J, qd), v_fd, atol=1e-7)
        np.testing.assert_allclose(kin.point_velocities(pts), v_fd, atol=1e-7)
        # acceleration along q(t) = q + qd t + qdd t^2 / 2: J qdd + Jdot qd
        h = 1e-4

        def p(t: float, q=q, qd=qd, qdd=qdd, frac=frac) -> np.ndarray:
            return _points_fixed_on_links(model, q + qd * t + 0.5 * qdd * t * t, frac)

        a_fd = (p(h) - 2 * p(0.0) + p(-h)) / h**2
        a = np.einsum("kij,j->ki", J, qdd) + kin.point_drifts(pts)
        np.testing.assert_allclose(a, a_fd, atol=2e-5)


def test_jacobian_columns_only_over_the_links_chain(ur5: RobotModel) -> None:
    rng = np.random.default_rng(2)
    kin = ur5.kinematics(rng.uniform(-1, 1, 6), rng.uniform(-1, 1, 6))
    J = kin.point_jacobians(kin.capsule_b)
    for i in range(6):
        # capsule i hangs on joint i+1: J_{p,i} is 3 x (i+1), the rest is zero
        assert np.all(J[i, :, i + 1 :] == 0.0)
        assert np.linalg.norm(J[i, :, : i + 1]) > 0


def test_end_effector_jacobian_and_drift(ur5: RobotModel) -> None:
    rng = np.random.default_rng(3)
    q, qd, qdd = rng.uniform(-1, 1, 6), rng.uniform(-1, 1, 6), rng.uniform(-1, 1, 6)
    kin = ur5.kinematics(q, qd)
    h = 1e-6
    p_fd = (ur5.ee_pose(q + h * qd).translation - ur5.ee_pose(q - h * qd).translation) / (2 * h)
    np.testing.assert_allclose(kin.ee_velocity()[:3], p_fd, atol=1e-7)
    h = 1e-4

    def pos(t: float) -> np.ndarray:
        return ur5.ee_pose(q + qd * t + 0.5 * qdd * t * t).translation

    a_fd = (pos(h) - 2 * pos(0) + pos(-h)) / h**2
    np.testing.assert_allclose(kin.ee_jacobian[:3] @ qdd + kin.ee_drift[:3], a_fd, atol=2e-5)
    # angular velocity: R(t) = R0 exp(...); compare via finite difference of R
    R1, R0 = ur5.ee_pose(q + h * qd).rotation, ur5.ee_pose(q - h * qd).rotation
    W = (R1 - R0) / (2 * h) @ kin.ee_rotation.T
    np.testing.assert_allclose([W[2, 1], W[0, 2], W[1, 0]], kin.ee_velocity()[3:], atol=1e-6)


def test_inverse_kinematics_round_trip_and_unreachable(ur5: RobotModel) -> None:
    q = np.array([0.3, -1.6, 1.5, -1.4, -1.57, 0.2])
    pose = ur5.ee_pose(q)
    sol = ur5.inverse_kinematics(pose.translation, pose.rotation, q + 0.1)
    np.testing.assert_allclose(ur5.ee_pose(sol).translation, pose.translation, atol=1e-4)
    with pytest.raises(UnreachableTargetError, match="out of reach"):
        ur5.inverse_kinematics([2.0, 0.0, 0.3], pose.rotation, q)


def test_unknown_robot_and_bad_capsule_files(tmp_path) -> None:
    assert {"ur5", "panda"} <= set(available_robots())
    with pytest.raises(RobotModelError, match="no packaged capsule file"):
        RobotModel.load("no_such_robot")
    with pytest.raises(RobotModelError, match="does not exist"):
        RobotModel.load("ur5", tmp_path / "missing.toml")
    bad = tmp_path / "bad.toml"
    head = 'end_effector_frame = "tool0"\n[[capsules]]\n'
    bad.write_text(head + 'joint = "nope"\na=[0,0,0]\nb=[0,0,1]\nradius=0.1\n')
    with pytest.raises(RobotModelError, match="joint 'nope'"):
        RobotModel.load("ur5", bad)
    bad.write_text(head + 'joint = "elbow_joint"\na=[0,0]\nb=[0,0,1]\nradius=0.1\n')
    with pytest.raises(RobotModelError, match=r"capsules\[0\]\.a"):
        RobotModel.load("ur5", bad)
    bad.write_text(head + 'joint = "elbow_joint"\na=[0,0,0]\nb=[0,0,1]\nradius=-0.1\n')
    with pytest.raises(Exception, match="radius"):
        RobotModel.load("ur5", bad)
    nope = head.replace("tool0", "nope")
    bad.write_text(nope + 'joint = "elbow_joint"\na=[0,0,0]\nb=[0,0,1]\nradius=0.1\n')
    with pytest.raises(RobotModelError, match="no frame 'nope'"):
        RobotModel.load("ur5", bad)
    bad.write_text("this is = not toml [")
    with pytest.raises(RobotModelError, match="TOML"):
        RobotModel.load("ur5", bad)
    good = 'joint = "elbow_joint"\na=[0,0,0]\nb=[0,0,1]\nradius=0.1\n'
    for body, key in (
        (good + 'barrier = "false"\n', r"capsules\[0\]\.barrier"),  # not read as true
        (good.replace("radius=0.1", "radius=1e6"), r"capsules\[0\]\.radius"),
        (good + "barrier = false\n", "at least one capsule with a barrier"),
        (good + "colour = 1\n", r"capsules\[0\]\.colour"),
        (good.replace("a=[0,0,0]", 'a=[0,"0",0]'), r"capsules\[0\]\.a"),
    ):
        bad.write_text(head + body)
        with pytest.raises(RobotModelError, match=key):
            RobotModel.load("ur5", bad)
    bad.write_bytes(b"\xff\xfe\x00binary")
    with pytest.raises(RobotModelError, match="cannot read"):
        RobotModel.load("ur5", bad)


def test_any_urdf_with_a_capsule_file(tmp_path) -> None:
    """The UR5 read from its URDF path gives the same kinematics as the packaged loader."""
    import example_robot_data as erd

    from hrcsafe.robot.model import RobotModel as RM

    urdf = erd.load("ur5").urdf
    from importlib import resources

    caps = tmp_path / "ur5_caps.toml"
    caps.write_text(resources.files("hrcsafe.robot").joinpath("data/ur5.toml").read_text())
    a = RM.from_urdf(urdf, caps)
    b = RM.load("ur5")
    q = np.array([0.1, -1.2, 1.3, -0.4, 0.5, 0.6])
    ka, kb = a.kinematics(q, q), b.kinematics(q, q)
    np.testing.assert_allclose(ka.capsule_a, kb.capsule_a, atol=1e-12)
    np.testing.assert_allclose(ka.ee_jacobian, kb.ee_jacobian, atol=1e-12)
    with pytest.raises(RobotModelError, match="URDF"):
        RM.from_urdf(tmp_path / "none.urdf", caps)
    bad = tmp_path / "bad.urdf"
    bad.write_text("<robot name='x'><link name=")
    with pytest.raises(RobotModelError, match="cannot read URDF"):
        RM.from_urdf(bad, caps)


def _speed_ratio_worst(model: RobotModel, rng: np.random.Generator, n: int) -> np.ndarray:
    """Over random poses within the limits and single-joint motions: the largest speed of each
    capsule's axis end points per unit joint speed ``(capsules, nv)``."""
    worst = np.zeros((model.capsules.n, model.nv))
    for _ in range(n):
        q = rng.uniform(model.q_lower, model.q_upper)
        for k in range(model.nv):
            qd = np.zeros(model.nv)
            qd[k] = 1.0
            kin = model.kinematics(q, qd)
            for pts in (kin.capsule_a, kin.capsule_b):
                v = np.linalg.norm(kin.point_velocities(pts), axis=1)
                worst[:, k] = np.maximum(worst[:, k], v)
    return worst


@pytest.mark.parametrize("name", ["ur5", "panda"])
def test_the_lever_bound_bounds_every_point_speed_in_every_pose(name: str, request) -> None:
    """``lever_bound`` against sampling: no pose within the limits moves a capsule's axis end
    point faster per unit joint speed, and a combined motion is bounded by the sum; zero where
    the joint does not move the capsule.  (A bound taken from the pose q = 0, as the braking
    check used, is not one: the UR5's tool point comes 0.997 m from its shoulder's axis,
    0.93 m from the base at q = 0.)"""
    model: RobotModel = request.getfixturevalue(name)
    L = model.lever_bound
    np.testing.assert_array_equal(L > 0.0, model.chain_mask)
    rng = np.random.default_rng(8)
    worst = _speed_ratio_worst(model, rng, 300)
    assert np.all(worst <= L + 1e-12)
    for _ in range(200):
        q = rng.uniform(model.q_lower, model.q_upper)
        qd = rng.uniform(-2.0, 2.0, model.nv)
        kin = model.kinematics(q, qd)
        bound = L @ np.abs(qd)
        for pts in (kin.capsule_a, kin.capsule_b):
            assert np.all(np.linalg.norm(kin.point_velocities(pts), axis=1) <= bound + 1e-12)
    if name == "ur5":
        a, b = model.capsules_at(np.zeros(model.nq))
        at_zero = float(np.linalg.norm(np.concatenate([a, b]), axis=1).max())
        assert worst[:, 1].max() > at_zero + 0.05


def test_the_lever_bound_of_a_prismatic_joint(tmp_path) -> None:
    """A base rotation carrying a 0.5 m prismatic stroke: the stroke adds its travel to the
    lever of the rotation, and moves every point at the joint's own speed."""
    urdf = tmp_path / "rp.urdf"
    urdf.write_text(
        """<robot name="rp">
  <link name="base"/><link name="l1"/><link name="l2"/><link name="tool"/>
  <joint name="j1" type="revolute"><parent link="base"/><child link="l1"/>
    <origin xyz="0 0 0.1"/><axis xyz="0 0 1"/>
    <limit lower="-3" upper="3" effort="10" velocity="2"/></joint>
  <joint name="j2" type="prismatic"><parent link="l1"/><child link="l2"/>
    <origin xyz="0.3 0 0"/><axis xyz="1 0 0"/>
    <limit lower="0" upper="0.5" effort="10" velocity="1"/></joint>
  <joint name="t" type="fixed"><parent link="l2"/><child link="tool"/>
    <origin xyz="0.2 0 0"/></joint>
</robot>"""
    )
    caps = tmp_path / "rp.toml"
    caps.write_text(
        """robot = "rp"
end_effector_frame = "tool"

[[capsules]]
name = "arm"
joint = "j2"
a = [0.0, 0.0, 0.0]
b = [0.2, 0.0, 0.0]
radius = 0.05
barrier = true
"""
    )
    model = RobotModel.from_urdf(urdf, caps)
    np.testing.assert_allclose(model.lever_bound, [[0.2 + 0.5 + 0.3, 1.0]], rtol=0, atol=1e-12)
    worst = _speed_ratio_worst(model, np.random.default_rng(9), 100)
    assert np.all(worst <= model.lever_bound + 1e-12)
    np.testing.assert_allclose(worst[0, 1], 1.0, rtol=0, atol=1e-12)
    assert worst[0, 0] > 0.9  # the stroke out: 0.3 + 0.5 + 0.2 m from the axis
    # the reach: the first joint's 0.1 m, then 0.3 + 0.5 + 0.2 m, and the radius
    np.testing.assert_allclose(model.reach_bound, [0.1 + 1.0 + 0.05], rtol=0, atol=1e-12)


@pytest.mark.parametrize("name", ["ur5", "panda"])
def test_the_reach_bound_bounds_every_capsule_in_every_pose(name: str, request) -> None:
    """``reach_bound`` against sampling: no capsule point (radius included) of any pose within
    the limits is farther from the base's origin, and the bound is not loose by much."""
    model: RobotModel = request.getfixturevalue(name)
    rng = np.random.default_rng(10)
    far = np.zeros(model.capsules.n)
    for _ in range(2000):
        a, b = model.capsules_at(rng.uniform(model.q_lower, model.q_upper))
        ends = np.maximum(np.linalg.norm(a, axis=1), np.linalg.norm(b, axis=1))
        far = np.maximum(far, ends + model.capsules.radius)
    assert np.all(far <= model.reach_bound + 1e-12)
    # a triangle inequality along the chain: loose where offsets are perpendicular (UR5 0.31 m)
    assert np.all(model.reach_bound <= far + 0.35)
