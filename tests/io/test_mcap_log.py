"""MCAP logs of a run (``hrcsafe.io.mcap_log``), read back with the ``mcap`` library."""

from __future__ import annotations

import itertools
import json
from pathlib import Path

import numpy as np
import pytest
from mcap.reader import make_reader

from hrcsafe.errors import OutputError
from hrcsafe.human.skeleton import default_skeleton
from hrcsafe.io.mcap_log import SCHEMAS, TOPICS, McapLog, capsule_primitives
from hrcsafe.io.mcap_replay import LogError, replay, settings_record
from hrcsafe.robot.model import RobotModel
from hrcsafe.settings import controller_settings
from hrcsafe.sim.loop import RunResult, simulate
from hrcsafe.sim.scenario import load_scenario

pytestmark = pytest.mark.slow  # a closed-loop run


@pytest.fixture(scope="module")
def logged(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, RunResult]:
    """A demo run with the cameras, logged through the command line's metadata."""
    path = tmp_path_factory.mktemp("mcap") / "run.mcap"
    sc = load_scenario("demo").with_changes(duration_s=1.2)
    robot = RobotModel.load("ur5")
    meta = {
        "scenario": sc.name,
        "controller": "cbf",
        "robot": "ur5",
        "path_speed": repr(sc.path.speed),
        "controller_settings": settings_record(controller_settings("default", sc.controller)),
    }
    with McapLog(path, robot, default_skeleton(), metadata=meta) as log:
        result = simulate(sc, "cbf", perception="cameras", observers=(log,))
    return path, result


def _read(path: Path) -> tuple[dict[str, tuple[str, str, bytes]], dict[str, list]]:
    with open(path, "rb") as f:
        reader = make_reader(f)
        summary = reader.get_summary()
        assert summary is not None
        channels = {
            c.topic: (
                summary.schemas[c.schema_id].name,
                summary.schemas[c.schema_id].encoding,
                summary.schemas[c.schema_id].data,
            )
            for c in summary.channels.values()
        }
        messages: dict[str, list] = {t: [] for t in channels}
        for _, channel, message in reader.iter_messages(log_time_order=True):
            messages[channel.topic].append((message.log_time, json.loads(message.data)))
    return channels, messages


#: The topics a run with cameras adds: the estimator's inputs.
PERCEPTION_TOPICS = {
    "/hrcsafe/perception": "hrcsafe.PerceptionTick",
    "/hrcsafe/camera/main": "hrcsafe.SkeletonFrame",
    "/hrcsafe/camera/secondary": "hrcsafe.SkeletonFrame",
}


def test_every_channel_has_its_schema(logged) -> None:
    path, _ = logged
    channels, messages = _read(path)
    expected = {**TOPICS, **PERCEPTION_TOPICS}
    assert set(channels) == set(expected)
    for topic, (name, encoding, data) in channels.items():
        assert name == expected[topic] and encoding == "jsonschema"
        assert json.loads(data) == SCHEMAS[name]
        assert messages[topic], topic


def test_the_log_holds_every_cycle_as_the_run_saw_it(logged) -> None:
    path, result = logged
    _, messages = _read(path)
    log = result.log
    cmds = messages["/hrcsafe/command"]
    assert len(cmds) == len(log.ct)
    np.testing.assert_allclose([m["t"] for _, m in cmds], log.ct, rtol=0, atol=1e-12)
    assert [m["mode"] for _, m in cmds] == [str(m) for m in log.mode]
    # log times are the runtime's clock in ns, in order
    times = [ns for ns, _ in cmds]
    assert times == sorted(times) and times[1] - times[0] == round(0.002 * 1e9)
    # the joint states are the arm's state at each cycle
    js = messages["/joint_states"]
    assert len(js) == len(cmds)
    # the state the cycle acted on: the arm's at the end of the step before the cycle's time
    # (the first cycle's is the start, before any step)
    k = np.round(log.ct[1:] / 0.001).astype(int) - 1
    np.testing.assert_allclose([m["position"] for _, m in js[1:]], log.q[k], rtol=0, atol=1e-9)
    np.testing.assert_allclose([m["velocity"] for _, m in js[1:]], log.qd[k], rtol=0, atol=1e-9)
    assert all(len(m["position"]) == 6 and len(m["name"]) == 6 for _, m in js)
    # the human state: positions of every joint, never NaN in the JSON (null instead)
    human = messages["/hrcsafe/human"]
    np.testing.assert_allclose(
        np.array([m["positions"] for _, m in human], dtype=float)[:, :, :],
        log.human_positions[: len(human)],
        rtol=0,
        atol=1e-12,
    )
    # the barrier rows: the links' own rows first, as in the run's log
    rows = messages["/hrcsafe/barriers"]
    nb = log.link_distance.shape[1]
    np.testing.assert_allclose(
        [m["distance"][:nb] for _, m in rows], log.link_distance, rtol=0, atol=1e-12
    )


def test_the_scene_is_robot_and_human_capsules_at_its_period(logged) -> None:
    path, _ = logged
    _, messages = _read(path)
    scene = messages["/hrcsafe/scene"]
    period_ns = [b - a for (a, _), (b, _) in itertools.pairwise(scene)]
    assert min(period_ns) >= round(0.04 * 1e9) - 1
    robot = RobotModel.load("ur5")
    _, first = scene[0]
    ents = {e["id"]: e for e in first["entities"]}
    assert len(ents["robot"]["cylinders"]) == robot.capsules.n
    assert len(ents["robot"]["spheres"]) == 2 * robot.capsules.n
    assert ents["human"]["cylinders"] and all(e["frame_id"] == "base" for e in ents.values())
    # the closest pair is drawn whenever there are rows
    assert any(e["lines"] for _, m in scene for e in m["entities"] if e["id"] == "human")


def test_capsule_primitives_are_the_capsules() -> None:
    """A cylinder's pose takes +z onto the axis at its middle, its height is the axis length;
    spheres sit at the ends with the capsule's diameter."""
    rng = np.random.default_rng(5)
    a = rng.normal(size=(20, 3))
    b = a + rng.normal(size=(20, 3))
    b[0] = a[0] - [0.0, 0.0, 1.0]  # straight down: the half-turn case
    r = rng.uniform(0.01, 0.2, 20)
    cyl, sph = capsule_primitives(a, b, r, {"r": 1, "g": 1, "b": 1, "a": 1})
    assert len(cyl) == 20 and len(sph) == 40
    for k, c in enumerate(cyl):
        q = c["pose"]["orientation"]
        x, y, z, w = q["x"], q["y"], q["z"], q["w"]
        # R(q) e_z
        ez = np.array([2 * (x * z + w * y), 2 * (y * z - w * x), 1 - 2 * (x * x + y * y)])
        axis = b[k] - a[k]
        np.testing.assert_allclose(ez, axis / np.linalg.norm(axis), atol=1e-12)
        np.testing.assert_allclose(c["size"]["z"], np.linalg.norm(axis), rtol=1e-12)
        np.testing.assert_allclose(c["size"]["x"], 2 * r[k], rtol=1e-12)
        p = c["pose"]["position"]
        np.testing.assert_allclose([p["x"], p["y"], p["z"]], 0.5 * (a[k] + b[k]), atol=1e-12)
    # a capsule with a non-finite end is left out
    a[3] = np.nan
    cyl, sph = capsule_primitives(a, b, r, {"r": 1, "g": 1, "b": 1, "a": 1})
    assert len(cyl) == 19 and len(sph) == 38


def test_an_unwritable_log_is_an_output_error(tmp_path: Path) -> None:
    blocker = tmp_path / "a-file"
    blocker.write_text("")
    with pytest.raises(OutputError):
        McapLog(blocker / "run.mcap", RobotModel.load("ur5"), default_skeleton())


def test_the_replay_reproduces_every_logged_command_exactly(logged) -> None:
    """The filter of the log's settings, run on the logged inputs, commands exactly what was
    logged (difference 0, same modes); with the braking check off the same inputs give other
    commands, and the replay says where they start to differ."""
    path, result = logged
    same = replay(path)
    assert same.cycles == len(result.log.ct) and same.skipped == 0
    assert same.max_abs_diff == 0.0 and same.mode_mismatches == 0
    assert same.first_mismatch_t is None
    # the estimator ran again on the logged frames and gave the logged human state exactly
    assert same.perception == "estimator" and same.estimator_updates == len(result.log.ct)
    assert same.human_max_abs_diff == 0.0 and same.human_mismatches == 0
    logged_human = replay(path, perception="logged")
    assert logged_human.perception == "logged" and logged_human.human_max_abs_diff is None
    assert logged_human.max_abs_diff == 0.0
    other = replay(path, overrides={"braking_check": False})
    assert other.max_abs_diff > 0.0 and other.first_mismatch_t is not None
    none = replay(path, controller="none")
    assert none.controller == "none" and none.max_abs_diff > 0.0


def test_a_file_that_is_not_an_hrcsafe_log_is_refused(tmp_path: Path) -> None:
    bare = tmp_path / "bare.mcap"
    McapLog(bare, RobotModel.load("ur5"), default_skeleton()).close()  # no metadata
    with pytest.raises(LogError, match="metadata"):
        replay(bare)
    junk = tmp_path / "junk.mcap"
    junk.write_bytes(b"not an mcap file")
    with pytest.raises(LogError):
        replay(junk)


def test_the_command_line_logs_and_replays(tmp_path: Path, capsys) -> None:
    from hrcsafe.cli import main

    log = tmp_path / "short.mcap"
    argv = ["run", "demo", "--quiet", "--json", "--log", str(log), "--set", "duration_s=0.4"]
    assert main(argv) == 0
    capsys.readouterr()
    assert main(["replay", str(log), "--json"]) == 0
    out = json.loads(capsys.readouterr().out)
    assert out["cycles"] == 200 and out["max_abs_diff"] == 0.0 and out["controller"] == "cbf"
    assert main(["replay", str(log), "--set", "tracking.mode=cameras"]) == 2
    assert "controller.KEY=VALUE" in capsys.readouterr().err


def test_a_log_written_by_its_own_process_is_the_same_log(logged, tmp_path: Path) -> None:
    from hrcsafe.io.mcap_process import McapLogProcess

    path, result = logged
    sc = load_scenario("demo").with_changes(duration_s=1.2)
    meta = {
        "scenario": sc.name,
        "controller": "cbf",
        "robot": "ur5",
        "path_speed": repr(sc.path.speed),
        "controller_settings": settings_record(controller_settings("default", sc.controller)),
    }
    other = tmp_path / "process.mcap"
    with McapLogProcess(other, "ur5", metadata=meta) as log:
        simulate(sc, "cbf", perception="cameras", observers=(log,))
    assert log.dropped == 0
    # per cycle the cycle and the estimator's update (with its frames), and the perception
    # metadata record
    assert log.records == 2 * len(result.log.ct) + 1
    _, a = _read(path)
    _, b = _read(other)
    assert a.keys() == b.keys()
    for topic in a:
        for msg in a[topic] + b[topic]:
            msg[1].pop("cycle_us", None)  # the compute time of each run's own cycles
        assert a[topic] == b[topic], topic


def test_the_replayed_estimator_sees_a_changed_frame(logged, tmp_path: Path) -> None:
    """The estimator really runs on the logged frames: a log whose frames were moved 5 cm
    gives another human state, which the replay reports (and a log without frames cannot be
    replayed through the estimator)."""
    from mcap.writer import Writer

    path, _ = logged
    moved = tmp_path / "moved.mcap"
    with open(path, "rb") as f, open(moved, "wb") as out:
        reader = make_reader(f)
        summary = reader.get_summary()
        assert summary is not None
        w = Writer(out)
        w.start()
        ids = {}
        for sid, sch in summary.schemas.items():
            ids[sid] = w.register_schema(sch.name, sch.encoding, sch.data)
        chans = {}
        for cid, ch in summary.channels.items():
            chans[cid] = w.register_channel(ch.topic, ch.message_encoding, ids[ch.schema_id])
        for rec in reader.iter_metadata():
            w.add_metadata(rec.name, dict(rec.metadata))
        for _, ch, msg in reader.iter_messages(log_time_order=False):
            data = msg.data
            if ch.topic == "/hrcsafe/camera/main":
                frame = json.loads(data)
                frame["positions"] = [
                    [None if x is None else x + 0.05 for x in row] for row in frame["positions"]
                ]
                data = json.dumps(frame).encode()
            w.add_message(chans[ch.id], msg.log_time, data, msg.publish_time, msg.sequence)
        w.finish()
    res = replay(moved)
    assert res.perception == "estimator" and res.human_mismatches > 0
    assert res.human_max_abs_diff is not None and res.human_max_abs_diff > 0.005
    bare = tmp_path / "bare.mcap"
    McapLog(bare, RobotModel.load("ur5"), default_skeleton()).close()
    with pytest.raises(LogError, match="metadata"):
        replay(bare, perception="estimator")
