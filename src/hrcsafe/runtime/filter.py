"""The Safety Optimizer of Fig. 7 (paper Sections 5.5 and 6.5): one safety cycle.

:meth:`SafetyFilter.step` is the whole cycle: the robot's kinematics, the nominal command (the
built-in path tracker of eq. 21, or an external command), the rows of every barrier
(eqs. 8-16), the bounds of every joint limit, the QP of eq. 17 and its solution, and the
fallback when there is none.  Four ways out of a cycle, the :class:`Command`'s ``mode``:

``qp``
    The QP had a solution; it is the command.
``fallback``
    The QP had no solution (or a barrier row could not be formed, e.g. the robot is within the
    bound of a hidden body part, or the solution broke the command contract): the commanded
    velocity is scaled by ``fallback_factor`` per ``fallback_period`` (the paper: 20 % per
    0.04 s; the time-equivalent factor at other rates) until the robot stops
    (:func:`~hrcsafe.control.braking.fallback_acceleration`).  Normal operation resumes as
    soon as a QP is feasible again.
``brake``
    The human state cannot be used (tracker timeout; a malformed, non-finite, out-of-range,
    stale or future-stamped state), nor the nominal command (malformed, not finite), or the
    cycle failed (an exception): the robot brakes to a stop at its deceleration limit
    (:func:`~hrcsafe.control.braking.brake_acceleration`).  A safety controller never keeps
    going on bad data.
``stop``
    The joint state itself cannot be used (wrong shape, not finite, beyond what the arm can
    reach): no command can be computed from it, and the runtime calls the robot's own
    :meth:`~hrcsafe.robot.interface.Robot.stop` (``qdd`` is zero).

**The command contract**, checked every cycle: ``qdd`` is finite; in ``qp`` mode the solution
meets every bound (:math:`\\alpha`, :math:`\\beta`, the position limits) and every barrier row
within :data:`CONTRACT_TOL` (a row that is not finite counts as violated); ``fallback`` and
``brake`` oppose each joint's velocity and never exceed it (they never speed a joint up).  The
velocity bound :math:`\\beta` is at most the arm's own limit per joint (a larger setting is
clamped, with a warning), and the position limits keep the braking distance
(:mod:`hrcsafe.control.limits`).  Any exception inside a cycle is caught, logged and counted
(:attr:`SafetyFilter.errors`), and the robot brakes.

The filter never sees ground truth: it acts on the :class:`HumanState` it is given (one
person, or several stacked: see :mod:`hrcsafe.control.barriers`).  Speed (``docs/performance.md``):
a cycle is two Pinocchio calls, a few compiled kernels (kinematics, PD law, barrier rows, QP
cost, the solution's checks) and DAQP's native solve.
"""

from __future__ import annotations

import logging
import math
import time
from collections.abc import Sequence
from typing import Literal, NamedTuple

import numpy as np
from numpy.typing import NDArray

from hrcsafe.control._kernels import (
    BOUNDED_NON_FINITE,
    BOUNDED_OK,
    HUMAN_NON_FINITE,
    HUMAN_OK,
    HUMAN_SHAPE,
    HumanLimits,
    bounded,
    human_check,
)
from hrcsafe.control.barriers import (
    Barrier,
    BarrierRows,
    CapsuleBarrier,
    SeparationBarrier,
    separation_from_settings,
)
from hrcsafe.control.braking import brake_acceleration, fallback_acceleration
from hrcsafe.control.limits import JointLimit, JointLimits
from hrcsafe.control.nominal import (
    CartesianAcceleration,
    JointAcceleration,
    JointVelocity,
    NominalCommand,
    NominalPolicy,
)
from hrcsafe.control.qp import QPProblem, assemble, cartesian_cost, graded_problem, joint_cost
from hrcsafe.control.solver import QPSolution, QPSolver, make_solver
from hrcsafe.errors import ConfigError
from hrcsafe.human.state import HumanState, checked_state
from hrcsafe.robot.model import RobotKinematics, RobotModel
from hrcsafe.runtime.braking_check import BrakingCheck
from hrcsafe.settings import ControllerSettings

FloatArray = NDArray[np.float64]
Mode = Literal["qp", "fallback", "brake", "stop"]

log = logging.getLogger("hrcsafe.runtime")

#: The nominal command types (a nominal that is none of them is a policy).
_COMMANDS = (CartesianAcceleration, JointAcceleration, JointVelocity)

#: The largest magnitudes of a valid joint's motion that the filter takes as a measurement of
#: a person (beyond them the state is refused and the robot brakes): 50 m from the robot base,
#: 20 m/s (ten times the 2 m/s of a fast walk or arm swing), 1000 m/s^2, 1000 rad/s,
#: 1e5 rad/s^2.  Anything larger is a sensor, calibration or estimation failure.
HUMAN_LIMITS = HumanLimits(
    position=50.0, velocity=20.0, acceleration=1e3, omega=1e3, alpha=1e5, inflation=10.0
)
#: How far [s] a human state's stamp may lie after the cycle's time (clock tolerance; beyond,
#: the state is refused and the robot brakes).
HUMAN_FUTURE_TOL_S = 0.05
#: Largest constraint violation [rad/s^2, or the row's units] of a QP solution accepted as
#: meeting the command contract (DAQP's solutions meet their constraints to about 1e-12).
CONTRACT_TOL = 1e-6
#: How far [rad] a measured joint position may lie beyond the arm's position limits, and how
#: many times its speed limit a measured speed may be, before the joint state is refused.
JOINT_STATE_TOL_RAD = 0.1
JOINT_SPEED_FACTOR = 2.0
#: Shares of the way from a command that fails the braking check to braking that the filter
#: tries, in this order, before it brakes (:meth:`SafetyFilter._second_check`).
BRAKING_CHECK_BLENDS = (0.25, 0.5, 0.75)
#: Shortest time [s] between two warnings of a mode change (the others at debug level).
MODE_WARNING_PERIOD_S = 1.0


class Command(NamedTuple):
    """What one safety cycle commands and why.

    Attributes
    ----------
    qdd : FloatArray, shape (nv,)
        Commanded joint accelerations [rad/s^2], held until the next cycle. Always finite.
    mode : {"qp", "fallback", "brake", "stop"}
        Which branch produced it (see the module docstring).
    reason : str
        Why a fallback or brake happened ("" in ``qp`` mode).
    nominal : NominalCommand
        The nominal command the QP followed (a Cartesian acceleration of eq. 21 for the path
        tracker).
    rows : tuple of BarrierRows
        Every barrier's rows of this cycle (empty when the human state was unusable).
    problem : QPProblem or None
        The QP that was solved (``None`` when the cycle braked before solving one; a command
        the braking check refused keeps the QP it came from).
    solution : QPSolution or None
        Its solution.
    kinematics : RobotKinematics or None
        The robot's kinematics the cycle was computed for (``None`` when they could not be
        computed: mode ``stop``, or an exception before them).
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
    kinematics: RobotKinematics | None
    cycle_us: float


class SafetyFilter:
    """The barrier-function safety filter: the QP of eq. 17 around a nominal command.

    Parameters
    ----------
    robot : RobotModel
        The arm and its capsules.
    settings : ControllerSettings
        Period, damping, the braking laws, the human state's largest age and the joint limits'
        ``alpha``, ``beta`` (clamped per joint to the arm's speed limit), ``dt``.
    barriers : sequence of Barrier
        The barriers whose rows the QP keeps (none: the nominal controller alone, the
        ``none`` controller).
    limits : sequence of JointLimit, optional
        Further joint limits; the arm's own (:class:`~hrcsafe.control.limits.JointLimits`:
        eq. 17's ``alpha`` and ``beta`` and the position limits with braking distance) always
        apply.
    solver : str
        ``"daqp"`` or ``"qpsolvers:<backend>"``.
    joints_per_person : int
        Joints of one person's skeleton (a human state must have a multiple of it).
    braking_check : BrakingCheck, optional
        The second, independent check of every command
        (:class:`~hrcsafe.runtime.braking_check.BrakingCheck`): a command whose braking
        trajectory is not clear of where the people can be is replaced by braking now.

    Attributes
    ----------
    fallback_steps, brake_steps, stop_steps : int
        Cycles that ended in each mode.
    graded_steps : int
        Infeasible QPs answered by the graded solution (``fallback`` mode).
    braking_check_stops : int
        Commands the braking check replaced by braking (``brake`` mode).
    braking_check_slowdowns : int
        Commands the braking check blended toward braking (a quarter, half or three quarters
        of the way, the first that passes; the mode stays).
    errors : int
        Cycles in which an exception was caught (the robot braked).
    contract_violations : int
        QP solutions refused by the command contract (the filter fell back).
    beta : FloatArray, shape (nv,)
        The velocity bound per joint [rad/s] after clamping to the arm's limits.
    """

    def __init__(
        self,
        robot: RobotModel,
        settings: ControllerSettings,
        barriers: Sequence[Barrier] = (),
        limits: Sequence[JointLimit] = (),
        *,
        solver: str = "daqp",
        joints_per_person: int = 1,
        braking_check: BrakingCheck | None = None,
    ) -> None:
        if not isinstance(settings, ControllerSettings):
            raise ConfigError("controller", settings, "a ControllerSettings")
        if not (isinstance(joints_per_person, int) and joints_per_person >= 1):
            raise ConfigError("joints_per_person", joints_per_person, "an integer >= 1")
        self.robot = robot
        self.settings = settings
        self.barriers = tuple(barriers)
        # the graded fallback's rows: the separation rows of the barriers' person
        capsule = next((b for b in self.barriers if isinstance(b, CapsuleBarrier)), None)
        self._approach: SeparationBarrier | None = (
            None if capsule is None else separation_from_settings(robot, capsule.skeleton, settings)
        )
        self.braking_check = braking_check
        self.braking_check_stops = 0
        self.braking_check_slowdowns = 0
        self.beta = np.minimum(settings.beta, robot.qd_limit)
        if (self.beta < settings.beta).any():
            log.warning(
                "controller.beta = %g rad/s exceeds the speed limit of %s joints %s: clamped "
                "to %s rad/s",
                settings.beta,
                robot.name,
                np.flatnonzero(self.beta < settings.beta).tolist(),
                np.round(self.beta, 4).tolist(),
            )
        arm = JointLimits(settings.alpha, self.beta, robot.q_lower, robot.q_upper)
        self.limits: tuple[JointLimit, ...] = (arm, *limits)
        self.solver: QPSolver = make_solver(solver)
        self.joints_per_person = joints_per_person
        self.fallback_steps = 0
        self.graded_steps = 0
        self.brake_steps = 0
        self.stop_steps = 0
        self.errors = 0
        self.contract_violations = 0
        self._last_mode: Mode = "qp"
        self._warned_t = -math.inf
        self._changes = 0
        self._failing = False
        nv = robot.nv
        self._q_lo = robot.q_lower - JOINT_STATE_TOL_RAD
        self._q_hi = robot.q_upper + JOINT_STATE_TOL_RAD
        self._qd_max = JOINT_SPEED_FACTOR * robot.qd_limit
        self._qd_min = -self._qd_max
        self._inf = np.full(max(nv, 6), np.inf)
        self._minus_inf = -self._inf
        self._no_inflation = np.zeros(0)
        self._zero = np.zeros(nv)
        self._blend_shares = np.array(BRAKING_CHECK_BLENDS)[:, None]
        self._zero.flags.writeable = False

    def _note(self, mode: Mode, t: float, count: int, reason: str) -> None:
        """Log a change of mode (a warning, at most one per :data:`MODE_WARNING_PERIOD_S`
        with the number of changes since the last one; the others and every further cycle at
        debug level: a robot braking on and off near a person would otherwise write hundreds
        of lines a second from inside the cycle)."""
        if mode != self._last_mode:
            self._changes += 1
            if mode == "qp":
                log.info("t=%.3f s: normal operation resumes", t)
            elif not t - self._warned_t < MODE_WARNING_PERIOD_S:
                more = self._changes - 1
                log.warning(
                    "t=%.3f s: %s step %d: %s%s",
                    t,
                    mode,
                    count,
                    reason,
                    f" ({more} more mode changes since the last message)" if more else "",
                )
                self._warned_t = t
                self._changes = 0
            else:
                log.debug("t=%.3f s: %s step %d: %s", t, mode, count, reason)
        elif mode != "qp":
            log.debug("t=%.3f s: %s step %d: %s", t, mode, count, reason)
        self._last_mode = mode

    def _cost(self, nominal: NominalCommand, kin: RobotKinematics) -> tuple[FloatArray, FloatArray]:
        s = self.settings
        if isinstance(nominal, CartesianAcceleration):
            xdd = np.ascontiguousarray(nominal.xdd, dtype=np.float64)
            return cartesian_cost(kin.ee_jacobian, xdd, kin.ee_drift, s.damping)
        if isinstance(nominal, JointAcceleration):
            return joint_cost(nominal.qdd, s.damping)
        if isinstance(nominal, JointVelocity):
            return joint_cost((np.asarray(nominal.qd, dtype=float) - kin.qd) / s.period, s.damping)
        raise ConfigError(
            "nominal", nominal, "a CartesianAcceleration, JointAcceleration or JointVelocity"
        )

    def joint_state_problem(self, q: object, qd: object) -> str:
        """Why the joint state ``(q, qd)`` cannot be used ("" when it can): ``nv`` finite
        positions within the arm's limits (:data:`JOINT_STATE_TOL_RAD`) and ``nv`` finite
        velocities within :data:`JOINT_SPEED_FACTOR` times its speed limits."""
        nv = self.robot.nv
        if (  # the common case: two compiled calls
            type(q) is np.ndarray
            and type(qd) is np.ndarray
            and q.dtype is _F64
            and qd.dtype is _F64
            and q.shape == (nv,)
            and qd.shape == (nv,)
            and bounded(q, self._q_lo, self._q_hi) == BOUNDED_OK
            and bounded(qd, self._qd_min, self._qd_max) == BOUNDED_OK
        ):
            return ""
        # the general path, which says what is wrong
        for name, x, lo, hi in (
            ("q", q, self._q_lo, self._q_hi),
            ("qd", qd, self._qd_min, self._qd_max),
        ):
            if not isinstance(x, np.ndarray) or x.shape != (nv,) or x.dtype.kind not in "fiu":
                shape = getattr(x, "shape", type(x).__name__)
                return f"joint state {name} must be {nv} real numbers, got shape {shape}"
            code = bounded(x if x.dtype == np.float64 else x.astype(np.float64), lo, hi)
            if code == BOUNDED_NON_FINITE:
                return f"joint state {name} is not finite: {x.tolist()}"
            if code != BOUNDED_OK:
                if name == "q":
                    return f"joint positions {x.tolist()} beyond the arm's limits"
                return f"joint speeds {x.tolist()} beyond {JOINT_SPEED_FACTOR} x the arm's limits"
        return ""

    def human_problem(self, t: float, human: object) -> tuple[HumanState | None, str]:
        """The human state as the filter uses it, or ``(None, why it cannot be used)``:
        valid, well formed (:func:`~hrcsafe.human.state.checked_state`), not older than
        ``max_human_age_s`` at ``t``, and every valid joint finite and within
        :data:`HUMAN_LIMITS`."""
        if type(human) is HumanState and type(human.valid) is bool:
            # the common case, checked in one compiled call (float64 arrays of any layout)
            if not human.valid:
                return None, human.reason or "human state invalid"
            infl = human.inflation
            try:
                code = human_check(
                    human.positions,
                    human.velocities,
                    human.accelerations,
                    human.quaternions,
                    human.omega,
                    human.alpha,
                    human.joint_valid,
                    self._no_inflation if infl is None else infl,
                    self.joints_per_person,
                    HUMAN_LIMITS,
                )
            except TypeError:  # another dtype or number of dimensions: the general path
                code = HUMAN_SHAPE
            if code != HUMAN_SHAPE and type(human.stamp) is float:
                return self._human_verdict(t, human, code)
        elif isinstance(human, HumanState) and not human.valid:
            return None, human.reason or "human state invalid"
        checked = checked_state(human, self.joints_per_person)
        if isinstance(checked, str):
            return None, f"malformed human state: {checked}"
        code = human_check(
            checked.positions,
            checked.velocities,
            checked.accelerations,
            checked.quaternions,
            checked.omega,
            checked.alpha,
            checked.joint_valid,
            self._no_inflation if checked.inflation is None else checked.inflation,
            self.joints_per_person,
            HUMAN_LIMITS,
        )
        return self._human_verdict(t, checked, code)

    def _human_verdict(
        self, t: float, human: HumanState, code: int
    ) -> tuple[HumanState | None, str]:
        """The outcome of :meth:`human_problem` for a well-formed state and its check ``code``."""
        age = t - human.stamp
        if not age <= self.settings.max_human_age_s:
            return None, (
                f"stale human state: {age:.3f} s old "
                f"(max_human_age_s = {self.settings.max_human_age_s} s)"
            )
        if not age >= -HUMAN_FUTURE_TOL_S:
            return None, (
                f"human state stamped {-age:.3f} s in the future (clock tolerance "
                f"{HUMAN_FUTURE_TOL_S} s)"
            )
        if code == HUMAN_OK:
            return human, ""
        if code == HUMAN_NON_FINITE:
            return None, "non-finite human state"
        if code == HUMAN_SHAPE:  # unreachable for a checked state
            return None, "malformed human state"
        return None, f"human state out of range (limits {HUMAN_LIMITS})"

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

        Never raises: whatever goes wrong inside the cycle ends in a ``brake`` (or, when the
        joint state itself is unusable, a ``stop``) command.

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
        why = self.joint_state_problem(q, qd)
        if why:
            return self._stop(t0, t, why)
        q = np.ascontiguousarray(q, dtype=np.float64)
        qd = np.ascontiguousarray(qd, dtype=np.float64)
        kin: RobotKinematics | None = None
        try:
            kin = self.robot.kinematics(q, qd)
            cmd = self._cycle(t0, t, kin, human, nominal, speed_scale)
        except Exception as exc:  # a safety cycle never raises: it brakes
            self.errors += 1
            # the traceback once per run of failing cycles, then at debug level
            level = logging.DEBUG if self._failing else logging.ERROR
            log.log(level, "t=%.3f s: exception in the safety cycle, braking", t, exc_info=True)
            self._failing = True
            return self._brake(t0, t, qd, f"{type(exc).__name__} in the safety cycle: {exc}", kin)
        self._failing = False
        return cmd

    def _cycle(
        self,
        t0: int,
        t: float,
        kin: RobotKinematics,
        human_in: HumanState,
        nominal: NominalCommand | NominalPolicy,
        speed_scale: float,
    ) -> Command:
        s = self.settings
        qd = kin.qd
        human, why = self.human_problem(t, human_in)
        if not (0.0 <= speed_scale <= 1.0):
            why = why or f"speed scale {speed_scale} outside [0, 1]"
        if isinstance(nominal, _COMMANDS):
            command = nominal
        else:
            # the policy does not advance while the robot brakes for an unusable human state
            command = nominal.command(t, kin, 0.0 if why else speed_scale)
        bad_nominal = _nominal_problem(command, kin.qd.shape[0], self._minus_inf, self._inf)
        if bad_nominal:
            return self._brake(t0, t, qd, bad_nominal, kin)
        if human is None or why:
            return self._brake(t0, t, qd, why, kin, command)
        rows = tuple([b.rows(kin, human) for b in self.barriers])
        H, f = self._cost(command, kin)
        dt = s.qp_dt
        problem = assemble(
            H,
            f,
            [lim.bounds(kin.q, qd, dt) for lim in self.limits],
            [(r.A, r.upper, r.names if r.n else ()) for r in rows],
        )
        solution: QPSolution | None
        infeasible = False
        violated = [r for r in rows if r.n_violated]
        if violated:
            solution = None
            reason = "barrier violated (h <= 0 or a row not finite): " + ", ".join(
                self.robot.capsules.names[r.links[k]]
                for r in violated
                for k in np.flatnonzero(r.violated)
            )
        else:
            solution = self.solver.solve(problem)
            infeasible = not solution.ok
            if infeasible:
                reason = "QP infeasible"
            elif not (
                solution.max_violation <= CONTRACT_TOL
                and bounded(solution.x, self._minus_inf, self._inf) == BOUNDED_OK
            ):
                self.contract_violations += 1
                reason = (
                    f"QP solution breaks the command contract (violation "
                    f"{solution.max_violation:.3g} > {CONTRACT_TOL})"
                )
            else:
                reason = ""
        if reason and human.reason:  # e.g. which hidden body parts are bounded
            reason = f"{reason} ({human.reason})"
        if reason or solution is None:
            self.fallback_steps += 1
            # graded only for an infeasible QP: a solver that broke the contract is not asked
            # again (the paper's fallback brakes blind)
            if s.fallback == "graded" and problem.m and infeasible:
                graded = self._graded(problem, rows, kin, human)
                if graded is not None:
                    gp, gs = graded
                    self.graded_steps += 1
                    reason = f"{reason}: graded"
                    self._note("fallback", t, self.fallback_steps, reason)
                    cmd = Command(
                        gs.x[: qd.shape[0]],
                        "fallback",
                        reason,
                        command,
                        rows,
                        gp,
                        gs,
                        kin,
                        (time.perf_counter_ns() - t0) / 1e3,
                    )
                    return self._second_check(t0, t, kin, human, cmd)
            self._note("fallback", t, self.fallback_steps, reason)
            cmd = Command(
                _never_faster(fallback_acceleration(qd, s), qd, s.period),
                "fallback",
                reason,
                command,
                rows,
                problem,
                solution,
                kin,
                (time.perf_counter_ns() - t0) / 1e3,
            )
            return self._second_check(t0, t, kin, human, cmd)
        self._note("qp", t, 0, "")
        cmd = Command(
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
        return self._second_check(t0, t, kin, human, cmd)

    def _second_check(
        self, t0: int, t: float, kin: RobotKinematics, human: HumanState, cmd: Command
    ) -> Command:
        """``cmd``, or with a braking check configured braking now when the braking
        trajectory after ``cmd`` is not clear of the people (``human``: the checked state)."""
        check = self.braking_check
        if check is None:
            return cmd
        period = self.settings.period
        res = check.check(kin.q, kin.qd, cmd.qdd, period, human)
        if res.ok:
            return cmd._replace(cycle_us=(time.perf_counter_ns() - t0) / 1e3)
        # the command blended toward braking, as little as passes: the robot slows to the speed
        # the check allows instead of braking hard and speeding up again
        brake = _never_faster(brake_acceleration(kin.qd, self.settings), kin.qd, period)
        shares = self._blend_shares
        blends = (1.0 - shares) * cmd.qdd + shares * brake
        tried = check.check_many(kin.q, kin.qd, blends, period, human, reuse=True)
        for share, qdd, blended in zip(BRAKING_CHECK_BLENDS, blends, tried, strict=True):
            if blended.ok:
                self.braking_check_slowdowns += 1
                return cmd._replace(
                    qdd=qdd,
                    reason=f"braking check: {share:.0%} of the way to braking",
                    cycle_us=(time.perf_counter_ns() - t0) / 1e3,
                )
        self.braking_check_stops += 1
        names = self.robot.capsules.names
        why = (
            f"braking check: braking after this command would leave "
            f"{names[res.robot_capsule]} {res.clearance:.3f} m inside where a person can be "
            f"within {res.stop_time:.3f} s"
        )
        braked = self._brake(t0, t, kin.qd, why, kin, cmd.nominal)
        return braked._replace(rows=cmd.rows, problem=cmd.problem, solution=cmd.solution)

    def _graded(
        self,
        problem: QPProblem,
        rows: tuple[BarrierRows, ...],
        kin: RobotKinematics,
        human: HumanState,
    ) -> tuple[QPProblem, QPSolution] | None:
        """The graded solution of an infeasible problem (:func:`graded_problem`, on the
        separation rows of this state), or ``None`` when it has none either or breaks the
        contract (the paper's fallback then)."""
        qd = kin.qd
        sep = next(
            (r for b, r in zip(self.barriers, rows, strict=True) if b.name == "separation"),
            None,
        )
        approach = self._approach
        if approach is None:
            return None
        if sep is None:
            sep = approach.rows(kin, human)
        if not sep.n:
            return None
        dt = approach.params.step
        reach = np.abs(sep.A).sum(axis=1) / dt  # ||n^T J_p||_1 [m/rad]
        decel = np.minimum(approach.params.deceleration, self.settings.alpha * reach)
        gp = graded_problem(
            problem,
            (sep.A, sep.upper, sep.barrier),
            qd,
            brake_acceleration(qd, self.settings),
            dt,
            decel,
            sep.names,
        )
        gs = self.solver.solve(gp)
        n = qd.shape[0]
        if not (
            gs.ok
            and gs.max_violation <= CONTRACT_TOL
            and bounded(gs.x[:n], self._minus_inf, self._inf) == BOUNDED_OK
        ):
            return None
        return gp, gs

    def _brake(
        self,
        t0: int,
        t: float,
        qd: FloatArray,
        reason: str,
        kin: RobotKinematics | None,
        command: NominalCommand | None = None,
    ) -> Command:
        self.brake_steps += 1
        self._note("brake", t, self.brake_steps, reason)
        qdd = _never_faster(brake_acceleration(qd, self.settings), qd, self.settings.period)
        return Command(
            qdd,
            "brake",
            reason,
            command if command is not None else JointAcceleration(self._zero),
            (),
            None,
            None,
            kin,
            (time.perf_counter_ns() - t0) / 1e3,
        )

    def _stop(self, t0: int, t: float, reason: str) -> Command:
        self.stop_steps += 1
        self._note("stop", t, self.stop_steps, reason)
        return Command(
            self._zero,
            "stop",
            reason,
            JointAcceleration(self._zero),
            (),
            None,
            None,
            None,
            (time.perf_counter_ns() - t0) / 1e3,
        )


#: The array of each nominal command type and its length (``None``: the robot's joints).
_F64 = np.dtype(np.float64)
_NOMINAL_FIELDS = {CartesianAcceleration: ("xdd", 6), JointAcceleration: ("qdd", None)}


def _nominal_problem(command: object, nv: int, lo: FloatArray, hi: FloatArray) -> str:
    """Why ``command`` cannot be followed ("" when it can): one of the nominal command types,
    its array finite real numbers of the right length (6 for a Cartesian acceleration, ``nv``
    otherwise; ``lo``, ``hi``: at least that many ``-inf`` and ``inf``)."""
    if type(command) is CartesianAcceleration:  # the common case: one compiled call
        x = command.xdd
        if type(x) is np.ndarray and x.dtype is _F64 and x.shape == (6,):
            if bounded(x, lo, hi) == BOUNDED_OK:  # bounded reads the first 6
                return ""
    if not isinstance(command, _COMMANDS):
        return f"nominal command of unknown type {type(command).__name__}"
    name, n = _NOMINAL_FIELDS.get(type(command), ("qd", None))
    x = getattr(command, name)
    n = nv if n is None else n
    if not isinstance(x, np.ndarray) or x.shape != (n,) or x.dtype.kind not in "fiu":
        shape = getattr(x, "shape", type(x).__name__)
        return f"nominal {type(command).__name__}.{name} must be {n} numbers, got {shape}"
    if bounded(x if x.dtype == np.float64 else x.astype(np.float64), lo, hi) != BOUNDED_OK:
        return f"nominal {type(command).__name__}.{name} is not finite"
    return ""


def _never_faster(qdd: FloatArray, qd: FloatArray, period: float) -> FloatArray:
    """The contract of ``fallback`` and ``brake``: each joint's command opposes its velocity
    and at most stops it within the period, :math:`-|\\dot q|/T \\le \\ddot q\\,
    \\mathrm{sign}(\\dot q) \\le 0` (zero for a joint at rest)."""
    stop = np.abs(qd) / period
    out = np.where(qd > 0, np.clip(qdd, -stop, 0.0), np.where(qd < 0, np.clip(qdd, 0.0, stop), 0.0))
    if not np.isfinite(out).all():  # unreachable for a checked joint state; never send it
        return np.zeros_like(qd)
    return out
