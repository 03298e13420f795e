"""Injected faults (hrcsafe.sim.faults): each does to the frames or the loop what it says, and the
safety runtime handles each without a robot-caused contact; the fault campaign's report."""

from __future__ import annotations

import math

import numpy as np
import pytest

from hrcsafe.errors import ConfigError
from hrcsafe.human.skeleton import default_skeleton
from hrcsafe.sim.campaign import fault_table, run_campaign
from hrcsafe.sim.faults import (
    BURST_JUMP_M,
    FAULT_EFFECT_S,
    FAULTS,
    FUTURE_STAMP_S,
    FaultSpec,
    FaultySource,
)
from hrcsafe.sim.loop import simulate
from hrcsafe.sim.scenario import load_scenario
from hrcsafe.tracking.frames import SkeletonFrame
from hrcsafe.tracking.sources import FrameReplay

pytestmark = pytest.mark.slow  # closed-loop runs under faults

SK = default_skeleton()
J = SK.n_joints
OFFSET = 0.5  # sensor time minus loop time [s]


def _frames(n: int = 60, rate: float = 30.0, latency: float = 0.05) -> list[SkeletonFrame]:
    """A camera's frames: capture k at sensor time OFFSET + k / rate, arriving ``latency``
    later; joint j at (j, k, 0) cm."""
    rng = np.random.default_rng(3)
    out = []
    for k in range(n):
        stamp = OFFSET + k / rate
        p = np.stack([np.full(J, 0.01 * k), 0.01 * np.arange(J), np.zeros(J)], axis=1)
        q = np.tile([1.0, 0.0, 0.0, 0.0], (J, 1))
        valid = rng.random(J) < 0.9
        out.append(SkeletonFrame("cam", stamp, p, q, valid, stamp + latency))
    return out


def _through(kind: str, **over) -> tuple[list[SkeletonFrame], list[SkeletonFrame], FaultSpec]:
    """The frames before and after a fault of ``kind`` from loop time 0.5 s for 0.5 s, polled
    every 10 ms up to sensor time 10 s."""
    spec = FaultSpec(kind=kind, start_s=0.5, duration_s=0.5, **over)
    frames = _frames()
    src = FaultySource(FrameReplay(frames), spec, OFFSET, seed=1)
    got = []
    for tau in np.arange(0.0, 10.0, 0.01):
        got.extend(src.poll(float(tau)))
    return frames, got, spec


def _window(f: SkeletonFrame, spec: FaultSpec) -> bool:
    return spec.active(f.stamp - OFFSET)


def test_no_fault_outside_the_window_passes_frames_unchanged() -> None:
    for kind in ("camera_lost", "outlier_burst", "nan_frames", "latency_spike", "camera_stuck"):
        frames, got, spec = _through(kind)
        outside = [f for f in frames if not _window(f, spec)]
        assert all(any(g is f for g in got) for f in outside), kind


def test_a_lost_camera_delivers_nothing_in_the_window() -> None:
    frames, got, spec = _through("camera_lost")
    assert len(got) == len(frames) - sum(_window(f, spec) for f in frames)
    assert not any(_window(g, spec) for g in got)


def test_a_stuck_camera_repeats_its_last_frame_with_new_stamps() -> None:
    frames, got, spec = _through("camera_stuck")
    last = [f for f in frames if f.stamp - OFFSET < spec.start_s][-1]
    stuck = [g for g in got if _window(g, spec)]
    assert len(stuck) == sum(_window(f, spec) for f in frames) > 5
    for g in stuck:
        np.testing.assert_array_equal(g.positions, last.positions)
        np.testing.assert_array_equal(g.valid, last.valid)
    assert len({g.stamp for g in stuck}) == len(stuck)


def test_an_outlier_burst_moves_joints_by_its_jump_lengths() -> None:
    frames, got, spec = _through("outlier_burst")
    jumps = []
    for f, g in zip(frames, got, strict=True):
        d = np.linalg.norm(g.positions - f.positions, axis=1)
        if not _window(f, spec):
            assert not d.any()
            continue
        assert not d[~f.valid].any()
        jumps.extend(d[d > 0].tolist())
    lo, hi = BURST_JUMP_M
    assert len(jumps) > 20 and min(jumps) >= lo - 1e-12 and max(jumps) <= hi + 1e-12


@pytest.mark.parametrize(("kind", "sign"), [("clock_fast", 1.0), ("clock_slow", -1.0)])
def test_a_camera_clock_off_shifts_its_stamps_not_its_arrivals(kind: str, sign: float) -> None:
    frames, got, spec = _through(kind, clock_offset_s=0.5)
    for f, g in zip(frames, got, strict=True):
        shift = sign * 0.5 if _window(f, spec) else 0.0
        assert g.stamp == pytest.approx(f.stamp + shift, abs=1e-12)
        assert g.arrival == f.arrival


def test_one_frame_is_stamped_in_the_future() -> None:
    frames, got, spec = _through("future_frame")
    shifted = [g.stamp - f.stamp for f, g in zip(frames, got, strict=True) if g.stamp != f.stamp]
    assert shifted == [FUTURE_STAMP_S]
    assert spec.end_s == spec.start_s + spec.duration_s


def test_a_latency_spike_delivers_the_frames_late() -> None:
    spec = FaultSpec(kind="latency_spike", start_s=0.5, duration_s=0.5, latency_s=0.3)
    frames = _frames()
    src = FaultySource(FrameReplay(frames), spec, OFFSET, seed=1)
    when: dict[float, float] = {}
    for tau in np.arange(0.0, 10.0, 0.01):
        for g in src.poll(float(tau)):
            when[g.stamp] = float(tau)
    assert len(when) == len(frames)
    for f in frames:
        due = f.arrival + (0.3 if _window(f, spec) else 0.0)
        assert due - 1e-9 <= when[f.stamp] <= due + 0.01 + 1e-9


def test_nan_frames_carry_nan_for_every_joint_seen() -> None:
    frames, got, spec = _through("nan_frames")
    for f, g in zip(frames, got, strict=True):
        if _window(f, spec):
            assert np.isnan(g.positions[f.valid]).all()
            np.testing.assert_array_equal(g.positions[~f.valid], f.positions[~f.valid])


def test_fault_settings_are_checked() -> None:
    with pytest.raises(ConfigError, match=r"faults\.kind"):
        FaultSpec(kind="meteor")  # type: ignore[arg-type]
    with pytest.raises(ConfigError, match=r"faults\.start_s"):
        FaultSpec(kind="camera_lost", start_s=math.nan)
    demo = load_scenario("demo")
    with pytest.raises(ConfigError, match=r"faults\.kind"):
        simulate(demo.with_changes(faults={"kind": "camera_lost"}), "cbf")  # ground truth
    cams = demo.with_changes(tracking={"mode": "cameras"}, faults={"kind": "camera_lost"})
    with pytest.raises(ConfigError, match=r"faults\.camera"):
        simulate(cams.with_changes(faults={"kind": "camera_lost", "camera": "nope"}), "cbf")


@pytest.fixture(scope="module")
def demo_cameras():
    return load_scenario("demo").with_changes(tracking={"mode": "cameras"})


def _run(scenario, kind: str, **over):
    fault = {"kind": kind, "start_s": 1.0, "duration_s": 1.0, **over}
    return simulate(scenario.with_changes(faults=fault), "cbf").summary


def test_the_arm_stops_within_the_watchdog_when_the_loop_dies(demo_cameras) -> None:
    s = _run(demo_cameras, "loop_dies")
    f = s["fault"]
    assert s["safety_events"]["watchdog_stops"] == 1
    assert f["time_to_stop_s"] is not None and f["time_to_stop_s"] <= f["stop_bound_s"]
    assert f["stop_bound_s"] < 0.02 + 3.2 / 10.0 + 0.01  # watchdog + fastest joint / 10 rad/s^2
    assert s["robot_caused_contact_steps"] == 0


def test_overruns_stop_the_robot_and_it_resumes_after(demo_cameras) -> None:
    s = _run(demo_cameras, "overruns")
    ev = s["safety_events"]
    assert ev["overrun_stops"] == 1 and ev["robot_stops"] >= 1 and ev["overruns"] > 50
    assert s["fault"]["time_to_stop_s"] is not None and s["fault"]["time_to_stop_s"] < 0.5
    assert s["task_completed"] and s["robot_caused_contact_steps"] == 0


def test_a_failing_solver_brakes_every_cycle_and_is_counted(demo_cameras) -> None:
    s = _run(demo_cameras, "solver_error")
    assert s["safety_events"]["filter_errors"] == 500  # 1 s at 500 Hz
    # every failed cycle braked; the others braked only where the braking check said so
    assert s["brake_steps"] == 500 + s["safety_events"]["braking_check_stops"]
    assert s["fault"]["time_to_stop_s"] is not None
    assert s["robot_caused_contact_steps"] == 0


def test_both_cameras_lost_brake_after_the_tracker_timeout(demo_cameras) -> None:
    s = _run(demo_cameras, "cameras_lost")
    assert s["brake_steps"] > 0 and s["tracker_invalid_s"] > 0.5
    # the estimate times out 0.2 s after the last frame, then the arm brakes at 15 rad/s^2
    assert s["fault"]["time_to_stop_s"] is not None and s["fault"]["time_to_stop_s"] < 0.6
    assert s["robot_caused_contact_steps"] == 0


@pytest.mark.parametrize("kind", ["clock_fast", "clock_slow", "future_frame", "nan_frames"])
def test_bad_frames_of_one_camera_are_dropped_and_counted(demo_cameras, kind: str) -> None:
    s = _run(demo_cameras, kind)
    dropped = s["tracking_counters"]["frames_dropped_by_reason"]
    late = s["tracking_counters"]["frames_dropped_late"]
    expected = {
        "clock_fast": "future",
        "clock_slow": "backwards",
        "future_frame": "future",
        "nan_frames": "non_finite",
    }[kind]
    assert dropped.get(expected, 0) >= 1 or (kind == "clock_slow" and late > 0)
    assert s["tracker_invalid_s"] == 0.0  # the other camera carries the estimate
    assert s["robot_caused_contact_steps"] == 0 and s["task_completed"]


def test_fault_tables_are_drawn_deterministically() -> None:
    base = load_scenario("demo")
    a = fault_table(base, 3, 7, "camera_lost")
    assert a == fault_table(base, 3, 7, "camera_lost") != fault_table(base, 3, 8, "camera_lost")
    assert 0.5 <= a["start_s"] <= base.duration_s - 1.5 and 0.5 <= a["duration_s"] <= 1.5


def test_the_fault_campaign_reports_every_fault() -> None:
    base = load_scenario("demo").with_changes(duration_s=3.0)
    result = run_campaign(base, 1, ["cbf"], seed=2, faults=True)
    assert list(result["faults"]) == list(FAULTS)
    for kind, per in result["faults"].items():
        e = per["cbf"]
        assert e["runs"] == 1 and e["robot_caused_contact_runs"] == 0, kind
        assert set(e["time_to_stop_s"]) == {"median", "max"}
        assert e["never_stopped_runs"] in (0, 1) and e["stopped_s_total"] >= 0.0
    assert result["faults"]["loop_dies"]["cbf"]["within_stop_bound_runs"] == 1
    assert FAULT_EFFECT_S > 0.2  # covers the tracker timeout
