"""The settings and files that would switch a safety function off, each refused where it enters
with one clear line from the CLI (exit status 2) and no traceback."""

from __future__ import annotations

import re
from importlib import resources
from pathlib import Path

import pytest

from hrcsafe.cli import main
from hrcsafe.errors import ConfigError
from hrcsafe.settings import ControllerSettings, LoopSettings, check_rates

DEMO = resources.files("hrcsafe").joinpath("scenarios/demo.toml").read_text()
CAPSULES = resources.files("hrcsafe.robot").joinpath("data/ur5.toml").read_text()


def _with(extra: str = "", replace: tuple[str, str] | None = None) -> str:
    text = DEMO
    if replace is not None:
        assert replace[0] in text
        text = text.replace(*replace)
    return text + extra


#: (scenario text, the key the error must name)
CASES = {
    "tracking latency nan (froze the person at t = 0)": (
        _with(replace=('mode = "ground_truth"', 'mode = "ground_truth"\nlatency_s = nan')),
        "tracking.latency_s",
    ),
    "tracker period 1e6 s": (_with("\n[loop]\ntracker_period = 1e6\n"), "loop.tracker_period"),
    "fallback period 1e6 s": (
        _with("\n[controller]\nfallback_period = 1e6\n"),
        "controller.fallback_period",
    ),
    "fallback factor 0.999999 (a fallback that never brakes)": (
        _with("\n[controller]\nfallback_factor = 0.999999\n"),
        "controller.fallback_factor",
    ),
    "braking deceleration 1e-6": (
        _with("\n[controller]\nmax_deceleration = 1e-6\n"),
        "controller.max_deceleration",
    ),
    "tracker timeout 1e6 s": (
        _with(
            replace=('mode = "ground_truth"', 'mode = "ground_truth"\nfusion = {timeout_s = 1e6}')
        ),
        "tracking.fusion.timeout_s",
    ),
    "SSM deceleration 0": (_with("\n[ssm]\ndeceleration = 0.0\n"), "ssm.deceleration"),
    "SSM deceleration 1e-9": (_with("\n[ssm]\ndeceleration = 1e-9\n"), "ssm.deceleration"),
    "zones deceleration 0": (_with("\n[zones]\ndeceleration = 0.0\n"), "zones.deceleration"),
    "SSM reaction and stopping times 0": (
        _with("\n[ssm]\nreaction_time_s = 0.0\nstopping_time_s = 0.0\n"),
        "ssm.reaction_time_s",
    ),
    "an optimizer faster than the bridge": (
        _with("\n[controller]\nperiod = 0.002\n[loop]\nbridge_period = 0.008\n"),
        "loop.bridge_period",
    ),
    "a watchdog shorter than two bridge periods": (
        _with("\n[controller]\nperiod = 0.04\n[loop]\nbridge_period = 0.008\nwatchdog_s = 0.01\n"),
        "loop.watchdog_s",
    ),
    "a 1e6 m waypoint": (
        _with(replace=("[0.35, 0.0, 0.40], [0.45", "[1e6, 0.0, 0.40], [0.45")),
        "path.waypoints",
    ),
    "a string in a number list": (
        _with(replace=("[0.35, 0.0, 0.40], [0.45", '["a", 0.0, 0.40], [0.45')),
        "path.waypoints",
    ),
    "path speed 1e-9": (_with(replace=("speed = 0.5", "speed = 1e-9")), "path.speed"),
    "duration 1e5 s": (_with(replace=("duration_s = 6.0", "duration_s = 1e5")), "duration_s"),
    "calibration 1e6 s": (
        _with(replace=('mode = "ground_truth"', 'mode = "ground_truth"\ncalibration_s = 1e6')),
        "tracking.calibration_s",
    ),
}


@pytest.mark.parametrize("case", list(CASES))
def test_a_setting_that_would_switch_safety_off_is_refused(
    case: str, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    text, key = CASES[case]
    path = tmp_path / "scenario.toml"
    path.write_text(text, encoding="utf-8")
    assert main(["run", str(path), "--json"]) == 2
    err = capsys.readouterr().err.strip()
    assert "\n" not in err and "Traceback" not in err
    assert err.startswith("hrcsafe: error:") and f"'{key}'" in err, err


def test_a_path_that_would_take_longer_than_600_s_is_refused_before_allocation(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    points = ", ".join(
        f"[{0.3 + 0.2 * (i % 2)}, {0.2 * ((i // 2) % 2) - 0.1}, 0.4]" for i in range(2000)
    )
    text = re.sub(r"waypoints = \[.*\]\n", f"waypoints = [{points}]\n", DEMO, count=1)
    path = tmp_path / "long.toml"
    path.write_text(text.replace("speed = 0.5", "speed = 1e-3"), encoding="utf-8")
    assert main(["run", str(path), "--json"]) == 2
    err = capsys.readouterr().err
    assert "'path.speed'" in err and "within 600 s" in err


@pytest.mark.parametrize(
    ("content", "match"),
    [
        (CAPSULES.replace("barrier = true", 'barrier = "false"', 1), r"capsules\[0\]\.barrier"),
        (CAPSULES.replace("barrier = true", "barrier = false"), "at least one capsule"),
        (re.sub(r"radius = [0-9.]+", "radius = 1e6", CAPSULES, count=1), r"capsules\[0\]\.radius"),
        (b"\x00\xff\xfe" * 10, "UTF-8|utf-8"),
        ("robot = 'ur5'\n# caf\xe9\n".encode("latin-1"), "UTF-8|utf-8"),
    ],
)
def test_a_capsule_file_that_would_switch_safety_off_is_refused(
    content: str | bytes, match: str, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    caps = tmp_path / "caps.toml"
    if isinstance(content, bytes):
        caps.write_bytes(content)
    else:
        caps.write_text(content, encoding="utf-8")
    scenario = tmp_path / "scenario.toml"
    scenario.write_text(
        DEMO.replace('name = "ur5"', f'name = "ur5"\ncapsule_file = "{caps}"'), encoding="utf-8"
    )
    assert main(["run", str(scenario), "--json"]) == 2
    err = capsys.readouterr().err.strip()
    assert "\n" not in err and re.search(match, err), err


def test_the_rate_rules_hold_for_the_settings_objects_too() -> None:
    with pytest.raises(ConfigError, match=r"loop\.bridge_period"):
        check_rates(LoopSettings(bridge_period=0.008), ControllerSettings(period=0.002))
    with pytest.raises(ConfigError, match=r"controller\.fallback_factor"):
        ControllerSettings(fallback_factor=0.999, fallback_period=0.04)
    ControllerSettings(fallback_factor=0.912, fallback_period=0.04)  # 9.9 % left after 1 s
