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


#: Weight of the graded QP's pull toward braking, against its slack weights (derivations 2d).
GRADED_BRAKE_WEIGHT = 1.0
#: Scale and distance floor [m] of the graded QP's slack weights.
GRADED_ROW_WEIGHT, GRADED_DISTANCE_FLOOR = 1e2, 0.02
#: Rows whose coefficients are below this fraction of the largest row's are left out of the
#: graded QP (no joint acceleration moves them: a link the joints barely move).
GRADED_MIN_ROW_NORM = 1e-6


def graded_problem(problem: QPProblem, h: FloatArray, brake_qdd: FloatArray) -> QPProblem:
    r"""The QP that grades an infeasible problem (``docs/derivations.md`` section 2d).

    Every row, normalised (:math:`\hat A_k = A_k/\|A_k\|`, so that its slack is in the units
    of :math:`\ddot q`), gets a slack :math:`s_k \ge 0` whose cost grows as its link comes
    closer, and the joint accelerations are pulled toward braking:

    .. math::
       \min_{\ddot q, s}\; \tfrac{w_b}{2}\|\ddot q - \ddot q_{brake}\|^2
       + \tfrac12\sum_k \frac{W}{(\max(h_k, 0) + \epsilon)^2} s_k^2
       \quad\text{s.t.}\quad \hat A\ddot q - s \le \hat u,\; s \ge 0,\; lb \le \ddot q \le ub

    with :data:`GRADED_BRAKE_WEIGHT`, :data:`GRADED_ROW_WEIGHT` and
    :data:`GRADED_DISTANCE_FLOOR`; rows no joint moves (:data:`GRADED_MIN_ROW_NORM`) are left
    out.  The rows are met where the bounds allow; where they cannot all be, the violation is
    spent on the links farthest away first, and what freedom is left brakes.  Variables
    ``x = (qdd, s)``; ``row_names`` are the rows kept.

    Parameters
    ----------
    problem : QPProblem
        The infeasible problem (its cost is dropped).
    h : FloatArray, shape (m,)
        Each row's barrier distance :math:`h_k` [m] (the danger order).
    brake_qdd : FloatArray, shape (n,)
        The braking acceleration the remaining freedom is pulled to [rad/s^2].
    """
    n = problem.n
    norms = np.sqrt(np.einsum("ij,ij->i", problem.A, problem.A))
    keep = norms > GRADED_MIN_ROW_NORM * max(float(norms.max(initial=0.0)), 1e-300)
    A_hat = problem.A[keep] / norms[keep, None]
    u_hat = problem.upper[keep] / norms[keep]
    m = int(A_hat.shape[0])
    w = GRADED_ROW_WEIGHT / (np.maximum(h[keep], 0.0) + GRADED_DISTANCE_FLOOR) ** 2
    H = np.zeros((n + m, n + m))
    H[:n, :n] = GRADED_BRAKE_WEIGHT * np.eye(n)
    H[n:, n:] = np.diag(w)
    f = np.concatenate([-GRADED_BRAKE_WEIGHT * brake_qdd, np.zeros(m)])
    A = np.hstack([A_hat, -np.eye(m)])
    lb = np.concatenate([problem.lb, np.zeros(m)])
    ub = np.concatenate([problem.ub, np.full(m, 1e30)])  # DAQP: 1e30 is unbounded
    names = tuple(nm for nm, k in zip(problem.row_names, keep, strict=True) if k)
    return QPProblem(H, f, lb, ub, A, u_hat, names)
