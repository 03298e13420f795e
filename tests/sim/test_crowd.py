"""Several people: the ``[[human]]`` array, the stacked ground truth, one tracker bank per body
in the estimator, and a closed loop in which the second person is the one who reaches."""

from __future__ import annotations

import copy

import numpy as np
import pytest

from hrcsafe.errors import ScenarioError
from hrcsafe.human.skeleton import default_skeleton
from hrcsafe.runtime.estimator import MAX_BODY_ID, HumanStateEstimator
from hrcsafe.sim.humans import Crowd, build_human, people_of
from hrcsafe.sim.loop import simulate
from hrcsafe.sim.perception import CameraPerception
from hrcsafe.sim.scenario import CrowdSpec, load_scenario, parse_data
from hrcsafe.tracking.frames import SkeletonFrame

pytestmark = pytest.mark.slow  # closed-loop runs with several people

SK = default_skeleton()
J = SK.n_joints
FAR = {"kind": "scripted", "pelvis_xyz": [2.5, -2.0, 0.2], "target_xyz": [2.2, -2.0, 0.6]}


@pytest.fixture(scope="module")
def crowd():  # type: ignore[no-untyped-def]
    return load_scenario("crowd")


def _reacher_second(crowd):  # type: ignore[no-untyped-def]
    """The crowd scenario with a far, still person first and the reaching one second."""
    raw = copy.deepcopy(crowd.raw)
    raw["human"] = [dict(FAR, start_s=60.0), raw["human"][0]]
    return parse_data(raw, "crowd, reacher second")


def test_an_array_of_human_tables_is_a_crowd(crowd) -> None:  # type: ignore[no-untyped-def]
    assert isinstance(crowd.human, CrowdSpec) and len(crowd.human.people) == 2
    assert [p.kind for p in crowd.human.people] == ["scripted", "scripted"]
    assert len(crowd.human.people[1].walk) == 2
    raw = copy.deepcopy(crowd.raw)
    raw["human"] = raw["human"][:1]
    with pytest.raises(ScenarioError, match=r"2 to 8"):
        parse_data(raw, "one in an array")
    raw = copy.deepcopy(crowd.raw)
    raw["human"][1]["pelvis_xyz"] = [1.0, float("nan"), 0.2]
    with pytest.raises(ScenarioError, match=r"human\[1\]\.pelvis_xyz"):
        parse_data(raw, "bad second person")
    assert parse_data(crowd.raw, "again").human == crowd.human  # the TOML round trip
    assert load_scenario("crowd").to_toml().count("[[human]]") == 2


def test_the_ground_truth_stacks_the_people(crowd) -> None:  # type: ignore[no-untyped-def]
    motion = build_human(crowd.human, SK, crowd.robot.base.inverse(), until_s=8.0)
    assert isinstance(motion, Crowd) and len(people_of(motion)) == 2
    a, b = people_of(motion)
    for t in (0.0, 1.5, 3.0):
        s = motion.state(t)
        assert s.positions.shape == (2 * J, 3)
        np.testing.assert_allclose(s.positions[:J], a.state(t).positions, atol=1e-12)
        np.testing.assert_allclose(s.positions[J:], b.state(t).positions, atol=1e-12)
        np.testing.assert_allclose(motion.joint_positions(t)[0], s.positions, atol=1e-12)
    many, valid = motion.joint_positions_many(np.array([0.0, 1.5]))
    assert many.shape == (2, 2 * J, 3) and valid.shape == (2, 2 * J)


def _frame(body: object, stamp: float, p: np.ndarray) -> SkeletonFrame:
    return SkeletonFrame(
        "main",
        stamp,
        p,
        np.tile([1.0, 0.0, 0.0, 0.0], (J, 1)),
        np.ones(J, dtype=bool),
        stamp,
        body,  # type: ignore[arg-type]
    )


def test_the_estimator_tracks_each_body_and_stops_when_one_is_lost(crowd) -> None:  # type: ignore[no-untyped-def]
    sc = crowd.with_changes(tracking={"mode": "cameras"})
    motion = build_human(sc.human, SK, sc.robot.base.inverse(), until_s=8.0)
    perception = CameraPerception(motion, SK, _robot(), sc, 0.1)
    est: HumanStateEstimator = perception.estimator
    est.sources = ()  # frames by hand
    cam = est.calibration.cameras["main"].transform.inverse()  # robot -> camera
    a, b = (cam.apply(p.state(0.0).positions) for p in people_of(motion))
    rng = np.random.default_rng(5)

    def noisy(p: np.ndarray) -> np.ndarray:  # (an exact repeat is a stuck camera's frame)
        return p + rng.normal(0.0, 0.002, p.shape)

    for k in range(10):
        t = 0.03 * k
        est.process([_frame(0, t, noisy(a)), _frame(1, t, noisy(b))], t)
    out = est.estimate(0.27 - est.sensor_offset_s, np.zeros(6))
    assert out.valid and out.positions.shape == (2 * J, 3) and est.people == (0, 1)
    truth = [p.state(0.0).positions for p in people_of(motion)]
    np.testing.assert_allclose(out.positions[:J], truth[0], atol=0.05)
    np.testing.assert_allclose(out.positions[J:], truth[1], atol=0.05)
    # bad body ids are dropped and counted (and make the estimate invalid for the timeout:
    # tests/runtime/test_estimator_bodies.py); a new id starts a person of its own
    est.process([_frame(-1, 0.3, a), _frame(MAX_BODY_ID + 1, 0.3, a), _frame("x", 0.3, a)], 0.3)
    assert est.counters.frames_dropped_body == 3 and est.counters.people == 2
    # person 1 is not seen any more: after the timeout the whole estimate is invalid
    timeout = est.settings.fusion.timeout_s
    for k in range(10, 10 + int(timeout / 0.03) + 5):
        est.process([_frame(0, 0.03 * k, noisy(a))], 0.03 * k)
    late = est.estimate(0.03 * k - est.sensor_offset_s, np.zeros(6))
    assert not late.valid and late.reason.startswith("person 1:")
    assert late.positions.shape == (2 * J, 3)


def _robot():  # type: ignore[no-untyped-def]
    from hrcsafe.robot.model import RobotModel

    return RobotModel.load("ur5")


@pytest.mark.parametrize("perception", ["ground_truth", "cameras"])
def test_the_filter_keeps_clear_of_the_second_person(crowd, perception: str) -> None:  # type: ignore[no-untyped-def]
    sc = _reacher_second(crowd)
    hit = simulate(sc, "none", perception=perception).summary
    assert hit["contact_steps"] > 100  # the tool runs into the second person's hand
    safe = simulate(sc, "cbf", perception=perception).summary
    assert safe["contact_steps"] == 0 and safe["task_completed"]
    if perception == "cameras":
        assert safe["tracked_people"] == 2 and safe["tracker_invalid_s"] == 0.0
        assert safe["tracking_position_rmse_m"] < 0.03
