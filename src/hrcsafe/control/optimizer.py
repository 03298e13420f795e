"""The Safety Optimizer (paper Sections 5.5 and 6.5): barriers + QP + fallback, once per cycle.

One :meth:`SafetyController.step` is the whole safety cycle: robot kinematics, the nominal
acceleration (eq. 21), the barrier rows of every link (eqs. 8-16), the QP of eq. 17 and its
solution, and the fallback when there is none.  Three ways out of a cycle:

``qp``
    The QP had a solution; it is the command.
``fallback``
    The QP had no solution (or a barrier row could not be formed): the commanded velocity is
    scaled by ``fallback_factor`` per ``fallback_period`` (the paper: 20 % per 0.04 s; the
    time-equivalent factor at other rates) until the robot stops.  Normal operation resumes as
    soon as a QP is feasible again.
``brake``
    The human state is invalid (tracker timeout, non-finite values): the robot brakes to a stop
    at its deceleration limit.  A safety controller never keeps going on bad data.

The controller never sees ground truth: it acts on the :class:`HumanState` it is given (one
person, or several stacked: see :mod:`hrcsafe.control.barriers`).

Speed (``docs/performance.md``): a cycle is two Pinocchio calls, four compiled kernels
(kinematics, PD law, barrier rows, QP terms), DAQP's native solve and one more kernel for the
solution's checks; it allocates only the arrays of the results it returns.
"""

from __future__ import annotations

import logging
import time
from typing import Literal, NamedTuple, Protocol

import numpy as np
from numpy.typing import NDArray

from hrcsafe.control._kernels import human_is_finite
from hrcsafe.control.barriers import BarrierBuilder, BarrierRows
from hrcsafe.control.nominal import NominalTracker
from hrcsafe.control.qp import QPProblem, assemble_cycle
from hrcsafe.control.solver import QPSolution, make_solver
from hrcsafe.control.trajectory import CartesianPath
from hrcsafe.human.skeleton import Skeleton
from hrcsafe.human.state import HumanState
from hrcsafe.robot.model import RobotKinematics, RobotModel
from hrcsafe.settings import ControllerSettings

FloatArray = NDArray[np.float64]
Mode = Literal["qp", "fallback", "brake"]

log = logging.getLogger("hrcsafe.control")


class ControlOutput(NamedTuple):
    """What one safety cycle commands and why.

    Attributes
    ----------
    qdd : FloatArray, shape (nv,)
        Commanded joint accelerations [rad/s^2], held until the next cycle. Always finite.
    mode : {"qp", "fallback", "brake"}
        Which branch produced it (see the module docstring).
    reason : str
        Why a fallback or brake happened ("" in ``qp`` mode).
    xdd_des : FloatArray, shape (6,)
        The nominal acceleration of eq. 21.
    rows : BarrierRows or None
        The barrier rows of this cycle (``None`` when the human state was unusable).
    problem : QPProblem or None
        The QP that was solved.
    solution : QPSolution or None
        Its solution.
    cycle_us : float
        Compute time of the whole cycle [us].
    """

    qdd: FloatArray
    mode: Mode
    reason: str
    xdd_des: FloatArray
    rows: BarrierRows | None
    problem: QPProblem | None
    solution: QPSolution | None
    cycle_us: float


class Controller(Protocol):
    """What the loop needs of a controller (barrier, speed-and-separation, nominal...)."""

    name: str
    tracker: NominalTracker
    settings: ControllerSettings

    def step(self, t: float, q: FloatArray, qd: FloatArray, human: HumanState) -> ControlOutput:
        """One control cycle at time ``t`` [s] for joint state ``(q, qd)``."""
        ...


class SafetyController:
    """The barrier-function safety filter around a nominal path tracker.

    Parameters
    ----------
    robot : RobotModel
        The arm and its capsules.
    skeleton : Skeleton
        The human model.
    path : CartesianPath
        The nominal end-effector path.
    settings : ControllerSettings
        Controller settings (a preset plus overrides).
    use_barriers : bool
        ``False`` gives the nominal controller alone (same QP without barrier rows): the
        ``none`` controller.
    solver : str
        ``"daqp"`` or ``"qpsolvers:<backend>"``.
    """

    def __init__(
        self,
        robot: RobotModel,
        skeleton: Skeleton,
        path: CartesianPath,
        settings: ControllerSettings,
        *,
        use_barriers: bool = True,
        solver: str = "daqp",
    ) -> None:
        self.robot = robot
        self.settings = settings
        self.tracker = NominalTracker(path, settings)
        self.barriers = BarrierBuilder(robot, skeleton, settings)
        self.use_barriers = use_barriers
        self.name = "cbf" if use_barriers else "none"
        self.solver = make_solver(solver)
        self._row_names = tuple(f"barrier:{robot.capsules.names[i]}" for i in self.barriers.links)
        self._no_rows = np.zeros((0, robot.nv))
        self._no_upper = np.zeros(0)
        self.fallback_steps = 0
        self.brake_steps = 0
        self._last_mode = "qp"
        #: factor [0, 1] on the reference's progress rate, set by speed-scaling wrappers (SSM)
        self.speed_scale = 1.0
        self.kinematics: RobotKinematics | None = None

    # ------------------------------------------------------------------ braking laws
    def _fallback(self, qd: FloatArray) -> FloatArray:
        """Scale the velocity by 0.8^(T/0.04) over one period T, capped at the decel limit."""
        s = self.settings
        T = s.period
        if float(np.max(np.abs(qd))) < s.stop_speed:
            qdd = -qd / T
        else:
            qdd = (s.fallback_step_factor - 1.0) * qd / T
        return np.clip(qdd, -s.max_deceleration, s.max_deceleration)

    def _brake(self, qd: FloatArray) -> FloatArray:
        """Brake to a stop at the deceleration limit (without overshooting zero)."""
        s = self.settings
        return np.clip(-qd / s.period, -s.max_deceleration, s.max_deceleration)

    # ------------------------------------------------------------------ the cycle
    def step(self, t: float, q: FloatArray, qd: FloatArray, human: HumanState) -> ControlOutput:
        """One safety cycle (see the module docstring)."""
        t0 = time.perf_counter_ns()
        s = self.settings
        kin = self.robot.kinematics(q, qd)
        self.kinematics = kin
        qd = kin.qd
        human_ok = human.valid and human_is_finite(
            human.positions,
            human.velocities,
            human.accelerations,
            human.omega,
            human.alpha,
            human.joint_valid,
        )
        # the reference does not advance while the robot brakes for an unusable human state
        xdd_des = self.tracker.update(t, kin, self.speed_scale if human_ok else 0.0)
        if not human_ok:
            self.brake_steps += 1
            reason = (
                "human state invalid (tracker timeout)"
                if not human.valid
                else "non-finite human state"
            )
            (log.warning if self._last_mode != "brake" else log.debug)(
                "t=%.3f s: brake step %d: %s", t, self.brake_steps, reason
            )
            self._last_mode = "brake"
            return ControlOutput(
                self._brake(qd),
                "brake",
                reason,
                xdd_des,
                None,
                None,
                None,
                (time.perf_counter_ns() - t0) / 1e3,
            )
        rows: BarrierRows | None
        if self.use_barriers:
            rows = self.barriers.rows(kin, human)
            A, upper = rows.A, rows.upper
            names = self._row_names if rows.n else ()
        else:
            rows = None
            A, upper, names = self._no_rows, self._no_upper, ()
        problem = assemble_cycle(
            kin.ee_jacobian,
            xdd_des,
            kin.ee_drift,
            qd,
            s.alpha,
            s.beta,
            s.qp_dt,
            s.damping,
            A,
            upper,
            names,
        )
        solution: QPSolution | None
        if rows is not None and rows.violated.any():
            solution = None
            reason = "barrier violated (h <= 0): " + ", ".join(
                self.robot.capsules.names[rows.links[k]] for k in np.flatnonzero(rows.violated)
            )
        else:
            solution = self.solver.solve(problem)
            reason = "" if solution.ok and np.isfinite(solution.x).all() else "QP infeasible"
        if reason or solution is None:
            self.fallback_steps += 1
            (log.warning if self._last_mode != "fallback" else log.debug)(
                "t=%.3f s: fallback step %d: %s", t, self.fallback_steps, reason
            )
            self._last_mode = "fallback"
            return ControlOutput(
                self._fallback(qd),
                "fallback",
                reason,
                xdd_des,
                rows,
                problem,
                solution,
                (time.perf_counter_ns() - t0) / 1e3,
            )
        if self._last_mode != "qp":
            log.info("t=%.3f s: QP feasible again, normal operation resumes", t)
            self._last_mode = "qp"
        return ControlOutput(
            solution.x,
            "qp",
            "",
            xdd_des,
            rows,
            problem,
            solution,
            (time.perf_counter_ns() - t0) / 1e3,
        )
