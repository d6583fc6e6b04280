"""The whole controller step side by side with acados's real-time iteration, in closed loop against the IDAS plant.

Usage (from the repository root; the acados steps are in benchmarks/README.md)::

    pip install -e ".[test,bench]"
    pip install --force-reinstall --no-deps "casadi==3.8.2"   # the wheel writes its own casadi over ours
    python benchmarks/acados_compare.py                      # the shipped scenarios below, 1 repeat
    python benchmarks/acados_compare.py --repeats 3 FILE.toml ...
    python benchmarks/acados_compare.py --configs rti_fc_hpipm,rti_pc_hpipm

For every scenario each implementation runs the same closed loop
(:func:`mpc.closed_loop.build_controller`: the scenario's sensors, slip
observer and friction estimator, the hybrid IDAS plant):

- ``python``: TractionMPC as the scenario builds it (today's path);
- ``compiled``: the same with ``[controller] implementation = "compiled"``,
  when this checkout's controller has that key;
- ``acados:<config>``: acados's RTI on the same problem
  (:mod:`benchmarks.acados_mpc`), behind the same bounds, recovery move and
  fallback, one column per configuration of
  :data:`benchmarks.acados_mpc.CONFIGS`.

Before the timed runs each acados configuration is checked on the Python
path's own trajectory: fed its inputs sample by sample (and its previous
torque), how far its torque is from the Python path's (``--no-replay`` skips
it); and acados's IRK step against the rollout's implicit Euler step.

The step timed is the loop's own ``step_times`` (``ClosedLoop.__call__`` and
``CompiledLoop.__call__`` minus the sensors' ``measure``): the slip observer,
the estimator and the control law, what a car's controller computes per
sample. The implementations alternate in one process, repeat by
repeat. It prints per-step median, p99 and max [ms], the fallbacks, and the
scenario's ``[expect]`` figures with their verdict, with the load average
before and after.
"""

from __future__ import annotations

import argparse
import copy
import os
import sys
import tempfile
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))  # the checkout's packages, whatever the installed finder says
sys.path.insert(1, str(Path(__file__).resolve().parent))

import numpy as np  # noqa: E402

import acados_env  # noqa: E402

DEFAULT = ("traction/launch_snow_mpc_high", "traction/onto_ice_mpc_high", "traction/ice_onto_dry_mpc_high",
           "traction/onto_ice_mpc_known", "braking/abs_dry_mpc_high", "braking/abs_wet_mpc_high",
           "braking/abs_snow_mpc_high", "braking/abs_dry_mpc_known")


def load() -> str:
    with open("/proc/loadavg") as f:
        return " ".join(f.read().split()[:3])


def implementations(configs):
    """The implementations present: python, compiled (when the controller has the key), acados configurations."""
    from mpc.closed_loop import CONTROLLER_KEYS

    names = ["python"]
    if "implementation" in CONTROLLER_KEYS["mpc"]:
        names.append("compiled")
    return names + [f"acados:{c.name}" for c in configs]


def variant(scn, implementation: str):
    """The scenario with ``[controller] implementation`` set (python and compiled)."""
    from scenarios.format import parse_scenario

    if implementation == "python" and "implementation" not in scn.controller:
        return scn
    data = copy.deepcopy(scn.data)
    data["controller"]["implementation"] = implementation
    return parse_scenario(data, scn.file)


def replay(scn, config, calls, build_root: Path) -> np.ndarray:
    """|acados torque - Python torque| at every sample of a Python-path run, fed its inputs one by one."""
    from mpc.closed_loop import build_controller
    from acados_mpc import AcadosLaw, build_ocp_solver

    _, ctl, _, _ = build_controller(variant(scn, "python"))
    law = AcadosLaw(ctl, build_ocp_solver(ctl, config, build_root, salt=f"{scn.file}#replay"), rollout=config.rollout)
    diffs = []
    for t, kw, torque, before in calls:
        law._T_prev = before  # the torque the Python path applied at the previous sample
        diffs.append(abs(law(t, **kw) - torque))
    return np.array(diffs)


def run(scn, implementation: str, solvers: dict, build_root: Path, repeat: int = 0):
    """One closed-loop run: per-step wall times [ms], the result, fallbacks, acados's own solve times [ms], capped
    samples, per-step CPU times [ms]."""
    from mpc.closed_loop import build_controller
    from tiremodel.runner import build_simulator, quiet_casadi
    from acados_mpc import AcadosLaw, build_ocp_solver

    acados = implementation.startswith("acados:")
    scn_run = variant(scn, "python" if acados else implementation)
    loop, ctl, sample_time, _ = build_controller(scn_run)
    law = None
    calls: list = []
    if implementation == "python":  # the law's inputs and torques, for replay()
        python_law = loop.law

        def recording(t, **kw):
            before = calls[-1][2] if calls else 0.0
            torque = python_law(t, **kw)
            calls.append((t, kw, torque, before))
            return torque

        loop.law = recording
    if acados:
        config = solvers["configs"][implementation.split(":", 1)[1]]
        key = (scn.file, config.name, repeat)
        if key not in solvers:
            solvers[key] = build_ocp_solver(ctl, config, build_root, salt=f"{scn.file}#{repeat}")
        solver = solvers[key]
        law = AcadosLaw(ctl, solver, rollout=config.rollout)
        loop.law = law
    own: list[float] = []

    def hook(t, plant):
        torque = loop(t, plant)
        if law is not None and law.records[-1][1] == "success":
            own.append(law.solver.get_stats("time_tot") * 1e3)
        return torque

    sim = build_simulator(scn_run)
    with quiet_casadi():
        result = sim.run(scn_run.initial, scn_run.inputs, scn_run.stop_time, scn_run.output_step,
                         controller=hook, sample_time=sample_time)
    failures = len(law.failures) if law is not None else len(ctl.failures)
    capped = None if law is not None else sum(bool(getattr(r, "capped", False)) for r in ctl.records)
    # the loop's own step time: ClosedLoop.__call__ (and CompiledLoop's) minus the sensors' measure
    solvers["calls"] = calls if implementation == "python" else solvers.get("calls", [])
    # and the same steps' thread CPU time, which the other processes of a shared machine do not lengthen
    return np.array(loop.step_times), result, failures, np.array(own), capped, np.array(loop.step_cpu_times)


def figures(scn, result) -> tuple[str, bool]:
    from scenarios.expect import CHECKS, check_expectations, measure

    values = measure(result)
    keys = [k for k in scn.expect if k != "final_mode"]
    text = []
    for k in keys:
        fig = CHECKS[k].figure if k in CHECKS else k
        text.append(f"{fig}={values[fig]:.4g}")
    if "final_mode" in scn.expect:
        text.append(f"final mode {'traction' if result.mode[-1] == 0 else 'slipping'}")
    ok, _ = check_expectations(result, scn.expect, scn.file)
    return ", ".join(dict.fromkeys(text)), ok


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("files", nargs="*", help="scenario files (default: the shipped MPC scenarios listed in the source)")
    ap.add_argument("--repeats", type=int, default=1, help="closed-loop runs per implementation, alternating")
    ap.add_argument("--configs", default=None, help="acados configurations, comma-separated (default: all)")
    ap.add_argument("--no-replay", action="store_true",
                    help="skip feeding each acados configuration the Python path's inputs sample by sample")
    ap.add_argument("--build-dir", default=str(Path(tempfile.gettempdir()) / f"tiremodel-acados-{os.getuid()}"),
                    help="where the acados solvers are generated and compiled (kept as a cache)")
    args = ap.parse_args(argv)
    try:
        acados_env.ensure_environment()
        acados_env.check_casadi()
    except acados_env.AcadosMissing as exc:
        print(f"acados_compare: {exc}", file=sys.stderr)
        return 2
    import casadi as ca

    from scenarios.format import load_scenario
    from acados_mpc import CONFIGS

    configs = {c.name: c for c in CONFIGS}
    if args.configs:
        unknown = [c for c in args.configs.split(",") if c not in configs]
        if unknown:
            print(f"acados_compare: --configs: unknown {', '.join(unknown)} (known: {', '.join(configs)})",
                  file=sys.stderr)
            return 2
        configs = {c: configs[c] for c in args.configs.split(",")}
    files = [Path(f) for f in args.files] or [ROOT / "scenarios" / f"{f}.toml" for f in DEFAULT]
    build_root = Path(args.build_dir)
    build_root.mkdir(parents=True, exist_ok=True)
    names = implementations(configs.values())
    solvers: dict = {"configs": configs}
    print(f"python {sys.version.split()[0]}, casadi {ca.__version__}, numpy {np.__version__}, {os.cpu_count()} CPUs; "
          f"load average {load()} at start; implementations: {', '.join(names)}")
    print("step = ClosedLoop.__call__ minus the sensors' measure (observer + estimator + control law), wall clock [ms]; "
          "acados own = its solver's time_tot of the same steps\n")
    hdr = (f"{'scenario':<22} {'implementation':<26} {'steps':>5} {'median':>7} {'p99':>7} {'max':>7} {'x py':>5} "
           f"{'fb':>3} {'own med':>7} {'cpu p99':>7} {'cpu max':>7} | [expect] figures")
    print(hdr)
    print("-" * (len(hdr) + 40))
    worst: dict[str, list[float]] = {n: [0.0, 0.0, 0.0, 0.0] for n in names}
    for f in files:
        scn = load_scenario(f)
        # build every acados solver first (compilation is not part of any step)
        from mpc.closed_loop import build_controller
        from acados_mpc import build_ocp_solver

        _, ctl, _, _ = build_controller(scn)
        for name in names:
            for r in range(args.repeats):
                if name.startswith("acados:"):
                    cfg = configs[name.split(":", 1)[1]]
                    solvers[(scn.file, cfg.name, r)] = build_ocp_solver(ctl, cfg, build_root,
                                                                        salt=f"{scn.file}#{r}")
        if any(n.startswith("acados:") for n in names):
            from acados_mpc import check_integrator

            for slipping in (False, True):
                c = check_integrator(ctl, build_root, samples=200, slipping=slipping)
                print(f"{f.stem:<22} IRK (1 Gauss-Radau IIA stage, 20 Newton iterations) vs the rollout's implicit "
                      f"Euler step, {'slipping' if slipping else 'in traction'}: {c['both']} of {c['samples']} "
                      f"samples converged in both, largest relative difference {c['max_rel_diff']:.1e} "
                      f"(converged: fast_newton {c['casadi_fast_newton_converged']}, IRK {c['acados_irk_converged']})")
        steps: dict[str, list] = {n: [] for n in names}
        cpus: dict[str, list] = {n: [] for n in names}
        last: dict[str, tuple] = {}
        for r in range(args.repeats):
            for name in names:
                s, result, fails, own, capped, cpu = run(scn, name, solvers, build_root, r)
                steps[name].append(s)
                cpus[name].append(cpu)
                last[name] = (result, fails, own, capped)
        py_med = float(np.median(np.concatenate(steps["python"])))
        if not args.no_replay:
            for name in names:
                if name.startswith("acados:"):
                    d = replay(scn, configs[name.split(":", 1)[1]], solvers["calls"], build_root)
                    print(f"{f.stem:<22} {name}: fed the Python path's inputs sample by sample, |T - T_python| "
                          f"median {np.median(d):.2g}, max {np.max(d):.2g} N*m over {len(d)} samples")
        for name in names:
            s = np.concatenate(steps[name])
            cpu = np.concatenate(cpus[name])
            result, fails, own, capped = last[name]
            text, ok = figures(scn, result)
            med, p99, mx = float(np.median(s)), float(np.percentile(s, 99)), float(np.max(s))
            w = worst[name]
            w[0], w[1], w[2], w[3] = max(w[0], med), max(w[1], p99), max(w[2], mx), max(w[3], float(np.max(cpu)))
            own_med = f"{np.median(own):7.3f}" if len(own) else f"{'':>7}"
            cap = f", capped {capped}" if capped is not None else ""
            print(f"{f.stem:<22} {name:<26} {len(s):>5} {med:>7.3f} {p99:>7.3f} {mx:>7.2f} {med / py_med:>5.2f} "
                  f"{fails:>3} {own_med} {np.percentile(cpu, 99):>7.3f} {np.max(cpu):>7.2f} | "
                  f"{'PASS' if ok else 'FAIL'} {text}{cap}")
        print()
    print(f"load average {load()} at the end")
    print("worst over the scenarios (median, p99, max of the per-step wall times; max of the CPU times) [ms]:")
    for name, (med, p99, mx, cmx) in worst.items():
        print(f"  {name:<26} median {med:.3f}, p99 {p99:.3f}, max {mx:.2f}, CPU max {cmx:.2f}")
    print("x py = median / the python path's median; fb = fallbacks (failed solves: the shifted plan applied)")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
