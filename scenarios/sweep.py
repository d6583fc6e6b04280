"""Sweeps: a scenario over the Cartesian product of grids, on a process pool or a Dask cluster, resumable.

``tiremodel sweep FILE --grid KEY=VALUES [--grid ...] --out RESULTS.csv
[--workers N | --dask ADDRESS] [--resume]`` (scenario-format.md). Any kind of
scenario sweeps (open loop, closed loop, optimal control; :mod:`scenarios.dispatch`
runs each case); ``tiremodel study`` is the same engine on an optimal-control
scenario, with the study figure.

Every case is built and checked (its scenario parsed, its ``[expect]``,
``[controller]`` and ``[optimal_control]`` read) before the first runs, so a bad
key or value is a one-line error naming the case. The cases run along a
serpentine path through the grid, each its own task on a worker process, but
optimal-control cases in chunks of neighbours, each warm-started from the one
before it in its chunk (they differ in one value). One process, the caller's,
writes RESULTS.csv: a row per case, appended and flushed as its task finishes;
with ``--resume`` the cases already in the file are skipped (a torn last line,
from a kill in mid-write, is cut off first), so a killed sweep loses at most
the tasks in flight and never writes a case twice.
"""

from __future__ import annotations

import csv
import io
import itertools
import math
import os
import sys
import time
from collections.abc import Callable, Iterable, Iterator, Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from tiremodel.errors import ParameterError, RunInterrupted, ScenarioError, SolverError, TireModelError
from tiremodel.scenario import Scenario
from tiremodel.units import Kind, to_si

from .dispatch import ORACLE_LABEL, RunKind, kind_of, run_scenario, validate
from .expect import SWEEP_FIGURES, check_expectations, measure
from .format import parse_scenario, with_override
from .grid import KINETIC, STATIC, Axis, case_name, follows_static, serpentine, settings

__all__ = ["CASE_COLUMNS", "Case", "SweepPlan", "plan_sweep", "run_sweep", "read_done"]

CASE_COLUMNS = ("status", *SWEEP_FIGURES, "v0", "mu_s", "mu_k", "plan_stopping_distance", "plan_stopping_time",
                "ideal_distance", "locked_wheel_distance", "over_ideal_percent", "ipopt_iterations", "solve_time",
                "wall_time", "road", "message")
"""The columns of RESULTS.csv after ``case`` and one column per grid key (units in :mod:`scenarios.columns`)."""

BAD_INPUT, SOLVER_FAILURE = "bad input", "solver failure"
"""How the message of an error row starts: a case refused as bad input (exit 2, e.g. a table left under Error)
or one whose solver failed (exit 3)."""

MAX_CHUNK = 4
"""Cases per task at most: neighbours warm-start each other within a task; a kill loses the tasks in flight."""


@dataclass(frozen=True)
class Case:
    """One case of a sweep: its index in the product (first key slowest), its settings and its scenario data."""

    index: int
    settings: tuple[tuple[str, Any], ...]
    data: dict[str, Any]


@dataclass(frozen=True)
class SweepPlan:
    """The checked cases of a sweep and the header of RESULTS.csv."""

    file: str
    keys: tuple[str, ...]
    cases: tuple[Case, ...]
    chunks: tuple[tuple[int, ...], ...]
    kind: RunKind
    ratio: float | None

    @property
    def columns(self) -> tuple[str, ...]:
        return ("case", *self.keys, *CASE_COLUMNS)


def _case_scenario(scn: Scenario, grid: list[Axis], idx: tuple[int, ...], ratio: float | None
                   ) -> tuple[tuple[tuple[str, Any], ...], dict[str, Any]]:
    pairs = settings(grid, idx)
    data: dict[str, Any] = scn.data
    extra = []
    if ratio is not None:
        static = dict(pairs)[STATIC]
        try:
            extra.append((KINETIC, ratio * to_si(static, Kind.DIMENSIONLESS, STATIC)))
        except ParameterError as exc:
            raise ScenarioError(f"--grid {STATIC}: {static!r} {exc.rule}", scn.file, STATIC) from None
    for key, value in [*pairs, *extra]:
        data = with_override(data, key, value, scn.file)
    return tuple(pairs), data


def plan_sweep(scn: Scenario, grid: list[Axis]) -> SweepPlan:
    """Build and check every case of the grid.

    Raises
    ------
    ScenarioError
        A grid key or value is bad, or a case breaks a rule (the message names the case and the key).
    """
    sizes = [len(steps) for _, steps in grid]
    ratio = follows_static(scn, grid)
    product = list(itertools.product(*(range(n) for n in sizes)))
    number = {idx: i for i, idx in enumerate(product)}
    cases: dict[tuple[int, ...], Case] = {}
    kinds = set()
    for idx in product:
        pairs, data = _case_scenario(scn, grid, idx, ratio)
        try:
            case_scn = parse_scenario(data, scn.file)
            validate(case_scn)
        except ScenarioError as err:
            hint = ""
            if err.key in (STATIC, KINETIC) and "kinetic" in str(err):
                hint = ("; step both on one axis with mu_k < mu_s in every step, "
                        f"--grid {STATIC}:{KINETIC}=0.3:0.2,0.9:0.7")
            raise ScenarioError(f"grid case {case_name(grid, idx)}: {err.reason}{hint}", scn.file, err.key) from None
        kinds.add(kind_of(case_scn))
        cases[idx] = Case(number[idx], pairs, data)
    order = [number[idx] for idx in serpentine(sizes)]
    keys = tuple(k for keys, _ in grid for k in keys)
    kind = kinds.pop() if len(kinds) == 1 else kind_of(scn)
    # neighbours share a task only to warm-start an optimal-control case from the one before; every other case is
    # a task of its own, so that its row is written as it finishes (scenario-format.md)
    chunk = max(1, min(MAX_CHUNK, math.ceil(len(order) / (4 * (os.cpu_count() or 1))))) \
        if kind is RunKind.OPTIMAL_CONTROL else 1
    chunks = tuple(tuple(order[i:i + chunk]) for i in range(0, len(order), chunk))
    return SweepPlan(scn.file, keys, tuple(cases[idx] for idx in product), chunks, kind, ratio)


# -- one case, in a worker --------------------------------------------------------------------
def _text(value: Any) -> str:
    """A cell of RESULTS.csv: empty for a figure that does not apply (None, NaN, infinite)."""
    if value is None:
        return ""
    if isinstance(value, bool):  # as TOML and --grid spell it (Python's True was written)
        return "true" if value else "false"
    if isinstance(value, float):
        return repr(value) if math.isfinite(value) else ""
    return str(value)


def case_row(case: Case, file: str, warm: Any = None) -> tuple[dict[str, Any], Any]:
    """Run one case; return its row of RESULTS.csv (cells as text) and its solution (a warm start, or None)."""
    row: dict[str, Any] = {"case": case.index, **{k: v for k, v in case.settings}}
    start = time.perf_counter()
    solution = None
    try:
        scn = parse_scenario(case.data, file)
        outcome = run_scenario(scn, warm_start=warm)
    except RunInterrupted:  # the user's Ctrl-C ends the sweep, not only this case
        raise KeyboardInterrupt from None
    except TireModelError as err:
        # which kind of error it is stays in the file (the exit code of a sweep, resumed or not, is read from it)
        kind = SOLVER_FAILURE if isinstance(err, SolverError) else BAD_INPUT
        row.update(status="error", message=f"{kind}: {err}".replace("\n", " "))
    else:
        ok, lines = check_expectations(outcome.result, scn.expect, scn.file, slip_kind=scn.tire.slip_kind)
        fig = measure(outcome.result)
        row.update({name: fig[name] for name in SWEEP_FIGURES})
        row.update(status="pass" if ok else "fail", message="; ".join(line for line in lines if "FAIL" in line))
        s = outcome.summary
        if outcome.kind is RunKind.CLOSED_LOOP and s is not None:
            row["road"] = f"known ({ORACLE_LABEL})" if outcome.oracle else s.get("road", "")
        if outcome.kind is RunKind.OPTIMAL_CONTROL and s is not None:
            solution = outcome.solution
            ideal = s["ideal_distance_m"]
            row.update(v0=scn.initial.speed, mu_s=s["mu_s"], mu_k=s["mu_k"],
                       plan_stopping_distance=s["stopping_distance_m"], plan_stopping_time=s["stopping_time_s"],
                       ideal_distance=ideal, locked_wheel_distance=s["locked_wheel_distance_m"],
                       over_ideal_percent=100 * (fig["stopping_distance"] / ideal - 1) if ideal > 0 else None,
                       ipopt_iterations=s["iterations"], solve_time=s["solve_time_s"])
    row["wall_time"] = time.perf_counter() - start
    return {k: _text(v) for k, v in row.items()}, solution


def run_chunk(cases: Sequence[Case], file: str) -> list[dict[str, Any]]:
    """Run neighbouring cases in order, each optimal-control case warm-started from the one before."""
    rows, warm = [], None
    for case in cases:
        row, solution = case_row(case, file, warm)
        warm = solution if solution is not None else warm
        rows.append(row)
    return rows


# -- RESULTS.csv ----------------------------------------------------------------------------
def identity_path(out: Path) -> Path:
    """The file beside RESULTS.csv that says which sweep wrote it (``RESULTS.sweep.json``)."""
    return out.with_name(out.stem + ".sweep.json")


def fingerprint(plan: SweepPlan) -> str:
    """A digest of every case's scenario data and grid values: the same for the same sweep, whatever the run."""
    import hashlib
    import json

    cases = [[c.index, [[k, _text(v)] for k, v in c.settings], c.data] for c in plan.cases]
    return hashlib.sha256(json.dumps(cases, sort_keys=True, default=str).encode()).hexdigest()


def check_identity(out: Path, plan: SweepPlan) -> None:
    """Refuse to resume a RESULTS.csv that another sweep (another scenario, or the same one changed) wrote.

    Raises
    ------
    ScenarioError
        No identity file beside it (a file no sweep wrote), or another sweep's.
    """
    import json

    side = identity_path(out)
    try:
        found = json.loads(side.read_text()).get("fingerprint")
    except (OSError, ValueError, AttributeError):
        raise ScenarioError(f"--resume: {out}: no readable {side.name} beside it says which sweep wrote it; "
                            "run without --resume to start it anew", str(out)) from None
    if found != fingerprint(plan):
        raise ScenarioError(f"--resume: {out} was written by another sweep (another scenario, grid or scenario "
                            f"file than {plan.file}, by {side.name}); run without --resume to start it anew",
                            str(out))


def write_identity(out: Path, plan: SweepPlan) -> None:
    import json

    identity_path(out).write_text(json.dumps({"scenario": plan.file, "grid": list(plan.keys),
                                              "fingerprint": fingerprint(plan)}, indent=2) + "\n")


def read_done(path: Path, plan: SweepPlan) -> set[int]:
    """The cases already in RESULTS.csv (``--resume``), after cutting off a torn last line.

    Raises
    ------
    ScenarioError
        The file's header is not this sweep's, or a row's grid values are not
        its case's (it was written by another sweep).
    """
    raw = path.read_bytes()
    if raw and not raw.endswith(b"\n"):
        cut = raw.rfind(b"\n") + 1
        with open(path, "r+b") as fh:
            fh.truncate(cut)
        raw = raw[:cut]
    if not raw:
        return set()
    reader = csv.DictReader(io.StringIO(raw.decode()))
    if tuple(reader.fieldnames or ()) != plan.columns:
        raise ScenarioError(f"--resume: {path} has the columns {','.join(reader.fieldnames or ())}, not this "
                            f"sweep's {','.join(plan.columns)}", str(path))
    done: set[int] = set()
    for line, row in enumerate(reader, 2):
        try:
            index = int(row["case"])
            case = plan.cases[index]
        except (ValueError, IndexError):
            raise ScenarioError(f"--resume: {path} line {line}: case {row['case']!r} is not a case of this sweep",
                                str(path)) from None
        if any(row[k] != _text(v) for k, v in case.settings):
            raise ScenarioError(f"--resume: {path} line {line}: case {index} has other grid values than this "
                                "sweep's (another sweep wrote the file)", str(path))
        if index in done:
            raise ScenarioError(f"--resume: {path} line {line}: case {index} is in the file twice", str(path))
        done.add(index)
    return done


class _Writer:
    """Appends rows to RESULTS.csv, one flushed write per row (a kill leaves whole rows, at most one torn)."""

    def __init__(self, path: Path, columns: Sequence[str], append: bool) -> None:
        new = not (append and path.exists() and path.stat().st_size > 0)
        self.fh = open(path, "a" if not new else "w", newline="")
        self.columns = list(columns)
        if new:
            self._write(self.columns)

    def _write(self, cells: Sequence[str]) -> None:
        buf = io.StringIO()
        csv.writer(buf, lineterminator="\n").writerow(cells)
        self.fh.write(buf.getvalue())
        self.fh.flush()

    def row(self, row: Mapping[str, str]) -> None:
        self._write([row.get(c, "") for c in self.columns])

    def close(self) -> None:
        self.fh.close()


# -- executors ------------------------------------------------------------------------------
def _local(chunks: list[list[Case]], file: str, workers: int) -> Iterator[list[dict[str, Any]]]:
    if workers == 1:
        for chunk in chunks:
            yield run_chunk(chunk, file)
        return
    from .runner import pooled

    for _, fut in pooled(run_chunk, [(chunk, file) for chunk in chunks], workers):
        yield fut.result()


def _dask(chunks: list[list[Case]], file: str, address: str) -> Iterator[list[dict[str, Any]]]:
    try:
        from distributed import Client, as_completed
    except ImportError:
        raise ScenarioError("--dask needs dask.distributed: pip install \"tiremodel[dask]\"") from None
    try:
        client = Client(address, timeout=10)
    except (OSError, TimeoutError, ValueError) as exc:
        raise ScenarioError(f"--dask {address}: cannot reach the scheduler ({type(exc).__name__}: {exc})") from None
    try:
        futures = [client.submit(run_chunk, chunk, file, pure=False) for chunk in chunks]
        for fut in as_completed(futures):
            yield fut.result()
    finally:
        client.close()


def run_sweep(plan: SweepPlan, out: Path, *, workers: int | None = None, dask: str | None = None,
              resume: bool = False, progress: Callable[[int, int, dict[str, Any]], None] | None = None
              ) -> tuple[list[dict[str, Any]], int]:
    """Run the plan's cases not yet in ``out``; append their rows; return all rows of the file and the number run.

    Parameters
    ----------
    plan : SweepPlan
    out : Path
        RESULTS.csv.
    workers : int, optional
        Local worker processes (default: every core); 1 runs in this process.
    dask : str, optional
        The address of a Dask distributed scheduler (``tcp://HOST:PORT``), instead of local processes.
    resume : bool
        Skip the cases already in ``out`` (else ``out`` is written anew).
    progress : callable, optional
        Called with (done, total, row) as each case's row is written.
    """
    resuming = resume and out.exists()
    if resuming:
        check_identity(out, plan)
    else:
        write_identity(out, plan)
    done = read_done(out, plan) if resuming else set()
    todo = [[plan.cases[i] for i in chunk if i not in done] for chunk in plan.chunks]
    todo = [chunk for chunk in todo if chunk]
    total = sum(len(c) for c in todo)
    writer = _Writer(out, plan.columns, append=resume)
    ran = 0
    try:
        source: Iterable[list[dict[str, Any]]]
        if dask:
            source = _dask(todo, plan.file, dask)
        else:
            source = _local(todo, plan.file, workers or os.cpu_count() or 1)
        for rows in source:
            for row in rows:
                writer.row(row)
                ran += 1
                if progress:
                    progress(ran, total, row)
    finally:
        writer.close()
    with open(out, newline="") as fh:
        rows_all = list(csv.DictReader(fh))
    return rows_all, ran


def note_ratio(plan: SweepPlan) -> None:
    """Say on stderr that the kinetic coefficient follows the static one (see :mod:`scenarios.grid`)."""
    if plan.ratio is not None:
        print(f"note: {KINETIC} follows {STATIC} at the scenario's ratio mu_k/mu_s = {plan.ratio:.4g} "
              f"(put {KINETIC} on the grid to sweep it yourself)", file=sys.stderr)
