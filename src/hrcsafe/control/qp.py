"""Assembly of the safety QP of eq. 17: the one place where the problem is put together.

.. math::
   \\min_{\\ddot q}\\; \\|\\ddot x_{des} - \\dot J_{rob}\\dot q - J_{rob}\\ddot q\\|^2
   + \\lambda\\|\\ddot q\\|^2
   \\quad\\text{s.t.}\\quad
   \\mathcal S_i\\ddot\\Theta_i \\le \\frac{\\gamma}{B_i} - b_{Bi} - \\mathcal R_i\\dot\\Theta_i,
   \\; \\|\\ddot q\\|_\\infty \\le \\alpha,
   \\; \\|\\dot q + \\ddot q\\,\\Delta t\\|_\\infty \\le \\beta

In the solver's form :math:`\\tfrac12 x^T H x + f^T x`.  The cost comes from the nominal
motion (:func:`cartesian_cost` for a Cartesian acceleration, :func:`joint_cost` for a joint
acceleration); the joint limits (:mod:`hrcsafe.control.limits`) give simple bounds
``lb <= x <= ub``; the barriers (:mod:`hrcsafe.control.barriers`) give general rows
``A x <= upper``.  Building and solving are separate (:mod:`hrcsafe.control.solver`) so that a
problem can be inspected, saved and re-solved with another solver.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import NamedTuple

import numpy as np
from numpy.typing import NDArray

from hrcsafe.control._kernels import cartesian_cost_kernel, intersect_bounds_kernel

FloatArray = NDArray[np.float64]


class QPProblem(NamedTuple):
    """A convex QP ``min 0.5 x'Hx + f'x  s.t.  lb <= x <= ub,  A x <= upper``.

    Attributes
    ----------
    H : FloatArray, shape (nv, nv)
        Positive definite Hessian.
    f : FloatArray, shape (nv,)
        Linear cost.
    lb, ub : FloatArray, shape (nv,)
        Simple bounds (joint accelerations [rad/s^2]).
    A : FloatArray, shape (m, nv)
        General inequality rows (barriers).
    upper : FloatArray, shape (m,)
        Their upper bounds.
    row_names : tuple of str
        A name per general row (``"barrier:wrist_2"``).
    """

    H: FloatArray
    f: FloatArray
    lb: FloatArray
    ub: FloatArray
    A: FloatArray
    upper: FloatArray
    row_names: tuple[str, ...] = ()

    @property
    def n(self) -> int:
        return int(self.H.shape[0])

    @property
    def m(self) -> int:
        return int(self.A.shape[0])

    def objective(self, x: FloatArray) -> float:
        return float(0.5 * x @ self.H @ x + self.f @ x)

    def violation(self, x: FloatArray) -> float:
        """Largest constraint violation of ``x`` (0 when feasible)."""
        v = max(
            0.0, float(np.max(self.lb - x, initial=0.0)), float(np.max(x - self.ub, initial=0.0))
        )
        if self.m:
            v = max(v, float(np.max(self.A @ x - self.upper, initial=0.0)))
        return v


def cartesian_cost(
    jacobian: FloatArray, xdd_des: FloatArray, drift: FloatArray, damping: float
) -> tuple[FloatArray, FloatArray]:
    """``(H, f)`` of eq. 17 for a desired end-effector acceleration.

    .. math:: H = J^TJ + \\lambda I, \\qquad f = -J^T(\\ddot x_{des} - \\dot J\\dot q)

    Parameters
    ----------
    jacobian : FloatArray, shape (6, nv)
        :math:`J_{rob}`.
    xdd_des, drift : FloatArray, shape (6,)
        :math:`\\ddot x_{des}` (eq. 21) and :math:`\\dot J_{rob}\\dot q` [m/s^2, rad/s^2].
    damping : float
        :math:`\\lambda`.
    """
    n = jacobian.shape[1]
    H = np.empty((n, n))
    f = np.empty(n)
    cartesian_cost_kernel(jacobian, xdd_des, drift, damping, H, f)
    return H, f


def joint_cost(qdd_des: FloatArray, damping: float) -> tuple[FloatArray, FloatArray]:
    """``(H, f)`` for a desired joint acceleration: :math:`\\|\\ddot q - \\ddot q_{des}\\|^2 +
    \\lambda\\|\\ddot q\\|^2`, i.e. :math:`H = (1 + \\lambda) I`, :math:`f = -\\ddot q_{des}`."""
    qdd_des = np.asarray(qdd_des, dtype=float)
    n = qdd_des.shape[0]
    return np.eye(n) * (1.0 + damping), -qdd_des


def assemble(
    H: FloatArray,
    f: FloatArray,
    bounds: Sequence[tuple[FloatArray, FloatArray]],
    rows: Sequence[tuple[FloatArray, FloatArray, tuple[str, ...]]] = (),
) -> QPProblem:
    """The QP from a cost, the bounds of every limit and the rows of every barrier.

    Parameters
    ----------
    H, f : FloatArray
        The cost (:func:`cartesian_cost` or :func:`joint_cost`).
    bounds : sequence of (lb, ub)
        Each limit's bounds; the problem keeps their intersection.
    rows : sequence of (A, upper, names)
        Each barrier's rows; the problem stacks them.
    """
    n = f.shape[0]
    if bounds:
        lb, ub = bounds[0]
        for lo, hi in bounds[1:]:
            lb_, ub_ = np.empty(n), np.empty(n)
            intersect_bounds_kernel(lb, ub, lo, hi, lb_, ub_)
            lb, ub = lb_, ub_
    else:
        lb, ub = np.full(n, -np.inf), np.full(n, np.inf)
    if len(rows) == 1:
        A, upper, names = rows[0]
    elif rows:
        A = np.vstack([r[0] for r in rows])
        upper = np.concatenate([r[1] for r in rows])
        names = tuple(name for r in rows for name in r[2])
    else:
        A, upper, names = np.zeros((0, n)), np.zeros(0), ()
    return QPProblem(H, f, lb, ub, A, upper, names)
