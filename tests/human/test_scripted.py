"""Scripted motions (hrcsafe.human.scripted): exact derivatives, timing, validation."""

from __future__ import annotations

import math

import numpy as np
import pytest

from hrcsafe.errors import ConfigError
from hrcsafe.geometry.transforms import quat_to_matrix
from hrcsafe.human.bone_frames import bone_orientations, frame_rates, state_from_kinematics
from hrcsafe.human.bones import bone_lengths
from hrcsafe.human.motion import JointPositions
from hrcsafe.human.scripted import (
    MIN_JERK_PEAK,
    BodyDimensions,
    ScriptedReach,
    StandingHuman,
    min_jerk,
)
from hrcsafe.human.skeleton import default_skeleton

SK = default_skeleton()
HAND = SK.joint_index("r_hand")
TARGET = (0.45, 0.15, 0.35)  # in front of the default person (0.9 m from the base, facing it)
FIELDS = (
    "positions",
    "velocities",
    "accelerations",
    "quaternions",
    "omega",
    "alpha",
    "joint_valid",
)


def reach(**kw: object) -> ScriptedReach:
    return ScriptedReach(target=TARGET, **kw)  # type: ignore[arg-type]


def away_from_phase_edges(m: ScriptedReach, n: int, seed: int) -> np.ndarray:
    """Random times that keep 1 ms from the phase boundaries (jerk jumps there)."""
    edges = [m.t_start]
    for _ in range(m.repeats):
        for d in (m.reach_duration, m.hold_s, m.withdraw_duration, m.pause_s):
            edges.append(edges[-1] + d)
    t = np.random.default_rng(seed).uniform(0.0, m.duration, 4 * n)
    keep = np.min(np.abs(t[:, None] - np.array(edges)[None]), axis=1) > 1e-3
    return t[keep][:n]


def test_min_jerk_profile() -> None:
    s, ds, dds = min_jerk(np.array([-0.1, 0.0, 0.5, 1.0, 1.2]))
    np.testing.assert_allclose(s, [0.0, 0.0, 0.5, 1.0, 1.0])
    np.testing.assert_allclose(ds, [0.0, 0.0, MIN_JERK_PEAK, 0.0, 0.0])
    np.testing.assert_allclose(dds[2], 0.0, atol=1e-12)
    tau = np.linspace(0.0, 1.0, 10001)
    assert min_jerk(tau)[1].max() == pytest.approx(1.875, rel=1e-9)


@pytest.mark.parametrize("kw", [{}, {"repeats": 2, "peak_speed": 1.6, "withdraw_s": 0.9}])
def test_velocities_and_accelerations_match_finite_differences(kw: dict[str, float]) -> None:
    m = reach(**kw)
    h = 1e-5
    for t in away_from_phase_edges(m, 60, seed=1):
        _, v, a = m.kinematics(t)
        pp, vp, _ = m.kinematics(t + h)
        pm, vm, _ = m.kinematics(t - h)
        np.testing.assert_allclose(v, (pp - pm) / (2 * h), atol=1e-6)
        np.testing.assert_allclose(a, (vp - vm) / (2 * h), atol=2e-5)
    # the checks must bite: the arm does move
    speeds = [np.linalg.norm(m.kinematics(t)[1][HAND]) for t in np.linspace(0, m.duration, 400)]
    assert max(speeds) > 0.5


def test_state_rates_match_finite_differences_of_the_frames() -> None:
    m = reach()
    h = 1e-4
    for t in away_from_phase_edges(m, 15, seed=2):
        st = m.state(t)
        R = quat_to_matrix(np.stack([m.state(s).quaternions for s in (t - h, t, t + h)]))
        w_fd, _ = frame_rates(R[0], R[1], R[2], h)
        x = R[1, :, :, 0]
        w_perp = w_fd - np.sum(w_fd * x, -1, keepdims=True) * x
        np.testing.assert_allclose(st.omega, w_perp, atol=1e-5)
        o_p, o_m = m.state(t + h).omega, m.state(t - h).omega
        np.testing.assert_allclose(st.alpha, (o_p - o_m) / (2 * h), atol=1e-3)
        assert st.joint_valid.all() and st.is_finite()


def test_peak_hand_speed_and_timing() -> None:
    m = reach(reach_s=0.6, hold_s=0.4)
    d = m.reach_distance
    assert m.peak_hand_speed == pytest.approx(1.875 * d / 0.6)
    ts = np.linspace(m.t_start, m.t_start + m.reach_duration, 2001)
    peak = max(np.linalg.norm(m.kinematics(t)[1][HAND]) for t in ts)
    assert peak == pytest.approx(m.peak_hand_speed, rel=1e-5)
    # given the peak speed instead of the duration
    m2 = reach(peak_speed=1.2)
    assert m2.reach_duration == pytest.approx(1.875 * m2.reach_distance / 1.2)
    assert m2.peak_hand_speed == pytest.approx(1.2)
    # default: a realistic reach
    assert 0.5 <= reach().peak_hand_speed <= 1.6


def test_hand_path_rest_target_rest() -> None:
    m = reach(repeats=2, pause_s=0.3)
    rest = m.rest_positions
    np.testing.assert_allclose(m.kinematics(0.0)[0], rest)
    t_hold = m.t_start + m.reach_duration + 0.5 * m.hold_s
    p, v, _ = m.kinematics(t_hold)
    np.testing.assert_allclose(p[HAND], TARGET, atol=1e-12)
    np.testing.assert_array_equal(v, 0.0)
    t_pause = m.t_start + m.cycle_s + 0.5 * m.pause_s
    np.testing.assert_allclose(m.kinematics(t_pause)[0], rest, atol=1e-12)
    t_hold2 = m.t_start + m.cycle_s + m.pause_s + m.reach_duration + 0.1
    np.testing.assert_allclose(m.kinematics(t_hold2)[0][HAND], TARGET, atol=1e-12)
    np.testing.assert_allclose(m.kinematics(m.duration + 1.0)[0], rest, atol=1e-12)
    assert m.duration == pytest.approx(m.t_start + 2 * m.cycle_s + 0.3 + m.tail_s)
    # the hand moves on the straight line rest -> target
    mid = m.kinematics(m.t_start + 0.3 * m.reach_duration)[0][HAND]
    along = np.cross(mid - rest[HAND], np.asarray(TARGET) - rest[HAND])
    np.testing.assert_allclose(along, 0.0, atol=1e-12)


def test_bones_keep_their_lengths() -> None:
    m = reach(peak_speed=1.6)
    body = BodyDimensions()
    poses = np.stack([m.kinematics(t)[0] for t in np.linspace(0, m.duration, 300)])
    L = bone_lengths(poses)
    np.testing.assert_allclose(L[1:, 1:] - L[:1, 1:], 0.0, atol=1e-12)  # column 0: the root
    names = SK.joint_names
    np.testing.assert_allclose(L[0, names.index("r_elbow")], body.upper_arm, atol=1e-12)
    np.testing.assert_allclose(L[0, names.index("r_wrist")], body.forearm, atol=1e-12)
    np.testing.assert_allclose(L[0, names.index("r_hand")], body.hand, atol=1e-12)


def test_standing_human() -> None:
    h = StandingHuman(pelvis=(1.0, 0.5, 0.1), yaw=0.5 * math.pi, duration=3.0)
    s = h.state(1.2)
    assert s.stamp == 1.2 and s.valid and s.joint_valid.all() and s.is_finite()
    np.testing.assert_array_equal(s.velocities, 0.0)
    np.testing.assert_array_equal(s.omega, 0.0)
    p = s.positions
    names = SK.joint_names
    assert p[names.index("head"), 2] == pytest.approx(0.1 + 0.75)
    ankles = p[[names.index("l_ankle"), names.index("r_ankle")], 2]
    np.testing.assert_allclose(ankles, 0.1 - 0.05 - 0.84)
    # yaw pi/2: facing +y, so the left side is -x
    assert p[names.index("l_shoulder"), 0] < p[names.index("r_shoulder"), 0]
    # hands in front of the shoulders
    assert p[names.index("r_hand"), 1] > p[names.index("r_shoulder"), 1]
    s.positions[0] += 1.0  # states are independent copies
    assert h.state(0.0).positions[0, 0] == pytest.approx(1.0)


def test_out_of_reach_target_names_distance_and_arm_length() -> None:
    with pytest.raises(ConfigError) as err:
        ScriptedReach(target=(0.0, 0.0, 0.3))
    msg = str(err.value)
    # shoulder at (0.9, 0.18, 0.61): the target is 0.969 m away
    assert "0.969 m from the right shoulder" in msg and "the arm is 0.630 m long" in msg


@pytest.mark.parametrize(
    ("kw", "key"),
    [
        ({"reach_s": 0.5, "peak_speed": 1.0}, "reach_s/peak_speed"),
        ({"peak_speed": 4.0}, "peak_speed"),
        ({"peak_speed": 0.0}, "peak_speed"),
        ({"reach_s": -1.0}, "reach_s"),
        ({"reach_s": 0.05}, "reach_s/withdraw_s"),  # 0.385 m in 50 ms: > 3 m/s
        ({"hold_s": -0.1}, "hold_s"),
        ({"repeats": 0}, "repeats"),
        ({"body": None}, "body"),
    ],
)
def test_bad_settings_raise(kw: dict[str, object], key: str) -> None:
    if kw.get("body", 1) is None:
        with pytest.raises(ConfigError, match=r"body\.upper_arm"):
            BodyDimensions(upper_arm=-0.2)
        return
    with pytest.raises(ConfigError) as err:
        reach(**kw)
    assert err.value.key == key


def test_target_too_close_to_the_shoulder() -> None:
    sh = reach().rest_positions[SK.joint_index("r_shoulder")]
    with pytest.raises(ConfigError, match="keeps"):
        ScriptedReach(target=(sh[0] - 0.02, sh[1], sh[2]))


def test_min_jerk_in_floats_is_min_jerk() -> None:
    from hrcsafe.human.scripted import _min_jerk

    for tau in np.concatenate([np.linspace(-0.5, 1.5, 2001), [0.0, 1.0, 1e-300, 1 - 1e-16]]):
        assert _min_jerk(float(tau)) == tuple(float(x) for x in min_jerk(tau))


@pytest.mark.parametrize("kw", [{}, {"repeats": 2, "peak_speed": 1.6, "withdraw_s": 0.9}])
def test_state_is_state_from_kinematics(kw: dict[str, float]) -> None:
    """Only the arm is recomputed, and still states are kept: the numbers must not change."""
    m = reach(**kw)
    ref = bone_orientations(m.rest_positions)
    z = np.zeros(3)
    ts = np.concatenate([np.linspace(-0.5, m.duration + 0.5, 157), [m.t_start, 1.2, 1.2]])
    for t in ts:
        p, v, a = m.kinematics(float(t))
        want = state_from_kinematics(float(t), p, v, a, np.ones(SK.n_joints, bool), SK, ref, (z, z))
        got = m.state(float(t))
        assert got.stamp == float(t) and got.valid
        for name in FIELDS:
            np.testing.assert_array_equal(getattr(got, name), getattr(want, name), err_msg=name)
        pos, ok = m.positions(float(t))
        np.testing.assert_array_equal(pos, p)
        assert ok.all() and m.joint_positions(float(t))[0].tolist() == p.tolist()


def test_kept_states_are_independent_copies() -> None:
    m = reach()
    a, b = m.state(0.1), m.state(0.2)  # both at rest
    a.positions[0] += 1.0
    a.quaternions[:] = 0.0
    np.testing.assert_array_equal(b.positions, m.rest_positions)
    assert b.stamp == 0.2 and np.abs(m.state(0.3).quaternions).sum() > 0
    assert isinstance(m, JointPositions) and isinstance(StandingHuman(), JointPositions)


def test_standing_human_joint_positions() -> None:
    h = StandingHuman(pelvis=(1.0, 0.5, 0.1))
    p, ok = h.joint_positions(3.0)
    np.testing.assert_array_equal(p, h.positions)
    assert ok.all()
    p[0] += 1.0
    np.testing.assert_array_equal(h.joint_positions(0.0)[0], h.state(0.0).positions)


@pytest.mark.parametrize("kw", [{}, {"repeats": 3, "peak_speed": 1.6, "pause_s": 0.3}])
def test_positions_many_equal_one_time_at_a_time(kw: dict[str, float]) -> None:
    m = reach(**kw)
    edges = [m.t_start]
    for _ in range(m.repeats):
        for d in (m.reach_duration, m.hold_s, m.withdraw_duration, m.pause_s):
            edges.append(edges[-1] + d)
    ts = np.concatenate([np.linspace(-0.5, m.duration + 0.5, 1201), edges])
    s = m.phase_many(ts)
    pos, ok = m.joint_positions_many(ts)
    assert pos.shape == (len(ts), SK.n_joints, 3) and ok.all()
    for k, t in enumerate(ts):
        np.testing.assert_allclose(s[k], m.phase(float(t))[0], rtol=0, atol=1e-15)
        np.testing.assert_allclose(pos[k], m.positions(float(t))[0], rtol=0, atol=1e-12)
    h = StandingHuman(pelvis=(1.0, 0.5, 0.1))
    hp, hok = h.joint_positions_many(ts[:5])
    np.testing.assert_array_equal(hp, np.broadcast_to(h.positions, hp.shape))
    assert hok.shape == (5, SK.n_joints) and hok.all()


def test_the_left_hand_reaches_with_exact_rates_and_the_right_arm_still() -> None:
    """``hand = "left"``: the left hand tip reaches the target (the mirror of the right's), its
    rates match finite differences, the right arm keeps its rest pose."""
    left_target = (TARGET[0], -TARGET[1], TARGET[2])
    m = ScriptedReach(target=left_target, hand="left")  # type: ignore[arg-type]
    lh = SK.joint_index("l_hand")
    t_target = m.t_start + m.reach_duration + 0.5 * m.hold_s
    np.testing.assert_allclose(m.kinematics(t_target)[0][lh], left_target, atol=1e-12)
    right = [SK.joint_index(n) for n in ("r_elbow", "r_wrist", "r_hand")]
    rest = m.rest_positions
    h = 1e-5
    for t in away_from_phase_edges(m, 30, seed=4):
        p, v, a = m.kinematics(t)
        np.testing.assert_array_equal(p[right], rest[right])
        pp, vp, _ = m.kinematics(t + h)
        pm, vm, _ = m.kinematics(t - h)
        np.testing.assert_allclose(v, (pp - pm) / (2 * h), atol=1e-6)
        np.testing.assert_allclose(a, (vp - vm) / (2 * h), atol=2e-5)
    # the mirror image of the right hand's reach (the default person faces -x at y = 0)
    r = reach()
    pr = r.kinematics(t_target)[0][HAND]
    np.testing.assert_allclose(m.kinematics(t_target)[0][lh], pr * [1, -1, 1], atol=1e-12)
    with pytest.raises(ConfigError) as err:
        ScriptedReach(target=TARGET, hand="both")  # type: ignore[arg-type]
    assert err.value.key == "hand"
