"""Every file reader over mutated files: a scenario, capsule or skeleton file that is cut,
garbled, has lines deleted or repeated, or a value replaced by anything (NaN, inf, huge,
negative, a string, a list) is either read, and then within its documented ranges, or refused
with the package's own error; nothing else ever escapes.  (The Vicon reader has its own:
test_vicon_fuzz.py.)"""

from __future__ import annotations

import re
from importlib import resources
from pathlib import Path

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from hrcsafe.config import MAX_SETTINGS_FILE_BYTES
from hrcsafe.errors import ConfigError, RobotModelError, ScenarioError
from hrcsafe.human.skeleton import load_skeleton
from hrcsafe.robot.model import RobotModel
from hrcsafe.sim.scenario import Scenario, load_scenario, parse_scenario

SCENARIOS = {
    n: resources.files("hrcsafe").joinpath(f"scenarios/{n}.toml").read_text()
    for n in ("demo", "block", "handover")
}
CAPSULES = resources.files("hrcsafe.robot").joinpath("data/ur5.toml").read_text()
SKELETON = resources.files("hrcsafe.human").joinpath("data/skeleton.toml").read_text()
NUMBER = re.compile(r"(?<![\w.])-?\d+(\.\d+)?(e-?\d+)?(?![\w.])")

#: Replacement values: TOML literals of every kind that can go wrong.
VALUES = st.sampled_from(
    [
        "nan",
        "inf",
        "-inf",
        "1e308",
        "-1e308",
        "1e-308",
        "0",
        "-1",
        "1e9",
        "-0.0",
        '"1.0"',
        '"false"',
        "true",
        "[]",
        "[1, 2]",
        "{}",
        '""',
        "99999999999999999999",
    ]
)


@st.composite
def mutated(draw: st.DrawFn, text: str) -> str:
    """``text`` with one to three mutations."""
    for _ in range(draw(st.integers(1, 3))):
        lines = text.split("\n")
        kind = draw(st.sampled_from(["value", "delete", "repeat", "cut", "bytes", "swap"]))
        if kind == "value":
            spots = list(NUMBER.finditer(text))
            if spots:
                m = spots[draw(st.integers(0, len(spots) - 1))]
                text = text[: m.start()] + draw(VALUES) + text[m.end() :]
        elif kind == "delete" and len(lines) > 1:
            del lines[draw(st.integers(0, len(lines) - 1))]
            text = "\n".join(lines)
        elif kind == "repeat":
            k = draw(st.integers(0, len(lines) - 1))
            lines.insert(k, lines[k])
            text = "\n".join(lines)
        elif kind == "cut":
            text = text[: draw(st.integers(0, len(text)))]
        elif kind == "bytes":
            k = draw(st.integers(0, len(text)))
            text = text[:k] + draw(st.text(max_size=8)) + text[k:]
        elif kind == "swap" and len(lines) > 1:
            i, j = draw(st.integers(0, len(lines) - 1)), draw(st.integers(0, len(lines) - 1))
            lines[i], lines[j] = lines[j], lines[i]
            text = "\n".join(lines)
    return text


@st.composite
def mutated_scenario(draw: st.DrawFn) -> str:
    return draw(mutated(SCENARIOS[draw(st.sampled_from(sorted(SCENARIOS)))]))


@settings(max_examples=300, deadline=None, database=None)
@given(text=mutated_scenario())
def test_a_mutated_scenario_is_read_or_refused(text: str) -> None:
    try:
        sc = parse_scenario(text, "fuzz")
    except ConfigError:  # ScenarioError is one
        return
    assert isinstance(sc, Scenario)
    # what was accepted is a valid scenario: it survives its own round trip unchanged
    again = parse_scenario(sc.to_toml(), "fuzz-again")
    assert again.to_toml() == sc.to_toml()


@settings(
    max_examples=60,
    deadline=None,
    database=None,
    suppress_health_check=[HealthCheck.function_scoped_fixture],
)
@given(text=mutated(CAPSULES))
def test_a_mutated_capsule_file_is_read_or_refused(tmp_path: Path, text: str) -> None:
    path = tmp_path / "caps.toml"
    path.write_text(text, encoding="utf-8")
    try:
        robot = RobotModel.load("ur5", path)
    except RobotModelError:
        return
    caps = robot.capsules
    assert caps.barrier.any()
    assert ((caps.radius > 0) & (caps.radius <= 1.0)).all()


@st.composite
def mutated_skeleton(draw: st.DrawFn) -> str:
    """The packaged skeleton file mutated, and maybe one joint's name somewhere replaced (a
    parent, a mirror, a capsule end) by another joint's, an empty string or a non-string."""
    text = draw(mutated(SKELETON))
    spots = list(re.finditer(r'"[a-z_]+"', text))
    if spots and draw(st.booleans()):
        m = spots[draw(st.integers(0, len(spots) - 1))]
        new = draw(st.sampled_from(['"pelvis"', '"l_hip"', '"r_knee"', '""', "3", "[]"]))
        text = text[: m.start()] + new + text[m.end() :]
    return text


@settings(
    max_examples=300,
    deadline=None,
    database=None,
    suppress_health_check=[HealthCheck.function_scoped_fixture],
)
@given(text=mutated_skeleton())
def test_a_mutated_skeleton_file_is_read_or_refused(tmp_path: Path, text: str) -> None:
    """Read, and then a consistent skeleton, or refused with the package's ConfigError."""
    path = tmp_path / "skeleton.toml"
    path.write_text(text, encoding="utf-8")
    try:
        sk = load_skeleton(path)
    except ConfigError:
        return
    J = sk.n_joints
    assert sk.parents[0] == -1 and np.all(sk.parents[1:] < np.arange(1, J))
    assert np.all((sk.capsule_radius > 0) & (sk.capsule_radius <= 1.0))
    assert np.all((sk.capsule_proximal < J) & (sk.capsule_distal < J))
    m = sk.mirror_joints()
    assert np.all(m[m[m >= 0]] == np.flatnonzero(m >= 0))


@pytest.mark.parametrize("reader", ["scenario", "capsules"])
def test_a_file_too_large_is_refused_before_it_is_read(tmp_path: Path, reader: str) -> None:
    path = tmp_path / "big.toml"
    with path.open("wb") as f:
        f.truncate(MAX_SETTINGS_FILE_BYTES + 1)  # sparse: no memory, no disk
    if reader == "scenario":
        with pytest.raises(ScenarioError, match="bytes allowed"):
            load_scenario(path)
    else:
        with pytest.raises(RobotModelError, match="bytes allowed"):
            RobotModel.load("ur5", path)
