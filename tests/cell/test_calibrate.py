"""A live cell's own calibration: the ``[calibration]`` table, ``hrcsafe live`` with a
calibration file, and ``hrcsafe calibrate`` (from frames, and end to end on the loop-back)."""

from __future__ import annotations

import json
import math
import socket
from pathlib import Path
from typing import Any

import numpy as np
import pytest

import hrcsafe.cell.live as live
from hrcsafe.cell.calibrate import (
    CellCalibration,
    calibrate_standing,
    calibration_summary,
    camera_variances,
    collect_standing,
    loopback_body,
    marker_poses,
    output_path,
    standing_scenario,
)
from hrcsafe.cell.config import LiveConfig, load_live_config, parse_live_config
from hrcsafe.cell.publisher import camera_frames
from hrcsafe.cli import main
from hrcsafe.errors import CalibrationError, ConfigError
from hrcsafe.geometry.transforms import RigidTransform
from hrcsafe.human.motion import HumanMotion
from hrcsafe.human.skeleton import default_skeleton
from hrcsafe.io.calibration_file import (
    calibration_to_dict,
    read_calibration,
    write_calibration,
)
from hrcsafe.runtime.estimator import Calibration
from hrcsafe.sim.humans import build_human
from hrcsafe.sim.perception import TrackingSetup, simulate_setup, tracking_setup
from hrcsafe.sim.scenario import load_scenario
from hrcsafe.tracking.frames import SkeletonFrame
from hrcsafe.tracking.settings import FusionCamera

SKELETON = default_skeleton()
CAMERAS = '[[cameras]]\nid = "main"\n[[cameras]]\nid = "secondary"\n'
LOOPBACK = 'scenario = "handover"\n' + CAMERAS + '[[publishers]]\ncameras = ["main", "secondary"]\n'
#: How far [m, deg] a calibrated camera may be from the scenario's true pose (the secondary
#: camera's own calibration error is 1 cm and 0.5 deg; its noise, and 5 joints seen, the rest).
POSE_TOL_M, POSE_TOL_DEG = 0.05, 2.0


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


def _angle_deg(a: RigidTransform, b: RigidTransform) -> float:
    d = a.rotation.T @ b.rotation
    return math.degrees(math.acos(max(-1.0, min(1.0, (np.trace(d) - 1.0) / 2.0))))


def _distance(a: RigidTransform, b: RigidTransform) -> tuple[float, float]:
    return float(np.linalg.norm(a.translation - b.translation)), _angle_deg(a, b)


class Handover:
    """The handover scenario's simulated set-up (what ``hrcsafe live`` computes without a
    calibration file)."""

    def __init__(self) -> None:
        self.scenario = load_scenario("handover")
        self.seed = int(self.scenario.seed)
        self.setup: TrackingSetup = tracking_setup(self.scenario.tracking, self.seed)
        self.motion: HumanMotion = build_human(
            self.scenario.human,
            SKELETON,
            self.scenario.robot.base.inverse(),
            until_s=self.scenario.duration_s,
        )
        self.calibration: Calibration = simulate_setup(
            self.setup, self.motion, SKELETON, self.seed
        )[0]
        self.poses = {c.camera_id: c.pose for c in self.setup.cameras}


@pytest.fixture(scope="module")
def handover() -> Handover:
    return Handover()


@pytest.fixture(scope="module")
def standing() -> dict[str, list[SkeletonFrame]]:
    """2 s of the loop-back's cameras watching the person stand still."""
    played = camera_frames(standing_scenario(load_scenario("handover"), 2.0), ["main", "secondary"])
    out: dict[str, list[SkeletonFrame]] = {"main": [], "secondary": []}
    for f in played.frames:
        if f.stamp <= 2.0:
            out[f.camera_id].append(f)
    return out


def _same_calibration(a: Calibration, b: Calibration) -> None:
    assert list(a.cameras) == list(b.cameras)
    for cid in a.cameras:
        ta, tb = a.cameras[cid].transform, b.cameras[cid].transform
        assert ta.rotation.tobytes() == tb.rotation.tobytes()
        assert ta.translation.tobytes() == tb.translation.tobytes()
        assert a.cameras[cid].position_var == b.cameras[cid].position_var
        assert a.cameras[cid].quaternion_var == b.cameras[cid].quaternion_var
    assert a.bones.lengths.tobytes() == b.bones.lengths.tobytes()
    assert np.array_equal(a.tracked, b.tracked)
    assert (a.body is None) == (b.body is None)
    if a.body is not None and b.body is not None:
        assert np.array_equal(a.body, b.body)


# ------------------------------------------------------------------------ the [calibration] table


def test_without_a_calibration_table_the_scenario_calibrates() -> None:
    c = parse_live_config('scenario = "handover"\n' + CAMERAS)
    cal = c.calibration
    assert cal.file == "" and cal.main == "" and cal.standing_s == 3.0
    assert cal.marker_in_main is None and cal.marker_in_robot is None
    assert c.calibration_path() == "" and c.main_camera() == "main"
    assert c.cameras[0].position_var is None and c.cameras[0].quaternion_var is None


def test_a_full_calibration_table() -> None:
    c = parse_live_config(
        'scenario = "handover"\n'
        '[[cameras]]\nid = "left"\nposition_var = [1e-4, 2e-4, 3e-4]\n'
        "quaternion_var = [1e-3, 1e-3, 1e-3, 1e-3]\n"
        '[[cameras]]\nid = "right"\n'
        '[calibration]\nfile = "/cell/calibration.json"\nmain = "right"\nstanding_s = 5\n'
        "marker_in_main = {xyz = [0.1, -0.2, 1.5], rpy = [3.0, 0.1, -0.5]}\n"
        "[calibration.marker_in_robot]\nxyz = [0.3, -0.3, 0.0]\nrpy = [0.0, 0.0, 1.57]\n"
    )
    cal = c.calibration
    assert c.calibration_path() == "/cell/calibration.json" and c.main_camera() == "right"
    assert cal.standing_s == 5.0
    expected = RigidTransform.from_rpy_xyz([3.0, 0.1, -0.5], [0.1, -0.2, 1.5])
    assert cal.marker_in_main is not None and cal.marker_in_robot is not None
    np.testing.assert_array_equal(cal.marker_in_main.rotation, expected.rotation)
    np.testing.assert_array_equal(cal.marker_in_main.translation, expected.translation)
    np.testing.assert_array_equal(cal.marker_in_robot.translation, [0.3, -0.3, 0.0])
    variances = camera_variances(c)
    assert variances["left"] == ((1e-4, 2e-4, 3e-4), (1e-3,) * 4)
    default = FusionCamera()
    assert variances["right"] == (default.position_var, default.quaternion_var)


def test_the_loopback_tells_the_bank_the_simulated_cameras_noise() -> None:
    """On the loop-back a camera without its own variances gets what the simulator tells its
    bank for that camera (the secondary is noisier than the paper's R); given ones stay."""
    config = parse_live_config(LOOPBACK)
    scenario = load_scenario(config.scenario_path())
    simulated = tracking_setup(scenario.tracking, int(scenario.seed)).variances()
    variances = camera_variances(config, scenario)
    assert variances == {cid: simulated[cid] for cid in ("main", "secondary")}
    paper = FusionCamera()
    assert variances["secondary"][0][0] > paper.position_var[0]
    assert camera_variances(config) == {
        c.id: (paper.position_var, paper.quaternion_var) for c in config.cameras
    }
    text = LOOPBACK.replace(
        'id = "secondary"\n', 'id = "secondary"\nposition_var = [1e-4, 1e-4, 1e-4]\n', 1
    )
    own = camera_variances(parse_live_config(text), scenario)
    assert own["secondary"] == ((1e-4, 1e-4, 1e-4), simulated["secondary"][1])


@pytest.mark.parametrize(
    ("table", "key"),
    [
        ("[calibration]\nfile = 3", "calibration.file"),
        ('[calibration]\nfil = "a.json"', "calibration.fil"),
        ('[calibration]\nmain = "other"', "calibration.main"),
        ("[calibration]\nstanding_s = 0.5", "calibration.standing_s"),
        ("[calibration]\nstanding_s = 61", "calibration.standing_s"),
        ("[calibration]\nstanding_s = nan", "calibration.standing_s"),
        ('[calibration]\nstanding_s = "3"', "calibration.standing_s"),
        (
            "[calibration]\nmarker_in_main = {xyz = [0, 0, 1], rpy = [0, 0, 0]}",
            "calibration.marker_in_robot",
        ),
        (
            "[calibration]\nmarker_in_robot = {xyz = [0, 0, 1], rpy = [0, 0, 0]}",
            "calibration.marker_in_main",
        ),
        (
            "[calibration]\nmarker_in_main = {xyz = [0, 0, 1]}\n"
            "marker_in_robot = {xyz = [0, 0, 0], rpy = [0, 0, 0]}",
            "calibration.marker_in_main.rpy",
        ),
        (
            "[calibration]\nmarker_in_main = {xyz = [0, 1], rpy = [0, 0, 0]}\n"
            "marker_in_robot = {xyz = [0, 0, 0], rpy = [0, 0, 0]}",
            "calibration.marker_in_main.xyz",
        ),
        (
            "[calibration]\nmarker_in_main = {xyz = [0, 0, 1], rpy = [0, 0, 0]}\n"
            "marker_in_robot = {xyz = [0, 0, 100], rpy = [0, 0, 0]}",
            "calibration.marker_in_robot.xyz",
        ),
        (
            "[calibration]\nmarker_in_main = {xyz = [0, 0, 1], rpy = [0, true, 0]}\n"
            "marker_in_robot = {xyz = [0, 0, 0], rpy = [0, 0, 0]}",
            "calibration.marker_in_main.rpy",
        ),
        (
            "[calibration]\nmarker_in_main = {xyz = [0, 0, 1], rpy = [0, 0, 0], q = 1}\n"
            "marker_in_robot = {xyz = [0, 0, 0], rpy = [0, 0, 0]}",
            "calibration.marker_in_main.q",
        ),
        (
            "[calibration]\nmarker_in_main = [0, 0, 1]\n"
            "marker_in_robot = {xyz = [0, 0, 0], rpy = [0, 0, 0]}",
            "calibration.marker_in_main",
        ),
    ],
)
def test_a_bad_calibration_key_is_named(table: str, key: str) -> None:
    with pytest.raises(ConfigError) as err:
        parse_live_config('scenario = "handover"\n' + CAMERAS + table)
    assert err.value.key == key, err.value


@pytest.mark.parametrize(
    ("entry", "key"),
    [
        ("position_var = [0.0, 1e-4, 1e-4]", "cameras[0].position_var"),
        ("position_var = [1e-4, 1e-4]", "cameras[0].position_var"),
        ("position_var = [1e-4, 1e-4, true]", "cameras[0].position_var"),
        ("quaternion_var = [1e-4, 1e-4, 1e-4, 2.0]", "cameras[0].quaternion_var"),
        ('quaternion_var = "small"', "cameras[0].quaternion_var"),
    ],
)
def test_bad_camera_variances_are_named(entry: str, key: str) -> None:
    with pytest.raises(ConfigError) as err:
        parse_live_config(f'scenario = "handover"\n[[cameras]]\nid = "main"\n{entry}\n')
    assert err.value.key == key, err.value


def test_the_calibration_file_is_relative_to_the_configuration(tmp_path: Path) -> None:
    cfg = tmp_path / "cell" / "live.toml"
    cfg.parent.mkdir()
    cfg.write_text(
        'scenario = "handover"\n[[cameras]]\nid = "main"\n[calibration]\nfile = "cal.json"\n'
    )
    assert load_live_config(cfg).calibration_path() == str(cfg.parent.resolve() / "cal.json")
    text = 'scenario = "handover"\n[[cameras]]\nid = "main"\n[calibration]\nfile = "cal.json"\n'
    assert parse_live_config(text).calibration_path() == "cal.json"  # the working directory


# ------------------------------------------------------------------------ live with a file


def _with_file(path: Path, cameras: str = CAMERAS) -> LiveConfig:
    return parse_live_config(
        f'scenario = "handover"\n{cameras}[calibration]\nfile = "{path.as_posix()}"\n'
    )


def test_without_a_file_live_calibrates_on_the_scenario(handover: Handover) -> None:
    config = parse_live_config('scenario = "handover"\n[[cameras]]\nid = "secondary"\n')
    got = live.cell_calibration(config, handover.setup, handover.motion, SKELETON, handover.seed)
    expected = handover.calibration._replace(
        cameras={"secondary": handover.calibration.cameras["secondary"]}
    )
    _same_calibration(got, expected)


def test_a_file_of_the_simulated_set_up_gives_the_same_calibration(
    handover: Handover, tmp_path: Path
) -> None:
    path = tmp_path / "cell.json"
    write_calibration(path, handover.calibration, SKELETON)
    got = live.cell_calibration(
        _with_file(path), handover.setup, handover.motion, SKELETON, handover.seed
    )
    _same_calibration(got, handover.calibration)


def test_the_file_is_taken_whatever_the_scenario_says(handover: Handover, tmp_path: Path) -> None:
    # a real cell's cameras need not be the scenario's
    cal = handover.calibration
    real = cal._replace(cameras={"kinect_left": cal.cameras["main"]})
    path = tmp_path / "cell.json"
    write_calibration(path, real, SKELETON)
    config = _with_file(path, '[[cameras]]\nid = "kinect_left"\n')
    got = live.cell_calibration(config, handover.setup, handover.motion, SKELETON, handover.seed)
    _same_calibration(got, real)
    # without the file the scenario has no such camera
    with pytest.raises(ConfigError) as err:
        live.cell_calibration(
            parse_live_config('scenario = "handover"\n[[cameras]]\nid = "kinect_left"\n'),
            handover.setup,
            handover.motion,
            SKELETON,
            handover.seed,
        )
    assert err.value.key == "cameras.id" and err.value.value == "kinect_left"


def test_a_camera_missing_from_the_file_is_named(handover: Handover, tmp_path: Path) -> None:
    cal = handover.calibration
    path = tmp_path / "cell.json"
    write_calibration(path, cal._replace(cameras={"main": cal.cameras["main"]}), SKELETON)
    with pytest.raises(ConfigError) as err:
        live.cell_calibration(
            _with_file(path), handover.setup, handover.motion, SKELETON, handover.seed
        )
    assert err.value.key == "cameras.id" and err.value.value == "secondary"
    assert str(path) in str(err.value)


def test_a_bad_file_is_named(handover: Handover, tmp_path: Path) -> None:
    doc = calibration_to_dict(handover.calibration, SKELETON)
    doc["cameras"]["secondary"]["quaternion"] = [1.0, 1.0, 0.0, 0.0]
    path = tmp_path / "cell.json"
    path.write_text(json.dumps(doc))
    with pytest.raises(ConfigError) as err:
        live.cell_calibration(
            _with_file(path), handover.setup, handover.motion, SKELETON, handover.seed
        )
    assert err.value.key == "cameras.secondary.quaternion"
    with pytest.raises(ConfigError) as err:
        live.cell_calibration(
            _with_file(tmp_path / "none.json"),
            handover.setup,
            handover.motion,
            SKELETON,
            handover.seed,
        )
    assert err.value.key == "calibration file"


class _Stop(Exception):
    pass


def test_run_live_builds_its_estimator_with_the_selected_calibration(
    monkeypatch: pytest.MonkeyPatch, handover: Handover, tmp_path: Path
) -> None:
    path = tmp_path / "cell.json"
    write_calibration(path, handover.calibration, SKELETON)
    seen: list[Calibration] = []
    select = live.cell_calibration

    def spy(*args: Any) -> Calibration:
        seen.append(select(*args))
        raise _Stop  # before anything starts

    monkeypatch.setattr(live, "cell_calibration", spy)
    with pytest.raises(_Stop):
        live.run_live(_with_file(path))
    _same_calibration(seen[0], handover.calibration)


# ------------------------------------------------------------------------ calibrate, from frames


def _loopback() -> LiveConfig:
    return parse_live_config(LOOPBACK)


def test_the_loopback_calibration_finds_the_scenario_cameras(
    standing: dict[str, list[SkeletonFrame]], handover: Handover
) -> None:
    result = calibrate_standing(standing, _loopback(), handover.scenario, SKELETON)
    assert result.marker == "scenario (loop-back)" and result.main == "main"
    assert result.frames == {"main": len(standing["main"]), "secondary": len(standing["secondary"])}
    for cid, pose in handover.poses.items():
        dist, angle = _distance(result.calibration.cameras[cid].transform, pose)
        assert dist < POSE_TOL_M and angle < POSE_TOL_DEG, (cid, dist, angle)
    main = result.calibration.cameras["main"].transform
    assert _distance(main, handover.poses["main"])[0] < 1e-9  # the noise-free marker
    r = result.secondary["secondary"]
    assert r.rms_residual_m < 0.02 and r.n_points >= 5 * 50
    # what the simulator's set-up measures, from the same still person
    sim = handover.calibration
    assert np.array_equal(result.calibration.tracked, sim.tracked)
    assert result.calibration.body is not None and sim.body is not None
    assert np.array_equal(result.calibration.body, sim.body)
    np.testing.assert_allclose(result.calibration.bones.lengths, sim.bones.lengths, atol=0.005)
    # the variances are the simulated cameras' (the simulator's bank is told the same)
    for cid in ("main", "secondary"):
        got, told = result.calibration.cameras[cid], sim.cameras[cid]
        assert (got.position_var, got.quaternion_var) == (told.position_var, told.quaternion_var)
    json.dumps(calibration_summary(result, "cell.json", SKELETON))


def test_the_configuration_marker_poses_are_used(
    standing: dict[str, list[SkeletonFrame]], handover: Handover
) -> None:
    config = _loopback()
    in_main, in_robot, _ = marker_poses(config, handover.scenario)
    shifted = RigidTransform.from_rpy_xyz([0.0, 0.0, 0.1], [0.05, 0.0, 0.0]) @ in_robot
    config = config.replace(
        calibration=config.calibration.replace(marker_in_main=in_main, marker_in_robot=shifted)
    )
    result = calibrate_standing(standing, config, handover.scenario, SKELETON)
    assert result.marker == "configuration"
    expected = shifted @ in_main.inverse()
    got = result.calibration.cameras["main"].transform
    np.testing.assert_allclose(got.matrix(), expected.matrix(), atol=1e-12)


def test_a_real_cell_needs_its_marker_poses(
    standing: dict[str, list[SkeletonFrame]], handover: Handover
) -> None:
    config = parse_live_config('scenario = "handover"\n' + CAMERAS)
    with pytest.raises(ConfigError) as err:
        calibrate_standing(standing, config, handover.scenario, SKELETON)
    assert err.value.key == "calibration.marker_in_main"


def test_a_camera_without_frames_is_named(
    standing: dict[str, list[SkeletonFrame]], handover: Handover
) -> None:
    with pytest.raises(CalibrationError, match="'secondary' gave no frames"):
        calibrate_standing({"main": standing["main"]}, _loopback(), handover.scenario, SKELETON)


def _frames_like(frames: list[SkeletonFrame], **change: Any) -> list[SkeletonFrame]:
    from dataclasses import replace

    return [replace(f, **change) for f in frames]


def test_a_camera_that_sees_too_few_joints_is_named(
    standing: dict[str, list[SkeletonFrame]], handover: Handover
) -> None:
    few = np.zeros(SKELETON.n_joints, dtype=bool)
    few[:3] = True
    frames = {**standing, "secondary": _frames_like(standing["secondary"], valid=few)}
    with pytest.raises(CalibrationError, match="'secondary' saw only 3 joints"):
        calibrate_standing(frames, _loopback(), handover.scenario, SKELETON)


def test_two_people_in_view_are_refused(
    standing: dict[str, list[SkeletonFrame]], handover: Handover
) -> None:
    frames = {**standing, "main": standing["main"] + _frames_like(standing["main"][:2], body=1)}
    with pytest.raises(CalibrationError, match="'main' saw 2 people"):
        calibrate_standing(frames, _loopback(), handover.scenario, SKELETON)


def test_a_failed_eq18_names_the_secondary_camera(
    standing: dict[str, list[SkeletonFrame]], handover: Handover
) -> None:
    flat = np.zeros((SKELETON.n_joints, 3))  # every joint at one point: no rotation
    frames = {**standing, "secondary": _frames_like(standing["secondary"], positions=flat)}
    with pytest.raises(CalibrationError, match="camera 'secondary' against the main camera"):
        calibrate_standing(frames, _loopback(), handover.scenario, SKELETON)


def test_collect_keeps_the_window_of_the_configured_cameras() -> None:
    clock = [0.0]
    J = SKELETON.n_joints

    def frame(cid: str, stamp: float, arrival: float) -> SkeletonFrame:
        return SkeletonFrame(
            cid, stamp, np.zeros((J, 3)), np.tile([1.0, 0, 0, 0], (J, 1)), np.ones(J, bool), arrival
        )

    queue = [
        frame("main", -0.1, 0.0),  # before the window
        frame("main", 0.8, 0.85),
        frame("main", 0.5, 0.9),  # out of capture order
        frame("other", 0.5, 0.6),  # not a configured camera
        frame("secondary", 1.0, 1.3),  # on the window's edge, late
        frame("secondary", 1.2, 1.25),  # after it
    ]

    def poll(t: float) -> list[SkeletonFrame]:
        out = [f for f in queue if f.arrival <= t]
        for f in out:
            queue.remove(f)
        return out

    def sleep(dt: float) -> None:
        clock[0] += max(dt, 1e-3)

    got = collect_standing(poll, lambda: clock[0], ["main", "secondary"], 1.0, sleep=sleep)
    assert [f.stamp for f in got["main"]] == [0.5, 0.8]
    assert [f.stamp for f in got["secondary"]] == [1.0]
    assert clock[0] >= 1.5 and not queue


def test_the_loopback_person_stands_for_the_window() -> None:
    sc = load_scenario("handover")
    played = standing_scenario(sc, 4.0)
    assert played.tracking.warmup_s == 4.0 and played.seed == sc.seed
    assert played.tracking.cameras == sc.tracking.cameras
    with pytest.raises(ConfigError) as err:
        standing_scenario(sc, 12.0)
    assert err.value.key == "calibration.standing_s"


def test_loopback_body_is_the_recorded_persons(handover: Handover) -> None:
    body = loopback_body(handover.scenario, SKELETON)
    assert handover.calibration.body is not None
    assert np.array_equal(body, handover.calibration.body)


def test_where_calibrate_writes(tmp_path: Path) -> None:
    assert output_path(_loopback(), "x.json") == "x.json"
    with pytest.raises(ConfigError) as err:
        output_path(_loopback(), None)
    assert err.value.key == "calibration.file"
    cfg = tmp_path / "live.toml"
    cfg.write_text(LOOPBACK + '[calibration]\nfile = "cal.json"\n')
    assert output_path(load_live_config(cfg), None) == str(tmp_path.resolve() / "cal.json")


# ------------------------------------------------------------------------ the command line


def test_calibrate_without_a_file_to_write_is_one_line(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    cfg = tmp_path / "live.toml"
    cfg.write_text(LOOPBACK)
    assert main(["calibrate", str(cfg)]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "calibration.file" in err[0] and "--out" in err[0]


def test_calibrate_checks_standing_s_before_it_starts(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    cfg = tmp_path / "live.toml"
    cfg.write_text(LOOPBACK)
    out = str(tmp_path / "cal.json")
    assert main(["calibrate", str(cfg), "--out", out, "--standing-s", "0.5"]) == 2
    assert "calibration.standing_s" in capsys.readouterr().err
    assert main(["calibrate", str(cfg), "--out", out, "--standing-s", "12"]) == 2
    assert "at most 10 s on a loop-back" in capsys.readouterr().err
    with pytest.raises(SystemExit):
        main(["calibrate", str(cfg), "--standing-s", "nan"])
    real = tmp_path / "real.toml"
    real.write_text('scenario = "handover"\n' + CAMERAS)
    assert main(["calibrate", str(real), "--out", out]) == 2
    assert "calibration.marker_in_main" in capsys.readouterr().err
    assert not Path(out).exists()


# ------------------------------------------------------------------------ end to end


@pytest.mark.slow  # publisher processes, seconds of wall-clock time
def test_calibrate_on_the_loopback_then_live_with_its_file(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], monkeypatch: pytest.MonkeyPatch
) -> None:
    cfg = tmp_path / "cell.toml"
    cfg.write_text(
        f'scenario = "handover"\nduration_s = 2.0\n[robot]\nbackend = "sim"\n'
        f"[ur]\nwatchdog_time = 0.1\n"
        f'[transport]\nlisten = ["tcp/127.0.0.1:{_free_port()}"]\n{CAMERAS}'
        '[[publishers]]\ncameras = ["main"]\n[[publishers]]\ncameras = ["secondary"]\n'
        '[calibration]\nfile = "cell-calibration.json"\n'
    )
    assert main(["calibrate", str(cfg), "--standing-s", "2", "--json", "--quiet"]) == 0
    summary = json.loads(capsys.readouterr().out)
    path = tmp_path / "cell-calibration.json"
    assert summary["file"] == str(path.resolve()) and path.is_file()
    assert summary["marker"] == "scenario (loop-back)"
    for cid in ("main", "secondary"):
        assert summary["frames"][cid] >= 0.8 * 30 * 2.0, summary["frames"]
    assert summary["secondary"]["secondary"]["rms_residual_m"] < 0.02
    assert summary["bone_lengths_m"]["neck"] == pytest.approx(0.34, abs=0.01)
    written = read_calibration(path, SKELETON)
    handover = Handover()
    for cid, pose in handover.poses.items():
        dist, angle = _distance(written.cameras[cid].transform, pose)
        assert dist < POSE_TOL_M and angle < POSE_TOL_DEG, (cid, dist, angle)
    # the live run is built with the file's calibration, and runs on it
    config = load_live_config(cfg)
    seen: list[Calibration] = []
    select = live.cell_calibration

    def spy(*args: Any) -> Calibration:
        seen.append(select(*args))
        return seen[-1]

    monkeypatch.setattr(live, "cell_calibration", spy)
    s = live.run_live(config)
    _same_calibration(seen[0], written)
    assert s["ended_by"] == "duration", s
    for cid in ("main", "secondary"):
        assert s["frames"][cid]["applied"] > 0.8 * 30 * 2.0, s["frames"]
    assert s["truth"]["robot_caused_contact_steps"] == 0


def test_the_summary_is_what_the_command_prints(
    standing: dict[str, list[SkeletonFrame]], handover: Handover, capsys: pytest.CaptureFixture[str]
) -> None:
    from hrcsafe.cli import _print_calibration

    result: CellCalibration = calibrate_standing(standing, _loopback(), handover.scenario, SKELETON)
    summary = calibration_summary(result, "cell.json", SKELETON)
    assert set(summary["secondary"]) == {"secondary"}
    assert summary["bone_lengths_m"]["l_elbow"] is None  # never seen while standing
    assert summary["tracked"] == ["pelvis", "neck", "head", "l_shoulder", "r_shoulder"]
    _print_calibration(summary)
    out = capsys.readouterr().out
    assert "eq. 18 secondary -> main: rms residual" in out and "neck 0.3" in out
