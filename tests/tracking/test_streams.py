"""TrackerBank on hostile frame streams: arrival order, clocks, dtypes and malformed frames.

Frames are processed with ``process_or_drop(frame, now)``, ``now`` the arrival time on the
sensors' clock, as :class:`~hrcsafe.runtime.estimator.HumanStateEstimator` does.  A frame
stamped after ``now + future_tolerance_s`` must never move the bank's clock (the 1000 s frame
of the issue froze every joint at a stale position), malformed frames are counted by reason,
and whatever arrives, nothing raises and the estimate stays finite.
"""

from __future__ import annotations

import math
from dataclasses import replace
from typing import Any

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from hrcsafe.errors import SensorFrameError
from hrcsafe.geometry.transforms import RigidTransform, quat_exp, quat_multiply
from hrcsafe.human.bones import BoneReference
from hrcsafe.human.skeleton import default_skeleton
from hrcsafe.robot.model import RobotModel
from hrcsafe.runtime.calibration import Calibration
from hrcsafe.runtime.estimator import HumanStateEstimator
from hrcsafe.runtime.settings import EstimatorSettings
from hrcsafe.tracking.bank import TrackerBank
from hrcsafe.tracking.frames import MAX_CAMERA_RANGE_M, SkeletonFrame
from hrcsafe.tracking.lkf import PAPER_LKF_R
from hrcsafe.tracking.qekf import PAPER_EKF_R
from hrcsafe.tracking.results import DROP_REASONS, FrameResult, FrameStatus
from hrcsafe.tracking.settings import FusionCamera, FusionSettings
from hrcsafe.tracking.sources import FrameReplay

SKELETON = default_skeleton()
J = SKELETON.n_joints
RATE = 30.0
TOL = FusionSettings().future_tolerance_s
T_A = RigidTransform.from_rpy_xyz([0.1, -0.2, 2.5], [2.0, 0.5, 1.2])
T_B = RigidTransform.from_rpy_xyz([-0.15, 0.1, -1.9], [-1.5, 1.0, 1.6])
TRANSFORMS = {"A": T_A, "B": T_B}
VAR = {
    "A": (PAPER_LKF_R, PAPER_EKF_R),
    "B": (tuple(2.0 * v for v in PAPER_LKF_R), tuple(2.0 * v for v in PAPER_EKF_R)),
}
#: walking speed [m/s] of the synthetic person: 0.4 m in the half second after the issue's frame
WALK = np.array([0.8, 0.0, 0.0])


class Walker:
    """A person walking at :data:`WALK` whose joints also sway (smooth, known at any time)."""

    def __init__(self, seed: int) -> None:
        rng = np.random.default_rng(seed)
        self.c = rng.uniform(-0.4, 0.4, (J, 3)) + np.array([0.5, 0.0, 1.0])
        self.amp = rng.uniform(0.01, 0.05, (J, 3))
        self.w = 2 * np.pi * rng.uniform(0.2, 0.5, (J, 3))
        self.phase = rng.uniform(0, 2 * np.pi, (J, 3))
        self.omega = rng.uniform(-0.6, 0.6, (J, 3))
        q0 = rng.normal(size=(J, 4))
        self.q0 = q0 / np.linalg.norm(q0, axis=1, keepdims=True)

    def positions(self, t: float) -> np.ndarray:
        return self.c + WALK * t + self.amp * np.sin(self.w * t + self.phase)

    def quaternions(self, t: float) -> np.ndarray:
        return quat_multiply(quat_exp(self.omega * t), self.q0)


def camera_frame(
    truth: Walker, cam: str, t: float, rng: np.random.Generator, stamp: float | None = None
) -> SkeletonFrame:
    """A noisy frame of camera ``cam`` (A or B) captured at ``t``, stamped ``stamp`` (default
    ``t``: a camera whose clock is right)."""
    inv = TRANSFORMS[cam].inverse()
    pv, qv = VAR[cam]
    p = inv.apply(truth.positions(t)) + rng.normal(size=(J, 3)) * np.sqrt(pv)
    q = inv.apply_quat(truth.quaternions(t)) + rng.normal(size=(J, 4)) * np.sqrt(qv)
    q /= np.linalg.norm(q, axis=1, keepdims=True)
    q *= np.where(rng.random((J, 1)) < 0.5, -1.0, 1.0)
    return SkeletonFrame(cam, t if stamp is None else stamp, p, q, np.ones(J, dtype=bool))


def make_bank(**fusion: Any) -> TrackerBank:
    cams = {c: FusionCamera(TRANSFORMS[c], VAR[c][0], VAR[c][1]) for c in ("A", "B")}  # type: ignore[arg-type]
    return TrackerBank(SKELETON, cams, fusion=FusionSettings(**fusion))


def two_cameras(
    truth: Walker, t0: float, t1: float, seed: int, clock_b: float = 0.0
) -> list[tuple[float, SkeletonFrame]]:
    """``(arrival, frame)`` of both cameras at :data:`RATE` over ``[t0, t1)`` in arrival order
    (latencies 20-40 ms; camera B captures 13 ms after A, its clock ``clock_b`` s off)."""
    rng = np.random.default_rng(seed)
    out = []
    for cam, offset, latency in (("A", 0.0, 0.02), ("B", 0.013, 0.04)):
        for k in range(int(np.ceil((t1 - t0 - offset) * RATE))):
            t = t0 + offset + k / RATE
            stamp = t + clock_b if cam == "B" else t
            out.append((t + latency, camera_frame(truth, cam, t, rng, stamp)))
    out.sort(key=lambda x: x[0])
    return out


def estimate_is_sane(bank: TrackerBank, t: float) -> None:
    s = bank.estimate(t)
    if not s.valid:
        return
    m = s.joint_valid
    assert m.any()
    assert s.is_finite(), t
    assert np.isfinite(s.quaternions[m]).all(), t
    assert np.isnan(s.positions[~m]).all()


# ------------------------------------------------------------------------ random streams

#: corruptions inserted into a stream, and the drop reason each must get ("" = not fixed)
CORRUPTIONS = {
    "duplicate": "backwards",
    "future": "future",
    "far_future": "future",
    "past": "",
    "far_past": "",
    "nan": "non_finite",
    "inf": "non_finite",
    "beyond_range": "range",
    "huge": "range",
    "short_positions": "shape",
    "quaternion_shape": "shape",
    "valid_shape": "shape",
    "valid_dtype": "shape",
    "list_positions": "shape",
    "scaled_quaternion": "quaternion",
    "zero_quaternion": "quaternion",
    "nan_quaternion": "quaternion",
    "not_a_frame": "shape",
    "unknown_camera": "unknown_camera",
    "nan_stamp": "stamp",
    "text_stamp": "stamp",
    "int_overflow_stamp": "stamp",
}


#: the stream's own frames: fused, or dropped for their order (permuted, or after a frame
#: stamped in the past of the same camera)
CLEAN = "clean"


def corrupt(kind: str, f: SkeletonFrame, now: float, rng: np.random.Generator) -> object:
    """A frame (or not) made from the clean frame ``f`` for the time ``now``."""
    j = int(rng.choice(np.flatnonzero(f.valid)))  # a valid joint
    p, q = f.positions.copy(), f.quaternions.copy()
    if kind == "duplicate":
        return f
    if kind == "future":
        return replace(f, stamp=now + TOL + float(rng.uniform(1e-6, 0.6)))
    if kind == "far_future":
        return replace(f, stamp=now + 1000.0)
    if kind == "past":
        return replace(f, stamp=now - float(rng.uniform(0.0, 0.6)))
    if kind == "far_past":
        return replace(f, stamp=now - 1000.0)
    if kind in ("nan", "inf", "beyond_range", "huge"):
        value = {"nan": np.nan, "inf": -np.inf, "beyond_range": 25.0, "huge": 1e9}[kind]
        p[j, int(rng.integers(3))] = value
        return replace(f, positions=p)
    if kind == "short_positions":
        return replace(f, positions=p[:-1])
    if kind == "quaternion_shape":
        return replace(f, quaternions=q[:, :3])
    if kind == "valid_shape":
        return replace(f, valid=f.valid[:-1])
    if kind == "valid_dtype":
        return replace(f, valid=f.valid.astype(int))
    if kind == "list_positions":
        return replace(f, positions=p.tolist())
    if kind == "scaled_quaternion":
        q[j] *= 1.5
        return replace(f, quaternions=q)
    if kind == "zero_quaternion":
        q[j] = 0.0
        return replace(f, quaternions=q)
    if kind == "nan_quaternion":
        q[j, 0] = np.nan
        return replace(f, quaternions=q)
    if kind == "not_a_frame":
        return [None, "frame", {"camera_id": "A"}, 42, p][int(rng.integers(5))]
    if kind == "unknown_camera":
        return replace(f, camera_id=["C", "", 7, None][int(rng.integers(4))])
    if kind == "nan_stamp":
        return replace(f, stamp=[math.nan, math.inf, -math.inf][int(rng.integers(3))])
    if kind == "text_stamp":
        return replace(f, stamp="t=0.1")
    if kind == "int_overflow_stamp":
        return replace(f, stamp=10**400)
    raise AssertionError(kind)


def build_stream(
    seed: int,
    n: int,
    gap_at: int,
    gap_s: float,
    swaps: list[int],
    events: list[tuple[str, int]],
    p_float32: float,
    p_occluded: float,
) -> list[tuple[float, object, str]]:
    """``(now, frame, expected)`` in processing order; ``expected`` is the drop reason of a
    corrupted frame ("" when not fixed), :data:`CLEAN` for the stream's own frames."""
    rng = np.random.default_rng(seed)
    truth = Walker(seed)
    clean: list[tuple[float, SkeletonFrame]] = []
    for cam, offset in (("A", 0.0), ("B", 0.011)):
        for k in range(n):
            t = offset + k / RATE + (gap_s if k >= gap_at else 0.0)
            f = camera_frame(truth, cam, t, rng)
            if rng.random() < p_occluded:  # occluded joints may hold anything
                v = rng.random(J) < 0.7
                v[rng.integers(J)] = True
                p = f.positions.copy()
                p[~v] = rng.choice([np.nan, np.inf, 1e12])
                q = f.quaternions.copy()
                q[~v] = 0.0
                f = replace(f, positions=p, quaternions=q, valid=v)
            if rng.random() < p_float32:
                f = replace(
                    f,
                    positions=f.positions.astype(np.float32),
                    quaternions=f.quaternions.astype(np.float32),
                )
            clean.append((t + float(rng.uniform(0.005, 0.12)), f))
    clean.sort(key=lambda x: x[0])
    for s in swaps:  # arrival order permuted further (arrival times stay increasing)
        i = s % (len(clean) - 1)
        (a0, f0), (a1, f1) = clean[i], clean[i + 1]
        clean[i], clean[i + 1] = (a0, f1), (a1, f0)
    # (now, frame, expected drop reason, clean)
    stream: list[tuple[float, object, str, bool]] = []
    now = -math.inf
    for arrival, f in clean:  # a frame never arrives before it is captured
        now = max(now, arrival, f.stamp + 0.005)
        stream.append((now, f, CLEAN, True))
    for kind, pos in events:
        i = pos % (len(stream) + 1)
        now = stream[i - 1][0] if i > 0 else stream[0][0]
        if kind == "duplicate":  # a clean frame processed before, again
            earlier = [e[1] for e in stream[:i] if e[3]]
            if not earlier:
                continue
            template = earlier[int(rng.integers(len(earlier)))]
        else:
            template = clean[int(rng.integers(len(clean)))][1]
        frame = corrupt(kind, template, now, rng)  # type: ignore[arg-type]
        stream.insert(i, (now, frame, CORRUPTIONS[kind], False))
    return [(now, f, e) for now, f, e, _ in stream]


@settings(max_examples=150, deadline=None, database=None)
@given(
    seed=st.integers(0, 2**32 - 1),
    n=st.integers(3, 30),
    gap_at=st.integers(0, 30),
    gap_s=st.sampled_from([0.0, 0.1, 0.3, 1.0]),
    swaps=st.lists(st.integers(0, 10**6), max_size=12),
    events=st.lists(st.tuples(st.sampled_from(sorted(CORRUPTIONS)), st.integers(0, 10**6))),
    p_float32=st.sampled_from([0.0, 0.3, 1.0]),
    p_occluded=st.sampled_from([0.0, 0.2]),
)
def test_any_stream_is_fused_or_counted_and_never_moves_the_clock_ahead(
    seed: int,
    n: int,
    gap_at: int,
    gap_s: float,
    swaps: list[int],
    events: list[tuple[str, int]],
    p_float32: float,
    p_occluded: float,
) -> None:
    stream = build_stream(seed, n, gap_at, gap_s, swaps, events, p_float32, p_occluded)
    bank = make_bank()
    newest_applied = -math.inf
    max_now = -math.inf
    for i, (now, frame, expected) in enumerate(stream):
        assert now >= max_now  # the arrival clock never goes back
        max_now = now
        before, t_before = bank._state.buf.copy(), bank.time
        res = bank.process_or_drop(frame, now)  # type: ignore[arg-type]
        assert isinstance(res, FrameResult) and isinstance(res.status, FrameStatus)
        if expected == CLEAN:
            assert res.drop_reason in ("", "backwards", "late"), (i, res)
        elif expected:
            assert res.status is FrameStatus.DROPPED_INVALID, (i, expected, res)
            assert res.drop_reason == expected, (i, expected, res)
        if res.status is FrameStatus.DROPPED_INVALID:
            assert res.drop_reason in DROP_REASONS
        elif res.status is FrameStatus.DROPPED_LATE:
            assert res.drop_reason == "late"
        else:
            assert res.drop_reason == ""
            assert res.stamp <= now + TOL  # nothing from the future is fused
            newest_applied = max(newest_applied, res.stamp)
        if res.status in (FrameStatus.DROPPED_INVALID, FrameStatus.DROPPED_LATE):
            np.testing.assert_array_equal(bank._state.buf, before)
            assert bank.time == t_before
        c = bank.counters
        assert c.frames_received == i + 1
        assert c.frames_received == (
            c.frames_applied + c.frames_dropped_late + c.frames_dropped_invalid
        ), c
        assert c.frames_dropped_invalid == sum(c.drop_reasons.values())
        assert set(c.drop_reasons) <= set(DROP_REASONS)
        assert bank.time == newest_applied
        assert bank.time <= max_now + TOL
    c = bank.counters
    for reason in DROP_REASONS:  # every expected drop was counted under its reason
        assert c.drop_reasons[reason] >= sum(e == reason for _, _, e in stream)
    for dt in (0.0, 0.01, 0.1, 0.3, 1000.0):
        estimate_is_sane(bank, max_now + dt)


# ------------------------------------------------------------------------ the issue's case


def _run_issue_case(with_now: bool) -> tuple[TrackerBank, Walker, list[FrameResult]]:
    """0.5 s of both cameras, then camera A delivers one frame (captured at 0.5 s) stamped
    1000 s, then normal frames until 1.0 s; each processed at its arrival time."""
    truth = Walker(100)
    stream = two_cameras(truth, 0.0, 1.0, seed=101)
    rng = np.random.default_rng(102)
    bad = camera_frame(truth, "A", 0.5, rng, stamp=1000.0)
    i = next(k for k, (arrival, _) in enumerate(stream) if arrival > 0.5)
    stream.insert(i, (0.5, bad))
    bank = make_bank()
    results = [bank.process_or_drop(f, arrival if with_now else None) for arrival, f in stream]
    return bank, truth, results


def test_a_frame_stamped_1000_s_is_dropped_and_tracking_goes_on() -> None:
    bank, truth, results = _run_issue_case(with_now=True)
    bad = [r for r in results if r.stamp == 1000.0]
    assert len(bad) == 1 and bad[0].status is FrameStatus.DROPPED_INVALID
    assert bad[0].drop_reason == "future"
    c = bank.counters
    assert c.drop_reasons["future"] == 1 and c.frames_dropped_invalid == 1
    assert c.frames_applied == len(results) - 1 and c.frames_dropped_late == 0
    assert bank.time < 1.0
    s = bank.estimate(1.0)
    assert s.valid and s.joint_valid.all()
    err = np.linalg.norm(s.positions - truth.positions(1.0), axis=1)
    assert err.max() < 0.03, err  # [m]
    assert not bank.estimate(900.0).valid


def test_without_now_the_1000_s_frame_freezes_the_estimate() -> None:
    """The scenario discriminates: the old behaviour (no clock check) fails the 3 cm bound."""
    bank, truth, _ = _run_issue_case(with_now=False)
    assert bank.time == 1000.0
    assert bank.counters.frames_dropped_late > 0  # every later frame is "too old"
    s = bank.estimate(1.0)
    if s.valid:
        err = np.linalg.norm(s.positions - truth.positions(1.0), axis=1)
        assert err.max() > 0.3, err  # stale: the person walked 0.4 m since


# ------------------------------------------------------------------------ camera clocks


def _two_camera_results(clock_b: float) -> tuple[TrackerBank, dict[str, list[FrameResult]]]:
    stream = two_cameras(Walker(200), 0.0, 1.5, seed=201, clock_b=clock_b)
    bank = make_bank()
    out: dict[str, list[FrameResult]] = {"A": [], "B": []}
    for arrival, f in stream:
        out[f.camera_id].append(bank.process_or_drop(f, arrival))
    return bank, out


def test_a_camera_clock_half_a_second_fast_is_refused_and_the_other_camera_kept() -> None:
    bank, res = _two_camera_results(clock_b=0.5)
    assert all(r.status is FrameStatus.DROPPED_INVALID for r in res["B"])
    assert {r.drop_reason for r in res["B"]} == {"future"}
    assert all(r.status is FrameStatus.APPLIED for r in res["A"])
    c = bank.counters
    assert c.frames_applied == len(res["A"]) and c.frames_dropped_late == 0
    assert c.drop_reasons["future"] == len(res["B"])
    assert bank.time == res["A"][-1].stamp
    assert bank.estimate(1.5).valid


def test_a_camera_clock_half_a_second_slow_is_late_and_the_other_camera_kept() -> None:
    bank, res = _two_camera_results(clock_b=-0.5)
    assert all(r.status is FrameStatus.DROPPED_LATE for r in res["B"])
    assert {r.drop_reason for r in res["B"]} == {"late"}
    assert all(r.status is FrameStatus.APPLIED for r in res["A"])
    c = bank.counters
    assert c.frames_applied == len(res["A"])
    assert c.frames_dropped_late == len(res["B"]) and c.frames_dropped_invalid == 0
    assert bank.time == res["A"][-1].stamp


# ------------------------------------------------------------------------ dtypes and values


def test_float32_frames_are_applied_like_float64_frames() -> None:
    stream = two_cameras(Walker(300), 0.0, 1.0, seed=301)
    f32 = [
        (
            a,
            replace(
                f,
                positions=f.positions.astype(np.float32),
                quaternions=f.quaternions.astype(np.float32),
            ),
        )
        for a, f in stream
    ]
    # the same values in float64 (exactly), and the original float64 frames
    cast = [
        (
            a,
            replace(
                f,
                positions=f.positions.astype(np.float64),
                quaternions=f.quaternions.astype(np.float64),
            ),
        )
        for a, f in f32
    ]
    banks = {name: make_bank() for name in ("f32", "cast", "f64")}
    for name, frames in (("f32", f32), ("cast", cast), ("f64", stream)):
        for arrival, f in frames:
            assert banks[name].process_or_drop(f, arrival).status is FrameStatus.APPLIED
    np.testing.assert_array_equal(banks["f32"]._state.buf, banks["cast"]._state.buf)
    a, b = banks["f32"].estimate(1.0), banks["f64"].estimate(1.0)
    assert a.valid and a.joint_valid.all()
    np.testing.assert_allclose(a.positions, b.positions, rtol=0, atol=1e-6)
    np.testing.assert_allclose(a.quaternions, b.quaternions, rtol=0, atol=1e-6)


def test_a_valid_joint_a_billion_metres_away_is_dropped_as_range() -> None:
    rng = np.random.default_rng(400)
    f = camera_frame(Walker(400), "A", 0.1, rng)
    p = f.positions.copy()
    p[6, 2] = 1e9
    bank = make_bank()
    res = bank.process_or_drop(replace(f, positions=p), 0.2)
    assert res.status is FrameStatus.DROPPED_INVALID and res.drop_reason == "range"
    assert bank.counters.drop_reasons["range"] == 1
    assert not bank.estimate(0.1).valid  # nothing was fused
    with pytest.raises(SensorFrameError, match="beyond"):
        bank.process(replace(f, positions=p), 0.2)
    # the limit itself is in range; an invalid joint may be anywhere
    p[6, 2] = MAX_CAMERA_RANGE_M
    assert bank.process_or_drop(replace(f, positions=p), 0.2).status is FrameStatus.APPLIED
    p[6, 2] = 1e9
    v = f.valid.copy()
    v[6] = False
    g = replace(f, stamp=0.15, positions=p, valid=v)
    assert bank.process_or_drop(g, 0.2).status is FrameStatus.APPLIED


def test_a_stamp_too_large_for_a_float_is_dropped() -> None:
    f = camera_frame(Walker(450), "A", 0.1, np.random.default_rng(450))
    bank = make_bank()
    res = bank.process_or_drop(replace(f, stamp=10**400), 0.2)  # float() overflows
    assert res.status is FrameStatus.DROPPED_INVALID and res.drop_reason == "stamp"
    assert math.isnan(res.stamp)
    with pytest.raises(SensorFrameError, match="not a number"):
        bank.process(replace(f, stamp=10**400), 0.2)


def test_process_raises_for_a_future_frame_when_now_is_given() -> None:
    rng = np.random.default_rng(500)
    truth = Walker(500)
    bank = make_bank()
    bank.process(camera_frame(truth, "A", 0.0, rng), now=0.02)
    before = bank._state.buf.copy()
    future = camera_frame(truth, "A", 0.1, rng, stamp=0.1)
    with pytest.raises(SensorFrameError, match="future_tolerance_s"):
        bank.process(future, now=0.1 - TOL - 1e-6)
    np.testing.assert_array_equal(bank._state.buf, before)
    assert bank.time == 0.0
    # within the tolerance (the boundary included) it is fused; without now, it always is
    assert bank.process(future, now=0.1 - TOL).status is FrameStatus.APPLIED
    later = camera_frame(truth, "A", 0.2, rng, stamp=1000.0)
    assert bank.process(later).status is FrameStatus.APPLIED


def test_the_estimator_processes_frames_at_its_sensor_time(ur5: RobotModel) -> None:
    """``HumanStateEstimator.update`` passes the sensors' time to the bank: a frame stamped
    1000 s is dropped whatever the offset between the runtime's and the sensors' clocks."""
    offset = 5.0  # sensor clock = runtime clock + 5 s
    truth = Walker(600)
    rng = np.random.default_rng(601)
    frames = []
    for k in range(30):
        t = k / RATE
        f = camera_frame(truth, "A", t, rng, stamp=t + offset)
        frames.append(replace(f, arrival=t + offset + 0.03))
    bad = camera_frame(truth, "A", 0.5, rng, stamp=1000.0)
    frames.append(replace(bad, arrival=0.5 + offset + 0.01))
    cal = Calibration(
        {"A": FusionCamera(T_A, VAR["A"][0], VAR["A"][1])},  # type: ignore[arg-type]
        BoneReference(np.full(J, np.nan), SKELETON),  # no Skeleton Bones corrections
        np.ones(J, dtype=bool),
    )
    est = HumanStateEstimator(
        SKELETON, ur5, cal, EstimatorSettings(), 0.1, [FrameReplay(frames)], sensor_offset_s=offset
    )
    q = np.array([0.0, -1.8, 1.8, -1.57, -1.57, 0.0])
    for t in np.arange(0.0, 1.05, 0.04):  # to 1.04 s: every frame has arrived
        s = est.update(float(t), q)
    c = est.counters.bank
    assert c.frames_received == len(frames)
    assert c.drop_reasons["future"] == 1 and c.frames_applied == len(frames) - 1
    assert est.bank.time < 1.0 + offset
    assert s.valid and s.joint_valid.all()
    err = np.linalg.norm(s.positions - truth.positions(float(t)), axis=1)
    assert err.max() < 0.03, err
