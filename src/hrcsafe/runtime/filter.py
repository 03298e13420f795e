"""The Safety Optimizer of Fig. 7 (paper Sections 5.5 and 6.5): one safety cycle.

:meth:`SafetyFilter.step` is the whole cycle: the robot's kinematics, the nominal command (the
built-in path tracker of eq. 21, or an external command), the rows of every barrier
(eqs. 8-16), the bounds of every joint limit, the QP of eq. 17 and its solution, and the
fallback when there is none.  Three ways out of a cycle, the :class:`Command`'s ``mode``:

``qp``
    The QP had a solution; it is the command.
``fallback``
    The QP had no solution (or a barrier row could not be formed): the commanded velocity is
    scaled by ``fallback_factor`` per ``fallback_period`` (the paper: 20 % per 0.04 s; the
    time-equivalent factor at other rates) until the robot stops
    (:func:`~hrcsafe.control.braking.fallback_acceleration`).  Normal operation resumes as
    soon as a QP is feasible again.
``brake``
    The human state cannot be used (tracker timeout, non-finite values): the robot brakes to a
    stop at its deceleration limit (:func:`~hrcsafe.control.braking.brake_acceleration`).  A
    safety controller never keeps going on bad data.

The filter never sees ground truth: it acts on the :class:`HumanState` it is given (one
person, or several stacked: see :mod:`hrcsafe.control.barriers`).  Speed (``docs/performance.md``):
a cycle is two Pinocchio calls, a few compiled kernels (kinematics, PD law, barrier rows, QP
cost, the solution's checks) and DAQP's native solve.
"""

from __future__ import annotations

import logging
import time
from collections.abc import Sequence
from typing import Literal, NamedTuple

import numpy as np
from numpy.typing import NDArray

from hrcsafe.control._kernels import human_is_finite
from hrcsafe.control.barriers import Barrier, BarrierRows
from hrcsafe.control.braking import brake_acceleration, fallback_acceleration
from hrcsafe.control.limits import JointLimit, JointLimits
from hrcsafe.control.nominal import (
    CartesianAcceleration,
    JointAcceleration,
    JointVelocity,
    NominalCommand,
    NominalPolicy,
)
from hrcsafe.control.qp import QPProblem, assemble, cartesian_cost, joint_cost
from hrcsafe.control.solver import QPSolution, make_solver
from hrcsafe.errors import ConfigError
from hrcsafe.human.state import HumanState
from hrcsafe.robot.model import RobotKinematics, RobotModel
from hrcsafe.settings import ControllerSettings

FloatArray = NDArray[np.float64]
Mode = Literal["qp", "fallback", "brake"]

log = logging.getLogger("hrcsafe.runtime")

#: The nominal command types (a nominal that is none of them is a policy).
_COMMANDS = (CartesianAcceleration, JointAcceleration, JointVelocity)


class Command(NamedTuple):
    """What one safety cycle commands and why.

    Attributes
    ----------
    qdd : FloatArray, shape (nv,)
        Commanded joint accelerations [rad/s^2], held until the next cycle. Always finite.
    mode : {"qp", "fallback", "brake"}
        Which branch produced it (see the module docstring).
    reason : str
        Why a fallback or brake happened ("" in ``qp`` mode).
    nominal : NominalCommand
        The nominal command the QP followed (a Cartesian acceleration of eq. 21 for the path
        tracker).
    rows : tuple of BarrierRows
        Every barrier's rows of this cycle (empty when the human state was unusable).
    problem : QPProblem or None
        The QP that was solved (``None`` when braking).
    solution : QPSolution or None
        Its solution.
    kinematics : RobotKinematics
        The robot's kinematics the cycle was computed for.
    cycle_us : float
        Compute time of the whole cycle [us].
    """

    qdd: FloatArray
    mode: Mode
    reason: str
    nominal: NominalCommand
    rows: tuple[BarrierRows, ...]
    problem: QPProblem | None
    solution: QPSolution | None
    kinematics: RobotKinematics
    cycle_us: float


class SafetyFilter:
    """The barrier-function safety filter: the QP of eq. 17 around a nominal command.

    Parameters
    ----------
    robot : RobotModel
        The arm and its capsules.
    settings : ControllerSettings
        Period, damping, the braking laws and (for the default limits) ``alpha``, ``beta``,
        ``dt``.
    barriers : sequence of Barrier
        The barriers whose rows the QP keeps (none: the nominal controller alone, the
        ``none`` controller).
    limits : sequence of JointLimit, optional
        The joint limits (default: :class:`~hrcsafe.control.limits.JointLimits`, eq. 17's
        acceleration bound ``alpha`` and velocity bound ``beta``).
    solver : str
        ``"daqp"`` or ``"qpsolvers:<backend>"``.
    """

    def __init__(
        self,
        robot: RobotModel,
        settings: ControllerSettings,
        barriers: Sequence[Barrier] = (),
        limits: Sequence[JointLimit] | None = None,
        *,
        solver: str = "daqp",
    ) -> None:
        if not isinstance(settings, ControllerSettings):
            raise ConfigError("controller", settings, "a ControllerSettings")
        self.robot = robot
        self.settings = settings
        self.barriers = tuple(barriers)
        self.limits = tuple(
            limits if limits is not None else (JointLimits(settings.alpha, settings.beta),)
        )
        self.solver = make_solver(solver)
        self.fallback_steps = 0
        self.brake_steps = 0
        self._last_mode: Mode = "qp"

    def _note(self, mode: Mode, t: float, count: int, reason: str) -> None:
        """Log a change of mode once (a warning), every further cycle at debug level."""
        if mode != self._last_mode:
            if mode == "qp":
                log.info("t=%.3f s: QP feasible again, normal operation resumes", t)
            else:
                log.warning("t=%.3f s: %s step %d: %s", t, mode, count, reason)
        elif mode != "qp":
            log.debug("t=%.3f s: %s step %d: %s", t, mode, count, reason)
        self._last_mode = mode

    def _cost(self, nominal: NominalCommand, kin: RobotKinematics) -> tuple[FloatArray, FloatArray]:
        s = self.settings
        if isinstance(nominal, CartesianAcceleration):
            return cartesian_cost(kin.ee_jacobian, nominal.xdd, kin.ee_drift, s.damping)
        if isinstance(nominal, JointAcceleration):
            return joint_cost(nominal.qdd, s.damping)
        if isinstance(nominal, JointVelocity):
            return joint_cost((np.asarray(nominal.qd, dtype=float) - kin.qd) / s.period, s.damping)
        raise ConfigError(
            "nominal", nominal, "a CartesianAcceleration, JointAcceleration or JointVelocity"
        )

    def step(
        self,
        t: float,
        q: FloatArray,
        qd: FloatArray,
        human: HumanState,
        nominal: NominalCommand | NominalPolicy,
        *,
        speed_scale: float = 1.0,
    ) -> Command:
        """One safety cycle at time ``t`` [s] for the joint state ``(q, qd)``.

        Parameters
        ----------
        t : float
            Time [s].
        q, qd : FloatArray, shape (nv,)
            Joint positions [rad] and velocities [rad/s].
        human : HumanState
            The person (or people) as the perception sees them.
        nominal : NominalCommand or NominalPolicy
            An external command, or a policy (the built-in :class:`PathTracker`) asked for one
            with this cycle's kinematics.
        speed_scale : float
            Scale [0, 1] of the nominal policy's progress (a speed-scaling safety function
            such as SSM); a policy is held (scale 0) while the filter brakes.
        """
        t0 = time.perf_counter_ns()
        s = self.settings
        kin = self.robot.kinematics(q, qd)
        qd = kin.qd
        human_ok = human.valid and human_is_finite(
            human.positions,
            human.velocities,
            human.accelerations,
            human.omega,
            human.alpha,
            human.joint_valid,
        )
        if isinstance(nominal, _COMMANDS):
            command = nominal
        else:
            # the policy does not advance while the robot brakes for an unusable human state
            command = nominal.command(t, kin, speed_scale if human_ok else 0.0)
        if not human_ok:
            self.brake_steps += 1
            reason = (
                "human state invalid (tracker timeout)"
                if not human.valid
                else "non-finite human state"
            )
            self._note("brake", t, self.brake_steps, reason)
            return Command(
                brake_acceleration(qd, s),
                "brake",
                reason,
                command,
                (),
                None,
                None,
                kin,
                (time.perf_counter_ns() - t0) / 1e3,
            )
        rows = tuple([b.rows(kin, human) for b in self.barriers])
        H, f = self._cost(command, kin)
        dt = s.qp_dt
        problem = assemble(
            H,
            f,
            [lim.bounds(qd, dt) for lim in self.limits],
            [(r.A, r.upper, r.names if r.n else ()) for r in rows],
        )
        solution: QPSolution | None
        violated = [r for r in rows if r.n_violated]
        if violated:
            solution = None
            reason = "barrier violated (h <= 0): " + ", ".join(
                self.robot.capsules.names[r.links[k]]
                for r in violated
                for k in np.flatnonzero(r.violated)
            )
        else:
            solution = self.solver.solve(problem)
            reason = "" if solution.ok and np.isfinite(solution.x).all() else "QP infeasible"
        if reason or solution is None:
            self.fallback_steps += 1
            self._note("fallback", t, self.fallback_steps, reason)
            return Command(
                fallback_acceleration(qd, s),
                "fallback",
                reason,
                command,
                rows,
                problem,
                solution,
                kin,
                (time.perf_counter_ns() - t0) / 1e3,
            )
        self._note("qp", t, 0, "")
        return Command(
            solution.x,
            "qp",
            "",
            command,
            rows,
            problem,
            solution,
            kin,
            (time.perf_counter_ns() - t0) / 1e3,
        )
