"""``examples/ros2_node.py`` driven by a stand-in ROS 2 node (no ROS needed)."""

from __future__ import annotations

import importlib.util
from pathlib import Path
from types import SimpleNamespace

import numpy as np
import pytest

EXAMPLE = Path(__file__).resolve().parents[2] / "examples" / "ros2_node.py"


@pytest.fixture(scope="module")
def example():
    spec = importlib.util.spec_from_file_location("ros2_node_example", EXAMPLE)
    assert spec is not None and spec.loader is not None
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


class FakeNode:
    """What the example uses of ``rclpy.node.Node``, with a clock the test sets."""

    def __init__(self) -> None:
        self.t = 0.0
        self.subscriptions: dict[str, object] = {}
        self.publishers: dict[str, list] = {}
        self.timers: list[tuple[float, object]] = []

    def create_subscription(self, msg_type, topic, callback, qos):
        self.subscriptions[topic] = callback

    def create_publisher(self, msg_type, topic, qos):
        sent = self.publishers.setdefault(topic, [])
        return SimpleNamespace(publish=sent.append)

    def create_timer(self, period, callback):
        self.timers.append((period, callback))

    def get_clock(self):
        return SimpleNamespace(now=lambda: SimpleNamespace(nanoseconds=int(self.t * 1e9)))


class Float64MultiArray:
    def __init__(self) -> None:
        self.data: list[float] = []


MSGS = SimpleNamespace(JointState=object, PoseArray=object, Float64MultiArray=Float64MultiArray)


def _pose_array(camera: str, t: float, positions: np.ndarray):
    poses = [
        SimpleNamespace(
            position=SimpleNamespace(x=p[0], y=p[1], z=p[2]),
            orientation=SimpleNamespace(w=1.0, x=0.0, y=0.0, z=0.0),
        )
        for p in positions
    ]
    stamp = SimpleNamespace(sec=int(t), nanosec=round((t - int(t)) * 1e9))
    return SimpleNamespace(header=SimpleNamespace(frame_id=camera, stamp=stamp), poses=poses)


def test_the_node_calibrates_follows_the_planner_and_brakes_when_the_camera_stops(example):
    node = FakeNode()
    safety = example.SafetyNode(node, MSGS)
    ((period, on_timer),) = node.timers
    assert period == pytest.approx(0.002)
    assert set(node.subscriptions) == {
        "/joint_states",
        "/hrcsafe/skeleton",
        "/hrcsafe/nominal_velocity",
    }
    sent = node.publishers["/forward_velocity_controller/commands"]
    J = safety.skeleton.n_joints
    rng = np.random.default_rng(0)
    person = np.linspace([1.6, 0.0, 0.0], [1.6, 0.0, 1.6], J) + rng.normal(0, 0.05, (J, 3))
    q = np.array([0.0, -1.8, 1.8, -1.57, -1.57, 0.0])
    qd = np.zeros(6)
    qd_des = np.array([0.2, 0.0, -0.1, 0.0, 0.1, 0.0])
    node.subscriptions["/hrcsafe/nominal_velocity"](SimpleNamespace(data=list(qd_des)))
    n_frames = 0
    first_command_t = None
    at_planner_speed = None
    for k in range(1500):  # 3 s at 500 Hz
        node.t = 100.0 + 0.002 * k  # ROS time does not start at 0
        if k % 17 == 0 and k < 1000:  # ~30 Hz for 2 s, then the camera stops
            noisy = person + rng.normal(0, 0.002, person.shape)
            node.subscriptions["/hrcsafe/skeleton"](_pose_array("camera", node.t - 0.03, noisy))
            n_frames += 1
        node.subscriptions["/joint_states"](SimpleNamespace(position=list(q), velocity=list(qd)))
        before = len(sent)
        on_timer()
        if len(sent) > before:
            if first_command_t is None:
                first_command_t = node.t
            qd = np.asarray(sent[-1].data)
            assert qd.shape == (6,) and np.isfinite(qd).all()
        q = q + qd * 0.002
        if k == 990:
            at_planner_speed = qd.copy()
    # no command during the calibration second; one per timer tick after it
    assert first_command_t is not None and first_command_t >= 100.0 + example.CALIBRATION_S
    assert len(sent) > 900
    np.testing.assert_allclose(at_planner_speed, qd_des, atol=1e-3)
    # the camera stopped at 2 s: after the tracker's timeout the arm is braked to rest
    np.testing.assert_allclose(qd, 0.0, atol=1e-9)
    c = safety.runtime.perception.counters
    assert c.bank.frames_applied > 20 and c.bank.frames_dropped_invalid == 0
