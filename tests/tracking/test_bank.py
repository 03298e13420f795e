"""TrackerBank: asynchronous two-camera fusion, re-ordering, timeouts, gates and bad frames."""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import replace

import numpy as np
import pytest

from hrcsafe.errors import ConfigError, SensorFrameError, TrackingError
from hrcsafe.geometry.transforms import (
    RigidTransform,
    quat_conjugate,
    quat_exp,
    quat_log,
    quat_multiply,
)
from hrcsafe.human.skeleton import default_skeleton
from hrcsafe.tracking.bank import TrackerBank
from hrcsafe.tracking.frames import SkeletonFrame
from hrcsafe.tracking.lkf import PAPER_LKF_R
from hrcsafe.tracking.qekf import PAPER_EKF_R
from hrcsafe.tracking.results import FrameStatus
from hrcsafe.tracking.settings import FusionCamera, FusionSettings, GateSettings

SKELETON = default_skeleton()
J = SKELETON.n_joints
RATE = 30.0
# camera -> robot base transforms of the main (A) and the secondary (B) camera
T_A = RigidTransform.from_rpy_xyz([0.1, -0.2, 2.5], [2.0, 0.5, 1.2])
T_B = RigidTransform.from_rpy_xyz([-0.15, 0.1, -1.9], [-1.5, 1.0, 1.6])
VAR_A = (PAPER_LKF_R, PAPER_EKF_R)
VAR_B = (tuple(2.0 * v for v in PAPER_LKF_R), tuple(2.0 * v for v in PAPER_EKF_R))


class Truth:
    """Smooth motion of every joint: sinusoidal positions, constant-rate bone rotations."""

    def __init__(self, seed: int) -> None:
        rng = np.random.default_rng(seed)
        self.c = rng.uniform(-0.5, 0.5, (J, 3)) + np.array([0.8, 0.0, 1.0])
        self.amp = rng.uniform(0.03, 0.12, (J, 3))
        self.w = 2 * np.pi * rng.uniform(0.2, 0.6, (J, 3))
        self.phase = rng.uniform(0, 2 * np.pi, (J, 3))
        self.omega = rng.uniform(-0.8, 0.8, (J, 3))
        q0 = rng.normal(size=(J, 4))
        self.q0 = q0 / np.linalg.norm(q0, axis=1, keepdims=True)

    def positions(self, t: float) -> np.ndarray:
        return self.c + self.amp * np.sin(self.w * t + self.phase)

    def quaternions(self, t: float) -> np.ndarray:
        return quat_multiply(quat_exp(self.omega * t), self.q0)


def make_frames(
    truth: Truth,
    camera_id: str,
    transform: RigidTransform,
    var: tuple[tuple[float, ...], tuple[float, ...]],
    t0: float,
    t1: float,
    seed: int,
    offset: float = 0.0,
    latency: float = 0.03,
    valid: Callable[[float], np.ndarray] | None = None,
) -> list[SkeletonFrame]:
    """Noisy camera-frame frames at RATE from ``t0 + offset`` to ``t1`` (exclusive)."""
    rng = np.random.default_rng(seed)
    inv = transform.inverse()
    frames = []
    for k in range(int(np.ceil((t1 - t0 - offset) * RATE))):
        t = t0 + offset + k / RATE
        p = inv.apply(truth.positions(t)) + rng.normal(size=(J, 3)) * np.sqrt(var[0])
        q = inv.apply_quat(truth.quaternions(t)) + rng.normal(size=(J, 4)) * np.sqrt(var[1])
        q /= np.linalg.norm(q, axis=1, keepdims=True)
        q *= np.where(rng.random((J, 1)) < 0.5, -1.0, 1.0)  # cameras may flip signs
        v = np.ones(J, dtype=bool) if valid is None else valid(t)
        frames.append(SkeletonFrame(camera_id, t, p, q, v, arrival=t + latency))
    return frames


def make_bank(
    gates: GateSettings | None = None, fusion: FusionSettings | None = None
) -> TrackerBank:
    cams = {
        "A": FusionCamera(T_A, VAR_A[0], VAR_A[1]),
        "B": FusionCamera(T_B, VAR_B[0], VAR_B[1]),  # type: ignore[arg-type]
    }
    return TrackerBank(SKELETON, cams, gates=gates, fusion=fusion)


def run(bank: TrackerBank, frames: list[SkeletonFrame], by_arrival: bool = False) -> None:
    key = (lambda f: f.arrival) if by_arrival else (lambda f: f.stamp)
    for f in sorted(frames, key=key):
        bank.process(f)


def angle_error(q: np.ndarray, q_true: np.ndarray) -> np.ndarray:
    return np.linalg.norm(quat_log(quat_multiply(q, quat_conjugate(q_true))), axis=-1)


def errors(
    bank: TrackerBank, truth: Truth, frames: list[SkeletonFrame], t_from: float, t_to: float
) -> tuple[float, float]:
    """RMS position [m] and angle [rad] errors of ``estimate`` on the 25 Hz controller clock.

    Frames are processed (in stamp order) up to each clock tick, then the state is extrapolated
    to the tick, as the safety controller does (Table 1: 0.04 s).
    """
    todo = sorted(frames, key=lambda f: f.stamp)
    i, ep, eq = 0, [], []
    for t in np.arange(t_from, t_to, 0.04):
        while i < len(todo) and todo[i].stamp <= t:
            bank.process(todo[i])
            i += 1
        s = bank.estimate(t)
        assert s.valid and s.joint_valid.all()
        ep.append(s.positions - truth.positions(t))
        eq.append(angle_error(s.quaternions, truth.quaternions(t)))
    return float(np.sqrt(np.mean(np.square(ep)))), float(np.sqrt(np.mean(np.square(eq))))


# ---------------------------------------------------------------------------------- fusion


def test_first_frame_initialises_in_the_base_frame() -> None:
    truth = Truth(0)
    bank = make_bank()
    f = make_frames(truth, "B", T_B, ((1e-30,) * 3, (1e-30,) * 4), 0.0, 0.01, seed=1)[0]
    res = bank.process(f)
    assert res.status is FrameStatus.APPLIED
    assert (res.accepted, res.initialised, res.rejected, res.occluded) == (J, J, 0, 0)
    s = bank.estimate(0.0)
    assert s.valid and s.joint_valid.all()
    np.testing.assert_allclose(s.positions, truth.positions(0.0), atol=1e-9)
    np.testing.assert_allclose(angle_error(s.quaternions, truth.quaternions(0.0)), 0, atol=1e-7)
    np.testing.assert_array_equal(s.velocities, 0.0)
    np.testing.assert_array_equal(s.omega, 0.0)


def test_two_asynchronous_cameras_beat_either_alone() -> None:
    truth = Truth(1)
    fa = make_frames(truth, "A", T_A, VAR_A, 0.0, 4.0, seed=2)
    fb = make_frames(truth, "B", T_B, VAR_B, 0.0, 4.0, seed=3, offset=0.013)
    err = {
        name: errors(make_bank(), truth, frames, 1.0, 4.0)
        for name, frames in (("A", fa), ("B", fb), ("AB", fa + fb))
    }
    pa, qa = err["A"]
    pb, qb = err["B"]
    pab, qab = err["AB"]
    # B has twice A's variances; fused: about 0.85 of A's error for both (seed 1)
    assert pab < 0.95 * min(pa, pb), err
    assert qab < 0.95 * min(qa, qb), err


def test_out_of_order_frames_give_the_in_order_result() -> None:
    truth = Truth(2)
    # B's latency is 60 ms longer: its frames arrive after two newer frames of A
    fa = make_frames(truth, "A", T_A, VAR_A, 0.0, 2.0, seed=4, latency=0.02)
    fb = make_frames(truth, "B", T_B, VAR_B, 0.0, 2.0, seed=5, offset=0.011, latency=0.08)
    frames = fa + fb
    in_order, late = make_bank(), make_bank()
    run(in_order, frames)
    run(late, frames, by_arrival=True)
    c = late.counters
    assert c.frames_reordered > 0.8 * len(fb)
    assert c.frames_replayed >= c.frames_reordered
    assert c.frames_applied == len(frames) and c.frames_dropped_late == 0
    assert in_order.counters.frames_reordered == 0
    t = 2.0
    a, b = in_order.estimate(t), late.estimate(t)
    for name in ("positions", "velocities", "accelerations", "quaternions", "omega", "alpha"):
        np.testing.assert_allclose(getattr(b, name), getattr(a, name), rtol=0, atol=1e-12)
    np.testing.assert_array_equal(late._state.buf, in_order._state.buf)


def test_frames_too_late_are_dropped_and_counted() -> None:
    truth = Truth(3)
    fa = make_frames(truth, "A", T_A, VAR_A, 0.0, 1.0, seed=6)
    bank = make_bank(fusion=FusionSettings(max_delay_s=0.1))
    run(bank, fa)
    before = bank._state.buf.copy()
    late = make_frames(truth, "B", T_B, VAR_B, 0.5, 0.6, seed=7)[0]  # 0.47 s behind
    res = bank.process(late)
    assert res.status is FrameStatus.DROPPED_LATE and res.drop_reason == "late"
    assert bank.counters.frames_dropped_late == 1
    np.testing.assert_array_equal(bank._state.buf, before)
    # older than the history (but within max_delay) is dropped too
    small = make_bank(fusion=FusionSettings(history_len=2))
    run(small, fa)
    res = small.process(make_frames(truth, "B", T_B, VAR_B, 0.85, 1.0, seed=8)[0])
    assert res.status is FrameStatus.DROPPED_LATE
    assert small.counters.frames_dropped_late == 1


def test_one_camera_lost_the_other_carries_the_estimate() -> None:
    truth = Truth(4)
    fa = make_frames(truth, "A", T_A, VAR_A, 0.0, 1.5, seed=9)
    fb = make_frames(truth, "B", T_B, VAR_B, 0.0, 3.0, seed=10, offset=0.017)
    bank = make_bank()
    run(bank, fa)
    ep, eq = errors(bank, truth, fb, 1.6, 3.0)
    assert ep < 3e-3, ep  # [m], B alone
    assert eq < 0.03, eq  # [rad]
    s = bank.estimate(3.0)
    assert s.valid and s.joint_valid.all()


def test_both_cameras_lost_times_out_and_recovers() -> None:
    truth = Truth(5)
    fa = make_frames(truth, "A", T_A, VAR_A, 0.0, 1.0, seed=11)
    fb = make_frames(truth, "B", T_B, VAR_B, 0.0, 1.0, seed=12, offset=0.01)
    bank = make_bank()
    assert not bank.estimate(0.0).valid  # before the first frame
    run(bank, fa + fb)
    t_last = max(f.stamp for f in fa + fb)
    s = bank.estimate(t_last + 0.15)
    assert s.valid and s.joint_valid.all() and s.is_finite()
    s = bank.estimate(t_last + 0.25)
    assert not s.valid and not s.joint_valid.any()
    assert np.isnan(s.positions).all()
    # data resume after 1 s: the joints are re-initialised and valid again
    init_before = bank.counters.initialisations
    fa2 = make_frames(truth, "A", T_A, VAR_A, 2.0, 3.0, seed=13)
    res = bank.process(fa2[0])
    assert res.initialised == J
    assert bank.counters.initialisations == init_before + J
    assert bank.estimate(fa2[0].stamp).valid
    run(bank, fa2[1:])
    s = bank.estimate(fa2[-1].stamp)
    assert s.valid
    np.testing.assert_allclose(s.positions, truth.positions(fa2[-1].stamp), atol=6e-3)


def test_estimate_extrapolates_without_modifying_the_filter() -> None:
    truth = Truth(6)
    fa = make_frames(truth, "A", T_A, VAR_A, 0.0, 1.0, seed=14)
    a, b = make_bank(), make_bank()
    for f in fa:
        a.process(f)
        b.process(f)
        for dt in (0.0, 0.01, 0.05):
            b.estimate(f.stamp + dt)
    np.testing.assert_array_equal(a._state.buf, b._state.buf)
    t = fa[-1].stamp
    s0, s1 = b.estimate(t), b.estimate(t + 0.02)
    np.testing.assert_allclose(
        s1.positions,
        s0.positions + 0.02 * s0.velocities + 0.0002 * s0.accelerations,
        atol=1e-12,
    )
    np.testing.assert_allclose(s1.positions, truth.positions(t + 0.02), atol=5e-3)


# ---------------------------------------------------------------------------- occlusions


def test_occluded_joint_times_out_alone_and_is_reinitialised() -> None:
    truth = Truth(7)
    hidden, never = 5, 16

    def valid(t: float) -> np.ndarray:
        v = np.ones(J, dtype=bool)
        v[hidden] = not 1.0 <= t < 1.6
        v[never] = False
        return v

    fa = make_frames(truth, "A", T_A, VAR_A, 0.0, 2.0, seed=15, valid=valid)
    last_seen = max(f.stamp for f in fa if f.stamp < 1.0)
    others = np.delete(np.arange(J), [hidden, never])
    bank = make_bank()
    n_init = 0
    for f in fa:
        res = bank.process(f)
        assert res.occluded == int((~f.valid).sum())
        s = bank.estimate(f.stamp)
        assert s.valid and s.joint_valid[others].all() and not s.joint_valid[never]
        if 1.0 <= f.stamp < 1.6:
            age = f.stamp - last_seen
            if age < 0.2 - 1e-6:  # timeout_s
                assert s.joint_valid[hidden]
            elif age > 0.2 + 1e-6:
                assert not s.joint_valid[hidden]
                assert np.isnan(s.positions[hidden]).all() and np.isnan(s.omega[hidden]).all()
        if f.stamp >= 1.6 and res.initialised:
            assert res.initialised == 1  # hidden for 0.6 s > reinit_after_s: re-initialised
            n_init += 1
    assert n_init == 1
    s = bank.estimate(fa[-1].stamp)
    assert s.joint_valid[hidden] and not s.joint_valid[never]
    np.testing.assert_allclose(
        s.positions[hidden], truth.positions(fa[-1].stamp)[hidden], atol=5e-3
    )


def test_short_occlusion_is_bridged_by_prediction() -> None:
    truth = Truth(8)

    def valid(t: float) -> np.ndarray:
        v = np.ones(J, dtype=bool)
        v[3] = not 1.0 <= t < 1.1
        return v

    bank = make_bank(GateSettings(reinit_after_s=0.3))  # longer than the occlusion
    run(bank, make_frames(truth, "A", T_A, VAR_A, 0.0, 1.1, seed=16, valid=valid))
    s = bank.estimate(1.1)
    assert s.joint_valid[3]
    # 0.13 s of constant-acceleration prediction with the paper's (responsive, noisy) tuning
    np.testing.assert_allclose(s.positions[3], truth.positions(1.1)[3], atol=2e-2)
    res = bank.process(make_frames(truth, "A", T_A, VAR_A, 1.1, 1.12, seed=17)[0])
    assert res.initialised == 0 and res.accepted == J
    s = bank.estimate(1.1)
    np.testing.assert_allclose(s.positions[3], truth.positions(1.1)[3], atol=5e-3)


# --------------------------------------------------------------------------------- gates


def test_a_half_metre_jump_is_rejected() -> None:
    truth = Truth(9)
    fa = make_frames(truth, "A", T_A, VAR_A, 0.0, 1.5, seed=18)
    bank = make_bank()
    run(bank, fa[:30])
    f = fa[30]
    p = f.positions.copy()
    p[9] += T_A.inverse().apply_vector(np.array([0.5, 0.0, 0.0]))
    res = bank.process(replace(f, positions=p))
    assert res.rejected_positions == 1 and res.rejected == 1
    assert res.accepted_positions == J - 1 and res.accepted_orientations == J
    assert res.gates.linear_velocity == 1 and res.gates.linear_acceleration == 1
    assert res.gates.position_mahalanobis == 1
    s = bank.estimate(f.stamp)
    np.testing.assert_allclose(s.positions[9], truth.positions(f.stamp)[9], atol=5e-3)
    assert s.joint_valid[9]
    run(bank, fa[31:])
    c = bank.counters
    assert c.positions_rejected == 1 and c.orientations_rejected == 0
    assert c.gates.linear_velocity == 1


def test_an_orientation_flip_is_rejected() -> None:
    truth = Truth(10)
    fa = make_frames(truth, "A", T_A, VAR_A, 0.0, 1.0, seed=19)
    bank = make_bank()
    run(bank, fa[:20])
    f = fa[20]
    q = f.quaternions.copy()
    q[4] = quat_multiply(quat_exp(np.array([0.0, 0.0, 1.0])), q[4])  # 1 rad jump
    res = bank.process(replace(f, quaternions=q))
    assert res.rejected_orientations == 1 and res.rejected_positions == 0
    assert res.gates.angular_velocity == 1 and res.gates.angular_acceleration == 1
    s = bank.estimate(f.stamp)
    assert angle_error(s.quaternions[4], truth.quaternions(f.stamp)[4]) < 0.03


def test_a_real_jump_is_followed_after_reinit_after_s() -> None:
    truth = Truth(11)
    fa = make_frames(truth, "A", T_A, VAR_A, 0.0, 2.0, seed=20)
    shift = T_A.inverse().apply_vector(np.array([0.0, 0.5, 0.0]))
    moved = (np.arange(J) == 2)[:, None]
    frames = [
        replace(f, positions=f.positions + shift * moved) if f.stamp >= 1.0 else f for f in fa
    ]
    g = GateSettings()
    bank = make_bank(g)
    last_accepted = max(f.stamp for f in fa if f.stamp < 1.0)
    t_init = None
    for f in frames:
        res = bank.process(f)
        if f.stamp < 1.0 or t_init is not None:
            continue
        if res.initialised:
            t_init = f.stamp
            assert res.initialised == 1 and res.rejected == 0
        else:
            assert res.rejected_positions == 1 and res.rejected_orientations == 0
            # the kinematic gates loosen as the time since the last accepted measurement grows
            # (0.5 m within 0.3 s is below 2 m/s); the chi-square gate still rejects
            if f.stamp - last_accepted < 0.1:
                assert res.gates.linear_velocity == 1
    # re-initialised by the first frame more than reinit_after_s after the last accepted one
    assert t_init is not None
    assert t_init - last_accepted > g.reinit_after_s
    assert t_init - last_accepted <= g.reinit_after_s + 1 / RATE + 1e-9
    s = bank.estimate(frames[-1].stamp)
    expected = truth.positions(frames[-1].stamp)[2] + np.array([0.0, 0.5, 0.0])
    np.testing.assert_allclose(s.positions[2], expected, atol=5e-3)
    assert bank.counters.positions_rejected == round((t_init - 1.0) * RATE)


def test_normal_motion_is_not_rejected() -> None:
    truth = Truth(12)
    fa = make_frames(truth, "A", T_A, VAR_A, 0.0, 3.0, seed=21)
    fb = make_frames(truth, "B", T_B, VAR_B, 0.0, 3.0, seed=22, offset=0.013)
    bank = make_bank()
    run(bank, fa + fb)
    c = bank.counters
    n = J * len(fa + fb)
    # the kinematic gates judge motion beyond the noise: none fires on plausible motion; the
    # 99.9 % chi-square gate may reject a few consistent measurements
    g = c.gates
    assert g.linear_velocity == g.linear_acceleration == 0, c
    assert g.angular_velocity == g.angular_acceleration == 0, c
    assert c.positions_rejected + c.orientations_rejected <= 0.003 * 2 * n, c
    assert c.initialisations == J  # each joint once, by the first frame
    st = bank._state
    for P in (st.lP, st.eP):
        np.testing.assert_array_equal(P, P.transpose(0, 2, 1))
        assert np.all(np.linalg.eigvalsh(P) > 0)


# ------------------------------------------------------------------------------ bad frames


def _good_frame(stamp: float = 0.0, camera: str = "A") -> SkeletonFrame:
    truth = Truth(13)
    f = make_frames(truth, camera, T_A, VAR_A, stamp, stamp + 0.01, seed=23)[0]
    return f


def _bad(kind: str) -> SkeletonFrame:
    f = _good_frame(0.1)
    if kind == "non_finite":
        p = f.positions.copy()
        p[3, 1] = np.nan
        return replace(f, positions=p)
    if kind == "zero_quaternion":
        q = f.quaternions.copy()
        q[2] = 0.0
        return replace(f, quaternions=q)
    if kind == "non_unit_quaternion":
        return replace(f, quaternions=f.quaternions * 1.1)
    if kind == "backwards":
        return replace(f, stamp=0.05)
    if kind == "repeated":
        return replace(f, stamp=0.08)
    if kind == "unknown_camera":
        return replace(f, camera_id="C")
    if kind == "shape":
        return replace(f, positions=f.positions[:-1])
    if kind == "valid_dtype":
        return replace(f, valid=np.ones(J, dtype=int))
    if kind == "stamp":
        return replace(f, stamp=float("nan"))
    raise AssertionError(kind)


BAD = {
    "non_finite": "non_finite",
    "zero_quaternion": "quaternion",
    "non_unit_quaternion": "quaternion",
    "backwards": "backwards",
    "repeated": "backwards",
    "unknown_camera": "unknown_camera",
    "shape": "shape",
    "valid_dtype": "shape",
    "stamp": "stamp",
}


@pytest.mark.parametrize("kind", list(BAD))
def test_bad_frames_raise_or_are_dropped_and_counted(kind: str) -> None:
    bank = make_bank()
    bank.process(_good_frame(0.08 if kind == "repeated" else 0.06))
    before = bank._state.buf.copy()
    frame = _bad(kind)
    error = TrackingError if kind == "unknown_camera" else SensorFrameError
    with pytest.raises(error):
        bank.process(frame)
    res = bank.process_or_drop(frame)
    assert res.status is FrameStatus.DROPPED_INVALID and res.drop_reason == BAD[kind]
    c = bank.counters
    assert c.frames_dropped_invalid == 1 and c.drop_reasons[BAD[kind]] == 1
    assert c.frames_received == 3 and c.frames_applied == 1
    np.testing.assert_array_equal(bank._state.buf, before)
    # a good frame afterwards is processed normally
    assert bank.process_or_drop(_good_frame(0.2)).status is FrameStatus.APPLIED


def test_invalid_joints_may_hold_garbage() -> None:
    f = _good_frame(0.0)
    v = f.valid.copy()
    v[[1, 7]] = False
    p, q = f.positions.copy(), f.quaternions.copy()
    p[1] = np.inf
    q[7] = np.nan
    bank = make_bank()
    res = bank.process(replace(f, positions=p, quaternions=q, valid=v))
    assert res.occluded == 2 and res.accepted == J - 2
    s = bank.estimate(0.0)
    assert s.joint_valid.sum() == J - 2 and s.is_finite()


def test_error_messages_name_what_is_valid() -> None:
    bank = make_bank()
    with pytest.raises(TrackingError, match="configured cameras are 'A', 'B'"):
        bank.process(_bad("unknown_camera"))
    bank.process(_good_frame(0.06))
    with pytest.raises(SensorFrameError, match="must strictly increase"):
        bank.process(_bad("backwards"))


# ------------------------------------------------------------------------------ settings


@pytest.mark.parametrize(
    ("factory", "key"),
    [
        (lambda: GateSettings(max_linear_velocity=0.0), "tracking.gates.max_linear_velocity"),
        (lambda: GateSettings(min_interval_s=-1.0), "tracking.gates.min_interval_s"),
        (lambda: GateSettings(reinit_after_s=float("inf")), "tracking.gates.reinit_after_s"),
        (lambda: GateSettings(chi2_probability=0.0), "tracking.gates.chi2_probability"),
        (lambda: GateSettings(warmup_updates=-1), "tracking.gates.warmup_updates"),
        (lambda: FusionSettings(timeout_s=0.0), "tracking.fusion.timeout_s"),
        (lambda: FusionSettings(history_len=0), "tracking.fusion.history_len"),
        (lambda: FusionCamera(position_var=(1.0, 0.0, 1.0)), "tracking.camera.position_var"),
        (lambda: FusionCamera(quaternion_var=(1.0,) * 3), "tracking.camera.quaternion_var"),  # type: ignore[arg-type]
        (lambda: TrackerBank(SKELETON, {}), "tracker.cameras"),
    ],
)
def test_settings_are_validated(factory: Callable[[], object], key: str) -> None:
    with pytest.raises(ConfigError) as info:
        factory()
    assert info.value.key == key


def test_disabled_gates_accept_everything() -> None:
    # each threshold at the top of its range
    g = GateSettings(
        max_linear_velocity=1e3,
        max_linear_acceleration=1e5,
        max_angular_velocity=1e4,
        max_angular_acceleration=1e6,
        chi2_probability=1.0,
    )
    assert g.chi2_threshold == np.inf
    assert GateSettings().chi2_threshold == pytest.approx(16.266, abs=1e-3)
    truth = Truth(14)
    fa = make_frames(truth, "A", T_A, VAR_A, 0.0, 0.5, seed=24)
    bank = make_bank(g)
    run(bank, fa[:10])
    p = fa[10].positions + 0.5
    assert bank.process(replace(fa[10], positions=p)).rejected == 0


def test_reset_forgets_everything() -> None:
    truth = Truth(15)
    fa = make_frames(truth, "A", T_A, VAR_A, 0.0, 0.5, seed=25)
    bank = make_bank()
    run(bank, fa)
    bank.reset()
    assert not bank.estimate(0.5).valid and bank.counters.frames_received == 0
    run(bank, fa)  # the same stamps are accepted again
    assert bank.counters.frames_applied == len(fa)
