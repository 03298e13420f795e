"""Reader for the Vicon recordings of human-robot collaboration (``shared/data/vicon-hrc``).

File layout (Vicon Nexus export, see the data set's README.md): an optional UTF-8 byte-order
mark; line 1 ``Objects``; line 2 the frame rate [Hz]; line 3 the segment names, each spanning 6
columns (``Global Angle <segment>:<segment>``); line 4 the column names ``Frame, Sub Frame`` and
``RX, RY, RZ, TX, TY, TZ`` per segment; line 5 the units (``rad`` and ``mm``); data from line 6,
one row per frame; empty cells mean the segment's markers were occluded.  Trailing blank lines
are allowed, blank lines inside the data are not.  Every deviation raises
:class:`~hrcsafe.errors.RecordingFormatError` with the file, the 1-based line and the problem.

Mapping onto the hrcsafe skeleton (positions only, converted mm -> m, recording frame):

=================  ====================================================================
hrcsafe joint      Vicon segment
=================  ====================================================================
pelvis             hip
neck               collar
head               head
l/r_shoulder       left/right_shoulder
l/r_elbow          left/right_elbow
l/r_wrist          left/right_hand (the Vicon "hand" sits at the wrist)
l/r_hand           wrist + :data:`HAND_TIP_OFFSET` (0.08 m) along the forearm (elbow -> wrist)
hips, legs         not recorded: always invalid (NaN)
=================  ====================================================================

A joint is missing where any of its segment's TX/TY/TZ cells is empty; the hand tip where the
wrist or the elbow is missing.  Gaps are kept: :meth:`ViconRecording.motion` builds a
:class:`~hrcsafe.human.motion.SampledMotion` whose joints are invalid inside them.

Rotations (RX, RY, RZ): checked, and not used
---------------------------------------------
The README says the exported rotations are not a clean bone frame.  Confirmed on all eight
files by expressing the unit direction from a segment to the next one in the segment's frame,
under each reading of RX/RY/RZ, and measuring its spread (norm of the per-axis standard
deviation; about 0.01-0.03 for a rigid frame with marker noise, 0.1-0.8 in the world frame for
the arms).  Read as a rotation vector (axis times angle, the "helical" form Vicon documents) the
*parent* segment's frame leaves the upper arm spreading by 0.04-0.66 and the forearm by
0.04-0.38; intrinsic/extrinsic XYZ Euler angles give about the same, ZYX/zyx worse (up to 0.93).
The *distal* segment's rotation vector comes closest: the elbow -> wrist direction stays near the
Vicon hand's local -x axis (spread 0.02-0.18, mean resultant length 0.98-1.00) and the trunk
near the collar's (0.01-0.05), but the upper arm in the elbow's frame still spreads by
0.02-0.42.  No reading gives a usable bone frame, and none gives the twist.  So orientations
are derived from the positions (:func:`~hrcsafe.human.bone_frames.bone_orientations`), as a
depth-camera skeleton tracker would; the raw values are kept in
:attr:`ViconRecording.raw_rotations` for reference only.

Other findings: the lengths of the shoulder -> elbow link vary within a recording (standard
deviation up to 76 mm, median 0.20-0.31 m between recordings) while the forearm (0.20-0.27 m) and
the trunk (hip -> collar 0.33-0.34 m, std 0-12 mm) are stable; Skeleton Bones
(:mod:`hrcsafe.human.bones`) has real work to do on this data.  HumanRobotHandover-0 contains a
right-hand marker glitch (an apparent 6.3 m/s jump); the reader keeps it (real outlier).

Finding the data (:func:`find_data_dir`)
----------------------------------------
In this order: an explicit directory; the environment variable ``HRCSAFE_DATA_DIR`` (the
recordings directory itself, or a directory holding ``vicon-hrc``; it must exist);
``../shared/data/vicon-hrc`` relative to the working directory; then, relative to the repository
holding this package (``src/hrcsafe/human/vicon.py`` -> repository root),
``shared/data/vicon-hrc`` and ``../shared/data/vicon-hrc``.
"""

from __future__ import annotations

import json
import math
import os
from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path
from types import MappingProxyType
from typing import Any, Literal

import numpy as np
from numpy.typing import NDArray

from hrcsafe.errors import ConfigError, RecordingFormatError
from hrcsafe.geometry.transforms import RigidTransform
from hrcsafe.human.motion import SampledMotion
from hrcsafe.human.skeleton import Skeleton, default_skeleton

FloatArray = NDArray[np.float64]
BoolArray = NDArray[np.bool_]
IntArray = NDArray[np.int64]

__all__ = [
    "DATA_DIR_ENV",
    "HAND_TIP_OFFSET",
    "SEGMENTS",
    "RecordingRegistry",
    "ViconRecording",
    "find_data_dir",
    "read_vicon_csv",
]

#: The nine Vicon segments (file order).
SEGMENTS = (
    "collar",
    "head",
    "left_elbow",
    "left_hand",
    "left_shoulder",
    "right_elbow",
    "right_hand",
    "right_shoulder",
    "hip",
)
#: hrcsafe joint <- Vicon segment (the hand tips are derived, the legs missing).
JOINT_SEGMENTS: Mapping[str, str] = MappingProxyType(
    {
        "pelvis": "hip",
        "neck": "collar",
        "head": "head",
        "l_shoulder": "left_shoulder",
        "l_elbow": "left_elbow",
        "l_wrist": "left_hand",
        "r_shoulder": "right_shoulder",
        "r_elbow": "right_elbow",
        "r_wrist": "right_hand",
    }
)
#: Distance [m] of the hand tip beyond the wrist, along the forearm.
HAND_TIP_OFFSET = 0.08
#: Environment variable naming the recordings directory.
DATA_DIR_ENV = "HRCSAFE_DATA_DIR"
_DATA_SUBDIR = Path("shared") / "data" / "vicon-hrc"
_COLUMNS = ("RX", "RY", "RZ", "TX", "TY", "TZ")
_UNITS = ("rad", "rad", "rad", "mm", "mm", "mm")


@dataclass(frozen=True, eq=False)
class ViconRecording:
    """One Vicon recording mapped onto the hrcsafe skeleton.

    Attributes
    ----------
    name : str
        File stem (``"CollaborativeHammering-0"``).
    path : Path
        The CSV file.
    rate_hz : float
        Frame rate [Hz] (line 2).
    frames : IntArray, shape (T,)
        Vicon frame numbers.
    times : FloatArray, shape (T,)
        ``(frame - frames[0]) / rate_hz`` [s].
    positions : FloatArray, shape (T, J, 3)
        Joint positions [m] in the recording frame (z up); NaN where missing.
    valid : BoolArray, shape (T, J)
        Where the joint positions are known.
    segment_valid : BoolArray, shape (T, 9)
        Where each Vicon segment (order :data:`SEGMENTS`) has all six cells.
    raw_rotations : FloatArray, shape (T, 9, 3)
        The exported RX, RY, RZ [rad] (unreliable, see the module docstring); NaN where empty.
    meta : Mapping
        Contents of ``<name>.info.json`` next to the file (empty if there is none).
    skeleton : Skeleton
        The skeleton the joints refer to.
    """

    name: str
    path: Path
    rate_hz: float
    frames: IntArray
    times: FloatArray
    positions: FloatArray
    valid: BoolArray
    segment_valid: BoolArray
    raw_rotations: FloatArray
    meta: Mapping[str, Any] = field(default_factory=lambda: MappingProxyType({}))
    skeleton: Skeleton = field(default_factory=default_skeleton)

    @property
    def n_frames(self) -> int:
        return int(self.times.shape[0])

    @property
    def duration(self) -> float:
        """Time [s] from the first to the last frame."""
        return float(self.times[-1])

    @property
    def gap_rows(self) -> int:
        """Number of rows with at least one empty cell (some segment occluded)."""
        return int((~self.segment_valid.all(axis=1)).sum())

    def motion(
        self,
        offset: RigidTransform | None = None,
        time_offset: float = 0.0,
        speed: float = 1.0,
        smoothing: float | Literal["gcv"] | None = None,
    ) -> SampledMotion:
        """The recording as a :class:`~hrcsafe.human.motion.HumanMotion` in the robot frame.

        Parameters
        ----------
        offset : RigidTransform, optional
            Recording frame -> robot base frame (default: identity, the recording frame is used
            as the robot frame).  The ``info.json`` offsets are only a hint (see the data's
            README) and are not applied.
        time_offset : float
            Motion time [s] at which the first frame plays.
        speed : float
            Playback speed (> 0): 2 plays twice as fast; velocities scale by ``speed``,
            accelerations by ``speed**2``.
        smoothing : float, optional
            Passed to :class:`~hrcsafe.human.motion.SampledMotion` (default: interpolate).

        Returns
        -------
        SampledMotion
            Sample times ``time_offset + times / speed``.

        Raises
        ------
        ConfigError
            For a non-positive speed or a non-finite time offset.
        """
        if not (math.isfinite(speed) and speed > 0.0):
            raise ConfigError("speed", speed, "a finite playback speed > 0")
        if not math.isfinite(time_offset):
            raise ConfigError("time_offset", time_offset, "a finite time [s]")
        p = self.positions if offset is None else offset.apply(self.positions)
        return SampledMotion(
            time_offset + self.times / speed, p, self.valid, self.skeleton, smoothing=smoothing
        )


def _fail(path: Path, line: int, problem: str) -> RecordingFormatError:
    return RecordingFormatError(str(path), line, problem)


def _strip_trailing(cells: list[str]) -> list[str]:
    while cells and cells[-1].strip() == "":
        cells = cells[:-1]
    return cells


def _parse_header(path: Path, lines: list[str]) -> tuple[float, dict[str, int]]:
    """Frame rate and column index of each segment's RX."""
    if len(lines) < 5:
        raise _fail(
            path,
            len(lines),
            f"file has {len(lines)} lines; a Vicon export has 5 header lines and then data",
        )
    first = _strip_trailing(lines[0].split(","))
    if [c.strip() for c in first] != ["Objects"]:
        raise _fail(path, 1, f"expected 'Objects' on line 1, found {lines[0][:40]!r}")
    rate_cells = _strip_trailing(lines[1].split(","))
    try:
        if len(rate_cells) != 1:
            raise ValueError
        rate = float(rate_cells[0])
    except ValueError:
        raise _fail(
            path, 2, f"expected the frame rate [Hz] alone on line 2, found {lines[1][:40]!r}"
        ) from None
    if not (math.isfinite(rate) and rate > 0):
        raise _fail(path, 2, f"frame rate must be a positive number of Hz, found {rate!r}")

    seg_cells = lines[2].split(",")
    segments: dict[str, int] = {}
    for col, cell in enumerate(seg_cells):
        cell = cell.strip()
        if not cell:
            continue
        prefix = "Global Angle "
        name = cell[len(prefix) :].split(":")[0] if cell.startswith(prefix) else ""
        if not name or cell != f"{prefix}{name}:{name}" or col < 2 or (col - 2) % 6:
            raise _fail(
                path,
                3,
                f"column {col + 1}: expected 'Global Angle <segment>:<segment>' at a column "
                f"3 + 6k, found {cell!r}",
            )
        if name in segments:
            raise _fail(path, 3, f"segment {name!r} appears twice")
        segments[name] = col
    missing = [s for s in SEGMENTS if s not in segments]
    if missing:
        raise _fail(path, 3, f"segments {missing} missing; expected all of {list(SEGMENTS)}")
    n_cols = 2 + 6 * len(segments)

    names = lines[3].split(",")
    units = lines[4].split(",")
    want_names = ["Frame", "Sub Frame", *(_COLUMNS * len(segments))]
    want_units = ["", "", *(_UNITS * len(segments))]
    if [c.strip() for c in names] != want_names:
        raise _fail(
            path,
            4,
            f"expected column names 'Frame,Sub Frame' then RX..TZ for each of the "
            f"{len(segments)} segments, found {lines[3][:60]!r}...",
        )
    if [c.strip() for c in units] != want_units:
        raise _fail(
            path,
            5,
            f"expected units ',,' then 'rad,rad,rad,mm,mm,mm' for each segment "
            f"(positions in mm), found {lines[4][:60]!r}...",
        )
    assert len(want_names) == n_cols
    return rate, segments


def read_vicon_csv(path: str | Path, skeleton: Skeleton | None = None) -> ViconRecording:
    """Read a Vicon CSV export and map it onto the hrcsafe skeleton (module docstring).

    Parameters
    ----------
    path : str or Path
        The ``.csv`` file; ``<stem>.info.json`` next to it, if present, fills ``meta``.
    skeleton : Skeleton, optional
        Default :func:`~hrcsafe.human.skeleton.default_skeleton`; must have the joints of the
        mapping table.

    Returns
    -------
    ViconRecording

    Raises
    ------
    RecordingFormatError
        If the file is missing or unreadable, a header line is wrong (not ``Objects``, a frame
        rate that is not a positive number, unknown or missing segments, wrong column names or
        units), a data row has the wrong number of columns (truncated), a cell is not a finite
        number, a sub-frame is not 0, the frame numbers do not increase, there is no data, or
        the info.json is not valid JSON.
    """
    sk = skeleton or default_skeleton()
    p = Path(path)
    try:
        text = p.read_text(encoding="utf-8-sig")
    except FileNotFoundError:
        raise _fail(p, 0, "file not found") from None
    except (OSError, UnicodeDecodeError) as exc:
        raise _fail(p, 0, f"cannot read the file: {exc}") from None
    lines = text.replace("\r\n", "\n").split("\n")
    while lines and lines[-1].strip() == "":
        lines.pop()
    rate, segments = _parse_header(p, lines)
    n_cols = 2 + 6 * len(segments)
    rows = lines[5:]
    if not rows:
        raise _fail(p, 5, "no data rows after the 5 header lines")

    data = np.full((len(rows), n_cols), np.nan)
    for k, row in enumerate(rows):
        line_no = k + 6
        cells = row.split(",")
        if len(cells) != n_cols:
            what = "truncated row" if len(cells) < n_cols else "row too long"
            raise _fail(p, line_no, f"{what}: {len(cells)} columns, expected {n_cols}")
        try:
            data[k] = [float(c) if c.strip() else math.nan for c in cells]
        except ValueError:
            bad = next(c for c in cells if c.strip() and not _is_number(c))
            col = cells.index(bad)
            raise _fail(
                p,
                line_no,
                f"column {col + 1} ({_column_name(col, segments)}): {bad!r} is not a number",
            ) from None
        filled = np.array([bool(c.strip()) for c in cells])
        if not np.isfinite(data[k][filled]).all():
            col = int(np.flatnonzero(filled & ~np.isfinite(data[k]))[0])
            raise _fail(
                p,
                line_no,
                f"column {col + 1} ({_column_name(col, segments)}): non-finite value "
                f"{cells[col]!r}",
            )
        if not filled[:2].all():
            raise _fail(p, line_no, "the Frame and Sub Frame cells must not be empty")
    frames_f, sub = data[:, 0], data[:, 1]
    if (frames_f != np.round(frames_f)).any():
        k = int(np.flatnonzero(frames_f != np.round(frames_f))[0])
        raise _fail(p, k + 6, f"frame number {frames_f[k]!r} is not an integer")
    if (sub != 0).any():
        k = int(np.flatnonzero(sub != 0)[0])
        raise _fail(p, k + 6, f"sub frame {sub[k]!r}: only sub frame 0 is supported")
    steps = np.diff(frames_f)
    if (steps <= 0).any():
        k = int(np.flatnonzero(steps <= 0)[0]) + 1
        raise _fail(
            p,
            k + 6,
            f"frame {int(frames_f[k])} after frame {int(frames_f[k - 1])}: frame "
            "numbers must increase",
        )
    frames = frames_f.astype(np.int64)

    seg_block = np.stack([data[:, segments[s] : segments[s] + 6] for s in SEGMENTS], axis=1)
    segment_valid = np.isfinite(seg_block).all(axis=2)
    seg_pos = seg_block[:, :, 3:] / 1000.0
    seg_pos_ok: BoolArray = np.asarray(np.isfinite(seg_pos).all(axis=2))

    T, J = len(rows), sk.n_joints
    positions = np.full((T, J, 3), np.nan)
    valid = np.zeros((T, J), dtype=bool)
    for joint, seg in JOINT_SEGMENTS.items():
        j, s = sk.joint_index(joint), SEGMENTS.index(seg)
        positions[:, j] = np.where(seg_pos_ok[:, s, None], seg_pos[:, s], np.nan)
        valid[:, j] = seg_pos_ok[:, s]
    for side in ("l", "r"):
        w, e, h = (sk.joint_index(f"{side}_{n}") for n in ("wrist", "elbow", "hand"))
        fore = positions[:, w] - positions[:, e]
        length = np.linalg.norm(fore, axis=1)
        ok = valid[:, w] & valid[:, e] & (length > 1e-6)
        tip = positions[:, w] + HAND_TIP_OFFSET * fore / np.where(ok, length, 1.0)[:, None]
        positions[:, h] = np.where(ok[:, None], tip, np.nan)
        valid[:, h] = ok

    return ViconRecording(
        name=p.stem,
        path=p,
        rate_hz=rate,
        frames=frames,
        times=(frames - frames[0]) / rate,
        positions=positions,
        valid=valid,
        segment_valid=segment_valid,
        raw_rotations=np.where(segment_valid[:, :, None], seg_block[:, :, :3], np.nan),
        meta=_read_meta(p),
        skeleton=sk,
    )


def _is_number(cell: str) -> bool:
    try:
        float(cell)
    except ValueError:
        return False
    return True


def _column_name(col: int, segments: dict[str, int]) -> str:
    if col < 2:
        return ("Frame", "Sub Frame")[col]
    for name, start in segments.items():
        if start <= col < start + 6:
            return f"{name} {_COLUMNS[col - start]}"
    return "?"


def _read_meta(csv: Path) -> Mapping[str, Any]:
    info = csv.with_name(csv.stem + ".info.json")
    if not info.is_file():
        return MappingProxyType({})
    try:
        meta = json.loads(info.read_text(encoding="utf-8"))
    except (OSError, json.JSONDecodeError) as exc:
        raise _fail(info, getattr(exc, "lineno", 0), f"invalid info file: {exc}") from None
    if not isinstance(meta, dict):
        raise _fail(info, 1, "info file must hold a JSON object")
    return MappingProxyType(meta)


# --------------------------------------------------------------------------------------------
# finding recordings
# --------------------------------------------------------------------------------------------


def _candidates() -> list[Path]:
    repo = Path(__file__).resolve().parents[3]
    return [Path.cwd() / ".." / _DATA_SUBDIR, repo / _DATA_SUBDIR, repo.parent / _DATA_SUBDIR]


def find_data_dir(data_dir: str | Path | None = None) -> Path:
    """The directory of the Vicon recordings (search order: module docstring).

    Raises
    ------
    ConfigError
        If ``data_dir`` or ``$HRCSAFE_DATA_DIR`` is given but is not a directory, or no
        candidate exists (the message lists the places searched).
    """
    if data_dir is not None:
        d = Path(data_dir)
        if not d.is_dir():
            raise ConfigError("data_dir", str(d), "an existing directory of Vicon recordings")
        return d.resolve()
    env = os.environ.get(DATA_DIR_ENV)
    if env:
        d = Path(env)
        if (d / "vicon-hrc").is_dir():
            d = d / "vicon-hrc"
        if not d.is_dir():
            raise ConfigError(DATA_DIR_ENV, env, "an existing directory of Vicon recordings")
        return d.resolve()
    tried = _candidates()
    for d in tried:
        if d.is_dir():
            return d.resolve()
    raise ConfigError(
        "data_dir",
        None,
        f"a directory of Vicon recordings: set ${DATA_DIR_ENV} or pass data_dir (searched "
        f"{', '.join(str(t) for t in tried)})",
    )


@dataclass(frozen=True)
class RecordingRegistry:
    """The Vicon recordings (``*.csv``) found in one directory.

    Attributes
    ----------
    root : Path
        The directory.
    """

    root: Path

    @staticmethod
    def discover(data_dir: str | Path | None = None) -> RecordingRegistry:
        """The registry of :func:`find_data_dir` ``(data_dir)``."""
        return RecordingRegistry(find_data_dir(data_dir))

    @property
    def names(self) -> tuple[str, ...]:
        """Recording names (file stems), sorted."""
        return tuple(sorted(p.stem for p in self.root.glob("*.csv")))

    def path(self, name: str) -> Path:
        """The CSV file of recording ``name``; :class:`ConfigError` listing the known names."""
        p = self.root / f"{name}.csv"
        if not p.is_file():
            raise ConfigError("recording", name, f"one of {', '.join(self.names)}")
        return p

    def load(self, name: str, skeleton: Skeleton | None = None) -> ViconRecording:
        """Read recording ``name`` (:func:`read_vicon_csv`)."""
        return read_vicon_csv(self.path(name), skeleton)
