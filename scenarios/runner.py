"""``tiremodel run``: every scenario under the paths, in parallel processes, each judged by its ``[expect]``.

A scenario runs in a worker process through :func:`scenarios.dispatch.run_scenario`
(an optimal-control scenario is judged on its plan's hybrid replay); a bad file
or a solver failure is that scenario's error and never stops the others. With
a report directory each worker also writes its scenario's results and figure
there, under the scenario's path relative to the paths given (so two
``a.toml`` in two directories keep two sets of files).
"""

from __future__ import annotations

import math
import multiprocessing
import os
import signal
import sys
import time
from collections.abc import Callable, Iterator, Sequence
from concurrent.futures import Future, ProcessPoolExecutor, as_completed
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from tiremodel.errors import RunInterrupted, ScenarioError, SolverError, TireModelError
from tiremodel.interrupts import clear_ctrl_c_latch, ctrl_c_latched, latch_ctrl_c, raise_and_latch

__all__ = ["ScenarioRun", "find_scenarios", "in_worker", "pooled", "report_stems", "run_file", "run_files"]

EXIT_OK, EXIT_FAILED, EXIT_BAD_INPUT, EXIT_SOLVER = 0, 1, 2, 3


@dataclass
class ScenarioRun:
    """The outcome of one scenario file in ``tiremodel run``.

    Attributes
    ----------
    file : str
    status : str
        ``"pass"``, ``"fail"`` or ``"error"``.
    code : int
        Its share of the exit code: 0, 1 (an expectation failed), 2 (bad input), 3 (a solver failed).
    name, description, kind : str
    checks : list of str
        ``figure = value op bound`` per ``[expect]`` key (``FAIL`` marked).
    figures : dict
        Every figure of :data:`scenarios.expect.FIGURES` (None where it does not apply).
    summary : dict or None
        The controller's or the optimal control's summary.
    message : str
        The error, for ``"error"``.
    seconds : float
        Wall time of the scenario in its worker.
    outputs : dict of str to str
        The files written for the report, relative to the report directory (``figure``, ``csv``, ...).
    """

    file: str
    status: str
    code: int
    name: str = ""
    description: str = ""
    kind: str = ""
    checks: list[str] = field(default_factory=list)
    figures: dict[str, float | None] = field(default_factory=dict)
    summary: dict[str, Any] | None = None
    message: str = ""
    seconds: float = 0.0
    outputs: dict[str, str] = field(default_factory=dict)
    notes: list[str] = field(default_factory=list)
    detail: str = ""

    def line(self) -> str:
        """The run's line on stdout: verdict, name, file, each measured figure beside its bound, and a detail."""
        if self.status == "error":
            return f"ERROR {self.message}"
        tail = f" [{self.detail}]" if self.detail else ""
        return f"{self.status.upper()} {self.name} ({self.file}): " + "; ".join(self.checks) + tail


def _detail(summary: dict[str, Any] | None) -> str:
    """One phrase on the controller or the optimal plan, beside the checks."""
    if not summary:
        return ""
    if summary.get("type") == "optimal_control":
        h = summary.get("hybrid") or {}
        hd = h.get("stopping_distance_m")
        replay = f"{hd:.4f} m" if hd is not None else "not stopped"
        return (f"judged on the hybrid replay: {replay}, traction {100 * h.get('traction_fraction', 0):.1f} %; "
                f"plan {summary['stopping_distance_m']:.4f} m on the smooth model, ideal "
                f"{summary['ideal_distance_m']:.4f} m")
    st = summary.get("step_time_ms") or summary.get("solve_time_ms") or {}
    return (f"{summary.get('type')}: {summary.get('steps')} steps, {summary.get('failures')} failures, step time "
            f"median {st.get('median', 0):.3g} ms, max {st.get('max', 0):.3g} ms")


def find_scenarios(paths: Sequence[str | Path]) -> list[Path]:
    """The scenario files under ``paths``: each directory searched for ``*.toml``, sorted; files as given.

    A file reached twice (given, and under a directory given) is run once.
    """
    files: list[Path] = []
    for p in paths:
        path = Path(p)
        files.extend(sorted(path.rglob("*.toml")) if path.is_dir() else [path])
    seen: set[Path] = set()
    unique = []
    for f in files:
        if f.resolve() not in seen:
            seen.add(f.resolve())
            unique.append(f)
    return unique


def report_stems(files: Sequence[Path]) -> dict[Path, str]:
    """A unique stem per file for its report files: its path relative to the files' common directory, sans suffix."""
    absolute = [f.resolve() for f in files]
    parents = {a.parent for a in absolute}
    root = Path(os.path.commonpath([str(p) for p in parents])) if parents else Path()
    return {f: a.relative_to(root).with_suffix("").as_posix() for f, a in zip(files, absolute)}


def _finite(v: Any) -> Any:
    if isinstance(v, float) and not math.isfinite(v):
        return None
    if isinstance(v, dict):
        return {k: _finite(x) for k, x in v.items()}
    if isinstance(v, (list, tuple)):
        return [_finite(x) for x in v]
    return v


def run_file(file: str | Path, report: str | Path | None = None, stem: str = "") -> ScenarioRun:
    """Run one scenario file and judge it; with ``report``, write its results and figure under ``report/stem``.

    Never raises: bad input and solver failures are the scenario's error (codes 2 and 3), and so is anything
    unforeseen (a bug, a report file that cannot be written), which is reported as an internal error (3).
    """
    start = time.perf_counter()
    try:
        return _run_file(str(file), report, stem, start)
    except KeyboardInterrupt:
        raise
    except Exception as exc:
        return ScenarioRun(str(file), "error", EXIT_SOLVER, message=f"{file}: internal error: "
                           f"{type(exc).__name__}: {exc}", seconds=time.perf_counter() - start)


def _run_file(file: str, report: str | Path | None, stem: str, start: float) -> ScenarioRun:
    from .dispatch import RunKind, run_scenario
    from .expect import check_expectations, measure
    from .format import load_scenario

    scn = None
    try:
        scn = load_scenario(file)
        outcome = run_scenario(scn)
    except RunInterrupted:  # the user's Ctrl-C ends the whole command, not only this scenario
        raise KeyboardInterrupt from None
    except TireModelError as err:
        msg = str(err) if str(err).startswith(file) else f"{file}: {err}"
        code = EXIT_SOLVER if isinstance(err, SolverError) else EXIT_BAD_INPUT
        failed = ScenarioRun(file, "error", code, message=msg, name=scn.name if scn is not None else "")
        partial = getattr(err, "partial_result", None)
        if report is not None and scn is not None and partial is not None and len(partial):
            # what was computed up to the failure is kept, as simulate keeps it
            summary = getattr(err, "controller_summary", None)
            failed.summary = _finite(summary)
            failed.outputs = _write_report(scn, partial, None, failed.summary, scn.name, Path(report), stem)
        failed.seconds = time.perf_counter() - start
        return failed
    ok, checks = check_expectations(outcome.result, scn.expect, scn.file, slip_kind=scn.tire.slip_kind)
    run = ScenarioRun(file, "pass" if ok else "fail", EXIT_OK if ok else EXIT_FAILED, name=outcome.title,
                      description=str(scn.data.get("description", "")).strip(), kind=outcome.kind.value,
                      checks=checks if scn.expect else ["no [expect]"], figures=_finite(measure(outcome.result)),
                      summary=_finite(outcome.summary), notes=list(outcome.notes), detail=_detail(outcome.summary))
    if report is not None:
        plan = outcome.plan if outcome.kind is RunKind.OPTIMAL_CONTROL else None
        run.outputs = _write_report(scn, outcome.result, plan, run.summary, outcome.title, Path(report), stem)
    run.seconds = time.perf_counter() - start
    return run


REPORT_FILES = {"csv": ".csv", "events": ".events.csv", "figure": ".png", "plan": ".plan.csv",
                "summary": ".summary.json"}
"""The files ``run --report`` writes for a scenario: what each is, and its name after the scenario's stem
(:func:`report_stems`; the stem and the suffix joined as text: a stem ``a.x`` is not ``a.csv``)."""


def _write_report(scn: Any, result: Any, plan: Any, summary: dict[str, Any] | None, title: str, report: Path,
                  stem: str) -> dict[str, str]:
    """A scenario's files under ``report/stem``: its rows, events, plan, summary and figure; their relative paths."""
    import json

    from .figures import plot_plan, plot_result

    (report / stem).parent.mkdir(parents=True, exist_ok=True)
    outputs = {key: f"{stem}{REPORT_FILES[key]}" for key in ("csv", "events", "figure")}
    if plan is not None:
        outputs["plan"] = f"{stem}{REPORT_FILES['plan']}"
    if summary is not None:
        outputs["summary"] = f"{stem}{REPORT_FILES['summary']}"
    path = {key: report / name for key, name in outputs.items()}
    result.write_csv(path["csv"])
    result.write_events_csv(path["events"])
    slip = scn.tire.slip_friction_parameterization.value.lower()
    if plan is not None:
        plan.write_csv(path["plan"])
        plot_plan(plan, result, path["figure"], title=title, ideal_distance=(summary or {}).get("ideal_distance_m"),
                  slip=slip)
    else:
        demand = scn.inputs["T"].value(result.t) if "T" in scn.inputs else None
        plot_result(result, path["figure"], title=title, tire_radius=scn.tire.tire_radius, demand=demand, slip=slip)
    if summary is not None:
        path["summary"].write_text(json.dumps(summary, indent=2, default=str) + "\n")
    return outputs


def pooled(fn: Callable[..., Any], tasks: Sequence[tuple[Any, ...]],
           workers: int) -> Iterator[tuple[tuple[Any, ...], Future[Any]]]:
    """``fn(*task)`` for every task on ``workers`` worker processes; each task and its finished future, as they end.

    Fork where there is one, else spawn. A Ctrl-C sent to the whole command
    (the terminal's process group) reaches every worker: one running a task
    stops it (:func:`in_worker`), one that waits for work only notes it
    (rather than dying with a traceback), and either starts no further task;
    the tasks not started are cancelled (on Ctrl-C here, or when the caller
    stops early), so the command ends as soon as the running tasks have
    stopped, not after the tasks already queued to the workers.
    """
    methods = multiprocessing.get_all_start_methods()
    context = multiprocessing.get_context("fork" if "fork" in methods else "spawn")
    with ProcessPoolExecutor(max_workers=workers, mp_context=context, initializer=_worker_starts) as pool:
        futures = {pool.submit(in_worker, fn, *task): task for task in tasks}
        try:
            for fut in as_completed(futures):
                yield futures[fut], fut
        except BaseException:
            pool.shutdown(wait=True, cancel_futures=True)
            raise


def in_worker(fn: Callable[..., Any], *args: Any) -> Any:
    """``fn(*args)`` in a worker of :func:`pooled`, Ctrl-C raising while it runs and latched.

    Raises KeyboardInterrupt without running ``fn`` once a Ctrl-C has reached
    the worker. The latch (:func:`tiremodel.interrupts.raise_and_latch`) keeps a
    Ctrl-C that CasADi swallowed while the scenario was being set up (its
    controller built): the engine's run then stops at its first check.
    """
    if ctrl_c_latched():
        raise KeyboardInterrupt
    signal.signal(signal.SIGINT, raise_and_latch)
    try:
        return fn(*args)
    finally:
        _between_tasks()


def _worker_starts() -> None:
    clear_ctrl_c_latch()  # (a forked worker inherits the parent's latch)
    _between_tasks()


def _between_tasks() -> None:
    signal.signal(signal.SIGINT, latch_ctrl_c)


def _in_order(files: Sequence[Path], report: Path | None, stems: dict[Path, str],
              workers: int) -> Iterator[ScenarioRun]:
    if workers <= 1 or len(files) <= 1:
        for f in files:
            yield run_file(f, report, stems[f])
        return
    for (f, _, _), fut in pooled(run_file, [(f, report, stems[f]) for f in files], min(workers, len(files))):
        try:
            yield fut.result()
        except Exception as exc:  # a worker died (out of memory, a crash in C): that scenario's error
            yield ScenarioRun(str(f), "error", EXIT_SOLVER, message=f"{f}: the worker process failed: "
                                                                    f"{type(exc).__name__}: {exc}")


def run_files(files: Sequence[Path], *, workers: int | None = None, report: Path | None = None,
              on_result: Callable[[ScenarioRun, int, int], None] | None = None) -> list[ScenarioRun]:
    """Run every file (``workers`` processes, default every core); return the runs in the files' order.

    ``on_result(run, done, total)`` is called as each scenario finishes.
    """
    if not files:
        raise ScenarioError("no scenario files (*.toml) found")
    stems = report_stems(files)
    by_file: dict[str, ScenarioRun] = {}
    for n, run in enumerate(_in_order(files, report, stems, workers or os.cpu_count() or 1), 1):
        by_file[run.file] = run
        if on_result:
            on_result(run, n, len(files))
    return [by_file[str(f)] for f in files]


def exit_code(runs: Sequence[ScenarioRun]) -> int:
    """2 if any file is bad, else 3 if a solver failed, else 1 if an expectation failed, else 0."""
    codes = {r.code for r in runs}
    for code in (EXIT_BAD_INPUT, EXIT_SOLVER, EXIT_FAILED):
        if code in codes:
            return code
    return EXIT_OK


def progress_line(done: int, total: int, text: str) -> None:
    """Redraw one progress line on stderr when it is a terminal."""
    if sys.stderr.isatty():
        width = 24
        filled = round(width * done / total)
        print(f"\r[{'#' * filled}{'-' * (width - filled)}] {done}/{total} {text}\033[K", end="", file=sys.stderr,
              flush=True)
        if done == total:
            print(file=sys.stderr)
