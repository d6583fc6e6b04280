"""The ``tiremodel`` command line (scenario-format.md, "Command line").

Exit codes: 0 success; 1 a scenario's ``[expect]`` failed (``run``); 2 bad
input of any kind (one line naming the file, key or time); 3 a solver failed.
"""

from __future__ import annotations

import argparse
import json
import sys
import traceback
from collections.abc import Sequence
from pathlib import Path
from typing import Any

from .errors import SolverError, TireModelError
from .expect import check_expectations, measure, parse_expectations
from .results import SimulationResult
from .scenario import Scenario, load_scenario

__all__ = ["main"]

EXIT_OK, EXIT_FAILED, EXIT_BAD_INPUT, EXIT_SOLVER = 0, 1, 2, 3


class _Exit(Exception):
    def __init__(self, code: int, message: str) -> None:
        super().__init__(message)
        self.code = code


def _controller_summary_path(out: Path) -> Path:
    return out.with_name(out.stem + ".controller.json")


def in_file(err: TireModelError, file: str) -> TireModelError:
    """``err`` with its message prefixed by the file it is about (once)."""
    if not str(err).startswith(str(file)):
        err.args = (f"{file}: {err}",)
    return err


def print_warnings(scn: Scenario) -> None:
    """The scenario's warnings (ignored parameters, ...) on stderr, one line each."""
    for note in scn.warnings:
        print(f"warning: {note}", file=sys.stderr)


def add_debug_flag(parser: argparse.ArgumentParser) -> None:
    """``--debug`` on a subcommand, not overriding the top-level one."""
    parser.add_argument("--debug", action="store_true", default=argparse.SUPPRESS, help="show tracebacks")


def run_scenario(scn: Scenario, *, optimize: bool = False) -> tuple[SimulationResult, dict[str, Any] | None]:
    """Simulate a scenario, open loop or with its controller; return the result and the controller summary.

    With ``optimize`` and an ``[optimal_control]`` section, solve the optimal
    control problem instead and return its trajectory and summary.
    """
    print_warnings(scn)
    parse_expectations(scn.expect, scn.file)
    if optimize and scn.optimal_control:
        from mpc.braking import solve_scenario

        solution = solve_scenario(scn)
        return solution.result(), dict(solution.summary, type="optimal_control")
    if scn.controller_type == "none":
        from .runner import simulate

        return simulate(scn), None
    from mpc.closed_loop import simulate_closed_loop

    return simulate_closed_loop(scn)


def _write_partial(err: TireModelError, out: Path | None) -> str:
    partial = getattr(err, "partial_result", None)
    if partial is None or out is None or len(partial) == 0:
        return ""
    partial.write_csv(out)
    return f" (results up to t = {partial.t[-1]:.6g} s written to {out})"


def _cmd_simulate(args: argparse.Namespace) -> int:
    out = Path(args.out)
    scn = load_scenario(args.file)
    try:
        result, summary = run_scenario(scn)
    except TireModelError as err:
        in_file(err, scn.file)
        err.args = (str(err) + _write_partial(err, out),)
        raise
    result.write_csv(out)
    if args.events:
        result.write_events_csv(args.events)
    if summary is not None:
        path = _controller_summary_path(out)
        path.write_text(json.dumps(summary, indent=2) + "\n")
        st = summary["solve_time_ms"]
        print(f"controller {summary['type']}: {summary['steps']} steps, {summary['failures']} failures, "
              f"solve time median {st['median']:.3g} ms, p99 {st['p99']:.3g} ms, max {st['max']:.3g} ms "
              f"({path})")
        if summary.get("design"):
            print(summary["design"])
    if args.plot:
        from .plotting import plot_result

        plot_result(result, args.plot, title=scn.name, tire_radius=scn.tire.tire_radius)
    fig = measure(result)
    print(f"{scn.name}: {len(result)} rows to {out}, {len(result.mode_changes)} mode changes, "
          f"final V_x {fig['final_speed']:.6g} m/s, distance {fig['distance']:.6g} m, "
          f"max |S| {fig['max_abs_slip']:.4g} ({result.stats['wall_time_s'] * 1e3:.1f} ms)")
    return EXIT_OK


def _scenario_files(paths: Sequence[str]) -> list[Path]:
    files: list[Path] = []
    for p in paths:
        path = Path(p)
        if path.is_dir():
            files.extend(sorted(path.rglob("*.toml")))
        else:
            files.append(path)
    return files


def _cmd_run(args: argparse.Namespace) -> int:
    files = _scenario_files(args.paths)
    if not files:
        raise _Exit(EXIT_BAD_INPUT, f"{' '.join(args.paths)}: no scenario files (*.toml) found")
    report = Path(args.report) if args.report else None
    if report:
        report.mkdir(parents=True, exist_ok=True)
    worst = EXIT_OK
    rows: list[dict[str, Any]] = []
    for file in files:
        try:
            scn = load_scenario(file)
            result, summary = run_scenario(scn, optimize=True)
        except TireModelError as err:
            code = EXIT_SOLVER if isinstance(err, SolverError) else EXIT_BAD_INPUT
            msg = str(in_file(err, str(file)))
            print(f"ERROR {msg}")
            rows.append({"file": str(file), "status": "error", "message": msg})
            worst = max(worst, code)
            continue
        ok, lines = check_expectations(result, scn.expect, scn.file)
        if not scn.expect:
            lines = ["no [expect]"]
        fig = measure(result)
        print(f"{'PASS' if ok else 'FAIL'} {scn.name} ({file}): " + "; ".join(lines))
        if not ok:
            worst = max(worst, EXIT_FAILED)
        rows.append({"file": str(file), "name": scn.name, "status": "pass" if ok else "fail", "checks": lines,
                     "figures": fig, "controller": summary})
        if report:
            stem = file.stem
            result.write_csv(report / f"{stem}.csv")
            result.write_events_csv(report / f"{stem}.events.csv")
            if summary is not None:
                kind = "summary" if summary.get("type") == "optimal_control" else "controller"
                (report / f"{stem}.{kind}.json").write_text(json.dumps(summary, indent=2, default=str) + "\n")
    if report:
        (report / "report.json").write_text(json.dumps(rows, indent=2, default=str) + "\n")
    n_pass = sum(r["status"] == "pass" for r in rows)
    print(f"{n_pass} of {len(rows)} scenarios passed", file=sys.stderr)
    return worst


def _parser() -> argparse.ArgumentParser:
    ap = argparse.ArgumentParser(prog="tiremodel", description="Tire (Friction Parameterized) on CasADi/IDAS")
    ap.add_argument("--debug", action="store_true", help="show tracebacks")
    sub = ap.add_subparsers(dest="command", required=True)
    sp = sub.add_parser("simulate", help="run one scenario and write its results")
    sp.add_argument("file")
    sp.add_argument("--out", required=True, help="RESULT.csv")
    sp.add_argument("--events", help="EVENTS.csv: one row per mode change")
    sp.add_argument("--plot", help="figure file (PNG, PDF, SVG)")
    add_debug_flag(sp)
    sp.set_defaults(func=_cmd_simulate)
    rp = sub.add_parser("run", help="run every scenario under the paths and check its [expect]")
    rp.add_argument("paths", nargs="+")
    rp.add_argument("--report", help="directory for each scenario's results and report.json")
    add_debug_flag(rp)
    rp.set_defaults(func=_cmd_run)
    try:
        from mpc.cli import add_commands
    except ImportError:  # pragma: no cover - mpc is part of the distribution
        pass
    else:
        add_commands(sub)
    return ap


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of the ``tiremodel`` console script; returns the exit code."""
    ap = _parser()
    args = ap.parse_args(argv)
    try:
        return int(args.func(args))
    except _Exit as exc:
        print(f"error: {exc}", file=sys.stderr)
        return exc.code
    except TireModelError as err:
        if args.debug:
            traceback.print_exc()
        print(f"error: {err}", file=sys.stderr)
        return EXIT_SOLVER if isinstance(err, SolverError) else EXIT_BAD_INPUT
    except (OSError, ValueError) as err:
        if args.debug:
            traceback.print_exc()
        print(f"error: {err}", file=sys.stderr)
        return EXIT_BAD_INPUT
    except KeyboardInterrupt:  # pragma: no cover
        return 130
    except Exception as err:  # a bug: still one line, the traceback on request
        if args.debug:
            raise
        print(f"error: internal error: {type(err).__name__}: {err} (run with --debug for the traceback)",
              file=sys.stderr)
        return EXIT_SOLVER


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
