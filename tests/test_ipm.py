"""The interior-point QP solver (mpc/ipm.py): analytic answers, the KKT conditions of random QPs, honest failure."""

from __future__ import annotations

import casadi as ca
import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from mpc.ipm import InteriorPointQP, RowKinds


def solve(H, g, A, lba, uba, lbx, ubx, *, kinds=None, x0=None, max_iter=60):
    H, A = np.atleast_2d(np.asarray(H, float)), np.asarray(A, float).reshape(-1, len(g))
    hs = ca.DM(H).sparsity() + ca.Sparsity.diag(H.shape[0])
    a_sp = ca.DM(A).sparsity() if A.size else ca.Sparsity(*A.shape)
    qp = InteriorPointQP("t", hs, a_sp, kinds=kinds)
    n = H.shape[0]
    return qp.solve(h=H, g=g, a=A, lba=lba, uba=uba, lbx=lbx, ubx=ubx,
                    x0=np.zeros(n) if x0 is None else x0, max_iter=max_iter)


def kkt_error(H, g, A, lba, uba, lbx, ubx, sol) -> float:
    """The largest violation of the KKT conditions (CasADi's sign convention) by an answer.

    Stationarity and complementarity (a multiplier times its row's distance
    to the bound) are relative to the size of the gradient, feasibility is
    absolute.
    """
    x, la, lx = sol["x"], sol["lam_a"], sol["lam_x"]
    z = A @ x
    scale = 1.0 + np.max(np.abs(g))
    stationarity = np.max(np.abs(H @ x + g + A.T @ la + lx)) / scale
    feasibility = max(np.max(np.maximum(0, lba - z), initial=0), np.max(np.maximum(0, z - uba), initial=0),
                      np.max(np.maximum(0, lbx - x)), np.max(np.maximum(0, x - ubx)))
    # a positive multiplier only at an upper bound, a negative one only at a lower bound
    comp = 0.0
    for lam, v, lo, up in ((la, z, lba, uba), (lx, x, lbx, ubx)):
        with np.errstate(invalid="ignore"):
            comp = max(comp, np.max(np.where(lam > 0, np.abs(up - v) * lam, 0), initial=0),
                       np.max(np.where(lam < 0, np.abs(v - lo) * -lam, 0), initial=0))
    return max(stationarity, feasibility, comp / scale)


def test_docstring_example_and_a_bound_multiplier():
    # min (x - 3)^2 subject to x <= 1: x = 1, and the bound carries d/dx = 2 (x - 3) = -4
    sol = solve([[2.0]], [-6.0], np.zeros((1, 1)), [-np.inf], [np.inf], [-np.inf], [1.0])
    assert sol["success"]
    assert sol["x"][0] == pytest.approx(1.0, abs=1e-7)
    assert sol["lam_x"][0] == pytest.approx(4.0, rel=1e-6)


def test_equalities_and_a_fixed_variable():
    # min x0^2 + x1^2 + x2^2 subject to x0 + x1 = 2, x2 fixed at 0.5: x = (1, 1, 0.5)
    H = 2 * np.eye(3)
    sol = solve(H, np.zeros(3), [[1.0, 1.0, 0.0]], [2.0], [2.0], [-np.inf, -np.inf, 0.5], [np.inf, np.inf, 0.5])
    assert sol["success"]
    np.testing.assert_allclose(sol["x"], [1.0, 1.0, 0.5], atol=1e-7)
    assert sol["lam_a"][0] == pytest.approx(-2.0, rel=1e-6)  # d/dx0 (x0^2) = 2 against the row's pull
    assert sol["lam_x"][2] == pytest.approx(-1.0, rel=1e-6)


def test_an_infeasible_problem_is_not_converged():
    # x <= -1 by its bound and x >= 1 by a row
    sol = solve([[1.0]], [0.0], [[1.0]], [1.0], [np.inf], [-np.inf], [-1.0], max_iter=40)
    assert not sol["success"]
    assert sol["iterations"] == 40


def test_a_bound_the_row_cannot_have_fails_the_solve():
    # the row is declared free of lower bounds and is given one
    kinds = RowKinds((False, True), (True, True), (False, True))
    sol = solve([[1.0]], [0.0], [[1.0]], [0.0], [1.0], [-1.0], [1.0], kinds=kinds, max_iter=5)
    assert not sol["success"]
    assert sol["residual"] == np.inf


@pytest.mark.parametrize("bad, message", [
    (lambda: InteriorPointQP("t", ca.Sparsity.dense(2, 2), ca.Sparsity.dense(1, 3)), "H is 2x2, A has 3 columns"),
    (lambda: InteriorPointQP("t", ca.Sparsity.dense(2, 2), ca.Sparsity.dense(1, 2),
                             kinds=RowKinds.general(2)), "must describe the 3 rows"),
])
def test_bad_structure_is_refused(bad, message):
    with pytest.raises(ValueError, match=message):
        bad()


def qp_from_seed(seed: int) -> tuple[np.ndarray, ...]:
    """A strictly convex QP that is feasible by construction (its bounds hold around a chosen point), some of its
    bounds infinite, some rows equalities; (H, g, A, lba, uba, lbx, ubx)."""
    rng = np.random.default_rng(seed)
    n, m = int(rng.integers(1, 8)), int(rng.integers(0, 7))
    M = rng.normal(size=(n, n))
    H = M @ M.T * rng.choice([0.0, 1.0]) + np.diag(rng.uniform(0.05, 3.0, n))
    g = rng.normal(size=n) * 10 ** rng.uniform(-2, 3)
    A = rng.normal(size=(m, n)) * (rng.random((m, n)) < 0.6)
    x_f = rng.normal(size=n)
    bounds = []
    for v in (A @ x_f, x_f):
        lo, up = v - rng.uniform(0, 2, v.size), v + rng.uniform(0, 2, v.size)
        lo[rng.random(v.size) < 0.25] = -np.inf
        up[rng.random(v.size) < 0.25] = np.inf
        eq = rng.random(v.size) < 0.15
        lo[eq] = up[eq] = v[eq]
        bounds += [lo, up]
    return (H, g, A if m else np.zeros((0, n)), *bounds)


@settings(max_examples=60, deadline=None)
@given(st.integers(0, 2**31 - 1).map(qp_from_seed))
def test_an_answer_said_to_be_converged_meets_the_kkt_conditions(qp):
    # the tolerance holds on the equilibrated problem: back in the problem's own scaling the conditions hold to
    # some 1e-4 of the gradient's size; a wrong answer is off by the order of 1
    H, g, A, lba, uba, lbx, ubx = qp
    sol = solve(H, g, A, lba, uba, lbx, ubx)
    if sol["success"]:
        assert np.all(np.isfinite(sol["x"]))
        assert kkt_error(H, g, A, lba, uba, lbx, ubx, sol) < 1e-3
    else:
        assert sol["iterations"] == 60 and not sol["residual"] <= 1e-8


def test_random_convex_qps_converge():
    # Mehrotra's method without a globalisation can cycle: what does not converge says so (not converged: the
    # controller applies its fallback). Measured: 4 of 2000 further seeded QPs; none of the MPC's QPs of the
    # shipped scenarios
    results = [solve(*qp_from_seed(seed)) for seed in range(200)]
    converged = sum(r["success"] for r in results)
    assert converged >= 0.97 * len(results), converged
