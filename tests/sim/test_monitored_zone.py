"""People who leave: a person who walks out of the cameras' view beyond the monitored zone
(``tracking.exit_radius_m``) is forgotten and the arm finishes its task; without the zone, or
with a camera that falls silent, the arm stays braked (somebody lost may be anywhere)."""

from __future__ import annotations

import copy
from pathlib import Path

import numpy as np
import pytest

from hrcsafe.human.skeleton import default_skeleton
from hrcsafe.sim.cameras import CameraConfig, SimulatedCamera
from hrcsafe.sim.loop import simulate
from hrcsafe.sim.scenario import Scenario, load_scenario, parse_data

pytestmark = pytest.mark.slow  # closed-loop runs with cameras

SK = default_skeleton()


#: the scenario of examples/people-who-leave.toml (the demo's arm and path; a person 2.8 m in
#: front who walks away to 6 m, out of the two cameras' 5.5 m range, before the task is done)
EXAMPLE = Path(__file__).resolve().parents[2] / "examples" / "people-who-leave.toml"


def _leaving(exit_radius: float, loss: list[list[float]] | None = None) -> Scenario:
    """The example with the monitored zone's radius ``exit_radius`` [m] (0: off) and the
    secondary camera's ``loss`` windows."""
    raw = copy.deepcopy(load_scenario(EXAMPLE).raw)
    raw["tracking"]["exit_radius_m"] = exit_radius
    if loss is not None:
        raw["tracking"]["cameras"][1]["loss_windows"] = loss
    return parse_data(raw, "a person who leaves")


def test_a_camera_with_a_range_and_heartbeats_sends_frames_of_nobody() -> None:
    sc = _leaving(2.5)
    from hrcsafe.sim.humans import build_human
    from hrcsafe.sim.perception import tracking_setup

    motion = build_human(sc.human, SK, sc.robot.base.inverse(), until_s=7.0)
    cfg: CameraConfig = tracking_setup(sc.tracking, 0).cameras[0]
    assert cfg.heartbeat and cfg.max_range_m == 5.5
    frames = SimulatedCamera(cfg, motion, None, SK).poll(6.0)
    seen = np.array([f.valid.any() for f in frames])
    stamps = np.array([f.stamp for f in frames])
    assert seen[:10].all() and not seen[-10:].any()  # in view, then gone: heartbeats only
    assert np.all(np.diff(stamps) > 0) and len(frames) > 150  # one frame per capture
    last_seen = stamps[seen].max()
    joints = motion.state(last_seen).positions
    nearest = np.linalg.norm(joints - cfg.pose.translation, axis=1).min()
    assert 5.3 < nearest <= 5.5  # last seen as the nearest joint leaves the range
    without = SimulatedCamera(cfg.replace(heartbeat=False), motion, None, SK).poll(6.0)
    assert len(without) == int(seen.sum())  # nothing for the captures that see nobody


def test_the_arm_finishes_after_the_person_left_the_zone() -> None:
    left = simulate(_leaving(2.5), "cbf").summary
    assert left["task_completed"] and left["tracker_invalid_s"] < 0.05
    assert left["people_left"] == 1 and left["contact_steps"] == 0
    # without the zone the person who left may be anywhere: the arm brakes and waits
    stays = simulate(_leaving(0.0), "cbf").summary
    assert not stays["task_completed"] and stays["tracker_invalid_s"] > 3.0
    assert stays["people_left"] == 0


def test_a_silent_camera_keeps_the_arm_braked_after_the_person_left() -> None:
    # the secondary camera dies just as the person walks out: nobody can tell they left
    sc = _leaving(2.5, loss=[[1.0, 7.0]])
    s = simulate(sc, "cbf").summary
    assert not s["task_completed"] and s["people_left"] == 0 and s["tracker_invalid_s"] > 3.0
