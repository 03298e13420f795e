"""Speed and separation monitoring (ISO/TS 15066) and zones: formulas and closed-loop behaviour."""

from __future__ import annotations

import numpy as np
import pytest

from hrcsafe.control.baselines import (
    SsmSettings,
    ZoneSettings,
    allowed_robot_speed,
    iso13855_human_speed,
    protective_separation,
    zone_scale,
)
from hrcsafe.errors import ConfigError
from hrcsafe.sim.compare import compare, comparison_summary, parse_controllers
from hrcsafe.sim.scenario import load_scenario

pytestmark = pytest.mark.slow  # closed-loop comparisons


def test_protective_separation_hand_computed() -> None:
    s = SsmSettings(
        reaction_time_s=0.1,
        stopping_time_s=0.3,
        intrusion_m=0.05,
        sensor_uncertainty_m=0.02,
        robot_uncertainty_m=0.01,
    )
    # S_h = 1.6 (0.1 + 0.3) = 0.64; S_r = 0.5 * 0.1 = 0.05; S_s = 0.5 * 0.3 / 2 = 0.075
    # C + Z_d + Z_r = 0.08  ->  S_p = 0.845
    assert protective_separation(0.5, 1.6, s) == pytest.approx(0.845)
    # a stopped robot still needs the human's travel plus the uncertainties
    assert protective_separation(0.0, 2.0, s) == pytest.approx(2.0 * 0.4 + 0.08)
    # inverse: the allowed speed at S = S_p(0.5) is 0.5
    assert allowed_robot_speed(0.845, 1.6, s) == pytest.approx(0.5)
    assert allowed_robot_speed(0.3, 1.6, s) == 0.0


def test_iso13855_speeds() -> None:
    assert iso13855_human_speed(0.49) == 2.0
    assert iso13855_human_speed(0.5) == 1.6
    assert iso13855_human_speed(2.0) == 1.6


def test_zone_logic() -> None:
    z = ZoneSettings(red_m=0.3, yellow_m=0.8, reduced_scale=0.25)
    assert zone_scale(1.0, z) == 1.0
    assert zone_scale(0.8, z) == 0.25
    assert zone_scale(0.5, z) == 0.25
    assert zone_scale(0.3, z) == 0.0
    assert zone_scale(-0.1, z) == 0.0


def test_parse_controllers() -> None:
    assert parse_controllers("cbf, ssm") == ["cbf", "ssm"]
    with pytest.raises(ConfigError, match="controllers"):
        parse_controllers("cbf,warp")
    with pytest.raises(ConfigError):
        parse_controllers("cbf,cbf")


@pytest.fixture(scope="module")
def runs():
    sc = load_scenario("demo")
    return sc, compare(sc, ["cbf", "ssm", "zones", "none"])


def test_compare_identical_inputs_and_outcomes(runs) -> None:
    sc, r = runs
    summary = comparison_summary(sc, r)
    assert set(summary["controllers"]) == {"cbf", "ssm", "zones", "none"}
    s = {k: v.summary for k, v in r.items()}
    # every run saw the same person
    import numpy as np

    np.testing.assert_allclose(r["cbf"].log.human_positions[0], r["ssm"].log.human_positions[0])
    assert s["none"]["contact_steps"] > 0
    for name in ("cbf", "ssm", "zones"):
        assert s[name]["contact_steps"] == 0, name
    # the baselines keep the path but lose time
    assert s["ssm"]["path_deviation_max_m"] < 0.02
    assert s["ssm"]["stopped_s"] > s["cbf"]["stopped_s"] + 1.0
    assert s["cbf"]["task_completed"]
    assert not s["ssm"]["task_completed"] or s["cbf"]["task_time_s"] < s["ssm"]["task_time_s"]


def test_bad_baseline_settings(runs) -> None:
    sc, _ = runs
    with pytest.raises(ConfigError, match=r"ssm\.reaction_time_s"):
        sc.with_changes(ssm={"reaction_time_s": -1.0})
    with pytest.raises(ConfigError, match=r"zones\.red_m"):
        sc.with_changes(zones={"red_m": 0.9})
    with pytest.raises(ConfigError, match=r"zones\.purple_m"):
        sc.with_changes(zones={"purple_m": 0.9})


def test_ssm_and_zones_tables_change_the_run(runs) -> None:
    """The documented [ssm] and [zones] tables are read and used."""
    from hrcsafe.sim.loop import simulate

    sc, r = runs
    creep = sc.with_changes(zones={"reduced_scale": 0.1})
    brisk = sc.with_changes(zones={"reduced_scale": 0.9})
    assert creep.zones.reduced_scale == 0.1

    def motion(run) -> float:
        return float(np.sum(np.abs(run.log.qd)) * 1e-3)  # summed joint travel [rad]

    assert motion(simulate(brisk, "zones")) > 2.0 * motion(simulate(creep, "zones"))
    measured = sc.with_changes(ssm={"measured_human_speed": True})
    assert measured.ssm.measured_human_speed
    s_iso = r["ssm"].summary
    s_measured = simulate(measured, "ssm").summary
    assert s_measured["stopped_s"] < s_iso["stopped_s"] - 0.5
