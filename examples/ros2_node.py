"""The hrcsafe safety runtime inside a minimal ROS 2 node (rclpy).

Not run in CI (it needs a ROS 2 installation); ``tests/runtime/test_ros2_example.py`` drives the
same classes with a stand-in node.  Run it on the robot's computer, next to a UR driver with a
``forward_velocity_controller`` (ros2_control) and a body-tracking camera node:

    python examples/ros2_node.py            # after sourcing ROS 2

Topics:

``/joint_states`` (``sensor_msgs/JointState``, in)
    The arm's joint positions [rad] and velocities [rad/s], in the robot model's joint order.
``/hrcsafe/skeleton`` (``geometry_msgs/PoseArray``, in)
    One camera frame: ``header.frame_id`` is the camera id, ``header.stamp`` the capture time,
    one pose per skeleton joint (``hrcsafe.human.skeleton`` order) in the camera's frame; a
    joint the camera did not see has a NaN position.
``/hrcsafe/nominal_velocity`` (``std_msgs/Float64MultiArray``, in)
    The planner's (or a teleoperation device's) joint velocities [rad/s]: the nominal command.
``/forward_velocity_controller/commands`` (``std_msgs/Float64MultiArray``, out)
    The safe joint velocities, :math:`\\dot q + \\ddot q\\,T` of the filter's acceleration.

The node waits for ``CALIBRATION_S`` of skeleton frames (the operator standing still) to
measure the Skeleton Bones reference, then runs the safety runtime at the filter's rate from a
ROS timer; until then, and whenever the tracker times out, the filter brakes.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from typing import Any

import numpy as np

from hrcsafe.control.barriers import barrier_from_settings
from hrcsafe.human.bones import BoneReference
from hrcsafe.human.skeleton import Skeleton, default_skeleton
from hrcsafe.robot.interface import JointState
from hrcsafe.robot.model import RobotModel
from hrcsafe.runtime import (
    Calibration,
    EstimatorSettings,
    HumanStateEstimator,
    JointVelocity,
    SafetyFilter,
    SafetyRuntime,
    Schedule,
)
from hrcsafe.settings import DEFAULT_LOOP, controller_settings
from hrcsafe.tracking.frames import SkeletonFrame
from hrcsafe.tracking.settings import FusionCamera

#: Standing-still time [s] whose frames give the bone reference.
CALIBRATION_S = 1.0


def stamp_s(stamp: Any) -> float:
    """A ``builtin_interfaces/Time`` in seconds."""
    return float(stamp.sec) + 1e-9 * float(stamp.nanosec)


class TopicSkeletonSource:
    """A :class:`~hrcsafe.tracking.sources.SkeletonSource` fed by ``PoseArray`` messages."""

    def __init__(self, skeleton: Skeleton, time_origin: Callable[[], float]) -> None:
        self.skeleton = skeleton
        self._origin = time_origin
        self._queue: list[SkeletonFrame] = []
        self.received: list[SkeletonFrame] = []

    def on_message(self, msg: Any, now_s: float) -> None:
        n = self.skeleton.n_joints
        if len(msg.poses) != n:
            return  # not this skeleton: dropped (the estimator would refuse it too)
        p = np.array([[q.position.x, q.position.y, q.position.z] for q in msg.poses], float)
        quat = np.array(
            [
                [q.orientation.w, q.orientation.x, q.orientation.y, q.orientation.z]
                for q in msg.poses
            ],
            float,
        )
        valid = np.isfinite(p).all(axis=1)
        quat[~valid] = (1.0, 0.0, 0.0, 0.0)
        t0 = self._origin()
        frame = SkeletonFrame(
            msg.header.frame_id, stamp_s(msg.header.stamp) - t0, p, quat, valid, now_s - t0
        )
        self._queue.append(frame)
        self.received.append(frame)

    def poll(self, t: float) -> list[SkeletonFrame]:
        out, self._queue = self._queue, []
        return out


class TopicRobot:
    """A :class:`~hrcsafe.robot.interface.Robot` on ``/joint_states`` and a velocity command
    topic: a command ``qdd`` is sent as the velocity target ``qd + qdd * period``."""

    def __init__(self, publisher: Any, msg_type: Any, nv: int, period: float) -> None:
        self.publisher = publisher
        self.msg_type = msg_type
        self.nv = nv
        self.period = period
        self._state: JointState | None = None

    def on_joint_state(self, msg: Any) -> None:
        q = np.asarray(msg.position, dtype=float)
        qd = np.asarray(msg.velocity, dtype=float)
        if q.shape == (self.nv,) and qd.shape == (self.nv,) and np.isfinite(q).all():
            self._state = JointState(q, qd)

    @property
    def ready(self) -> bool:
        return self._state is not None

    def state(self) -> JointState:
        if self._state is None:
            raise RuntimeError("no joint state received yet")
        return self._state

    def _send(self, qd: np.ndarray) -> None:
        msg = self.msg_type()
        msg.data = [float(v) for v in qd]
        self.publisher.publish(msg)

    def command(self, qdd: np.ndarray) -> None:
        self._send(self.state().qd + np.asarray(qdd, dtype=float) * self.period)

    def stop(self) -> None:
        self._send(np.zeros(self.nv))


class SafetyNode:
    """The safety runtime wired to ROS topics (module docstring).

    Parameters
    ----------
    node : rclpy.node.Node
        The node (anything with ``create_subscription``, ``create_publisher``,
        ``create_timer`` and ``get_clock``).
    msgs : Any
        The message classes: ``JointState``, ``PoseArray``, ``Float64MultiArray`` attributes.
    robot_name : str
        A robot with a capsule file (``ur5``...).
    cameras : dict, optional
        Camera id -> its :class:`FusionCamera` (transform to the robot base frame from the
        cell's calibration, eq. 20); default one camera ``"camera"`` at the base frame.
    """

    def __init__(
        self,
        node: Any,
        msgs: Any,
        robot_name: str = "ur5",
        cameras: dict[str, FusionCamera] | None = None,
    ) -> None:
        self.node = node
        self.settings = controller_settings("default")
        self.schedule = Schedule.of(DEFAULT_LOOP, self.settings)
        self.model = RobotModel.load(robot_name)
        self.skeleton = default_skeleton()
        self.cameras = cameras or {"camera": FusionCamera()}
        self._t0: float | None = None
        self.source = TopicSkeletonSource(self.skeleton, lambda: self._t0 or 0.0)
        pub = node.create_publisher(
            msgs.Float64MultiArray, "/forward_velocity_controller/commands", 10
        )
        self.robot = TopicRobot(pub, msgs.Float64MultiArray, self.model.nv, self.settings.period)
        self.nominal = JointVelocity(np.zeros(self.model.nv))
        node.create_subscription(msgs.JointState, "/joint_states", self.robot.on_joint_state, 10)
        node.create_subscription(msgs.PoseArray, "/hrcsafe/skeleton", self._on_skeleton, 10)
        node.create_subscription(
            msgs.Float64MultiArray, "/hrcsafe/nominal_velocity", self._on_nominal, 10
        )
        self.runtime: SafetyRuntime | None = None
        self._k = 0
        node.create_timer(self.settings.period, self._on_timer)

    def _now(self) -> float:
        return self.node.get_clock().now().nanoseconds * 1e-9

    def _on_skeleton(self, msg: Any) -> None:
        if self._t0 is None:
            self._t0 = self._now()
        self.source.on_message(msg, self._now())

    def _on_nominal(self, msg: Any) -> None:
        qd = np.asarray(msg.data, dtype=float)
        if qd.shape == (self.model.nv,) and np.isfinite(qd).all():
            self.nominal = JointVelocity(qd)
            if self.runtime is not None:
                self.runtime.set_nominal(self.nominal)

    def _start(self) -> None:
        """Build the runtime once the operator has stood still for CALIBRATION_S."""
        standing = [f for f in self.source.received if f.valid.all()]
        bones = BoneReference.from_standing(
            np.stack([f.positions for f in standing]), skeleton=self.skeleton
        )
        calibration = Calibration(self.cameras, bones, np.ones(self.skeleton.n_joints, bool))
        estimator = HumanStateEstimator(
            self.skeleton,
            self.model,
            calibration,
            EstimatorSettings(),
            self.settings.ds,
            [self.source],
        )
        barrier = barrier_from_settings(self.model, self.skeleton, self.settings)
        self.runtime = SafetyRuntime(
            self.robot,
            estimator,
            SafetyFilter(self.model, self.settings, [barrier]),
            self.nominal,
            self.schedule,
        )
        self._k = 0

    def _on_timer(self) -> None:
        if not self.robot.ready or self._t0 is None:
            return
        if self.runtime is None:
            if self._now() - self._t0 < CALIBRATION_S:
                return
            self._start()
        assert self.runtime is not None
        t = self._now() - self._t0
        # the runtime's step at this time; the timer fires every filter period
        self._k = max(self._k, math.floor(t / self.schedule.step_s))
        self._k -= self._k % self.schedule.filter_every
        self.runtime.tick(self._k)
        self._k += self.schedule.filter_every


def main() -> None:  # pragma: no cover - needs ROS 2
    from types import SimpleNamespace

    import rclpy
    from geometry_msgs.msg import PoseArray
    from sensor_msgs.msg import JointState as JointStateMsg
    from std_msgs.msg import Float64MultiArray

    msgs = SimpleNamespace(
        JointState=JointStateMsg, PoseArray=PoseArray, Float64MultiArray=Float64MultiArray
    )
    rclpy.init()
    node = rclpy.create_node("hrcsafe_safety")
    SafetyNode(node, msgs)
    try:
        rclpy.spin(node)
    finally:
        node.destroy_node()
        rclpy.shutdown()


if __name__ == "__main__":
    main()
