"""``hrcsafe live`` end to end on 127.0.0.1: publisher processes, the Zenoh stream, the
simulated UR controller process behind the UR adapter, the MCAP log and its replay, a killed
publisher, shadow mode against a recording stand-in of ur_rtde."""

from __future__ import annotations

import json
import socket
import sys
import threading
from collections.abc import Callable
from pathlib import Path
from typing import Any, ClassVar

import numpy as np
import pytest
from mcap.reader import make_reader

from hrcsafe.cell.config import parse_live_config
from hrcsafe.cell.live import LiveContext, run_live
from hrcsafe.io.mcap_log import SCHEMAS
from hrcsafe.io.mcap_replay import replay
from hrcsafe.settings import controller_settings
from hrcsafe.sim.loop import simulate
from hrcsafe.sim.scenario import load_scenario

pytestmark = pytest.mark.slow  # processes, seconds of wall-clock time


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


def _config(extra: str = "", backend: str = "sim", publishers: bool = True) -> Any:
    pubs = '[[publishers]]\ncameras = ["main"]\n[[publishers]]\ncameras = ["secondary"]\n'
    text = f"""
scenario = "handover"
duration_s = 6.0
status_period_s = 1.0
[robot]
backend = "{backend}"
host = "{"10.0.0.2" if backend == "ur" else ""}"
[ur]
watchdog_time = 0.1
[transport]
listen = ["tcp/127.0.0.1:{_free_port()}"]
[[cameras]]
id = "main"
[[cameras]]
id = "secondary"
{pubs if publishers else ""}
{extra}
"""
    return parse_live_config(text)


@pytest.fixture(scope="module")
def loopback(tmp_path_factory: pytest.TempPathFactory) -> tuple[dict[str, Any], Path]:
    log = tmp_path_factory.mktemp("live") / "live.mcap"
    return run_live(_config("[realtime]\npriority = 80"), log_path=str(log)), log


def test_the_loopback_runs_on_time_with_both_cameras(loopback) -> None:
    s, _ = loopback
    assert s["ended_by"] == "duration", s
    assert s["duration_s"] == pytest.approx(6.0, abs=0.1)
    # a loaded machine runs late ticks and catches up (skipped steps): at least a fifth
    assert s["cycles"] > 0.2 * 6.0 / s["optimizer_period_s"]
    for cam in ("main", "secondary"):
        f = s["frames"][cam]
        assert f["applied"] > 0.8 * 30 * 6.0, (cam, f)  # 30 Hz cameras
        assert f["rejected"] == 0 and f["received"] >= f["applied"]
    for key in ("cycle_us", "period_s", "period_jitter_s"):
        assert set(s[key]) == {"median", "p99", "max"}
    assert s["period_s"]["median"] >= s["optimizer_period_s"] * 0.9
    assert s["truth"]["robot_caused_contact_steps"] == 0
    assert s["filter_errors"] == 0 and s["task_errors"]["perception"] == 0
    # SCHED_FIFO for the loop, or (an unprivileged machine) normal scheduling and why
    rt = s["realtime"]
    assert (rt["policy"], rt["priority"], rt["problems"]) == ("fifo", 80, []) or (
        rt["policy"] == "other" and "SCHED_FIFO priority 80 refused" in rt["problems"][0]
    )


def test_the_loopback_sees_what_the_simulator_sees(loopback) -> None:
    # the recorded person reaches into the arm (person-caused contact in the simulator too):
    # the live run's true separation is no worse than the simulated run's (equal on a quiet
    # machine: -0.102 against -0.101 m; a loaded one runs late and the arm gets less far)
    s, _ = loopback
    sim = simulate(load_scenario("handover").with_changes(duration_s=6.0), perception="cameras")
    assert sim.summary["robot_caused_contact_steps"] == 0
    assert s["truth"]["min_separation_m"] >= sim.summary["min_separation_m"] - 0.03


def test_the_log_has_every_channel_with_its_schema(loopback) -> None:
    _, log = loopback
    with open(log, "rb") as f:
        reader = make_reader(f)
        summary = reader.get_summary()
        assert summary is not None
        topics = {c.topic: summary.schemas[c.schema_id].name for c in summary.channels.values()}
        counts = summary.statistics.channel_message_counts if summary.statistics else {}
    for topic in ("/joint_states", "/hrcsafe/command", "/hrcsafe/human", "/hrcsafe/barriers"):
        assert topic in topics
    assert topics["/hrcsafe/camera/main"] == "hrcsafe.SkeletonFrame"
    assert topics["/hrcsafe/camera/secondary"] == "hrcsafe.SkeletonFrame"
    assert topics["/hrcsafe/perception"] == "hrcsafe.PerceptionTick"
    for name in topics.values():
        assert name in SCHEMAS
    by_topic = {c.topic: c.id for c in summary.channels.values()}
    assert counts[by_topic["/hrcsafe/camera/main"]] > 100


def s_cycles(loopback: tuple[dict[str, Any], Path]) -> int:
    return int(loopback[0]["cycles"])


def test_the_replay_reproduces_the_live_commands_exactly(loopback) -> None:
    _, log = loopback
    res = replay(str(log))
    assert res.cycles == s_cycles(loopback) > 200
    assert res.max_abs_diff == 0.0
    assert res.mode_mismatches == 0
    # the estimator itself ran again, on the frames as they arrived from the stream
    assert res.perception == "estimator" and res.estimator_updates >= res.cycles
    assert res.human_max_abs_diff == 0.0 and res.human_mismatches == 0


def test_a_killed_publisher_stops_the_arm_within_the_timeout_and_its_stopping_time() -> None:
    config = _config()
    killed: list[float] = []
    speed_at_kill: list[float] = []

    def on_start(ctx: LiveContext) -> None:
        def kill() -> None:
            js = ctx.robot.state()
            speed_at_kill.append(float(np.max(np.abs(js.qd))))
            killed.append(ctx.clock.now())
            for p in ctx.publishers:
                p.kill()

        threading.Timer(3.0, kill).start()

    s = run_live(config, duration_s=6.0, on_start=on_start)
    assert killed, "the publishers were not killed"
    sc = load_scenario("handover")
    cset = controller_settings("default", sc.controller)
    timeout = sc.tracking.estimator.fusion.timeout_s
    stopping = speed_at_kill[0] / cset.max_deceleration
    rest = s["arm_at_rest_s"]
    assert rest is not None, s
    # the tracker times out, the filter brakes, the bridge and the controller follow
    assert rest <= killed[0] + timeout + stopping + 0.15, (rest, killed, stopping)
    assert s["modes"]["brake"] > 0
    assert s["truth"]["robot_caused_contact_steps"] == 0


class _Recorder:
    calls: ClassVar[list[str]] = []


def _recording_rtde(install_rtde: Callable[[str, type, type], None]) -> None:
    class Control:
        def __init__(self, host: str) -> None:
            _Recorder.calls.append("control")

        def __getattr__(self, name: str) -> Any:
            def call(*a: Any) -> bool:
                _Recorder.calls.append(name)
                return True

            return call

    class Receive:
        def __init__(self, host: str) -> None:
            _Recorder.calls.append("receive")
            self.q = list(load_scenario("handover").robot.q_seed)

        def isConnected(self) -> bool:
            return True

        def getActualQ(self) -> list[float]:
            return self.q

        def getActualQd(self) -> list[float]:
            return [0.0] * 6

    install_rtde("recordur", Control, Receive)
    _Recorder.calls = []


def test_shadow_mode_never_sends_a_command(install_rtde: Callable[[str, type, type], None]) -> None:
    _recording_rtde(install_rtde)
    s = run_live(_config(backend="ur"), duration_s=3.0, shadow=True, rtde_module="recordur")
    assert _Recorder.calls == ["receive"]  # no control interface, no call on it
    assert s["shadow"] is True and s["shadow_commands_not_sent"] > 0
    assert s["cycles"] > 0 and s["frames"]["main"]["applied"] > 0
    json.dumps(s)  # the summary is JSON


def test_the_command_line_runs_the_loopback_example(tmp_path: Path) -> None:
    import subprocess

    example = Path(__file__).resolve().parents[2] / "examples" / "live-loopback.toml"
    run = subprocess.run(
        [sys.executable, "-m", "hrcsafe", "live", str(example), "--duration", "3", "--json"],
        capture_output=True,
        text=True,
        timeout=300,
        cwd=tmp_path,
    )
    assert run.returncode == 0, run.stderr[-3000:]
    s = json.loads(run.stdout)
    assert s["ended_by"] == "duration" and s["cycles"] > 200
    assert s["frames"]["main"]["applied"] > 0 and s["frames"]["secondary"]["applied"] > 0
    assert s["truth"]["robot_caused_contact_steps"] == 0
    assert (tmp_path / "live-loopback.mcap").is_file()  # the example's [log]
    assert "Hz" in run.stderr  # the status line


@pytest.mark.parametrize("line", ["epoch nan\n", "epoch\n", "start 12\n", "epoch 1e999\n", ""])
def test_a_publisher_refuses_a_bad_epoch_line(line: str) -> None:
    import subprocess

    run = subprocess.run(
        [sys.executable, "-m", "hrcsafe", "publish-skeleton", "handover", "--camera", "main",
         "--connect", f"tcp/127.0.0.1:{_free_port()}", "--wait-epoch"],
        input=line, capture_output=True, text=True, timeout=300,
    )  # fmt: skip
    assert run.returncode != 0
    assert run.stdout.startswith("ready")
    assert "publish-skeleton.stdin" in run.stderr, run.stderr[-2000:]


def test_a_bad_live_configuration_is_a_one_line_error(tmp_path: Path) -> None:
    import subprocess

    cfg = tmp_path / "bad.toml"
    cfg.write_text('scenario = "handover"\n[[cameras]]\nid = "main"\n[robot]\nbackend = "kuka"\n')
    run = subprocess.run(
        [sys.executable, "-m", "hrcsafe", "live", str(cfg)],
        capture_output=True, text=True, timeout=300,
    )  # fmt: skip
    assert run.returncode != 0 and run.stdout == ""
    assert "robot.backend" in run.stderr and "Traceback" not in run.stderr
