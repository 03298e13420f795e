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
