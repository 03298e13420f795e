"""The closed-loop, multi-rate simulator of Fig. 7.

Rates (Table 1; every period a multiple of ``sim_dt``):

* the simulated robot integrates at ``sim_dt`` (1 ms) and takes new commands at the bridge's
  ticks (8 ms, 125 Hz);
* the human perception (ground truth, or cameras -> calibration -> filters -> Skeleton Bones)
  publishes a human state every ``tracker_period`` (0: every optimizer cycle);
* the controller (nominal PD + safety optimizer) runs every ``controller.period``;
* the ground-truth separation is scored at every ``sim_dt`` step.

Between two ticks nothing but the robot changes, so the loop visits only the ticks and
integrates the held command up to the next one in one compiled call
(:meth:`~hrcsafe.sim.robot.SimulatedRobot.advance`, the same numbers as step by step); the
ground truth for scoring is evaluated for all steps at once after the run
(``Perception.truth_many``).

Ground truth enters the controller only through the perception object, and only in
``ground_truth`` perception mode; metrics never feed back into control.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import NDArray

from hrcsafe.control.baselines import SpeedScalingController, SsmSettings, ZoneSettings
from hrcsafe.control.optimizer import Controller, SafetyController
from hrcsafe.control.trajectory import CartesianPath
from hrcsafe.errors import ConfigError
from hrcsafe.geometry.capsules import min_capsule_distances
from hrcsafe.geometry.transforms import RigidTransform
from hrcsafe.human.skeleton import Skeleton, default_skeleton
from hrcsafe.robot.model import RobotModel
from hrcsafe.settings import (
    ControllerSettings,
    LoopSettings,
    controller_settings,
    loop_settings,
)
from hrcsafe.sim.humans import Perception, build_human, build_perception
from hrcsafe.sim.metrics import (
    GOAL_TOLERANCE,
    STOPPED_SPEED,
    Separation,
    path_deviation,
)
from hrcsafe.sim.robot import SimulatedRobot
from hrcsafe.sim.scenario import Scenario

FloatArray = NDArray[np.float64]
ProgressFn = Callable[[float, float], None]

CONTROLLERS = ("cbf", "ssm", "zones", "none")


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


def make_controller(
    name: str,
    robot: RobotModel,
    skeleton: Skeleton,
    path: CartesianPath,
    settings: ControllerSettings,
    ssm: SsmSettings | None = None,
    zones: ZoneSettings | None = None,
) -> Controller:
    """Controller ``name``.

    ``cbf``: the barrier safety filter; ``ssm``: ISO/TS 15066 speed and separation monitoring
    (``ssm``: its settings); ``zones``: green/yellow/red zones (``zones``); ``none``: the
    nominal controller alone.
    """
    if name == "cbf":
        return SafetyController(robot, skeleton, path, settings)
    if name in ("none", "ssm", "zones"):
        inner = SafetyController(robot, skeleton, path, settings, use_barriers=False)
        if name == "none":
            return inner
        law: SsmSettings | ZoneSettings = (
            (ssm or SsmSettings()) if name == "ssm" else (zones or ZoneSettings())
        )
        ctrl = SpeedScalingController(name, inner, skeleton, law)
        return ctrl
    raise ConfigError("controller", name, f"one of {', '.join(CONTROLLERS)}")


#: Speed [m/s] of the robot's closest point toward the person above which a contact counts as
#: caused by the robot (a person walking into a stopped or retreating robot does not).
ROBOT_CAUSED_SPEED = 0.05


def robot_toward_human(
    robot: RobotModel,
    q: FloatArray,
    qd: FloatArray,
    ra: FloatArray,
    rb: FloatArray,
    ha: FloatArray,
    hb: FloatArray,
    hvalid: NDArray[np.bool_],
    sep: Any,
) -> float:
    """Speed [m/s] of the robot's closest point toward the person's closest point."""
    from hrcsafe.geometry.capsules import closest_points_segment_segment

    i, j = sep.robot_capsule, sep.human_capsule
    pair = closest_points_segment_segment(ra[i], rb[i], ha[j], hb[j])
    n = np.asarray(pair.q - pair.p, dtype=float)  # robot -> human
    norm = float(np.linalg.norm(n))
    if norm < 1e-9:
        return float("inf")  # axes touch: count it as robot-caused (conservative)
    kin = robot.kinematics(q, qd)
    pts = kin.link_origin.copy()
    pts[i] = pair.p
    v = kin.point_velocities(pts)[i]
    return float(v @ n / norm)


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


def simulate(
    scenario: Scenario,
    controller: str = "cbf",
    preset: str = "default",
    *,
    perception: str | None = None,
    progress: ProgressFn | None = None,
) -> RunResult:
    """Run ``scenario`` in closed loop and score it.

    Parameters
    ----------
    scenario : Scenario
        What to run.
    controller : str
        ``cbf`` or ``none``.
    preset : str
        ``default`` or ``paper`` (the scenario's ``[controller]`` and ``[loop]`` override it).
    perception : str, optional
        ``ground_truth`` or ``cameras``; defaults to the scenario's ``tracking.mode``.
    progress : callable, optional
        Called as ``progress(t, duration)`` about every simulated 0.1 s.
    """
    cset = controller_settings(preset, scenario.controller)
    lset = loop_settings(preset, cset, scenario.loop)
    robot = RobotModel.load(scenario.robot.name, scenario.robot.capsule_file or None)
    skeleton = default_skeleton()
    path, q0 = build_path(scenario, robot)
    motion = build_human(scenario.human, skeleton, scenario.robot.base.inverse())
    ctrl = make_controller(
        controller,
        robot,
        skeleton,
        path,
        cset,
        scenario.ssm,
        scenario.zones,
    )
    percept: Perception = build_perception(
        perception or scenario.tracking.mode,
        motion,
        skeleton,
        robot,
        scenario,
        cset.ds,
    )
    sim = SimulatedRobot(q0, robot.q_lower, robot.q_upper, robot.qd_limit)

    dt = lset.sim_dt
    n_steps = round(scenario.duration_s / dt)
    every_ctrl = round(cset.period / dt)
    every_bridge = round(lset.bridge_period / dt)
    every_track = round(lset.tracker_period / dt) if lset.tracker_period > 0 else every_ctrl

    rr = robot.capsules.radius
    hr = skeleton.capsule_radius
    n_ctrl = n_steps // every_ctrl + 1
    nb = len(np.flatnonzero(robot.capsules.barrier))
    log_t = np.arange(n_steps, dtype=np.float64) * dt
    log_sep = np.full(n_steps, np.inf)
    log_q = np.empty((n_steps, robot.nv))
    log_qd = np.empty((n_steps, robot.nv))
    c_t = np.empty(n_ctrl)
    c_ee = np.empty((n_ctrl, 3))
    c_ref = np.empty((n_ctrl, 3))
    c_mode = np.empty(n_ctrl, dtype="<U8")
    c_dist = np.full((n_ctrl, nb), np.inf)
    c_pts = np.full((n_ctrl, nb, 3), np.nan)
    c_us = np.empty(n_ctrl)
    c_hum = np.full((n_ctrl, skeleton.n_joints, 3), np.nan)
    c_ca = np.empty((n_ctrl, robot.capsules.n, 3))
    c_cb = np.empty((n_ctrl, robot.capsules.n, 3))

    human_state = percept.observe(0.0, sim.q)
    task_time = float("nan")
    goal = path.reference(path.duration).position
    k_ctrl = 0
    closest_counts = np.zeros(robot.capsules.n, dtype=np.int64)
    wall0 = time.perf_counter()
    max_human_speed = 0.0
    robot_caused = 0
    k = 0
    while k < n_steps:
        t = k * dt
        if k % every_track == 0:
            human_state = percept.observe(t, sim.q)
        if k % every_ctrl == 0:
            js = sim.state()
            out = ctrl.step(t, js.q, js.qd, human_state)
            sim.command(out.qdd)
            kin = getattr(ctrl, "kinematics", None)
            c_t[k_ctrl] = t
            ref = ctrl.tracker.reference
            c_ref[k_ctrl] = ref.position
            c_mode[k_ctrl] = out.mode
            c_us[k_ctrl] = out.cycle_us
            if kin is not None:
                c_ee[k_ctrl] = kin.ee_position
                c_ca[k_ctrl] = kin.capsule_a
                c_cb[k_ctrl] = kin.capsule_b
            if out.rows is not None and out.rows.n:
                c_dist[k_ctrl, : out.rows.n] = out.rows.distance
                c_pts[k_ctrl, : out.rows.n] = out.rows.control_point
            if human_state.valid:
                c_hum[k_ctrl] = human_state.positions
            if np.isnan(task_time) and ctrl.tracker.done and kin is not None:
                if np.linalg.norm(kin.ee_position - goal) < GOAL_TOLERANCE:
                    task_time = t
            k_ctrl += 1
            if progress is not None and (k // every_ctrl) % max(1, int(0.1 / cset.period)) == 0:
                progress(t, scenario.duration_s)
        if k % every_bridge == 0:
            sim.bridge_tick()
        # nothing happens until the next tick: integrate the held command up to it in one call
        nxt = min(
            n_steps,
            (k // every_track + 1) * every_track,
            (k // every_ctrl + 1) * every_ctrl,
            (k // every_bridge + 1) * every_bridge,
        )
        sim.advance(nxt - k, dt, log_q[k:nxt], log_qd[k:nxt])
        k = nxt
    # score the whole run at once: the ground truth after each step, evaluated for all steps
    # in one call (never fed back into control)
    truth = percept.truth_many(log_t + dt)
    if truth is not None and n_steps:
        pos, valid = truth
        ra_all, rb_all = robot.capsules_at_many(log_q)
        hv_all = valid[:, skeleton.capsule_proximal] & valid[:, skeleton.capsule_distal]
        hv3 = hv_all[..., None]
        ha_all = np.where(hv3, pos[:, skeleton.capsule_proximal], 0.0)
        hb_all = np.where(hv3, pos[:, skeleton.capsule_distal], 0.0)
        d_all, ri, hj = min_capsule_distances(ra_all, rb_all, rr, ha_all, hb_all, hr, hv_all)
        log_sep[:] = d_all
        close = (ri >= 0) & (d_all < 0.3)
        np.add.at(closest_counts, ri[close], 1)
        for c in np.flatnonzero(d_all <= 0.0):
            sep = Separation(float(d_all[c]), int(ri[c]), int(hj[c]))
            speed_toward = robot_toward_human(
                robot,
                log_q[c],
                log_qd[c],
                ra_all[c],
                rb_all[c],
                ha_all[c],
                hb_all[c],
                hv_all[c],
                sep,
            )
            if speed_toward > ROBOT_CAUSED_SPEED:
                robot_caused += 1
        # human speed from consecutive true positions (1-ms differences of a smooth motion)
        both = valid[1:] & valid[:-1]
        if both.any():
            step = np.linalg.norm(pos[1:] - pos[:-1], axis=2)[both] / dt
            max_human_speed = max(max_human_speed, float(step.max()))
    wall = time.perf_counter() - wall0
    if progress is not None:
        progress(scenario.duration_s, scenario.duration_s)

    n_c = k_ctrl
    log = RunLog(
        t=log_t,
        q=log_q,
        qd=log_qd,
        separation=log_sep,
        ct=c_t[:n_c],
        ee=c_ee[:n_c],
        ee_ref=c_ref[:n_c],
        mode=c_mode[:n_c],
        link_distance=c_dist[:n_c],
        link_points=c_pts[:n_c],
        cycle_us=c_us[:n_c],
        human_positions=c_hum[:n_c],
        capsule_a=c_ca[:n_c],
        capsule_b=c_cb[:n_c],
        nominal_path=path.sample_positions(600),
        robot_capsule_names=robot.capsules.names,
        barrier_links=np.flatnonzero(robot.capsules.barrier),
    )
    done = not np.isnan(task_time)
    upto = c_t[:n_c] <= (task_time if done else np.inf)
    dev_max, dev_rms = path_deviation(c_ee[:n_c][upto], log.nominal_path)
    speed = np.max(np.abs(log_qd), axis=1)
    moving_phase = (log_t > 0.1) & (log_t < (task_time if done else np.inf))
    stopped = float(np.sum((speed < STOPPED_SPEED) & moving_phase) * dt)
    finite_sep = log_sep[np.isfinite(log_sep)]
    finite_bar = c_dist[:n_c][np.isfinite(c_dist[:n_c])]
    cyc = c_us[:n_c]
    summary: dict[str, Any] = {
        "scenario": scenario.name,
        "controller": controller,
        "preset": preset,
        "perception": percept.mode,
        "duration_s": scenario.duration_s,
        "ds_m": cset.ds,
        "min_separation_m": float(finite_sep.min()) if finite_sep.size else None,
        "min_barrier_distance_m": float(finite_bar.min()) if finite_bar.size else None,
        "contact_steps": int(np.sum(log_sep <= 0.0)),
        "robot_caused_contact_steps": robot_caused,
        "task_completed": bool(done),
        "task_time_s": float(task_time) if done else None,
        "nominal_task_time_s": float(path.duration),
        "path_deviation_max_m": dev_max,
        "path_deviation_rms_m": dev_rms,
        "qp_failures": int(np.sum(c_mode[:n_c] == "fallback")),
        "brake_steps": int(np.sum(c_mode[:n_c] == "brake")),
        "stopped_s": stopped,
        "cycle_us": {
            "median": float(np.median(cyc)) if cyc.size else None,
            "p99": float(np.percentile(cyc, 99)) if cyc.size else None,
        },
        "control_rate_hz": 1.0 / cset.period,
        "max_human_speed_mps": max_human_speed,
        "closest_link": robot.capsules.names[int(np.argmax(closest_counts))]
        if closest_counts.any()
        else None,
        "realtime_factor": scenario.duration_s / wall if wall > 0 else None,
    }
    summary.update(percept.summary())
    return RunResult(summary, log, cset, lset)
