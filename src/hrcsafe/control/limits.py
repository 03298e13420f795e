"""Joint limits of the safety QP (eq. 17): each gives bounds on the joint accelerations.

A limit's rows are box rows (:math:`G = \\pm I`, as mink's limits), given as bounds
``lb <= qdd <= ub`` so that the solver treats them as simple bounds; the QP
(:func:`hrcsafe.control.qp.assemble`) keeps the intersection of every limit's bounds.  Any
object with a ``bounds(q, qd, dt)`` method is a limit (:class:`JointLimit`).

:class:`JointLimits` is the one implementation (one compiled call, the safety filter's limits):

acceleration (eq. 17)
    :math:`\\|\\ddot q\\|_\\infty \\le \\alpha`.
velocity (eq. 17)
    :math:`|\\dot q_j + \\ddot q_j\\,\\Delta t| \\le \\beta_j`, with :math:`\\beta_j` at most the
    arm's own speed limit of joint ``j``.  When the current speed already exceeds
    :math:`\\beta_j` by more than :math:`\\alpha\\Delta t` the box is empty (``lb > ub``), the
    QP is infeasible and the filter falls back.
position (with braking distance)
    After the step the joint must still be able to stop before each position limit braking at
    :math:`a`: :math:`v\\,\\Delta t + v^2/(2a) \\le d` for the velocity :math:`v` after the
    step and the distance :math:`d` to the limit, so
    :math:`\\dot q + \\ddot q\\,\\Delta t \\le v_{max}(d) = 2d/(\\Delta t + \\sqrt{\\Delta t^2 +
    2d/a})` toward the upper limit (and the mirror toward the lower).  A joint already too fast
    for its limit gets :math:`\\ddot q = \\mp a` (the bound never empties the box by itself).

:class:`AccelerationLimit`, :class:`VelocityLimit` and :class:`PositionLimit` are the three on
their own (the same kernel with the other limits infinite).
"""

from __future__ import annotations

import math
from typing import Protocol

import numpy as np
from numpy.typing import ArrayLike, NDArray

from hrcsafe.control._kernels import joint_bounds_kernel
from hrcsafe.errors import ConfigError

FloatArray = NDArray[np.float64]


class JointLimit(Protocol):
    """What the safety filter needs of a joint limit."""

    name: str

    def bounds(self, q: FloatArray, qd: FloatArray, dt: float) -> tuple[FloatArray, FloatArray]:
        """``(lb, ub)`` [rad/s^2] on the joint accelerations for joint positions ``q`` [rad],
        velocities ``qd`` [rad/s] and the QP's step ``dt`` [s]."""
        ...


def _per_joint(name: str, value: ArrayLike, nv: int | None, *, inf_ok: bool) -> FloatArray:
    """``value`` as a read-only float array (one value or one per joint), checked."""
    a = np.array(value, dtype=float, ndmin=1)
    if a.ndim != 1 or (nv is not None and a.shape[0] not in (1, nv)):
        raise ConfigError(name, value, f"one number or {nv} numbers (one per joint)")
    if np.isnan(a).any() or (not inf_ok and not np.isfinite(a).all()):
        raise ConfigError(name, value, "finite numbers" if not inf_ok else "numbers (not nan)")
    a.flags.writeable = False
    return a


class JointLimits:
    """The acceleration, velocity and position limits together (module docstring).

    Parameters
    ----------
    alpha : float
        Acceleration bound [rad/s^2] (``inf``: none).
    beta : float or array_like, shape (nv,)
        Velocity bound [rad/s] per joint (``inf``: none).
    q_lower, q_upper : array_like, shape (nv,), optional
        Position limits [rad] (default: none).
    stop_deceleration : float, optional
        Braking deceleration :math:`a` [rad/s^2] of the position bound (default ``alpha``: the
        QP can always brake at it).
    """

    name = "joints"

    def __init__(
        self,
        alpha: float,
        beta: ArrayLike,
        q_lower: ArrayLike | None = None,
        q_upper: ArrayLike | None = None,
        *,
        stop_deceleration: float | None = None,
    ) -> None:
        self.alpha = float(alpha)
        if not self.alpha > 0:
            raise ConfigError("alpha", alpha, "an acceleration bound > 0 rad/s^2 (or inf)")
        self.beta = _per_joint("beta", beta, None, inf_ok=True)
        if (self.beta <= 0).any():
            raise ConfigError("beta", beta, "velocity bounds > 0 rad/s (or inf)")
        n = None if self.beta.shape[0] == 1 else self.beta.shape[0]
        lo = _per_joint("q_lower", -math.inf if q_lower is None else q_lower, n, inf_ok=True)
        hi = _per_joint("q_upper", math.inf if q_upper is None else q_upper, n, inf_ok=True)
        if lo.shape != hi.shape and min(lo.shape[0], hi.shape[0]) > 1:
            raise ConfigError(
                "q_lower, q_upper", (q_lower, q_upper), "as many lower as upper limits"
            )
        lo, hi = np.broadcast_arrays(lo, hi)
        if (lo > hi).any():
            raise ConfigError("q_lower, q_upper", (q_lower, q_upper), "q_lower <= q_upper")
        self.q_lower, self.q_upper = lo, hi
        a = self.alpha if stop_deceleration is None else float(stop_deceleration)
        if not a > 0:
            raise ConfigError("stop_deceleration", stop_deceleration, "a deceleration > 0")
        self.stop_deceleration = a
        self._full: dict[int, tuple[FloatArray, FloatArray, FloatArray]] = {}

    def _tables(self, nv: int) -> tuple[FloatArray, FloatArray, FloatArray]:
        t = self._full.get(nv)
        if t is None:
            for name, a in (("beta", self.beta), ("q_lower", self.q_lower)):
                if a.shape[0] not in (1, nv):
                    raise ConfigError(name, a.tolist(), f"one number or {nv} (the robot's joints)")
            b, lo, hi = (
                np.broadcast_to(a, (nv,)).copy() for a in (self.beta, self.q_lower, self.q_upper)
            )
            t = self._full[nv] = (b, lo, hi)
        return t

    def bounds(self, q: FloatArray, qd: FloatArray, dt: float) -> tuple[FloatArray, FloatArray]:
        n = qd.shape[0]
        beta, lo, hi = self._tables(n)
        lb, ub = np.empty(n), np.empty(n)
        joint_bounds_kernel(q, qd, self.alpha, beta, lo, hi, self.stop_deceleration, dt, lb, ub)
        return lb, ub


class AccelerationLimit(JointLimits):
    """:math:`-\\alpha \\le \\ddot q \\le \\alpha` [rad/s^2] on every joint."""

    name = "acceleration"

    def __init__(self, alpha: float) -> None:
        super().__init__(alpha, math.inf)


class VelocityLimit(JointLimits):
    """:math:`-\\beta \\le \\dot q + \\ddot q\\,\\Delta t \\le \\beta` [rad/s] on every joint:

    .. math::
       \\frac{-\\beta - \\dot q}{\\Delta t} \\le \\ddot q \\le \\frac{\\beta - \\dot q}{\\Delta t}
    """

    name = "velocity"

    def __init__(self, beta: ArrayLike) -> None:
        super().__init__(math.inf, beta)


class PositionLimit(JointLimits):
    """The position limits ``[q_lower, q_upper]`` [rad] with braking distance at
    ``stop_deceleration`` [rad/s^2] (module docstring)."""

    name = "position"

    def __init__(self, q_lower: ArrayLike, q_upper: ArrayLike, stop_deceleration: float) -> None:
        super().__init__(math.inf, math.inf, q_lower, q_upper, stop_deceleration=stop_deceleration)
