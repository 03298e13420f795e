"""Old and restarted tracks: what the estimator gives of a person its data says little about.

The braking check grows every body part by v_H T_r, trusting the tracked position to be at most
T_r old; the tracker extrapolates a joint for up to its timeout (0.2 s) after its measurements
stop.  The stale-part bound must contain every place a body part moving at up to v_H can be
whatever the age, and leave fresh joints alone.  A person none of whose joints is confirmed yet
(just seen, or every track restarted after a timeout) must not vanish from the estimate.
"""

from __future__ import annotations

import dataclasses
import json

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from hrcsafe.errors import ConfigError
from hrcsafe.human.bones import BoneReference
from hrcsafe.human.skeleton import default_skeleton
from hrcsafe.human.state import HumanState
from hrcsafe.io.mcap_replay import estimator_of, record_perception
from hrcsafe.robot.model import RobotModel
from hrcsafe.runtime.controllers import stale_part_bound
from hrcsafe.runtime.estimator import Calibration, HumanStateEstimator
from hrcsafe.runtime.hidden_parts import HiddenPartBound
from hrcsafe.runtime.settings import EstimatorSettings
from hrcsafe.runtime.stale_parts import StalePartBound
from hrcsafe.settings import ControllerSettings, controller_settings
from hrcsafe.tracking.frames import SkeletonFrame
from hrcsafe.tracking.settings import FusionCamera

SK = default_skeleton()
J = SK.n_joints
V_H, T_R = 2.0, 0.1
Q0 = np.array([0.0, -1.8, 1.8, -1.57, -1.57, 0.0])
#: the person walks along +x at this velocity [m/s] while the camera sees them
VELOCITY = np.array([1.0, 0.0, 0.0])
FPS, LATENCY = 30.0, 0.03


def _pose() -> np.ndarray:
    """Joint positions [m] of a person 2 m in front of the robot: every joint a distinct point
    (the bone reference is taken from them, so Skeleton Bones corrects nothing)."""
    rng = np.random.default_rng(3)
    return np.array([2.0, 0.0, 1.0]) + rng.uniform(-0.3, 0.3, (J, 3))


P0 = _pose()


def _calibration() -> Calibration:
    lengths = np.full(J, np.nan)
    for j, parent in enumerate(SK.parents.tolist()):
        if parent >= 0:
            lengths[j] = np.linalg.norm(P0[j] - P0[parent])
    return Calibration({"cam": FusionCamera()}, BoneReference(lengths, SK), np.ones(J, bool))


def _frames(t_end: float) -> list[SkeletonFrame]:
    """One camera (the robot's frame) at 30 Hz seeing the walking person until ``t_end``."""
    rng = np.random.default_rng(11)
    out = []
    for k in range(int(t_end * FPS) + 1):
        t = k / FPS
        p = P0 + VELOCITY * t + rng.normal(0.0, 0.001, P0.shape)  # never a frozen repeat
        q = np.tile([1.0, 0.0, 0.0, 0.0], (J, 1))
        out.append(SkeletonFrame("cam", t, p, q, np.ones(J, bool), t + LATENCY))
    return out


def _estimator(ur5: RobotModel, bound: StalePartBound | None) -> HumanStateEstimator:
    return HumanStateEstimator(SK, ur5, _calibration(), EstimatorSettings(), 0.1, stale_parts=bound)


# ---------------------------------------------------------------------------- the bound


@settings(max_examples=300, deadline=None)
@given(
    v_h=st.floats(0.1, 3.0),
    t_r=st.floats(0.0, 0.2),
    excess=st.floats(1e-4, 0.3),
    seed=st.integers(0, 2**32 - 1),
)
def test_the_inflated_joint_contains_every_place_the_body_part_can_be(
    v_h: float, t_r: float, excess: float, seed: int
) -> None:
    """At s* the estimate is within v_H T_r of the truth (the check's assumption), since then
    the body part moved at most v_H (a - T_r): wherever it is, it is within v_H T_r + e of the
    state's position x, whatever x (extrapolated, corrected) is; a fresh joint gets nothing."""
    rng = np.random.default_rng(seed)
    bound = StalePartBound(v_h, t_r)
    n = 64
    ages = np.full(n, t_r + excess)
    ages[:8] = rng.uniform(0.0, t_r, 8)  # fresh
    tracked = np.ones(n, bool)
    tracked[-4:] = False  # untracked: never inflated
    stale = bound.stale(ages, tracked)
    np.testing.assert_array_equal(stale, (ages > t_r) & tracked)
    truth_star = rng.normal(0.0, 1.0, (n, 3))
    err = rng.normal(0.0, 1.0, (n, 3))
    err *= (v_h * t_r * rng.uniform(0.0, 1.0, n) / np.linalg.norm(err, axis=1))[:, None]
    trusted = truth_star + err
    step = rng.normal(0.0, 1.0, (n, 3))
    moved = v_h * np.maximum(ages - t_r, 0.0) * rng.uniform(0.0, 1.0, n)
    truth_now = truth_star + step * (moved / np.linalg.norm(step, axis=1))[:, None]
    x = trusted + rng.normal(0.0, 0.3, (n, 3))  # the state's position, anything
    e = bound.inflation(ages, stale, x, trusted)
    assert np.all(e[~stale] == 0.0)
    assert np.all(e[stale] > 0.0)
    miss = np.linalg.norm(truth_now - x, axis=1)[stale]
    assert np.all(miss <= v_h * t_r + e[stale] + 1e-9)
    # the bound is tight: a part that ran straight away from x at v_H, from an estimate
    # exactly v_H T_r off in the same direction, is on its surface
    u = (x - trusted)[stale]
    u /= np.linalg.norm(u, axis=1)[:, None]
    far = trusted[stale] - u * (v_h * ages[stale])[:, None]
    np.testing.assert_allclose(
        np.linalg.norm(far - x[stale], axis=1), v_h * t_r + e[stale], rtol=1e-9, atol=1e-9
    )


def test_the_bound_refuses_bad_settings_and_follows_the_controller() -> None:
    for v, t in ((-1.0, 0.1), (2.0, float("nan")), (float("inf"), 0.1), (True, 0.1)):
        with pytest.raises(ValueError, match="finite number >= 0"):
            StalePartBound(v, t)
    b = StalePartBound.from_controller(ControllerSettings())
    assert b is not None and (b.human_speed, b.trusted_age_s) == (2.0, 0.1)
    s = ControllerSettings(human_speed=1.6, reaction_time=0.05)
    b = stale_part_bound("cbf", s)
    assert b is not None and (b.human_speed, b.trusted_age_s) == (1.6, 0.05)
    # the paper's preset relies on no reaction time; the baselines on the sensor's own
    assert StalePartBound.from_controller(controller_settings("paper", {})) is None
    assert stale_part_bound("ssm", s) is None


# ---------------------------------------------------------------------------- the bank


def test_position_ages_and_positions_at_follow_the_filters_own_mean(ur5: RobotModel) -> None:
    est = _estimator(ur5, None)
    frames = _frames(1.0)
    est.process(frames, now=frames[-1].arrival)
    bank = est.bank
    t_last = frames[-1].stamp
    tau = t_last + 0.13
    np.testing.assert_allclose(bank.position_ages(tau), np.full(J, 0.13), rtol=0, atol=1e-12)
    # forward: the same extrapolation as the estimate
    np.testing.assert_array_equal(bank.positions_at(np.full(J, tau)), bank.estimate(tau).positions)
    # each joint at a time of its own, back along the same constant-acceleration mean
    rng = np.random.default_rng(5)
    times = t_last - rng.uniform(0.0, 0.1, J)
    s = bank.estimate(t_last)
    d = (times - t_last)[:, None]
    expected = s.positions + d * (s.velocities + 0.5 * d * s.accelerations)
    np.testing.assert_allclose(bank.positions_at(times), expected, rtol=0, atol=1e-12)
    with pytest.raises(ValueError, match="finite numbers"):
        bank.positions_at(np.full(J - 1, tau))
    with pytest.raises(ValueError, match="finite numbers"):
        bank.positions_at(np.full(J, np.nan))


# ---------------------------------------------------------------------------- the estimator


def test_a_joint_extrapolated_past_the_trusted_age_is_inflated(ur5: RobotModel) -> None:
    """The camera stops after 1 s; the person turns and runs back at v_H from the instant the
    data was T_r old.  At 0.19 s of age the check's v_H T_r alone misses them by 0.06 m; the
    inflation covers them, and it follows the formula of the module."""
    frames = _frames(1.0)
    t_c = frames[-1].stamp
    bound = StalePartBound(V_H, T_R)
    est = _estimator(ur5, bound)
    plain = _estimator(ur5, None)
    for e in (est, plain):
        e.process(frames, now=frames[-1].arrival)
    # fresh (0.05 s old): nothing
    s = est.estimate(t_c + 0.05, Q0)
    assert s.valid and s.inflation is None
    assert est.counters.stale_part_estimates == 0
    # stale (0.19 s old, within the tracker's 0.2 s timeout)
    age = 0.19
    s, p = est.estimate(t_c + age, Q0), plain.estimate(t_c + age, Q0)
    assert s.valid and p.valid and s.joint_valid.all()
    assert p.inflation is None
    np.testing.assert_array_equal(s.positions, p.positions)
    assert s.inflation is not None
    trusted = est.bank.positions_at(np.full(J, t_c + T_R))
    expected = V_H * (age - T_R) + np.linalg.norm(s.positions - trusted, axis=1)
    np.testing.assert_allclose(s.inflation, expected, rtol=0, atol=1e-12)
    assert est.counters.stale_part_estimates == 1
    # the truth: walking on until s*, then running back at v_H
    truth = P0 + VELOCITY * (t_c + T_R) - VELOCITY / np.linalg.norm(VELOCITY) * V_H * (age - T_R)
    miss = np.linalg.norm(truth - s.positions, axis=1)
    assert np.all(miss > V_H * T_R + 0.05)  # the growth alone does not cover them
    assert np.all(miss <= V_H * T_R + s.inflation)


def test_a_hidden_joint_placed_at_a_stale_anchor_carries_its_inflation() -> None:
    bones = BoneReference(np.where(SK.parents >= 0, 0.25, np.nan), SK)
    bound = HiddenPartBound(SK, bones, np.ones(J, bool), 0.05)
    hand, wrist, elbow = (SK.joint_index(n) for n in ("r_hand", "r_wrist", "r_elbow"))
    jv = np.ones(J, bool)
    jv[wrist] = False
    z = np.zeros((J, 3))
    pos = np.arange(J * 3, dtype=float).reshape(J, 3)
    infl = np.zeros(J)
    infl[hand] = 0.4  # the hand is stale; the elbow, as near in the bone tree, is fresh
    infl[0] = 0.7
    s = HumanState(0.0, True, pos, z, z, np.tile([1.0, 0, 0, 0], (J, 1)), z, z, jv, "", infl)
    out = bound.bound(s)
    assert out.inflation is not None
    np.testing.assert_array_equal(out.positions[wrist], pos[elbow])  # the fresh one bounds it
    np.testing.assert_allclose(out.inflation[wrist], 0.25 + 0.05, rtol=0, atol=1e-12)
    # now everything is stale: the hand (0.25 + 0.4) beats the elbow (0.25 + 0.5) and the
    # shoulder (0.5 + 1)
    infl = np.full(J, 1.0)
    infl[hand], infl[elbow] = 0.4, 0.5
    out = bound.bound(
        HumanState(0.0, True, pos, z, z, np.tile([1.0, 0, 0, 0], (J, 1)), z, z, jv, "", infl)
    )
    assert out.inflation is not None
    np.testing.assert_array_equal(out.positions[wrist], pos[hand])
    np.testing.assert_allclose(out.inflation[wrist], 0.25 + 0.4 + 0.05, rtol=0, atol=1e-12)
    # the tracked joints keep their own inflation
    np.testing.assert_array_equal(out.inflation[jv], infl[jv])


def test_the_bound_is_recorded_for_a_replay(ur5: RobotModel) -> None:
    class Meta:
        def __init__(self) -> None:
            self.meta: dict[str, dict[str, str]] = {}

        def perception(self, t: float, q: np.ndarray, frames: object) -> None:
            pass

        def add_metadata(self, name: str, data: dict[str, str]) -> None:
            self.meta[name] = data

    for bound in (StalePartBound(1.6, 0.07), None):
        rec = Meta()
        record_perception(_estimator(ur5, bound), rec)
        (meta,) = rec.meta.values()
        again = estimator_of(meta, ur5).stale_parts
        if bound is None:
            assert again is None
        else:
            assert again is not None
            assert (again.human_speed, again.trusted_age_s) == (1.6, 0.07)
    # a log written before the bound existed has none
    old = {k: v for k, v in meta.items() if k != "stale_parts"}
    assert estimator_of(old, ur5).stale_parts is None
    assert json.loads(meta["stale_parts"]) is None
    # ... and bounded a bone never measured by its adult maximum, not by its mirror bone
    assert estimator_of(meta, ur5).skeleton.mirror_joints().max() >= 0
    settings = json.loads(meta["estimator_settings"])
    del settings["mirror_bone_tolerance"]
    older = {**meta, "estimator_settings": json.dumps(settings)}
    assert (estimator_of(older, ur5).skeleton.mirror_joints() == -1).all()
    # a malformed record is refused, naming the record
    for bad in ("{", '{"human_speed": 2.0}', '{"human_speed": -1, "trusted_age_s": 0.1}', "[1]"):
        with pytest.raises(ConfigError, match=r"hrcsafe\.perception"):
            estimator_of({**meta, "stale_parts": bad}, ur5)


# ---------------------------------------------------------------------------- tracks restarted


def test_a_person_whose_every_track_restarted_is_not_invisible(ur5: RobotModel) -> None:
    """The camera goes dark for 0.3 s (beyond the 0.2 s timeout: the robot brakes) and comes
    back: every joint's track restarts, none is confirmed yet.  The person must be in the
    estimate from the first frame back, where the camera sees them (they were invisible to the
    filter for the next four frames, and the robot free to move, before).  The frame that
    restarts the tracks has an outlier pelvis 0.8 m off: Skeleton Bones does not drag the rest
    of the body to it, and once the others are confirmed it is bounded from them."""
    frames = [f for f in _frames(1.5) if not 0.7 <= f.stamp < 1.0]
    est = _estimator(ur5, StalePartBound(V_H, T_R))
    back = [f for f in frames if f.stamp >= 1.0]
    truth = [f.positions for f in back]
    p = back[0].positions.copy()
    p[0] += [0.0, 0.8, 0.0]
    back[0] = dataclasses.replace(back[0], positions=p)
    est.process([f for f in frames if f.stamp < 1.0], now=0.7)
    assert not est.estimate(0.95, Q0).valid  # timed out: the filter brakes
    for k, f in enumerate(back[:8]):
        est.process([f], now=f.arrival)
        s = est.estimate(f.stamp, Q0)
        assert s.valid and s.joint_valid.all(), k
        np.testing.assert_allclose(s.positions[1:], truth[k][1:], rtol=0, atol=0.02)
        if k >= EstimatorSettings().gates.warmup_updates:  # the others confirmed
            infl = 0.0 if s.inflation is None else float(s.inflation[0])
            assert np.linalg.norm(s.positions[0] - truth[k][0]) <= infl + 0.02, k
    assert est.counters.bones_corrections == 0


def test_a_new_person_counts_from_their_first_frame(ur5: RobotModel) -> None:
    frames = _frames(1.0)
    est = _estimator(ur5, None)
    est.process(frames, now=frames[-1].arrival)
    t = frames[-1].stamp
    near = np.array([0.5, 0.0, 0.4]) + (P0 - P0.mean(axis=0))  # the same build
    q = np.tile([1.0, 0.0, 0.0, 0.0], (J, 1))
    est.process([SkeletonFrame("cam", t, near, q, np.ones(J, bool), t + LATENCY, body=1)], t)
    s = est.estimate(t, Q0)
    assert s.valid and s.positions.shape == (2 * J, 3)
    assert s.joint_valid.all()
    np.testing.assert_allclose(s.positions[J:], near, rtol=0, atol=1e-9)
