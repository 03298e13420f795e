"""Closed-loop runs: the barrier filter prevents the contact that the nominal controller makes."""

from __future__ import annotations

import numpy as np
import pytest

from hrcsafe.control.barriers import BarrierRows, CapsuleBarrier
from hrcsafe.sim.loop import simulate
from hrcsafe.sim.metrics import SUMMARY_KEYS
from hrcsafe.sim.scenario import load_scenario

pytestmark = pytest.mark.slow  # closed-loop runs


@pytest.fixture(scope="module")
def demo():
    """The demo as the barrier QP alone answers it (the braking check off: these tests are
    about the rows)."""
    sc = load_scenario("demo")
    return sc.with_changes(duration_s=4.5, controller={"braking_check": False})


@pytest.fixture(scope="module")
def runs(demo):
    return {c: simulate(demo, c, "default") for c in ("cbf", "none")}


def test_nominal_controller_hits_the_person(runs) -> None:
    s = runs["none"].summary
    assert s["contact_steps"] > 0
    assert s["min_separation_m"] < 0.0


def test_barrier_controller_keeps_the_margin_and_finishes(runs) -> None:
    s = runs["cbf"].summary
    assert s["contact_steps"] == 0
    assert s["min_separation_m"] > 0.0
    assert s["min_barrier_distance_m"] >= s["ds_m"] - 0.005
    assert s["task_completed"]
    assert s["task_time_s"] <= 1.15 * s["nominal_task_time_s"]
    assert s["qp_failures"] == 0
    assert set(SUMMARY_KEYS) <= set(s)


def test_removing_the_barrier_rows_brings_the_contact_back(demo, monkeypatch) -> None:
    """The same controller with its barrier rows emptied collides: the rows do the work."""
    original = CapsuleBarrier.rows

    def no_rows(self, kin, human) -> BarrierRows:
        r = original(self, kin, human)
        return r._replace(
            A=np.zeros((0, r.A.shape[1])),
            upper=np.zeros(0),
            links=r.links[:0],
            h=r.h[:0],
            hd=r.hd[:0],
            barrier=r.barrier[:0],
            human_capsule=r.human_capsule[:0],
            control_point=r.control_point[:0],
            human_point=r.human_point[:0],
            violated=r.violated[:0],
            n_violated=0,
            names=(),
        )

    monkeypatch.setattr(CapsuleBarrier, "rows", no_rows)
    s = simulate(demo, "cbf", "default").summary
    assert s["contact_steps"] > 0


def test_the_default_with_its_braking_check_waits_and_finishes() -> None:
    """With the braking check (the default) the arm keeps clear of where the hand can be
    within its stopping time, slowing down instead of passing 0.1 m from the hand, and still
    finishes within the demo's 6 s."""
    s = simulate(load_scenario("demo"), "cbf", "default").summary
    assert s["contact_steps"] == 0 and s["robot_caused_contact_steps"] == 0
    assert s["min_separation_m"] > 0.15  # more than 2 m/s x (0.1 s + one period) clear
    ev = s["safety_events"]
    assert ev["braking_check_stops"] + ev["braking_check_slowdowns"] > 0
    assert s["task_completed"] and s["task_time_s"] < 6.0


def test_logs_are_consistent(runs) -> None:
    log = runs["cbf"].log
    assert len(log.t) == len(log.separation) == len(log.q)
    assert np.isfinite(log.q).all() and np.isfinite(log.qd).all()
    assert np.all(np.abs(log.qd) <= 3.2 + 1e-9)
    assert set(np.unique(log.mode)) <= {"qp", "fallback", "brake"}
