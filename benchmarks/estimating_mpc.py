"""Per-step time of the estimating MPC (road = "estimated") beside the oracle's (road = "known").

Usage (from the repository root)::

    pip install -e ".[test]"   # once
    python benchmarks/estimating_mpc.py            # the shipped cases, 3 repeats each
    python benchmarks/estimating_mpc.py --repeats 1

For each shipped case (launch on snow, dry onto ice, ice onto dry, ABS on dry,
wet and snow) the closed loop of ``*_mpc_high.toml`` (the MPC on its sensors,
its belief starting too high) and of ``*_mpc_known.toml`` (the oracle) is run
alternately in one process, ``--repeats`` times, and every controller sample
is timed twice:

- *step*: the whole sample, sensors -> slip observer -> friction estimator ->
  MPC (what a car's controller would spend per sample);
- *solve*: the MPC's own record (rollout + QP + bookkeeping, as in
  ``RESULT.controller.json``); a sample where the tire slips is the recovery
  move, which solves no QP (counted as ``recov``).

It prints median / p99 / max of each, and the ratio estimated / oracle of the
medians. Wall clock (``time.perf_counter``) on whatever else the machine is
doing: quote numbers from a quiet machine.
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))  # the checkout's packages, whatever the installed finder says

import numpy as np  # noqa: E402

import mpc.closed_loop as closed_loop  # noqa: E402
from tiremodel.runner import build_simulator, quiet_casadi  # noqa: E402
from scenarios.format import load_scenario  # noqa: E402

CASES = ("traction/launch_snow", "traction/onto_ice", "traction/ice_onto_dry", "braking/abs_dry",
         "braking/abs_wet", "braking/abs_snow")


def timed_run(path: Path) -> tuple[np.ndarray, np.ndarray, int]:
    """Per-sample step and solve times [ms] of one closed-loop run, and the number of recovery samples."""
    scn = load_scenario(path)
    loop, ctl, sample_time, _ = closed_loop.build_controller(scn)
    steps: list[float] = []

    def hook(t, plant):
        start = time.perf_counter()
        torque = loop(t, plant)
        steps.append((time.perf_counter() - start) * 1e3)
        return torque

    sim = build_simulator(scn)
    with quiet_casadi():
        sim.run(scn.initial, scn.inputs, scn.stop_time, scn.output_step, controller=hook, sample_time=sample_time)
    solves = np.array([r.solve_time_ms for r in ctl.records])
    recov = sum(r.status == "recovery" for r in ctl.records)
    return np.array(steps), solves, recov


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeats", type=int, default=3)
    args = parser.parse_args(argv)
    print(f"{'case':<22} {'road':<9} {'steps':>6} {'recov':>5} | {'step med':>8} {'p99':>7} {'max':>7} | "
          f"{'solve med':>9} {'p99':>7} {'max':>7} | est/known (median step, solve)")
    print("-" * 122)
    for case in CASES:
        runs: dict[str, list[tuple[np.ndarray, np.ndarray, int]]] = {"estimated": [], "known": []}
        for _ in range(args.repeats):
            for road, suffix in (("estimated", "mpc_high"), ("known", "mpc_known")):
                runs[road].append(timed_run(ROOT / "scenarios" / f"{case}_{suffix}.toml"))
        med = {}
        for road, rs in runs.items():
            step = np.concatenate([r[0] for r in rs])
            solve = np.concatenate([r[1] for r in rs])
            med[road] = (np.median(step), np.median(solve))
            print(f"{case.split('/')[1]:<22} {road:<9} {len(rs[0][0]):>6} {rs[0][2]:>5} | {np.median(step):>8.3f} "
                  f"{np.percentile(step, 99):>7.3f} {np.max(step):>7.3f} | {np.median(solve):>9.3f} "
                  f"{np.percentile(solve, 99):>7.3f} {np.max(solve):>7.3f} |", end="")
            if road == "known":
                (se, so), (ke, ko) = med["estimated"], med["known"]
                print(f" {se / ke:.2f}, {so / ko:.2f}")
            else:
                print()
    print("times in ms per controller sample (10 ms); step = sensors + observer + estimator + MPC, "
          "solve = the MPC's own record; recov = samples of the recovery move (no QP)")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
