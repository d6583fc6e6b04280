"""The ``tiremodel`` command line (scenario-format.md, "Command line").

Commands: ``simulate``, ``optimize``, ``run``, ``sweep`` (and ``study``, a sweep
of an optimal-control scenario with its figure), ``library`` (where the shipped
scenarios are installed).

Exit codes: 0 success; 1 a scenario's ``[expect]`` failed (``run``, ``sweep``);
2 bad input of any kind (one line naming the file, key or time); 3 a solver
failed; 130 interrupted.

The toolkit is imported when a command needs it, not before: ``--help``,
``--version`` and errors in the command line itself answer at once.
"""

from __future__ import annotations

import argparse
import json
import os
import re
import sys
from collections.abc import Sequence
from pathlib import Path
from typing import TYPE_CHECKING, Any, NoReturn

if TYPE_CHECKING:
    from tiremodel.interrupts import InterruptNote
    from tiremodel.scenario import Scenario

__all__ = ["main"]

EXIT_OK, EXIT_FAILED, EXIT_BAD_INPUT, EXIT_SOLVER, EXIT_INTERRUPTED = 0, 1, 2, 3, 130

FIGURE_FORMATS = ("png", "pdf", "svg", "svgz", "eps", "ps", "jpg", "jpeg", "tif", "tiff", "webp")
"""The figure formats of ``--plot`` (kept here, not read from matplotlib, so that a bad one fails at once)."""


class CommandError(Exception):
    """Bad use of the command line found before any work: one line, exit 2 (or ``code``)."""

    def __init__(self, message: str, code: int = EXIT_BAD_INPUT) -> None:
        super().__init__(message)
        self.code = code


def _version() -> str:
    from importlib import metadata

    try:
        return metadata.version("tiremodel")
    except metadata.PackageNotFoundError:  # pragma: no cover - run from a checkout without installing
        return "unknown"


class _VersionAction(argparse.Action):
    """``--version``: the installed version, looked up only when asked (importlib.metadata is 15 ms of a start)."""

    def __init__(self, option_strings: Sequence[str], dest: str = argparse.SUPPRESS, **kwargs: Any) -> None:
        super().__init__(option_strings, dest, nargs=0, default=argparse.SUPPRESS, **kwargs)

    def __call__(self, parser: argparse.ArgumentParser, namespace: argparse.Namespace, values: Any,
                 option_string: str | None = None) -> None:
        print(f"tiremodel {_version()}")
        parser.exit()


# -- outputs, checked before any work -------------------------------------------------------
def check_outputs(inputs: Sequence[str | Path], outputs: dict[str, str | Path | None], *,
                  figures: Sequence[str] = ()) -> None:
    """Refuse, before any work starts, an output that would overwrite an input or another output, sit in a
    directory that does not exist or cannot be written, or (for ``figures``, the options that name a figure)
    have an unknown format.

    Raises
    ------
    CommandError
        Naming the option and the path.
    """
    seen: dict[Path, str] = {Path(p).resolve(): "the input" for p in inputs}
    for option, path in outputs.items():
        if path is None:
            continue
        p = Path(path)
        where = p.resolve()
        if where in seen:
            other = seen[where]
            what = other if other == "the input" else f"also {other}"
            raise CommandError(f"{option} {path}: is {what}; it would be overwritten; choose another path")
        seen[where] = option
        if where.is_dir():
            raise CommandError(f"{option} {path}: is a directory; give a file name")
        parent = where.parent
        if not parent.is_dir():
            raise CommandError(f"{option} {path}: the directory {p.parent} does not exist")
        if not os.access(parent, os.W_OK) or (where.exists() and not os.access(where, os.W_OK)):
            raise CommandError(f"{option} {path}: cannot be written (permission denied)")
        if option in figures:
            fmt = p.suffix.lower().lstrip(".")
            if fmt not in FIGURE_FORMATS:
                raise CommandError(f"{option} {path}: unknown figure format {p.suffix or '(none)'!r}; use one of "
                                   + ", ".join("." + f for f in FIGURE_FORMATS))


def check_directory(option: str, path: str | Path) -> Path:
    """An output directory, created (with its parents) if missing; it must be writable."""
    d = Path(path)
    if d.exists() and not d.is_dir():
        raise CommandError(f"{option} {path}: exists and is not a directory")
    try:
        d.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise CommandError(f"{option} {path}: cannot be created ({exc.strerror})") from None
    if not os.access(d, os.W_OK):
        raise CommandError(f"{option} {path}: cannot be written (permission denied)")
    return d


def in_file(err: Exception, file: str) -> Exception:
    """``err`` with its message prefixed by the file it is about (once)."""
    if not str(err).startswith(str(file)):
        err.args = (f"{file}: {err}",)
    return err


def print_notes(notes: Sequence[str]) -> None:
    """Warnings (ignored parameters, model simplifications) on stderr, one line each."""
    for note in notes:
        print(f"warning: {note}", file=sys.stderr)


def add_debug_flag(parser: argparse.ArgumentParser) -> None:
    """``--debug`` on a subcommand, not overriding the top-level one."""
    parser.add_argument("--debug", action="store_true", default=argparse.SUPPRESS, help="show tracebacks")


def _load(file: str) -> Scenario:
    """Read and check a scenario: the file and its sections first (fast), then the model's rules."""
    from .reading import check_sections, read_toml

    data = read_toml(file)
    check_sections(data, file)
    from .format import parse_scenario

    scn = parse_scenario(data, file)
    from .dispatch import validate

    validate(scn)
    from tiremodel.units import seed_memo

    seed_memo()  # the memo of pint's verdicts, seeded once the input is known good (not on an error's path)
    return scn


def controller_summary_path(out: Path) -> Path:
    """RESULT.controller.json beside RESULT.csv."""
    return out.with_name(out.stem + ".controller.json")


def summary_path(out: Path) -> Path:
    """TRAJ.summary.json beside TRAJ.csv."""
    return out.with_name(out.stem + ".summary.json")


def hybrid_path(out: Path) -> Path:
    """TRAJ.hybrid.csv beside TRAJ.csv: the plan played on the hybrid plant."""
    return out.with_name(out.stem + ".hybrid.csv")


def _write_json(path: Path, data: Any) -> None:
    from .runner import _finite

    path.write_text(json.dumps(_finite(data), indent=2, allow_nan=False, default=str) + "\n")


def _print_controller(summary: dict[str, Any], path: Path) -> None:
    st = summary.get("step_time_ms") or summary["solve_time_ms"]
    capped = f", {summary['capped']} capped" if summary.get("capped") else ""
    print(f"controller {summary['type']}: {summary['steps']} steps, {summary['failures']} failures{capped}, "
          f"step time median {st['median']:.3g} ms, p99 {st['p99']:.3g} ms, max {st['max']:.3g} ms ({path})")
    if summary.get("design"):
        print(summary["design"])


# -- simulate -------------------------------------------------------------------------------
def _finishing(out: Path) -> InterruptNote:
    """A Ctrl-C while ``simulate`` writes the rows it computed is noted and the files are finished (a long run's
    CSV takes some 10 s a million rows); a second abandons them (exit 130, nothing more written)."""
    from tiremodel.interrupts import InterruptNote

    return InterruptNote(once=True, on_press=lambda: print(
        f"interrupted: finishing {out} (Ctrl-C again to abandon it)", file=sys.stderr, flush=True))


def _write_results(result: Any, out: Path, events: Path | None, summary: dict[str, Any] | None) -> list[str]:
    """Write a run's rows, its events (``--events``) and its controller summary; the files written."""
    result.write_csv(out)
    written = [str(out)]
    if events:
        result.write_events_csv(events)
        written.append(str(events))
    if summary is not None:
        _write_json(controller_summary_path(out), summary)
        written.append(str(controller_summary_path(out)))
    return written


def _cmd_simulate(args: argparse.Namespace) -> int:
    out = Path(args.out)
    events = Path(args.events) if args.events else None
    check_outputs([args.file], {"--out": out, "--events": events, "--plot": args.plot,
                                "(controller summary)": controller_summary_path(out)}, figures=("--plot",))
    scn = _load(args.file)
    print_notes(scn.warnings)
    from tiremodel.errors import TireModelError

    from .dispatch import run_scenario
    from .expect import measure

    try:
        outcome = run_scenario(scn, optimize=False)
    except TireModelError as err:  # keep what was computed (a failure, Ctrl-C): rows, events, controller summary
        in_file(err, scn.file)
        partial = getattr(err, "partial_result", None)
        if partial is not None and len(partial):
            with _finishing(out):
                written = _write_results(partial, out, events, getattr(err, "controller_summary", None))
            err.args = (f"{err} (results up to t = {partial.t[-1]:.6g} s written to {', '.join(written)})",)
        raise
    result, summary = outcome.result, outcome.summary
    print_notes(outcome.notes[len(scn.warnings):])  # (the scenario's own were printed before the run)
    with _finishing(out) as finishing:
        written = _write_results(result, out, events, summary)
        if args.plot:
            from .figures import plot_result

            demand = scn.inputs["T"].value(result.t) if "T" in scn.inputs else None
            plot_result(result, args.plot, title=outcome.title, tire_radius=scn.tire.tire_radius, demand=demand,
                        slip=scn.tire.slip_friction_parameterization.value.lower())
            written.append(str(args.plot))
    if finishing.pressed:
        raise CommandError(f"{scn.file}: interrupted after the run, whose results are written in full to "
                           f"{', '.join(written)}", EXIT_INTERRUPTED)
    if summary is not None:
        _print_controller(summary, controller_summary_path(out))
    fig = measure(result)
    print(f"{outcome.title}: {len(result)} rows to {out}, {len(result.mode_changes)} mode changes, "
          f"final V_x {fig['final_speed']:.6g} m/s, distance {fig['distance']:.6g} m, "
          f"max |S| {fig['max_abs_slip']:.4g} ({result.stats.get('wall_time_s', 0.0) * 1e3:.1f} ms)")
    return EXIT_OK


# -- optimize -------------------------------------------------------------------------------
def _cmd_optimize(args: argparse.Namespace) -> int:
    out = Path(args.out)
    check_outputs([args.file], {"--out": out, "(summary)": summary_path(out), "(hybrid replay)": hybrid_path(out),
                                "--plot": args.plot}, figures=("--plot",))
    scn = _load(args.file)
    if not scn.optimal_control:
        raise CommandError(f"{scn.file}: optimal_control: the [optimal_control] section is missing")
    from tiremodel.errors import TireModelError

    from .dispatch import run_scenario

    try:
        outcome = run_scenario(scn)
    except TireModelError as err:
        raise in_file(err, scn.file) from None
    print_notes(outcome.notes)
    assert outcome.plan is not None and outcome.summary is not None
    outcome.plan.write_csv(out)
    outcome.result.write_csv(hybrid_path(out))
    s = outcome.summary
    _write_json(summary_path(out), s)
    if args.plot:
        from .figures import plot_plan

        plot_plan(outcome.plan, outcome.result, args.plot, title=f"{scn.name}: {s['objective']}",
                  ideal_distance=s["ideal_distance_m"], slip=scn.tire.slip_friction_parameterization.value.lower())
    d, ideal, h = s["stopping_distance_m"], s["ideal_distance_m"], s["hybrid"]
    hd = h["stopping_distance_m"]
    hybrid = (f"{hd:.4f} m ({100 * (hd / ideal - 1):+.3f} %) in {h['stopping_time_s']:.4f} s" if hd is not None
              else f"not stopped (final V_x {h['final_speed_m_s']:.4g} m/s)")
    print(f"{scn.name}: plan {d:.4f} m ({100 * (d / ideal - 1):+.3f} % on the ideal {ideal:.4f} m; locked wheel "
          f"{s['locked_wheel_distance_m']:.4f} m) in {s['stopping_time_s']:.4f} s; hybrid replay {hybrid}, "
          f"traction {100 * h['traction_fraction']:.1f} % of the time; {s['status']}, {s['iterations']} iterations, "
          f"IPOPT {s['solve_time_s']:.3f} s, {s['intervals']} intervals, discretisation error "
          f"{s['discretisation_error_estimate']:.1e}; {len(outcome.plan)} rows to {out}, replay "
          f"{hybrid_path(out)}, summary {summary_path(out)}")
    return EXIT_OK


# -- run ------------------------------------------------------------------------------------
def _workers(value: str) -> int:
    try:
        n = int(value)
    except ValueError:
        raise argparse.ArgumentTypeError(f"{value!r} is not a whole number") from None
    if n < 1:
        raise argparse.ArgumentTypeError(f"{value!r} must be >= 1")
    return n


def _check_report_paths(files: Sequence[Path], report: Path, junit: str | None) -> None:
    """Refuse, before any work starts, two of ``run --report``'s files (or --junit) that would be one path."""
    from .runner import REPORT_FILES, report_stems

    seen: dict[Path, str] = {(report / "index.html").resolve(): "--report's index.html",
                             (report / "report.json").resolve(): "--report's report.json"}
    for f, stem in report_stems(files).items():
        for suffix in REPORT_FILES.values():
            where = (report / f"{stem}{suffix}").resolve()
            if where in seen:
                raise CommandError(f"--report {report}: {f}'s {stem}{suffix} is also {seen[where]}; one would "
                                   "overwrite the other; rename one of the scenario files")
            seen[where] = f"{f}'s {stem}{suffix}"
    if junit and Path(junit).resolve() in seen:
        raise CommandError(f"--junit {junit}: is also {seen[Path(junit).resolve()]}; it would be overwritten; choose "
                           "another path")


def _cmd_run(args: argparse.Namespace) -> int:
    import fnmatch

    from .runner import exit_code, find_scenarios, progress_line, run_files

    files = find_scenarios(args.paths)
    if args.k:
        files = [f for f in files if fnmatch.fnmatch(str(f), f"*{args.k}*")]
    if not files:
        raise CommandError(f"{' '.join(args.paths)}: no scenario files (*.toml) found"
                           + (f" matching -k {args.k!r}" if args.k else ""))
    report = check_directory("--report", args.report) if args.report else None
    if args.junit:  # a CI's output directory is made, as --report's is
        check_directory("--junit", Path(args.junit).parent)
        check_outputs(files, {"--junit": args.junit})
    if report is not None:
        _check_report_paths(files, report, args.junit)

    finished: dict[str, Any] = {}

    def show(run: Any, done: int, total: int) -> None:
        finished[run.file] = run
        if sys.stderr.isatty():
            print("\r\033[K", end="", file=sys.stderr)
        print(run.line(), flush=True)
        progress_line(done, total, run.file)

    try:
        runs = run_files(files, workers=args.workers, report=report, on_result=show)
        interrupted = False
    except KeyboardInterrupt:  # Ctrl-C: the report and JUnit XML of the scenarios that finished, then exit 130
        runs = [finished[str(f)] for f in files if str(f) in finished]
        interrupted = True
    written = []
    if report is not None:
        from .report import write_html, write_json

        write_json(runs, report / "report.json")
        page = write_html(runs, report)
        written.append(str(page))
        print(f"report: {page}", file=sys.stderr)
    if args.junit:
        from .report import write_junit

        write_junit(runs, Path(args.junit))
        written.append(str(args.junit))
    counts = {k: sum(r.status == k for r in runs) for k in ("pass", "fail", "error")}
    print(f"{counts['pass']} of {len(runs)} scenarios passed, {counts['fail']} failed, {counts['error']} errors",
          file=sys.stderr)
    if interrupted:
        raise CommandError(f"interrupted after {len(runs)} of {len(files)} scenarios"
                           + (f"; theirs written to {', '.join(written)}" if written else ""), EXIT_INTERRUPTED)
    return exit_code(runs)


# -- sweep / study --------------------------------------------------------------------------
def _cmd_sweep(args: argparse.Namespace) -> int:
    import time

    out = Path(args.out)
    from .sweep import identity_path

    check_outputs([args.file], {"--out": out, "--plot": args.plot, "(the sweep's identity)": identity_path(out)},
                  figures=("--plot",))
    scn = _load(args.file)
    print_notes(scn.warnings)
    from .dispatch import RunKind
    from .grid import parse_grid
    from .runner import progress_line
    from .sweep import BAD_INPUT, note_ratio, plan_sweep, run_sweep

    grid = parse_grid(args.grid, scn.file)
    plan = plan_sweep(scn, grid)
    if args.command == "study" and plan.kind is not RunKind.OPTIMAL_CONTROL:
        raise CommandError(f"{scn.file}: optimal_control: study sweeps an optimal-control scenario; this one has "
                           "no [optimal_control] section (use sweep)")
    note_ratio(plan)

    def show(done: int, total: int, row: dict[str, Any]) -> None:
        progress_line(done, total, f"case {row['case']}: {row['status']}")

    start = time.perf_counter()
    rows, ran = run_sweep(plan, out, workers=args.workers, dask=args.dask, resume=args.resume, progress=show)
    wall = time.perf_counter() - start
    if args.plot:
        from .figures import plot_study

        plot_study(rows, list(plan.keys), args.plot, title=scn.name)
    counts = {k: sum(r["status"] == k for r in rows) for k in ("pass", "fail", "error")}
    print(f"{scn.name}: {ran} cases run in {wall:.2f} s ({ran / wall if wall > 0 else 0:.2f} cases/s), "
          f"{len(rows)} of {len(plan.cases)} in {out}: {counts['pass']} pass, {counts['fail']} fail, "
          f"{counts['error']} error" + (f"; plot {args.plot}" if args.plot else ""))
    errors = [r for r in rows if r["status"] == "error"]
    if errors:
        # as run: a bad case (2) before a solver's failure (3); the first of that kind named with the file
        bad = [r for r in errors if r["message"].startswith(BAD_INPUT)]
        first = (bad or errors)[0]
        print(f"error: {args.file}: case {first['case']}: {first['message']}", file=sys.stderr)
        return EXIT_BAD_INPUT if bad else EXIT_SOLVER
    return EXIT_FAILED if counts["fail"] else EXIT_OK


def _cmd_codegen(args: argparse.Namespace) -> int:
    if not re.fullmatch(r"[A-Za-z_][A-Za-z0-9_]{0,40}", args.name):
        raise CommandError(f"--name {args.name}: not a C identifier (letters, digits and _, not starting with a digit)")
    out = check_directory("--out", args.out)
    scn = _load(args.file)
    print_notes(scn.warnings)
    from mpc.closed_loop import build_step
    from mpc.compiled import export

    step, design = build_step(scn, args.name)
    paths = export(step, out, scenario=Path(args.file).name, design=design)
    print(f"{scn.name}: the controller as C in {out}: {', '.join(p.name for p in paths)} "
          f"(make builds lib{args.name}.a and lib{args.name}.so)")
    return EXIT_OK


def _cmd_library(args: argparse.Namespace) -> int:
    from .library import library_path

    path = library_path(args.name) if args.name else library_path()
    if not path.exists():
        raise CommandError(f"{args.name}: no such shipped scenario (see tiremodel library)")
    if args.name or not args.list:
        print(path)
    else:
        for f in sorted(path.rglob("*.toml")):
            print(f.relative_to(path).as_posix())
    return EXIT_OK


# -- the parser ---------------------------------------------------------------------------
class _Parser(argparse.ArgumentParser):
    """argparse with a usage error as one line (``error: tiremodel simulate: ...``), exit 2."""

    def error(self, message: str) -> NoReturn:
        self.exit(EXIT_BAD_INPUT, f"error: {self.prog}: {message} (see {self.prog} --help)\n")


def _parser() -> argparse.ArgumentParser:
    ap = _Parser(prog="tiremodel", description="Tire (Friction Parameterized) on CasADi/IDAS: "
                                 "scenario simulation, traction control, optimal braking, scenario tests and sweeps")
    ap.add_argument("--debug", action="store_true", help="show tracebacks")
    ap.add_argument("--version", action=_VersionAction, help="show the version and exit")
    sub = ap.add_subparsers(dest="command", required=True, metavar="COMMAND")
    sp = sub.add_parser("simulate", help="run one scenario on the hybrid plant and write its results")
    sp.add_argument("file")
    sp.add_argument("--out", required=True, help="RESULT.csv (the controller summary goes to RESULT.controller.json)")
    sp.add_argument("--events", help="EVENTS.csv: one row per mode change")
    sp.add_argument("--plot", help="figure file (.png, .pdf, .svg, ...)")
    add_debug_flag(sp)
    sp.set_defaults(func=_cmd_simulate)

    op = sub.add_parser("optimize", help="solve a scenario's [optimal_control] problem and play the plan on the "
                                         "hybrid plant")
    op.add_argument("file")
    op.add_argument("--out", required=True, help="TRAJ.csv; beside it TRAJ.summary.json and TRAJ.hybrid.csv")
    op.add_argument("--plot", help="figure file: the plan beside its hybrid replay")
    add_debug_flag(op)
    op.set_defaults(func=_cmd_optimize)

    rp = sub.add_parser("run", help="run every scenario under the paths and check its [expect]")
    rp.add_argument("paths", nargs="+")
    rp.add_argument("--workers", type=_workers, help="parallel processes (default: every core)")
    rp.add_argument("-k", metavar="PATTERN", help="only the files whose path contains PATTERN (shell wildcards)")
    rp.add_argument("--junit", metavar="FILE", help="JUnit XML, one testcase per scenario")
    rp.add_argument("--report", metavar="DIR", help="DIR/index.html, each scenario's figure and results, "
                                                     "report.json")
    add_debug_flag(rp)
    rp.set_defaults(func=_cmd_run)

    for name, text in (("sweep", "run a scenario over the Cartesian product of grids of its values"),
                       ("study", "a sweep of an optimal-control scenario, with the stopping-distance figure")):
        wp = sub.add_parser(name, help=text)
        wp.add_argument("file")
        wp.add_argument("--grid", action="append", required=True, metavar="KEY=VALUES",
                        help="section.key=v1,v2,... (values may carry units); keys joined by ':' step together; "
                             "repeat for a Cartesian product")
        wp.add_argument("--out", required=True, help="RESULTS.csv, one row per case, appended as cases finish")
        where = wp.add_mutually_exclusive_group()
        where.add_argument("--workers", type=_workers, help="local worker processes (default: every core)")
        where.add_argument("--dask", metavar="ADDRESS", help="an existing Dask scheduler, tcp://HOST:PORT "
                                                             "(pip install \"tiremodel[dask]\")")
        wp.add_argument("--resume", action="store_true", help="skip the cases already in RESULTS.csv")
        wp.add_argument("--plot", help="figure file: stopping distance against friction (optimal control)")
        add_debug_flag(wp)
        wp.set_defaults(func=_cmd_sweep)

    cp = sub.add_parser("codegen", help="write a scenario's MPC controller as a self-contained C library")
    cp.add_argument("file")
    cp.add_argument("--out", required=True, metavar="DIR", help="directory for NAME.c, NAME.h, Makefile, README.md")
    cp.add_argument("--name", default="tiremodel_mpc", help="prefix of the C symbols (default tiremodel_mpc)")
    add_debug_flag(cp)
    cp.set_defaults(func=_cmd_codegen)

    lp = sub.add_parser("library", help="print where the shipped scenarios are installed")
    lp.add_argument("name", nargs="?", help="a shipped scenario, such as braking/optimal_dry.toml")
    lp.add_argument("--list", action="store_true", help="list the shipped scenarios")
    add_debug_flag(lp)
    lp.set_defaults(func=_cmd_library)
    return ap


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of the ``tiremodel`` console script; returns the exit code.

    Called without ``argv`` (the console script, ``python -m``), the process is the command line's own: pint is
    then imported without its support for dask arrays (:data:`tiremodel.units.PINT_WITH_DASK`, 0.09 s).
    """
    ap = _parser()
    args = ap.parse_args(argv)
    debug = getattr(args, "debug", False)
    if argv is None:
        import tiremodel.units

        tiremodel.units.PINT_WITH_DASK = False
    try:
        return int(args.func(args))
    except CommandError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return exc.code
    except KeyboardInterrupt:
        print("error: interrupted", file=sys.stderr)
        return EXIT_INTERRUPTED
    except Exception as err:
        from tiremodel.errors import RunInterrupted, SolverError, TireModelError

        if debug:
            import traceback

            traceback.print_exc()
        if isinstance(err, RunInterrupted):  # Ctrl-C inside a run: the rows so far are written (see simulate)
            print(f"error: {err}", file=sys.stderr)
            return EXIT_INTERRUPTED
        if isinstance(err, TireModelError):
            print(f"error: {err}", file=sys.stderr)
            return EXIT_SOLVER if isinstance(err, SolverError) else EXIT_BAD_INPUT
        if isinstance(err, (OSError, ValueError)):
            print(f"error: {err}", file=sys.stderr)
            return EXIT_BAD_INPUT
        print(f"error: internal error: {type(err).__name__}: {err} (run with --debug for the traceback)",
              file=sys.stderr)
        return EXIT_SOLVER


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
