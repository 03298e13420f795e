"""The closed-loop simulator of Fig. 7: the safety runtime on a simulated clock and arm.

:func:`simulate` is one client of :class:`~hrcsafe.runtime.runtime.SafetyRuntime`: it builds the
simulated parts of a scenario (the arm, the person's motion, the perception: ground truth or
simulated cameras), runs the runtime on a :class:`~hrcsafe.runtime.clock.SimulatedClock`, and
scores the run against the ground truth afterwards (:func:`hrcsafe.sim.metrics.score_run`).

Rates (Table 1; every period a multiple of ``sim_dt``): the robot integrates at ``sim_dt``
(1 ms) and takes new commands at the bridge's ticks; the perception publishes a human state
every ``tracker_period`` (0: every optimizer cycle); the safety filter runs every
``controller.period``.  Between two ticks nothing but the robot changes, so the clock visits only
the ticks and integrates the held command up to the next one in one compiled call
(:meth:`~hrcsafe.sim.robot.SimulatedRobot.advance`).  Ground truth enters the runtime only
through the perception, and only in ``ground_truth`` mode; metrics never feed back into control.
"""

from __future__ import annotations

import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import NDArray

from hrcsafe.control.nominal import PathTracker
from hrcsafe.control.trajectory import CartesianPath
from hrcsafe.errors import ConfigError
from hrcsafe.geometry.transforms import RigidTransform
from hrcsafe.human.skeleton import default_skeleton
from hrcsafe.human.state import HumanState
from hrcsafe.robot.model import RobotModel
from hrcsafe.runtime.clock import SimulatedClock
from hrcsafe.runtime.controllers import CONTROLLERS, build_controller, stale_part_bound
from hrcsafe.runtime.estimator import PerceptionRecorder
from hrcsafe.runtime.filter import Command
from hrcsafe.runtime.runtime import CycleObserver, SafetyCycle, SafetyRuntime, Schedule
from hrcsafe.runtime.settings import PRESET_TRACKING, tracking_table
from hrcsafe.settings import ControllerSettings, LoopSettings, controller_settings, loop_settings
from hrcsafe.sim.faults import CAMERA_FAULTS, FaultyCycle, LateClock, fault_summary
from hrcsafe.sim.humans import build_human, people_of
from hrcsafe.sim.metrics import (
    GOAL_TOLERANCE,
    STOPPED_SPEED,
    Scores,
    path_deviation,
    score_run,
)
from hrcsafe.sim.perception import CameraPerception, Perception, build_perception
from hrcsafe.sim.robot import SimulatedRobot
from hrcsafe.sim.scenario import Scenario

FloatArray = NDArray[np.float64]
ProgressFn = Callable[[float, float], None]

__all__ = ["CONTROLLERS", "RunLog", "RunResult", "build_path", "simulate"]


@dataclass(frozen=True, eq=False)
class RunLog:
    """Time series of a run, for figures and reports.

    Sim-rate arrays (``t``, ``separation``...) have one entry per ``sim_dt`` step; control-rate
    arrays (``ct``, ``mode``...) one per controller cycle.
    """

    t: FloatArray
    q: FloatArray
    qd: FloatArray
    separation: FloatArray
    ct: FloatArray
    ee: FloatArray
    ee_ref: FloatArray
    mode: NDArray[np.str_]
    link_distance: FloatArray
    link_points: FloatArray
    cycle_us: FloatArray
    human_positions: FloatArray
    capsule_a: FloatArray
    capsule_b: FloatArray
    nominal_path: FloatArray
    robot_capsule_names: tuple[str, ...]
    barrier_links: NDArray[np.int64]


@dataclass(frozen=True, eq=False)
class RunResult:
    """A finished run: the JSON summary and the logs."""

    summary: dict[str, Any]
    log: RunLog
    controller_settings: ControllerSettings
    loop_settings: LoopSettings


def build_path(scenario: Scenario, robot: RobotModel) -> tuple[CartesianPath, FloatArray]:
    """The nominal path in the robot base frame and the start configuration (IK).

    Every path point is checked for reachability (IK along the sampled path, each solve seeded
    with the previous one): an unreachable point raises
    :class:`~hrcsafe.errors.UnreachableTargetError`.
    """
    base_inv = scenario.robot.base.inverse()
    wps = base_inv.apply(scenario.path.waypoints)
    R_world = RigidTransform.from_rpy_xyz(scenario.path.orientation_rpy, (0, 0, 0)).rotation
    R = base_inv.rotation @ R_world
    path = CartesianPath(wps, R, scenario.path.speed, scenario.path.ramp_s)
    seed = np.asarray(scenario.robot.q_seed, dtype=float)
    if seed.shape != (robot.nv,):
        if seed.size:
            raise ConfigError("robot.q_seed", seed.tolist(), f"{robot.nv} joint angles [rad]")
        seed = 0.5 * (np.clip(robot.q_lower, -np.pi, np.pi) + np.clip(robot.q_upper, -np.pi, np.pi))
    q0 = robot.inverse_kinematics(path.reference(0.0).position, R, seed)
    q = q0
    for p in path.sample_positions(25)[1:]:
        q = robot.inverse_kinematics(p, R, q)
    return path, q0


class _Recorder:
    """The control-rate logs of a run: an ``on_cycle`` observer of the runtime."""

    def __init__(
        self,
        robot: RobotModel,
        n_joints: int,
        n_cycles: int,
        tracker: PathTracker,
        period: float,
        duration: float,
        progress: ProgressFn | None,
    ) -> None:
        n_caps = robot.capsules.n
        nb = len(np.flatnonzero(robot.capsules.barrier))
        self.t = np.empty(n_cycles)
        self.ee = np.empty((n_cycles, 3))
        self.ref = np.empty((n_cycles, 3))
        self.mode = np.empty(n_cycles, dtype="<U8")
        self.dist = np.full((n_cycles, nb), np.inf)
        self.pts = np.full((n_cycles, nb, 3), np.nan)
        self.us = np.empty(n_cycles)
        self.human = np.full((n_cycles, n_joints, 3), np.nan)
        self.cap_a = np.empty((n_cycles, n_caps, 3))
        self.cap_b = np.empty((n_cycles, n_caps, 3))
        self.n = 0
        self.task_time = float("nan")
        self._tracker = tracker
        self._goal = tracker.path.reference(tracker.path.duration).position
        self._progress = progress
        self._every = max(1, int(0.1 / period))
        self._duration = duration

    def __call__(self, t: float, cmd: Command, human: HumanState) -> None:
        k = self.n
        kin = cmd.kinematics
        self.t[k] = t
        self.ref[k] = self._tracker.reference.position
        self.mode[k] = cmd.mode
        self.us[k] = cmd.cycle_us
        if kin is None:  # a cycle that could not compute the kinematics (mode "stop")
            self.ee[k] = self.cap_a[k] = self.cap_b[k] = np.nan
        else:
            self.ee[k] = kin.ee_position
            self.cap_a[k] = kin.capsule_a
            self.cap_b[k] = kin.capsule_b
        if cmd.rows and cmd.rows[0].n:
            rows = cmd.rows[0]
            m = min(rows.n, self.dist.shape[1])  # the links' own rows (then body parts')
            self.dist[k, :m] = rows.distance[:m]
            self.pts[k, :m] = rows.control_point[:m]
        if human.valid:
            m = min(human.positions.shape[0], self.human.shape[1])  # (not yet) everybody seen
            self.human[k, :m] = human.positions[:m]
        if np.isnan(self.task_time) and self._tracker.done and kin is not None:
            if np.linalg.norm(kin.ee_position - self._goal) < GOAL_TOLERANCE:
                self.task_time = t
        self.n += 1
        if self._progress is not None and k % self._every == 0:
            self._progress(t, self._duration)


def simulate(
    scenario: Scenario,
    controller: str = "cbf",
    preset: str = "default",
    *,
    perception: str | None = None,
    progress: ProgressFn | None = None,
    observers: Sequence[CycleObserver] = (),
) -> RunResult:
    """Run ``scenario`` in closed loop and score it.

    Parameters
    ----------
    scenario : Scenario
        What to run.
    controller : str
        ``cbf``, ``ssm``, ``zones`` or ``none`` (:mod:`hrcsafe.runtime.controllers`).
    preset : str
        ``default`` or ``paper`` (the scenario's ``[controller]`` and ``[loop]`` override it).
    perception : str, optional
        ``ground_truth`` or ``cameras``; defaults to the scenario's ``tracking.mode``.
    progress : callable, optional
        Called as ``progress(t, duration)`` about every simulated 0.1 s.
    observers : sequence of callables
        Further ``on_cycle(t, command, human)`` observers of the runtime, called after the
        run's own recorder every cycle (an :class:`~hrcsafe.io.mcap_log.McapLog`, say); the
        first that is also a :class:`~hrcsafe.runtime.estimator.PerceptionRecorder` records
        the estimator's inputs of a run with cameras.
    """
    cset = controller_settings(preset, scenario.controller)
    lset = loop_settings(preset, cset, scenario.loop)
    if PRESET_TRACKING[preset]:
        scenario = scenario.with_changes(
            tracking=tracking_table(preset, scenario.raw.get("tracking", {}))
        )
    schedule = Schedule.of(lset, cset)
    robot = RobotModel.load(scenario.robot.name, scenario.robot.capsule_file or None)
    skeleton = default_skeleton()
    path, q0 = build_path(scenario, robot)
    motion = build_human(
        scenario.human, skeleton, scenario.robot.base.inverse(), until_s=scenario.duration_s
    )
    safety_filter, scaling = build_controller(
        controller,
        robot,
        skeleton,
        cset,
        path_speed=path.speed,
        ssm=scenario.ssm,
        zones=scenario.zones,
    )
    tracker = PathTracker(path, cset)
    percept: Perception = build_perception(
        perception or scenario.tracking.mode,
        motion,
        skeleton,
        robot,
        scenario,
        cset.ds,
        stale_part_bound(controller, cset),
    )
    arm = SimulatedRobot(
        q0, robot.q_lower, robot.q_upper, robot.qd_limit, watchdog_s=lset.watchdog_s
    )
    dt = lset.sim_dt
    n_steps = round(scenario.duration_s / dt)
    log_t = np.arange(n_steps, dtype=np.float64) * dt
    log_q = np.empty((n_steps, robot.nv))
    log_qd = np.empty((n_steps, robot.nv))
    rec = _Recorder(
        robot,
        skeleton.n_joints * len(people_of(motion)),  # several people: stacked
        n_steps // schedule.filter_every + 1,
        tracker,
        cset.period,
        scenario.duration_s,
        progress,
    )

    def advance(k0: int, k1: int) -> None:
        arm.advance(k1 - k0, dt, log_q[k0:k1], log_qd[k0:k1])

    fault = scenario.faults
    cycle: SafetyCycle = safety_filter
    if fault.kind in CAMERA_FAULTS:
        if not isinstance(percept, CameraPerception):
            raise ConfigError(
                "faults.kind", fault.kind, 'a camera fault with tracking.mode = "cameras"'
            )
        percept.inject(fault, int(scenario.seed))
    elif fault.kind == "solver_error":
        cycle = FaultyCycle(safety_filter, fault)
    recorder: PerceptionRecorder | None = None
    for o in observers:
        if isinstance(o, PerceptionRecorder):
            recorder = o
            break
    if recorder is not None and isinstance(percept, CameraPerception):
        # an MCAP log records the estimator's inputs too, so that a replay re-runs it
        from hrcsafe.io.mcap_replay import record_perception

        record_perception(percept.estimator, recorder)
    watchers: tuple[CycleObserver, ...] = (rec, *observers)

    def every_watcher(t: float, cmd: Command, human: HumanState) -> None:
        for w in watchers:
            w(t, cmd, human)

    on_cycle: CycleObserver = every_watcher if observers else rec

    runtime = SafetyRuntime(
        arm, percept, cycle, tracker, schedule, speed_scaling=scaling, on_cycle=on_cycle
    )
    wall0 = time.perf_counter()
    sim_clock = SimulatedClock(dt, advance)
    clock: SimulatedClock | LateClock = sim_clock
    if fault.kind == "overruns":
        clock = LateClock(sim_clock, fault, 2.0 * cset.period)
    if fault.kind == "loop_dies":
        # the runtime stops at the fault; the world (and the arm, under its watchdog) goes on
        stats = runtime.run(clock, min(fault.start_s, scenario.duration_s))
        sim_clock.wait_until(scenario.duration_s)
    else:
        stats = runtime.run(clock, scenario.duration_s)
    # score the whole run at once: the ground truth after each step (never fed back)
    scores = score_run(robot, skeleton, percept.truth_many(log_t + dt), log_q, log_qd, dt)
    wall = time.perf_counter() - wall0
    if progress is not None:
        progress(scenario.duration_s, scenario.duration_s)
    n_c = rec.n
    log = RunLog(
        t=log_t,
        q=log_q,
        qd=log_qd,
        separation=scores.separation,
        ct=rec.t[:n_c],
        ee=rec.ee[:n_c],
        ee_ref=rec.ref[:n_c],
        mode=rec.mode[:n_c],
        link_distance=rec.dist[:n_c],
        link_points=rec.pts[:n_c],
        cycle_us=rec.us[:n_c],
        human_positions=rec.human[:n_c],
        capsule_a=rec.cap_a[:n_c],
        capsule_b=rec.cap_b[:n_c],
        nominal_path=path.sample_positions(600),
        robot_capsule_names=robot.capsules.names,
        barrier_links=np.flatnonzero(robot.capsules.barrier),
    )
    summary = _summary(
        scenario, controller, preset, percept, cset, path, log, scores, rec, dt, wall
    )
    summary["safety_events"] = {
        "filter_errors": safety_filter.errors,
        "contract_violations": safety_filter.contract_violations,
        "graded_fallback_cycles": safety_filter.graded_steps,
        "braking_check_stops": safety_filter.braking_check_stops,
        "braking_check_slowdowns": safety_filter.braking_check_slowdowns,
        "stop_cycles": safety_filter.stop_steps,
        "overruns": stats.overruns,
        "overrun_stops": stats.overrun_stops,
        "robot_stops": stats.robot_stops,
        "watchdog_stops": arm.watchdog_stops,
        "task_errors": stats.errors,
    }
    if fault.kind != "none":
        summary["fault"] = fault_summary(
            fault,
            log_t + dt,
            log_qd,
            STOPPED_SPEED,
            watchdog_s=lset.watchdog_s,
            stop_deceleration=arm.stop_deceleration,
        )
    return RunResult(summary, log, cset, lset)


def _summary(
    scenario: Scenario,
    controller: str,
    preset: str,
    percept: Perception,
    cset: ControllerSettings,
    path: CartesianPath,
    log: RunLog,
    scores: Scores,
    rec: _Recorder,
    dt: float,
    wall: float,
) -> dict[str, Any]:
    """The run's JSON summary (its keys are documented in ``docs/summary.md``)."""
    task_time = rec.task_time
    done = not np.isnan(task_time)
    upto = log.ct <= (task_time if done else np.inf)
    dev_max, dev_rms = path_deviation(log.ee[upto], log.nominal_path)
    speed = np.max(np.abs(log.qd), axis=1)
    moving_phase = (log.t > 0.1) & (log.t < (task_time if done else np.inf))
    stopped = float(np.sum((speed < STOPPED_SPEED) & moving_phase) * dt)
    sep = scores.separation
    finite_sep = sep[np.isfinite(sep)]
    finite_bar = log.link_distance[np.isfinite(log.link_distance)]
    cyc = log.cycle_us
    closest = scores.closest_counts
    robot_names = log.robot_capsule_names
    summary: dict[str, Any] = {
        "scenario": scenario.name,
        "controller": controller,
        "preset": preset,
        "perception": percept.mode,
        "duration_s": scenario.duration_s,
        "ds_m": cset.ds,
        "min_separation_m": float(finite_sep.min()) if finite_sep.size else None,
        "min_barrier_distance_m": float(finite_bar.min()) if finite_bar.size else None,
        "contact_steps": int(np.sum(sep <= 0.0)),
        "robot_caused_contact_steps": scores.robot_caused_contact_steps,
        "task_completed": bool(done),
        "task_time_s": float(task_time) if done else None,
        "nominal_task_time_s": float(path.duration),
        "path_deviation_max_m": dev_max,
        "path_deviation_rms_m": dev_rms,
        "qp_failures": int(np.sum(log.mode == "fallback")),
        "brake_steps": int(np.sum(log.mode == "brake")),
        "stopped_s": stopped,
        "cycle_us": {
            "median": float(np.median(cyc)) if cyc.size else None,
            "p99": float(np.percentile(cyc, 99)) if cyc.size else None,
        },
        "control_rate_hz": 1.0 / cset.period,
        "max_human_speed_mps": scores.max_human_speed,
        "closest_link": robot_names[int(np.argmax(closest))] if closest.any() else None,
        "min_separation_link": (
            robot_names[scores.min_robot_capsule] if scores.min_robot_capsule >= 0 else None
        ),
        "realtime_factor": scenario.duration_s / wall if wall > 0 else None,
    }
    summary.update(percept.summary())
    return summary
