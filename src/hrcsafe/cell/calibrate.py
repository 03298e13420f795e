"""``hrcsafe calibrate CONFIG``: a cell's calibration from the person standing still.

The set-up of paper Sections 6.1 and 6.3 on a live cell, with the live configuration's own
cameras and stream (:mod:`hrcsafe.cell.live`):

1. the person stands still in view of every ``[[cameras]]`` entry; :func:`run_calibrate`
   subscribes to their topics (:class:`~hrcsafe.io.zenoh_stream.ZenohSkeletonSource`, the
   ``[transport]`` of ``hrcsafe live``), starts the ``[[publishers]]`` as ``hrcsafe live``
   does, and keeps every frame captured in the ``calibration.standing_s`` seconds from its
   time 0 (:func:`collect_standing`);
2. :func:`calibrate_standing` relates each secondary camera to the main one (eq. 18 over the
   joints both saw), the main camera to the robot through the marker (eq. 20: its pose as the
   main camera detects it, ``calibration.marker_in_main``, and in the robot base frame,
   ``calibration.marker_in_robot``), and measures the Skeleton Bones reference lengths
   (:func:`~hrcsafe.runtime.calibration.calibrate_cell`); each camera's measurement variances
   are its ``[[cameras]]`` ``position_var`` / ``quaternion_var``, else on the loop-back the
   simulated camera's (:func:`camera_variances`), else the paper's
   (:class:`~hrcsafe.tracking.settings.FusionCamera`);
3. the command writes the result as a calibration document
   (:func:`~hrcsafe.io.calibration_file.write_calibration`), by default to
   ``calibration.file``, which ``hrcsafe live`` then reads.

**The loop-back** (the configuration's ``[[publishers]]`` play the scenario's simulated
cameras, ``examples/live-loopback.toml``): without marker poses in the configuration, they are
the scenario's (:func:`marker_poses`: the marker at ``tracking.marker_xyz`` in the robot frame,
axes aligned with it, and where the simulated main camera sees it, without detection noise);
the publishers that play the scenario itself play it with the person standing still for
``standing_s`` (the scenario's ``tracking.warmup_s`` set to it, at most 10 s); and the joints
the played person has are the body's (an upper-body recording has no legs), as in the
simulator's set-up (:func:`~hrcsafe.sim.perception.simulate_setup`).
"""

from __future__ import annotations

import math
import tempfile
import time
from collections.abc import Callable, Mapping, Sequence
from contextlib import ExitStack
from pathlib import Path
from typing import IO, Any, NamedTuple

import numpy as np
from numpy.typing import NDArray

from hrcsafe.cell.config import LiveConfig
from hrcsafe.cell.live import live_scenario
from hrcsafe.cell.processes import (
    EPOCH_LEAD_S,
    PUBLISHER_READY_S,
    open_stream,
    start_epoch,
    start_publishers,
    wait_ready,
)
from hrcsafe.errors import CalibrationError, ConfigError
from hrcsafe.geometry.calibration import CalibrationResult
from hrcsafe.geometry.transforms import RigidTransform
from hrcsafe.human.skeleton import Skeleton, default_skeleton
from hrcsafe.runtime.calibration import calibrate_cell
from hrcsafe.runtime.estimator import Calibration
from hrcsafe.sim.humans import build_human, joint_positions_many, people_of
from hrcsafe.sim.perception import tracking_setup
from hrcsafe.sim.scenario import Scenario, load_scenario
from hrcsafe.tracking.frames import SkeletonFrame
from hrcsafe.tracking.settings import FusionCamera

BoolArray = NDArray[np.bool_]
Variances = dict[str, tuple[tuple[float, float, float], tuple[float, float, float, float]]]

#: How long [s] after the standing window frames are still waited for (their latency).
ARRIVAL_MARGIN_S = 0.5
#: Period [s] of the polls of the stream while recording.
POLL_PERIOD_S = 0.02
#: Fewest joints a camera must have seen while the person stood (eq. 18 needs 3 that span a
#: plane; the marker's camera measures the bones with them).
MIN_SEEN_JOINTS = 4
#: Longest standing recording [s] of a loop-back (the scenario's ``tracking.warmup_s`` range).
MAX_LOOPBACK_STANDING_S = 10.0
#: Duration [s] of the loop-back scenario the publishers play while calibrating (the person
#: moves after the standing window, which the recording leaves out).
LOOPBACK_DURATION_S = 1.0


class CellCalibration(NamedTuple):
    """What :func:`calibrate_standing` gives.

    Attributes
    ----------
    calibration : Calibration
        Camera transforms and covariances, bone reference, joints seen, body.
    secondary : dict[str, CalibrationResult]
        Each secondary camera's eq. 18 result (its transform to the main camera, the residuals
        [m], the number of joint pairs used).
    frames : dict[str, int]
        Frames of the standing person per camera.
    main : str
        The camera that saw the marker.
    standing_s : float
        The standing window [s].
    marker : str
        Where the marker poses came from: ``"configuration"`` or ``"scenario (loop-back)"``.
    """

    calibration: Calibration
    secondary: dict[str, CalibrationResult]
    frames: dict[str, int]
    main: str
    standing_s: float
    marker: str


def is_loopback(config: LiveConfig) -> bool:
    """Whether the configuration is a loop-back: its ``[[publishers]]`` play the scenario's
    simulated cameras."""
    return bool(config.publishers)


def output_path(config: LiveConfig, out: str | None) -> str:
    """Where ``hrcsafe calibrate`` writes: ``out``, else ``calibration.file`` (resolved
    against the configuration file's folder).

    Raises
    ------
    ConfigError
        Neither is given.
    """
    if out:
        return out
    path = config.calibration_path()
    if not path:
        raise ConfigError(
            "calibration.file", "", "the file to write (or --out FILE on the command line)"
        )
    return path


def marker_poses(
    config: LiveConfig, scenario: Scenario
) -> tuple[RigidTransform, RigidTransform, str]:
    """The marker's pose in the main camera and in the robot base frame (eq. 20), and where
    they came from.

    The configuration's ``calibration.marker_in_main`` / ``marker_in_robot``; without them, on
    a loop-back, the scenario's (module docstring): the marker at ``tracking.marker_xyz``
    (axes aligned with the robot base), seen by the scenario's simulated main camera as it
    reports its data (its ``calibration_error`` included, no detection noise).

    Raises
    ------
    ConfigError
        No marker poses on a cell that is not a loop-back, or a main camera the scenario does
        not have.
    """
    cal = config.calibration
    if cal.marker_in_main is not None and cal.marker_in_robot is not None:
        return cal.marker_in_main, cal.marker_in_robot, "configuration"
    if not is_loopback(config):
        raise ConfigError(
            "calibration.marker_in_main",
            None,
            "the marker's pose as the main camera detects it, {xyz = [..] m, rpy = [..] rad}, "
            "and calibration.marker_in_robot (only a loop-back takes the scenario's)",
        )
    main = config.main_camera()
    setup = tracking_setup(scenario.tracking, int(scenario.seed))
    by_id = {c.camera_id: c for c in setup.cameras}
    if main not in by_id:
        raise ConfigError(
            "calibration.main", main, f"a camera of the scenario ({', '.join(by_id)})"
        )
    cam = by_id[main]
    in_robot = RigidTransform(np.eye(3), np.asarray(scenario.tracking.marker_xyz, dtype=float))
    in_main = cam.calibration_error @ cam.pose.inverse() @ in_robot
    return in_main, in_robot, "scenario (loop-back)"


def camera_variances(config: LiveConfig, scenario: Scenario | None = None) -> Variances:
    """Each camera's measurement variances (camera frame): its ``[[cameras]]``
    ``position_var`` / ``quaternion_var``; else, on a loop-back with its ``scenario``, those
    the simulator tells its bank for that simulated camera (the paper's scaled by the camera's
    noise factor: the secondary camera is noisier); else
    :class:`~hrcsafe.tracking.settings.FusionCamera`'s defaults (the paper's)."""
    default = FusionCamera()
    simulated: Variances = {}
    if scenario is not None and is_loopback(config):
        simulated = dict(tracking_setup(scenario.tracking, int(scenario.seed)).variances())
    out: Variances = {}
    for c in config.cameras:
        sim_p, sim_q = simulated.get(c.id, (default.position_var, default.quaternion_var))
        out[c.id] = (
            c.position_var if c.position_var is not None else sim_p,
            c.quaternion_var if c.quaternion_var is not None else sim_q,
        )
    return out


def loopback_body(scenario: Scenario, skeleton: Skeleton) -> BoolArray:
    """The joints the loop-back's played person has (any joint its motion ever knows)."""
    motion = build_human(
        scenario.human, skeleton, scenario.robot.base.inverse(), until_s=scenario.duration_s
    )
    person = people_of(motion)[0]
    times = np.linspace(0.0, min(person.duration, 600.0), 101)
    _, known = joint_positions_many(person, times)
    return np.asarray(known.any(axis=0), dtype=bool)


def standing_scenario(scenario: Scenario, standing_s: float) -> Scenario:
    """``scenario`` with its person standing still for ``standing_s`` [s] before moving (its
    ``tracking.warmup_s``), played for :data:`LOOPBACK_DURATION_S` after that.

    Raises
    ------
    ConfigError
        ``standing_s`` above :data:`MAX_LOOPBACK_STANDING_S` (key ``calibration.standing_s``).
    """
    if standing_s > MAX_LOOPBACK_STANDING_S:
        raise ConfigError(
            "calibration.standing_s",
            standing_s,
            f"at most {MAX_LOOPBACK_STANDING_S:g} s on a loop-back (the played person stands "
            "still for the scenario's tracking.warmup_s)",
        )
    tracking = {**dict(scenario.raw.get("tracking", {})), "warmup_s": float(standing_s)}
    return scenario.with_changes(tracking=tracking, duration_s=LOOPBACK_DURATION_S)


def collect_standing(
    poll: Callable[[float], Sequence[SkeletonFrame]],
    now: Callable[[], float],
    cameras: Sequence[str],
    standing_s: float,
    *,
    margin_s: float = ARRIVAL_MARGIN_S,
    sleep: Callable[[float], None] = time.sleep,
) -> dict[str, list[SkeletonFrame]]:
    """The frames of ``cameras`` captured in ``[0, standing_s]`` [s] (the cameras' clock
    ``now``), each camera's in capture order.

    Polls ``poll(now())`` until ``now()`` passes ``standing_s + margin_s`` (late frames);
    frames of other cameras or captured outside the window are left out.
    """
    keep: dict[str, list[SkeletonFrame]] = {cid: [] for cid in cameras}
    end = standing_s + margin_s
    while True:
        t = now()
        for f in poll(t):
            frames = keep.get(f.camera_id)
            if frames is not None and 0.0 <= f.stamp <= standing_s:
                frames.append(f)
        if t >= end:
            break
        sleep(min(POLL_PERIOD_S, max(0.0, end - t)))
    for frames in keep.values():
        frames.sort(key=lambda f: f.stamp)
    return keep


def _check_frames(
    standing: Mapping[str, Sequence[SkeletonFrame]], skeleton: Skeleton, standing_s: float
) -> None:
    for cid, frames in standing.items():
        if not frames:
            raise CalibrationError(
                f"camera {cid!r} gave no frames of the standing person in {standing_s:g} s "
                "(is it running, on its topic, with its clock synchronised?)"
            )
        bodies = sorted({f.body for f in frames})
        if len(bodies) > 1:
            raise CalibrationError(
                f"camera {cid!r} saw {len(bodies)} people (body ids {bodies}) while calibrating: "
                "only the person standing still may be in view"
            )
        seen = np.any([f.valid for f in frames], axis=0)
        if int(seen.sum()) < MIN_SEEN_JOINTS:
            names = [skeleton.joint_names[j] for j in np.flatnonzero(seen)]
            raise CalibrationError(
                f"camera {cid!r} saw only {int(seen.sum())} joints of the standing person "
                f"({', '.join(names) or 'none'}): at least {MIN_SEEN_JOINTS} are needed "
                "(the whole person in its view)",
                n_points=int(seen.sum()),
            )


def calibrate_standing(
    standing: Mapping[str, Sequence[SkeletonFrame]],
    config: LiveConfig,
    scenario: Scenario,
    skeleton: Skeleton,
    *,
    standing_s: float | None = None,
) -> CellCalibration:
    """The cell's calibration from the frames of the person standing still (step 2 of the
    module docstring).

    Parameters
    ----------
    standing : Mapping[str, sequence of SkeletonFrame]
        Camera id -> its frames of the standing person (every ``[[cameras]]`` entry).
    config : LiveConfig
        The cell (main camera, marker poses, variances).
    scenario : Scenario
        Its scenario (the loop-back's marker poses and body).
    skeleton : Skeleton
        The tracked skeleton.
    standing_s : float, optional
        The standing window [s] (for the messages and the result; default the
        configuration's).

    Raises
    ------
    CalibrationError
        A camera without frames, with several people in view, that saw fewer than
        :data:`MIN_SEEN_JOINTS` joints, or too few usable joint pairs with the main camera for
        eq. 18 (the message names the camera).
    ConfigError
        No marker poses on a cell that is not a loop-back.
    """
    window = config.calibration.standing_s if standing_s is None else float(standing_s)
    main = config.main_camera()
    frames = {c.id: list(standing.get(c.id, ())) for c in config.cameras}
    _check_frames(frames, skeleton, window)
    in_main, in_robot, origin = marker_poses(config, scenario)
    body = loopback_body(scenario, skeleton) if is_loopback(config) else None
    variances = camera_variances(config, scenario)
    try:
        calibration, secondary = calibrate_cell(
            frames, main, in_main, in_robot, skeleton, variances, body=body
        )
    except CalibrationError as exc:
        raise _naming_the_camera(exc, frames, main, in_main, in_robot, skeleton, variances) from exc
    counts = {cid: len(f) for cid, f in frames.items()}
    return CellCalibration(calibration, secondary, counts, main, window, origin)


def _naming_the_camera(
    exc: CalibrationError,
    frames: Mapping[str, Sequence[SkeletonFrame]],
    main: str,
    in_main: RigidTransform,
    in_robot: RigidTransform,
    skeleton: Skeleton,
    variances: Variances,
) -> CalibrationError:
    """``exc`` with the camera whose eq. 18 failed named (each secondary camera calibrated
    alone against the main one)."""
    for cid in frames:
        if cid == main:
            continue
        try:
            calibrate_cell(
                {main: frames[main], cid: frames[cid]}, main, in_main, in_robot, skeleton, variances
            )
        except CalibrationError as alone:
            return CalibrationError(
                f"camera {cid!r} against the main camera {main!r} (eq. 18): {alone}",
                alone.n_points,
            )
    return exc


def run_calibrate(
    config: LiveConfig,
    *,
    standing_s: float | None = None,
    status: IO[str] | None = None,
) -> CellCalibration:
    """Record the person standing still on the live cell and calibrate it (module docstring;
    the caller writes the file).

    Parameters
    ----------
    config : LiveConfig
        The cell.
    standing_s : float, optional
        The standing window [s] (default ``calibration.standing_s``; in (0.5, 60]).
    status : text stream, optional
        Where the progress lines go (``None``: nowhere).

    Raises
    ------
    CalibrationError
        Frames missing or too few joints (:func:`calibrate_standing`).
    ConfigError
        A bad ``standing_s``, no marker poses on a cell that is not a loop-back, a stream that
        cannot be opened.
    """

    cal = config.calibration
    # a --standing-s checked as the configuration's key is
    window = cal.standing_s if standing_s is None else cal.replace(standing_s=standing_s).standing_s
    scenario = live_scenario(config)
    skeleton = default_skeleton()
    marker_poses(config, scenario)  # before anything starts: a missing marker pose
    ids = [c.id for c in config.cameras]

    def say(line: str) -> None:
        if status is not None:
            status.write(f"hrcsafe calibrate: {line}\n")
            status.flush()

    with ExitStack() as stack:
        scenario_source = config.scenario_path()
        if is_loopback(config):
            played = standing_scenario(load_scenario(scenario_source), window)
            folder = Path(stack.enter_context(tempfile.TemporaryDirectory(prefix="hrcsafe-")))
            scenario_source = str(folder / "standing.toml")
            Path(scenario_source).write_text(played.to_toml(), encoding="utf-8")
        source, sensor_clock = open_stream(config, skeleton)
        stack.callback(source.close)
        procs = stack.enter_context(start_publishers(config, scenario_source))
        if procs:
            say(f"starting {len(procs)} skeleton publishers")
        wait_ready(procs, PUBLISHER_READY_S)
        epoch = time.time() + (EPOCH_LEAD_S if procs else 0.0)
        source.clock_offset_s = epoch  # stamps (system time) -> the cameras' clock
        sensor_clock.epoch = epoch
        start_epoch(procs, epoch)
        say(f"recording {window:g} s of the person standing still ({', '.join(ids)})")
        standing = collect_standing(source.poll, sensor_clock.now, ids, window)
        stats = source.stats
    for cid, frames in standing.items():
        r = stats.get(cid)
        if not frames and r is not None and r.rejected:
            raise CalibrationError(
                f"camera {cid!r} gave no frames of the standing person in {window:g} s: "
                f"{r.rejected} of its {r.received} messages were refused ({r.last_error})"
            )
    result = calibrate_standing(standing, config, scenario, skeleton, standing_s=window)
    say(f"calibrated from {', '.join(f'{k} {v}' for k, v in result.frames.items())} frames")
    return result


def calibration_summary(result: CellCalibration, path: str, skeleton: Skeleton) -> dict[str, Any]:
    """``hrcsafe calibrate --json``: the file, the frames, each camera's pose in the robot
    base frame (translation [m], roll-pitch-yaw [deg]), the secondary cameras' eq. 18
    residuals [m], the bone lengths [m] (per joint: the bone ending at it; ``None``: not
    measured) and the joints seen."""
    cal = result.calibration
    cameras = {
        cid: {
            "translation_m": [float(x) for x in cam.transform.translation],
            "rpy_deg": [math.degrees(a) for a in cam.transform.rpy],
            "position_var": list(cam.position_var),
            "quaternion_var": list(cam.quaternion_var),
        }
        for cid, cam in cal.cameras.items()
    }
    secondary = {
        cid: {
            "rms_residual_m": r.rms_residual_m,
            "max_residual_m": r.max_residual_m,
            "n_points": r.n_points,
        }
        for cid, r in result.secondary.items()
    }
    names = skeleton.joint_names
    bones = {
        names[j]: (float(x) if math.isfinite(x) else None)
        for j, x in enumerate(cal.bones.lengths)
        if skeleton.parents[j] >= 0
    }
    return {
        "file": path,
        "main": result.main,
        "marker": result.marker,
        "standing_s": result.standing_s,
        "frames": dict(result.frames),
        "cameras": cameras,
        "secondary": secondary,
        "bone_lengths_m": bones,
        "tracked": [names[j] for j in np.flatnonzero(cal.tracked)],
    }
