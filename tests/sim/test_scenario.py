"""Scenario files: built-ins load; bad values get errors that name the key."""

from __future__ import annotations

from pathlib import Path

import pytest

from hrcsafe.errors import ConfigError, RobotModelError, ScenarioError, UnreachableTargetError
from hrcsafe.settings import controller_settings, loop_settings, preset
from hrcsafe.sim.loop import simulate
from hrcsafe.sim.scenario import builtin_scenarios, load_scenario, parse_scenario

GOOD = """
name = "t"
duration_s = 1.0
[robot]
name = "ur5"
q_seed = [0.0, -1.8, 1.8, -1.57, -1.57, 0.0]
[path]
waypoints = [[0.4, -0.2, 0.3], [0.4, 0.2, 0.3]]
speed = 0.3
[human]
kind = "none"
"""


def test_builtins_load() -> None:
    names = builtin_scenarios()
    assert "demo" in names
    for n in names:
        assert load_scenario(n).name == n


def test_unknown_scenario_names_the_builtins(tmp_path) -> None:
    with pytest.raises(ScenarioError, match="demo"):
        load_scenario("no-such-scenario")
    with pytest.raises(ScenarioError, match="existing"):
        load_scenario(tmp_path / "missing.toml")


@pytest.mark.parametrize(
    ("old", "new", "key"),
    [
        ("duration_s = 1.0", "duration_s = -1.0", "duration_s"),
        ("duration_s = 1.0", "", "duration_s"),
        ("speed = 0.3", "speed = -0.3", "path.speed"),
        ("speed = 0.3", "", "path.speed"),
        ('name = "t"', 'name = "t"\nbogus = 1', "bogus"),
        (
            "waypoints = [[0.4, -0.2, 0.3], [0.4, 0.2, 0.3]]",
            "waypoints = [[0.4, 0.3]]",
            "path.waypoints",
        ),
        (
            "waypoints = [[0.4, -0.2, 0.3], [0.4, 0.2, 0.3]]",
            'waypoints = [[0.4, -0.2, 0.3], [0.4, "0.2", 0.3]]',
            "path.waypoints",
        ),
        (
            "waypoints = [[0.4, -0.2, 0.3], [0.4, 0.2, 0.3]]",
            "waypoints = [[0.4, -0.2, 0.3], [1e6, 0.2, 0.3]]",
            "path.waypoints",
        ),
        ('name = "ur5"', 'name = "ur5"\nbase_xzy = [0.0, 0.0, 0.5]', "robot.base_xzy"),
        ("q_seed = [0.0, -1.8, 1.8, -1.57, -1.57, 0.0]", 'q_seed = [0.0, "a"]', "robot.q_seed"),
        ("speed = 0.3", "speed = 0.3\nsped = 0.4", "path.sped"),
        ("speed = 0.3", "speed = 1e-9", "path.speed"),
        ("speed = 0.3", 'speed = "fast"', "path.speed"),
        ("duration_s = 1.0", "duration_s = 1e5", "duration_s"),
        ("duration_s = 1.0", "duration_s = nan", "duration_s"),
        ('kind = "none"', 'kind = "none"\nrecording = "x"', "human.recording"),
        ('kind = "none"', 'kind = "none"\n[ssm]\ndeceleration = 0.0', "ssm.deceleration"),
        ('kind = "none"', 'kind = "none"\n[zones]\nred_m = "near"', "zones.red_m"),
        ('kind = "none"', 'kind = "none"\n[controller]\nalpha = inf', "controller.alpha"),
        ('kind = "none"', 'kind = "none"\n[loop]\ntracker_period = 1e6', "loop.tracker_period"),
    ],
)
def test_bad_values_name_the_key(old: str, new: str, key: str) -> None:
    with pytest.raises(ScenarioError) as info:
        parse_scenario(GOOD.replace(old, new))
    assert info.value.key == key


def test_bad_controller_settings() -> None:
    with pytest.raises(ConfigError, match=r"controller\.alpha"):
        controller_settings("default", {"alpha": -1.0})
    with pytest.raises(ConfigError, match=r"controller\.nonsense"):
        controller_settings("default", {"nonsense": 1.0})
    with pytest.raises(ConfigError, match=r"controller\.barrier"):
        controller_settings("default", {"barrier": "magic"})
    with pytest.raises(ConfigError, match="preset"):
        preset("fast")
    c = controller_settings("default", {"period": 0.0025})
    with pytest.raises(ConfigError, match=r"multiple of loop\.sim_dt"):
        loop_settings("default", c, {"sim_dt": 0.001})


def test_paper_preset_is_table1() -> None:
    c, loop = preset("paper")
    assert (c.period, c.alpha, c.beta, c.gamma, c.qp_dt, c.ds, c.a_e, c.b_e) == (
        0.04,
        1.4,
        8.0,
        30.0,
        0.04,
        0.10,
        2.0,
        1.0,
    )
    assert c.kp == (20, 20, 20, 10, 10, 10) and c.kd == (20, 20, 20, 10, 10, 10)
    assert c.barrier == "paper" and c.control_point == "midpoint"
    assert loop.bridge_period == 0.008 and loop.tracker_period == 0.04
    assert c.fallback_step_factor == pytest.approx(0.8)


def test_unreachable_path_point_is_reported() -> None:
    sc = parse_scenario(GOOD.replace("[0.4, 0.2, 0.3]]", "[1.6, 0.2, 0.3]]"))
    with pytest.raises(UnreachableTargetError, match="out of reach"):
        simulate(sc)


def test_unknown_robot_is_reported() -> None:
    sc = parse_scenario(GOOD.replace('name = "ur5"', 'name = "r2d2"'))
    with pytest.raises(RobotModelError, match="r2d2"):
        simulate(sc)


def test_bad_human_table() -> None:
    with pytest.raises(ScenarioError, match=r"human\.kind"):
        parse_scenario(GOOD.replace('kind = "none"', 'kind = "ghost"'))
    with pytest.raises(ScenarioError, match=r"human\.target_xyz"):
        parse_scenario(
            GOOD.replace('kind = "none"', 'kind = "scripted"\npelvis_xyz = [1.0, 0.0, 0.2]')
        )
    far = 'kind = "scripted"\npelvis_xyz = [1.0, 0.0, 0.2]\ntarget_xyz = [3.0, 0.0, 0.2]'
    sc = parse_scenario(GOOD.replace('kind = "none"', far))
    with pytest.raises(ConfigError, match=r"human\.target_xyz"):
        simulate(sc)  # out of the arm's reach: found when the motion is built


def test_unreadable_files_are_scenario_errors(tmp_path) -> None:
    binary = tmp_path / "binary.toml"
    binary.write_bytes(b"\x00\xff\xfe garbage")
    latin = tmp_path / "latin.toml"
    latin.write_bytes(GOOD.replace('"t"', '"caf\xe9"').encode("latin-1"))
    for path in (binary, latin):
        with pytest.raises(ScenarioError):
            load_scenario(path)


def test_round_trip_and_with_changes() -> None:
    sc = parse_scenario(GOOD)
    again = parse_scenario(sc.to_toml())
    assert again.to_toml() == sc.to_toml()
    longer = sc.with_changes(duration_s=2.5)
    assert longer.duration_s == 2.5 and sc.duration_s == 1.0
    with pytest.raises(ScenarioError, match="duration_s"):
        sc.with_changes(duration_s=-1.0)


def test_a_folder_named_like_a_builtin_does_not_hide_it(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    (tmp_path / "demo").mkdir()  # a campaign's output folder, say
    monkeypatch.chdir(tmp_path)
    assert load_scenario("demo").source == "builtin:demo"
    with pytest.raises(ScenarioError):
        load_scenario("./demo")  # a path: a folder is not a scenario file
