"""The ``around`` campaign family: people anywhere around the robot, reaching for any link."""

from __future__ import annotations

import math

import numpy as np
import pytest

from hrcsafe.sim.campaign import AROUND_TAIL_S, RunRecord, aggregate, make_variant
from hrcsafe.sim.scenario import load_scenario, parse_scenario

#: A variant of seed 0 whose person walks up (``drawn["walks_in"]``).
WALKS_UP = 46


@pytest.fixture(scope="module")
def variants():
    base = load_scenario("around")
    return base, [make_variant(base, 0, i) for i in range(40)]


def test_around_variants_are_deterministic(variants) -> None:
    base, vs = variants
    again, drawn = make_variant(base, 0, 3)
    assert again.to_toml() == vs[3][0].to_toml() and drawn == vs[3][1]
    assert parse_scenario(vs[3][0].to_toml()).human.kind == "scripted"


def test_people_stand_all_around_and_reach_every_link(variants) -> None:
    _, vs = variants
    az = np.array([d["azimuth_deg"] for _, d in vs])
    counts, _ = np.histogram(az, bins=4, range=(-180, 180))
    assert (counts > 0).all()  # every quadrant around the point reached for
    scripted = [d for sc, d in vs if sc.human.kind == "scripted"]
    recorded = [d for sc, d in vs if sc.human.kind == "vicon"]
    assert len(recorded) >= 5 and len(scripted) >= 20
    links = {d["link"] for d in scripted}
    assert len(links) >= 5
    speeds = [d["peak_hand_speed"] for d in scripted]
    assert min(speeds) >= 0.4 and max(speeds) <= 2.0 and max(speeds) > 1.6
    for _, d in vs:
        assert math.hypot(*d["stands_at_xy"]) > 0.45  # nobody inside the robot's base
    # most walk away, at walking speeds up to 2.0 m/s (walking up needs time before the
    # reach: 12 of the first 300 variants, none of these 40; see the variant below)
    assert 20 <= sum("person_left_s" in d for _, d in vs) < 40
    for sc, d in vs:
        walk = sc.human.walk
        assert all(w.speed is None or 1.0 <= w.speed <= 2.0 for w in walk)
        if "person_left_s" in d:  # gone from the robot's reach (the base is at the origin)
            ref = sc.human.pelvis_xyz if sc.human.kind == "scripted" else sc.human.offset_xyz
            gone = np.asarray(d["stands_at_xy"]) + np.subtract(walk[-1].xy, ref[:2])
            assert math.hypot(*gone) >= 2.0 - 1e-9


def test_a_person_who_walks_up_comes_from_afar_and_arrives_before_the_reach() -> None:
    sc, d = make_variant(load_scenario("around"), 0, WALKS_UP)
    assert d["walks_in"]
    walk = sc.human.walk
    start, here = np.asarray(walk[0].xy), np.asarray(walk[1].xy)
    assert np.linalg.norm(start - here) >= 1.5 - 1e-9
    ref = sc.human.pelvis_xyz if sc.human.kind == "scripted" else sc.human.offset_xyz
    np.testing.assert_allclose(here, ref[:2], atol=1e-12)
    arrive = walk[0].wait_s + 15 / 8 * float(np.linalg.norm(start - here)) / walk[1].speed
    assert arrive <= d["acts_at_s"] + 1e-9


def test_nobody_starts_inside_the_arm(variants) -> None:
    from hrcsafe.geometry.capsules import min_capsule_distances
    from hrcsafe.human.skeleton import default_skeleton
    from hrcsafe.robot.model import RobotModel
    from hrcsafe.sim.campaign import AROUND_START_CLEARANCE_M
    from hrcsafe.sim.humans import build_human, joint_positions
    from hrcsafe.sim.loop import build_path

    base, vs = variants
    robot, sk = RobotModel.load("ur5"), default_skeleton()
    _, q0 = build_path(base, robot)
    ra, rb = robot.capsules_at(q0)
    for sc, _ in vs:
        pos, valid = joint_positions(build_human(sc.human, sk, sc.robot.base.inverse()), 0.0)
        hv = valid[sk.capsule_proximal] & valid[sk.capsule_distal]
        ha = np.where(hv[:, None], pos[sk.capsule_proximal], 0.0)
        hb = np.where(hv[:, None], pos[sk.capsule_distal], 0.0)
        d = min_capsule_distances(
            ra[None], rb[None], robot.capsules.radius, ha[None], hb[None], sk.capsule_radius,
            hv[None],
        )[0]  # fmt: skip
        assert d[0] >= AROUND_START_CLEARANCE_M - 1e-9


def test_every_run_lasts_until_the_task_can_be_done_after_the_person_left(variants) -> None:
    base, vs = variants
    for sc, d in vs:
        end = d.get("person_left_s", d["person_done_s"])
        assert sc.duration_s >= end + 3.9 + AROUND_TAIL_S - 1e-9
        assert sc.duration_s >= base.duration_s


def test_the_cameras_look_at_the_person_from_the_front(variants) -> None:
    _, vs = variants
    for sc, d in vs:
        pel = np.array([*d["stands_at_xy"], 0.0])
        for cam in sc.tracking.cameras:
            eye, target = np.asarray(cam.eye), np.asarray(cam.target)
            np.testing.assert_allclose(target[:2], pel[:2], atol=1e-12)
            to_eye = (eye - pel)[:2]
            # in front of the person's chest (within 90 degrees of the robot's direction)
            toward_robot = -pel[:2] / np.linalg.norm(pel[:2])
            assert to_eye @ toward_robot > 0.0
            assert np.linalg.norm(to_eye) >= 2.5 - 1e-9


def test_the_report_breaks_runs_down_per_link_and_counts_the_people_who_left() -> None:
    summaries = [
        {"contact_steps": c, "robot_caused_contact_steps": r, "task_completed": done,
         "task_time_s": 4.0 if done else None, "nominal_task_time_s": 3.9, "stopped_s": 0.0,
         "qp_failures": 0, "min_separation_m": 0.1, "max_human_speed_mps": 1.0,
         "min_separation_link": link, "duration_s": 10.0}
        for c, r, done, link in ((0, 0, True, "forearm"), (5, 2, False, "forearm"),
                                 (0, 0, True, "wrist_1"))
    ]  # fmt: skip
    recs = [
        RunRecord(k, "", {"person_left_s": 3.0} if k < 2 else {}, {"cbf": s})
        for k, s in enumerate(summaries)
    ]
    out = aggregate(recs, ["cbf"])["cbf"]
    assert out["by_robot_link"] == {
        "forearm": {"runs": 2, "contact_runs": 1, "robot_caused_contact_runs": 1},
        "wrist_1": {"runs": 1, "contact_runs": 0, "robot_caused_contact_runs": 0},
    }
    assert out["person_left_runs"] == 2 and out["task_completion_rate_person_left"] == 0.5
    assert out["robot_caused_variants"] == [1]
    assert out["task_delay_s_median"] == pytest.approx(0.1)


@pytest.mark.slow
@pytest.mark.parametrize("index", [2])
def test_the_braking_check_keeps_reaches_for_the_arm_from_being_hit(index: int) -> None:
    """An ``around`` variant of seed 0 (a person reaches for the first wrist link at 1.5 m/s
    and stays) in which the barrier QP alone lets a link move into the hand: with the braking
    check (the default), no contact is robot-caused."""
    import copy

    from hrcsafe.sim.loop import simulate
    from hrcsafe.sim.scenario import parse_data

    sc, _ = make_variant(load_scenario("around"), 0, index)
    raw = copy.deepcopy(sc.raw)
    raw.setdefault("controller", {})["braking_check"] = False
    unchecked = simulate(parse_data(raw, f"around variant {index}"), "cbf").summary
    assert unchecked["robot_caused_contact_steps"] > 0
    s = simulate(sc, "cbf").summary  # the default: with the check
    assert s["robot_caused_contact_steps"] == 0
    ev = s["safety_events"]
    assert ev["braking_check_stops"] + ev["braking_check_slowdowns"] > 0
