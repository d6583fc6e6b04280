"""TractionMPC's QP, sparse and condensed, solved by every conic plugin this CasADi has, on QPs of a closed loop.

Usage (from the repository root)::

    pip install -e ".[test]"
    python benchmarks/qp_solvers.py                                # onto_ice_mpc_high, every QP
    python benchmarks/qp_solvers.py --every 3 scenarios/braking/abs_snow_mpc_high.toml
    python benchmarks/qp_solvers.py --solvers qrqp,qpoases,daqp

1. The scenario runs in closed loop (``mpc.closed_loop.simulate_closed_loop``,
   the Python path) with every QP the controller solves recorded (its
   parameters, bounds and warm start); ``TractionMPC.qp_data`` turns each
   into the numbers of the QP as the controller builds it: states, torques
   and slip slacks as variables, the linearised dynamics as equality rows.
2. **Sparse**: each plugin gets a ``casadi.conic`` on the controller's
   sparsity and solves every recorded QP from the recorded warm start.
3. **Condensed**: per recorded QP the dynamics rows are used to eliminate
   the states (``X = S z + s``, ``z`` = torques and slacks), giving the dense
   QP ``min 1/2 z'(T'HT)z + ...`` over the slip and rate rows; each plugin
   solves it through ``casadi.conic`` (dense sparsity).
4. The reference is qpOASES on the sparse QP from a cold start (an active set
   solver's answer is exact at its vertex; IPOPT, which is also run, stays
   about 1e-6 N*m inside an active bound).

It prints per plugin and form: solves, failures (not successful or not
finite), per-solve wall time median / p99 / max [ms], iterations, and the
first torque's difference from the reference (median, max, how many beyond
1 N*m); qrqp's iteration cap (``max_iter`` 1000, its default, against 50);
and the sample with the largest condensed Hessian condition number: cond(H),
and every plugin's first torque there on both forms.
"""

from __future__ import annotations

import argparse
import os
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))  # the checkout's packages, whatever the installed finder says

import casadi as ca  # noqa: E402
import numpy as np  # noqa: E402

import mpc.closed_loop as closed_loop  # noqa: E402
from tiremodel.runner import quiet_casadi  # noqa: E402
from scenarios.format import load_scenario  # noqa: E402

PLUGINS = ("qrqp", "qpoases", "daqp", "osqp", "hpipm", "proxqp", "piqp", "ipqp", "ipopt")
"""Conic plugins run by default (``ipopt``: an ``nlpsol`` on the sparse QP, told it is a QP). Also loadable
here, and left out of the default because they are far slower on these QPs: ``highs`` and ``superscs`` (30
QPs not done in 60 s), ``fatrop`` (30 to 70 ms a solve, and it prints a timing table per solve); they run
with ``--solvers``. Not loadable: clarabel, ooqp, cplex, gurobi, mosek, xpress; cbc and clp take LPs only."""

OPTIONS = {
    "qrqp": {"print_iter": False, "print_header": False, "print_info": False},
    "qpoases": {"printLevel": "none"},
    "osqp": {"osqp": {"verbose": False, "eps_abs": 1e-7, "eps_rel": 1e-7, "max_iter": 10000}},  # the project's
    "highs": {"highs": {"output_flag": False}},
    "proxqp": {"proxqp": {"verbose": False}},
    "piqp": {"piqp": {"verbose": False}},
    "ipqp": {"print_iter": False, "print_header": False, "print_info": False},
    "superscs": {"superscs": {"verbose": 0}},
}


def load() -> str:
    with open("/proc/loadavg") as f:
        return " ".join(f.read().split()[:3])


class Recorder:
    """Stands in for the controller's QP (``TractionMPC._qp``): calls it and keeps every call's arguments."""

    def __init__(self, qp) -> None:
        self.qp = qp
        self.calls: list[dict[str, np.ndarray]] = []

    def __call__(self, solver, **args):
        call = {k: np.array(v, dtype=float, copy=True).ravel() for k, v in args.items()
                if v is not None and k not in ("lam", "max_iter")}
        if args.get("lam") is not None:
            call["lam_x0"], call["lam_g0"] = (np.array(v, dtype=float, copy=True).ravel() for v in args["lam"])
        self.calls.append(call)
        return self.qp(solver, **args)


def record(scn):
    """Run the closed loop (the Python path); the controller, its recorded QP calls, and the QPs it did not solve.

    The last: at every sample where the controller made the recovery move (the
    tire slipping beyond the traction band), the QP it would have solved had
    the observer said "rolling" (``TractionMPC.prepare`` with ``slipping`` 0),
    linearised at the rollout from the slipping state.
    """
    captured: dict = {"slipping": []}
    orig_build = closed_loop.build_controller

    def build(s):
        s = variant_python(s)
        out = orig_build(s)
        loop, ctl = out[0], out[1]
        captured["ctl"] = ctl
        captured["recorder"] = ctl._qp = Recorder(ctl._qp)  # private: the controller's QP

        def law(t, **kw):
            torque = ctl(t, **kw)
            if ctl.records[-1].status == "recovery":
                captured["slipping"].append((t, memory, kw))
            return torque

        def watch(t, **kw):
            nonlocal memory
            memory = ctl.memory.copy()
            return law(t, **kw)

        memory = ctl.memory.copy()
        loop.law = watch
        return out

    closed_loop.build_controller = build
    try:
        with quiet_casadi():
            closed_loop.simulate_closed_loop(scn)
    finally:
        closed_loop.build_controller = orig_build
    ctl = captured["ctl"]
    unsolved = []
    for t, memory, kw in captured["slipping"]:
        sample = np.array([t, kw["V_x"], kw["Omega"], kw["demand"], kw["N"], kw["M"][0], kw["M"][1], 0.0])
        _, _, _, w, p0, lbx, ubx, lbg, ubg, lam_x, lam_a = (np.asarray(v, dtype=float).ravel()
                                                           for v in ctl.prepare(memory, sample))
        call = {"x0": w, "p": np.concatenate([p0, w]), "lbx": lbx, "ubx": ubx, "lbg": lbg, "ubg": ubg}
        if memory[1]:
            call.update(lam_x0=lam_x, lam_g0=lam_a)
        unsolved.append((t, kw, call))
    return ctl, captured["recorder"].calls, unsolved


def variant_python(scn):
    """The scenario on the Python path (the compiled one calls no Python QP to record)."""
    from dataclasses import replace

    return replace(scn, controller={**scn.controller, "implementation": "python"})


class QP:
    """One recorded call as numbers: TractionMPC.qp_data's h, g, a, lba, uba and the call's bounds and warm start."""

    def __init__(self, ctl, call: dict[str, np.ndarray]) -> None:
        h, g, a, lba, uba = ctl.qp_data(call["p"], call["lbg"], call["ubg"])
        self.h, self.a = h, a
        self.g, self.lba, self.uba = (np.asarray(v, dtype=float).ravel() for v in (g, lba, uba))
        self.lbx, self.ubx, self.x0 = call["lbx"], call["ubx"], call["x0"]
        self.lam_x0, self.lam_a0 = call.get("lam_x0"), call.get("lam_g0")
        # the implicit-Euler defects at the linearisation point w_bar (the rollout): A_d w_bar + b_d
        n_x = 2 * ctl.config.horizon
        w_bar = call["p"][ctl.n_p0:]
        A_d = np.asarray(ca.densify(a))[:n_x]
        self.defect = float(np.max(np.abs(A_d @ w_bar - self.lba[:n_x])))

    def sparse_args(self, warm: bool = True) -> dict:
        args = {"h": self.h, "g": self.g, "a": self.a, "lba": self.lba, "uba": self.uba, "lbx": self.lbx,
                "ubx": self.ubx, "x0": self.x0}
        if warm and self.lam_x0 is not None:
            args.update(lam_x0=self.lam_x0, lam_a0=self.lam_a0)
        return args

    def condensed(self, n_x: int):
        """The states eliminated through the dynamics rows (the first ``n_x`` rows, equalities):
        (Hc, qc, Ac, lba, uba, lbz, ubz, z0) over z = [U, E]."""
        H, A = np.asarray(ca.densify(self.h)), np.asarray(ca.densify(self.a))
        q = self.g
        assert np.all(self.lba[:n_x] == self.uba[:n_x]), "the first 2H rows must be the dynamics"
        assert np.all(np.isinf(self.lbx[:n_x])) and np.all(np.isinf(self.ubx[:n_x])), "states must be free"
        A_x, A_z, c = A[:n_x, :n_x], A[:n_x, n_x:], -self.lba[:n_x]   # A_x X + A_z z + c = 0
        S = -np.linalg.solve(A_x, A_z)
        s = -np.linalg.solve(A_x, c)
        nz = H.shape[0] - n_x
        T = np.vstack([S, np.eye(nz)])
        t = np.concatenate([s, np.zeros(nz)])
        Hc = T.T @ H @ T
        Hc = 0.5 * (Hc + Hc.T)
        qc = T.T @ (H @ t + q)
        Ar = A[n_x:]
        off = Ar @ t
        return (Hc, qc, Ar @ T, self.lba[n_x:] - off, self.uba[n_x:] - off, self.lbx[n_x:], self.ubx[n_x:],
                self.x0[n_x:])


def build_solvers(ctl, nz: int, na: int, names):
    """{name: (sparse conic or an error, condensed conic or an error)}."""
    sp_h, sp_a = ctl.qp_data.sparsity_out(0), ctl.qp_data.sparsity_out(2)
    out = {}
    for name in names:
        opts = {"error_on_fail": False, **OPTIONS.get(name, {})}
        if name == "ipopt":
            out[name] = (IpoptQP(sp_h, sp_a, 1e-10), "nlpsol on the sparse form only")
            continue
        pair = []
        for form, sparsity in (("sparse", (sp_h, sp_a)),
                               ("condensed", (ca.Sparsity.dense(nz, nz), ca.Sparsity.dense(na, nz)))):
            try:
                pair.append(ca.conic(f"{name}_{form}", name, {"h": sparsity[0], "a": sparsity[1]}, opts))
            except RuntimeError as exc:
                pair.append(str(exc).strip().splitlines()[-1][:90])
        out[name] = tuple(pair)
    return out


class IpoptQP:
    """IPOPT on the QP data (h, a as parameters), told it is a QP; called like a conic."""

    def __init__(self, sp_h: ca.Sparsity, sp_a: ca.Sparsity, tol: float) -> None:
        n = sp_h.size1()
        x = ca.SX.sym("x", n)
        h, a, g = ca.SX.sym("h", sp_h), ca.SX.sym("a", sp_a), ca.SX.sym("g", n)
        p = ca.vertcat(*h.nonzeros(), g, *a.nonzeros())
        f = 0.5 * ca.bilin(h, x, x) + ca.dot(g, x)
        opts = {"print_time": False, "error_on_fail": False,
                "ipopt": {"print_level": 0, "sb": "yes", "tol": tol, "hessian_constant": "yes",
                          "jac_c_constant": "yes", "jac_d_constant": "yes", "max_iter": 3000}}
        self.solver = ca.nlpsol("ipopt_qp", "ipopt", {"x": x, "p": p, "f": f, "g": ca.mtimes(a, x)}, opts)

    def __call__(self, *, h, g, a, lba, uba, lbx, ubx, x0, lam_x0=None, lam_a0=None):
        p = np.concatenate([np.asarray(h.nonzeros()), g, np.asarray(a.nonzeros())])
        sol = self.solver(x0=x0, p=p, lbx=lbx, ubx=ubx, lbg=lba, ubg=uba)
        return {"x": sol["x"]}

    def stats(self):
        return self.solver.stats()


def reference(ctl) -> ca.Function:
    """qpOASES on the sparse QP, cold: an active-set solution is exact at its vertex (an interior point's,
    IPOPT's at tol 1e-12 included, stays about 1e-6 N*m inside an active torque bound)."""
    return ca.conic("reference", "qpoases", {"h": ctl.qp_data.sparsity_out(0), "a": ctl.qp_data.sparsity_out(2)},
                    {"error_on_fail": False, **OPTIONS["qpoases"]})


FEASIBILITY = 1e-6
"""An answer breaking a constraint or bound of its QP by more is a failure (the controller's QP_FEASIBILITY)."""


def violation(args: dict, x: np.ndarray) -> float:
    """The largest violation of the QP's rows and bounds by ``x``."""
    Ax = np.asarray(ca.mtimes(ca.DM(args["a"]), ca.DM(x))).ravel()
    return float(np.max(np.concatenate([args["lba"] - Ax, Ax - args["uba"], args["lbx"] - x, x - args["ubx"]])))


def solve(solver, args: dict, first: int) -> tuple[float, float, int, bool]:
    """(first torque, time ms, iterations, success) of one solve; ``first``: the index of U_0.

    Success: the solver says so, the answer is finite and within :data:`FEASIBILITY` of its constraints.
    """
    start = time.perf_counter()
    sol = solver(**args)
    ms = (time.perf_counter() - start) * 1e3
    st = solver.stats()
    x = np.asarray(sol["x"]).ravel()
    ok = bool(st.get("success", False)) and bool(np.all(np.isfinite(x))) and violation(args, x) <= FEASIBILITY
    return float(x[first]), ms, int(st.get("iter_count", -1)), ok


def condensed_args(d) -> dict:
    Hc, qc, Ac, lba, uba, lbz, ubz, z0 = d
    return {"h": Hc, "g": qc, "a": Ac, "lba": lba, "uba": uba, "lbx": lbz, "ubx": ubz, "x0": z0}


def slip_report(ctl, unsolved, solvers, names, n_x) -> None:
    """The QPs of the slipping samples (not solved by the controller, which makes the recovery move there)."""
    qps = [QP(ctl, c) for _, _, c in unsolved]
    cond = [np.linalg.cond(q.condensed(n_x)[0]) for q in qps]
    k = int(np.argmax(cond))
    t, kw, _ = unsolved[k]
    v_s = ctl.tire.params.tire_radius * kw["Omega"] - kw["V_x"]
    print(f"\n(cold: the sparse QP without the warm start's multipliers) the {len(qps)} samples where the tire slipped (the recovery move, no QP solved): the QP the controller "
          f"would have solved there, linearised at the rollout from the slipping state; cond(condensed H) median "
          f"{np.median(cond):.3g}, largest {cond[k]:.3g} at t = {t:.2f} s (V_x {kw['V_x']:.3f} m/s, v_s "
          f"{v_s:+.3f} m/s, demand {kw['demand']:.0f} N*m, mu_s belief {kw['M'][0]:.3f}; rollout defect "
          f"{qps[k].defect:.2g}):")
    cond_forms = [q.condensed(n_x) for q in qps]
    with quiet_casadi():
        ref_solver = reference(ctl)
        ref = np.array([(lambda r: r[0] if r[3] else np.nan)(solve(ref_solver, q.sparse_args(warm=False), n_x))
                        for q in qps])
        print(f"  reference (qpOASES sparse, cold): solved {int(np.sum(np.isfinite(ref)))} of {len(qps)}; "
              f"at the largest cond T0 = {ref[k]:.4f} N*m")
        for name in names:
            sparse, condensed = solvers[name]
            for form, solver in (("sparse", sparse), ("cold", sparse), ("condensed", condensed)):
                if isinstance(solver, str):
                    continue
                res = [solve(solver, q.sparse_args(warm=form == "sparse"), n_x) if form != "condensed" else
                       solve(solver, condensed_args(d), 0) for q, d in zip(qps, cond_forms)]
                T = np.array([r[0] for r in res])
                ok = np.array([r[3] for r in res])
                good = ok & np.isfinite(ref)
                dmax = float(np.max(np.abs(T[good] - ref[good]))) if good.any() else float("nan")
                print(f"  {name:<10} {form:<9} failed {int(np.sum(~ok)):>3} of {len(qps)}; |dT0| max {dmax:.2g} N*m; "
                      f"at the largest cond T0 = {T[k]:.4f} N*m {'ok' if ok[k] else 'FAILED'}")


def pct(v, q):
    return float(np.percentile(v, q)) if len(v) else float("nan")


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("file", nargs="?", default=str(ROOT / "scenarios/traction/onto_ice_mpc_high.toml"))
    ap.add_argument("--every", type=int, default=1, help="replay every n-th recorded QP")
    ap.add_argument("--solvers", default=",".join(PLUGINS))
    ap.add_argument("--cond-only", action="store_true", help="only the condensed Hessians' condition numbers")
    args = ap.parse_args(argv)
    names = args.solvers.split(",")
    scn = load_scenario(args.file)
    print(f"python {sys.version.split()[0]}, casadi {ca.__version__}, numpy {np.__version__}, {os.cpu_count()} CPUs; "
          f"load average {load()} at start; scenario {Path(args.file).stem}")
    ctl, calls, unsolved = record(scn)
    calls = calls[:: args.every]
    horizon = ctl.config.horizon
    n_x = 2 * horizon
    qps = [QP(ctl, c) for c in calls]
    condensed = [q.condensed(n_x) for q in qps]
    nz, na = condensed[0][0].shape[0], condensed[0][2].shape[0]
    print(f"{len(calls)} QPs recorded (every {args.every}; {sum(q.lam_x0 is not None for q in qps)} warm): "
          f"sparse {ctl.n_w} variables, {ctl.n_g} rows; condensed {nz} variables, {na} rows\n")
    conds = np.array([np.linalg.cond(d[0]) for d in condensed])
    defects = np.array([q.defect for q in qps])
    print(f"the rollout each QP linearises at: implicit-Euler defect above 1e-8 in {int(np.sum(defects > 1e-8))} of "
          f"{len(qps)} QPs (largest {np.max(defects):.2g}; fast_newton, abstol 1e-12, at most 50 iterations)")
    if args.cond_only:
        worst = np.argsort(conds)[::-1][:5]
        print(f"cond(condensed H): median {np.median(conds):.3g}; the five largest: " +
              ", ".join(f"QP {i * args.every} (V_x {calls[i]['p'][0]:.3f} m/s): {conds[i]:.3g}"
                        for i in worst))
        if unsolved:
            sc = [np.linalg.cond(QP(ctl, c).condensed(n_x)[0]) for _, _, c in unsolved]
            print(f"the {len(sc)} slipping samples' QPs (not solved by the controller): cond median "
                  f"{np.median(sc):.3g}, largest {np.max(sc):.3g}")
        return 0
    ref_solver = reference(ctl)
    ref = []
    with quiet_casadi():
        for q in qps:
            T0, _, _, ok = solve(ref_solver, q.sparse_args(warm=False), n_x)
            ref.append(T0 if ok else np.nan)
    ref = np.array(ref)
    solvers = build_solvers(ctl, nz, na, names)
    hmax = np.array([np.max(np.abs(d[0])) for d in condensed])
    results: dict[tuple[str, str], dict] = {}
    with quiet_casadi():
        for name in names:
            for form, solver in zip(("sparse", "condensed"), solvers[name]):
                if isinstance(solver, str):
                    results[(name, form)] = {"error": solver}
                    continue
                T, ms, it, ok = [], [], [], []
                print(f"  solving with {name} ({form}) ...", file=sys.stderr, flush=True)
                for q, d in zip(qps, condensed):
                    r = solve(solver, q.sparse_args(), n_x) if form == "sparse" else \
                        solve(solver, condensed_args(d), 0)
                    for lst, v in zip((T, ms, it, ok), r):
                        lst.append(v)
                results[(name, form)] = {"T": np.array(T), "ms": np.array(ms), "it": np.array(it),
                                         "ok": np.array(ok)}
    print(f"reference: qpOASES on the sparse QP, cold start ({int(np.sum(np.isfinite(ref)))} of {len(ref)} solved)")
    hdr = (f"{'solver':<10} {'form':<9} {'fail':>4} {'med ms':>7} {'p99 ms':>7} {'max ms':>7} {'it med':>6} "
           f"{'it max':>6} | {'|dT0| med':>9} {'|dT0| max':>9} {'>1 N*m':>6}")
    print(hdr)
    print("-" * len(hdr))
    for (name, form), r in results.items():
        if "error" in r:
            print(f"{name:<10} {form:<9} not available: {r['error']}")
            continue
        good = r["ok"] & np.isfinite(ref)
        d = np.abs(r["T"][good] - ref[good])
        dmed, dmax = (float(np.median(d)), float(np.max(d))) if len(d) else (np.nan, np.nan)
        print(f"{name:<10} {form:<9} {int(np.sum(~r['ok'])):>4} {np.median(r['ms']):>7.3f} {pct(r['ms'], 99):>7.3f} "
              f"{np.max(r['ms']):>7.2f} {np.median(r['it']):>6.0f} {np.max(r['it']):>6} | {dmed:>9.2e} {dmax:>9.2e} "
              f"{int(np.sum(d > 1.0)):>6}")
    print("fail = not successful, not finite, or a constraint broken by more than 1e-6; |dT0| = |first torque - reference| [N*m] over the solves both "
          "succeeded on; it = the plugin's iter_count (-1: not reported)\n")

    if "qrqp" in names:
        print("qrqp's iteration cap on the sparse QP (the same QPs from the same warm starts; the controller "
              "retries a failed warm solve cold, which is not replayed here):")
        for cap in (1000, 50):
            s = ca.conic(f"qrqp_cap{cap}", "qrqp", {"h": ctl.qp_data.sparsity_out(0), "a": ctl.qp_data.sparsity_out(2)},
                         {"error_on_fail": False, **OPTIONS["qrqp"], "max_iter": cap})
            T, ms, it, ok = [], [], [], []
            with quiet_casadi():
                for q in qps:
                    for lst, v in zip((T, ms, it, ok), solve(s, q.sparse_args(), n_x)):
                        lst.append(v)
            it, ms, ok = np.array(it), np.array(ms), np.array(ok)
            hit = it >= cap
            print(f"  max_iter {cap:>4}: {int(np.sum(hit))} QPs at the cap, {int(np.sum(~ok))} failed; "
                  f"time median {np.median(ms):.3f}, p99 {pct(ms, 99):.3f}, max {np.max(ms):.2f} ms; "
                  f"iterations max {np.max(it)}; the capped ones took up to "
                  f"{(np.max(ms[hit]) if hit.any() else float('nan')):.2f} ms")
        print()

    k = int(np.nanargmax(conds))
    print(f"the sample with the largest cond(condensed H): QP {k * args.every} of the run, cond(H) = {conds[k]:.3g} "
          f"(max |H| {hmax[k]:.3g}; median cond over the run {np.median(conds):.3g}); reference first torque "
          f"{ref[k]:.4f} N*m")
    for (name, form), r in results.items():
        if "error" in r:
            continue
        print(f"  {name:<10} {form:<9} T0 = {r['T'][k]:>12.4f} N*m  {'ok' if r['ok'][k] else 'FAILED'}")
    worst = np.argsort(conds)[::-1][:5]
    print("the five largest cond(H): " + ", ".join(f"QP {i * args.every}: {conds[i]:.3g}" for i in worst))
    if unsolved:
        slip_report(ctl, unsolved, solvers, names, n_x)
    print(f"load average {load()} at the end")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
