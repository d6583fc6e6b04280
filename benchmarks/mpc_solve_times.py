"""Per-step solve times of the traction / ABS MPC in closed loop, with IPOPT as the peer.

Usage (from the repository root)::

    pip install -e ".[test]"   # once
    python benchmarks/mpc_solve_times.py                 # the shipped scenarios
    python benchmarks/mpc_solve_times.py FILE.toml ...   # others

For every scenario (scenarios/traction/launch_snow_mpc_high.toml,
scenarios/traction/onto_ice_mpc_high.toml and, when present,
scenarios/braking/*abs*mpc*.toml) it

1. runs the closed loop exactly as ``tiremodel simulate`` does
   (:func:`mpc.closed_loop.simulate_closed_loop`) and reports the controller's
   own per-step times (median, p99, max; the whole sample: rollout, QP, and
   bookkeeping) and QP iterations: the numbers of issue 3, item 7;
2. runs it a second time with the controller's QP solver wrapped, to record
   every QP the controller solved (its parameters, bounds and warm start);
3. replays each recorded QP, interleaved in the same process, with the
   controller's own solver (bare ``qpsol`` call) and with IPOPT on an
   ``nlpsol`` built from the *same symbolic QP* (the expressions the controller
   passed to ``casadi.qpsol``, captured at construction), told that the
   problem is a QP (constant Hessian and Jacobians), and prints the ratios;
4. times the hybrid open-loop simulation of the same scenario (controller
   removed, the demand passed straight to the plant) next to the closed loop.

The timing is wall clock (``time.perf_counter``) on whatever else the machine
is doing; run it on a quiet machine for numbers to quote.
"""

from __future__ import annotations

import argparse
import copy
import glob
import math
import os
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))  # the checkout's packages, whatever the installed finder says

import casadi as ca  # noqa: E402
import numpy as np  # noqa: E402

import mpc.closed_loop as closed_loop  # noqa: E402
from tiremodel.runner import quiet_casadi, simulate  # noqa: E402
from scenarios.format import load_scenario, parse_scenario  # noqa: E402


def default_files() -> list[Path]:
    files = [ROOT / "scenarios/traction/launch_snow_mpc_high.toml", ROOT / "scenarios/traction/onto_ice_mpc_high.toml"]
    files += [Path(f) for f in sorted(glob.glob(str(ROOT / "scenarios/braking/*abs*mpc*.toml")))]
    return [f for f in files if f.exists()]


class CaptureQpsol:
    """Replaces casadi.qpsol while a controller is built, to keep the symbolic problem it passes."""

    def __init__(self) -> None:
        self.problems: list[tuple[str, str, dict, dict]] = []
        self._orig = ca.qpsol

    def __enter__(self) -> "CaptureQpsol":
        def qpsol(name, plugin, problem, opts=None):
            self.problems.append((name, plugin, dict(problem), dict(opts or {})))
            return self._orig(name, plugin, problem, opts or {})
        ca.qpsol = qpsol
        return self

    def __exit__(self, *exc) -> None:
        ca.qpsol = self._orig


class RecordingQP:
    """Stands in for the controller's QP solver: calls it and keeps a copy of every call."""

    def __init__(self, qp: ca.Function) -> None:
        self.qp = qp
        self.calls: list[dict[str, np.ndarray]] = []
        self.results: list[tuple[np.ndarray, dict]] = []

    def __call__(self, **args):
        self.calls.append({k: np.array(v, dtype=float, copy=True) for k, v in args.items()})
        sol = self.qp(**args)
        self.results.append((np.asarray(sol["x"]).ravel().copy(), dict(self.qp.stats())))
        return sol

    def stats(self):
        return self.qp.stats()


class TimedController:
    """Wraps the controller to measure each sample's CPU time too (robust to a loaded machine)."""

    def __init__(self, ctl) -> None:
        self.ctl = ctl
        self.cpu_ms: list[float] = []

    def __call__(self, *args, **kwargs):
        start = time.thread_time()
        out = self.ctl(*args, **kwargs)
        self.cpu_ms.append((time.thread_time() - start) * 1e3)
        return out

    def __getattr__(self, name):
        return getattr(self.ctl, name)


def pct(values, q: float) -> float:
    return float(np.percentile(np.asarray(values, dtype=float), q)) if len(values) else math.nan


def run_closed_loop(scn, *, record: bool):
    """simulate_closed_loop(scn), keeping the controller (and, with record, its QPs and symbolic problem)."""
    captured: dict = {}
    orig_build = closed_loop.build_controller

    def build(s):
        with CaptureQpsol() as cap:
            ctl, dt, design = orig_build(s)
        captured["controller"] = ctl
        captured["problem"] = cap.problems[-1] if cap.problems else None
        if record:
            captured["recorder"] = ctl._qp = RecordingQP(ctl._qp)  # private: the controller's solver
        captured["timed"] = timed = TimedController(ctl)
        return timed, dt, design

    closed_loop.build_controller = build
    try:
        start = time.perf_counter()
        result, summary = closed_loop.simulate_closed_loop(scn)
        wall = time.perf_counter() - start
    finally:
        closed_loop.build_controller = orig_build
    return result, summary, wall, captured


def open_loop_wall(scn, repeats: int = 3) -> float:
    data = copy.deepcopy(scn.data)
    data.pop("controller", None)
    data.pop("expect", None)
    plain = parse_scenario(data, scn.file)
    best = math.inf
    for _ in range(repeats):
        start = time.perf_counter()
        simulate(plain)
        best = min(best, time.perf_counter() - start)
    return best


def build_ipopt(problem) -> ca.Function:
    name, plugin, prob, opts = problem
    ipopt_opts = {
        "print_time": False, "error_on_fail": False,
        "ipopt": {"print_level": 0, "sb": "yes", "tol": 1e-10, "hessian_constant": "yes",
                  "jac_c_constant": "yes", "jac_d_constant": "yes", "max_iter": 3000},
    }
    return ca.nlpsol(name + "_ipopt", "ipopt", prob, ipopt_opts)


def replay(recorder: RecordingQP, ipopt: ca.Function, qp: ca.Function, H: int):
    """Solve every recorded QP again with the controller's solver and with IPOPT, interleaved."""
    own_t, own_it, peer_t, peer_it, peer_ok, diff = [], [], [], [], [], []
    own_cpu, peer_cpu = [], []
    n_x = 2 * H
    with quiet_casadi():
        for args, (x_ref, st_ref) in zip(recorder.calls, recorder.results):
            start, cpu = time.perf_counter(), time.thread_time()
            sol = qp(**args)
            own_t.append((time.perf_counter() - start) * 1e3)
            own_cpu.append((time.thread_time() - cpu) * 1e3)
            own_it.append(int(qp.stats().get("iter_count", 0)))
            nlp_args = {k: args[k] for k in ("x0", "p", "lbx", "ubx", "lbg", "ubg")}
            start, cpu = time.perf_counter(), time.thread_time()
            psol = ipopt(**nlp_args)
            peer_t.append((time.perf_counter() - start) * 1e3)
            peer_cpu.append((time.thread_time() - cpu) * 1e3)
            pst = ipopt.stats()
            peer_it.append(int(pst.get("iter_count", 0)))
            ok = bool(pst.get("success", False))
            peer_ok.append(ok)
            x_own = np.asarray(sol["x"]).ravel()
            x_peer = np.asarray(psol["x"]).ravel()
            if ok and qp.stats().get("success", False) and np.all(np.isfinite(x_own)):
                diff.append(abs(float(x_own[n_x] - x_peer[n_x])))  # the first move, the torque applied
    return own_t, own_it, peer_t, peer_it, peer_ok, diff, own_cpu, peer_cpu


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("files", nargs="*", help="scenario files (default: the shipped mpc scenarios)")
    ap.add_argument("--no-peer", action="store_true", help="skip the IPOPT replay")
    args = ap.parse_args(argv)
    files = [Path(f) for f in args.files] or default_files()
    print(f"python {sys.version.split()[0]}, casadi {ca.__version__}, numpy {np.__version__}, "
          f"{os.cpu_count()} CPUs; default horizon and sample time of each scenario's [controller]\n")

    rows_ctl, rows_qp, rows_wall = [], [], []
    for f in files:
        scn = load_scenario(f)
        name = f.stem
        # 1. the controller's own per-step times, nothing wrapped
        res, summary, wall_cl, cap = run_closed_loop(scn, record=False)
        ctl = cap["controller"]
        H = ctl.config.horizon
        st, it = summary["solve_time_ms"], summary["qp_iterations"]
        traction = float(np.mean(res.mode == 0))
        cpu = cap["timed"].cpu_ms
        rows_ctl.append((name, H, summary["steps"], summary["failures"], st["median"], st["p99"], st["max"],
                         it["median"], it["max"], traction, np.median(cpu), pct(cpu, 99), max(cpu)))
        # 4. the open-loop hybrid simulation of the same scenario
        wall_ol = open_loop_wall(scn)
        ctl_ms = sum(r.solve_time_ms for r in ctl.records)
        rows_wall.append((name, wall_cl, ctl_ms / 1e3, wall_ol))
        if args.no_peer:
            continue
        # 2. + 3. record the QPs, replay them with the own solver and IPOPT
        _, _, _, cap2 = run_closed_loop(scn, record=True)
        ipopt = build_ipopt(cap2["problem"])
        own_t, own_it, peer_t, peer_it, peer_ok, diff, own_cpu, peer_cpu = replay(
            cap2["recorder"], ipopt, cap2["recorder"].qp, H)
        rows_qp.append((name, len(own_t), cap2["problem"][1], np.median(own_t), pct(own_t, 99), max(own_t),
                        np.median(own_it), max(own_it), np.median(peer_t), pct(peer_t, 99), max(peer_t),
                        np.median(peer_it), max(peer_it), sum(not ok for ok in peer_ok),
                        max(diff) if diff else math.nan,
                        np.median(own_cpu), pct(own_cpu, 99), np.median(peer_cpu), pct(peer_cpu, 99)))

    print("Closed loop, the controller's per-step time (rollout + QP + bookkeeping), as in RESULT.controller.json")
    hdr = (f"{'scenario':<18} {'H':>3} {'steps':>6} {'fail':>4} {'median ms':>10} {'p99 ms':>8} {'max ms':>8} "
           f"{'it med':>6} {'it max':>6} {'traction':>8} | {'CPU med':>7} {'CPU p99':>7} {'CPU max':>7}")
    print(hdr)
    print("-" * len(hdr))
    for r in rows_ctl:
        print(f"{r[0]:<18} {r[1]:>3} {r[2]:>6} {r[3]:>4} {r[4]:>10.3f} {r[5]:>8.3f} {r[6]:>8.2f} "
              f"{r[7]:>6.0f} {r[8]:>6} {r[9]:>8.3f} | {r[10]:>7.3f} {r[11]:>7.3f} {r[12]:>7.2f}")
    print("wall-clock columns: the controller's own records; CPU: thread CPU time of the same samples (ms), "
          "which a busy machine's preemptions do not inflate")
    allmed = max(r[4] for r in rows_ctl)
    allp99 = max(r[5] for r in rows_ctl)
    print(f"target (issue 3, item 7): median <= 1 ms, p99 <= 5 ms; worst scenario here: median {allmed:.3f} ms, "
          f"p99 {allp99:.3f} ms -> {'met' if allmed <= 1 and allp99 <= 5 else 'NOT met'}\n")

    if rows_qp:
        print("The same QPs replayed (bare solver call): the controller's conic solver vs IPOPT on an nlpsol "
              "built from the same symbolic QP")
        hdr = (f"{'scenario':<18} {'QPs':>5} {'solver':>6} {'med ms':>7} {'p99 ms':>7} {'max ms':>7} {'it':>4} "
               f"{'itmax':>5} | {'ipopt med':>9} {'p99':>7} {'max':>7} {'it':>4} {'itmax':>5} {'fail':>4} | "
               f"{'ratio med':>9} {'ratio p99':>9} {'|dT0| max':>10}")
        print(hdr)
        print("-" * len(hdr))
        for r in rows_qp:
            print(f"{r[0]:<18} {r[1]:>5} {r[2]:>6} {r[3]:>7.3f} {r[4]:>7.3f} {r[5]:>7.2f} {r[6]:>4.0f} {r[7]:>5} | "
                  f"{r[8]:>9.3f} {r[9]:>7.3f} {r[10]:>7.2f} {r[11]:>4.0f} {r[12]:>5} {r[13]:>4} | "
                  f"{r[8] / r[3]:>9.1f} {r[9] / r[4]:>9.1f} {r[14]:>10.2e}")
        print("ratio = IPOPT time / the controller's solver time on the same QP (> 1: IPOPT slower); "
              "|dT0| = largest difference of the first move [N*m]")
        print("thread CPU time of the same replay [ms]:")
        for r in rows_qp:
            print(f"  {r[0]:<18} {r[2]} median {r[15]:.3f}, p99 {r[16]:.3f}; ipopt median {r[17]:.3f}, "
                  f"p99 {r[18]:.3f}; ratio median {r[17] / r[15]:.1f}, p99 {r[18] / r[16]:.1f}")
        print()

    print("Wall time of the runs [s]")
    hdr = f"{'scenario':<18} {'closed loop':>11} {'of it: ctl':>10} {'open loop':>10} {'ratio':>7}"
    print(hdr)
    print("-" * len(hdr))
    for name, cl, c, ol in rows_wall:
        print(f"{name:<18} {cl:>11.3f} {c:>10.3f} {ol:>10.3f} {cl / ol:>7.1f}")
    print("closed loop: simulate_closed_loop (controller built + run); of it: ctl = the controller's samples; "
          "open loop: the hybrid plant alone with the raw demand (best of 3)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
