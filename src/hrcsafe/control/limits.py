"""Joint limits of the safety QP (eq. 17): each gives bounds on the joint accelerations.

A limit's rows are box rows (:math:`G = \\pm I`, as mink's limits), given as bounds
``lb <= qdd <= ub`` so that the solver treats them as simple bounds; the QP
(:func:`hrcsafe.control.qp.assemble`) keeps the intersection of every limit's bounds.  Any
object with a ``bounds(qd, dt)`` method is a limit (:class:`JointLimit`).

:class:`AccelerationLimit`
    :math:`\\|\\ddot q\\|_\\infty \\le \\alpha`.
:class:`VelocityLimit`
    :math:`\\|\\dot q + \\ddot q\\,\\Delta t\\|_\\infty \\le \\beta`: when the current speed already
    exceeds ``beta`` by more than ``alpha * dt`` the intersection with the acceleration limit is
    empty (``lb > ub``), the QP is infeasible and the filter falls back.
:class:`JointLimits`
    Both, the joint limits of eq. 17, in one compiled call (the safety filter's default).
"""

from __future__ import annotations

from typing import Protocol

import numpy as np
from numpy.typing import NDArray

from hrcsafe.control._kernels import joint_bounds_kernel, velocity_bounds_kernel

FloatArray = NDArray[np.float64]


class JointLimit(Protocol):
    """What the safety filter needs of a joint limit."""

    name: str

    def bounds(self, qd: FloatArray, dt: float) -> tuple[FloatArray, FloatArray]:
        """``(lb, ub)`` [rad/s^2] on the joint accelerations for joint velocities ``qd``
        [rad/s] and the QP's step ``dt`` [s]."""
        ...


class AccelerationLimit:
    """:math:`-\\alpha \\le \\ddot q \\le \\alpha` [rad/s^2] on every joint."""

    name = "acceleration"

    def __init__(self, alpha: float) -> None:
        self.alpha = float(alpha)
        self._cache: dict[int, tuple[FloatArray, FloatArray]] = {}

    def bounds(self, qd: FloatArray, dt: float) -> tuple[FloatArray, FloatArray]:
        nv = qd.shape[0]
        b = self._cache.get(nv)
        if b is None:
            lb, ub = np.full(nv, -self.alpha), np.full(nv, self.alpha)
            lb.flags.writeable = ub.flags.writeable = False
            b = self._cache[nv] = (lb, ub)
        return b


class VelocityLimit:
    """:math:`-\\beta \\le \\dot q + \\ddot q\\,\\Delta t \\le \\beta` [rad/s] on every joint:

    .. math::
       \\frac{-\\beta - \\dot q}{\\Delta t} \\le \\ddot q \\le \\frac{\\beta - \\dot q}{\\Delta t}
    """

    name = "velocity"

    def __init__(self, beta: float) -> None:
        self.beta = float(beta)

    def bounds(self, qd: FloatArray, dt: float) -> tuple[FloatArray, FloatArray]:
        n = qd.shape[0]
        lb, ub = np.empty(n), np.empty(n)
        velocity_bounds_kernel(qd, self.beta, dt, lb, ub)
        return lb, ub


class JointLimits:
    """The joint limits of eq. 17 together: :class:`AccelerationLimit` and
    :class:`VelocityLimit` intersected, in one compiled call.

    .. math::
       \\max\\Big(-\\alpha, \\frac{-\\beta - \\dot q}{\\Delta t}\\Big) \\le \\ddot q \\le
       \\min\\Big(\\alpha, \\frac{\\beta - \\dot q}{\\Delta t}\\Big)
    """

    name = "joints"

    def __init__(self, alpha: float, beta: float) -> None:
        self.alpha = float(alpha)
        self.beta = float(beta)

    def bounds(self, qd: FloatArray, dt: float) -> tuple[FloatArray, FloatArray]:
        n = qd.shape[0]
        lb, ub = np.empty(n), np.empty(n)
        joint_bounds_kernel(qd, self.alpha, self.beta, dt, lb, ub)
        return lb, ub
