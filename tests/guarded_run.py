"""Scenario runs for the property and regression tests: in a worker process with a time limit, then judged.

A scenario mapping is parsed by the project's own loader
(:func:`scenarios.format.parse_scenario`) and run by
:func:`scenarios.dispatch.run_scenario`, what ``tiremodel simulate`` runs (open
loop through :func:`tiremodel.runner.simulate`, or with the scenario's
controller), in one long-lived worker process. A run that has not answered within
:data:`TIME_LIMIT` is a hang: the worker is killed (a run stuck in IDAS's C
code ignores signals) and a fresh one serves the next scenario. The limit is a
guard, never an assertion about speed.

:func:`problems` then judges an outcome: the run succeeded or raised one of the
errors the scenario allows, its rows (the partial rows of a failure too) obey
:func:`tiremodel.invariants.find_violations`, its energy balance closes and
its distance and speed are finite.
"""

from __future__ import annotations

import atexit
import multiprocessing as mp
import traceback
import warnings
from dataclasses import dataclass
from typing import Any

import numpy as np

from scenario_data import dump_toml
from tiremodel.invariants import find_violations
from tiremodel.results import SimulationResult
from scenarios.format import parse_scenario

TIME_LIMIT = 60.0
"""Seconds a worker may take for one scenario before it counts as a hang (a guard, not a speed test).

Runs here take well under a second; the margin covers a loaded, shared machine."""

STARTUP_LIMIT = 120.0
"""Seconds a fresh worker may take to import the toolkit."""

ENERGY_RTOL = 1e-6
"""The energy balance closes to this fraction of the run's energy scale (its largest energy term)."""

ENERGY_ATOL = 1e-4
"""... plus this many joules: each energy integral is integrated to an absolute tolerance of 1e-6 J, and
its local errors add up over the steps of a run (100 times that covers runs that barely move)."""


@dataclass
class Outcome:
    """What a guarded run gave.

    Attributes
    ----------
    result : SimulationResult or None
        The result of a run that returned, else the partial result attached to its error.
    error : str
        The class name of the exception raised ("" for none, "Timeout" for a hang,
        "WorkerDied" for a crash of the process).
    message : str
        The exception's message (with its traceback when it is no TireModelError).
    stderr : str
        What the run wrote to file descriptor 2 (``"raw"`` runs only).
    """

    result: SimulationResult | None = None
    error: str = ""
    message: str = ""
    stderr: str = ""


def _serve(conn: Any) -> None:
    """The worker: receive (how, scenario mapping), send back Outcomes, until None arrives.

    ``how`` is ``"cli"`` (:func:`scenarios.dispatch.run_scenario` with
    ``optimize=False``, what ``tiremodel simulate`` runs: open loop or with the scenario's controller) or ``"raw"``
    (the simulator's own ``run``, CasADi's stderr captured instead of silenced).
    """
    warnings.filterwarnings("ignore")
    from scenarios.dispatch import run_scenario
    from tiremodel.errors import TireModelError

    conn.send("ready")
    while True:
        job = conn.recv()
        if job is None:
            return
        how, data = job
        stderr = ""
        try:
            scn = parse_scenario(data, "<random>")
            if how == "raw":
                result, stderr = _raw_run(scn)
            else:
                result = run_scenario(scn, optimize=False).result
            out = Outcome(result, stderr=stderr)
        except TireModelError as exc:
            out = Outcome(exc.partial_result, type(exc).__name__, str(exc))
        except Exception as exc:  # anything else is a bug the test reports with its traceback
            out = Outcome(None, type(exc).__name__, traceback.format_exc())
        conn.send(out)


def _raw_run(scn: Any) -> tuple[SimulationResult, str]:
    """Run a scenario open loop through ``HybridSimulator.run`` with file descriptor 2 captured."""
    import os
    import tempfile

    from tiremodel.runner import build_simulator

    sim = build_simulator(scn)
    with tempfile.TemporaryFile() as tmp:
        saved = os.dup(2)
        os.dup2(tmp.fileno(), 2)
        try:
            result = sim.run(scn.initial, scn.inputs, scn.stop_time, scn.output_step)
        finally:
            os.dup2(saved, 2)
            os.close(saved)
        tmp.seek(0)
        return result, tmp.read().decode(errors="replace")


class GuardedRunner:
    """One worker process that runs scenarios, replaced when a run hangs or crashes."""

    def __init__(self) -> None:
        self._ctx = mp.get_context("spawn")
        self._proc: Any = None
        self._conn: Any = None

    def _start(self) -> None:
        self._conn, child = self._ctx.Pipe()
        self._proc = self._ctx.Process(target=_serve, args=(child,), daemon=True)
        self._proc.start()
        child.close()
        # the import of casadi and the toolkit is not part of any scenario's time
        if not (self._conn.poll(STARTUP_LIMIT) and self._conn.recv() == "ready"):
            raise RuntimeError(f"the scenario worker did not start within {STARTUP_LIMIT:g} s")

    def _kill(self) -> None:
        if self._proc is not None and self._proc.pid is not None:
            self._proc.kill()
            self._proc.join()
        if self._conn is not None:
            self._conn.close()
        self._proc = self._conn = None

    def run(self, data: dict[str, Any], time_limit: float = TIME_LIMIT, how: str = "cli") -> Outcome:
        """Run one scenario mapping (``how``: see the worker); past ``time_limit`` [s] it is killed: ``"Timeout"``."""
        if self._proc is None or not self._proc.is_alive():
            self._kill()
            self._start()
        self._conn.send((how, data))
        try:
            if self._conn.poll(time_limit):
                return self._conn.recv()
        except (EOFError, OSError):
            self._kill()
            return Outcome(None, "WorkerDied", "the worker process died during the run")
        self._kill()
        return Outcome(None, "Timeout", f"no answer within {time_limit:g} s: the run hangs")

    def close(self) -> None:
        """Stop the worker."""
        if self._proc is not None and self._proc.is_alive():
            try:
                self._conn.send(None)
                self._proc.join(5)
            except OSError:
                pass
        self._kill()


RUNNER = GuardedRunner()
atexit.register(RUNNER.close)


def problems(data: dict[str, Any], outcome: Outcome, allowed: frozenset[str] = frozenset(),
             required: str = "") -> list[str]:
    """What is wrong with a run of scenario ``data``: empty when it is right.

    Parameters
    ----------
    data : dict
        The scenario mapping (parsed again here for the tire's parameters).
    outcome : Outcome
    allowed : frozenset of str
        Error class names that are a legitimate end of this scenario
        (``"ExtrapolationError"`` under Error extrapolation...).
    required : str
        An error class name this scenario must raise ("" for none).
    """
    params = parse_scenario(data, "<random>").tire
    found = []
    if required and outcome.error != required:
        found.append(f"expected {required}, got {outcome.error or 'success'}: {outcome.message}")
    elif outcome.error and outcome.error not in allowed and outcome.error != required:
        found.append(f"{outcome.error}: {outcome.message}")
    res = outcome.result
    if res is not None and len(res):
        found.extend(v.message for v in find_violations(res, params))
        mislabelled = bool(outcome.error) and res.success  # an error's rows must say they are partial
        found.extend(["a partial result attached to an error says success=True"] * mislabelled)
        for col in ("x", "V_x"):
            bad = np.flatnonzero(~np.isfinite(res.signals[col]))
            if bad.size:
                found.append(f"t = {res.t[bad[0]]:.6g} s: {col} = {res.signals[col][bad[0]]} is not finite")
        found.extend(energy_problems(res))
    return found


def energy_problems(res: SimulationResult) -> list[str]:
    """The energy balance's worst residual if it exceeds ENERGY_RTOL of the run's energy scale (plus ENERGY_ATOL)."""
    s = res.signals
    residual = res.energy_balance()
    lost = sum(abs(e.energy_lost) for e in res.events)
    terms = [s["E_stored"] - s["E_stored"][0]] + [s[k] for k in ("W_axle", "E_friction", "E_rolling", "E_drag",
                                                               "E_damper")]
    scale = max(float(np.max(np.abs(np.asarray(terms)))), lost)
    with np.errstate(invalid="ignore"):
        worst = int(np.nanargmax(np.abs(residual))) if np.any(np.isfinite(residual)) else 0
    if not np.isfinite(residual[worst]) or abs(residual[worst]) > ENERGY_RTOL * scale + ENERGY_ATOL:
        return [f"t = {res.t[worst]:.6g} s: the energy balance is off by {residual[worst]:.6g} J "
                f"(energy scale {scale:.6g} J)"]
    return []


def report(data: dict[str, Any], found: list[str]) -> str:
    """A failure message: what is wrong, then the scenario as a TOML file to reproduce it with."""
    return ("\n".join(found) + "\n\nreproduce with `tiremodel simulate FILE --out r.csv`, FILE:\n\n"
            + dump_toml(data))
