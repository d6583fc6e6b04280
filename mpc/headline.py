"""The headline figures of traction control and ABS, for no control, the baseline and the MPC.

``python -m mpc.headline`` runs the shipped scenarios of each case and prints
the README's table (markdown): launch on packed snow, dry road onto ice, ice
onto a dry road, and ABS stops on dry, wet and snowy roads, for no control,
the baseline (``type = "pi"``), the MPC on its sensors (``road =
"estimated"``, with its belief starting too high, too low, and with
control.md's noise) and the oracle (``road = "known"``, labelled so).

The figures, each a function of a :class:`~tiremodel.results.SimulationResult`:

- :func:`launch_figure`: mean acceleration over the run as a fraction of
  ``mu_s*g``, and the fraction of rows in traction;
- :func:`regain_time`: seconds from reaching the road change (a distance) to
  the first row back in traction;
- :func:`grip_time`: seconds from reaching the road change to the first row
  whose road force reaches ``fraction * mu_s * N`` of the new road;
- :func:`stop_excess`: stopping distance over ``v0^2/(2 mu_s g)``, in percent.
"""

from __future__ import annotations

import argparse
import math
import sys
from collections.abc import Callable, Sequence
from pathlib import Path

import numpy as np

from tiremodel import GRAVITY
from tiremodel.results import SimulationResult
from tiremodel.runner import simulate
from tiremodel.scenario import load_scenario

from .closed_loop import simulate_closed_loop

__all__ = ["launch_figure", "regain_time", "grip_time", "stop_excess", "run_file", "table", "main"]

ROOT = Path(__file__).resolve().parent.parent / "scenarios"

CONTROLLERS = (
    ("none", "none"),
    ("baseline", "pi"),
    ("MPC, belief too high", "mpc_high"),
    ("MPC, belief too low", "mpc_low"),
    ("MPC, too high + noise", "mpc_high_noise"),
    ("MPC, known road (oracle)", "mpc_known"),
)
"""Columns of the table: a heading and the suffix of the scenario file."""


def launch_figure(result: SimulationResult) -> tuple[float, float]:
    """(mean acceleration / (mu_s g) [-], fraction of rows in traction [-]); mu_s of the first row."""
    t, V = result.t, result.V_x
    acc = (V[-1] - V[0]) / (t[-1] - t[0])
    return acc / (float(result.mu_s[0]) * GRAVITY), float(np.mean(result.mode == 0))


def _change_index(result: SimulationResult, x_change: float) -> int:
    reached = np.nonzero(result.x >= x_change)[0]
    if not len(reached):
        raise ValueError(f"the run never reaches x = {x_change:g} m")
    return int(reached[0])


def regain_time(result: SimulationResult, x_change: float) -> float:
    """Seconds from reaching ``x_change`` [m] to the first row in traction after the first slip there (inf if never)."""
    i = _change_index(result, x_change)
    t, mode = result.t[i:], result.mode[i:]
    slipping = np.nonzero(mode != 0)[0]
    if not len(slipping):
        return 0.0
    back = np.nonzero(mode[slipping[0]:] == 0)[0]
    return float(t[slipping[0] + back[0]] - t[0]) if len(back) else math.inf


def grip_time(result: SimulationResult, x_change: float, fraction: float = 0.9) -> float:
    """Seconds from reaching ``x_change`` [m] to the first row with |F_x| >= fraction*mu_s*N (inf if never)."""
    i = _change_index(result, x_change)
    F, limit = np.abs(result.F_x[i:]), fraction * result.mu_s[i:] * result.N[i:]
    hit = np.nonzero(F >= limit)[0]
    return float(result.t[i + hit[0]] - result.t[i]) if len(hit) else math.inf


def stop_excess(result: SimulationResult) -> float:
    """Stopping distance over the ideal v0^2/(2 mu_s g) [%]; mu_s of the first row."""
    v0 = float(result.V_x[0])
    ideal = v0**2 / (2 * float(result.mu_s[0]) * GRAVITY)
    return 100.0 * (float(result.x[-1]) / ideal - 1.0)


def run_file(path: Path) -> SimulationResult:
    """The closed-loop (or open-loop) result of a scenario file."""
    scn = load_scenario(path)
    if scn.controller_type == "none":
        return simulate(scn)
    return simulate_closed_loop(scn)[0]


CASES: tuple[tuple[str, str, Callable[[SimulationResult], str]], ...] = (
    ("launch on packed snow (0.3/0.2), 3 s: mean acceleration / mu_s g, rows in traction", "traction/launch_snow",
     lambda r: "{:.3f}, {:.1%}".format(*launch_figure(r))),
    ("dry onto ice at 50 m: traction regained after", "traction/onto_ice",
     lambda r: _seconds(regain_time(r, 50.0))),
    ("ice onto dry at 10 m: 0.9 mu_s of the dry road reached after", "traction/ice_onto_dry",
     lambda r: _seconds(grip_time(r, 10.0))),
    ("ABS from 25 m/s, dry (0.9/0.7): distance over v0^2/(2 mu_s g)", "braking/abs_dry",
     lambda r: f"{stop_excess(r):+.1f} %"),
    ("ABS from 25 m/s, wet (0.6/0.45)", "braking/abs_wet", lambda r: f"{stop_excess(r):+.1f} %"),
    ("ABS from 25 m/s, snow (0.3/0.2)", "braking/abs_snow", lambda r: f"{stop_excess(r):+.1f} %"),
)


def _seconds(value: float) -> str:
    return "never" if not math.isfinite(value) else f"{value:.3f} s"


def table(root: Path = ROOT, progress: Callable[[str], None] | None = None) -> str:
    """The markdown table of :data:`CASES` x :data:`CONTROLLERS` (a cell is "-" where no file is shipped)."""
    lines = ["| case | " + " | ".join(h for h, _ in CONTROLLERS) + " |",
             "|---|" + "---|" * len(CONTROLLERS)]
    for title, stem, figure in CASES:
        cells = []
        for _, suffix in CONTROLLERS:
            path = root / f"{stem}_{suffix}.toml"
            if not path.exists():
                cells.append("-")
                continue
            if progress:
                progress(str(path))
            cells.append(figure(run_file(path)))
        lines.append(f"| {title} | " + " | ".join(cells) + " |")
    return "\n".join(lines)


def main(argv: Sequence[str] | None = None) -> int:
    """Print the table; ``--quiet`` drops the progress lines on stderr."""
    parser = argparse.ArgumentParser(prog="python -m mpc.headline", description=__doc__.splitlines()[0])
    parser.add_argument("--quiet", action="store_true")
    args = parser.parse_args(argv)
    progress = None if args.quiet else (lambda p: print(f"running {p}", file=sys.stderr))
    print(table(progress=progress))
    return 0


if __name__ == "__main__":  # pragma: no cover
    raise SystemExit(main())
