"""Assembly of the safety QP of eq. 17: the one place where the problem is put together.

.. math::
   \\min_{\\ddot q}\\; \\|\\ddot x_{des} - \\dot J_{rob}\\dot q - J_{rob}\\ddot q\\|^2
   + \\lambda\\|\\ddot q\\|^2
   \\quad\\text{s.t.}\\quad
   \\mathcal S_i\\ddot\\Theta_i \\le \\frac{\\gamma}{B_i} - b_{Bi} - \\mathcal R_i\\dot\\Theta_i,
   \\; \\|\\ddot q\\|_\\infty \\le \\alpha,
   \\; \\|\\dot q + \\ddot q\\,\\Delta t\\|_\\infty \\le \\beta

In the solver's form :math:`\\tfrac12 x^T H x + f^T x`, with
:math:`H = J^TJ + \\lambda I` and :math:`f = -J^T(\\ddot x_{des} - \\dot J\\dot q)`.  The joint
bounds are simple bounds ``lb <= x <= ub``; the barriers give general rows ``A x <= upper``.
Building and solving are separate so that a problem can be inspected, saved and re-solved with
another solver.  :func:`assemble_cycle` is the safety cycle's path: the same cost and bounds
from one compiled kernel call (:func:`hrcsafe.control._kernels.qp_terms_kernel`).
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np
from numpy.typing import NDArray

from hrcsafe.control._kernels import qp_terms_kernel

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


def joint_bounds(
    qd: FloatArray, alpha: float, beta: float, dt: float
) -> tuple[FloatArray, FloatArray]:
    """Acceleration bounds of eq. 17: :math:`|\\ddot q| \\le \\alpha`,
    :math:`|\\dot q + \\ddot q\\,\\Delta t| \\le \\beta`.

    When the current speed already exceeds ``beta`` by more than ``alpha * dt`` the interval is
    empty (``lb > ub``): the QP is infeasible and the fallback brakes.
    """
    lb = np.maximum(-alpha, (-beta - qd) / dt)
    ub = np.minimum(alpha, (beta - qd) / dt)
    return lb, ub


def assemble(
    jacobian: FloatArray,
    task_acc: FloatArray,
    lb: FloatArray,
    ub: FloatArray,
    A: FloatArray,
    upper: FloatArray,
    damping: float,
    row_names: tuple[str, ...] = (),
) -> QPProblem:
    """The QP of eq. 17 from the task Jacobian and the wanted task-space acceleration.

    Parameters
    ----------
    jacobian : FloatArray, shape (6, nv)
        :math:`J_{rob}`.
    task_acc : FloatArray, shape (6,)
        :math:`\\ddot x_{des} - \\dot J_{rob}\\dot q`.
    lb, ub : FloatArray, shape (nv,)
        Joint acceleration bounds (:func:`joint_bounds`).
    A, upper : FloatArray
        Barrier rows and their bounds.
    damping : float
        :math:`\\lambda`.
    """
    H = jacobian.T @ jacobian
    H[np.diag_indices_from(H)] += damping
    f = -(jacobian.T @ task_acc)
    return QPProblem(H, f, lb, ub, A, upper, row_names)


def assemble_cycle(
    jacobian: FloatArray,
    xdd_des: FloatArray,
    drift: FloatArray,
    qd: FloatArray,
    alpha: float,
    beta: float,
    dt: float,
    damping: float,
    A: FloatArray,
    upper: FloatArray,
    row_names: tuple[str, ...] = (),
) -> QPProblem:
    """``assemble(jacobian, xdd_des - drift, *joint_bounds(qd, alpha, beta, dt), A, upper,
    damping, row_names)`` in one kernel call (the same formulas).

    Parameters
    ----------
    jacobian : FloatArray, shape (6, nv)
        :math:`J_{rob}`.
    xdd_des, drift : FloatArray, shape (6,)
        :math:`\\ddot x_{des}` (eq. 21) and :math:`\\dot J_{rob}\\dot q`.
    qd : FloatArray, shape (nv,)
        Joint velocities [rad/s].
    alpha, beta, dt, damping : float
        The bounds and :math:`\\Delta t` of eq. 17 and :math:`\\lambda`.
    A, upper : FloatArray
        Barrier rows and their bounds.
    """
    n = jacobian.shape[1]
    H = np.empty((n, n))
    f = np.empty(n)
    lb = np.empty(n)
    ub = np.empty(n)
    qp_terms_kernel(jacobian, xdd_des, drift, qd, alpha, beta, dt, damping, H, f, lb, ub)
    return QPProblem(H, f, lb, ub, A, upper, row_names)
