"""The compiled control step's cost per QP iteration, and its worst case under the iteration cap.

A sample's work is the prepare function, then at most ``2 * iterations`` QPs
(the warm start and the cold retry of each real-time iteration) of at most
``max_qp_iterations`` iterations each, then the finish. This script runs the
compiled controller in closed loop against the hybrid IDAS plant on shipped
scenarios, measures each step's thread CPU time (immune to the other
processes of a shared machine, unlike wall time) beside its QP iterations,
fits ``time = base + per_iteration * iterations``, and prints the worst case
the cap allows beside the slowest step seen, wall and CPU. A second run with
the cap cut to 3 makes samples hit it, to show the cap holding.

Usage: ``python benchmarks/step_worst_case.py [--markdown]``
"""

from __future__ import annotations

import argparse
import dataclasses
import os
import platform
import time

import numpy as np

from mpc.closed_loop import build_controller
from scenarios.format import load_scenario
from scenarios.library import library_path
from tiremodel.runner import build_simulator

SCENARIOS = ("traction/launch_snow_mpc_high.toml", "traction/onto_ice_mpc_high.toml",
             "braking/abs_dry_mpc_high_noise.toml", "braking/abs_snow_mpc_known.toml")


def measure(path: str, cap: int | None = None) -> dict[str, np.ndarray | int]:
    """Per-step CPU and wall times [ms] and QP iterations of the compiled controller on one scenario."""
    scn = load_scenario(library_path(path))
    extra = {"implementation": "compiled", **({"max_qp_iterations": cap} if cap else {})}
    scn = dataclasses.replace(scn, controller={**scn.controller, **extra})
    loop, _, sample_time, _ = build_controller(scn)
    cpu: list[float] = []
    raw = loop._step  # private: the ctypes call of the C step, timed alone

    def timed(*args: int) -> int:
        start = time.thread_time_ns()
        code = raw(*args)
        cpu.append((time.thread_time_ns() - start) * 1e-6)
        return int(code)

    loop._step = timed
    build_simulator(scn).run(scn.initial, scn.inputs, scn.stop_time, scn.output_step, controller=loop,
                             sample_time=sample_time)
    return {"cpu": np.array(cpu), "wall": np.array(loop.step_times),
            "iterations": np.array([r.iterations for r in loop.records]),
            "capped": sum(r.capped for r in loop.records), "cap": loop.config.max_qp_iterations,
            "rti": loop.config.iterations}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--markdown", action="store_true")
    args = ap.parse_args()
    print(f"# {platform.node()}, {os.cpu_count()} cores, load {os.getloadavg()[0]:.2f} at the start")
    rows = []
    for path in SCENARIOS:
        for cap in (None, 3):
            m = measure(path, cap)
            it, cpu = m["iterations"], m["cpu"]
            A = np.column_stack([np.ones_like(cpu), it])
            (base, per_it), *_ = np.linalg.lstsq(A, cpu, rcond=None)
            worst = base + 2 * m["rti"] * m["cap"] * per_it
            rows.append((path.split("/")[-1], m["cap"], len(cpu), int(np.max(it)), m["capped"], base * 1e3,
                         per_it * 1e3, worst, float(np.max(cpu)), float(np.percentile(cpu, 99)),
                         float(np.max(m["wall"]))))
    head = ("scenario", "cap", "steps", "max QP it", "capped", "base us", "us/iteration", "worst case ms",
            "max CPU ms", "p99 CPU ms", "max wall ms")
    fmt = ("{}", "{}", "{}", "{}", "{}", "{:.1f}", "{:.2f}", "{:.3f}", "{:.3f}", "{:.3f}", "{:.3f}")
    if args.markdown:
        print("| " + " | ".join(head) + " |")
        print("|" + "---|" * len(head))
        for r in rows:
            print("| " + " | ".join(f.format(v) for f, v in zip(fmt, r)) + " |")
    else:
        print("  ".join(f"{h:>14}" for h in head))
        for r in rows:
            print("  ".join(f"{f.format(v):>14}" for f, v in zip(fmt, r)))
    print(f"# load {os.getloadavg()[0]:.2f} at the end")


if __name__ == "__main__":
    main()
