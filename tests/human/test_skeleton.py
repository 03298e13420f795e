"""The skeleton file: the joint tree, the 12 capsules, the adult maxima and the mirrored pairs."""

from __future__ import annotations

from importlib import resources
from pathlib import Path

import numpy as np
import pytest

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
