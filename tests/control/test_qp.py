"""QP assembly and solution: feasibility, optimality (KKT), infeasibility, other solvers."""

from __future__ import annotations

import numpy as np
import pytest

from hrcsafe.control.limits import AccelerationLimit, JointLimits, VelocityLimit
from hrcsafe.control.qp import QPProblem, assemble, cartesian_cost, joint_cost
from hrcsafe.control.solver import make_solver
from hrcsafe.errors import SolverError


def joint_bounds(qd: np.ndarray, alpha: float, beta: float, dt: float):
    """The intersection of the acceleration and velocity limits of eq. 17."""
    p = assemble(
        np.eye(len(qd)),
        np.zeros(len(qd)),
        [
            AccelerationLimit(alpha).bounds(np.zeros_like(qd), qd, dt),
            VelocityLimit(beta).bounds(np.zeros_like(qd), qd, dt),
        ],
    )
    return p.lb, p.ub


def _random_problem(rng: np.random.Generator, n: int = 6, m: int = 5) -> QPProblem:
    J = rng.normal(size=(6, n))
    qd = rng.uniform(-1, 1, n)
    lb, ub = joint_bounds(qd, alpha=5.0, beta=3.0, dt=0.01)
    A = rng.normal(size=(m, n))
    x_feas = rng.uniform(0.5 * lb, 0.5 * ub)
    upper = A @ x_feas + rng.uniform(0, 1, m)  # x_feas is strictly feasible
    H, f = cartesian_cost(J, rng.normal(0, 20, 6), np.zeros(6), 1e-4)
    names = tuple(f"row{k}" for k in range(m))
    return assemble(H, f, [(lb, ub)], [(A, upper, names)])


@pytest.mark.parametrize("seed", range(30))
def test_daqp_solution_satisfies_kkt(seed: int) -> None:
    rng = np.random.default_rng(seed)
    p = _random_problem(rng)
    sol = make_solver("daqp").solve(p)
    assert sol.ok
    x, lam = sol.x, sol.multipliers
    n = p.n
    assert p.violation(x) <= 1e-7
    # stationarity
    grad = p.H @ x + p.f + lam[:n] + p.A.T @ lam[n:]
    np.testing.assert_allclose(grad, 0.0, atol=1e-6)
    assert sol.kkt_residual <= 1e-6
    # dual feasibility and complementarity
    lam_b, lam_r = lam[:n], lam[n:]
    assert np.all(lam_r >= -1e-9)
    np.testing.assert_allclose(lam_r * (p.A @ x - p.upper), 0.0, atol=1e-6)
    pos, neg = lam_b > 1e-9, lam_b < -1e-9
    np.testing.assert_allclose(x[pos], p.ub[pos], atol=1e-7)
    np.testing.assert_allclose(x[neg], p.lb[neg], atol=1e-7)
    # no feasible point does better (random feasible perturbations)
    f0 = p.objective(x)
    for _ in range(200):
        y = x + rng.normal(0, 0.05, n)
        if p.violation(y) == 0.0:
            assert p.objective(y) >= f0 - 1e-9


def test_unconstrained_solution_is_least_squares() -> None:
    rng = np.random.default_rng(0)
    J = rng.normal(size=(6, 6))
    task = rng.normal(size=6)
    H, f = cartesian_cost(J, task, np.zeros(6), 0.0)
    np.testing.assert_allclose(H, J.T @ J, rtol=1e-12)  # eq. 17's cost, written out
    np.testing.assert_allclose(f, -J.T @ task, rtol=1e-12)
    p = assemble(H, f, [(np.full(6, -1e6), np.full(6, 1e6))])
    sol = make_solver("daqp").solve(p)
    np.testing.assert_allclose(J @ sol.x, task, atol=1e-8)
    assert sol.active_rows.size == 0 and not sol.active_bounds.any()


def test_infeasible_problems_are_reported() -> None:
    rng = np.random.default_rng(1)
    p = _random_problem(rng)
    # two contradicting rows
    A = np.vstack([p.A[:1], -p.A[:1]])
    upper = np.array([-1.0, -1.0])
    q = QPProblem(p.H, p.f, p.lb, p.ub, A, upper)
    sol = make_solver("daqp").solve(q)
    assert sol.status == "infeasible" and np.isnan(sol.x).all()
    # velocity already far beyond beta: empty acceleration interval
    lb, ub = joint_bounds(np.full(6, 4.0), alpha=1.0, beta=3.0, dt=0.01)
    assert np.all(lb > ub)
    q = QPProblem(p.H, p.f, lb, ub, p.A, p.upper)
    assert make_solver("daqp").solve(q).status == "infeasible"


def test_joint_bounds_match_eq17() -> None:
    qd = np.array([0.0, 2.95, -2.95])
    lb, ub = joint_bounds(qd, alpha=10.0, beta=3.0, dt=0.01)
    np.testing.assert_allclose(lb, [-10.0, -10.0, -5.0])
    np.testing.assert_allclose(ub, [10.0, 5.0, 10.0])


def test_the_joint_limits_object_is_the_two_limits_intersected() -> None:
    rng = np.random.default_rng(8)
    for _ in range(50):
        qd = rng.uniform(-4.0, 4.0, 6)
        alpha, beta, dt = rng.uniform(1, 20), rng.uniform(0.5, 3.5), rng.uniform(1e-3, 0.05)
        lb, ub = JointLimits(alpha, beta).bounds(np.zeros(6), qd, dt)
        want = joint_bounds(qd, alpha, beta, dt)
        np.testing.assert_array_equal(lb, want[0])
        np.testing.assert_array_equal(ub, want[1])
        np.testing.assert_array_equal(lb, np.maximum(-alpha, (-beta - qd) / dt))  # eq. 17
        np.testing.assert_array_equal(ub, np.minimum(alpha, (beta - qd) / dt))


def test_joint_cost_tracks_a_joint_acceleration() -> None:
    H, f = joint_cost(np.array([1.0, -2.0, 0.5]), 0.0)
    sol = make_solver("daqp").solve(assemble(H, f, [(np.full(3, -1.5), np.full(3, 1.5))]))
    np.testing.assert_allclose(sol.x, [1.0, -1.5, 0.5], atol=1e-9)


def test_rows_of_several_barriers_are_stacked() -> None:
    rng = np.random.default_rng(5)
    A1, A2 = rng.normal(size=(2, 6)), rng.normal(size=(3, 6))
    p = assemble(
        np.eye(6),
        np.zeros(6),
        [(np.full(6, -1.0), np.full(6, 2.0)), (np.full(6, -3.0), np.full(6, 1.0))],
        [(A1, np.ones(2), ("a", "b")), (A2, np.zeros(3), ("c", "d", "e"))],
    )
    np.testing.assert_array_equal(p.A, np.vstack([A1, A2]))
    assert p.row_names == ("a", "b", "c", "d", "e") and p.m == 5
    np.testing.assert_array_equal(p.lb, -1.0)
    np.testing.assert_array_equal(p.ub, 1.0)


def test_qpsolvers_backend_agrees_with_daqp() -> None:
    qpsolvers = pytest.importorskip("qpsolvers")
    backend = next(
        (b for b in ("clarabel", "quadprog", "daqp") if b in qpsolvers.available_solvers), None
    )
    if backend is None:
        pytest.skip("no qpsolvers backend")
    rng = np.random.default_rng(3)
    for _ in range(10):
        p = _random_problem(rng)
        a = make_solver("daqp").solve(p)
        b = make_solver(f"qpsolvers:{backend}").solve(p)
        assert b.ok
        np.testing.assert_allclose(a.x, b.x, atol=1e-4)


def test_unknown_solver_is_an_error() -> None:
    with pytest.raises(SolverError, match="unknown solver"):
        make_solver("cvxgen")
    with pytest.raises(SolverError, match="not installed"):
        make_solver("qpsolvers:nonexistent")
