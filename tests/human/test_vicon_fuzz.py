"""Property-based tests of the Vicon reader (hrcsafe.human.vicon): a small valid export, mutated
at random (lines deleted, duplicated or swapped, the file truncated, random bytes inserted,
cells replaced by random text or by huge or non-finite numbers, the frame rate changed), is
either read into a sane recording or refused with RecordingFormatError, never anything else.
"""

from __future__ import annotations

import json
import math
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np
from hypothesis import HealthCheck, event, given, settings
from hypothesis import strategies as st

from hrcsafe.errors import RecordingFormatError
from hrcsafe.human.vicon import (
    HAND_TIP_OFFSET,
    MAX_FRAME_GAP_S,
    MAX_POSITION_MM,
    MAX_RATE_HZ,
    MAX_ROTATION_RAD,
    MIN_DATA_ROWS,
    MIN_RATE_HZ,
    SEGMENTS,
    read_vicon_csv,
)

ROWS = 12
N_COLS = 2 + 6 * len(SEGMENTS)


def _valid_export() -> bytes:
    """The header shape of the real files (byte-order mark, 5 lines) and ROWS frames of a
    person 1 m in front of the origin, moving slowly."""
    head = ",," + "".join(f"Global Angle {s}:{s},,,,,," for s in SEGMENTS)
    names = "Frame,Sub Frame" + ",RX,RY,RZ,TX,TY,TZ" * len(SEGMENTS)
    units = ",," + ",".join(["rad,rad,rad,mm,mm,mm"] * len(SEGMENTS))
    lines = ["\ufeffObjects", "100", head, names, units]
    rng = np.random.default_rng(1)
    base = rng.uniform(-500.0, 500.0, (len(SEGMENTS), 3)) + np.array([1000.0, 0.0, 800.0])
    for k in range(ROWS):
        cells = [str(k + 1), "0"]
        for s in range(len(SEGMENTS)):
            rot = rng.uniform(-3.0, 3.0, 3)
            pos = base[s] + 5.0 * k
            cells += [f"{v:.6f}" for v in (*rot, *pos)]
        lines.append(",".join(cells))
    return ("\n".join(lines) + "\n").encode("utf-8")


VALID = _valid_export()
Mutation = Callable[[bytes], bytes]


def _lines(data: bytes) -> list[bytes]:
    return data.split(b"\n")


def _delete(i: int) -> Mutation:
    def go(d: bytes) -> bytes:
        ls = _lines(d)
        del ls[i % len(ls)]
        return b"\n".join(ls)

    return go


def _duplicate(i: int) -> Mutation:
    def go(d: bytes) -> bytes:
        ls = _lines(d)
        k = i % len(ls)
        ls.insert(k, ls[k])
        return b"\n".join(ls)

    return go


def _swap(i: int, j: int) -> Mutation:
    def go(d: bytes) -> bytes:
        ls = _lines(d)
        a, b = i % len(ls), j % len(ls)
        ls[a], ls[b] = ls[b], ls[a]
        return b"\n".join(ls)

    return go


def _truncate(at: int) -> Mutation:
    return lambda d: d[: at % (len(d) + 1)]


def _insert(at: int, junk: bytes) -> Mutation:
    def go(d: bytes) -> bytes:
        k = at % (len(d) + 1)
        return d[:k] + junk + d[k:]

    return go


def _set_cell(line: int, col: int, value: str) -> Mutation:
    def go(d: bytes) -> bytes:
        ls = _lines(d)
        k = line % len(ls)
        cells = ls[k].split(b",")
        cells[col % len(cells)] = value.encode("utf-8")
        ls[k] = b",".join(cells)
        return b"\n".join(ls)

    return go


def _set_rate(value: str) -> Mutation:
    def go(d: bytes) -> bytes:
        ls = _lines(d)
        if len(ls) > 1:
            ls[1] = value.encode("utf-8")
        return b"\n".join(ls)

    return go


numbers = st.one_of(
    st.floats(allow_nan=True, allow_infinity=True).map(repr),
    st.sampled_from(["1e9", "-1e9", "1e5", "100000.0001", "12.6", "-12.6", "1e400", "nan", "inf"]),
    st.sampled_from(["-Infinity", "1_000", "0x10", "1e", ".", "+", "", " ", "\x00"]),
    st.integers(-(2**64), 2**64).map(str),
)
plausible = st.one_of(st.floats(-2000.0, 2000.0).map(lambda v: f"{v:.3f}"), st.just(""))
cell_text = st.one_of(plausible, numbers, st.text(max_size=12))
data_line = st.integers(5, 5 + ROWS + 1)  # 0-based line index: data rows (and one beyond)
any_line = st.one_of(data_line, st.integers(0, 5 + ROWS + 2))  # data rows more often
mutation = st.one_of(
    st.builds(_delete, any_line),
    st.builds(_duplicate, any_line),
    st.builds(_swap, any_line, any_line),
    st.builds(_truncate, st.integers(0, len(VALID))),
    st.builds(_insert, st.integers(0, len(VALID)), st.binary(min_size=1, max_size=8)),
    st.builds(_set_cell, data_line, st.integers(0, N_COLS - 1), cell_text),
    st.builds(_set_cell, st.integers(0, 4), st.integers(0, N_COLS), cell_text),  # header
    st.builds(_set_cell, data_line, st.just(0), st.integers(-5, 6000).map(str)),  # frames
    st.builds(_set_rate, numbers),
)


def check_recording(path: Path) -> bool:
    """Read ``path``: a RecordingFormatError (False), or a recording within its documented
    ranges (True)."""
    try:
        rec = read_vicon_csv(path)
    except RecordingFormatError:
        return False
    assert MIN_RATE_HZ <= rec.rate_hz <= MAX_RATE_HZ
    assert rec.n_frames >= MIN_DATA_ROWS
    assert np.isfinite(rec.times).all() and (np.diff(rec.times) > 0).all()
    assert (np.diff(rec.frames) / rec.rate_hz <= MAX_FRAME_GAP_S).all()
    pos = rec.positions[rec.valid]
    assert np.isfinite(pos).all() and np.isnan(rec.positions[~rec.valid]).all()
    assert np.abs(pos).max() <= MAX_POSITION_MM / 1000.0 + HAND_TIP_OFFSET
    rot = rec.raw_rotations[rec.segment_valid]
    assert np.isfinite(rot).all() and np.abs(rot).max() <= MAX_ROTATION_RAD
    # and it plays: every recorded joint known somewhere, nothing non-finite where known
    motion = rec.motion()
    p, ok = motion.joint_positions_many(np.linspace(0.0, rec.duration, 25))
    assert np.isfinite(p[ok]).all()
    return True


def test_the_valid_export_is_read(tmp_path: Path) -> None:
    p = tmp_path / "Fuzz-0.csv"
    p.write_bytes(VALID)
    rec = read_vicon_csv(p)
    assert rec.n_frames == ROWS and rec.valid[:, :11].all()
    assert check_recording(p)


@settings(
    max_examples=200,
    deadline=None,
    database=None,
    suppress_health_check=[HealthCheck.function_scoped_fixture],
)
@given(st.lists(mutation, min_size=1, max_size=3))
def test_mutated_exports_are_read_or_refused(tmp_path: Path, mutations: list[Mutation]) -> None:
    data = VALID
    for m in mutations:
        data = m(data)
    p = tmp_path / "Fuzz-0.csv"
    p.write_bytes(data)
    event("read" if check_recording(p) else "refused")


scalars = (
    st.none()
    | st.booleans()
    | st.floats(allow_nan=True, allow_infinity=True)
    | st.integers(-(10**30), 10**30)
    | st.text(max_size=8)
)
json_values: st.SearchStrategy[Any] = st.one_of(
    scalars,
    st.lists(scalars, max_size=5),
    st.dictionaries(st.text(max_size=4), st.lists(scalars, max_size=3), max_size=3),
)
info_keys = st.sampled_from(
    (
        "position_offset",
        "scale",
        "orientation_quat",
        "keyframes",
        "loop_speeds",
        "target_pos",
        "loop_amplitudes",
        "loop_speed_std_factor",
        "object_holding_hand",
        "other",
    )
)


@settings(
    max_examples=200,
    deadline=None,
    database=None,
    suppress_health_check=[HealthCheck.function_scoped_fixture],
)
@given(st.one_of(st.dictionaries(info_keys, json_values), json_values), st.binary(max_size=4))
def test_mutated_info_files_are_read_or_refused(tmp_path: Path, info: Any, junk: bytes) -> None:
    p = tmp_path / "Fuzz-0.csv"
    p.write_bytes(VALID)
    text = json.dumps(info).encode("utf-8") + junk
    (tmp_path / "Fuzz-0.info.json").write_bytes(text)
    try:
        rec = read_vicon_csv(p)
    except RecordingFormatError as err:
        assert err.path.endswith("Fuzz-0.info.json")
        event("refused")
        return
    event("read")
    meta = rec.meta
    assert isinstance(info, dict) and dict(meta).keys() == info.keys()
    if "scale" in meta:
        assert math.isfinite(meta["scale"]) and meta["scale"] > 0
    if "position_offset" in meta:
        assert len(meta["position_offset"]) == 3
        assert all(math.isfinite(v) for v in meta["position_offset"])
