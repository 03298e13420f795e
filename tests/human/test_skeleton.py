"""The skeleton file: the joint tree, the 12 capsules, the adult maxima and the mirrored pairs."""

from __future__ import annotations

import re
from importlib import resources
from pathlib import Path

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from hrcsafe.errors import ConfigError
from hrcsafe.human.skeleton import default_skeleton, load_skeleton

TEXT = resources.files("hrcsafe.human").joinpath("data/skeleton.toml").read_text()
SK = default_skeleton()


def write(tmp_path: Path, text: str) -> Path:
    p = tmp_path / "skeleton.toml"
    p.write_text(text, encoding="utf-8")
    return p


def test_the_packaged_skeleton_is_the_papers_with_mirrored_sides() -> None:
    assert SK.n_joints == 17 and SK.n_capsules == 12
    assert SK.parents[0] == -1 and np.all(SK.parents[1:] < np.arange(1, 17))
    m = SK.mirror_joints()
    for j, name in enumerate(SK.joint_names):
        if name.startswith(("l_", "r_")):
            other = ("r_" if name.startswith("l_") else "l_") + name[2:]
            assert SK.joint_names[m[j]] == other
            # mirrored joints have the same adult maximum and mirrored (or the same) parents
            assert SK.max_bone_lengths()[j] == SK.max_bone_lengths()[m[j]]
            pj, pm = SK.parents[j], SK.parents[m[j]]
            assert pj == pm or m[pj] == pm
        else:
            assert m[j] == -1
    np.testing.assert_array_equal(m[m[m >= 0]], np.flatnonzero(m >= 0))  # an involution


def test_a_file_without_mirrors_has_none(tmp_path: Path) -> None:
    text = "\n".join(line for line in TEXT.splitlines() if not line.startswith("mirror"))
    sk = load_skeleton(write(tmp_path, text))
    assert sk.mirror is not None and np.all(sk.mirror_joints() == -1)
    assert sk.joint_names == SK.joint_names


@pytest.mark.parametrize(
    ("old", "new", "match"),
    [
        ('mirror = "r_hip"', 'mirror = "r_thumb"', "l_hip.mirror"),  # not a joint
        ('mirror = "r_hip"', 'mirror = "l_hip"', "another joint"),  # itself
        ('mirror = "r_hip"', "mirror = 3", "another joint"),  # not a name
        ('mirror = "r_hip"', 'mirror = "pelvis"', "root"),
        ('mirror = "r_hip"', 'mirror = "r_knee"', "no other mirrored pair"),  # r_knee taken
        ('mirror = "r_knee"', 'mirror = "r_ankle"', "no other mirrored pair"),
    ],
)
def test_a_bad_mirror_is_refused_naming_its_key(
    tmp_path: Path, old: str, new: str, match: str
) -> None:
    assert old in TEXT
    with pytest.raises(ConfigError, match=match):
        load_skeleton(write(tmp_path, TEXT.replace(old, new, 1)))


def test_a_mirror_whose_parent_is_not_mirrored_is_refused(tmp_path: Path) -> None:
    # l_hand <-> r_hand is fine; l_hand <-> r_elbow would pair bones of different parents
    text = TEXT.replace('mirror = "r_hand"', "", 1).replace('mirror = "r_elbow"', "", 1)
    text = text.replace('name = "l_hand"\nparent = "l_wrist"\n', 'name = "l_hand"\nparent = '
                        '"l_wrist"\nmirror = "r_elbow"\n', 1)  # fmt: skip
    with pytest.raises(ConfigError, match="parent"):
        load_skeleton(write(tmp_path, text))


@st.composite
def mutated_skeleton(draw: st.DrawFn) -> str:
    """The packaged file with one to three mutations: a value or a name replaced, a line
    deleted, repeated, swapped or cut, bytes inserted."""
    text = TEXT
    for _ in range(draw(st.integers(1, 3))):
        lines = text.split("\\n")
        kind = draw(st.sampled_from(["value", "name", "delete", "repeat", "swap", "cut", "bytes"]))
        if kind == "value":
            spots = list(re.finditer(r"(?<![\\w.])-?\\d+(\\.\\d+)?(?![\\w.])", text))
            if spots:
                m = spots[draw(st.integers(0, len(spots) - 1))]
                new = draw(st.sampled_from(["nan", "inf", "-1", "0", "1e308", '"x"', "[]", "true"]))
                text = text[: m.start()] + new + text[m.end() :]
        elif kind == "name":
            spots = list(re.finditer(r'"[a-z_]+"', text))
            if spots:
                m = spots[draw(st.integers(0, len(spots) - 1))]
                new = draw(st.sampled_from(['"pelvis"', '"l_hip"', '"r_knee"', '""', "3", "[]"]))
                text = text[: m.start()] + new + text[m.end() :]
        elif kind == "delete" and len(lines) > 1:
            del lines[draw(st.integers(0, len(lines) - 1))]
            text = "\\n".join(lines)
        elif kind == "repeat":
            k = draw(st.integers(0, len(lines) - 1))
            lines.insert(k, lines[k])
            text = "\\n".join(lines)
        elif kind == "swap" and len(lines) > 1:
            i, j = draw(st.integers(0, len(lines) - 1)), draw(st.integers(0, len(lines) - 1))
            lines[i], lines[j] = lines[j], lines[i]
            text = "\\n".join(lines)
        elif kind == "cut":
            text = text[: draw(st.integers(0, len(text)))]
        elif kind == "bytes":
            k = draw(st.integers(0, len(text)))
            text = text[:k] + draw(st.text(max_size=6)) + text[k:]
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
    try:
        sk = load_skeleton(write(tmp_path, text))
    except ConfigError:
        return
    J = sk.n_joints
    assert sk.parents[0] == -1 and np.all(sk.parents[1:] < np.arange(1, J))
    assert np.all((sk.capsule_radius > 0) & (sk.capsule_radius <= 1.0))
    assert np.all((sk.capsule_proximal < J) & (sk.capsule_distal < J))
    m = sk.mirror_joints()
    assert np.all(m[m[m >= 0]] == np.flatnonzero(m >= 0))
