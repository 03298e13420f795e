"""Body ids at the estimator: any unsigned 32-bit id is a person of their own, at most
``MAX_PEOPLE`` of them, and a body that cannot be tracked makes the estimate invalid."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from hrcsafe.human.bones import BoneReference
from hrcsafe.human.skeleton import default_skeleton
from hrcsafe.robot.model import RobotModel
from hrcsafe.runtime.calibration import Calibration
from hrcsafe.runtime.estimator import MAX_BODY_ID, MAX_PEOPLE, HumanStateEstimator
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
