"""Solving a :class:`~hrcsafe.control.qp.QPProblem`: DAQP natively, or any qpsolvers backend.

DAQP (a dual active-set solver) is exact on these small dense problems and reports
infeasibility reliably; measured here it costs about 6 us per native call against 13 us through
qpsolvers.  OSQP and ProxQP reported false infeasibility on feasible problems of this class,
so they are not offered as defaults (any qpsolvers name still works for comparisons).

Every solution checks itself: the largest constraint violation and the KKT stationarity residual
:math:`\\|Hx + f + \\nabla\\text{constraints}^T\\lambda\\|_\\infty` are part of the result
(computed in one compiled kernel, :func:`hrcsafe.control._kernels.finish_kernel`, for about a
microsecond).
"""

from __future__ import annotations

import time
from typing import Literal, NamedTuple, Protocol

import daqp
import numpy as np
from numpy.typing import NDArray

from hrcsafe.control._kernels import finish_kernel, pack_bounds
from hrcsafe.control.qp import QPProblem
from hrcsafe.errors import SolverError

FloatArray = NDArray[np.float64]
BoolArray = NDArray[np.bool_]
Status = Literal["optimal", "infeasible"]

#: Bound tolerance [rad/s^2] (relative above 1) within which a joint counts as at its bound.
ACTIVE_TOL = 1e-7
#: Row tolerance [same units as the row, relative above 1] within which a row counts as active.
ROW_ACTIVE_TOL = 1e-6


class QPSolution(NamedTuple):
    """The result of one QP solve.

    Attributes
    ----------
    status : {"optimal", "infeasible"}
        ``infeasible`` when the solver proved (or found) no feasible point.
    x : FloatArray, shape (nv,)
        Solution (``nan`` when infeasible).
    multipliers : FloatArray, shape (nv + m,)
        Lagrange multipliers of the bounds then the rows (``>= 0`` for active upper bounds,
        ``<= 0`` for active lower bounds); ``nan`` when unknown.
    active_bounds : BoolArray, shape (nv,)
        Joints at an acceleration bound.
    active_rows : BoolArray, shape (m,)
        Active barrier rows.
    max_violation : float
        Largest constraint violation of ``x``.
    kkt_residual : float
        Stationarity residual (``nan`` when multipliers are unknown).
    solve_us : float
        Wall time of the solver call [us].
    iterations : int
        Solver iterations (-1 when not reported).
    solver : str
        Which solver produced it.
    """

    status: Status
    x: FloatArray
    multipliers: FloatArray
    active_bounds: BoolArray
    active_rows: BoolArray
    max_violation: float
    kkt_residual: float
    solve_us: float
    iterations: int
    solver: str

    @property
    def ok(self) -> bool:
        return self.status == "optimal"


def _finish(
    problem: QPProblem,
    status: Status,
    x: FloatArray,
    lam: FloatArray,
    solve_us: float,
    iterations: int,
    solver: str,
) -> QPSolution:
    n, m = problem.n, problem.m
    if status != "optimal":
        nan = np.full(n, np.nan)
        return QPSolution(
            status,
            nan,
            np.full(n + m, np.nan),
            np.zeros(n, bool),
            np.zeros(m, bool),
            float("inf"),
            float("nan"),
            solve_us,
            iterations,
            solver,
        )
    active_bounds = np.empty(n, dtype=bool)
    active_rows = np.empty(m, dtype=bool)
    viol, kkt = finish_kernel(
        problem.H,
        problem.f,
        problem.lb,
        problem.ub,
        problem.A,
        problem.upper,
        x,
        lam,
        ACTIVE_TOL,
        ROW_ACTIVE_TOL,
        active_bounds,
        active_rows,
    )
    return QPSolution(
        "optimal", x, lam, active_bounds, active_rows, viol, kkt, solve_us, iterations, solver
    )


class QPSolver(Protocol):
    """What the safety filter needs of a QP solver."""

    name: str

    def solve(self, problem: QPProblem) -> QPSolution:
        """The solution of ``problem`` (``status`` says whether there is one)."""
        ...


class DaqpSolver:
    """DAQP called natively with arrays reused between calls.

    DAQP's form is ``blower <= [x; A x] <= bupper`` with the simple bounds first.
    """

    name = "daqp"

    def __init__(self) -> None:
        self._shape: tuple[int, int] = (-1, -1)

    def _buffers(self, n: int, m: int) -> None:
        self._bu = np.empty(n + m)
        self._bl = np.empty(n + m)
        self._sense = np.zeros(n + m, dtype=np.int32)
        self._no_rows = np.zeros((0, n))
        self._shape = (n, m)

    def solve(self, problem: QPProblem) -> QPSolution:
        f, upper = problem.f, problem.upper
        n, m = f.shape[0], upper.shape[0]
        if self._shape != (n, m):
            self._buffers(n, m)
        bu, bl = self._bu, self._bl
        if not pack_bounds(problem.lb, problem.ub, upper, bu, bl, self._sense):
            return _finish(problem, "infeasible", np.empty(0), np.empty(0), 0.0, 0, self.name)
        A = problem.A if m else self._no_rows
        t0 = time.perf_counter_ns()
        try:
            x, _fval, flag, info = daqp.solve(problem.H, f, A, bu, bl, self._sense)
        except Exception as exc:  # DAQP raises plain errors on malformed input
            raise SolverError(f"DAQP failed on a QP with n={n}, m={m}: {exc}") from exc
        us = (time.perf_counter_ns() - t0) / 1e3
        if flag < 0:
            return _finish(problem, "infeasible", np.empty(0), np.empty(0), us, -1, self.name)
        lam = info.get("lam")
        if type(lam) is not np.ndarray or lam.shape != (n + m,) or lam.dtype != np.float64:
            lam = np.asarray(lam if lam is not None else np.full(n + m, np.nan), dtype=float)
            if lam.shape != (n + m,):
                lam = np.full(n + m, np.nan)
        if type(x) is not np.ndarray or x.dtype != np.float64:
            x = np.asarray(x, dtype=float)
        # the checks of _finish (optimal case), without re-reading the problem's sizes
        active_bounds = np.empty(n, dtype=bool)
        active_rows = np.empty(m, dtype=bool)
        viol, kkt = finish_kernel(
            problem.H,
            f,
            problem.lb,
            problem.ub,
            problem.A,
            upper,
            x,
            lam,
            ACTIVE_TOL,
            ROW_ACTIVE_TOL,
            active_bounds,
            active_rows,
        )
        return QPSolution(
            "optimal",
            x,
            lam,
            active_bounds,
            active_rows,
            viol,
            kkt,
            us,
            int(info.get("iterations", -1)),
            self.name,
        )


class QpsolversSolver:
    """Any backend of ``qpsolvers`` (for comparisons; slower than native DAQP)."""

    def __init__(self, backend: str) -> None:
        import qpsolvers

        if backend not in qpsolvers.available_solvers:
            raise SolverError(
                f"qpsolvers backend {backend!r} is not installed; available: "
                f"{', '.join(qpsolvers.available_solvers)}"
            )
        self.backend = backend
        self.name = f"qpsolvers:{backend}"

    def solve(self, problem: QPProblem) -> QPSolution:
        import qpsolvers

        n, m = problem.n, problem.m
        qp = qpsolvers.Problem(
            problem.H,
            problem.f,
            problem.A if m else None,
            problem.upper if m else None,
            lb=problem.lb,
            ub=problem.ub,
        )
        t0 = time.perf_counter_ns()
        sol = qpsolvers.solve_problem(qp, solver=self.backend)
        us = (time.perf_counter_ns() - t0) / 1e3
        if not sol.found or sol.x is None:
            return _finish(problem, "infeasible", np.empty(0), np.empty(0), us, -1, self.name)
        lam = np.full(n + m, np.nan)
        if sol.z_box is not None:
            lam[:n] = sol.z_box
            lam[n:] = sol.z if (m and sol.z is not None) else 0.0
        return _finish(problem, "optimal", np.asarray(sol.x, dtype=float), lam, us, -1, self.name)


def make_solver(name: str = "daqp") -> QPSolver:
    """``"daqp"`` (native) or ``"qpsolvers:<backend>"``."""
    if name == "daqp":
        return DaqpSolver()
    if name.startswith("qpsolvers:"):
        return QpsolversSolver(name.split(":", 1)[1])
    raise SolverError(f"unknown solver {name!r}; use 'daqp' or 'qpsolvers:<backend>'")
