"""Vicon reader (hrcsafe.human.vicon): the real recordings and malformed files."""

from __future__ import annotations

import gzip
import inspect
import json
from collections.abc import Callable
from pathlib import Path

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from hrcsafe.errors import ConfigError, RecordingFormatError
from hrcsafe.geometry.transforms import RigidTransform
from hrcsafe.human.bones import bone_lengths
from hrcsafe.human.motion import SampledMotion
from hrcsafe.human.skeleton import default_skeleton
from hrcsafe.human.vicon import (
    DATA_DIR_ENV,
    HAND_TIP_OFFSET,
    MAX_FRAME_GAP_S,
    MAX_POSITION_MM,
    MAX_RATE_HZ,
    MAX_ROTATION_RAD,
    MIN_DATA_ROWS,
    MIN_RATE_HZ,
    MIN_TRACKED_ROWS,
    SEGMENTS,
    RecordingRegistry,
    ViconRecording,
    find_data_dir,
    packaged_data_dir,
    read_vicon_csv,
)

SK = default_skeleton()
J = SK.joint_index

# the data set's README table: frames, rows with gaps
README_TABLE = {
    "CollaborativeHammering-0": (1710, 298),
    "CollaborativeLifting-0": (930, 147),
    "CollaborativeStacking-0": (2028, 0),
    "HumanRobotHandover-0": (1454, 4),
    "ObjectInspection-0": (1538, 0),
    "PickPlaceCloseHuman-0": (2155, 28),
    "RobotHandball-0": (1369, 0),
    "TossTheCan-1": (1090, 112),
}


@pytest.fixture(scope="module")
def registry() -> RecordingRegistry:
    return RecordingRegistry.discover()  # the package's own copy unless $HRCSAFE_DATA_DIR


@pytest.fixture(scope="module")
def stacking(registry: RecordingRegistry) -> ViconRecording:
    return registry.load("CollaborativeStacking-0")


# ---- real recordings --------------------------------------------------------------------


def test_all_recordings_load_with_the_readme_lengths_and_gaps(registry: RecordingRegistry) -> None:
    assert registry.names == tuple(sorted(README_TABLE))
    for name, (frames, gaps) in README_TABLE.items():
        rec = registry.load(name)
        assert rec.n_frames == frames, name
        assert rec.gap_rows == gaps, name
        assert rec.rate_hz == 100.0
        assert rec.duration == pytest.approx((frames - 1) / 100.0)
        assert rec.positions.shape == (frames, SK.n_joints, 3)
        # legs and hips never recorded; everything valid is finite, everything else NaN
        for leg in ("l_hip", "r_hip", "l_knee", "r_knee", "l_ankle", "r_ankle"):
            assert not rec.valid[:, J(leg)].any()
        assert np.isfinite(rec.positions[rec.valid]).all()
        assert np.isnan(rec.positions[~rec.valid]).all()
        assert (rec.valid.sum(axis=1) < 11).sum() == gaps  # a gap row misses some joint
        assert rec.meta["scale"] == 1.0 and len(rec.meta["position_offset"]) == 3


def test_gap_columns_of_hammering(registry: RecordingRegistry) -> None:
    rec = registry.load("CollaborativeHammering-0")
    missing = (~rec.segment_valid).sum(axis=0)
    expected = dict.fromkeys(SEGMENTS, 0) | {"left_elbow": 1, "left_hand": 288, "hip": 9}
    assert dict(zip(SEGMENTS, missing.tolist(), strict=True)) == expected
    # a missing left Vicon hand: wrist and hand tip invalid, the elbow valid
    row = int(np.flatnonzero(~rec.segment_valid[:, SEGMENTS.index("left_hand")])[0])
    assert not rec.valid[row, J("l_wrist")] and not rec.valid[row, J("l_hand")]
    assert rec.valid[row, J("l_elbow")]
    assert rec.meta["position_offset"] == [0.0, 1.0, -0.7]


def test_units_and_bone_lengths(stacking: ViconRecording) -> None:
    upper = [J(n) for n in SK.joint_names[:11]]  # pelvis .. r_hand: the recorded joints
    lengths = bone_lengths(np.where(stacking.valid[..., None], stacking.positions, np.nan))
    L = np.full(SK.n_joints, np.nan)
    L[upper[1:]] = np.nanmedian(lengths[:, upper[1:]], axis=0)
    for side in ("l", "r"):
        assert L[J(f"{side}_elbow")] == pytest.approx(0.29, abs=0.02)  # README: 0.29 m
        assert L[J(f"{side}_wrist")] == pytest.approx(0.26, abs=0.01)  # README: 0.26 m
        assert L[J(f"{side}_hand")] == pytest.approx(HAND_TIP_OFFSET, abs=1e-9)
    assert L[J("neck")] == pytest.approx(0.34, abs=0.01)  # hip -> collar
    assert L[J("head")] == pytest.approx(0.36, abs=0.01)  # collar -> head
    # z up, origin near table height: head about 0.93 m, hip about 0.27 m above it
    z = np.nanmedian(stacking.positions[:, upper, 2], axis=0)
    assert z[J("head")] == pytest.approx(0.93, abs=0.05)
    assert z[J("pelvis")] == pytest.approx(0.27, abs=0.05)
    # the hand tip lies on the forearm line, 8 cm beyond the wrist
    fore = stacking.positions[:, J("r_wrist")] - stacking.positions[:, J("r_elbow")]
    tip = stacking.positions[:, J("r_hand")] - stacking.positions[:, J("r_wrist")]
    np.testing.assert_allclose(np.cross(fore, tip), 0.0, atol=1e-12)


def test_trunk_is_rigid_in_every_recording(registry: RecordingRegistry) -> None:
    for name in registry.names:
        rec = registry.load(name)
        trunk = bone_lengths(np.where(rec.valid[..., None], rec.positions, np.nan))[:, J("neck")]
        assert np.nanmedian(trunk) == pytest.approx(0.335, abs=0.01), name
        assert np.nanstd(trunk) < 0.015, name


def test_raw_rotations_are_not_a_bone_frame(stacking: ViconRecording) -> None:
    """README: RX/RY/RZ are unreliable. Read as rotation vectors, the direction to the child
    joint wanders in the segment's own frame (a rigid bone frame would keep it fixed)."""
    rot = stacking.raw_rotations
    spreads = []
    for parent, child, seg in (
        ("r_shoulder", "r_elbow", "right_shoulder"),
        ("r_elbow", "r_wrist", "right_elbow"),
        ("l_elbow", "l_wrist", "left_elbow"),
    ):
        d = stacking.positions[:, J(child)] - stacking.positions[:, J(parent)]
        u = d / np.linalg.norm(d, axis=1, keepdims=True)
        local = Rotation.from_rotvec(rot[:, SEGMENTS.index(seg)]).inv().apply(u)
        spreads.append(np.linalg.norm(local.std(axis=0)))
    assert min(spreads) > 0.15, spreads


def test_motion_in_the_robot_frame(stacking: ViconRecording) -> None:
    offset = RigidTransform.from_rpy_xyz((0.0, 0.0, np.pi), (0.5, 1.0, -0.2))
    m = stacking.motion(offset, time_offset=2.0)
    assert m.duration == pytest.approx(2.0 + stacking.duration)
    k = 500
    s = m.state(2.0 + stacking.times[k])
    np.testing.assert_allclose(
        s.positions[:11], offset.apply(stacking.positions[k, :11]), atol=1e-9
    )
    assert not s.joint_valid[J("l_knee")] and s.joint_valid[J("r_hand")]
    assert s.is_finite()
    fast = stacking.motion(offset, time_offset=2.0, speed=2.0)
    f = fast.state(2.0 + stacking.times[k] / 2.0)
    np.testing.assert_allclose(f.positions[:11], s.positions[:11], atol=1e-9)
    np.testing.assert_allclose(f.velocities[:11], 2.0 * s.velocities[:11], rtol=1e-6, atol=1e-9)
    np.testing.assert_allclose(f.accelerations[:11], 4 * s.accelerations[:11], rtol=1e-6, atol=1e-8)
    with pytest.raises(ConfigError, match="speed"):
        stacking.motion(speed=0.0)


def test_motion_gaps_are_invalid(registry: RecordingRegistry) -> None:
    rec = registry.load("CollaborativeLifting-0")
    rows = np.flatnonzero(~rec.segment_valid[:, SEGMENTS.index("hip")])
    m = rec.motion()
    inside = m.state(float(rec.times[rows[len(rows) // 2]]))
    assert not inside.joint_valid[J("pelvis")]
    assert not inside.joint_valid[J("neck")]  # its bone starts at the missing pelvis
    assert inside.joint_valid[J("head")] and inside.joint_valid[J("r_hand")]


# ---- registry ---------------------------------------------------------------------------


def test_the_package_ships_the_recordings(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.delenv(DATA_DIR_ENV, raising=False)
    reg = RecordingRegistry.discover()
    assert reg.root == packaged_data_dir().resolve()
    assert set(reg.names) == set(README_TABLE)
    assert (reg.root / "LICENSE").read_text().startswith("MIT")
    for name, (frames, gaps) in README_TABLE.items():
        assert reg.path(name).suffix == ".gz"
        rec = reg.load(name)
        assert rec.name == name and rec.n_frames == frames and rec.gap_rows == gaps
        assert rec.meta  # the info.json beside the compressed file is read


def test_gzip_files_read_as_the_plain_ones(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    text = csv_text(rows=12, empty=(2, "hip"))
    (tmp_path / "Plain-0.csv").write_text(text, encoding="utf-8")
    (tmp_path / "Packed-0.csv.gz").write_bytes(gzip.compress(text.encode()))
    (tmp_path / "Packed-0.info.json").write_text('{"scale": 1.0}', encoding="utf-8")
    reg = RecordingRegistry(tmp_path)
    assert reg.names == ("Packed-0", "Plain-0")
    a, b = reg.load("Plain-0"), reg.load("Packed-0")
    assert b.name == "Packed-0" and b.meta["scale"] == 1.0
    np.testing.assert_array_equal(a.positions, b.positions)
    np.testing.assert_array_equal(a.valid, b.valid)
    # a file that is not gzip, and one that inflates beyond the limit, are refused
    (tmp_path / "Broken-0.csv.gz").write_bytes(b"not gzip at all")
    with pytest.raises(RecordingFormatError, match="not a gzip file"):
        reg.load("Broken-0")
    monkeypatch.setattr("hrcsafe.human.vicon.MAX_FILE_BYTES", 2_000)
    (tmp_path / "Bomb-0.csv.gz").write_bytes(gzip.compress(b"0" * 100_000))
    with pytest.raises(RecordingFormatError, match="decompresses to more than 2000 bytes"):
        reg.load("Bomb-0")


def test_registry_from_environment(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    (tmp_path / "vicon-hrc").mkdir()
    (tmp_path / "vicon-hrc" / "Demo-0.csv").write_text(csv_text(), encoding="utf-8")
    monkeypatch.setenv(DATA_DIR_ENV, str(tmp_path))
    reg = RecordingRegistry.discover()
    assert reg.root == (tmp_path / "vicon-hrc").resolve()
    assert reg.names == ("Demo-0",)
    assert reg.load("Demo-0").n_frames == 6
    with pytest.raises(ConfigError, match="Demo-0"):
        reg.path("Nope-0")
    monkeypatch.setenv(DATA_DIR_ENV, str(tmp_path / "missing"))
    with pytest.raises(ConfigError, match=DATA_DIR_ENV):
        find_data_dir()
    assert find_data_dir(tmp_path) == tmp_path.resolve()


# ---- malformed files --------------------------------------------------------------------


def csv_text(
    rows: int = 6,
    empty: tuple[int, str] | None = None,
    frames: list[int] | None = None,
    rate: str = "100",
    blank_rows: tuple[int, ...] = (),
) -> str:
    """A small valid export: the header of the real files and ``rows`` frames (numbered
    ``frames``, default 1, 2, ...; rows ``blank_rows`` with every segment empty)."""
    head = ",,"
    for s in SEGMENTS:
        head += f"Global Angle {s}:{s},,,,,,"
    names = "Frame,Sub Frame" + ",RX,RY,RZ,TX,TY,TZ" * 9
    units = ",," + ",".join(["rad,rad,rad,mm,mm,mm"] * 9)
    lines = ["\ufeffObjects", rate, head, names, units]
    rng = np.random.default_rng(0)
    numbers = frames if frames is not None else list(range(1, rows + 1))
    for k, frame in enumerate(numbers):
        cells = [str(frame), "0"]
        for s in SEGMENTS:
            blank = (empty is not None and empty == (k, s)) or k in blank_rows
            vals = [*rng.uniform(-1, 1, 3), *rng.uniform(-1000, 1000, 3)]
            cells += ["" if blank else f"{v:.6f}" for v in vals]
        lines.append(",".join(cells))
    return "\n".join(lines) + "\n\n"


def write(tmp_path: Path, text: str, name: str = "Bad-0.csv") -> Path:
    p = tmp_path / name
    p.write_text(text, encoding="utf-8")
    return p


def test_small_valid_file(tmp_path: Path) -> None:
    p = write(tmp_path, csv_text(rows=7, empty=(5, "left_hand")), "Good-0.csv")
    (tmp_path / "Good-0.info.json").write_text(json.dumps({"scale": 1.0}))
    rec = read_vicon_csv(p)
    assert rec.n_frames == 7 and rec.gap_rows == 1 and rec.meta["scale"] == 1.0
    np.testing.assert_allclose(rec.times, [0.0, 0.01, 0.02, 0.03, 0.04, 0.05, 0.06])
    assert not rec.valid[5, J("l_wrist")] and rec.valid[6, J("l_wrist")]
    assert rec.frame_gaps.size == 0 and rec.missing_frames == 0
    assert np.abs(rec.positions[rec.valid]).max() <= 1.0 + HAND_TIP_OFFSET  # mm -> m


def _replace_line(text: str, line: int, new: str) -> str:
    lines = text.split("\n")
    lines[line - 1] = new
    return "\n".join(lines)


def _set_cell(text: str, line: int, col: int, value: str) -> str:
    lines = text.split("\n")
    cells = lines[line - 1].split(",")
    cells[col] = value
    lines[line - 1] = ",".join(cells)
    return "\n".join(lines)


@pytest.mark.parametrize(
    ("mutate", "line", "problem"),
    [
        (lambda t: _replace_line(t, 1, "Trajectories"), 1, "Objects"),
        (lambda t: _replace_line(t, 2, "fast"), 2, "frame rate"),
        (lambda t: _replace_line(t, 2, "0"), 2, "positive"),
        (lambda t: t.replace("Global Angle hip:hip", "Global Angle pelvis:pelvis"), 3, "hip"),
        (lambda t: t.replace("TX,TY,TZ", "TX,TY,TQ", 1), 4, "column names"),
        (lambda t: t.replace("mm,mm,mm", "m,m,m", 1), 5, "units"),
        (lambda t: _replace_line(t, 7, ",".join(t.split("\n")[6].split(",")[:30])), 7, "truncated"),
        (lambda t: _replace_line(t, 8, t.split("\n")[7] + ",1.0"), 8, "too long"),
        (lambda t: _set_cell(t, 7, 12, "12;5"), 7, "column 13 (head TY): '12;5' is not"),
        (lambda t: _set_cell(t, 7, 4, "x.5"), 7, "not a number"),
        (lambda t: _set_cell(t, 6, 5, "inf"), 6, "non-finite"),
        (lambda t: _set_cell(t, 9, 0, "2"), 9, "must increase"),
        (lambda t: _set_cell(t, 7, 0, "2.5"), 7, "not an integer"),
        (lambda t: _set_cell(t, 7, 1, "5"), 7, "sub frame"),
        (lambda t: _set_cell(t, 7, 0, ""), 7, "Frame"),
        (lambda t: "\n".join(t.split("\n")[:5]) + "\n", 5, "no data rows"),
        (lambda t: "\n".join(t.split("\n")[:3]), 3, "header lines"),
    ],
)
def test_malformed_files_raise(
    tmp_path: Path, mutate: Callable[[str], str], line: int, problem: str
) -> None:
    p = write(tmp_path, mutate(csv_text()))
    with pytest.raises(RecordingFormatError) as err:
        read_vicon_csv(p)
    assert err.value.line == line, str(err.value)
    assert err.value.path == str(p)
    assert problem in str(err.value)


def test_blank_line_inside_data_and_missing_file(tmp_path: Path) -> None:
    text = csv_text().split("\n")
    text.insert(7, "")
    with pytest.raises(RecordingFormatError, match="columns") as err:
        read_vicon_csv(write(tmp_path, "\n".join(text)))
    assert err.value.line == 8
    with pytest.raises(RecordingFormatError, match="not found"):
        read_vicon_csv(tmp_path / "missing.csv")
    (tmp_path / "Bad-0.info.json").write_text("{not json")
    with pytest.raises(RecordingFormatError, match="info"):
        read_vicon_csv(write(tmp_path, csv_text()))


# ---- refusing or handling malformed input (one test per hole of the review) ---------------


def _lines_without(text: str, rows: range) -> str:
    """``text`` without the data rows ``rows`` (0-based; data row k is line k + 6)."""
    lines = text.split("\n")
    return "\n".join(line for i, line in enumerate(lines) if i - 5 not in rows)


def test_cells_outside_the_physical_range_raise(tmp_path: Path) -> None:
    # 1e9 mm would move the person at 500 km/s: refused, naming the line and the column
    with pytest.raises(RecordingFormatError, match="MAX_POSITION_MM") as err:
        read_vicon_csv(write(tmp_path, _set_cell(csv_text(), 8, 5, "1e9")))
    assert err.value.line == 8 and "column 6 (collar TX)" in str(err.value)
    assert MAX_POSITION_MM == 1e5  # 100 m
    for bad in (f"{-MAX_POSITION_MM * 1.0001:.1f}", "1e300"):
        with pytest.raises(RecordingFormatError, match=r"column 13 \(head TY\)") as err:
            read_vicon_csv(write(tmp_path, _set_cell(csv_text(), 7, 12, bad)))
        assert err.value.line == 7
    # the rotations are angles [rad]: two full turns at most
    with pytest.raises(RecordingFormatError, match="MAX_ROTATION_RAD") as err:
        read_vicon_csv(write(tmp_path, _set_cell(csv_text(), 9, 2, "13.0")))
    assert err.value.line == 9 and "column 3 (collar RX)" in str(err.value)
    with pytest.raises(RecordingFormatError, match="frame number") as err:
        read_vicon_csv(write(tmp_path, _set_cell(csv_text(), 6, 0, "-1")))
    assert err.value.line == 6
    # the limits themselves are accepted
    text = _set_cell(_set_cell(csv_text(), 8, 5, f"{MAX_POSITION_MM:.1f}"), 9, 2, "-12.5")
    rec = read_vicon_csv(write(tmp_path, text))
    assert rec.positions[2, J("neck"), 0] == MAX_POSITION_MM / 1000.0
    assert rec.raw_rotations[3, 0, 0] == -12.5 and 12.5 < MAX_ROTATION_RAD


def test_a_frame_jump_is_a_gap_of_the_motion(tmp_path: Path) -> None:
    """Frames 11..60 missing: the recording keeps the 20 rows of the file and the motion has
    exactly the gap that 50 rows of empty cells give: every joint invalid, nothing bridged."""
    full = csv_text(rows=70, blank_rows=tuple(range(10, 60)))
    jump = _lines_without(full, range(10, 60))
    rec = read_vicon_csv(write(tmp_path, jump, "Jump-0.csv"))
    ref = read_vicon_csv(write(tmp_path, full, "Empty-0.csv"))
    assert rec.n_frames == 20 and rec.frames[9:11].tolist() == [10, 61]
    assert rec.frame_gaps.tolist() == [9] and rec.missing_frames == 50
    assert rec.gap_rows == 0 and ref.gap_rows == 50  # no row of the file has an empty cell
    assert (np.diff(rec.times) > 0).all() and rec.times[10] == pytest.approx(0.6)
    times, positions, valid = rec.motion_samples()
    assert times.tolist() == [*rec.times[:10], 0.1, *rec.times[10:]]
    assert not valid[10].any() and np.isnan(positions[10]).all()

    m, m_ref = rec.motion(), ref.motion()
    ts = np.linspace(-0.05, 0.75, 801)
    p, ok = m.joint_positions_many(ts)
    p_ref, ok_ref = m_ref.joint_positions_many(ts)
    np.testing.assert_array_equal(ok, ok_ref)
    np.testing.assert_array_equal(p, p_ref)  # the same numbers, NaN included
    inside = (ts > 0.09 + 1e-6) & (ts < 0.6 - 1e-6)
    assert not ok[inside].any() and ok[~inside][:, J("head")].all()
    assert not m.state(0.35).joint_valid.any()
    assert m.state(0.05).joint_valid[J("r_hand")] and m.state(0.65).joint_valid[J("r_hand")]
    # the same with an offset, a speed and smoothing
    fast = rec.motion(RigidTransform.from_rpy_xyz((0.0, 0.0, 1.0), (1.0, 0.0, 0.0)), speed=2.0)
    assert not fast.state(0.35 / 2.0).joint_valid.any()
    assert not rec.motion(smoothing=1e-3).state(0.35).joint_valid.any()


def test_a_frame_jump_longer_than_the_maximum_raises(tmp_path: Path) -> None:
    assert MAX_FRAME_GAP_S == 10.0
    # 5000 frames at 100 Hz: 50 s missing
    frames = [1, 2, 3, 4, 5, 5005, 5006]
    with pytest.raises(RecordingFormatError, match="MAX_FRAME_GAP_S") as err:
        read_vicon_csv(write(tmp_path, csv_text(frames=frames)))
    assert err.value.line == 11 and "4999 frames" in str(err.value)
    # 10 s between two frames is the longest accepted
    ok = read_vicon_csv(write(tmp_path, csv_text(frames=[1, 2, 3, 4, 5, 1005])))
    assert ok.missing_frames == 999 and ok.duration == pytest.approx(10.04)
    with pytest.raises(RecordingFormatError, match="MAX_FRAME_GAP_S"):
        read_vicon_csv(write(tmp_path, csv_text(frames=[1, 2, 3, 4, 5, 1006])))
    # at 1 kHz the same number of frames is a short gap
    at_1khz = read_vicon_csv(write(tmp_path, csv_text(frames=frames, rate="1000")))
    assert at_1khz.frame_gaps.tolist() == [4]


@pytest.mark.parametrize("frames", [[1, 2, 3, 3, 4, 5], [1, 2, 5, 4, 6, 7], [9, 8, 7, 6, 5, 4]])
def test_duplicate_or_decreasing_frame_numbers_raise(tmp_path: Path, frames: list[int]) -> None:
    with pytest.raises(RecordingFormatError, match="must increase"):
        read_vicon_csv(write(tmp_path, csv_text(frames=frames)))


@pytest.mark.parametrize(
    ("rate", "problem"),
    [
        ("1e-300", "within [1, 10000]"),
        ("0.5", "within"),
        ("10000.5", "within"),
        ("-100", "positive"),
        ("1e400", "within"),
        ("nan", "alone on line 2"),
        ("inf", "alone on line 2"),
        ("0x64", "alone on line 2"),
        ("1_00", "alone on line 2"),
        ("100,25", "alone on line 2"),
    ],
)
def test_a_frame_rate_outside_its_range_raises(tmp_path: Path, rate: str, problem: str) -> None:
    with pytest.raises(RecordingFormatError, match="frame rate") as err:
        read_vicon_csv(write(tmp_path, csv_text(rate=rate)))
    assert err.value.line == 2 and problem in str(err.value)


def test_frame_rate_limits_are_accepted(tmp_path: Path) -> None:
    assert (MIN_RATE_HZ, MAX_RATE_HZ) == (1.0, 10_000.0)
    for rate in ("1", "10000", "1e4", " 250.0 "):
        rec = read_vicon_csv(write(tmp_path, csv_text(rate=rate)))
        assert rec.rate_hz == float(rate) and rec.times[1] == 1.0 / float(rate)


def _without_hip(text: str) -> str:
    for line in range(6, 6 + len(text.strip().split("\n")) - 5):
        text = _set_cell(text, line, 54, "")  # hip TY
    return text


def test_too_few_rows_or_tracked_frames_raise(tmp_path: Path) -> None:
    # SampledMotion fits stretches of at least min_stretch samples: the reader asks as many
    min_stretch = inspect.signature(SampledMotion).parameters["min_stretch"].default
    assert MIN_DATA_ROWS == MIN_TRACKED_ROWS == min_stretch == 5
    with pytest.raises(RecordingFormatError, match="MIN_DATA_ROWS") as err:
        read_vicon_csv(write(tmp_path, csv_text(rows=4)))
    assert err.value.line == 9 and "only 4 data rows" in str(err.value)
    rec = read_vicon_csv(write(tmp_path, csv_text(rows=5)))
    assert rec.motion().state(0.02).joint_valid[J("r_hand")]
    # enough rows, but the body is never tracked for 5 frames in a row: no person at all
    for text in (
        csv_text(rows=9, blank_rows=(4,)),  # runs of 4
        csv_text(rows=40, blank_rows=tuple(range(0, 40, 2))),
        _without_hip(csv_text(rows=8)),  # a segment never tracked
    ):
        with pytest.raises(RecordingFormatError, match="MIN_TRACKED_ROWS") as err:
            read_vicon_csv(write(tmp_path, text))
        assert err.value.line == 0
    # a run of 5 frames must not span a jump in the frame numbers
    with pytest.raises(RecordingFormatError, match="at most 3 consecutive frames"):
        read_vicon_csv(write(tmp_path, csv_text(frames=[1, 2, 3, 10, 11, 12, 20, 21])))
    assert read_vicon_csv(write(tmp_path, csv_text(frames=[1, 2, 3, 10, 11, 12, 13, 14])))


def _misplaced_hip() -> bytes:
    """The hip block one block too far right (columns 51-56 empty)."""
    text = csv_text().replace("Global Angle hip:hip,,,,,,", ",,,,,,Global Angle hip:hip")
    return text.encode()


def _latin1_file() -> bytes:
    text = csv_text().replace("\ufeff", "").replace("Global Angle head:head", "Global Angle tête")
    return text.encode("latin-1")


@pytest.mark.parametrize(
    ("content", "problem"),
    [
        (bytes(range(256)) * 8, "not UTF-8"),  # binary
        (b"\x89PNG\r\n\x1a\n" + bytes(100), "not UTF-8"),
        (b"Objects\n100\n\x00\x01\x02\n", "header lines"),
        (_latin1_file(), "latin-1"),
        (csv_text().encode("utf-16"), "not UTF-8"),
        (b"", "0 lines"),
        (b"\xef\xbb\xbf", "0 lines"),  # a byte-order mark alone
        (b"\n\n \n", "0 lines"),
        (csv_text().encode()[:300], "header lines"),  # cut inside line 4
        (csv_text().replace("\n", "\r").encode(), "1 lines"),  # old Mac line ends
        (csv_text().encode()[:-300], "truncated row"),  # cut inside the last row
        (_set_cell(csv_text(), 8, 9, "abc").encode(), "'abc' is not a number"),
        (_set_cell(csv_text(), 8, 9, "nan").encode(), "non-finite"),
        (_set_cell(csv_text(), 8, 9, "-Infinity").encode(), "non-finite"),
        (_set_cell(csv_text(), 8, 9, "1e400").encode(), "non-finite"),
        (_set_cell(csv_text(), 8, 9, "1_000").encode(), "not a number"),
        (_set_cell(csv_text(), 8, 9, "0x10").encode(), "not a number"),
        (_set_cell(csv_text(), 8, 9, "١٢").encode(), "not a number"),  # Arabic-Indic digits
        (_set_cell(csv_text(), 8, 9, "1\x00").encode(), "not a number"),
        (_set_cell(csv_text(), 8, 9, "1" * 100_000 + "x").encode(), "not a number"),  # fast
        (_set_cell(csv_text(), 8, 9, "1" * 100_000).encode(), "non-finite"),
        (_set_cell(csv_text(), 8, 0, "3e0x").encode(), "column 1 (Frame)"),
        (_set_cell(csv_text(), 8, 1, "zero").encode(), "column 2 (Sub Frame)"),
        (_misplaced_hip(), "follow one another"),
    ],
    ids=lambda x: repr(x)[:30] if isinstance(x, bytes) else None,
)
def test_undecodable_cut_or_garbled_files_raise(
    tmp_path: Path, content: bytes, problem: str
) -> None:
    p = tmp_path / "Bad-0.csv"
    p.write_bytes(content)
    with pytest.raises(RecordingFormatError) as err:  # never UnicodeDecodeError, ValueError...
        read_vicon_csv(p)
    assert problem in str(err.value)
    assert err.value.path == str(p)


def test_undecodable_file_names_the_line(tmp_path: Path) -> None:
    lines = csv_text().replace("\ufeff", "").split("\n")
    lines[7] = lines[7].replace(".", "\xe9", 1)
    p = tmp_path / "Bad-0.csv"
    p.write_bytes("\n".join(lines).encode("latin-1"))
    with pytest.raises(RecordingFormatError, match="byte 0xe9") as err:
        read_vicon_csv(p)
    assert err.value.line == 8


@pytest.mark.parametrize(
    ("info", "problem"),
    [
        (b"{not json", "invalid info file"),
        (b'{"scale": 1.0,\n "keyframes": [1, 2,]}', "invalid info file"),
        (b"[1, 2]", "JSON object"),
        (b'"text"', "JSON object"),
        (b"null", "JSON object"),
        ('{"object_holding_hand": "rechte Hand ü"}'.encode("latin-1"), "not UTF-8"),
        (b"\xff\xfe{\x00}\x00", "not UTF-8"),
        (b"[" * 100_000, "invalid info file"),  # nested too deep
        (b'{"scale": 1' + b"0" * 5000 + b"}", "invalid info file"),  # int of 5001 digits
        (b'{"scale": "big"}', "'scale'"),
        (b'{"scale": true}', "'scale'"),
        (b'{"scale": 0}', "'scale'"),
        (b'{"scale": 1e400}', "'scale'"),
        (b'{"scale": NaN}', "'scale'"),
        (b'{"position_offset": [1, 2]}', "'position_offset'"),
        (b'{"position_offset": "0,1,0"}', "'position_offset'"),
        (b'{"position_offset": [0, 1, Infinity]}', "'position_offset'"),
        (b'{"target_pos": [0, 1, null]}', "'target_pos'"),
        (b'{"orientation_quat": [0, 0, 0, 0]}', "'orientation_quat'"),
        (b'{"orientation_quat": [0, 1, 0]}', "'orientation_quat'"),
        (b'{"keyframes": [1.5]}', "'keyframes'"),
        (b'{"keyframes": [-1]}', "'keyframes'"),
        (b'{"keyframes": 600}', "'keyframes'"),
        (b'{"loop_speeds": {"wait": "fast"}}', "'loop_speeds'"),
        (b'{"loop_amplitudes": [1, [2]]}', "'loop_amplitudes'"),
        (b'{"loop_speed_std_factor": "1.1"}', "'loop_speed_std_factor'"),
        (b'{"first_placing_hand": "both"}', "'first_placing_hand'"),
        (b'{"object_holding_hand": 1}', "'object_holding_hand'"),
    ],
    ids=lambda x: repr(x)[:30] if isinstance(x, bytes) else None,
)
def test_malformed_info_json_raises(tmp_path: Path, info: bytes, problem: str) -> None:
    (tmp_path / "Bad-0.info.json").write_bytes(info)
    with pytest.raises(RecordingFormatError) as err:
        read_vicon_csv(write(tmp_path, csv_text()))
    assert err.value.path == str(tmp_path / "Bad-0.info.json")
    assert problem in str(err.value)


def test_info_json_of_the_data_set_shape_is_kept(tmp_path: Path) -> None:
    info = {
        "position_offset": [-0.5, 0.9, -0.7],
        "scale": 1.0,
        "orientation_quat": [0.0, 1.0, 0.0, 0.0],
        "object_holding_hand": "right",
        "keyframes": [350, 960],
        "loop_amplitudes": {"present": [270, 0.7], "wait": [10, 6.3, 2.4]},
        "loop_speeds": [0.15, 0.21, 0.0165],
        "loop_amplitude_std_factor": 1.1,
        "notes": {"anything": [None, "else"]},  # unknown keys are kept as they are
    }
    (tmp_path / "Good-0.info.json").write_text(json.dumps(info), encoding="utf-8")
    rec = read_vicon_csv(write(tmp_path, csv_text(), "Good-0.csv"))
    assert dict(rec.meta) == info
