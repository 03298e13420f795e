"""The runnable examples run (examples/ros2_node.py has its own test with a stand-in node)."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import pytest

EXAMPLES = Path(__file__).resolve().parents[1] / "examples"


@pytest.mark.slow
@pytest.mark.parametrize(
    ("script", "expect"),
    [
        ("01_one_safety_cycle.py", ["mode: qp", "external joint-velocity command -> qp"]),
        ("02_run_scenario.py", ["none  contact steps", "cbf   contact steps    0"]),
    ],
)
def test_an_example_runs(script: str, expect: list[str]) -> None:
    run = subprocess.run(
        [sys.executable, str(EXAMPLES / script)], capture_output=True, text=True, timeout=300
    )
    assert run.returncode == 0, run.stderr[-2000:]
    for text in expect:
        assert text in run.stdout, run.stdout


@pytest.mark.slow
def test_tracker_tuning_measures_the_default_ekf_against_the_papers() -> None:
    # the claim behind the default EKF Q (docs/tracking.md, "Choosing Q") on one recording:
    # fewer orientation rejections and (re-)initialisations, positions unchanged
    import importlib.util

    spec = importlib.util.spec_from_file_location("tracker_tuning", EXAMPLES / "tracker_tuning.py")
    assert spec is not None and spec.loader is not None
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    paper = mod.one_recording("TossTheCan-1", {}, {"q_step": [1e-5, 1e-4, 1e-2]})
    default = mod.one_recording("TossTheCan-1", {}, {})
    assert paper["n"] > 1000
    assert abs(default["n"] - paper["n"]) <= 0.01 * paper["n"]
    assert default["ori_rej"] < 0.5 * paper["ori_rej"]
    assert default["inits"] < paper["inits"]
    assert default["ang"] < paper["ang"]
    assert default["pos"] / default["n"] == pytest.approx(paper["pos"] / paper["n"], rel=0.05)
