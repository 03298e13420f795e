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
#: Weight of the graded QP's slacks (per (rad/s^2)^2 of a normalised row's violation).
GRADED_ROW_WEIGHT = 1e4
#: Rows whose coefficients are below this fraction of the largest row's are left out of the
#: graded QP (no joint acceleration moves them: a link the joints barely move).
GRADED_MIN_ROW_NORM = 1e-6


def graded_problem(
    problem: QPProblem,
    approach: tuple[FloatArray, FloatArray, FloatArray],
    qd: FloatArray,
    brake_qdd: FloatArray,
    step: float,
    deceleration: FloatArray,
    row_names: Sequence[str] = (),
) -> QPProblem:
    r"""The QP that answers an infeasible problem (``docs/derivations.md`` section 2d): stop
    every link's approach toward the person as fast as the bounds allow, brake the rest.

    ``approach`` holds the separation rows of the same state (section 2c: ``A``, ``upper``
    and :math:`u_{max}`, one row per link), :math:`-\Delta t\,n^TJ_p\ddot q \le u_{max} - u
    + \Delta t\,n^T\dot J_p\dot q`, whose left side is the link's approach speed after the
    step minus the one now.  Each is relaxed to what decelerating the approach at the link's
    ``deceleration`` :math:`a_k` [m/s^2] reaches, :math:`u' \le \max(u_{max}, u - a_k\Delta
    t)`, normalised, given a slack :math:`s_k \ge 0`, and the joint accelerations are pulled
    toward braking:

    .. math::
       \min_{\ddot q, s}\; 	frac{w_b}{2}\|\ddot q - \ddot q_{brake}\|^2
       + 	frac{W}{2}\|s\|^2
       \quad	ext{s.t.}\quad \hat A\ddot q - s \le \hat u,\; s \ge 0,\; lb \le \ddot q \le ub

    (:data:`GRADED_BRAKE_WEIGHT`, :data:`GRADED_ROW_WEIGHT`).  No row asks a link to move
    away (an escape of one link is an approach of another: the barrier rows, which restore
    a violated margin, are left out here), none lets a link approach faster than it does now,
    and the joints brake wherever the rows leave them free.  Rows no joint moves
    (:data:`GRADED_MIN_ROW_NORM`) are left out.  Variables ``x = (qdd, s)``.

    Parameters
    ----------
    problem : QPProblem
        The infeasible problem (its bounds are kept; its cost and rows are dropped).
    approach : tuple of FloatArray
        ``(A, upper, u_max)`` of the separation rows, shapes (m, n), (m,), (m,).
    qd : FloatArray, shape (n,)
        Joint velocities [rad/s].
    brake_qdd : FloatArray, shape (n,)
        The braking acceleration the remaining freedom is pulled to [rad/s^2].
    step : float
        :math:`\Delta t` of the separation rows [s].
    deceleration : FloatArray, shape (m,)
        :math:`a_k` [m/s^2].
    row_names : sequence of str
        The separation rows' names (``"graded:<k>"`` without).
    """
    n = problem.n
    A_s, upper_s, u_max = approach
    u = (A_s @ qd) / step  # approach speed now [m/s]
    relaxed = upper_s + np.maximum(0.0, u - deceleration * step - u_max)
    norms = np.sqrt(np.einsum("ij,ij->i", A_s, A_s))
    keep = norms > GRADED_MIN_ROW_NORM * max(float(norms.max(initial=0.0)), 1e-300)
    A_hat = A_s[keep] / norms[keep, None]
    u_hat = relaxed[keep] / norms[keep]
    m = int(A_hat.shape[0])
    H = np.zeros((n + m, n + m))
    H[:n, :n] = GRADED_BRAKE_WEIGHT * np.eye(n)
    H[n:, n:] = GRADED_ROW_WEIGHT * np.eye(m)
    f = np.concatenate([-GRADED_BRAKE_WEIGHT * brake_qdd, np.zeros(m)])
    A = np.hstack([A_hat, -np.eye(m)])
    lb = np.concatenate([problem.lb[:n], np.zeros(m)])
    ub = np.concatenate([problem.ub[:n], np.full(m, 1e30)])  # DAQP: 1e30 is unbounded
    names = tuple(
        f"graded:{row_names[int(k)]}" if len(row_names) == len(keep) else f"graded:{int(k)}"
        for k in np.flatnonzero(keep)
    )
    return QPProblem(H, f, lb, ub, A, u_hat, names)
