"""Reader for the Vicon recordings of human-robot collaboration (they ship in the package).

File layout (Vicon Nexus export, see the data set's README.md): an optional UTF-8 byte-order
mark; line 1 ``Objects``; line 2 the frame rate [Hz]; line 3 the segment names, each spanning 6
columns (``Global Angle <segment>:<segment>``); line 4 the column names ``Frame, Sub Frame`` and
``RX, RY, RZ, TX, TY, TZ`` per segment; line 5 the units (``rad`` and ``mm``); data from line 6,
one row per frame; empty cells mean the segment's markers were occluded.  Trailing blank lines
are allowed, blank lines inside the data are not.  Every deviation raises
:class:`~hrcsafe.errors.RecordingFormatError` with the file, the 1-based line and the problem
(never a bare ``UnicodeDecodeError``, ``ValueError`` or ``IndexError``).

What is accepted (checked in this order)
----------------------------------------
- Text: UTF-8 (with or without the byte-order mark).  A binary file or another encoding
  (latin-1) is refused, with the line of the first byte that is not UTF-8.
- Header: the five lines above, exactly; the segment blocks one after the other from column 3.
- Frame rate (line 2): a plain decimal number in ``[MIN_RATE_HZ, MAX_RATE_HZ]`` = 1 to 10,000 Hz
  (Vicon cameras run at some 50 Hz to a few kHz; 1e-300 Hz would stretch 17 s of data over
  1e300 s).
- Data cells: empty, or a plain decimal number (ASCII digits, optional sign, point and exponent:
  no ``nan``, ``inf``, ``1_000`` or hexadecimal), finite, and in its physical range:
  ``|TX|, |TY|, |TZ| <= MAX_POSITION_MM`` (1e5 mm = 100 m from the origin, far beyond any capture
  volume: the recordings stay within 2.2 m; a cell of 1e9 mm would make the person move at
  500 km/s) and ``|RX|, |RY|, |RZ| <= MAX_ROTATION_RAD`` (4 pi, two full turns: the helical
  angles of the recordings stay below 2 pi, up to 6.15 rad).
- Frame numbers: integers in ``[0, MAX_FRAME_NUMBER]``, strictly increasing; sub frames 0.  A
  jump (frame ``f`` followed by ``f + n``, ``n > 1``) means ``n - 1`` frames are missing: they
  are *not* invented.  The recording keeps the rows of the file (:attr:`ViconRecording.frames`
  has the jump, :attr:`ViconRecording.frame_gaps` lists them) and :meth:`ViconRecording.motion`
  makes the jump a gap like an occlusion: every joint is invalid from just after frame ``f`` to
  just before ``f + n``, and no spline bridges it.  A jump longer than ``MAX_FRAME_GAP_S``
  (10 s: four times the longest occlusion in the recordings, 2.6 s, and most of a task) is
  refused: the file then splices separate takes or its frame counter is corrupt.
- Length: at least ``MIN_DATA_ROWS`` (5) data rows, and at least ``MIN_TRACKED_ROWS`` (5)
  consecutive frames in which the body is tracked (the positions of all nine segments present),
  so that :class:`~hrcsafe.human.motion.SampledMotion` (whose stretches need at least
  ``min_stretch`` = 5 samples) fits every recorded joint somewhere: a shorter file would "run"
  with no person at all.
- ``<name>.info.json``: UTF-8 JSON holding an object; the keys the data set uses must have its
  types (:func:`_check_meta`): ``position_offset``/``target_pos`` 3 finite numbers,
  ``orientation_quat`` 4 finite numbers (not all 0), ``scale`` a finite number > 0,
  ``keyframes`` integers >= 0, ``loop_amplitudes``/``loop_speeds`` lists of finite numbers (or an
  object of such lists), ``loop_*_std_factor`` finite numbers, ``*_hand`` ``"left"`` or
  ``"right"``.  Other keys are kept as they are.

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
the recordings that ship with the package (``hrcsafe/human/data/vicon-hrc``: the eight
recordings of the data set, gzip-compressed, with its MIT licence and README).  A recording
file is ``<name>.csv`` or ``<name>.csv.gz`` (read through a size limit on the decompressed
text too).
"""

from __future__ import annotations

import json
import math
import os
import re
import zlib
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from importlib import resources
from pathlib import Path
from types import MappingProxyType
from typing import Any, Literal

import numpy as np
from numpy.typing import NDArray

from hrcsafe.config import MAX_SETTINGS_FILE_BYTES, read_limited
from hrcsafe.errors import ConfigError, RecordingFormatError
from hrcsafe.geometry.transforms import RigidTransform
from hrcsafe.human.motion import SampledMotion
from hrcsafe.human.scripted import min_jerk
from hrcsafe.human.skeleton import Skeleton, default_skeleton

FloatArray = NDArray[np.float64]
BoolArray = NDArray[np.bool_]
IntArray = NDArray[np.int64]

__all__ = [
    "DATA_DIR_ENV",
    "HAND_TIP_OFFSET",
    "MAX_FRAME_GAP_S",
    "MAX_FRAME_NUMBER",
    "MAX_POSITION_MM",
    "MAX_RATE_HZ",
    "MAX_ROTATION_RAD",
    "MIN_DATA_ROWS",
    "MIN_RATE_HZ",
    "MIN_TRACKED_ROWS",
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
#: The recordings shipped with the package (MIT licence: ``LICENSE`` there).
PACKAGED_DATA = "human/data/vicon-hrc"
_COLUMNS = ("RX", "RY", "RZ", "TX", "TY", "TZ")
_UNITS = ("rad", "rad", "rad", "mm", "mm", "mm")

#: Largest recording file read [bytes] (the data set's files are about 1.2 MB).
MAX_FILE_BYTES = 200_000_000
#: Largest ``|TX|``, ``|TY|``, ``|TZ|`` [mm] accepted: 100 m from the recording origin.  A Vicon
#: capture volume spans some tens of metres at most and the recordings stay within 2.2 m; a
#: larger cell is corrupt, not a position (1e9 mm would move the person at 500 km/s).
MAX_POSITION_MM = 1e5
#: Largest ``|RX|``, ``|RY|``, ``|RZ|`` [rad] accepted: two full turns.  They are the components
#: of a helical (axis-angle) rotation, whose angle the recordings keep below 2 pi (components
#: up to 6.11 rad, angles up to 6.15 rad); the margin admits an unwrapped angle.
MAX_ROTATION_RAD = 4.0 * math.pi
#: Frame rates [Hz] accepted on line 2 (Vicon cameras: some 50 Hz to a few kHz).  The upper end
#: keeps the sample interval (0.1 ms) far above ``SampledMotion.TIME_TOLERANCE_S`` (1 us).
MIN_RATE_HZ = 1.0
MAX_RATE_HZ = 10_000.0
#: Longest time [s] between two consecutive frames of the file (a frame-number jump; shorter
#: ones are gaps of the motion, see the module docstring): four times the longest occlusion of
#: the recordings (2.6 s) and most of a task; a longer hole splices separate takes.
MAX_FRAME_GAP_S = 10.0
#: Largest frame number accepted (a 32-bit frame counter: 248 days at 100 Hz).
MAX_FRAME_NUMBER = 2**31 - 1
#: Fewest data rows accepted: the default ``min_stretch`` of
#: :class:`~hrcsafe.human.motion.SampledMotion` (a cubic needs 4 samples, it asks for 5).
MIN_DATA_ROWS = 5
#: Fewest consecutive frames with the whole body tracked (all nine segment positions present):
#: one stretch long enough for :class:`~hrcsafe.human.motion.SampledMotion` to fit every joint.
MIN_TRACKED_ROWS = 5

#: A plain decimal number (a whole cell, surrounding blanks allowed).  Unambiguous (each digit
#: can be matched one way only), so that a failed match costs linear time, not quadratic.
_NUMBER = r"[ \t]*[+-]?(?:[0-9]+(?:\.[0-9]*)?|\.[0-9]+)(?:[eE][+-]?[0-9]+)?[ \t]*"
_NUMBER_RE = re.compile(_NUMBER)
#: A data row whose cells are all empty or plain numbers (the fast path of the parser).
_ROW_RE = re.compile(f"(?:{_NUMBER}|[ \\t]*)(?:,(?:{_NUMBER}|[ \\t]*))*")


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
        Vicon frame numbers of the file's rows, strictly increasing; a jump is a gap of missing
        frames (:attr:`frame_gaps`), which are not invented.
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

    @property
    def frame_gaps(self) -> IntArray:
        """Rows ``k`` followed by missing frames (``frames[k + 1] > frames[k] + 1``)."""
        return np.flatnonzero(np.diff(self.frames) > 1)

    @property
    def missing_frames(self) -> int:
        """Number of frames missing between the first and the last row (frame-number jumps)."""
        return int((np.diff(self.frames) - 1).sum())

    def motion_samples(self) -> tuple[FloatArray, FloatArray, BoolArray]:
        """Sample times [s], joint positions [m] and validity that :meth:`motion` fits.

        The rows of the file, plus one sample at the first missing frame of each frame gap
        (:attr:`frame_gaps`) where every joint is invalid, as in a row of empty cells: so a
        gap of missing frames splits every joint's stretches, the same way as an occlusion,
        and no spline bridges it (the joints are invalid from just after the last frame before
        the gap to just before the first one after it).  Without gaps: the arrays themselves.
        """
        gaps = self.frame_gaps
        if gaps.size == 0:
            return self.times, self.positions, self.valid
        at = gaps + 1
        t_missing = (self.frames[gaps] + 1 - self.frames[0]) / self.rate_hz
        return (
            np.insert(self.times, at, t_missing),
            np.insert(self.positions, at, np.nan, axis=0),
            np.insert(self.valid, at, False, axis=0),
        )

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
            Sample times ``time_offset + times / speed`` (of :meth:`motion_samples`: every
            joint is invalid across a gap of missing frames).

        Raises
        ------
        ConfigError
            For a non-positive speed or a non-finite time offset.
        """
        if not (math.isfinite(speed) and speed > 0.0):
            raise ConfigError("speed", speed, "a finite playback speed > 0")
        if not math.isfinite(time_offset):
            raise ConfigError("time_offset", time_offset, "a finite time [s]")
        times, positions, valid = self.motion_samples()
        p = positions if offset is None else offset.apply(positions)
        return SampledMotion(
            time_offset + times / speed, p, valid, self.skeleton, smoothing=smoothing
        )

    def clip(
        self,
        start_s: float,
        end_s: float,
        offset: RigidTransform | None = None,
        speed: float = 1.0,
        smoothing: float | Literal["gcv"] | None = None,
        loop_until_s: float | None = None,
        blend_s: float = 0.5,
    ) -> SampledMotion:
        r"""The part ``start_s`` .. ``end_s`` [s] of the recording, played from ``t = 0``,
        once or over and over.

        Played once, the person holds the last pose after ``end_s``.  Looped (``loop_until_s``
        [s] of motion time), repetition :math:`r` starts at :math:`r C` (recording time),
        :math:`C = P - b`, :math:`P` = ``end_s - start_s``, :math:`b` = ``blend_s``; where two
        repetitions overlap the joints blend along the minimum-jerk step
        :math:`\sigma(u) = 10u^3 - 15u^4 + 6u^5`,
        :math:`x = (1 - \sigma) x_{end} + \sigma x_{start}` (a joint is valid there where both
        are).  The motion is sampled at the recording's rate from the fitted recording and
        interpolated.

        Raises
        ------
        ConfigError
            For a window outside the recording or shorter than twice the blend.
        """
        if not (0.0 <= start_s < end_s <= self.duration + 1e-9):
            raise ConfigError(
                "end_s", end_s, f"start_s < end_s <= the recording's {self.duration:.2f} s"
            )
        full = self.motion(offset, 0.0, 1.0, smoothing)
        dt = 1.0 / self.rate_hz
        period = end_s - start_s
        if loop_until_s is None:
            u = np.arange(0.0, period + 0.5 * dt, dt)
            pos, valid = full.joint_positions_many(start_s + u)
            return SampledMotion(u / speed, pos, valid, self.skeleton)
        if not (0.0 < blend_s <= 0.5 * period):
            raise ConfigError(
                "loop_blend_s", blend_s, f"a blend > 0 of at most half the loop ({period:.2f} s)"
            )
        cycle = period - blend_s
        u = np.arange(0.0, max(loop_until_s * speed, period) + dt, dt)
        rep = np.floor(u / cycle)
        tau = start_s + (u - rep * cycle)  # the repetition that started last
        pos, valid = full.joint_positions_many(tau)
        prev = tau + cycle  # the one before it, still playing its end
        overlap = (rep > 0) & (prev <= end_s)
        if overlap.any():
            p_old, v_old = full.joint_positions_many(prev[overlap])
            sigma = min_jerk((tau[overlap] - start_s) / blend_s)[0][:, None, None]
            new = pos[overlap]
            pos[overlap] = np.where(
                np.isfinite(p_old) & np.isfinite(new), (1.0 - sigma) * p_old + sigma * new, np.nan
            )
            valid[overlap] &= v_old
        return SampledMotion(u / speed, pos, valid, self.skeleton)


def _fail(path: Path, line: int, problem: str) -> RecordingFormatError:
    return RecordingFormatError(str(path), line, problem)


def _strip_trailing(cells: list[str]) -> list[str]:
    while cells and cells[-1].strip() == "":
        cells = cells[:-1]
    return cells


def _read_text(p: Path) -> str:
    """The file as text: UTF-8, with or without the byte-order mark (``.gz``: decompressed,
    at most :data:`MAX_FILE_BYTES` of it)."""
    try:
        raw = read_limited(p, MAX_FILE_BYTES)
    except FileNotFoundError:
        raise _fail(p, 0, "file not found") from None
    except OSError as exc:
        raise _fail(p, 0, f"cannot read the file: {exc}") from None
    if p.suffix == ".gz":
        inflate = zlib.decompressobj(wbits=16 + zlib.MAX_WBITS)
        try:
            raw = inflate.decompress(raw, MAX_FILE_BYTES)
        except zlib.error as exc:
            raise _fail(p, 0, f"not a gzip file ({exc})") from None
        if inflate.unconsumed_tail:
            raise _fail(p, 0, f"decompresses to more than {MAX_FILE_BYTES} bytes")
    try:
        return raw.decode("utf-8-sig")
    except UnicodeDecodeError as exc:
        raise _fail(
            p,
            raw[: exc.start].count(b"\n") + 1,
            f"not UTF-8 text (a binary file, or another encoding such as latin-1): byte "
            f"0x{raw[exc.start]:02x} at offset {exc.start}",
        ) from None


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
    if len(rate_cells) != 1 or _NUMBER_RE.fullmatch(rate_cells[0]) is None:
        raise _fail(
            path, 2, f"expected the frame rate [Hz] alone on line 2, found {lines[1][:40]!r}"
        )
    rate = float(rate_cells[0])
    if not MIN_RATE_HZ <= rate <= MAX_RATE_HZ:
        raise _fail(
            path,
            2,
            f"frame rate must be a positive number of Hz within [{MIN_RATE_HZ:g}, "
            f"{MAX_RATE_HZ:g}] (MIN_RATE_HZ, MAX_RATE_HZ), found {rate!r}",
        )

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
                f"3 + 6k, found {cell[:60]!r}",
            )
        if name in segments:
            raise _fail(path, 3, f"segment {name!r} appears twice")
        segments[name] = col
    missing = [s for s in SEGMENTS if s not in segments]
    if missing:
        raise _fail(path, 3, f"segments {missing} missing; expected all of {list(SEGMENTS)}")
    starts = sorted(segments.values())
    if starts != [2 + 6 * k for k in range(len(starts))]:
        raise _fail(
            path,
            3,
            "the segment blocks (6 columns each) must follow one another from column 3; found "
            f"them at columns {[c + 1 for c in starts]}",
        )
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


def _blank(cell: str) -> bool:
    return cell.strip(" \t") == ""


def _describe(cell: str) -> str:
    """Why a cell that is not a plain decimal number is refused."""
    try:
        value = float(cell)
    except ValueError:
        value = 0.0
    else:
        if not math.isfinite(value):
            return f"non-finite value {cell[:40]!r}"
    return f"{cell[:40]!r} is not a number (a plain decimal number or an empty cell expected)"


def _parse_rows(path: Path, rows: list[str], segments: dict[str, int]) -> FloatArray:
    """The data cells as floats (NaN: empty); a row of the wrong length or a cell that is not a
    plain decimal number raises."""
    n_cols = 2 + 6 * len(segments)
    data = np.full((len(rows), n_cols), np.nan)
    for k, row in enumerate(rows):
        line_no = k + 6
        cells = row.split(",")
        if len(cells) != n_cols:
            what = "truncated row" if len(cells) < n_cols else "row too long"
            raise _fail(path, line_no, f"{what}: {len(cells)} columns, expected {n_cols}")
        if _ROW_RE.fullmatch(row) is None:
            col = next(
                (c for c, x in enumerate(cells) if not _blank(x) and not _NUMBER_RE.fullmatch(x)),
                0,
            )
            raise _fail(
                path,
                line_no,
                f"column {col + 1} ({_column_name(col, segments)}): {_describe(cells[col])}",
            )
        data[k] = [math.nan if _blank(c) else float(c) for c in cells]
    return data


def _column_limits(segments: dict[str, int], n_cols: int) -> FloatArray:
    """The largest magnitude of each column's cells (Frame: MAX_FRAME_NUMBER, Sub Frame: any)."""
    limits = np.full(n_cols, np.inf)
    limits[0] = MAX_FRAME_NUMBER
    for start in segments.values():
        limits[start : start + 3] = MAX_ROTATION_RAD
        limits[start + 3 : start + 6] = MAX_POSITION_MM
    return limits


def _first_cell(mask: BoolArray) -> tuple[int, int] | None:
    """Row and column of the first True cell of a (rows, columns) mask, in file order."""
    hits = np.flatnonzero(mask)
    if hits.size == 0:
        return None
    row, col = divmod(int(hits[0]), mask.shape[1])
    return row, col


def _check_cells(path: Path, rows: list[str], data: FloatArray, segments: dict[str, int]) -> None:
    """Finite cells within their physical range, and Frame / Sub Frame present."""
    filled = ~np.isnan(data)  # parsed cells are never NaN (no 'nan' text), only +-inf

    def cell(k: int, col: int) -> str:
        return rows[k].split(",")[col].strip()[:40]

    hit = _first_cell(filled & ~np.isfinite(data))  # a number overflowing a float (1e400)
    if hit is not None:
        k, col = hit
        raise _fail(
            path,
            k + 6,
            f"column {col + 1} ({_column_name(col, segments)}): non-finite value {cell(k, col)!r}",
        )
    empty = np.flatnonzero(~filled[:, :2].all(axis=1))
    if empty.size:
        raise _fail(path, int(empty[0]) + 6, "the Frame and Sub Frame cells must not be empty")
    limits = _column_limits(segments, data.shape[1])
    out = filled & (np.abs(data) > limits)
    out[:, 0] |= data[:, 0] < 0
    hit = _first_cell(out)
    if hit is not None:
        k, col = hit
        if col == 0:
            what = f"frame number {cell(k, col)!r} outside [0, {MAX_FRAME_NUMBER}]"
        else:
            which = "rotation" if _COLUMNS[(col - 2) % 6].startswith("R") else "position"
            unit = _UNITS[(col - 2) % 6]
            what = (
                f"{cell(k, col)!r} {unit} outside the physical range of a {which}: "
                f"|value| <= {limits[col]:g} {unit} (MAX_{which.upper()}_{unit.upper()})"
            )
        raise _fail(path, k + 6, f"column {col + 1} ({_column_name(col, segments)}): {what}")


def _check_frames(path: Path, data: FloatArray, rate: float) -> IntArray:
    """Integer, strictly increasing frame numbers with sub frame 0 and no jump longer than
    MAX_FRAME_GAP_S."""
    frames_f, sub = data[:, 0], data[:, 1]
    if (frames_f != np.round(frames_f)).any():
        k = int(np.flatnonzero(frames_f != np.round(frames_f))[0])
        raise _fail(path, k + 6, f"frame number {float(frames_f[k])!r} is not an integer")
    if (sub != 0).any():
        k = int(np.flatnonzero(sub != 0)[0])
        raise _fail(path, k + 6, f"sub frame {float(sub[k])!r}: only sub frame 0 is supported")
    frames = frames_f.astype(np.int64)  # in [0, MAX_FRAME_NUMBER]: exact
    steps = np.diff(frames)
    if (steps <= 0).any():
        k = int(np.flatnonzero(steps <= 0)[0]) + 1
        raise _fail(
            path,
            k + 6,
            f"frame {int(frames[k])} after frame {int(frames[k - 1])}: frame numbers must increase",
        )
    too_long = steps / rate > MAX_FRAME_GAP_S
    if too_long.any():
        k = int(np.flatnonzero(too_long)[0]) + 1
        raise _fail(
            path,
            k + 6,
            f"frame {int(frames[k])} after frame {int(frames[k - 1])}: "
            f"{int(steps[k - 1]) - 1} frames ({steps[k - 1] / rate:.4g} s at {rate:g} Hz) "
            f"missing, longer than MAX_FRAME_GAP_S = {MAX_FRAME_GAP_S:g} s",
        )
    return frames


def _longest_tracked_run(tracked: BoolArray, frames: IntArray) -> int:
    """Most consecutive frames (no jump in the frame numbers) that are all tracked."""
    longest = run = 0
    previous = None
    for ok, frame in zip(tracked.tolist(), frames.tolist(), strict=True):
        run = (run + 1 if previous is not None and frame == previous + 1 else 1) if ok else 0
        previous = frame
        longest = max(longest, run)
    return longest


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
        If the file is missing, unreadable or not UTF-8 text, a header line is wrong (not
        ``Objects``, a frame rate outside [MIN_RATE_HZ, MAX_RATE_HZ], unknown, missing or
        misplaced segments, wrong column names or units), there are fewer than MIN_DATA_ROWS
        data rows, a data row has the wrong number of columns (truncated), a cell is not a
        plain finite number or lies outside its physical range (MAX_POSITION_MM,
        MAX_ROTATION_RAD, frame numbers in [0, MAX_FRAME_NUMBER]), a sub-frame is not 0, the
        frame numbers do not increase or jump by more than MAX_FRAME_GAP_S, the body is tracked
        in fewer than MIN_TRACKED_ROWS consecutive frames, or the info.json is not UTF-8 JSON
        of the expected types.
    """
    sk = skeleton or default_skeleton()
    p = Path(path)
    lines = _read_text(p).replace("\r\n", "\n").split("\n")
    while lines and lines[-1].strip() == "":
        lines.pop()
    rate, segments = _parse_header(p, lines)
    rows = lines[5:]
    if not rows:
        raise _fail(p, 5, "no data rows after the 5 header lines")
    if len(rows) < MIN_DATA_ROWS:
        raise _fail(
            p,
            5 + len(rows),
            f"only {len(rows)} data rows: a recording needs at least MIN_DATA_ROWS = "
            f"{MIN_DATA_ROWS} (the fewest samples a motion fits)",
        )
    data = _parse_rows(p, rows, segments)
    _check_cells(p, rows, data, segments)
    frames = _check_frames(p, data, rate)

    seg_block = np.stack([data[:, segments[s] : segments[s] + 6] for s in SEGMENTS], axis=1)
    segment_valid: BoolArray = np.asarray(np.isfinite(seg_block).all(axis=2))
    seg_pos = seg_block[:, :, 3:] / 1000.0
    seg_pos_ok: BoolArray = np.asarray(np.isfinite(seg_pos).all(axis=2))
    body: BoolArray = np.asarray(seg_pos_ok.all(axis=1))
    tracked = _longest_tracked_run(body, frames)
    if tracked < MIN_TRACKED_ROWS:
        raise _fail(
            p,
            0,
            f"the body is tracked (the positions of all {len(SEGMENTS)} segments present) in "
            f"at most {tracked} consecutive frames ({int(body.sum())} of "
            f"{len(rows)} rows): a recording needs MIN_TRACKED_ROWS = {MIN_TRACKED_ROWS}",
        )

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
        name=_stem(p),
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


def _column_name(col: int, segments: dict[str, int]) -> str:
    if col < 2:
        return ("Frame", "Sub Frame")[col]
    for name, start in segments.items():
        if start <= col < start + 6:
            return f"{name} {_COLUMNS[col - start]}"
    return "?"


def _finite(x: Any) -> bool:
    """A JSON number (not a boolean) that is finite as a float."""
    if isinstance(x, bool) or not isinstance(x, int | float):
        return False
    try:
        return math.isfinite(x)
    except OverflowError:  # an integer too large for a float
        return False


def _numbers(x: Any, n: int | None = None) -> bool:
    """A JSON array of finite numbers (of length ``n`` if given)."""
    return isinstance(x, list) and (n is None or len(x) == n) and all(_finite(v) for v in x)


def _loops(x: Any) -> bool:
    """A list of finite numbers, or an object of such lists (one per loop)."""
    if isinstance(x, dict):
        return all(_numbers(v) for v in x.values())
    return _numbers(x)


#: The info.json keys of the data set: what each must be, and the check.
_META_TYPES: Mapping[str, tuple[str, Callable[[Any], bool]]] = MappingProxyType(
    {
        "position_offset": ("3 finite numbers [m]", lambda x: _numbers(x, 3)),
        "target_pos": ("3 finite numbers [m]", lambda x: _numbers(x, 3)),
        "orientation_quat": (
            "4 finite numbers, not all 0 (a quaternion)",
            lambda x: _numbers(x, 4) and any(v != 0 for v in x),
        ),
        "scale": ("a finite number > 0", lambda x: _finite(x) and x > 0),
        "keyframes": (
            "a list of frame numbers (integers >= 0)",
            lambda x: (
                isinstance(x, list)
                and all(isinstance(v, int) and not isinstance(v, bool) and v >= 0 for v in x)
            ),
        ),
        "loop_amplitudes": ("a list of finite numbers, or an object of such lists", _loops),
        "loop_speeds": ("a list of finite numbers, or an object of such lists", _loops),
        "loop_amplitude_std_factor": ("a finite number", _finite),
        "loop_speed_std_factor": ("a finite number", _finite),
        "first_placing_hand": ("'left' or 'right'", lambda x: x in ("left", "right")),
        "object_holding_hand": ("'left' or 'right'", lambda x: x in ("left", "right")),
    }
)


def _check_meta(info: Path, meta: Any) -> None:
    """Refuse an info.json that is not an object or has a known key of the wrong type."""
    if not isinstance(meta, dict):
        raise _fail(info, 1, f"info file must hold a JSON object, found {type(meta).__name__}")
    for key, (expected, ok) in _META_TYPES.items():
        if key in meta and not ok(meta[key]):
            raise _fail(info, 0, f"info file: {key!r} = {repr(meta[key])[:60]} is not {expected}")


def _read_meta(csv: Path) -> Mapping[str, Any]:
    info = csv.with_name(_stem(csv) + ".info.json")
    if not info.is_file():
        return MappingProxyType({})
    try:
        raw = read_limited(info, MAX_SETTINGS_FILE_BYTES)
    except OSError as exc:
        raise _fail(info, 0, f"cannot read the info file: {exc}") from None
    try:
        meta = json.loads(raw.decode("utf-8-sig"))
    except UnicodeDecodeError as exc:
        line = raw[: exc.start].count(b"\n") + 1
        raise _fail(info, line, "invalid info file: not UTF-8 text") from None
    except json.JSONDecodeError as exc:
        raise _fail(info, exc.lineno, f"invalid info file: {exc}") from None
    except (ValueError, RecursionError) as exc:  # an integer of > 4300 digits, deep nesting
        raise _fail(info, 0, f"invalid info file: {exc}") from None
    _check_meta(info, meta)
    return MappingProxyType(meta)


# --------------------------------------------------------------------------------------------
# finding recordings
# --------------------------------------------------------------------------------------------


def _stem(p: Path) -> str:
    """A recording's name: its file name less ``.csv`` or ``.csv.gz``."""
    name = p.name
    for suffix in (".csv.gz", ".csv"):
        if name.endswith(suffix):
            return name[: -len(suffix)]
    return p.stem


def packaged_data_dir() -> Path:
    """The directory of the recordings that ship with the package."""
    return Path(str(resources.files("hrcsafe").joinpath(PACKAGED_DATA)))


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
    d = packaged_data_dir()
    if not d.is_dir():
        raise ConfigError(
            "data_dir",
            None,
            f"a directory of Vicon recordings: set ${DATA_DIR_ENV} or pass data_dir (the "
            f"package's own copy, {d}, is missing: a broken installation)",
        )
    return d.resolve()


@dataclass(frozen=True)
class RecordingRegistry:
    """The Vicon recordings (``*.csv``, ``*.csv.gz``) found in one directory.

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
        files = [*self.root.glob("*.csv"), *self.root.glob("*.csv.gz")]
        return tuple(sorted({_stem(p) for p in files}))

    def path(self, name: str) -> Path:
        """The file of recording ``name`` (``.csv``, else ``.csv.gz``); :class:`ConfigError`
        listing the known names."""
        for suffix in (".csv", ".csv.gz"):
            p = self.root / f"{name}{suffix}"
            if p.is_file():
                return p
        raise ConfigError("recording", name, f"one of {', '.join(self.names)}")

    def load(self, name: str, skeleton: Skeleton | None = None) -> ViconRecording:
        """Read recording ``name`` (:func:`read_vicon_csv`)."""
        return read_vicon_csv(self.path(name), skeleton)
