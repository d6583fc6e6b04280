"""A primal-dual interior-point QP solver written as CasADi functions: the same numbers on the VM and in C.

The MPC's QP (:attr:`mpc.traction.TractionMPC.qp_data`) is solved in real
time, so what matters is its slowest sample. An active-set solver (qrqp)
needs one iteration from a good warm start, but 20 to 40 from a cold one
when the active set has moved (a brake applied, the road changed, sensor
noise), at about 30 us each. An interior-point method takes about the same
number of iterations whatever the active set: 6 to 15 on every QP the
shipped noisy scenarios' controllers solve, about 13 us each in C.

The solver is three CasADi functions of plain vectors, so one loop drives
them on CasADi's VM (:meth:`InteriorPointQP.solve`, the Python controller)
and in generated C (:mod:`mpc.compiled`, ``tiremodel codegen``) with the
same arithmetic:

- :attr:`InteriorPointQP.setup` ``(h, g, a, lba, uba, lbx, ubx, x0) -> (state, data)``:
  the problem equilibrated (Ruiz) and the starting point;
- :attr:`InteriorPointQP.iteration` ``(state, data) -> (next, residual)``:
  the largest KKT residual of ``state`` and Mehrotra's predictor-corrector
  step from it (one sparse LDL factorisation, two solves), written out in SX;
- :attr:`InteriorPointQP.finish` ``(state, data) -> (x, lam_x, lam_a)``: the
  answer and its multipliers in the problem's own scaling.

The loop stops at the first state whose residual is at most the tolerance
(converged) or after the iteration budget (not converged). Setup and finish
are MX graphs over per-row SX functions mapped along runs of rows (compact
C, run once per solve); the iteration is one SX function, twice as fast as
the same graph in MX.

The problem is CasADi's conic form::

    minimise    1/2 x' H x + g' x
    subject to  lba <= A x <= uba,   lbx <= x <= ubx

A row (of ``A`` or of the bounds) with equal finite bounds is an equality,
an infinite bound is absent; this is decided per row from the bound values
at run time. :class:`RowKinds` can say which rows can never have a lower
bound, an upper bound or be an equality, and those terms are left out of
the code altogether.

Method
------
Every row ``z_i`` (``A x`` then ``x``) with a finite lower bound has a slack
``s_l = z - l >= 0`` and a multiplier ``lam_l >= 0``, likewise above; an
equality row has a free multiplier ``y``. The Newton step of the perturbed
KKT conditions, the slacks and bound multipliers eliminated, solves the
quasi-definite system ::

    [ H + D_x + d_p I    A'  ] [dx]   [r_x]
    [ A                 -W   ] [dv] = [r_a]

``D_x`` holds the bounds' ``lam/s`` (``1/d_e`` for a fixed variable) and ``W``
the rows' ``s/lam`` (``d_e`` for an equality). The regularisations ``d_p``
and ``d_e`` change the step, not the point it converges to: each iteration
recomputes the residuals exactly.

Mehrotra's method has no globalisation and can cycle: a solve that does not
converge within its budget says so (about 2 random QPs in 1000; none of the
MPC's QPs on the shipped scenarios).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import casadi as ca
import numpy as np

from tiremodel.fastcall import BufferedFunction

__all__ = ["InteriorPointOptions", "RowKinds", "InteriorPointQP"]


@dataclass(frozen=True)
class InteriorPointOptions:
    """Settings of :class:`InteriorPointQP`.

    Attributes
    ----------
    tolerance : float
        Largest residual of the equilibrated problem's KKT conditions
        (stationarity, the rows' bounds, the mean complementarity) at which
        the loop stops.
    step_fraction : float
        Fraction of the distance to the bounds a step may go (0 < . < 1).
    primal_regularisation, equality_regularisation : float
        ``d_p`` and ``d_e`` of the Newton system.
    scaling_passes : int
        Passes of Ruiz's equilibration of the KKT matrix (the MPC's
        variables are torques of 1e3 N*m beside slips of 1e-2 m/s).
    start_slack, start_multiplier : float
        The start: each slack is its row's distance to its bound, at least
        ``start_slack``; each bound multiplier ``start_multiplier`` (of the
        equilibrated problem). 0.1 and 0.1 took the fewest iterations on the
        shipped scenarios' hardest QPs (15 at most, against 17 for 1 and 1).
    """

    tolerance: float = 1e-8
    step_fraction: float = 0.995
    primal_regularisation: float = 1e-10
    equality_regularisation: float = 1e-10
    scaling_passes: int = 3
    start_slack: float = 0.1
    start_multiplier: float = 0.1


@dataclass(frozen=True)
class RowKinds:
    """Which rows of ``[A x; x]`` can have a lower bound, an upper bound, or be an equality (True: can).

    A row that can be none of them is free. The values decide at run time
    what a row is; a row whose bounds are not of a kind it can have makes
    the solve fail (:meth:`InteriorPointQP.solve`: not converged).
    """

    lower: tuple[bool, ...]
    upper: tuple[bool, ...]
    equality: tuple[bool, ...]

    @classmethod
    def general(cls, rows: int) -> RowKinds:
        """Every row can be anything."""
        return cls((True,) * rows, (True,) * rows, (True,) * rows)


ROW = ("s_l", "s_u", "lam_l", "lam_u", "y")
"""The iterate of one row of ``[A x; x]``: its slacks, bound multipliers and equality multiplier."""
ROW_DATA = ("l", "u", "eq", "has_l", "has_u")
"""What one row is: its bounds (0 where absent) and whether it is an equality, bounded below, bounded above."""


@dataclass
class _Layout:
    """Where things are in the state and data vectors."""

    n: int
    m: int
    nnz_h: int
    nnz_a: int
    sizes: dict[str, int] = field(default_factory=dict)

    def __post_init__(self) -> None:
        self.sizes = {"h": self.nnz_h, "g": self.n, "a": self.nnz_a, "rows": len(ROW_DATA) * self.rows,
                      "misfit": 1, "d": self.n, "e": self.m, "c": 1}

    @property
    def rows(self) -> int:
        return self.m + self.n

    @property
    def n_state(self) -> int:
        return self.n + len(ROW) * self.rows

    @property
    def n_data(self) -> int:
        return sum(self.sizes.values())


class InteriorPointQP:
    """The interior-point solver of the QPs with Hessian sparsity ``h`` and constraint sparsity ``a``.

    The functions are CasADi MX graphs over small SX functions mapped along
    the rows, the sparse products and CasADi's sparse LDL factorisation, so
    the generated C is loops, a few thousand lines whatever the size.

    Parameters
    ----------
    name : str
        Prefix of the CasADi functions (and their C symbols).
    h, a : casadi.Sparsity
        Sparsity of ``H`` (symmetric, n x n) and of ``A`` (m x n).
    options : InteriorPointOptions, optional
    kinds : RowKinds, optional
        What the rows can be (default: anything).

    Examples
    --------
    >>> import casadi as ca
    >>> qp = InteriorPointQP("qp", ca.Sparsity.diag(2), ca.Sparsity.dense(1, 2))
    >>> sol = qp.solve(h=ca.DM.eye(2) * 2, g=[-2, -5], a=ca.DM([[1, 1]]), lba=-ca.inf, uba=1,
    ...                lbx=[0, 0], ubx=[ca.inf, ca.inf], x0=[0, 0], max_iter=30)
    >>> bool(sol["success"]), [round(float(v), 6) for v in sol["x"]]
    (True, [0.0, 1.0])
    """

    def __init__(self, name: str, h: ca.Sparsity, a: ca.Sparsity, options: InteriorPointOptions | None = None,
                 kinds: RowKinds | None = None) -> None:
        self.options = opt = options or InteriorPointOptions()
        n, m = a.size2(), a.size1()
        if h.size1() != n or h.size2() != n:
            raise ValueError(f"{name}: H is {h.size1()}x{h.size2()}, A has {n} columns")
        self.layout = lay = _Layout(n, m, h.nnz(), a.nnz())
        self.kinds = kinds = kinds or RowKinds.general(lay.rows)
        if not all(len(k) == lay.rows for k in (kinds.lower, kinds.upper, kinds.equality)):
            raise ValueError(f"{name}: RowKinds must describe the {lay.rows} rows of [A x; x]")
        self.h_sparsity, self.a_sparsity = h, a
        self._i_e = [i for i in range(m) if kinds.equality[i]]  # rows of A kept below in the Newton matrix
        self._i_c = [i for i in range(m) if not kinds.equality[i]]  # rows of A condensed into the top left
        # the rows in runs of what they can be: each run has its own code, in which the absent kinds' terms are
        # gone, and a run of free rows has nothing to do
        runs: list[tuple[tuple[bool, bool, bool], int, int]] = []
        for i in range(lay.rows):
            key = (kinds.lower[i], kinds.upper[i], kinds.equality[i])
            if runs and runs[-1][0] == key:
                runs[-1] = (key, runs[-1][1], i + 1)
            else:
                runs.append((key, i, i + 1))
        pieces = {key: _row_functions(key, name) for key in {key for key, _, _ in runs} if any(key)}
        self._groups: list[tuple[dict[str, ca.Function] | None, int, int]] = [
            (({k: f.map(stop - start) for k, f in pieces[key].items()} if any(key) else None), start, stop)
            for key, start, stop in runs]
        self._row_pieces = _row_functions((True, True, True), name)  # (the parts' output sizes)
        self._rows = {k: f.map(lay.rows) for k, f in _row_setup_functions(name, opt).items()}
        self._newton = self._newton_functions(name)
        self._build_setup(name)
        self._build_iteration(name)
        self._build_finish(name)
        self._calls = [BufferedFunction(f) for f in (self.setup, self.iteration, self.finish)]

    # -- the three functions ---------------------------------------------------------------
    def _unpack(self, data: Any) -> dict[str, Any]:
        sym = type(data)
        pieces, at = {}, 0
        for key, size in self.layout.sizes.items():
            pieces[key] = data[at:at + size]
            at += size
        pieces["H"] = sym(self.h_sparsity, pieces["h"])
        pieces["A"] = sym(self.a_sparsity, pieces["a"])
        pieces["Q"] = ca.reshape(pieces["rows"], len(ROW_DATA), self.layout.rows)
        return pieces

    def _newton_functions(self, name: str) -> tuple[ca.Function, ca.Function, ca.Function]:
        """The Newton matrix from the data and the rows' ``D`` (SX: its entries written out), its sparse LDL
        factorisation (SX, the pattern and a fill-reducing order fixed here) and the solve with the factors.

        A row of A that cannot be an equality is condensed into the top left
        (``A_c' D A_c``), the others stay below (``A_e``, ``-W``).
        """
        lay, opt = self.layout, self.options
        m = lay.m
        i_e, i_c = self._i_e, self._i_c
        h_nz, a_nz = ca.SX.sym("h", lay.nnz_h), ca.SX.sym("a", lay.nnz_a)
        D, eq, W_e = ca.SX.sym("D", lay.rows), ca.SX.sym("eq", lay.rows), ca.SX.sym("W", len(i_e))
        H, A = ca.SX(self.h_sparsity, h_nz), ca.SX(self.a_sparsity, a_nz)
        top = H + ca.diag(D[m:] + eq[m:] / opt.equality_regularisation + opt.primal_regularisation)
        if i_c:
            A_c = A[i_c, :]
            top = top + ca.mtimes(A_c.T, ca.mtimes(ca.diag(D[i_c]), A_c))
        K = ca.blockcat([[top, A[i_e, :].T], [A[i_e, :], ca.diag(-W_e)]]) if i_e else top
        K = ca.triu(K)  # the factorisation reads one triangle
        kkt = ca.Function(f"{name}_kkt", [h_nz, a_nz, D, eq, W_e], [ca.vec(K.nz[:])])
        K_nz = ca.SX.sym("K", K.nnz())
        K_sym = ca.SX(K.sparsity(), K_nz)
        K_sym = K_sym + ca.tril(K_sym.T, False)
        L_d, L_t, order = ca.ldl(K_sym, True)
        factorise = ca.Function(f"{name}_factorise", [K_nz], [L_d, ca.vec(L_t.nz[:])])
        d_s, t_s, b = ca.SX.sym("L_d", L_d.numel()), ca.SX.sym("L_t", L_t.nnz()), ca.SX.sym("b", K.size1())
        substitute = ca.Function(f"{name}_substitute", [d_s, t_s, b],
                                 [ca.ldl_solve(b, d_s, ca.SX(L_t.sparsity(), t_s), order)])
        return kkt, factorise, substitute

    def _build_setup(self, name: str) -> None:
        lay, h, a = self.layout, self.h_sparsity, self.a_sparsity
        n, m = lay.n, lay.m
        h_nz, a_nz, g = ca.MX.sym("h", h.nnz()), ca.MX.sym("a", a.nnz()), ca.MX.sym("g", n)
        lba, uba, lbx, ubx, x0 = (ca.MX.sym(k, s) for k, s in (("lba", m), ("uba", m), ("lbx", n), ("ubx", n),
                                                                 ("x0", n)))
        H, A = ca.MX(h, h_nz), ca.MX(a, a_nz)
        d, e, c = _equilibrate(H, A, g, self.options.scaling_passes)
        Hs = ca.project(c * ca.mtimes(ca.diag(d), ca.mtimes(H, ca.diag(d))), h)
        As = ca.project(ca.mtimes(ca.diag(e), ca.mtimes(A, ca.diag(d))), a)
        scale = ca.vertcat(e, 1.0 / d)
        lo, up = scale * ca.vertcat(lba, lbx), scale * ca.vertcat(uba, ubx)
        k = self.kinds
        kinds = ca.DM([list(map(float, c)) for c in (k.lower, k.upper, k.equality)])
        Q, misfit = self._rows["kind"](lo.T, up.T, kinds)
        xs = x0 / d
        z = ca.vertcat(ca.mtimes(As, xs), xs)
        R = self._rows["start"](Q, z.T)
        state = ca.vertcat(xs, ca.vec(R))
        data = ca.vertcat(ca.vec(Hs.nz[:]), c * d * g, ca.vec(As.nz[:]), ca.vec(Q), ca.sum2(misfit), d, e, c)
        self.setup = ca.Function(f"{name}_setup", [h_nz, g, a_nz, lba, uba, lbx, ubx, x0], [state, data],
                                 ["h", "g", "a", "lba", "uba", "lbx", "ubx", "x0"], ["state", "data"])

    def _by_group(self, part: str, *args: Any, fill: tuple[float, ...] = ()) -> list[Any]:
        """Row function ``part`` of each run of rows on its columns of ``args`` (one column per row of
        ``[A x; x]``), the runs' results side by side; a free run's are ``fill`` (0 where not given)."""
        shapes = [self._row_pieces[part].sparsity_out(k).size1() for k in range(self._row_pieces[part].n_out())]
        sym = type(args[0])
        outputs: list[list[Any]] = [[] for _ in shapes]
        for functions, start, stop in self._groups:
            if functions is None:
                values = [sym(ca.DM.ones(size, stop - start) * (fill[k] if k < len(fill) else 0.0))
                          for k, size in enumerate(shapes)]
            else:
                out = functions[part](*[v[:, start:stop] for v in args])
                values = list(out) if isinstance(out, (list, tuple)) else [out]
            for k, v in enumerate(values):
                outputs[k].append(v)
        return [ca.horzcat(*v) for v in outputs]

    def _build_iteration(self, name: str) -> None:
        lay, opt = self.layout, self.options
        n, m, rows = lay.n, lay.m, lay.rows
        i_e, i_c = self._i_e, self._i_c
        # written out in SX: the whole iteration is one C function without temporaries between its steps
        # (twice as fast as the MX graph of the same steps), compiled at -Og (mpc.compiled: -O2 takes seconds)
        sym = ca.SX
        state, data = sym.sym("state", lay.n_state), sym.sym("data", lay.n_data)
        P = self._unpack(data)
        H, A, g, Q = P["H"], P["A"], P["g"], P["Q"]
        x, R = state[:n], ca.reshape(state[n:n + len(ROW) * rows], len(ROW), rows)
        eq, hl, hu = Q[2, :], Q[3, :], Q[4, :]
        # the row functions take one column a row; the QP's products one row of [A x; x] an entry (*_q)
        z = ca.vertcat(ca.mtimes(A, x), x).T
        nu, r_e, r_l, r_u, D, comp, worst, inv_l, inv_u = self._by_group("residual", R, Q, z)
        nu_q, r_e_q, D_q, eq_q = nu.T, r_e.T, D.T, eq.T
        r_d = ca.mtimes(H, x) + g + nu_q[m:] + (ca.mtimes(A.T, nu_q[:m]) if m else 0)
        n_ineq = ca.fmax(1.0, ca.sum2(hl) + ca.sum2(hu))
        mu = ca.sum2(comp) / n_ineq
        residual = ca.fmax(ca.fmax(ca.mmax(ca.fabs(r_d)), ca.mmax(worst)), mu)
        # a row of a kind it cannot be, or an iterate gone non-finite (an infeasible problem diverges): no answer
        finite = ca.fabs(ca.sum1(state) + mu) < ca.inf
        residual = ca.if_else(ca.logic_and(P["misfit"] == 0, finite), residual, ca.inf)
        # the Newton matrix, factorised once for the predictor and the corrector (:meth:`_newton_functions`)
        d_e = opt.equality_regularisation
        W_e = ca.if_else(eq_q[i_e] > 0, d_e, 1.0 / ca.fmax(D_q[i_e], 1e-20)) if i_e else sym(0, 1)
        kkt, factorise, substitute = self._newton
        L_d, L_t = factorise(kkt(P["h"], P["a"], D_q, eq_q, W_e))
        A_c = A[i_c, :]

        def direction(c_l: Any, c_u: Any) -> tuple[Any, ...]:
            """The step that aims the complementarity products at ``s*lam + c`` (c = target - s*lam)."""
            q = self._by_group("rhs", R, Q, r_l, r_u, inv_l, inv_u, c_l, c_u)[0].T
            rhs_x = -r_d - q[m:] - eq_q[m:] * r_e_q[m:] / d_e
            if i_c:
                rhs_x = rhs_x - ca.mtimes(A_c.T, q[i_c])
            rhs = ca.vertcat(rhs_x, ca.if_else(eq_q[i_e] > 0, -r_e_q[i_e], -W_e * q[i_e])) if i_e else rhs_x
            sol = substitute(L_d, L_t, rhs)
            dx = sol[:n]
            dv = sym.zeros(m)
            if i_e:
                dv[i_e] = sol[n:]
            dv = ca.vertcat(dv, (dx + r_e_q[m:]) / d_e).T
            dz = ca.vertcat(ca.mtimes(A, dx), dx).T
            dR, ratio_p, ratio_d = self._by_group("step", R, Q, r_l, r_u, inv_l, inv_u, c_l, c_u, dz, dv,
                                                  fill=(0.0, 2.0, 2.0))  # a free row never limits a step
            return dx, dR, ca.fmin(1.0, ca.mmin(ratio_p)), ca.fmin(1.0, ca.mmin(ratio_d))

        sl, su, ll, lu = R[0, :], R[1, :], R[2, :], R[3, :]
        dx, dR, a_p, a_d = direction(-sl * ll, -su * lu)
        mu_aff = ca.sum2(hl * (sl + a_p * dR[0, :]) * (ll + a_d * dR[2, :])
                         + hu * (su + a_p * dR[1, :]) * (lu + a_d * dR[3, :])) / n_ineq
        target = ca.fmin(1.0, (mu_aff / ca.fmax(mu, 1e-300)) ** 3) * mu
        dx, dR, a_p, a_d = direction(target - sl * ll - dR[0, :] * dR[2, :], target - su * lu - dR[1, :] * dR[3, :])
        # the primal and the dual step each as long as it may go (one length for both, or that length after a
        # rise of the residual, made one QP of onto_ice_mpc_high_noise cycle between 0.1 and 0.01 for 50
        # iterations; undoing an iteration that raised the residual tenfold, tried, costs a third more work
        # an iteration for one random QP in a thousand fewer left unconverged)
        a_p, a_d = opt.step_fraction * a_p, opt.step_fraction * a_d
        steps = ca.vertcat(a_p, a_p, a_d, a_d, a_d)
        new = ca.vertcat(x + a_p * dx, ca.vec(R + ca.repmat(steps, 1, rows) * dR))
        self.iteration = ca.Function(f"{name}_iteration", [state, data], [new, residual],
                                     ["state", "data"], ["next", "residual"])

    def _build_finish(self, name: str) -> None:
        lay = self.layout
        n, m, rows = lay.n, lay.m, lay.rows
        state, data = ca.MX.sym("state", lay.n_state), ca.MX.sym("data", lay.n_data)
        P = self._unpack(data)
        x, R = state[:n], ca.reshape(state[n:n + len(ROW) * rows], len(ROW), rows)
        nu, on, bound = (v.T for v in self._by_group("active", R, P["Q"]))
        d, e, c = P["d"], P["e"], P["c"]
        x = ca.if_else(on[m:] > 0, bound[m:], x)  # a variable at its bound is put on it
        self.finish = ca.Function(f"{name}_finish", [state, data], [d * x, nu[m:] / (d * c), e * nu[:m] / c if m else ca.MX(0, 1)],
                                  ["state", "data"], ["x", "lam_x", "lam_a"])

    # -- the loop ----------------------------------------------------------------------
    def solve(self, *, h: Any, g: Any, a: Any, lba: Any, uba: Any, lbx: Any, ubx: Any, x0: Any,
              max_iter: int) -> dict[str, Any]:
        """Solve one QP on CasADi's VM, at most ``max_iter`` iterations (the loop of the compiled step).

        Returns
        -------
        dict
            ``x``, ``lam_x``, ``lam_a`` (arrays), ``iterations`` (int),
            ``success`` (bool: the residual reached the tolerance) and
            ``residual`` (float, of the equilibrated problem).
        """
        setup, iteration, finish = self._calls
        state, data = setup(_nonzeros(h, self.h_sparsity), g, _nonzeros(a, self.a_sparsity), lba, uba, lbx, ubx, x0)
        state, data = state.ravel().copy(), data.ravel().copy()
        iterations, residual = 0, np.inf
        while True:
            new, res = iteration(state, data)
            residual = float(res[0, 0])
            if residual <= self.options.tolerance or iterations >= max_iter:
                break
            state = new.ravel().copy()
            iterations += 1
        x, lam_x, lam_a = (v.ravel().copy() for v in finish(state, data))
        return {"x": x, "lam_x": lam_x, "lam_a": lam_a, "iterations": iterations,
                "success": residual <= self.options.tolerance, "residual": residual}


def _row_setup_functions(name: str, opt: InteriorPointOptions) -> dict[str, ca.Function]:
    """The setup's per-row SX functions: what a row is (``kind``) and where it starts (``start``)."""
    q, z = ca.SX.sym("kind", len(ROW_DATA)), ca.SX.sym("z")
    l0, u0, hl, hu = q[0], q[1], q[3], q[4]
    # what a row is, from its bounds and what it can be
    lo, up, may = ca.SX.sym("lo"), ca.SX.sym("up"), ca.SX.sym("can", 3)
    fl, fu = ca.fabs(lo) < ca.inf, ca.fabs(up) < ca.inf
    is_eq = ca.logic_and(ca.logic_and(fl, fu), lo == up)
    e_ = ca.logic_and(may[2], is_eq)
    l_ = ca.logic_and(may[0], ca.logic_and(fl, ca.logic_not(is_eq)))
    u_ = ca.logic_and(may[1], ca.logic_and(fu, ca.logic_not(is_eq)))
    misfit = ca.logic_or(ca.logic_and(is_eq, ca.logic_not(may[2])),
                         ca.logic_or(ca.logic_and(ca.logic_and(fl, ca.logic_not(is_eq)), ca.logic_not(may[0])),
                                     ca.logic_and(ca.logic_and(fu, ca.logic_not(is_eq)), ca.logic_not(may[1]))))
    kind = ca.vertcat(ca.if_else(ca.logic_or(l_, e_), lo, 0.0), ca.if_else(u_, up, 0.0), e_, l_, u_)
    return {
        "kind": ca.Function(f"{name}_row_kind", [lo, up, may], [kind, misfit]),
        # every slack at least start_slack (the problem is equilibrated), every multiplier start_multiplier
        "start": ca.Function(f"{name}_row_start", [q, z],
                             [ca.vertcat(ca.if_else(hl, ca.fmax(z - l0, opt.start_slack), 1.0),
                                         ca.if_else(hu, ca.fmax(u0 - z, opt.start_slack), 1.0),
                                         opt.start_multiplier, opt.start_multiplier, 0.0)]),
    }


def _row_functions(can: tuple[bool, bool, bool], name: str) -> dict[str, ca.Function]:
    """The per-row pieces of the method as SX functions of one row, for rows that can have a lower bound, an
    upper bound, be an equality as ``can`` says (the terms of the others are constant zeros and vanish)."""
    r, q = ca.SX.sym("row", len(ROW)), ca.SX.sym("kind", len(ROW_DATA))
    sl, su, ll, lu, y = (r[i] for i in range(len(ROW)))
    l0, u0 = q[0], q[1]
    eq, hl, hu = (q[2] if can[2] else ca.SX(0)), (q[3] if can[0] else ca.SX(0)), (q[4] if can[1] else ca.SX(0))
    z, r_l, r_u, c_l, c_u, dz, dv = (ca.SX.sym(k) for k in ("z", "r_l", "r_u", "c_l", "c_u", "dz", "dv"))
    inv_l, inv_u = ca.SX.sym("inv_l"), ca.SX.sym("inv_u")
    tag = "".join(k for k, c in zip("lue", can) if c)
    out: dict[str, ca.Function] = {}
    # the residuals of the row's conditions, its multiplier, its entry of the Newton matrix, 1/s
    il, iu = (1.0 / sl if can[0] else ca.SX(0)), (1.0 / su if can[1] else ca.SX(0))
    nu = eq * y + hu * lu - hl * ll
    re_, rl_, ru_ = eq * (z - l0), hl * (z - l0 - sl), hu * (u0 - z - su)
    worst = ca.fmax(ca.fabs(re_), ca.fmax(ca.fabs(rl_), ca.fabs(ru_)))
    out["residual"] = ca.Function(f"{name}_row_residual_{tag}", [r, q, z],
                                  [nu, re_, rl_, ru_, hl * ll * il + hu * lu * iu, hl * sl * ll + hu * su * lu, worst,
                                   il, iu])
    # the row's part of the Newton step's right-hand side, for complementarity targets s*lam + c
    out["rhs"] = ca.Function(f"{name}_row_rhs_{tag}", [r, q, r_l, r_u, inv_l, inv_u, c_l, c_u],
                             [hu * (c_u - lu * r_u) * inv_u - hl * (c_l - ll * r_l) * inv_l])
    # the row's step from the step of its z, and how far it may go (beyond 1 where nothing limits it)
    dsl, dsu = hl * (dz + r_l), hu * (r_u - dz)
    dll, dlu = hl * (c_l - ll * dsl) * inv_l, hu * (c_u - lu * dsu) * inv_u
    big = ca.SX(2.0)
    ratio_p = ca.fmin(sl / ca.fmax(-dsl, 1e-300) if can[0] else big, su / ca.fmax(-dsu, 1e-300) if can[1] else big)
    ratio_d = ca.fmin(ll / ca.fmax(-dll, 1e-300) if can[0] else big, lu / ca.fmax(-dlu, 1e-300) if can[1] else big)
    out["step"] = ca.Function(f"{name}_row_step_{tag}", [r, q, r_l, r_u, inv_l, inv_u, c_l, c_u, dz, dv],
                              [ca.vertcat(dsl, dsu, dll, dlu, eq * dv), ratio_p, ratio_d])
    # the multiplier of an active row only (an inactive bound's lam is of the order of mu / s), and whether the
    # row sits on a bound (an interior point stops a hair inside it: the answer is put on it) and which
    at_l, at_u = ca.logic_and(hl, ll > sl), ca.logic_and(hu, lu > su)
    on = ca.logic_or(eq, ca.logic_or(at_l, at_u))
    out["active"] = ca.Function(f"{name}_row_active_{tag}", [r, q],
                                [eq * y + ca.if_else(at_u, lu, 0.0) - ca.if_else(at_l, ll, 0.0), on,
                                 ca.if_else(at_u, u0, l0)])
    return out


def _nonzeros(M: Any, sparsity: ca.Sparsity) -> np.ndarray:
    """The entries of matrix ``M`` (DM or array) at the nonzeros of ``sparsity``, column-major."""
    dm = M if isinstance(M, ca.DM) else ca.DM(np.asarray(M, dtype=float))
    return np.array(ca.project(dm, sparsity).nonzeros()) if dm.sparsity() != sparsity else np.array(dm.nonzeros())


def _equilibrate(H: ca.MX, A: ca.MX, g: ca.MX, passes: int) -> tuple[ca.MX, ca.MX, ca.MX]:
    """Ruiz's equilibration of ``[[H, A'], [A, 0]]``: column scales ``d``, row scales ``e``, cost scale ``c``.

    Each pass divides every column and row of the scaled matrix by the
    square root of its 2-norm, so that the norms approach 1; the cost is
    then scaled so that the Hessian's columns and the gradient are about 1.
    """
    n, m = A.size2(), A.size1()
    d, e = ca.MX.ones(n), ca.MX.ones(m)
    H2, A2 = H * H, A * A
    for _ in range(passes):
        # the 2-norms of the scaled columns and rows, from the squares of the entries
        squares = ca.mtimes((d * d).T, H2) + (ca.mtimes((e * e).T, A2) if m else 0)
        col = ca.sqrt(ca.densify(squares).T * (d * d))
        d_next = d / ca.sqrt(ca.if_else(col > 1e-12, col, 1.0))
        if m:
            row = ca.sqrt(ca.densify(ca.mtimes(A2, d * d)) * (e * e))
            e = e / ca.sqrt(ca.if_else(row > 1e-12, row, 1.0))
        d = d_next
    size = ca.fmax(ca.sum1(ca.sqrt(ca.densify(ca.mtimes((d * d).T, H2)).T * (d * d))) / n, ca.norm_inf(d * g))
    c = 1.0 / ca.if_else(size > 1e-12, size, 1.0)
    return d, e, c
