"""Body ids at the estimator: any unsigned 32-bit id is a person of their own, at most
``MAX_PEOPLE`` of them, and a body that cannot be tracked makes the estimate invalid."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from hrcsafe.errors import ConfigError
from hrcsafe.human.bones import BoneReference
from hrcsafe.human.skeleton import default_skeleton
from hrcsafe.robot.model import RobotModel
from hrcsafe.runtime.calibration import Calibration
from hrcsafe.runtime.estimator import EXIT_MARGIN_M, MAX_BODY_ID, MAX_PEOPLE, HumanStateEstimator
from hrcsafe.runtime.settings import EstimatorSettings
from hrcsafe.tracking.frames import SkeletonFrame
from hrcsafe.tracking.settings import FusionCamera

SK = default_skeleton()
J = SK.n_joints
TIMEOUT = EstimatorSettings().fusion.timeout_s
#: a person standing 2 m in front of the robot (the camera frame is the robot's)
STANDING = np.array(
    [[2.0, 0.1 * np.sin(k), 0.2 + 0.05 * k] for k in range(J)], dtype=float
)  # fmt: skip


@pytest.fixture(scope="module")
def ur5() -> RobotModel:
    return RobotModel.load("ur5")


def _estimator(ur5: RobotModel) -> HumanStateEstimator:
    ref = BoneReference(np.full(J, np.nan), SK)
    cal = Calibration({"main": FusionCamera()}, ref, np.ones(J, dtype=bool))
    return HumanStateEstimator(SK, ur5, cal, EstimatorSettings(), 0.1)


def _frame(body: object, stamp: float, offset: float = 0.0, seed: int = 0) -> SkeletonFrame:
    rng = np.random.default_rng([seed, int(stamp * 1000)])
    p = STANDING + np.array([0.0, offset, 0.0]) + rng.normal(0.0, 0.002, (J, 3))
    q = np.tile([1.0, 0.0, 0.0, 0.0], (J, 1))
    return SkeletonFrame("main", stamp, p, q, np.ones(J, dtype=bool), stamp, body)  # type: ignore[arg-type]


def _feed(est: HumanStateEstimator, bodies: list[object], t0: float, t1: float) -> float:
    """Frames of ``bodies`` every 33 ms from ``t0`` to ``t1`` [s]; the last stamp."""
    t = t0
    while t <= t1 + 1e-9:
        est.process([_frame(b, t, 0.5 * k) for k, b in enumerate(bodies)], t)
        t += 0.033
    return t - 0.033


@settings(max_examples=25, deadline=None, database=None)
@given(ids=st.lists(st.integers(0, MAX_BODY_ID), min_size=1, max_size=MAX_PEOPLE, unique=True))
def test_any_unsigned_32_bit_body_ids_are_people_of_their_own(ids: list[int]) -> None:
    est = _estimator(RobotModel.load("ur5"))
    t = _feed(est, ids, 0.0, 0.4)
    out = est.estimate(t, np.zeros(6))
    assert out.valid, out.reason
    assert est.people == tuple(sorted(ids)) and out.positions.shape == (len(ids) * J, 3)
    assert est.counters.frames_dropped_body == 0
    # the set-up person is the first body seen, whatever its id
    assert est.bank is est._people[ids[0]].bank and est.bank.counters.frames_received > 0
    # stacked in body-id order: each person where their frames put them
    for slot, body in enumerate(sorted(ids)):
        offset = 0.5 * ids.index(body)
        np.testing.assert_allclose(
            out.positions[slot * J : (slot + 1) * J, 1], STANDING[:, 1] + offset, atol=0.05
        )


@pytest.mark.parametrize("bad", [-1, MAX_BODY_ID + 1, "x", 1.0, None, True])
def test_a_body_that_cannot_be_tracked_makes_the_estimate_invalid(
    ur5: RobotModel, bad: object
) -> None:
    est = _estimator(ur5)
    t = _feed(est, [0], 0.0, 0.4)
    assert est.estimate(t, np.zeros(6)).valid
    est.process([_frame(bad, t + 0.01)], t + 0.01)
    late = est.estimate(t + 0.02, np.zeros(6))
    assert not late.valid and "cannot track" in late.reason
    assert est.counters.frames_dropped_body == 1 and est.people == (0,)
    # valid again once no such frame came for the timeout (the tracked person still seen)
    t2 = _feed(est, [0], t + 0.033, t + 0.033 + TIMEOUT + 0.05)
    assert est.estimate(t2, np.zeros(6)).valid


def test_a_person_beyond_the_most_people_is_not_dropped_silently(ur5: RobotModel) -> None:
    est = _estimator(ur5)
    ids = [10 * k + 3 for k in range(MAX_PEOPLE)]
    t = _feed(est, ids, 0.0, 0.4)
    assert est.estimate(t, np.zeros(6)).valid
    t = _feed(est, [*ids, 999], t + 0.033, t + 0.1)  # a ninth person
    out = est.estimate(t, np.zeros(6))
    assert not out.valid and "999" in out.reason and f"at most {MAX_PEOPLE}" in out.reason
    assert out.positions.shape == (MAX_PEOPLE * J, 3)
    assert est.people == tuple(ids) and est.counters.frames_dropped_body >= 3


def test_a_new_body_starts_only_with_a_frame_the_bank_takes(ur5: RobotModel) -> None:
    est = _estimator(ur5)
    assert est.people == () and not est.estimate(0.0, np.zeros(6)).valid  # nobody yet
    # a frame without a valid joint starts nobody, and nothing brakes on it
    empty = _frame(5, 0.0)
    empty = SkeletonFrame(
        "main", 0.0, empty.positions, empty.quaternions, np.zeros(J, bool), 0.0, 5
    )
    est.process([empty], 0.0)
    assert est.people == () and est.counters.frames_dropped_body == 0
    t = _feed(est, [5], 0.033, 0.4)
    assert est.people == (5,) and est.estimate(t, np.zeros(6)).valid
    # a new body whose first frame is malformed (an unknown camera, a non-finite joint): not
    # a person, but the estimate is invalid for the timeout (it may be one)
    unknown = _frame(6, t + 0.01)
    unknown = SkeletonFrame(
        "nowhere", unknown.stamp, unknown.positions, unknown.quaternions, unknown.valid,
        unknown.arrival, 6,
    )  # fmt: skip
    bad = _frame(7, t + 0.01)
    bad.positions[3] = np.nan
    for frame in (unknown, bad):
        est.process([frame], t + 0.01)
        out = est.estimate(t + 0.02, np.zeros(6))
        assert not out.valid and "cannot track" in out.reason
    assert est.people == (5,) and est.counters.frames_dropped_body == 2
    t2 = _feed(est, [5], t + 0.033, t + 0.033 + TIMEOUT + 0.05)
    assert est.estimate(t2, np.zeros(6)).valid


# ---------------------------------------------------------------------------- people who leave

EXIT = 2.5  # [m] the UR5 reaches 1.46 m (reach_bound): at least 2.46 m


def _zone(ur5: RobotModel, exit_radius: float = EXIT, cameras: tuple[str, ...] = ("main",)):  # type: ignore[no-untyped-def]
    ref = BoneReference(np.full(J, np.nan), SK)
    cal = Calibration({c: FusionCamera() for c in cameras}, ref, np.ones(J, dtype=bool))
    settings = EstimatorSettings(exit_radius_m=exit_radius)
    return HumanStateEstimator(SK, ur5, cal, settings, 0.1)


def _at(body: object, stamp: float, x: float, camera: str = "main") -> SkeletonFrame:
    """A person standing with the pelvis ``x`` [m] in front of the base (robot frame)."""
    f = _frame(body, stamp)
    p = f.positions - STANDING[0] + [x, 0.0, 0.0]
    return SkeletonFrame(camera, stamp, p, f.quaternions, f.valid, stamp, body)  # type: ignore[arg-type]


def _heartbeat(stamp: float, camera: str = "main", body: int = 0) -> SkeletonFrame:
    z = np.zeros((J, 3))
    q = np.tile([1.0, 0.0, 0.0, 0.0], (J, 1))
    return SkeletonFrame(camera, stamp, z, q, np.zeros(J, dtype=bool), stamp, body)


def _run(est, frames_at, t0: float, t1: float) -> float:  # type: ignore[no-untyped-def]
    """``frames_at(t)`` every 33 ms from ``t0`` to ``t1`` [s], an estimate after each; the last
    stamp."""
    t = t0
    while t <= t1 + 1e-9:
        est.process(frames_at(t), t)
        est.estimate(t, np.zeros(6))
        t += 0.033
    return t - 0.033


def test_a_zone_smaller_than_the_reach_plus_the_margin_is_refused(ur5: RobotModel) -> None:
    least = float(np.max(ur5.reach_bound)) + EXIT_MARGIN_M
    with pytest.raises(ConfigError, match=r"tracking\.exit_radius_m"):
        _zone(ur5, least - 0.01)
    _zone(ur5, least + 0.01)
    _zone(ur5, 0.0)  # off


def test_a_person_who_left_the_zone_is_forgotten_and_the_arm_may_go_on(ur5: RobotModel) -> None:
    est = _zone(ur5)
    # seen walking away, last beyond the zone; then the camera sees nobody (heartbeats)
    t = _run(est, lambda t: [_at(4, t, 1.0 + 2.0 * t)], 0.0, 1.2)  # pelvis at 3.4 m
    assert est.estimate(t, np.zeros(6)).valid and est.people == (4,)
    t = _run(est, lambda t: [_heartbeat(t)], t + 0.033, t + 0.5)
    out = est.estimate(t, np.zeros(6))
    assert out.valid and not out.joint_valid.any() and "nobody" in out.reason
    c = est.counters
    assert est.people == () and c.people_left == 1 and c.people == 1
    assert c.bank.frames_received > 30  # the forgotten person's frames still counted
    # the camera stops sending: nobody can be known to be absent any more
    out = est.estimate(t + 0.3, np.zeros(6))
    assert not out.valid and "camera" in out.reason
    # somebody new comes in: tracked as a person of their own, with a fresh bank (nothing of
    # the one who left, their clearance beyond the zone included)
    t = _run(est, lambda t: [_at(9, t, 3.0)], t + 0.4, t + 0.8)
    assert est.people == (9,) and est.estimate(t, np.zeros(6)).valid
    assert est._people[9] is not est._setup and est._people[9].clearance < 1.0


@pytest.mark.parametrize(
    "case", ["inside", "barely_outside", "camera_silent", "zone_off", "no_heartbeat"]
)
def test_a_person_is_not_forgotten_unless_they_left_and_every_camera_captures(
    ur5: RobotModel, case: str
) -> None:
    cams = ("main", "side")
    est = _zone(ur5, 0.0 if case == "zone_off" else EXIT, cams)
    # lost next to the arm; 0.1 m beyond the zone, less than a body part at 2.0 m/s covers
    # until the track times out (0.2 s); 0.7 m beyond it
    x_last = {"inside": 1.5, "barely_outside": 2.87}.get(case, 3.4)

    def seen(t: float) -> list[SkeletonFrame]:
        return [_at(0, t, x_last, "main"), _at(0, t + 0.001, x_last, "side")]

    t = _run(est, seen, 0.0, 0.5)
    assert est.estimate(t, np.zeros(6)).valid

    def after(t: float) -> list[SkeletonFrame]:
        if case == "no_heartbeat":
            return []
        out = [_heartbeat(t, "main")]
        if case != "camera_silent":
            out.append(_heartbeat(t + 0.001, "side"))
        return out

    t = _run(est, after, t + 0.033, t + 0.6)
    out = est.estimate(t, np.zeros(6))
    assert not out.valid and est.people == (0,) and est.counters.people_left == 0


def test_an_empty_zone_with_every_camera_capturing_is_a_valid_state(ur5: RobotModel) -> None:
    est = _zone(ur5, EXIT, ("main", "side"))
    assert not est.estimate(0.0, np.zeros(6)).valid  # no camera heard from yet
    t = _run(est, lambda t: [_heartbeat(t, "main"), _heartbeat(t, "side")], 0.0, 0.3)
    out = est.estimate(t, np.zeros(6))
    assert out.valid and not out.joint_valid.any() and est.people == ()
    # heartbeats of one camera only: the other may be dead
    t = _run(est, lambda t: [_heartbeat(t, "main")], t + 0.033, t + 0.4)
    assert not est.estimate(t, np.zeros(6)).valid
