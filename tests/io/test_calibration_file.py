"""The calibration document (``hrcsafe.io.calibration_file``): a written calibration reads back
bit for bit, and a document with one bad value is a ConfigError naming that value's key,
never another exception."""

from __future__ import annotations

import copy
import json
import math
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from hrcsafe.errors import ConfigError
from hrcsafe.human.skeleton import default_skeleton
from hrcsafe.io.calibration_file import (
    calibration_from_dict,
    calibration_to_dict,
    read_calibration,
    write_calibration,
)
from hrcsafe.runtime.estimator import Calibration
from hrcsafe.sim.humans import build_human
from hrcsafe.sim.perception import simulate_setup, tracking_setup
from hrcsafe.sim.scenario import load_scenario

SKELETON = default_skeleton()


def _simulated_calibration(name: str) -> Calibration:
    sc = load_scenario(name)
    motion = build_human(sc.human, SKELETON, sc.robot.base.inverse(), until_s=sc.duration_s)
    setup = tracking_setup(sc.tracking, int(sc.seed))
    calibration, _ = simulate_setup(setup, motion, SKELETON, int(sc.seed))
    return calibration


@pytest.fixture(scope="module")
def demo() -> Calibration:
    return _simulated_calibration("demo")


@pytest.fixture(scope="module")
def document(demo: Calibration) -> dict[str, Any]:
    return calibration_to_dict(demo, SKELETON)


def _same(a: Calibration, b: Calibration) -> None:
    """Bit for bit: every array's bytes, every variance, the flags."""
    assert list(a.cameras) == list(b.cameras)
    for cid in a.cameras:
        ca, cb = a.cameras[cid], b.cameras[cid]
        assert ca.transform.rotation.tobytes() == cb.transform.rotation.tobytes()
        assert ca.transform.translation.tobytes() == cb.transform.translation.tobytes()
        assert ca.transform.quaternion.tobytes() == cb.transform.quaternion.tobytes()
        assert ca.position_var == cb.position_var
        assert ca.quaternion_var == cb.quaternion_var
    assert a.bones.lengths.tobytes() == b.bones.lengths.tobytes()
    assert np.array_equal(a.tracked, b.tracked) and a.tracked.dtype == b.tracked.dtype
    if a.body is None:
        assert b.body is None
    else:
        assert b.body is not None and np.array_equal(a.body, b.body)


def test_a_written_calibration_reads_back_bit_for_bit(demo: Calibration, tmp_path: Path) -> None:
    path = tmp_path / "cell.json"
    write_calibration(path, demo, SKELETON)
    back = read_calibration(path, SKELETON)
    _same(demo, back)
    # and writes the very same document again
    write_calibration(tmp_path / "again.json", back, SKELETON)
    assert (tmp_path / "again.json").read_bytes() == path.read_bytes()


def test_the_document_is_the_documented_one(document: dict[str, Any]) -> None:
    assert document["format"] == "hrcsafe.calibration" and document["version"] == 1
    assert document["joint_names"] == list(SKELETON.joint_names)
    assert set(document["cameras"]) == {"main", "secondary"}
    cam = document["cameras"]["main"]
    assert set(cam) == {"translation", "quaternion", "rotation", "position_var", "quaternion_var"}
    assert document["bone_lengths"][0] is None  # the root
    json.dumps(document, allow_nan=False)  # plain JSON


def test_a_calibration_without_body_reads_back(demo: Calibration) -> None:
    c = demo._replace(body=None)
    doc = json.loads(json.dumps(calibration_to_dict(c, SKELETON)))
    _same(c, calibration_from_dict(doc, SKELETON))


# ------------------------------------------------------------------------ corrupted documents

#: A corruption: (name, function(doc, draw) -> the key it breaks).
Corruption = Callable[[dict[str, Any], st.DataObject], str]

NOT_A_NUMBER = st.sampled_from([math.nan, math.inf, -math.inf, True, False, None, "0.1", [0.1]])


def _camera_value(field: str, n: int) -> Corruption:
    def corrupt(doc: dict[str, Any], data: st.DataObject) -> str:
        cid = data.draw(st.sampled_from(sorted(doc["cameras"])))
        i = data.draw(st.integers(0, n - 1))
        doc["cameras"][cid][field][i] = data.draw(NOT_A_NUMBER)
        return f"cameras.{cid}.{field}"

    return corrupt


def _camera_length(field: str) -> Corruption:
    def corrupt(doc: dict[str, Any], data: st.DataObject) -> str:
        cid = data.draw(st.sampled_from(sorted(doc["cameras"])))
        values = doc["cameras"][cid][field]
        if data.draw(st.booleans()):
            values.append(data.draw(st.floats(1e-6, 1e-3)))
        else:
            values.pop(data.draw(st.integers(0, len(values) - 1)))
        return f"cameras.{cid}.{field}"

    return corrupt


def _not_unit_quaternion(doc: dict[str, Any], data: st.DataObject) -> str:
    cid = data.draw(st.sampled_from(sorted(doc["cameras"])))
    scale = data.draw(st.one_of(st.floats(0.0, 0.999), st.floats(1.001, 1e3)))
    q = doc["cameras"][cid]["quaternion"]
    doc["cameras"][cid]["quaternion"] = [scale * x for x in q]
    return f"cameras.{cid}.quaternion"


def _bad_variance(doc: dict[str, Any], data: st.DataObject) -> str:
    cid = data.draw(st.sampled_from(sorted(doc["cameras"])))
    field = data.draw(st.sampled_from(["position_var", "quaternion_var"]))
    values = doc["cameras"][cid][field]
    i = data.draw(st.integers(0, len(values) - 1))
    values[i] = data.draw(st.one_of(st.floats(-1e3, 0.0), st.floats(1.0, 1e3, exclude_min=True)))
    return f"cameras.{cid}.{field}"


def _rotation_off(doc: dict[str, Any], data: st.DataObject) -> str:
    cid = data.draw(st.sampled_from(sorted(doc["cameras"])))
    i, k = data.draw(st.integers(0, 2)), data.draw(st.integers(0, 2))
    rows = doc["cameras"][cid]["rotation"]
    rows[i][k] += data.draw(st.sampled_from([-1.0, 1.0])) * data.draw(st.floats(1e-3, 2.0))
    return f"cameras.{cid}.rotation"


def _far_camera(doc: dict[str, Any], data: st.DataObject) -> str:
    cid = data.draw(st.sampled_from(sorted(doc["cameras"])))
    i = data.draw(st.integers(0, 2))
    doc["cameras"][cid]["translation"][i] = data.draw(st.sampled_from([-1.0, 1.0])) * data.draw(
        st.floats(100.001, 1e300)
    )
    return f"cameras.{cid}.translation"


def _joint_names(doc: dict[str, Any], data: st.DataObject) -> str:
    names = doc["joint_names"]
    how = data.draw(st.sampled_from(["swap", "rename", "drop", "extra"]))
    if how == "swap":
        i = data.draw(st.integers(0, len(names) - 2))
        names[i], names[i + 1] = names[i + 1], names[i]
    elif how == "rename":
        i = data.draw(st.integers(0, len(names) - 1))
        names[i] = names[i] + data.draw(st.text(min_size=1, max_size=3))
    elif how == "drop":
        names.pop(data.draw(st.integers(0, len(names) - 1)))
    else:
        names.append("tail")
    return "joint_names"


def _measured_bones(doc: dict[str, Any]) -> list[int]:
    return [j for j, x in enumerate(doc["bone_lengths"]) if x is not None]


def _bad_bone(doc: dict[str, Any], data: st.DataObject) -> str:
    j = data.draw(st.sampled_from(_measured_bones(doc)))
    doc["bone_lengths"][j] = data.draw(
        st.one_of(
            st.floats(-10.0, 0.0),
            st.floats(2.0, 1e3),
            st.sampled_from([math.nan, math.inf, True, "0.3", [0.3], 10**400]),
        )
    )
    return f"bone_lengths[{j}]"


def _flag(doc: dict[str, Any], data: st.DataObject) -> str:
    key = data.draw(st.sampled_from(["tracked", "body"]))
    flags = doc[key]
    i = data.draw(st.integers(0, len(flags) - 1))
    flags[i] = data.draw(st.sampled_from([0, 1, 1.0, "true", None]))
    return key


def _header(doc: dict[str, Any], data: st.DataObject) -> str:
    key = data.draw(st.sampled_from(["format", "version"]))
    doc[key] = data.draw(
        st.sampled_from(["hrcsafe.calibrations", 2, True, 1.0, None, "1"])
        if key == "version"
        else st.sampled_from(["hrcsafe.calib", 1, None, ""])
    )
    return key


def _unknown_key(doc: dict[str, Any], data: st.DataObject) -> str:
    if data.draw(st.booleans()):
        doc["bones"] = []
        return "bones"
    cid = data.draw(st.sampled_from(sorted(doc["cameras"])))
    doc["cameras"][cid]["positon_var"] = [1e-4] * 3
    return f"cameras.{cid}.positon_var"


def _missing_value(doc: dict[str, Any], data: st.DataObject) -> str:
    cid = data.draw(st.sampled_from(sorted(doc["cameras"])))
    field = data.draw(st.sampled_from(["translation", "quaternion"]))
    del doc["cameras"][cid][field]
    return f"cameras.{cid}.{field}"


CORRUPTIONS: dict[str, Corruption] = {
    "non-finite or non-number translation": _camera_value("translation", 3),
    "non-finite or non-number quaternion": _camera_value("quaternion", 4),
    "non-finite or non-number position variance": _camera_value("position_var", 3),
    "non-finite or non-number quaternion variance": _camera_value("quaternion_var", 4),
    "translation of the wrong length": _camera_length("translation"),
    "quaternion of the wrong length": _camera_length("quaternion"),
    "variances of the wrong length": _camera_length("position_var"),
    "non-unit quaternion": _not_unit_quaternion,
    "negative, zero or too large variance": _bad_variance,
    "rotation that is not the quaternion's": _rotation_off,
    "camera far away": _far_camera,
    "wrong joint names": _joint_names,
    "negative, huge or non-number bone length": _bad_bone,
    "a flag that is not a boolean": _flag,
    "another format or version": _header,
    "an unknown key": _unknown_key,
    "a missing value": _missing_value,
}


@settings(max_examples=400, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(name=st.sampled_from(sorted(CORRUPTIONS)), data=st.data())
def test_one_bad_value_is_a_config_error_naming_its_key(
    document: dict[str, Any], name: str, data: st.DataObject
) -> None:
    doc = copy.deepcopy(document)
    key = CORRUPTIONS[name](doc, data)
    with pytest.raises(ConfigError) as err:
        calibration_from_dict(doc, SKELETON)
    assert err.value.key == key, (name, err.value)
    assert key in str(err.value)


def _paths(node: Any, prefix: tuple[Any, ...] = ()) -> list[tuple[Any, ...]]:
    out = [prefix]
    if isinstance(node, dict):
        for k, v in node.items():
            out.extend(_paths(v, (*prefix, k)))
    elif isinstance(node, list):
        for i, v in enumerate(node):
            out.extend(_paths(v, (*prefix, i)))
    return out


JSON = st.recursive(
    st.none()
    | st.booleans()
    | st.integers(-(10**400), 10**400)
    | st.floats(allow_nan=True, allow_infinity=True)
    | st.text(max_size=5),
    lambda inner: st.lists(inner, max_size=4) | st.dictionaries(st.text(max_size=4), inner),
    max_leaves=8,
)


@settings(max_examples=400, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(data=st.data(), value=JSON)
def test_any_value_anywhere_reads_or_is_a_config_error(
    document: dict[str, Any], data: st.DataObject, value: Any
) -> None:
    doc = copy.deepcopy(document)
    path = data.draw(st.sampled_from(_paths(doc)))
    if not path:
        doc = value
    else:
        node = doc
        for k in path[:-1]:
            node = node[k]
        node[path[-1]] = value
    try:
        calibration_from_dict(doc, SKELETON)
    except ConfigError:
        pass


@pytest.mark.parametrize(
    ("text", "reason"),
    [
        (b"{", "a JSON document"),
        (b"\xff\xfe", "UTF-8"),
        (b"[" * 100_000 + b"]" * 100_000, "JSON"),
        (b"[]", ""),
    ],
)
def test_a_file_that_is_not_a_document_is_a_config_error(
    tmp_path: Path, text: bytes, reason: str
) -> None:
    path = tmp_path / "bad.json"
    path.write_bytes(text)
    with pytest.raises(ConfigError) as err:
        read_calibration(path, SKELETON)
    assert reason in str(err.value)


def test_a_missing_or_huge_file_is_a_config_error(tmp_path: Path) -> None:
    with pytest.raises(ConfigError, match="calibration file"):
        read_calibration(tmp_path / "none.json", SKELETON)
    big = tmp_path / "big.json"
    big.write_bytes(b" " * 1_000_001)
    with pytest.raises(ConfigError, match="larger than"):
        read_calibration(big, SKELETON)


def test_non_finite_numbers_in_the_file_are_refused(
    document: dict[str, Any], tmp_path: Path
) -> None:
    doc = copy.deepcopy(document)
    doc["cameras"]["secondary"]["translation"][1] = math.nan
    path = tmp_path / "nan.json"
    path.write_text(json.dumps(doc))  # Python's json writes NaN, and reads it back
    with pytest.raises(ConfigError) as err:
        read_calibration(path, SKELETON)
    assert err.value.key == "cameras.secondary.translation"
