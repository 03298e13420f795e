"""``hrcsafe bench``: how fast the safety cycle, the tracker and the simulator are.

:func:`run_bench` measures, in one run and after a warm-up, on the states of the ``demo``
scenario (``docs/performance.md`` explains every number and how it is taken):

``safety_cycle_us``
    One :meth:`~hrcsafe.runtime.filter.SafetyFilter.step` (kinematics, every link-human
    capsule distance, barrier rows, QP assembly and solve, fallback logic) on the inputs the
    controller saw in the demo run (``default`` preset: 500 Hz, ``hocbf``, closest points; one
    person, the UR5's 6 capsules).  Median, p99, worst, mean [us] over at least 20,000 cycles.
``qp_solve_us``, ``kinematics_us``
    The compiled floor of that cycle, on the same inputs: DAQP's native ``daqp.solve`` alone with
    preallocated arrays on the cycle's QPs, and the Pinocchio calls of
    :meth:`~hrcsafe.robot.model.RobotModel.kinematics` alone.  ``cycle_over_floor`` is the
    cycle's median over the sum of their medians.
``qp_path_us``
    Our QP stage alone (assembly, DAQP, the solution's checks and result objects).
``cvxpy_qp_us``, ``speedup_vs_cvxpy``
    The same QP as a CVXPY parametrised problem (parameters set, ``problem.solve()`` with
    CVXPY's default solver), as research code writes it; the speed-up is its median over the
    median of our *whole* cycle (``speedup_vs_cvxpy_qp``: over our QP stage).
``tracker_frame_us``
    One camera frame of the full 17-joint skeleton through
    :meth:`~hrcsafe.tracking.bank.TrackerBank.process_or_drop` (checks, calibration transform,
    gates, the LKFs and EKFs of every joint, re-ordering), on the demo's two simulated cameras.
``sim_realtime_factor``, ``sim_realtime_factor_500hz``
    Simulated seconds per wall-clock second of the demo with the camera tracking chain in the
    loop at the paper's rates (optimizer 25 Hz, bridge 125 Hz, fusion 25 Hz, two cameras at
    30 Hz), and with the optimizer (and the bridge) at 500 Hz: the median of 5 runs of the 6 s
    demo (after the earlier stages have warmed every kernel), wall clock of the loop and its
    scoring (the set-up, the camera calibration included, is not counted).
``scaling``
    ``safety_cycle_us`` for 1, 2, 4, 8 people and for 6 and 12 robot capsules, ``tracker_frame_us``
    for 1, 2, 4 cameras, the realtime factor with the optimizer at 25, 125, 500, 1000 Hz.
``memory``
    Peak traced memory of one demo run (``tracemalloc``) and the process's peak RSS.
``startup``
    Time to import the controller and the tracker in a fresh interpreter (compiled kernels
    loaded from numba's on-disk cache).

``quick=True`` shortens everything (2,000 cycles, short simulations) for tests.
"""

from __future__ import annotations

import dataclasses
import gc
import logging
import os
import platform
import subprocess
import sys
import tempfile
import time
import tomllib
import tracemalloc
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from dataclasses import dataclass
from importlib import resources
from pathlib import Path
from typing import Any

import daqp
import numpy as np
from numpy.typing import NDArray

from hrcsafe.control.limits import JointLimits
from hrcsafe.control.nominal import CartesianAcceleration, PathTracker
from hrcsafe.control.qp import QPProblem, assemble, cartesian_cost
from hrcsafe.control.solver import DaqpSolver
from hrcsafe.control.trajectory import CartesianPath
from hrcsafe.human.skeleton import Skeleton, default_skeleton
from hrcsafe.human.state import HumanState
from hrcsafe.robot.model import RobotModel
from hrcsafe.runtime.controllers import build_controller
from hrcsafe.runtime.filter import SafetyFilter
from hrcsafe.settings import ControllerSettings, controller_settings
from hrcsafe.tracking.frames import SkeletonFrame

FloatArray = NDArray[np.float64]
#: ``progress(stage, fraction)``: a short description of the current stage and the fraction
#: [0, 1] of the whole benchmark done.
ProgressFn = Callable[[str, float], None]

#: Top-level keys of :func:`run_bench`'s result.
BENCH_KEYS = (
    "quick",
    "machine",
    "safety_cycle_us",
    "qp_solve_us",
    "kinematics_us",
    "floor_us",
    "cycle_over_floor",
    "qp_path_us",
    "cvxpy_qp_us",
    "cvxpy_solver",
    "speedup_vs_cvxpy",
    "speedup_vs_cvxpy_qp",
    "tracker_frame_us",
    "sim_realtime_factor",
    "sim_realtime_factor_500hz",
    "scaling",
    "memory",
    "startup",
    "cold_start_s",
    "gc",
    "targets",
)
#: Keys of every timing statistic.
STAT_KEYS = ("median", "p99", "worst", "mean", "n")

#: People beyond the first stand further away from the robot [m] (base frame offsets).
_PERSON_OFFSETS = ((0.0, 0.0, 0.0), (0.5, 0.8, 0.0), (0.5, -0.8, 0.0), (1.0, 0.0, 0.0))
#: Extra cameras for the camera-count scaling (the first two are the demo's pair).
_EXTRA_CAMERAS = (
    {"id": "cam3", "eye": [2.8, -1.6, 1.4], "phase_s": 0.005},
    {"id": "cam4", "eye": [2.7, 1.8, 1.2], "phase_s": 0.021},
)


@dataclass(frozen=True)
class _Sizes:
    cycles: int  # timed cycles / solves / frames per measurement
    warmup: int  # untimed calls before
    cvxpy: int  # CVXPY solves
    demo_s: float  # simulated seconds of the demo runs
    scaling_cycles: int
    tracker_s: float  # simulated seconds of recorded camera frames
    sim_runs: int  # simulator runs per rate (the median is reported)


_FULL = _Sizes(cycles=20_000, warmup=1_000, cvxpy=20_000, demo_s=6.0, scaling_cycles=20_000,
               tracker_s=6.0, sim_runs=5)  # fmt: skip
_QUICK = _Sizes(cycles=2_000, warmup=200, cvxpy=200, demo_s=1.0, scaling_cycles=600,
                tracker_s=1.5, sim_runs=1)  # fmt: skip


def stats(samples_us: FloatArray) -> dict[str, float]:
    """``median``, ``p99``, ``worst``, ``mean`` [us] and the count ``n`` of timing samples."""
    s = np.asarray(samples_us, dtype=float)
    return {
        "median": float(np.median(s)),
        "p99": float(np.percentile(s, 99)),
        "worst": float(np.max(s)),
        "mean": float(np.mean(s)),
        "n": int(s.size),
    }


@contextmanager
def _quiet() -> Iterator[None]:
    """Silence the package's log output (fallback warnings of the replayed cycles)."""
    logger = logging.getLogger("hrcsafe")
    level = logger.level
    logger.setLevel(logging.ERROR)
    try:
        yield
    finally:
        logger.setLevel(level)


@contextmanager
def _frozen_heap() -> Iterator[dict[str, int]]:
    """Collect, then move every live object out of the collector's generations
    (:func:`gc.freeze`) for a timed loop, as a real-time loop should after its set-up: the
    young-generation collections stay short.  Yields the collections counted during the loop."""
    gc.collect()
    gc.freeze()
    before = [g["collections"] for g in gc.get_stats()]
    counts: dict[str, int] = {}
    try:
        yield counts
    finally:
        after = [g["collections"] for g in gc.get_stats()]
        counts.update(
            {f"gen{k}": a - b for k, (a, b) in enumerate(zip(after, before, strict=True))}
        )
        gc.unfreeze()


# ------------------------------------------------------------------------ the demo's inputs


@dataclass(frozen=True, eq=False)
class _Demo:
    robot: RobotModel
    skeleton: Skeleton
    path: CartesianPath
    settings: ControllerSettings
    inputs: list[tuple[float, FloatArray, FloatArray, HumanState]]
    realtime_factor: float


def _demo_inputs(duration_s: float, robot_name: str = "ur5") -> _Demo:
    """Run the demo (ground truth, ``default`` preset) and rebuild what its controller saw at
    every cycle: ``(t, q, qd, human)`` (the joint state before each control step, and the
    ground-truth human state at ``t``)."""
    from hrcsafe.sim.humans import build_human
    from hrcsafe.sim.loop import build_path, simulate
    from hrcsafe.sim.scenario import load_scenario

    sc = load_scenario("demo").with_changes(duration_s=duration_s)
    result = simulate(sc, "cbf", "default")
    log = result.log
    robot = RobotModel.load(robot_name)
    skeleton = default_skeleton()
    path, q0 = build_path(sc, robot)
    motion = build_human(sc.human, skeleton, sc.robot.base.inverse())
    dt = result.loop_settings.sim_dt
    inputs = []
    for t in log.ct:
        k = round(float(t) / dt)
        q = log.q[k - 1].copy() if k else q0.copy()
        qd = log.qd[k - 1].copy() if k else np.zeros(robot.nv)
        inputs.append((float(t), q, qd, motion.state(float(t))))
    rtf = float(result.summary["realtime_factor"] or 0.0)
    return _Demo(robot, skeleton, path, result.controller_settings, inputs, rtf)


def _stack_people(h: HumanState, n: int) -> HumanState:
    """``n`` people: the demo's person and copies of it further away (stacked joints)."""
    if n == 1:
        return h
    offs = [np.asarray(_PERSON_OFFSETS[k % len(_PERSON_OFFSETS)]) * (1 + k // 4) for k in range(n)]
    cat = np.concatenate
    return HumanState(
        h.stamp,
        h.valid,
        cat([h.positions + o for o in offs]),
        cat([h.velocities] * n),
        cat([h.accelerations] * n),
        cat([h.quaternions] * n),
        cat([h.omega] * n),
        cat([h.alpha] * n),
        cat([h.joint_valid] * n),
    )


def _split_capsules_robot(name: str = "ur5") -> RobotModel:
    """The robot with every capsule split in two halves along its axis (twice the capsules)."""
    spec = tomllib.loads(resources.files("hrcsafe.robot").joinpath(f"data/{name}.toml").read_text())
    lines = [f'end_effector_frame = "{spec["end_effector_frame"]}"']
    for c in spec["capsules"]:
        a, b = np.asarray(c["a"], dtype=float), np.asarray(c["b"], dtype=float)
        mid = 0.5 * (a + b)
        for part, (p, q) in (("a", (a, mid)), ("b", (mid, b))):
            lines += [
                "[[capsules]]",
                f'name = "{c["name"]}_{part}"',
                f'joint = "{c["joint"]}"',
                f"a = [{', '.join(repr(float(v)) for v in p)}]",
                f"b = [{', '.join(repr(float(v)) for v in q)}]",
                f"radius = {float(c['radius'])!r}",
                f"barrier = {'true' if c.get('barrier', True) else 'false'}",
            ]
    with tempfile.TemporaryDirectory() as tmp:
        path = Path(tmp) / f"{name}_split.toml"
        path.write_text("\n".join(lines) + "\n")
        return RobotModel.load(name, path)


# ------------------------------------------------------------------------ timing loops


def _time_cycles(
    make: Callable[[], tuple[SafetyFilter, PathTracker]],
    inputs: list[tuple[float, FloatArray, FloatArray, HumanState]],
    n: int,
    warmup: int,
) -> tuple[FloatArray, dict[str, int]]:
    """Time ``step`` on the inputs in order, a fresh filter and path tracker per pass, until
    ``n`` timed cycles after ``warmup`` untimed ones."""
    clock = time.perf_counter_ns
    samples = np.empty(n + warmup, dtype=np.int64)
    k = 0
    with _frozen_heap() as collections:
        while k < n + warmup:
            filt, tracker = make()
            step = filt.step
            for t, q, qd, h in inputs:
                t0 = clock()
                step(t, q, qd, h, tracker)
                samples[k] = clock() - t0
                k += 1
                if k == n + warmup:
                    break
    return samples[warmup:] / 1e3, collections


def _cycle_records(
    demo: _Demo,
) -> list[tuple[FloatArray, FloatArray, FloatArray, QPProblem]]:
    """``(J, xdd_des, drift, problem)`` of every cycle of one pass (for the QP measurements)."""
    filt, tracker = _make_filter(demo)
    out = []
    for t, q, qd, h in demo.inputs:
        o = filt.step(t, q, qd, h, tracker)
        kin = o.kinematics
        if kin is None or o.problem is None or not isinstance(o.nominal, CartesianAcceleration):
            raise RuntimeError(f"the demo's cycle at t={t} s solved no Cartesian QP")
        out.append((kin.ee_jacobian, o.nominal.xdd, kin.ee_drift, o.problem))
    return out


def _make_filter(demo: _Demo, robot: RobotModel | None = None) -> tuple[SafetyFilter, PathTracker]:
    """The demo's barrier filter (``cbf``) and a fresh path tracker."""
    r = robot or demo.robot
    filt, _ = build_controller("cbf", r, demo.skeleton, demo.settings, path_speed=demo.path.speed)
    return filt, PathTracker(demo.path, demo.settings)


def _time_daqp(problems: list[QPProblem], n: int, warmup: int) -> FloatArray:
    """DAQP's native call alone on the cycle's QPs, bounds packed beforehand."""
    packed = []
    for p in problems:
        bu = np.concatenate([p.ub, p.upper])
        bl = np.concatenate([p.lb, np.full(p.m, -1e30)])
        packed.append((p.H, p.f, p.A if p.m else np.zeros((0, p.n)), bu, bl))
    sense = np.zeros(max(len(b[3]) for b in packed), dtype=np.int32)
    senses = {len(b[3]): sense[: len(b[3])] for b in packed}
    clock = time.perf_counter_ns
    samples = np.empty(n + warmup, dtype=np.int64)
    solve = daqp.solve
    with _frozen_heap():
        for k in range(n + warmup):
            H, f, A, bu, bl = packed[k % len(packed)]
            s = senses[len(bu)]
            t0 = clock()
            solve(H, f, A, bu, bl, s)
            samples[k] = clock() - t0
    return samples[warmup:] / 1e3


def _time_qp_path(
    records: list[tuple[FloatArray, FloatArray, FloatArray, QPProblem]],
    demo: _Demo,
    n: int,
    warmup: int,
) -> FloatArray:
    """Our QP stage: the cost, the limits' bounds, :func:`assemble` and
    :meth:`DaqpSolver.solve` (checks included)."""
    s = demo.settings
    solver = DaqpSolver()
    r = demo.robot
    limits = (JointLimits(s.alpha, np.minimum(s.beta, r.qd_limit), r.q_lower, r.q_upper),)
    dt = s.qp_dt
    qs = [q for _, q, _, _ in demo.inputs]
    qds = [qd for _, _, qd, _ in demo.inputs]
    clock = time.perf_counter_ns
    samples = np.empty(n + warmup, dtype=np.int64)
    with _frozen_heap():
        for k in range(n + warmup):
            i = k % len(records)
            J, xdd, drift, p = records[i]
            t0 = clock()
            H, f = cartesian_cost(J, xdd, drift, s.damping)
            bounds = [lim.bounds(qs[i], qds[i], dt) for lim in limits]
            solver.solve(assemble(H, f, bounds, [(p.A, p.upper, p.row_names)]))
            samples[k] = clock() - t0
    return samples[warmup:] / 1e3


def _time_kinematics(demo: _Demo, n: int, warmup: int) -> FloatArray:
    """The Pinocchio calls of :meth:`RobotModel.kinematics` alone."""
    robot = demo.robot
    clock = time.perf_counter_ns
    samples = np.empty(n + warmup, dtype=np.int64)
    qs = [(q, qd) for _, q, qd, _ in demo.inputs]
    call = robot.pinocchio_kinematics
    with _frozen_heap():
        for k in range(n + warmup):
            q, qd = qs[k % len(qs)]
            t0 = clock()
            call(q, qd)
            samples[k] = clock() - t0
    return samples[warmup:] / 1e3


def _time_cvxpy(
    records: list[tuple[FloatArray, FloatArray, FloatArray, QPProblem]],
    damping: float,
    n: int,
) -> tuple[FloatArray, str, float]:
    r"""The reference: the QP of eq. 17 as a CVXPY parametrised problem (DPP), default solver.

    A parametrised problem has fixed dimensions, and the number of rows varies (body-part rows
    come and go): every record's rows are padded to the largest count with rows that always
    hold (:math:`0 \le 1`).

    Returns the times [us], the solver's name and the largest difference to DAQP's solution.
    """
    import cvxpy as cp

    J0, _, _, p0 = records[0]
    nv, m = p0.n, max(r[3].m for r in records)
    x = cp.Variable(nv)
    J = cp.Parameter((J0.shape[0], nv))
    b = cp.Parameter(J0.shape[0])
    lb = cp.Parameter(nv)
    ub = cp.Parameter(nv)
    constraints = [x >= lb, x <= ub]
    A = cp.Parameter((m, nv)) if m else None
    upper = cp.Parameter(m) if m else None
    if A is not None and upper is not None:
        constraints.append(A @ x <= upper)
    cost = cp.sum_squares(J @ x - b) + damping * cp.sum_squares(x)
    problem = cp.Problem(cp.Minimize(cost), constraints)
    solver = DaqpSolver()
    samples = np.empty(n, dtype=np.int64)
    clock = time.perf_counter_ns
    worst_diff = 0.0
    name = ""
    warm = min(20, len(records))
    for k in range(n + warm):
        Jv, xdd, drift, p = records[k % len(records)]
        t0 = clock()
        J.value = Jv
        b.value = xdd - drift
        lb.value = p.lb
        ub.value = p.ub
        if A is not None and upper is not None:
            A.value = np.vstack([p.A, np.zeros((m - p.m, nv))])
            upper.value = np.concatenate([p.upper, np.ones(m - p.m)])
        problem.solve()
        t1 = clock()
        if k >= warm:
            samples[k - warm] = t1 - t0
        if k < len(records) and x.value is not None:
            ref = solver.solve(p)
            if ref.ok:
                worst_diff = max(worst_diff, float(np.max(np.abs(x.value - ref.x))))
        name = problem.solver_stats.solver_name if problem.solver_stats else ""
    return samples / 1e3, name, worst_diff


# ------------------------------------------------------------------------ tracker


def _camera_frames(n_cameras: int, duration_s: float) -> tuple[Any, list[SkeletonFrame]]:
    """The demo's tracking chain with ``n_cameras`` simulated cameras (after its set-up) and the
    frames they deliver over ``duration_s``, in arrival order."""
    from hrcsafe.sim.humans import build_human
    from hrcsafe.sim.loop import build_path
    from hrcsafe.sim.perception import CameraPerception
    from hrcsafe.sim.scenario import load_scenario

    cams: list[dict[str, Any]] = [{"id": "main"}, {"id": "secondary"}, *_EXTRA_CAMERAS]
    tracking = {"mode": "cameras", "cameras": cams[:n_cameras]}
    sc = load_scenario("demo").with_changes(tracking=tracking)
    robot = RobotModel.load(sc.robot.name)
    skeleton = default_skeleton()
    _, q0 = build_path(sc, robot)
    cset = controller_settings("paper", sc.controller)
    motion = build_human(sc.human, skeleton, sc.robot.base.inverse())
    chain = CameraPerception(motion, skeleton, robot, sc, cset.ds)
    chain.update(0.0, q0)  # places the robot (the cameras' occlusion test) at its start pose
    frames: list[SkeletonFrame] = []
    for k in range(1, round((duration_s + chain.setup.spec.warmup_s) / 0.01) + 1):
        arrived: list[SkeletonFrame] = []
        for cam in chain.cameras:
            arrived.extend(cam.poll(0.01 * k))
        arrived.sort(key=lambda f: f.arrival)
        frames.extend(arrived)
    return chain.estimator.bank, frames


def _frame_stream(frames: list[SkeletonFrame], n: int) -> Iterator[SkeletonFrame]:
    """``n`` frames: the recording forwards, then backwards in time (a time-reversed motion is a
    motion too), and so on, with stamps that keep increasing."""
    t0 = min(f.stamp for f in frames)
    t1 = max(f.stamp for f in frames)
    span = t1 - t0 + 0.05
    k = 0
    p = 0
    while True:
        seq = frames if p % 2 == 0 else frames[::-1]
        for f in seq:
            stamp = f.stamp - t0 if p % 2 == 0 else t1 - f.stamp
            yield dataclasses.replace(f, stamp=stamp + p * span, arrival=float("nan"))
            k += 1
            if k == n:
                return
        p += 1


def _time_tracker(bank: Any, frames: list[SkeletonFrame], n: int, warmup: int) -> FloatArray:
    stream = list(_frame_stream(frames, n + warmup))
    bank.reset()
    clock = time.perf_counter_ns
    samples = np.empty(len(stream), dtype=np.int64)
    process = bank.process_or_drop
    with _frozen_heap():
        for k, f in enumerate(stream):
            t0 = clock()
            process(f)
            samples[k] = clock() - t0
    return samples[warmup:] / 1e3


# ------------------------------------------------------------------------ simulator


def _sim_rtf(duration_s: float, rate_hz: float | None, runs: int = 1) -> float:
    """Realtime factor of the demo with cameras at the paper's rates, the optimizer at
    ``rate_hz`` (the bridge not slower than the optimizer): the median of ``runs`` runs."""
    from hrcsafe.sim.loop import simulate
    from hrcsafe.sim.scenario import load_scenario

    sc = load_scenario("demo").with_changes(duration_s=duration_s)
    if rate_hz is not None:
        period = 1.0 / rate_hz
        sc = sc.with_changes(
            controller={**sc.controller, "period": period},
            loop={**sc.loop, "bridge_period": min(0.008, period)},
        )
    factors = [
        float(simulate(sc, "cbf", "paper", perception="cameras").summary["realtime_factor"] or 0)
        for _ in range(runs)
    ]
    return float(np.median(factors))


def _peak_memory(duration_s: float) -> dict[str, float]:
    """Peak memory [MB] traced by ``tracemalloc`` during one demo run (cameras, paper rates),
    and the process's peak resident set size."""
    from hrcsafe.sim.loop import simulate
    from hrcsafe.sim.scenario import load_scenario

    sc = load_scenario("demo").with_changes(duration_s=duration_s)
    gc.collect()
    tracemalloc.start()
    try:
        simulate(sc, "cbf", "paper", perception="cameras")
        _, peak = tracemalloc.get_traced_memory()
    finally:
        tracemalloc.stop()
    try:
        import resource

        rss = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss  # KiB (bytes on macOS)
        rss_mb = rss / 1024 / (1024 if sys.platform == "darwin" else 1)
    except ImportError:  # not on Windows
        rss_mb = float("nan")
    return {
        "demo_run_peak_traced_mb": peak / 1e6,
        "demo_run_s": duration_s,
        "process_peak_rss_mb": rss_mb,
    }


def _startup() -> dict[str, float]:
    """Import time [s] of the controller and the tracker in a fresh interpreter (the kernels
    come from numba's on-disk cache; the first import after an install compiles them)."""
    code = (
        "import time; t = time.perf_counter(); import numpy, pinocchio, numba;"
        "t1 = time.perf_counter(); import hrcsafe.runtime;"
        "t2 = time.perf_counter(); print(t1 - t, t2 - t1)"
    )
    env = dict(os.environ)
    try:
        out = subprocess.run(
            [sys.executable, "-c", code],
            capture_output=True,
            text=True,
            timeout=600,
            env=env,
            check=True,
        ).stdout.split()
        deps, pkg = float(out[0]), float(out[1])
    except (subprocess.SubprocessError, ValueError, IndexError):
        return {"import_dependencies_s": float("nan"), "import_hrcsafe_kernels_s": float("nan")}
    return {"import_dependencies_s": deps, "import_hrcsafe_kernels_s": pkg}


def _first_demo(cold: bool) -> float:
    """Wall time [s] of ``hrcsafe demo`` (cameras, its report written) in a fresh process:
    with an empty kernel cache (``cold``: every kernel compiled, what the first run pays where
    the wheel's compiled kernels do not fit) or with the cache the package already has (what
    the first run after ``pip install .`` pays: the wheel carries its kernels)."""
    env = dict(os.environ)
    with tempfile.TemporaryDirectory(prefix="hrcsafe-bench-") as tmp:
        if cold:
            env["NUMBA_CACHE_DIR"] = os.path.join(tmp, "kernels")
        cmd = [
            sys.executable,
            "-m",
            "hrcsafe",
            "demo",
            "--quiet",
            "--out",
            os.path.join(tmp, "demo"),
        ]
        t0 = time.perf_counter()
        try:
            subprocess.run(cmd, capture_output=True, timeout=900, env=env, check=True)
        except subprocess.SubprocessError:
            return float("nan")
        return time.perf_counter() - t0


# ------------------------------------------------------------------------ the benchmark


def run_bench(quick: bool = False, progress: ProgressFn | None = None) -> dict[str, Any]:
    """Run the benchmark (module docstring); returns a JSON-ready dict with :data:`BENCH_KEYS`.

    Parameters
    ----------
    quick : bool
        2,000 cycles and short simulations instead of 20,000 cycles and the full demo (for
        tests; the numbers are then less stable).
    progress : callable, optional
        Called as ``progress(stage, fraction)`` when a stage starts.
    """
    sz = _QUICK if quick else _FULL
    stages = 11 if quick else 12
    done = [0]

    def stage(name: str) -> None:
        if progress is not None:
            progress(name, done[0] / stages)
        done[0] += 1

    res: dict[str, Any] = {"quick": quick}
    res["machine"] = {
        "python": platform.python_version(),
        "numpy": np.__version__,
        "cpus": os.cpu_count(),
        "platform": platform.platform(),
    }
    with _quiet():
        stage("demo run (recording the controller's inputs)")
        demo = _demo_inputs(sz.demo_s)

        def make() -> tuple[SafetyFilter, PathTracker]:
            return _make_filter(demo)

        stage("safety cycle")
        cycle, collections = _time_cycles(make, demo.inputs, sz.cycles, sz.warmup)
        res["safety_cycle_us"] = stats(cycle)
        res["gc"] = {"frozen_before_timing": True, "collections_during_cycles": collections}

        stage("compiled floor: DAQP and Pinocchio alone")
        records = _cycle_records(demo)
        problems = [r[3] for r in records]
        res["qp_solve_us"] = stats(_time_daqp(problems, sz.cycles, sz.warmup))
        res["kinematics_us"] = stats(_time_kinematics(demo, sz.cycles, sz.warmup))
        floor = res["qp_solve_us"]["median"] + res["kinematics_us"]["median"]
        res["floor_us"] = floor
        res["cycle_over_floor"] = res["safety_cycle_us"]["median"] / floor
        res["qp_path_us"] = stats(_time_qp_path(records, demo, sz.cycles, sz.warmup))

        stage("CVXPY reference")
        try:
            import cvxpy  # noqa: F401  (optional: the reference only)
        except ImportError:
            res["cvxpy_qp_us"] = None
            res["cvxpy_solver"] = (
                "cvxpy not installed: pip install 'hrcsafe[bench]' for the CVXPY comparison"
            )
            res["speedup_vs_cvxpy"] = None
            res["speedup_vs_cvxpy_qp"] = None
        else:
            cvx, solver_name, diff = _time_cvxpy(records, demo.settings.damping, sz.cvxpy)
            cvx_stats = {**stats(cvx), "max_abs_diff_to_daqp": diff}
            res["cvxpy_qp_us"] = cvx_stats
            res["cvxpy_solver"] = solver_name
            res["speedup_vs_cvxpy"] = cvx_stats["median"] / res["safety_cycle_us"]["median"]
            res["speedup_vs_cvxpy_qp"] = cvx_stats["median"] / res["qp_path_us"]["median"]

        stage("scaling: people and robot capsules")
        people: dict[str, Any] = {}
        for n in (1, 2, 4, 8):
            if n == 1:
                people["1"] = res["safety_cycle_us"]
                continue
            stacked = [(t, q, qd, _stack_people(h, n)) for t, q, qd, h in demo.inputs]
            people[str(n)] = stats(_time_cycles(make, stacked, sz.scaling_cycles, sz.warmup)[0])
        split = _split_capsules_robot(demo.robot.name)

        def make12() -> tuple[SafetyFilter, PathTracker]:
            return _make_filter(demo, split)

        capsules = {
            str(demo.robot.capsules.n): res["safety_cycle_us"],
            str(split.capsules.n): stats(
                _time_cycles(make12, demo.inputs, sz.scaling_cycles, sz.warmup)[0]
            ),
        }

        stage("tracker")
        cameras: dict[str, Any] = {}
        for n in (1, 2, 4):
            bank, frames = _camera_frames(n, sz.tracker_s)
            n_frames = sz.cycles if n == 2 else sz.scaling_cycles
            cameras[str(n)] = {
                **stats(_time_tracker(bank, frames, n_frames, sz.warmup)),
                "frames_per_s": len(frames) / (sz.tracker_s + 0.5),
            }
        res["tracker_frame_us"] = cameras["2"]

        rates: dict[str, float] = {}
        for hz in (25, 125, 500, 1000):
            stage(f"simulator, optimizer at {hz} Hz")
            rates[str(hz)] = _sim_rtf(sz.demo_s, None if hz == 25 else float(hz), sz.sim_runs)
        res["sim_realtime_factor"] = rates["25"]
        res["sim_realtime_factor_500hz"] = rates["500"]
        res["scaling"] = {
            "safety_cycle_us_by_people": people,
            "safety_cycle_us_by_robot_capsules": capsules,
            "tracker_frame_us_by_cameras": cameras,
            "sim_realtime_factor_by_optimizer_hz": rates,
        }

        stage("memory and start-up")
        res["memory"] = _peak_memory(sz.demo_s)
        res["startup"] = _startup()
        if quick:
            res["cold_start_s"] = None  # a minute of compiling: the full benchmark only
        else:
            stage("the first hrcsafe demo: an empty kernel cache")
            res["cold_start_s"] = _first_demo(cold=True)
            res["startup"]["warm_demo_s"] = _first_demo(cold=False)
    res["targets"] = _targets(res)
    if progress is not None:
        progress("done", 1.0)
    return res


def _targets(r: dict[str, Any]) -> dict[str, dict[str, Any]]:
    """The issue's targets, each with its measured value and whether it is met."""
    c = r["safety_cycle_us"]
    people = r["scaling"]["safety_cycle_us_by_people"]
    cams = r["scaling"]["tracker_frame_us_by_cameras"]
    # at most linear growth: n times the people (cameras) cost at most n times as much
    p_growth = people["8"]["median"] <= 8.0 * people["1"]["median"]
    c_growth = cams["4"]["median"] <= 4.0 * cams["1"]["median"]
    checks = {
        "safety_cycle_median_le_100us": (c["median"], c["median"] <= 100.0),
        "safety_cycle_p99_le_250us": (c["p99"], c["p99"] <= 250.0),
        "safety_cycle_worst_le_2000us": (c["worst"], c["worst"] <= 2000.0),
        "cycle_le_10x_floor": (r["cycle_over_floor"], r["cycle_over_floor"] <= 10.0),
        "speedup_vs_cvxpy_ge_10": (
            r["speedup_vs_cvxpy"] or float("nan"),
            (r["speedup_vs_cvxpy"] or 0.0) >= 10.0,
        ),
        "tracker_frame_median_le_60us": (
            r["tracker_frame_us"]["median"],
            r["tracker_frame_us"]["median"] <= 60.0,
        ),
        "sim_realtime_factor_ge_50": (r["sim_realtime_factor"], r["sim_realtime_factor"] >= 50),
        "sim_realtime_factor_500hz_ge_8": (
            r["sim_realtime_factor_500hz"],
            r["sim_realtime_factor_500hz"] >= 8,
        ),
        "people_cost_at_most_linear": (people["8"]["median"] / people["1"]["median"], p_growth),
        "camera_cost_at_most_linear": (cams["4"]["median"] / cams["1"]["median"], c_growth),
    }
    cold = r.get("cold_start_s")
    if cold is not None:
        checks["cold_start_le_20s"] = (cold, cold <= 20.0)
    return {k: {"value": float(v), "met": bool(ok)} for k, (v, ok) in checks.items()}


def _fmt_speedup(v: float | None) -> str:
    return "n/a" if v is None else f"{v:.1f} x"


# ------------------------------------------------------------------------ terminal form


def format_table(result: dict[str, Any]) -> str:
    """The result of :func:`run_bench` as a plain-text table."""

    def row(name: str, s: dict[str, Any]) -> str:
        return (
            f"  {name:<34} {s['median']:>10.1f} {s['p99']:>10.1f} {s['worst']:>10.1f} {s['n']:>8d}"
        )

    head = f"  {'[us]':<34} {'median':>10} {'p99':>10} {'worst':>10} {'n':>8}"
    r = result
    lines = [f"hrcsafe bench{' (quick)' if r['quick'] else ''}", "", head]
    lines.append(row("safety cycle (1 person, 6 capsules)", r["safety_cycle_us"]))
    lines.append(row("  DAQP native solve alone", r["qp_solve_us"]))
    lines.append(row("  Pinocchio calls alone", r["kinematics_us"]))
    lines.append(row("  our QP stage (assembly+solve)", r["qp_path_us"]))
    if r["cvxpy_qp_us"] is not None:
        lines.append(row(f"CVXPY reference QP ({r['cvxpy_solver']})", r["cvxpy_qp_us"]))
    lines.append(row("tracker frame (17 joints, 2 cameras)", r["tracker_frame_us"]))
    sc = r["scaling"]
    for n, s in sc["safety_cycle_us_by_people"].items():
        lines.append(row(f"safety cycle, {n} people", s))
    for n, s in sc["safety_cycle_us_by_robot_capsules"].items():
        lines.append(row(f"safety cycle, {n} robot capsules", s))
    for n, s in sc["tracker_frame_us_by_cameras"].items():
        lines.append(row(f"tracker frame, {n} cameras", s))
    lines += [
        "",
        f"  cycle / floor (DAQP + Pinocchio)   {r['cycle_over_floor']:.1f} x"
        f"  (floor {r['floor_us']:.1f} us)",
        f"  speed-up vs CVXPY                  {_fmt_speedup(r['speedup_vs_cvxpy'])} (whole"
        f" cycle), {_fmt_speedup(r['speedup_vs_cvxpy_qp'])} (QP stage)",
        f"  sim realtime factor, paper rates   {r['sim_realtime_factor']:.1f}",
        f"  sim realtime factor, 500 Hz        {r['sim_realtime_factor_500hz']:.1f}",
    ]
    for hz, v in sc["sim_realtime_factor_by_optimizer_hz"].items():
        lines.append(f"    optimizer at {hz:>4} Hz            {v:.1f}")
    m, st = r["memory"], r["startup"]
    lines += [
        f"  peak memory of a demo run          {m['demo_run_peak_traced_mb']:.1f} MB traced,"
        f" {m['process_peak_rss_mb']:.0f} MB process RSS",
        f"  start-up (fresh interpreter)       {st['import_dependencies_s']:.2f} s dependencies"
        f" + {st['import_hrcsafe_kernels_s']:.2f} s hrcsafe (cached kernels)",
        "  first hrcsafe demo, empty cache    "
        + ("not measured (--quick)" if r["cold_start_s"] is None else f"{r['cold_start_s']:.1f} s")
        + (f" (cached: {st['warm_demo_s']:.1f} s)" if "warm_demo_s" in st else ""),
        f"  GC collections during the cycles   {r['gc']['collections_during_cycles']}",
        "",
        "  targets:",
    ]
    for name, t in r["targets"].items():
        lines.append(f"    {'ok  ' if t['met'] else 'MISS'} {name:<36} {t['value']:.1f}")
    return "\n".join(lines)
