"""The parts of a live cell that need no network: its configuration, shadow mode's robot,
the publishers' timing, the bank's per-camera counts, camera frames in the MCAP log, the
runtime's stop request."""

from __future__ import annotations

import json
import math
from collections.abc import Callable
from pathlib import Path
from typing import Any, ClassVar

import numpy as np
import pytest
from mcap.reader import make_reader

from hrcsafe.cell.config import load_live_config, parse_live_config
from hrcsafe.cell.publisher import (
    MAX_LATENESS_S,
    PlayedFrames,
    camera_frames,
    camera_topic,
    publish_skeletons,
    source_scenario,
)
from hrcsafe.cell.shadow import ShadowRobot, ur_state_reader
from hrcsafe.errors import ConfigError, RobotConnectionError
from hrcsafe.human.skeleton import default_skeleton
from hrcsafe.io.mcap_log import McapLog
from hrcsafe.robot.model import RobotModel
from hrcsafe.tracking.frames import SkeletonFrame

EXAMPLES = Path(__file__).resolve().parents[2] / "examples"

MINIMAL = """
scenario = "handover"
[[cameras]]
id = "main"
"""


# ------------------------------------------------------------------------ configuration


def test_the_loopback_example_is_a_valid_configuration() -> None:
    c = load_live_config(EXAMPLES / "live-loopback.toml")
    assert c.scenario == "handover" and c.robot.backend == "sim"
    assert [cam.id for cam in c.cameras] == ["main", "secondary"]
    assert [p.cameras for p in c.publishers] == [("main",), ("secondary",)]
    assert c.topic(c.cameras[1]) == "hrcsafe/skeleton/secondary"
    assert c.log.mcap == "live-loopback.mcap"


def test_defaults_of_a_minimal_configuration() -> None:
    c = parse_live_config(MINIMAL)
    assert c.duration_s == 0.0 and c.preset == "default" and c.controller == "cbf"
    assert c.transport.listen == ("tcp/127.0.0.1:7450",) and c.transport.connect == ()
    assert c.publishers == () and c.log.mcap == ""


@pytest.mark.parametrize(
    ("extra", "key"),
    [
        ("duration_s = -1.0", "duration_s"),
        ("duration_s = nan", "duration_s"),
        ('preset = "fast"', "preset"),
        ('controller = "magic"', "controller"),
        ('[robot]\nbackend = "kuka"', "robot.backend"),
        ('[robot]\nbackend = "ur"', "robot.host"),
        ('[transport]\nlisten = "tcp/127.0.0.1:7450"', "transport.listen"),
        ('[[publishers]]\ncameras = ["other"]', "publishers.cameras"),
        ('[[cameras]]\nid = "main"', "cameras"),
        ("speed = 3", "speed"),
    ],
)
def test_a_bad_configuration_names_its_key(extra: str, key: str) -> None:
    text = MINIMAL + extra if extra.startswith("[") else extra + "\n" + MINIMAL
    with pytest.raises(ConfigError) as err:
        parse_live_config(text)
    assert err.value.key == key, err.value


def test_a_scenario_path_is_relative_to_the_configuration(tmp_path: Path) -> None:
    cfg = tmp_path / "cell" / "live.toml"
    cfg.parent.mkdir()
    cfg.write_text('scenario = "my.toml"\n[[cameras]]\nid = "main"\n')
    assert load_live_config(cfg).scenario_path() == str(cfg.parent.resolve() / "my.toml")
    assert parse_live_config(MINIMAL).scenario_path() == "handover"


# ------------------------------------------------------------------------ shadow mode


class _Receive:
    calls: ClassVar[list[str]] = []
    state: ClassVar[dict[str, Any]] = {}

    def __init__(self, host: str) -> None:
        _Receive.calls.append(f"connect_receive {host}")

    def isConnected(self) -> Any:
        _Receive.calls.append("isConnected")
        return self.state.get("connected", True)

    def getActualQ(self) -> Any:
        _Receive.calls.append("getActualQ")
        return self.state["q"]

    def getActualQd(self) -> Any:
        _Receive.calls.append("getActualQd")
        return self.state["qd"]


class _NeverControl:
    def __init__(self, host: str) -> None:
        raise AssertionError("shadow mode built the control interface")


@pytest.fixture
def receive_only(install_rtde: Callable[[str, type, type], None]) -> type[_Receive]:
    install_rtde("shadowur", _NeverControl, _Receive)
    _Receive.calls = []
    _Receive.state = {"q": [0.1] * 6, "qd": [0.0] * 6, "connected": True}
    return _Receive


def test_shadow_robot_reads_and_never_commands(receive_only: type[_Receive]) -> None:
    robot = ShadowRobot(ur_state_reader("10.0.0.2", "shadowur"))
    js = robot.state()
    np.testing.assert_allclose(js.q, 0.1)
    robot.command(np.full(6, 2.0))
    robot.stop()
    assert robot.commands == 1 and robot.stops == 1
    np.testing.assert_allclose(robot.last_command, 2.0)
    assert all(not c.startswith(("speed", "kick", "connect_control")) for c in receive_only.calls)
    assert receive_only.calls[0] == "connect_receive 10.0.0.2"


@pytest.mark.parametrize(
    "state",
    [
        {"q": [0.0] * 5, "qd": [0.0] * 6},
        {"q": [math.nan] + [0.0] * 5, "qd": [0.0] * 6},
        {"q": [0.0] * 6, "qd": [math.inf] * 6},
        {"q": [0.0] * 6, "qd": [0.0] * 6, "connected": False},
        {"q": "zero", "qd": [0.0] * 6},
    ],
)
def test_shadow_reader_refuses_a_bad_state(
    receive_only: type[_Receive], state: dict[str, Any]
) -> None:
    read = ur_state_reader("10.0.0.2", "shadowur")
    receive_only.state = state
    with pytest.raises(RobotConnectionError):
        read()


# ------------------------------------------------------------------------ publishers


def test_a_recording_name_is_placed_as_in_the_handover_scenario() -> None:
    sc = source_scenario("TossTheCan-1")
    assert sc.human.recording == "TossTheCan-1"  # type: ignore[union-attr]
    assert source_scenario("demo").name == "demo"
    with pytest.raises(ConfigError, match=r"publish-skeleton\.source"):
        source_scenario("no-such-thing")
    assert camera_topic("main") == "hrcsafe/skeleton/main"


def test_camera_frames_are_the_simulated_cameras_in_arrival_order() -> None:
    sc = source_scenario("handover").with_changes(duration_s=1.0)
    played = camera_frames(sc, ["main", "secondary"])
    assert played.warmup_s == sc.tracking.warmup_s
    arrivals = [f.arrival for f in played.frames]
    assert arrivals == sorted(arrivals)
    ids = {f.camera_id for f in played.frames}
    assert ids == {"main", "secondary"}
    assert all(f.stamp <= played.duration_s for f in played.frames)
    with pytest.raises(ConfigError, match="camera"):
        camera_frames(sc, ["left"])


def _frame(cid: str, stamp: float, arrival: float) -> SkeletonFrame:
    n = default_skeleton().n_joints
    q = np.tile([1.0, 0.0, 0.0, 0.0], (n, 1))
    return SkeletonFrame(cid, stamp, np.zeros((n, 3)), q, np.ones(n, bool), arrival)


def test_frames_are_published_at_their_arrival_stamped_with_their_capture() -> None:
    clock = [100.0]

    def sleep(dt: float) -> None:
        clock[0] += dt

    frames = (_frame("a", 0.0, 0.05), _frame("b", 0.01, 0.07), _frame("a", 0.033, 0.08))
    sent: list[tuple[str, int, float]] = []
    stats = publish_skeletons(
        PlayedFrames(frames, 1.0, 0.5),
        lambda f, ns: sent.append((f.camera_id, ns, clock[0])),
        epoch=100.0,
        sleep=sleep,
        now=lambda: clock[0],
    )
    assert [s[0] for s in sent] == ["a", "b", "a"]
    assert [s[1] for s in sent] == [100_000_000_000, 100_010_000_000, 100_033_000_000]
    np.testing.assert_allclose([s[2] for s in sent], [100.05, 100.07, 100.08])
    assert stats.published == {"a": 2, "b": 1} and stats.skipped_late == {}


def test_a_frame_published_too_late_is_skipped() -> None:
    frames = (_frame("a", 0.0, 0.05), _frame("a", 0.033, 0.08))
    t = [100.0 + 0.08 + 2 * MAX_LATENESS_S]  # started late: both frames overdue
    stats = publish_skeletons(
        PlayedFrames(frames, 1.0, 0.5), lambda f, ns: None, 100.0, now=lambda: t[0]
    )
    assert stats.published == {} and stats.skipped_late == {"a": 2}


# ------------------------------------------------------------------------ bank and log


def test_the_bank_counts_frames_per_camera() -> None:
    from hrcsafe.tracking.bank import TrackerBank
    from hrcsafe.tracking.settings import FusionCamera

    sk = default_skeleton()
    bank = TrackerBank(sk, {"a": FusionCamera(), "b": FusionCamera()})
    bank.process_or_drop(_frame("a", 0.0, 0.0))
    bank.process_or_drop(_frame("b", 0.01, 0.01))
    bank.process_or_drop(_frame("a", 0.0, 0.02))  # not after the camera's previous frame
    bank.process_or_drop(_frame("c", 0.02, 0.02))  # unknown camera
    assert bank.camera_counts == {
        "a": {"applied": 1, "dropped": 1},
        "b": {"applied": 1, "dropped": 0},
    }
    bank.reset()
    assert bank.camera_counts["a"] == {"applied": 0, "dropped": 0}


def test_camera_frames_go_to_their_own_channel(tmp_path: Path) -> None:
    path = tmp_path / "frames.mcap"
    f = _frame("main", 1.25, 1.3)
    f.valid[3] = False
    f.positions[3] = np.nan
    with McapLog(path, RobotModel.load("ur5"), default_skeleton()) as log:
        log.frame(0.8, f)
        log.frame(0.9, _frame("secondary", 1.3, 1.4))
    with open(path, "rb") as fh:
        reader = make_reader(fh)
        msgs = [
            (ch.topic, sc.name, m.log_time, json.loads(m.data))
            for sc, ch, m in reader.iter_messages()
        ]
    assert [(t, s, ns) for t, s, ns, _ in msgs] == [
        ("/hrcsafe/camera/main", "hrcsafe.SkeletonFrame", 800_000_000),
        ("/hrcsafe/camera/secondary", "hrcsafe.SkeletonFrame", 900_000_000),
    ]
    d = msgs[0][3]
    assert d["stamp"] == 1.25 and d["arrival"] == 1.3 and d["valid"][3] is False
    assert d["positions"][3] == [None, None, None]  # a non-finite value is null
    assert d["positions"][2] == [float(x) for x in f.positions[2]]  # the others exactly


def test_the_runtime_stops_when_asked() -> None:
    from hrcsafe.runtime.clock import SimulatedClock
    from hrcsafe.runtime.runtime import SafetyRuntime, Schedule

    class Arm:
        def state(self) -> Any:
            from hrcsafe.robot.interface import JointState

            return JointState(np.zeros(6), np.zeros(6))

        def command(self, qdd: Any) -> None:
            pass

        def stop(self) -> None:
            pass

    class Perception:
        def update(self, t: float, q: Any) -> Any:
            from hrcsafe.human.state import HumanState

            return HumanState.invalid(t, 1, "nobody")

    class Cycle:
        from hrcsafe.settings import DEFAULT_CONTROLLER as settings

        def step(self, t: float, q: Any, qd: Any, human: Any, nominal: Any, **kw: Any) -> Any:
            from hrcsafe.control.nominal import JointAcceleration
            from hrcsafe.runtime.filter import Command

            return Command(
                np.zeros(6), "brake", "", JointAcceleration(np.zeros(6)), (), None, None, None, 1.0
            )

    asked = [0]

    def should_stop() -> bool:
        asked[0] += 1
        return asked[0] > 10

    rt = SafetyRuntime(Arm(), Perception(), Cycle(), None, Schedule(0.002, 1, 1, 1))  # type: ignore[arg-type]
    stats = rt.run(SimulatedClock(0.002), 10.0, should_stop=should_stop)
    assert stats.steps == 10 and stats.filter_cycles == 10


def test_the_publishers_of_a_live_run_speak_its_ros_domain() -> None:
    from hrcsafe.cell.processes import publisher_command

    cmd = publisher_command("handover", ["main"], "tcp/127.0.0.1:7450", 7)
    assert cmd[cmd.index("--domain-id") + 1] == "7"
    assert cmd[cmd.index("--camera") + 1] == "main"


def test_each_publisher_plays_its_cameras_on_the_topics_the_runtime_reads() -> None:
    """A camera given its own topic is published there (the loop-back's publishers used the
    default topic whatever the configuration said)."""
    from hrcsafe.cell.processes import publisher_commands

    cfg = parse_live_config(
        MINIMAL.replace('id = "main"', 'id = "main"\ntopic = "cell/body/front"')
        + '[[cameras]]\nid = "secondary"\n'
        + '[[publishers]]\ncameras = ["main"]\n[[publishers]]\ncameras = ["secondary"]\n'
    )
    front, side = publisher_commands(cfg, "handover")
    assert front[front.index("--topic") + 1] == "main=cell/body/front"
    assert side[side.index("--topic") + 1] == "secondary=hrcsafe/skeleton/secondary"
    assert front[front.index("--connect") + 1] == "tcp/127.0.0.1:7450"


@pytest.mark.parametrize("item", ["main", "=x", "main=", "other=x"])
def test_a_bad_topic_of_publish_skeleton_names_its_key(
    item: str, capsys: pytest.CaptureFixture[str]
) -> None:
    from hrcsafe.cli import EXIT_ERROR, main

    args = ["publish-skeleton", "handover", "--camera", "main", "--topic", item, "--quiet"]
    assert main(args) == EXIT_ERROR
    assert "publish-skeleton.topic" in capsys.readouterr().err
