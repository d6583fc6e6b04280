"""The optimal braking commands of ``tiremodel``: ``optimize`` and ``study``.

``tiremodel optimize FILE --out TRAJ.csv [--plot FIG.png]`` solves the
scenario's ``[optimal_control]`` problem (:mod:`mpc.braking`), writes the
trajectory with the columns of ``simulate`` and ``TRAJ.summary.json`` beside it.

``tiremodel study FILE --grid KEY=VALUES [--grid ...] --out TABLE.csv [--plot FIG.png]``
solves the problem over the cartesian product of the grids, one row per case.
KEY names a scenario section and field (``tire.static_friction_coefficient``,
``initial.speed``, ``optimal_control.max_brake_torque``); VALUES are separated
by commas and may carry units (``initial.speed=36 km/h,72 km/h``). Keys joined
by ``:`` make one axis that steps them together, a value of each per step
(``tire.static_friction_coefficient:tire.kinetic_friction_coefficient=0.3:0.2,0.9:0.7``). Every case
is checked before the first is solved, so a bad key or value is a one-line
error naming it. The cases are solved in a serpentine order through the grid,
each warm-started from the one solved before it, which differs from it in one
value only.

Sweeping the static friction coefficient changes nothing else: the kinetic
coefficient stays the scenario's, and a case in which it is not below the
swept static one breaks the tire's rule (tire-model.md, section 1) and rejects
the study before it starts, with the case named. Give the scenario a kinetic
coefficient below every swept static one (``scenarios/braking/study_friction_speed.toml``
does), or step both together on one axis, in valid pairs.
"""

from __future__ import annotations

import argparse
import csv
import itertools
import json
import math
import sys
import time
from collections.abc import Iterator, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from tiremodel import GRAVITY, FrictionModel
from tiremodel.cli import add_debug_flag, in_file, print_warnings
from tiremodel.errors import ParameterError, ScenarioError, SolverError, TireModelError
from tiremodel.scenario import Scenario, load_scenario, parse_scenario, with_override
from tiremodel.units import Kind, to_si

from .braking import BrakingProblem, BrakingSolution

__all__ = ["add_commands", "parse_grid", "serpentine", "run_study", "STUDY_COLUMNS"]

STUDY_COLUMNS = ("v0_m_s", "mu_s", "mu_k", "objective", "stopping_distance_m", "stopping_time_s", "ideal_distance_m",
                 "locked_wheel_distance_m", "over_ideal_percent", "status", "iterations", "solve_time_s",
                 "discretisation_error_estimate", "intervals", "warm_start")
"""The columns of TABLE.csv after one column per grid key."""


def add_commands(subparsers: argparse._SubParsersAction) -> None:
    """Add ``optimize`` and ``study`` to the ``tiremodel`` command line."""
    op = subparsers.add_parser("optimize", help="solve a scenario's [optimal_control] problem (minimum stopping "
                                                "distance or time)")
    op.add_argument("file")
    op.add_argument("--out", required=True, help="TRAJ.csv; the summary goes to TRAJ.summary.json")
    op.add_argument("--plot", help="figure file (PNG, PDF, SVG)")
    add_debug_flag(op)
    op.set_defaults(func=_cmd_optimize)
    sp = subparsers.add_parser("study", help="solve the optimal control problem over a grid of scenario values")
    sp.add_argument("file")
    sp.add_argument("--grid", action="append", required=True, metavar="KEY=VALUES",
                    help="section.field=v1,v2,... (values may carry units); repeat for a cartesian product")
    sp.add_argument("--out", required=True, help="TABLE.csv, one row per case")
    sp.add_argument("--plot", help="figure file: stopping distance against friction, with the ideal and "
                                   "locked-wheel curves")
    add_debug_flag(sp)
    sp.set_defaults(func=_cmd_study)


# -- optimize ---------------------------------------------------------------------------------
def summary_path(out: Path) -> Path:
    """TRAJ.summary.json beside TRAJ.csv."""
    return out.with_name(out.stem + ".summary.json")


def _figures(s: dict[str, Any]) -> str:
    d, ideal = s["stopping_distance_m"], s["ideal_distance_m"]
    return (f"stopping distance {d:.4f} m ({100 * (d / ideal - 1):+.3f} % on the ideal {ideal:.4f} m; locked wheel "
            f"{s['locked_wheel_distance_m']:.4f} m), time {s['stopping_time_s']:.4f} s")


def _cmd_optimize(args: argparse.Namespace) -> int:
    out = Path(args.out)
    scn = load_scenario(args.file)
    print_warnings(scn)
    try:
        problem = BrakingProblem(scn)
        for note in problem.notes:
            print(f"warning: {note}", file=sys.stderr)
        sol = problem.solve()
    except TireModelError as err:
        raise in_file(err, scn.file) from None
    sol.result().write_csv(out)
    path = summary_path(out)
    path.write_text(json.dumps(sol.summary, indent=2) + "\n")
    if args.plot:
        from tiremodel.plotting import plot_result

        plot_result(sol.result(), args.plot, title=f"{scn.name}: {sol.summary['objective']}",
                    tire_radius=scn.tire.tire_radius)
    s = sol.summary
    print(f"{scn.name}: {_figures(s)}; {s['status']}, {s['iterations']} iterations, IPOPT {s['solve_time_s']:.3f} s "
          f"({s['wall_time_s']:.2f} s in all), {s['intervals']} intervals, discretisation error "
          f"{s['discretisation_error_estimate']:.1e}; {len(sol.signals['t'])} rows to {out}, summary {path}")
    return 0


# -- study ------------------------------------------------------------------------------------
def _split(text: str) -> list[str]:
    """Split at the commas outside brackets (``[0, 1] m`` stays one value)."""
    parts, depth, cur = [], 0, ""
    for ch in text:
        depth += (ch in "[{(") - (ch in "]})")
        if ch == "," and depth == 0:
            parts.append(cur)
            cur = ""
        else:
            cur += ch
    return [*parts, cur]


def _value(text: str) -> Any:
    """A grid value as TOML would give it: a bool, an int, a float, or the text (a quantity with its unit)."""
    low = text.lower()
    if low in ("true", "false"):
        return low == "true"
    for kind in (int, float):
        try:
            return kind(text)
        except ValueError:
            pass
    return text


Axis = tuple[tuple[str, ...], list[tuple[Any, ...]]]
"""One axis of a study's grid: its keys and, per step, one value for each key."""


def parse_grid(specs: Sequence[str], file: str = "") -> list[Axis]:
    """``["KEY=v1,v2", "K1:K2=a1:b1,a2:b2", ...]`` as axes ``[((KEY,), [(v1,), (v2,)]), ((K1, K2), [...])]``.

    An axis of several keys joined by ``:`` steps them together, one value of
    each per step (``tire.static_friction_coefficient:tire.kinetic_friction_coefficient=0.3:0.2,0.9:0.7``).

    Raises
    ------
    ScenarioError
        A spec without ``=``, a key given twice, an empty value, or a step
        with more or fewer values than the axis has keys.
    """
    grid: list[Axis] = []
    seen: set[str] = set()
    for spec in specs:
        head, sep, values = spec.partition("=")
        keys = tuple(k.strip() for k in head.split(":"))
        name = head.strip()
        if not sep or not all(keys):
            raise ScenarioError(f"--grid {spec!r}: expected KEY=VALUES, such as initial.speed=10,20,30", file, name)
        for key in keys:
            if key in seen:
                raise ScenarioError(f"--grid {key}: given twice", file, key)
            seen.add(key)
        steps = []
        for text in _split(values):
            parts = tuple(t.strip() for t in text.split(":"))
            if not all(parts):
                raise ScenarioError(f"--grid {name}: {values!r} has an empty value", file, name)
            if len(parts) != len(keys):
                raise ScenarioError(f"--grid {name}: {text.strip()!r} has {len(parts)} values for {len(keys)} keys",
                                    file, name)
            steps.append(tuple(_value(t) for t in parts))
        grid.append((keys, steps))
    return grid


def _settings(grid: list[Axis], idx: tuple[int, ...]) -> list[tuple[str, Any]]:
    """The (key, value) pairs of the case at grid index ``idx``."""
    return [pair for (keys, steps), i in zip(grid, idx) for pair in zip(keys, steps[i])]


def serpentine(sizes: Sequence[int]) -> Iterator[tuple[int, ...]]:
    """Every index tuple of a grid, each differing from the one before in one index, by one."""
    if not sizes:
        yield ()
        return
    rest = list(serpentine(sizes[1:]))
    for i in range(sizes[0]):
        for tail in rest if i % 2 == 0 else reversed(rest):
            yield (i, *tail)


def _case_name(grid: list[Axis], idx: tuple[int, ...]) -> str:
    return " ".join(f"{key}={value}" for key, value in _settings(grid, idx))


STATIC, KINETIC = "tire.static_friction_coefficient", "tire.kinetic_friction_coefficient"


def follows_static(scn: Scenario, grid: list[Axis]) -> float | None:
    """The ratio mu_k/mu_s the kinetic coefficient keeps when a study sweeps only the static one.

    A road's friction level scales both coefficients: when the grid sets
    ``tire.static_friction_coefficient`` and not the kinetic one (fixed
    friction model), the kinetic coefficient follows at the scenario's ratio.
    None when the rule does not apply.
    """
    keys = {key for keys, _ in grid for key in keys}
    if STATIC not in keys or KINETIC in keys or scn.tire.friction_model is not FrictionModel.FIXED:
        return None
    return scn.tire.kinetic_friction_coefficient / scn.tire.static_friction_coefficient


def _problem(scn: Scenario, grid: list[Axis], idx: tuple[int, ...]) -> BrakingProblem:
    data: dict[str, Any] = scn.data
    settings = _settings(grid, idx)
    ratio = follows_static(scn, grid)
    if ratio is not None:
        static = dict(settings)[STATIC]
        try:
            settings.append((KINETIC, ratio * to_si(static, Kind.DIMENSIONLESS, STATIC)))
        except ParameterError as exc:
            raise ScenarioError(f"--grid {STATIC}: {static!r} {exc.rule}", scn.file, STATIC) from None
    for key, value in settings:
        data = with_override(data, key, value, scn.file)
    try:
        return BrakingProblem(parse_scenario(data, scn.file))
    except ScenarioError as err:
        hint = ""
        coefficients = ("tire.static_friction_coefficient", "tire.kinetic_friction_coefficient")
        if err.key in coefficients and "kinetic" in str(err):
            hint = ("; step both on one axis with mu_k < mu_s in every step, "
                    "--grid tire.static_friction_coefficient:tire.kinetic_friction_coefficient=0.3:0.2,0.9:0.7")
        raise ScenarioError(f"grid case {_case_name(grid, idx)}: {err.reason}{hint}", scn.file, err.key) from None


def _row(grid: list[Axis], idx: tuple[int, ...], pb: BrakingProblem, sol: BrakingSolution | None,
         message: str) -> dict[str, Any]:
    mu_s, mu_k = pb.coefficients_at_start()
    row: dict[str, Any] = dict(_settings(grid, idx))
    row.update(v0_m_s=pb.v0, mu_s=mu_s, mu_k=mu_k, objective=pb.config.objective,
               ideal_distance_m=pb.ideal_distance, locked_wheel_distance_m=pb.locked_wheel_distance)
    if sol is None:
        row.update({c: math.nan for c in STUDY_COLUMNS if c not in row}, status=message, warm_start="")
        return {k: row[k] for k in [*dict(_settings(grid, idx)), *STUDY_COLUMNS]}
    s = sol.summary
    row.update({c: s[c] for c in STUDY_COLUMNS if c in s and c not in row})
    row["over_ideal_percent"] = 100 * (s["stopping_distance_m"] / pb.ideal_distance - 1)
    row["warm_start"] = next((lv["warm_start"] for lv in s["levels"] if "warm_start" in lv), message)
    return {k: row[k] for k in [*dict(_settings(grid, idx)), *STUDY_COLUMNS]}


class _Progress:
    """One progress line on stderr, redrawn in place on a terminal."""

    def __init__(self, total: int) -> None:
        self.total = total
        self.start = time.perf_counter()
        self.tty = sys.stderr.isatty()

    def update(self, done: int, text: str) -> None:
        width = 24
        bar = "#" * round(width * done / self.total) + "-" * (width - round(width * done / self.total))
        line = f"[{bar}] {done}/{self.total} {time.perf_counter() - self.start:6.1f} s  {text}"
        print(("\r" + line + "\033[K") if self.tty else line, end="" if self.tty else "\n", file=sys.stderr,
              flush=True)

    def close(self) -> None:
        if self.tty:
            print(file=sys.stderr)


def run_study(scn: Scenario, grid: list[Axis], *, progress: bool = True
              ) -> tuple[list[dict[str, Any]], float]:
    """Solve every case of the grid; return the rows (in the grid's order) and the wall time [s].

    Every case is built (and so checked) before the first is solved.

    Raises
    ------
    ScenarioError
        A grid key or value is bad (the message names the case and the key).
    """
    sizes = [len(steps) for _, steps in grid]
    problems = {idx: _problem(scn, grid, idx) for idx in itertools.product(*(range(n) for n in sizes))}
    start = time.perf_counter()
    bar = _Progress(len(problems)) if progress else None
    rows: dict[tuple[int, ...], dict[str, Any]] = {}
    warm: BrakingSolution | None = None
    for done, idx in enumerate(serpentine(sizes), 1):
        pb = problems[idx]
        try:
            sol = pb.solve(warm)
        except SolverError as err:
            rows[idx] = _row(grid, idx, pb, None, str(err))
            text = f"{_case_name(grid, idx)}: FAILED ({err.status})"
        else:
            rows[idx] = _row(grid, idx, pb, sol, "from the previous case" if warm is not None else "initial guess")
            warm = sol
            text = f"{_case_name(grid, idx)}: {sol.summary['stopping_distance_m']:.3f} m"
        if bar:
            bar.update(done, text)
    if bar:
        bar.close()
    return [rows[idx] for idx in sorted(rows)], time.perf_counter() - start


def write_table(rows: list[dict[str, Any]], path: str | Path) -> None:
    """TABLE.csv: the grid keys, then :data:`STUDY_COLUMNS`."""
    cols = list(rows[0])
    with open(path, "w", newline="") as fh:
        w = csv.DictWriter(fh, cols)
        w.writeheader()
        for row in rows:
            w.writerow({k: repr(v) if isinstance(v, float) else v for k, v in row.items()})


def plot_study(rows: list[dict[str, Any]], keys: list[str], path: str | Path, title: str = "") -> None:
    """Stopping distance against friction, one line per speed (or other grid value), beside the references.

    The abscissa is the road's static coefficient when the grid changes it
    (else the first grid key); each group of the other grid keys has one
    colour: the optimum as a solid line with markers, the ideal v0^2/(2*mu_s*g)
    dashed, the locked wheel v0^2/(2*mu_k*g) dotted. A lower panel shows the
    optimum's excess over the ideal.
    """
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from matplotlib.lines import Line2D

    friction = [k for k in keys if "friction" in k or "mu_" in k]
    if friction and len({r["mu_s"] for r in rows}) > 1:
        xkey, xkeys = "mu_s", friction
    else:
        xkey, xkeys = keys[0], keys[:1]
    others = [k for k in keys if k not in xkeys]
    groups: dict[tuple[Any, ...], list[dict[str, Any]]] = {}
    for r in rows:
        groups.setdefault(tuple(r[k] for k in others), []).append(r)
    fig, (ax, ax2) = plt.subplots(2, 1, figsize=(8, 8), sharex=True, height_ratios=[3, 1.3])
    for n, (label, grp) in enumerate(groups.items()):
        grp = sorted(grp, key=lambda r: _number(r[xkey]))
        x = [_number(r[xkey]) for r in grp]
        color = f"C{n % 10}"
        name = ", ".join(_label(k, v) for k, v in zip(others, label)) or "optimum"
        ax.plot(x, [r["stopping_distance_m"] for r in grp], "o", color=color, label=name)
        speeds = {r["v0_m_s"] for r in grp}
        if xkey == "mu_s" and len(speeds) == 1 and min(x) > 0:  # the ideal as the curve it is, v0^2/(2*mu_s*g)
            mu = np.linspace(min(x), max(x), 200)
            ax.plot(mu, speeds.pop() ** 2 / (2 * mu * GRAVITY), "--", color=color, lw=1)
        else:
            ax.plot(x, [r["ideal_distance_m"] for r in grp], "--", color=color, lw=1)
        ax.plot(x, [r["locked_wheel_distance_m"] for r in grp], ":", marker=".", color=color, lw=1.2)
        ax2.plot(x, [r["over_ideal_percent"] for r in grp], "o-", color=color)
    distances = [r[k] for r in rows for k in ("stopping_distance_m", "locked_wheel_distance_m")
                 if math.isfinite(r[k]) and r[k] > 0]
    if distances and max(distances) / min(distances) > 20:
        ax.set_yscale("log")
    styles = [Line2D([], [], color="k", marker="o", ls="", label="optimal (smooth model)"),
              Line2D([], [], color="k", ls="--", lw=1, label=r"ideal $v_0^2/(2\mu_s g)$"),
              Line2D([], [], color="k", ls=":", marker=".", lw=1.2, label=r"locked wheel $v_0^2/(2\mu_k g)$")]
    first = ax.legend(loc="upper right", fontsize=8)
    ax.add_artist(first)
    ax.legend(handles=styles, loc="lower left", fontsize=8)
    ax.set_ylabel("stopping distance [m]")
    ax.grid(alpha=0.3, which="both")
    ax2.set_ylabel("optimal over ideal [%]")
    ax2.set_xlabel(r"static friction coefficient $\mu_s$" if xkey == "mu_s" else xkey)
    ax2.grid(alpha=0.3)
    ax.set_title(title)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def _number(v: Any) -> float:
    try:
        return float(v)
    except (TypeError, ValueError):
        return math.nan


def _label(key: str, value: Any) -> str:
    if key == "initial.speed":
        return f"$v_0$ = {value}" + (" m/s" if isinstance(value, (int, float)) else "")
    return f"{key} = {value}"


def _cmd_study(args: argparse.Namespace) -> int:
    scn = load_scenario(args.file)
    print_warnings(scn)
    grid = parse_grid(args.grid, scn.file)
    ratio = follows_static(scn, grid)
    if ratio is not None:
        print(f"note: {KINETIC} follows {STATIC} at the scenario's ratio mu_k/mu_s = {ratio:.4g} "
              f"(put {KINETIC} on the grid to sweep it yourself)", file=sys.stderr)
    rows, wall = run_study(scn, grid)
    write_table(rows, args.out)
    if args.plot:
        plot_study(rows, [k for keys, _ in grid for k in keys], args.plot, title=f"{scn.name}: {rows[0]['objective']}")
    failed = [r for r in rows if not isinstance(r["iterations"], int)]
    worst = max((r["over_ideal_percent"] for r in rows if r not in failed), default=math.nan)
    print(f"{scn.name}: {len(rows)} cases in {wall:.2f} s, {len(failed)} failed; optimum at most {worst:+.3f} % on "
          f"the ideal; table {args.out}" + (f", plot {args.plot}" if args.plot else ""))
    if failed:
        raise SolverError(f"{scn.file}: {len(failed)} of {len(rows)} cases failed, the first: {failed[0]['status']}")
    return 0
