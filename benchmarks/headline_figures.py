"""The README's table of headline figures: traction control and ABS for no control, the baseline and the MPC.

Usage (from the repository root)::

    pip install -e ".[test]"   # once
    python benchmarks/headline_figures.py          # about a minute; the markdown table on stdout

Each cell is one shipped scenario, ``scenarios/<case>_<controller>.toml``, run
as ``tiremodel simulate`` runs it (:func:`scenarios.dispatch.run_scenario`):
launch on packed snow, dry road onto ice, ice onto a dry road, and ABS stops
on dry, wet and snowy roads; for no control, the baseline (``type = "pi"``),
the MPC on its sensors (``road = "estimated"``, its belief starting too high,
too low, and with control.md's noise) and the oracle (``road = "known"``,
labelled so). The figures are :mod:`mpc.headline`'s.
"""

from __future__ import annotations

import argparse
import math
import sys
from collections.abc import Callable, Sequence
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))  # the checkout's packages, whatever the installed finder says

from mpc.headline import grip_time, launch_figure, regain_time, stop_excess  # noqa: E402
from scenarios.dispatch import run_scenario  # noqa: E402
from scenarios.format import load_scenario  # noqa: E402
from tiremodel.results import SimulationResult  # noqa: E402

CONTROLLERS = (
    ("none", "none"),
    ("baseline", "pi"),
    ("MPC, belief too high", "mpc_high"),
    ("MPC, belief too low", "mpc_low"),
    ("MPC, too high + noise", "mpc_high_noise"),
    ("MPC, known road (oracle)", "mpc_known"),
)
"""Columns of the table: a heading and the suffix of the scenario file."""


def _seconds(value: float) -> str:
    return "never" if not math.isfinite(value) else f"{value:.3f} s"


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


def table(root: Path, progress: Callable[[str], None] | None = None) -> str:
    """The markdown table of CASES x CONTROLLERS (a cell is "-" where no file is shipped)."""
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
            cells.append(figure(run_scenario(load_scenario(path), optimize=False).result))
        lines.append(f"| {title} | " + " | ".join(cells) + " |")
    return "\n".join(lines)


def main(argv: Sequence[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quiet", action="store_true", help="no progress lines on stderr")
    args = parser.parse_args(argv)
    progress = None if args.quiet else (lambda p: print(f"running {p}", file=sys.stderr))
    print(table(ROOT / "scenarios", progress))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
