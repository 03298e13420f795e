"""Campaigns: deterministic whatever the workers or backend; failing runs replay exactly."""

from __future__ import annotations

import pytest

from hrcsafe.errors import ConfigError
from hrcsafe.sim.campaign import make_variant, run_campaign
from hrcsafe.sim.loop import simulate
from hrcsafe.sim.scenario import load_scenario, parse_scenario

pytestmark = pytest.mark.slow  # campaigns


@pytest.fixture(scope="module")
def base():
    return load_scenario("demo").with_changes(duration_s=1.2)


def test_a_scripted_person_leaves_the_robot_time_to_finish() -> None:
    """A variant of a scripted person who withdraws lasts until the task could be done at
    nominal speed after the withdrawal (a robot that waits for the person can complete it);
    a recorded person's variant keeps the scenario's duration."""
    from hrcsafe.sim.campaign import AROUND_TAIL_S, _path_configurations_cached

    demo = load_scenario("demo")
    _, path, _ = _path_configurations_cached(demo)
    scripted = recorded = 0
    for index in range(8):
        sc, drawn = make_variant(demo, 0, index)
        if "recording" in drawn:
            recorded += 1
            assert sc.duration_s == demo.duration_s and "person_done_s" not in drawn
        else:
            scripted += 1
            assert drawn["person_left_s"] == drawn["person_done_s"]
            expected = max(demo.duration_s, drawn["person_done_s"] + path.duration + AROUND_TAIL_S)
            assert sc.duration_s == pytest.approx(expected, abs=2e-3)
    assert scripted and recorded


def _strip(result: dict) -> dict:
    return {k: v for k, v in result.items() if k != "saved_scenarios"}


def test_variants_are_deterministic_and_valid(base) -> None:
    a, da = make_variant(base, 5, 3)
    b, db = make_variant(base, 5, 3)
    c, _ = make_variant(base, 5, 4)
    assert a.to_toml() == b.to_toml() and da == db
    assert a.to_toml() != c.to_toml()
    assert parse_scenario(a.to_toml()).tracking.mode == "cameras"


@pytest.fixture(scope="module")
def serial(base):
    return run_campaign(base, 3, ["cbf", "none"], seed=1, workers=1, perception="ground_truth")


def test_campaign_report_shape(serial) -> None:
    for name in ("cbf", "none"):
        c = serial["controllers"][name]
        assert c["runs"] == 3
        for key in (
            "contact_runs",
            "robot_caused_contact_runs",
            "task_completion_rate",
            "task_time_ratio_median",
            "stopped_s_total",
        ):
            assert key in c
        assert set(c["min_separation_m"]) == {"min", "p01", "median"}


def test_same_results_with_two_workers(base, serial) -> None:
    two = run_campaign(base, 3, ["cbf", "none"], seed=1, workers=2, perception="ground_truth")
    assert _strip(two) == _strip(serial)


def test_same_results_on_a_local_dask_cluster(base, serial) -> None:
    distributed = pytest.importorskip("distributed")
    with distributed.LocalCluster(
        n_workers=2, threads_per_worker=1, processes=True, dashboard_address=None
    ) as cluster:
        res = run_campaign(
            base,
            3,
            ["cbf", "none"],
            seed=1,
            backend="dask",
            address=cluster.scheduler_address,
            perception="ground_truth",
        )
    assert _strip(res) == _strip(serial)


def test_failing_runs_are_saved_and_replay_exactly(base, tmp_path) -> None:
    res = run_campaign(base, 2, ["none"], seed=2, perception="ground_truth", out_dir=tmp_path)
    saved = res["saved_scenarios"]
    for path in saved:
        sc = load_scenario(path)
        s = simulate(sc, "none").summary
        assert s["contact_steps"] > 0 or s["qp_failures"] > 0
    # the aggregate counts match the saved files for the 'none' controller
    assert len(saved) >= res["controllers"]["none"]["contact_runs"]


def test_bad_campaign_arguments(base) -> None:
    with pytest.raises(ConfigError, match="runs"):
        run_campaign(base, 0)
    with pytest.raises(ConfigError, match="backend"):
        run_campaign(base, 1, backend="slurm")
    with pytest.raises(ConfigError, match="address"):
        run_campaign(base, 1, backend="dask")
