"""``hrcsafe live``: the safety runtime of a cell on the wall clock.

:func:`run_live` builds, from a :class:`~hrcsafe.cell.config.LiveConfig`, the same
:class:`~hrcsafe.runtime.runtime.SafetyRuntime` a simulation runs (estimator, safety filter,
path tracker, schedule) and drives it on a :class:`~hrcsafe.runtime.clock.WallClock`:

* **the arm**: a UR arm through :class:`~hrcsafe.io.ur_rtde.URRTDERobot` (``backend = "ur"``),
  or the simulated UR controller of :mod:`hrcsafe.io.ursim` in its own process behind the very
  same adapter (``backend = "sim"``): speedJ at the bridge period, the RTDE watchdog armed, any
  failure stops the arm; with ``shadow`` the arm is only read (:mod:`hrcsafe.cell.shadow`);
* **the people**: every ``[[cameras]]`` entry is a Zenoh subscription
  (:class:`~hrcsafe.io.zenoh_stream.ZenohSkeletonSource`); the ``[[publishers]]`` are
  ``hrcsafe publish-skeleton`` processes the runtime starts for a loop-back test;
* **the time line**: the publishers' cameras start at system time ``epoch``; the runtime's time
  0 is ``epoch + warmup_s`` (the scenario's ``tracking.warmup_s``: the person holds still, the
  filters converge), its sensor offset ``warmup_s``, so a live run sees at its time ``t`` what
  the simulator sees at ``t``;
* **what it reports** (:func:`run_live`'s dictionary, ``--json``): cycles, overruns, cycle time
  and period jitter (median, p99, max), frames received / applied / dropped per camera, the time
  in brake and fallback, the closest distance the filter saw, and for a loop-back run the true
  separation (the played person against the arm's measured states);
* **the status line** on stderr every ``status_period_s``: rate, cycle time p99, mode, closest
  link and distance, frames.

Ctrl-C (SIGINT) or SIGTERM ends the run at the next tick; the arm is stopped and the adapter
closed whatever ends the run (an exception included).
"""

from __future__ import annotations

import gc
import logging
import math
import signal
import subprocess
import threading
import time
from collections.abc import Callable, Sequence
from contextlib import ExitStack
from typing import IO, Any, NamedTuple

import numpy as np
from numpy.typing import NDArray

from hrcsafe.cell.config import MAX_LIVE_S, LiveConfig
from hrcsafe.cell.processes import (
    EPOCH_LEAD_S,
    PUBLISHER_READY_S,
    open_stream,
    start_epoch,
    start_publishers,
    wait_ready,
)
from hrcsafe.cell.realtime import apply_realtime, normal_scheduling
from hrcsafe.cell.shadow import ShadowRobot, ur_state_reader
from hrcsafe.control.nominal import PathTracker
from hrcsafe.errors import ConfigError, HrcsafeError
from hrcsafe.human.motion import HumanMotion
from hrcsafe.human.skeleton import Skeleton, default_skeleton
from hrcsafe.human.state import HumanState
from hrcsafe.io.ur_rtde import URRTDERobot, URSettings
from hrcsafe.robot.interface import JointState, Robot
from hrcsafe.robot.model import RobotModel
from hrcsafe.runtime.clock import WallClock
from hrcsafe.runtime.controllers import build_controller, stale_part_bound
from hrcsafe.runtime.estimator import Calibration, HumanStateEstimator
from hrcsafe.runtime.filter import Command
from hrcsafe.runtime.runtime import CycleObserver, SafetyRuntime, Schedule
from hrcsafe.runtime.settings import PRESET_TRACKING, tracking_table
from hrcsafe.settings import controller_settings, loop_settings
from hrcsafe.sim.humans import build_human, joint_positions_many
from hrcsafe.sim.loop import build_path
from hrcsafe.sim.metrics import score_run
from hrcsafe.sim.perception import TrackingSetup, simulate_setup, tracking_setup
from hrcsafe.sim.scenario import Scenario, load_scenario

FloatArray = NDArray[np.float64]

log = logging.getLogger("hrcsafe.live")


class _Monitor:
    """The live run's ``on_cycle`` observer: cycle times, periods, modes, the closest link,
    the status line."""

    def __init__(
        self,
        clock: WallClock,
        period: float,
        link_names: Sequence[str],
        status: IO[str] | None,
        status_period: float,
        frames: Callable[[], str],
    ) -> None:
        self.clock = clock
        self.period = period
        self.link_names = tuple(link_names)
        self.status = status
        self.status_period = status_period
        self.frames = frames
        self.starts: list[float] = []
        self.cycle_us: list[float] = []
        self.modes = {"qp": 0, "fallback": 0, "brake": 0, "stop": 0}
        self.closest = (math.inf, -1)
        self._last_status = -math.inf
        self._recent: list[float] = []
        self._last_mode = "qp"
        self._last_link = (math.inf, -1)

    def __call__(self, t: float, cmd: Command, human: HumanState) -> None:
        now = self.clock.now()
        self.starts.append(now - cmd.cycle_us * 1e-6)
        self.cycle_us.append(cmd.cycle_us)
        self._recent.append(cmd.cycle_us)
        self.modes[cmd.mode] += 1
        self._last_mode = cmd.mode
        if cmd.rows and cmd.rows[0].n:
            d = cmd.rows[0].distance
            k = int(np.argmin(d))
            self._last_link = (float(d[k]), k)
            if d[k] < self.closest[0]:
                self.closest = (float(d[k]), k)
        if self.status is not None and now - self._last_status >= self.status_period:
            self._print_status(now)

    def _print_status(self, now: float) -> None:
        out = self.status
        if out is None:
            return
        dt = now - self._last_status if math.isfinite(self._last_status) else now
        rate = len(self._recent) / dt if dt > 0 else 0.0
        p99 = float(np.percentile(self._recent, 99)) if self._recent else 0.0
        d, k = self._last_link
        link = self.link_names[k] if 0 <= k < len(self.link_names) else "-"
        out.write(
            f"\r{now:7.1f} s  {rate:5.0f} Hz  cycle p99 {p99:6.0f} us  {self._last_mode:8s}  "
            f"closest {link} {d:6.3f} m  {self.frames()}   "
        )
        out.flush()
        self._last_status = now
        self._recent.clear()

    def timing(self) -> dict[str, Any]:
        """Cycle time [us] and period, period jitter [s]: median, p99, max."""
        us = np.asarray(self.cycle_us)
        starts = np.asarray(self.starts)
        periods = np.diff(starts) if starts.size > 1 else np.zeros(0)
        jitter = np.abs(periods - self.period)

        def stats(x: FloatArray) -> dict[str, float]:
            if not x.size:
                return {"median": math.nan, "p99": math.nan, "max": math.nan}
            return {
                "median": float(np.median(x)),
                "p99": float(np.percentile(x, 99)),
                "max": float(np.max(x)),
            }

        return {
            "cycle_us": stats(us),
            "period_s": stats(periods),
            "period_jitter_s": stats(jitter),
        }


class _Watched:
    """A :class:`~hrcsafe.robot.interface.Robot` that remembers every joint state it reported
    (with the runtime's time), for the true separation of a loop-back run."""

    def __init__(self, robot: Robot, clock: WallClock) -> None:
        self.robot = robot
        self.clock = clock
        self.t: list[float] = []
        self.q: list[FloatArray] = []
        self.qd: list[FloatArray] = []

    def state(self) -> JointState:
        js = self.robot.state()
        self.t.append(self.clock.now())
        self.q.append(js.q)
        self.qd.append(js.qd)
        return js

    def command(self, qdd: FloatArray) -> None:
        self.robot.command(qdd)

    def stop(self) -> None:
        self.robot.stop()


def live_scenario(config: LiveConfig) -> Scenario:
    scenario = load_scenario(config.scenario_path())
    if PRESET_TRACKING[config.preset]:
        scenario = scenario.with_changes(
            tracking=tracking_table(config.preset, scenario.raw.get("tracking", {}))
        )
    return scenario


def cell_calibration(
    config: LiveConfig,
    setup: TrackingSetup,
    motion: HumanMotion,
    skeleton: Skeleton,
    seed: int,
) -> Calibration:
    """The calibration the estimator of a live run is built with, for the configuration's
    cameras only.

    The document of ``[calibration] file`` (:func:`~hrcsafe.io.calibration_file.
    read_calibration`; a real cell's, written by ``hrcsafe calibrate``); without a file, the
    scenario's simulated set-up (:func:`~hrcsafe.sim.perception.simulate_setup`: eq. 18 and
    eq. 20 on simulated standing frames, right for a loop-back).

    Parameters
    ----------
    config : LiveConfig
        The cell.
    setup : TrackingSetup
        The scenario's simulated cameras (used without a file).
    motion : HumanMotion
        The scenario's person (robot base frame; used without a file).
    skeleton : Skeleton
        The tracked skeleton.
    seed : int
        The scenario's seed (used without a file).

    Raises
    ------
    ConfigError
        A camera of ``[[cameras]]`` that the file (``cameras.id``) or, without one, the
        scenario does not have; a bad or unreadable file (naming its key).
    """
    path = config.calibration_path()
    if path:
        from hrcsafe.io.calibration_file import read_calibration

        calibration = read_calibration(path, skeleton)
        where = f"the calibration file {path}"
    else:
        calibration, _ = simulate_setup(setup, motion, skeleton, seed)
        where = "the scenario"
    ids = list(calibration.cameras)
    for cam in config.cameras:
        if cam.id not in ids:
            raise ConfigError("cameras.id", cam.id, f"a camera of {where} ({', '.join(ids)})")
    cams = {c.id: calibration.cameras[c.id] for c in config.cameras}
    return calibration._replace(cameras=cams)


class LiveContext(NamedTuple):
    """What :func:`run_live` hands its ``on_start`` hook when the runtime starts.

    Attributes
    ----------
    publishers : list of Popen
        The ``[[publishers]]`` processes.
    clock : WallClock
        The runtime's clock (time 0: the end of the warm-up).
    robot : Robot
        The arm as the runtime drives it.
    """

    publishers: list[subprocess.Popen[str]]
    clock: WallClock
    robot: Robot


def run_live(
    config: LiveConfig,
    *,
    duration_s: float | None = None,
    shadow: bool = False,
    log_path: str | None = None,
    status: IO[str] | None = None,
    rtde_module: str = "",
    on_start: Callable[[LiveContext], None] | None = None,
) -> dict[str, Any]:
    """Run a live cell (module docstring) and return its summary.

    Parameters
    ----------
    config : LiveConfig
        The cell.
    duration_s : float, optional
        Run this long [s] (default the configuration's ``duration_s``; 0: until interrupted).
    shadow : bool
        Read the arm, never command it (:mod:`hrcsafe.cell.shadow`).
    log_path : str, optional
        MCAP log (default the configuration's ``[log] mcap``; "" : none).
    status : text stream, optional
        Where the status line goes (``None``: nowhere).
    rtde_module : str
        ``backend = "ur"``: the package providing ``rtde_control`` / ``rtde_receive`` (""
        : ur_rtde; a stand-in in tests).
    on_start : callable, optional
        Called with the :class:`LiveContext` right before the first tick (tests inject
        faults with it: a publisher killed).
    """
    from hrcsafe.io.ursim import start_ursim

    duration = config.duration_s if duration_s is None else float(duration_s)
    if not 0.0 <= duration <= MAX_LIVE_S:
        raise ConfigError("duration_s", duration, f"a time in [0, {MAX_LIVE_S:g}] s")
    duration = duration or MAX_LIVE_S
    scenario = live_scenario(config)
    seed = int(scenario.seed)
    cset = controller_settings(config.preset, scenario.controller)
    lset = loop_settings(config.preset, cset, scenario.loop)
    lset = lset.replace(sim_dt=lset.bridge_period)  # the wall clock ticks at the bridge
    schedule = Schedule.of(lset, cset)
    ur = URSettings().replace(**{**config.ur, "period": lset.bridge_period})
    model = RobotModel.load(scenario.robot.name, scenario.robot.capsule_file or None)
    if model.nv != 6:
        raise ConfigError("robot.name", scenario.robot.name, "a six-joint UR arm (live)")
    skeleton = default_skeleton()
    path, q0 = build_path(scenario, model)
    motion = build_human(
        scenario.human, skeleton, scenario.robot.base.inverse(), until_s=scenario.duration_s
    )
    setup = tracking_setup(scenario.tracking, seed)
    calibration = cell_calibration(config, setup, motion, skeleton, seed)
    warmup = float(setup.spec.warmup_s)

    def controller() -> tuple[Any, Any]:
        return build_controller(
            config.controller, model, skeleton, cset, path_speed=path.speed,
            ssm=scenario.ssm, zones=scenario.zones,
        )  # fmt: skip

    safety_filter, scaling = controller()
    tracker = PathTracker(path, cset)
    clock = WallClock()
    stop_event = threading.Event()
    summary: dict[str, Any] = {
        "config": config.source,
        "scenario": scenario.name,
        "controller": config.controller,
        "preset": config.preset,
        "backend": config.robot.backend,
        "shadow": shadow,
        "bridge_period_s": lset.bridge_period,
        "optimizer_period_s": cset.period,
    }
    with ExitStack() as stack:
        source, sensor_clock = open_stream(config, skeleton)
        stack.callback(source.close)
        procs = stack.enter_context(start_publishers(config, config.scenario_path()))
        wait_ready(procs, PUBLISHER_READY_S)
        # the robot side: the simulated controller process, or the real arm
        host = config.robot.host or str(config.ur.get("host", ""))
        module = rtde_module
        if config.robot.backend == "sim":
            arm = stack.enter_context(
                start_ursim(
                    q0=q0,
                    q_lower=model.q_lower,
                    q_upper=model.q_upper,
                    qd_limit=model.qd_limit,
                    program_stop_deceleration=config.robot.program_stop_deceleration,
                )
            )
            host, module = arm.host, "hrcsafe.io.ursim_rtde"
        path_log = config.log.mcap if log_path is None else log_path
        mlog: Any = None
        if path_log:
            from hrcsafe.io.mcap_process import McapLogProcess
            from hrcsafe.io.mcap_replay import run_metadata

            meta = {
                **run_metadata(scenario, config.controller, config.preset, cset),
                "live_config": config.source,
                "backend": config.robot.backend,
                "shadow": str(shadow).lower(),
            }
            # written by a process of its own, so that JSON and compression stay off the loop;
            # started before the epoch (it takes seconds)
            mlog = stack.enter_context(
                McapLogProcess(
                    path_log, scenario.robot.name, scenario.robot.capsule_file, metadata=meta
                )
            )
        epoch = time.time() + EPOCH_LEAD_S
        source.clock_offset_s = epoch  # stamps (system time) -> the cameras' clock
        sensor_clock.epoch = epoch
        start_epoch(procs, epoch)
        estimator = HumanStateEstimator(
            skeleton,
            model,
            calibration,
            scenario.tracking.estimator,
            cset.ds,
            [source],
            sensor_offset_s=warmup,
            stale_parts=stale_part_bound(config.controller, cset),
        )
        if mlog is not None:
            # the frames each update fuses, so that a replay runs the estimator again
            from hrcsafe.io.mcap_replay import record_perception

            record_perception(estimator, mlog)
        # the first calls of the solver and the kernels, on a throwaway filter, before the
        # arm's watchdog runs (the runtime's first cycle must be as quick as the others)
        warm, _ = controller()
        warm.step(0.0, q0, np.zeros_like(q0), motion.state(0.0), PathTracker(path, cset))
        # the runtime's time 0: the end of the warm-up
        while time.time() < epoch + warmup:
            time.sleep(min(0.01, max(0.0, epoch + warmup - time.time())))
        # the frames of the warm-up, taken before the arm's watchdog runs
        estimator.update(0.0, q0)
        # what exists now (models, tables, kernels) is never collected: the garbage collector
        # then only walks the run's new objects, so its pauses stay short
        gc.collect()
        gc.freeze()
        stack.callback(gc.unfreeze)
        robot: Robot
        if shadow:
            robot = ShadowRobot(ur_state_reader(host, module))
        else:
            ur_robot = URRTDERobot(host, ur, rtde_module=module)
            stack.callback(_close_quietly, ur_robot)
            robot = ur_robot
        clock.restart(at=time.time() - (epoch + warmup))  # the runtime's time 0
        watched = _Watched(robot, clock)
        bank = estimator.bank

        def frames() -> str:
            counts = bank.camera_counts
            return " ".join(f"{k} {v['applied']}" for k, v in counts.items())

        monitor = _Monitor(
            clock, cset.period, model.capsules.names, status, config.status_period_s, frames
        )
        observers: list[CycleObserver] = [monitor] if mlog is None else [monitor, mlog]
        runtime = SafetyRuntime(
            watched,
            estimator,
            safety_filter,
            tracker,
            schedule,
            speed_scaling=scaling,
            on_cycle=_fan_out(observers),
        )
        fault: Callable[[], str | None] = (lambda: ur_robot.fault) if not shadow else (lambda: None)

        def should_stop() -> bool:
            return stop_event.is_set() or fault() is not None

        if on_start is not None:
            on_start(LiveContext(procs, clock, watched))
        previous = _install_signal_handlers(stop_event)
        rt = config.realtime
        realtime = apply_realtime(rt.priority, rt.cpus)
        summary["realtime"] = realtime.as_dict()
        for problem in realtime.problems:
            log.warning("%s", problem)
        try:
            stats = runtime.run(clock, duration, should_stop=should_stop)
        finally:
            if realtime.policy != "other":
                normal_scheduling()
            _restore_signal_handlers(previous)
            if status is not None:
                status.write("\n")
                status.flush()
        wall = clock.now()
        summary["duration_s"] = wall
        summary["ended_by"] = (
            f"robot fault: {fault()}"
            if fault() is not None
            else ("interrupted" if stop_event.is_set() else "duration")
        )
        summary["cycles"] = stats.filter_cycles
        summary["overruns"] = stats.overruns
        summary["overrun_stops"] = stats.overrun_stops
        summary["late_ticks"] = stats.late_ticks
        summary["skipped_steps"] = stats.skipped_steps
        summary["robot_stops"] = stats.robot_stops
        summary["task_errors"] = stats.errors
        summary.update(monitor.timing())
        summary["modes"] = dict(stats.modes)
        summary["brake_s"] = stats.modes["brake"] * cset.period
        summary["fallback_s"] = stats.modes["fallback"] * cset.period
        d, k = monitor.closest
        summary["closest_seen_m"] = d if math.isfinite(d) else None
        summary["closest_seen_link"] = model.capsules.names[k] if k >= 0 else None
        summary["frames"] = _frame_counts(source, bank.camera_counts)
        summary["filter_errors"] = safety_filter.errors
        if shadow and isinstance(robot, ShadowRobot):
            summary["shadow_commands_not_sent"] = robot.commands
            summary["shadow_stops_not_sent"] = robot.stops
        summary["truth"] = _truth(model, skeleton, motion, watched)
        summary["arm_at_rest_s"] = _at_rest_after(watched)
        summary["log"] = path_log or None
        if mlog is not None:
            summary["log_records"] = mlog.records
            summary["log_records_dropped"] = mlog.dropped
    return summary


def _fan_out(observers: Sequence[CycleObserver]) -> CycleObserver:
    obs = tuple(observers)

    def every(t: float, cmd: Command, human: HumanState) -> None:
        for o in obs:
            o(t, cmd, human)

    return every


def _close_quietly(robot: URRTDERobot) -> None:
    try:
        robot.close()
    except HrcsafeError as exc:
        log.error("closing the UR adapter: %s", exc)


def _install_signal_handlers(event: threading.Event) -> dict[int, Any]:
    """SIGINT and SIGTERM set ``event`` (the run ends at the next tick); the previous
    handlers (main thread only)."""
    if threading.current_thread() is not threading.main_thread():
        return {}
    previous: dict[int, Any] = {}
    for sig in (signal.SIGINT, signal.SIGTERM):
        previous[sig] = signal.signal(sig, lambda *_: event.set())
    return previous


def _restore_signal_handlers(previous: dict[int, Any]) -> None:
    for sig, handler in previous.items():
        signal.signal(sig, handler)


def _frame_counts(source: Any, applied: dict[str, dict[str, int]]) -> dict[str, dict[str, int]]:
    """Per camera: frames received and rejected by the subscriber, applied and dropped by the
    filter bank."""
    received = source.stats
    out: dict[str, dict[str, int]] = {}
    for cid, c in applied.items():
        r = received.get(cid)
        out[cid] = {
            "received": r.received if r is not None else 0,
            "rejected": r.rejected if r is not None else 0,
            "queue_dropped": r.dropped if r is not None else 0,
            "applied": c["applied"],
            "dropped": c["dropped"],
        }
    return out


def _truth(model: RobotModel, skeleton: Any, motion: Any, watched: _Watched) -> dict[str, Any]:
    """The true separation of a loop-back run: the played person at the runtime's times
    against the arm's measured states."""
    if not watched.t:
        return {"min_separation_m": None, "robot_caused_contact_steps": 0}
    t = np.asarray(watched.t)
    q = np.asarray(watched.q)
    qd = np.asarray(watched.qd)
    truth = joint_positions_many(motion, t)
    dt = float(np.median(np.diff(t))) if t.size > 1 else 0.002
    scores = score_run(model, skeleton, truth, q, qd, dt)
    sep = scores.separation[np.isfinite(scores.separation)]
    return {
        "min_separation_m": float(sep.min()) if sep.size else None,
        "contact_steps": int(np.count_nonzero(scores.separation <= 0.0)),
        "robot_caused_contact_steps": int(scores.robot_caused_contact_steps),
    }


#: Joint speed [rad/s] below which the arm counts as at rest.
REST_SPEED = 1e-3


def _at_rest_after(watched: _Watched) -> float | None:
    """The runtime's time [s] from which the arm stayed at rest to the end of the run
    (``None``: it moved at the end)."""
    if not watched.t:
        return None
    moving = np.max(np.abs(np.asarray(watched.qd)), axis=1) > REST_SPEED
    if moving[-1]:
        return None
    idx = np.flatnonzero(moving)
    return float(watched.t[idx[-1] + 1]) if idx.size else float(watched.t[0])
