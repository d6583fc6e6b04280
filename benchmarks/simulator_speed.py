"""Wall time of the tiremodel hybrid simulator against scipy's solve_ivp (RK45 and Radau, with events).

Usage (from the repository root)::

    pip install -e ".[test]"   # once
    python benchmarks/simulator_speed.py [--repeats 5]

Three 10 s quarter-car scenarios (no compliance), each at 1 ms and at 10 ms
output steps:

* ``launch_snow_10s``: launch on packed snow (mu_s 0.3, mu_k 0.2) from rest with
  four times the carriable torque: traction, breakaway, 10 s of wheel spin;
* ``spin_lock_coast_10s``: 10 m/s on a dry road (0.9 / 0.7) with constant
  rolling resistance, 200 N*m in traction, a ramp to 2000 N*m (breakaway), the
  torque released at 5 s (the wheel re-enters the traction band and locks with
  the plastic impulse), then 5 s of coasting in traction;
* ``stick_slip_cycles_10s``: the same car at 200 N*m with a 0.1 s pulse to
  2000 N*m every 0.5 s: 20 breakaways and 20 locks (81 input segments).

The peer is the same quarter car written here from tire-model.md (sections
5 to 8) in plain numpy/Python: the three modes, the breakaway / band / lock /
reversal guards as ``solve_ivp`` events, the lock impulse
V+ = (m V + (J/r) Omega)/(m + J/r^2), integrated by RK45 and by Radau segment by segment
between the torque profile's breakpoints (as tiremodel does), at the same
tolerances (rtol 1e-9; atol 1e-9 m/s on V_x, 1e-9/r rad/s on Omega). It is only
for this benchmark; the script checks that both give the same trajectory.

tiremodel is timed cold (``tiremodel.runner.simulate``: the CasADi functions
and IDAS integrators built, then the run, as ``tiremodel simulate`` does; the
plant's compiled library is in the disk cache from the third build of its
structure on, see tiremodel.kernels) and warm (a second ``run`` on the same
simulator), and warm on CasADi's VM (``SolverOptions(compiled=False)``, what a
machine without a C compiler runs). Reported: best of ``--repeats``; the warm
runs and the scipy methods interleaved, one of each per round.
"""

from __future__ import annotations

import argparse
import math
import os
import sys
import time
from dataclasses import replace
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

import casadi as ca  # noqa: E402
import numpy as np  # noqa: E402
import scipy  # noqa: E402
from scipy.integrate import solve_ivp  # noqa: E402

from tiremodel.plants import GRAVITY  # noqa: E402
from tiremodel.hybrid import HybridSimulator  # noqa: E402
from tiremodel.runner import build_simulator, simulate  # noqa: E402
from scenarios.format import parse_scenario  # noqa: E402

TRACTION = "Tire is initially in traction"

SCENARIOS = {
    "launch_snow_10s": {
        "tire": {"tire_radius": "0.31 m", "static_friction_coefficient": 0.3, "kinetic_friction_coefficient": 0.2,
                 "initial_traction_state": TRACTION},
        "vehicle": {"mass": "400 kg", "wheel_inertia": "1.2 kg*m^2"},
        "initial": {"speed": "0 m/s"},
        "input": {"torque": {"t": [0, 0.2, 10.0], "value": [0, 1460, 1460], "unit": "N*m"}},
        "simulation": {"stop_time": "10 s"},
    },
    "spin_lock_coast_10s": {
        "tire": {"tire_radius": "0.3 m", "static_friction_coefficient": 0.9, "kinetic_friction_coefficient": 0.7,
                 "enable_resistance": True, "const_rolling_resistance_coefficient": 0.015,
                 "initial_traction_state": TRACTION},
        "vehicle": {"mass": "400 kg", "wheel_inertia": "1.2 kg*m^2"},
        "initial": {"speed": "10 m/s"},
        "input": {"torque": {"t": [0, 2.0, 2.1, 5.0, 5.1, 10.0], "value": [200, 200, 2000, 2000, 0, 0],
                             "unit": "N*m"}},
        "simulation": {"stop_time": "10 s"},
    },
}


def _pulses() -> dict:
    """200 N*m with a 0.1 s pulse to 2000 N*m every 0.5 s (1 ms ramps): 20 breakaway / lock cycles."""
    t, v = [0.0], [200.0]
    for k in range(20):
        t0 = 0.5 * k + 0.2
        t += [t0, t0 + 0.001, t0 + 0.1, t0 + 0.101]
        v += [200.0, 2000.0, 2000.0, 200.0]
    t.append(10.0)
    v.append(200.0)
    return {"t": t, "value": v, "unit": "N*m"}


SCENARIOS["stick_slip_cycles_10s"] = {
    "tire": dict(SCENARIOS["spin_lock_coast_10s"]["tire"]),
    "vehicle": {"mass": "400 kg", "wheel_inertia": "1.2 kg*m^2"},
    "initial": {"speed": "10 m/s"},
    "input": {"torque": _pulses()},
    "simulation": {"stop_time": "10 s"},
}


# ---------------------------------------------------------------------------------------
# The peer: the quarter car of tire-model.md in numpy, integrated by scipy's Radau
# ---------------------------------------------------------------------------------------
class NumpyQuarterCar:
    """Rigid tire on a flat road; modes 0 traction, +-1 slipping outside the band, +-2 inside it."""

    def __init__(self, scn) -> None:
        p, veh = scn.tire, scn.vehicle
        self.r, self.m, self.J = p.tire_radius, veh.mass, veh.wheel_inertia
        self.N = veh.mass * GRAVITY
        self.F_s = p.static_friction_coefficient * self.N
        self.F_k = p.kinetic_friction_coefficient * self.N
        self.v_tol = p.v_traction_threshold
        self.crr = p.const_rolling_resistance_coefficient if p.enable_resistance else 0.0
        self.v_thr = p.v_threshold
        prof = scn.inputs["T"]
        self.t_bp = np.asarray(prof.breakpoints, float)
        self.T_bp = np.asarray(prof.values, float)
        self.mode = 0
        self.events: list[tuple[float, str]] = []

    # spec section 7 and 8
    def F_rr(self, V: float) -> float:
        return self.crr * self.N * math.tanh(4.0 * V / self.v_thr) if self.crr else 0.0

    def F_req(self, V: float, T: float) -> float:
        r, m, J = self.r, self.m, self.J
        return (r * T / J + self.F_rr(V) / m) / (1.0 / m + r * r / J)

    def rhs(self, t, y, T0, dT, t0):
        V, W = y
        T = T0 + dT * (t - t0)
        if self.mode == 0:
            F = self.F_req(V, T)
        else:
            F = math.copysign(self.F_k, self.mode)
        return [(F - self.F_rr(V)) / self.m, (T - self.r * F) / self.J]

    def make_events(self, T0, dT, t0):
        def torque(t):
            return T0 + dT * (t - t0)

        def breakaway(t, y, *_):  # traction: F_s - |F_req|
            return self.F_s - abs(self.F_req(y[0], torque(t))) if self.mode == 0 else 1.0

        def enter_band(t, y, *_):  # outside: sigma*v_s - v_tol
            s = self.mode
            return (math.copysign(1, s) * (self.r * y[1] - y[0]) - self.v_tol) / self.v_tol if abs(s) == 1 else 1.0

        def leave_band(t, y, *_):  # inside: (1 + 1e-3) v_tol - sigma*v_s
            s = self.mode
            return ((1 + 1e-3) * self.v_tol - math.copysign(1, s) * (self.r * y[1] - y[0])) / self.v_tol \
                if abs(s) == 2 else 1.0

        def reverse(t, y, *_):  # inside: sigma*v_s
            s = self.mode
            return math.copysign(1, s) * (self.r * y[1] - y[0]) / self.v_tol if abs(s) == 2 else 1.0

        def lock(t, y, *_):  # inside: |F_req| - F_s
            return (abs(self.F_req(y[0], torque(t))) - (1 - 1e-6) * self.F_s) / self.F_s if abs(self.mode) == 2 \
                else 1.0

        evs = [breakaway, enter_band, leave_band, reverse, lock]
        for e in evs:
            e.terminal, e.direction = True, -1
        return evs

    def _lock(self, t: float, y: np.ndarray) -> np.ndarray:
        V, W = y
        Vp = (self.m * V + (self.J / self.r) * W) / (self.m + self.J / self.r**2)  # plastic impulse
        self.mode = 0
        self.events.append((t, "lock"))
        return np.array([Vp, Vp / self.r])

    def fire(self, k: int, t: float, y: np.ndarray, T: float) -> np.ndarray:
        """The transition of event k (its guard just crossed zero), then whatever else now holds."""
        s = self.mode
        sigma = int(math.copysign(1, s)) if s else 0
        if k == 0:  # breakaway, to the side of F_req, inside the band
            self.mode = 2 if self.F_req(y[0], T) > 0 else -2
            self.events.append((t, "breakaway"))
        elif k == 1:  # into the band
            self.mode = 2 * sigma
        elif k == 2:  # out of the band
            self.mode = sigma
        elif k == 3:  # v_s through zero without locking
            self.mode = -s
            self.events.append((t, "slip reversal"))
        elif k == 4:
            return self.settle(t, self._lock(t, y), T)
        return self.settle(t, y, T)

    def settle(self, t: float, y: np.ndarray, T: float) -> np.ndarray:
        """Apply the transitions whose guard holds at (t, y) (tire-model.md section 6)."""
        for _ in range(5):
            V, W = y
            v_s = self.r * W - V
            s = self.mode
            if s == 0 and abs(self.F_req(V, T)) > self.F_s:
                self.mode = 2 if self.F_req(V, T) > 0 else -2
                self.events.append((t, "breakaway"))
            elif abs(s) == 1 and math.copysign(1, s) * v_s <= self.v_tol:
                self.mode = 2 * int(math.copysign(1, s))
                self.events.append((t, "enter band"))
            elif abs(s) == 2 and abs(self.F_req(V, T)) <= (1 - 1e-6) * self.F_s:
                y = self._lock(t, y)
            elif abs(s) == 2 and math.copysign(1, s) * v_s > (1 + 1e-3) * self.v_tol:
                self.mode = int(math.copysign(1, s))
            else:  # (a slip reversal is left to its event: at v_s = 0 the side is where the slip moves)
                break
        return y

    def run(self, t_end: float, dt_out: float, V0: float, rtol: float = 1e-9, method: str = "Radau"):
        grid = np.arange(int(round(t_end / dt_out)) + 1) * dt_out
        out = np.full((2, len(grid)), np.nan)
        y = np.array([V0, V0 / self.r])
        self.mode, self.events = 0, []
        bps = sorted({0.0, t_end, *[b for b in self.t_bp if 0 < b < t_end]})
        atol = [1e-9, 1e-9 / self.r]
        out[:, 0] = y
        for ta, tb in zip(bps[:-1], bps[1:]):
            T0 = float(np.interp(ta, self.t_bp, self.T_bp))
            dT = (float(np.interp(tb, self.t_bp, self.T_bp)) - T0) / (tb - ta)
            t = ta
            y = self.settle(t, y, T0)
            while t < tb - 1e-12:
                evs = self.make_events(T0, dT, ta)
                sel = (grid > t + 1e-12) & (grid < tb - 1e-12)
                t_eval = np.append(grid[sel], tb)  # tb too: the state where the next segment starts
                sol = solve_ivp(self.rhs, (t, tb), y, method=method, t_eval=t_eval, events=evs,
                                rtol=rtol, atol=atol, args=(T0, dT, ta))
                ts = np.asarray(sol.t, dtype=float)
                if ts.size:
                    on_grid = np.abs(ts / dt_out - np.round(ts / dt_out)) < 1e-9
                    out[:, np.round(ts[on_grid] / dt_out).astype(int)] = np.asarray(sol.y)[:, on_grid]
                if sol.status == 1:  # an event: the state there, the transition, and on
                    k = next(i for i, te in enumerate(sol.t_events) if te.size)
                    t = float(sol.t_events[k][0])
                    y = self.fire(k, t, sol.y_events[k][0], T0 + dT * (t - ta))
                elif sol.status == 0:
                    t, y = tb, sol.y[:, -1]
                else:
                    raise RuntimeError(sol.message)
        return grid, out


# ---------------------------------------------------------------------------------------
def best_of(fn, repeats: int):
    best, value = math.inf, None
    for _ in range(repeats):
        start = time.perf_counter()
        value = fn()
        best = min(best, time.perf_counter() - start)
    return best, value


def best_interleaved(fns: dict, repeats: int) -> tuple[dict, dict, dict]:
    """Each of ``fns`` once per round, ``repeats`` rounds: the best wall and CPU (process) time of each, and its value.

    Interleaving gives every contender the same share of a machine whose load
    changes while the benchmark runs; the CPU time is less disturbed by other
    processes than the wall time.
    """
    wall = {k: math.inf for k in fns}
    cpu = {k: math.inf for k in fns}
    values: dict = {}
    for _ in range(repeats):
        for k, fn in fns.items():
            w, c = time.perf_counter(), time.process_time()
            values[k] = fn()
            wall[k] = min(wall[k], time.perf_counter() - w)
            cpu[k] = min(cpu[k], time.process_time() - c)
    return wall, cpu, values


METHODS = ("RK45", "Radau")
"""The scipy methods timed; each case is compared with the faster of the two."""


def _load() -> str:
    try:
        one, five, _ = os.getloadavg()
        return f"load average {one:.2f} (1 min), {five:.2f} (5 min)"
    except OSError:  # pragma: no cover
        return "load average unknown"


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeats", type=int, default=5)
    ap.add_argument("--profile", action="store_true",
                    help="print where the warm simulator's time goes, per case, by component (IDAS, kernels, ...)")
    ap.add_argument("--markdown", action="store_true", help="also print the table as Markdown (for RESULTS.md)")
    args = ap.parse_args(argv)
    print(f"python {sys.version.split()[0]}, casadi {ca.__version__}, scipy {scipy.__version__}, "
          f"numpy {np.__version__}, {os.cpu_count()} CPUs, {_load()}; best of {args.repeats}\n")
    hdr = (f"{'scenario':<22} {'output':>6} {'rows':>6} {'tm cold s':>9} {'tm warm s':>9} {'warm VM s':>9} "
           + "".join(f"{m + ' s':>9}" for m in METHODS)
           + f" {'warm/fastest':>12} {'(CPU)':>6} {'VM/fastest':>10} {'cold/fastest':>12} {'events tm/sp':>12}"
           + f" {'max|dV| m/s':>11}")
    print(hdr)
    print("-" * len(hdr))
    profiles = []
    marginal: dict = {}
    md = ["| scenario | output | rows | tiremodel cold (s) | tiremodel warm (s) | warm, CasADi VM (s) | "
          + " | ".join(f"{m} (s)" for m in METHODS)
          + " | warm / fastest | same, CPU time | VM / fastest | cold / fastest | mode changes (tm / scipy) "
          "| largest difference in V_x (m/s) |",
          "|---|---|" + "---:|" * (12 + len(METHODS) - 2)]
    for name, data in SCENARIOS.items():
        for step in ("1 ms", "10 ms"):
            d = {k: dict(v) for k, v in data.items()}
            d["simulation"]["output_step"] = step
            scn = parse_scenario(d, name)
            cold, res = best_of(lambda: simulate(scn), args.repeats)
            sim = build_simulator(scn)  # compiled kernels (the structure has been built before: cold)
            vm = HybridSimulator(sim.model, sim.params, replace(sim.options, compiled=False))
            for s_ in (sim, vm):
                s_.run(scn.initial, scn.inputs, scn.stop_time, scn.output_step)  # integrators built here

            def warm_run():
                return sim.run(scn.initial, scn.inputs, scn.stop_time, scn.output_step)
            peer = NumpyQuarterCar(scn)
            contenders = {"warm": warm_run, "vm": lambda: vm.run(scn.initial, scn.inputs, scn.stop_time,
                                                               scn.output_step)}
            for method in METHODS:
                contenders[method] = (lambda m: lambda: peer.run(scn.stop_time, scn.output_step, scn.initial.speed,
                                                                 method=m))(method)
            wall, cpu, values = best_interleaved(contenders, args.repeats)
            warm, warm_vm = wall["warm"], wall["vm"]
            times = {m: wall[m] for m in METHODS}
            grid, y = values[METHODS[-1]]
            fastest = min(times.values())
            fastest_cpu = min(cpu[m] for m in METHODS)
            n = min(len(grid), len(res.t))
            assert np.allclose(grid[:n], res.t[:n]) and np.all(np.isfinite(y))
            dV = float(np.nanmax(np.abs(y[0, :n] - res.V_x[:n])))
            ev_tm = len(res.mode_changes)
            ev_sp = sum(1 for _, kind in peer.events if kind in ("breakaway", "lock", "slip reversal"))
            md.append(f"| {name} | {step} | {len(res)} | {cold:.4f} | {warm:.4f} | {warm_vm:.4f} | "
                      + " | ".join(f"{times[m]:.4f}" for m in METHODS)
                      + f" | {warm / fastest:.2f} | {cpu['warm'] / fastest_cpu:.2f} | {warm_vm / fastest:.2f} "
                      f"| {cold / fastest:.2f} | {ev_tm} / {ev_sp} | {dV:.2e} |")
            print(f"{name:<22} {step:>6} {len(res):>6} {cold:>9.4f} {warm:>9.4f} {warm_vm:>9.4f} "
                  + "".join(f"{times[m]:>9.4f}" for m in METHODS)
                  + f" {warm / fastest:>12.2f} {cpu['warm'] / fastest_cpu:>6.2f} {warm_vm / fastest:>10.2f}"
                  + f" {cold / fastest:>12.2f} {f'{ev_tm}/{ev_sp}':>12} {dV:>11.2e}")
            marginal.setdefault(name, {})[step] = (len(res), warm, fastest)
            if args.profile:
                profiles.append((f"{name} at {step}", _profile(sim, warm_run, args.repeats)))
    print("\ntm = tiremodel (IDAS, reltol 1e-9), cold = simulator built and run as `tiremodel simulate` does, warm = "
          "a second run of the same simulator (its guards and outputs compiled to C), warm VM = the same on CasADi's "
          "VM (no C compiler);\nwarm, its two ratios, VM and the scipy columns are measured interleaved, best of "
          "the repeats; (CPU) is the warm ratio in process CPU time;\nRK45 / Radau = solve_ivp with events on the numpy quarter car (rtol "
          "1e-9, V_x of RK45 and Radau from the last method run); ratios to the faster scipy method (< 1: tiremodel "
          "faster).\nevents: mode changes reported by tiremodel / breakaway, lock and reversal events of the peer; "
          "max|dV|: largest difference of V_x on the output grid.")
    if args.markdown:
        print("\n" + "\n".join(md))
    print("\nwhat one more output row costs (from the table's warm and fastest scipy times):\n" + _per_row(marginal))
    for title, text in profiles:
        print(f"\nwhere the warm run's time goes, {title} (the fastest of {args.repeats} instrumented runs):\n{text}")
    return 0


class _Timed:
    """A callable that adds the time spent in it to ``totals[key]`` and counts its calls.

    A call made from within another call of the same key (the mode machine's
    ``settle`` calling its ``crossed``) is neither timed nor counted again.
    """

    def __init__(self, fn, key: str, totals: dict) -> None:
        self.fn, self.key, self.totals = fn, key, totals

    def __call__(self, *args, **kwargs):
        active = self.totals.setdefault("active", set())
        if self.key in active:
            return self.fn(*args, **kwargs)
        active.add(self.key)
        start = time.perf_counter()
        try:
            return self.fn(*args, **kwargs)
        finally:
            spent, calls = self.totals.get(self.key, (0.0, 0))
            self.totals[self.key] = (spent + time.perf_counter() - start, calls + 1)
            active.discard(self.key)


COMPONENTS = ("IDAS", "outputs kernel", "guard and interpolant kernels", "invariants", "mode machine")
"""The parts of a warm run the profile times; the rest of the run is "other (Python)"."""


def _profile(sim: HybridSimulator, run, repeats: int) -> str:
    """Where a warm run's time goes, by component: the fastest of ``repeats`` instrumented runs.

    Every IDAS call (the integrators, through ``HybridSimulator.stepper``), every
    kernel call (the outputs at the end of the run; the guards and the states'
    interpolant during it), the invariant check and the mode machine's calls are
    timed; what is left is the Python around them. The timers add about 0.5 us
    a call, so the instrumented run is a little slower than the warm one.
    """
    import tiremodel.hybrid as hybrid

    saved = (sim.stepper, sim._kernels, hybrid.check_invariants,
             {name: getattr(sim.machine, name) for name in ("settle", "initial", "z", "crossed", "info")})
    best: tuple[float, dict] = (math.inf, {})
    try:
        for _ in range(repeats):
            totals: dict = {}
            stepper = saved[0]
            sim.stepper = lambda *a, _t=totals, **k: _Timed(stepper(*a, **k), "IDAS", _t)
            sim._kernels = {key: _Timed(kernel, "outputs kernel" if key == "outputs" else
                                        "guard and interpolant kernels", totals)
                            for key, kernel in saved[1].items()}
            hybrid.check_invariants = _Timed(saved[2], "invariants", totals)
            for name, fn in saved[3].items():
                setattr(sim.machine, name, _Timed(fn, "mode machine", totals))
            start = time.perf_counter()
            run()
            total = time.perf_counter() - start
            if total < best[0]:
                best = (total, totals)
    finally:
        sim.stepper, sim._kernels, hybrid.check_invariants = saved[:3]
        for name in saved[3]:
            delattr(sim.machine, name)  # (the instance attributes go; the class's methods are seen again)
    total, totals = best
    lines = [f"{'component':<30} {'ms':>7} {'share':>6} {'calls':>6}"]
    rest = total
    for key in COMPONENTS:
        spent, calls = totals.get(key, (0.0, 0))
        rest -= spent
        lines.append(f"{key:<30} {spent * 1e3:>7.3f} {spent / total:>6.0%} {calls:>6}")
    lines.append(f"{'other (Python)':<30} {rest * 1e3:>7.3f} {rest / total:>6.0%}")
    lines.append(f"{'instrumented run':<30} {total * 1e3:>7.3f}")
    return "\n".join(lines)


def _per_row(marginal: dict) -> str:
    """What one more output row costs: (time at 1 ms - time at 10 ms) / (rows at 1 ms - rows at 10 ms)."""
    lines = [f"{'scenario':<22} {'tm warm ns/row':>14} {'fastest scipy ns/row':>20}"]
    for name, by_step in marginal.items():
        (rows1, tm1, sp1), (rows10, tm10, sp10) = by_step["1 ms"], by_step["10 ms"]
        extra = rows1 - rows10
        lines.append(f"{name:<22} {(tm1 - tm10) / extra * 1e9:>14.0f} {(sp1 - sp10) / extra * 1e9:>20.0f}")
    return "\n".join(lines)


if __name__ == "__main__":
    sys.exit(main())
