"""Walking people (hrcsafe.human.walk) and parts / loops of recordings (ViconRecording.clip)."""

from __future__ import annotations

import copy

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from hrcsafe.errors import ConfigError, ScenarioError
from hrcsafe.human.scripted import ScriptedReach
from hrcsafe.human.skeleton import default_skeleton
from hrcsafe.human.vicon import RecordingRegistry
from hrcsafe.human.walk import MAX_WALK_SPEED, Walking, WalkPath
from hrcsafe.sim.humans import build_human
from hrcsafe.sim.scenario import load_scenario, parse_data

SK = default_skeleton()


def path3() -> WalkPath:
    return WalkPath(
        np.array([[2.0, 1.0], [0.5, 0.5], [0.5, 0.5], [2.5, -1.0]]),
        np.array([1.4, 1.0, 1.8]),
        np.array([0.5, 1.0, 0.3, 0.0]),
    )


def test_the_walk_reaches_each_waypoint_at_rest_when_planned() -> None:
    w = path3()
    lengths = np.linalg.norm(np.diff(w.waypoints, axis=0), axis=1)
    t1 = 0.5 + 15 / 8 * lengths[0] / 1.4  # arrival at waypoint 1
    t3 = t1 + 1.0 + 0.0 + 0.3 + 15 / 8 * lengths[2] / 1.8
    assert w.duration == pytest.approx(t3, abs=1e-12)
    for t, k in ((0.0, 0), (0.5, 0), (t1, 1), (t1 + 1.0, 1), (t3, 3), (t3 + 5.0, 3)):
        p, v, _a = w.at(t)
        np.testing.assert_allclose(p[:2], w.waypoints[k], atol=1e-12)
        np.testing.assert_allclose(v, 0.0, atol=1e-9)
        assert p[2] == 0.0
    # peak speed of each segment is its speed
    ts = np.linspace(0.0, t3, 20001)
    speeds = np.array([np.linalg.norm(w.at(float(t))[1]) for t in ts])
    assert speeds.max() == pytest.approx(1.8, rel=1e-6)
    first = ts < t1
    assert speeds[first].max() == pytest.approx(1.4, rel=1e-6)


def test_velocity_and_acceleration_are_the_derivatives_of_the_position() -> None:
    w = path3()
    rng = np.random.default_rng(3)
    h = 1e-5
    for t in rng.uniform(0.0, w.duration, 50):
        _p, v, a = w.at(float(t))
        pp, vp, _ = w.at(float(t) + h)
        pm, vm, _ = w.at(float(t) - h)
        np.testing.assert_allclose(v, (pp - pm) / (2 * h), atol=1e-6)
        np.testing.assert_allclose(a, (vp - vm) / (2 * h), atol=1e-4)
    ts = rng.uniform(-1.0, w.duration + 1.0, 40)
    np.testing.assert_allclose(
        w.positions(ts), np.array([w.at(float(t))[0] for t in ts]), atol=1e-12
    )


def test_a_walking_person_is_the_standing_one_translated() -> None:
    reach = ScriptedReach(
        target=(0.5, 0.2, 0.5), pelvis=(0.9, 0.3, 0.2), skeleton=SK, t_start=1.0, hold_s=0.5
    )
    path = WalkPath(np.array([[2.0, 2.0], [0.9, 0.3]]), np.array([1.5]), np.array([0.2, 0.0]))
    walker = Walking(reach, path, (0.9, 0.3, 0.2))
    assert walker.duration == max(reach.duration, path.duration)
    for t in (0.0, 0.4, 0.9, 1.3, 3.0):
        s0, s1 = reach.state(t), walker.state(t)
        p, v, a = path.at(t)
        shift = p - np.array([0.9, 0.3, 0.0])
        np.testing.assert_allclose(s1.positions, s0.positions + shift, atol=1e-12)
        np.testing.assert_allclose(s1.velocities, s0.velocities + v, atol=1e-12)
        np.testing.assert_allclose(s1.accelerations, s0.accelerations + a, atol=1e-12)
        np.testing.assert_array_equal(s1.quaternions, s0.quaternions)
        np.testing.assert_array_equal(s1.omega, s0.omega)
        np.testing.assert_allclose(walker.joint_positions(t)[0], s1.positions, atol=1e-12)
    ts = np.array([0.0, 0.4, 0.9, 1.3])
    many, valid = walker.joint_positions_many(ts)
    for k, t in enumerate(ts):
        np.testing.assert_allclose(many[k], walker.state(float(t)).positions, atol=1e-12)
    assert valid.all()


@settings(max_examples=60, deadline=None)
@given(
    k=st.integers(1, 5),
    bad=st.sampled_from(["nan", "speed0", "fast", "wait", "count"]),
)
def test_bad_walks_are_refused(k: int, bad: str) -> None:
    w = np.zeros((k + 1, 2))
    w[:, 0] = np.arange(k + 1)
    v = np.ones(k)
    s = np.zeros(k + 1)
    if bad == "nan":
        w[-1, 1] = np.nan
    elif bad == "speed0":
        v[-1] = 0.0
    elif bad == "fast":
        v[0] = MAX_WALK_SPEED + 0.1
    elif bad == "wait":
        s[0] = -1.0
    else:
        v = np.ones(k + 1)
    with pytest.raises(ConfigError):
        WalkPath(w, v, s)


# ---- the scenario format --------------------------------------------------------------


def test_a_scenario_walk_carries_the_person() -> None:
    base = load_scenario("around")
    raw = copy.deepcopy(base.raw)
    raw["human"]["walk"] = [
        {"xy": [1.5, 1.8], "wait_s": 0.2},
        {"xy": [0.15, 0.75], "speed": 1.4, "wait_s": 1.5},
        {"xy": [1.8, 2.2], "speed": 1.5},
    ]
    sc = parse_data(raw, "walk")
    motion = build_human(sc.human, SK, sc.robot.base.inverse())
    still = build_human(base.human, SK, base.robot.base.inverse())
    pelvis = SK.joint_index("pelvis")
    p0 = motion.state(0.0).positions[pelvis]
    np.testing.assert_allclose(
        p0[:2] - still.state(0.0).positions[pelvis][:2], [1.35, 1.05], atol=1e-9
    )
    end = motion.state(motion.duration + 1.0).positions[pelvis]
    np.testing.assert_allclose(end[:2] - [0.15, 0.75], [1.65, 1.45], atol=0.05)
    raw["human"]["walk"][1].pop("speed")
    with pytest.raises(ScenarioError, match=r"human\.walk\[1\]\.speed"):
        parse_data(raw, "walk")
    raw["human"]["walk"][1]["speed"] = 9.0
    with pytest.raises(ScenarioError, match=r"human\.walk\[1\]\.speed"):
        parse_data(raw, "walk")


# ---- parts and loops of recordings ----------------------------------------------------


@pytest.fixture(scope="module")
def stacking():  # type: ignore[no-untyped-def]
    return RecordingRegistry.discover().load("CollaborativeStacking-0")


def test_a_clip_plays_its_part_once_then_holds(stacking) -> None:  # type: ignore[no-untyped-def]
    full = stacking.motion()
    clip = stacking.clip(2.0, 5.0)
    for t in (0.0, 1.0, 2.9):
        np.testing.assert_allclose(
            clip.joint_positions(t)[0], full.joint_positions(2.0 + t)[0], atol=1e-3
        )
    np.testing.assert_allclose(
        clip.joint_positions(8.0)[0], full.joint_positions(5.0)[0], atol=1e-3
    )
    with pytest.raises(ConfigError, match="end_s"):
        stacking.clip(5.0, 2.0)
    with pytest.raises(ConfigError, match="loop_blend_s"):
        stacking.clip(2.0, 3.0, loop_until_s=10.0, blend_s=0.6)


def test_a_loop_repeats_and_blends_without_a_jump(stacking) -> None:  # type: ignore[no-untyped-def]
    full = stacking.motion()
    start, end, blend = 3.0, 7.0, 0.5
    loop = stacking.clip(start, end, loop_until_s=20.0, blend_s=blend)
    cycle = end - start - blend
    assert loop.duration >= 20.0
    # away from the blends, repetition r plays the recording
    for u in (1.0, 2.0, 3.0):
        for r in range(3):
            np.testing.assert_allclose(
                loop.joint_positions(r * cycle + u)[0],
                full.joint_positions(start + u)[0],
                atol=2e-3,
            )
    # through a blend the joints move no faster than the recording itself does, plus the
    # difference between the end's and the start's poses spread over the blend
    ts = np.arange(cycle - 0.2, cycle + blend + 0.2, 0.001)
    pos = loop.joint_positions_many(ts)[0]
    step = np.nanmax(np.linalg.norm(np.diff(pos, axis=0), axis=2)) / 0.001  # (no legs)
    gap = np.linalg.norm(
        full.joint_positions(end)[0] - full.joint_positions(start + blend)[0], axis=1
    )
    rec = full.joint_positions_many(np.arange(start, end, 0.001))[0]
    rec_speed = np.nanmax(np.linalg.norm(np.diff(rec, axis=0), axis=2)) / 0.001
    assert np.isfinite(step)
    assert step <= rec_speed + 1.875 * np.nanmax(gap) / blend + 0.05
