"""How fast ``tiremodel`` answers when it has nothing to compute: ``--help``, ``--version`` and bad input.

Target (issue 10): ``tiremodel --help`` and a bad-input error in under 0.5 s. Each command runs ``--repeats``
times as a fresh process (the console script of this environment); the table gives the median and the best
wall time, beside the interpreter's own start (``python -c pass``), the floor no command can go below.

Usage: ``python benchmarks/cli_startup.py [--repeats 7]``
"""

from __future__ import annotations

import argparse
import shutil
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

TARGET_S = 0.5


def _time(cmd: list[str], repeats: int) -> tuple[float, float, int]:
    times, code = [], 0
    for _ in range(repeats):
        start = time.perf_counter()
        code = subprocess.run(cmd, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL).returncode
        times.append(time.perf_counter() - start)
    return statistics.median(times), min(times), code


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeats", type=int, default=7)
    args = ap.parse_args()
    exe = shutil.which("tiremodel") or sys.exit("the tiremodel console script is not installed (pip install -e .)")
    with tempfile.TemporaryDirectory() as tmp:
        d = Path(tmp)
        (d / "syntax.toml").write_text("name = 'x'\n[tire\n")
        (d / "section.toml").write_text("name = 'x'\n[vehicel]\nmass = 1\n")
        (d / "key.toml").write_text("[tire]\ntire_radius = '0.3 m'\n[vehicle]\nmass = '400 kg'\nwheel_inertia = 1.2\n"
                                    "[simulation]\nstop_time = 1\n[initial]\nsped = 1\n")
        (d / "tire.toml").write_text("[tire]\ntire_radiu = '0.3 m'\n[vehicle]\nmass = '400 kg'\nwheel_inertia = 1.2\n"
                                     "[simulation]\nstop_time = 1\n")
        (d / "unit.toml").write_text("[tire]\ntire_radius = '0.3 kg'\n[vehicle]\nmass = '400 kg'\n"
                                     "wheel_inertia = 1.2\n[simulation]\nstop_time = 1\n")
        cases = [
            ("python -c pass (the floor)", [sys.executable, "-c", "pass"], 0),
            ("tiremodel --help", [exe, "--help"], 0),
            ("tiremodel --version", [exe, "--version"], 0),
            ("simulate: no such file", [exe, "simulate", str(d / "none.toml"), "--out", str(d / "r.csv")], 2),
            ("simulate: TOML syntax error", [exe, "simulate", str(d / "syntax.toml"), "--out", str(d / "r.csv")], 2),
            ("simulate: unknown section", [exe, "simulate", str(d / "section.toml"), "--out", str(d / "r.csv")], 2),
            ("simulate: --out over the input", [exe, "simulate", str(d / "key.toml"), "--out", str(d / "key.toml")], 2),
            ("simulate: unknown key in [initial]", [exe, "simulate", str(d / "key.toml"), "--out", str(d / "r.csv")], 2),
            ("simulate: unknown tire parameter (loads CasADi)", [exe, "simulate", str(d / "tire.toml"), "--out",
                                                               str(d / "r.csv")], 2),
            ("simulate: wrong unit (loads pint, CasADi)", [exe, "simulate", str(d / "unit.toml"), "--out",
                                                           str(d / "r.csv")], 2),
        ]
        floor = None
        print(f"{args.repeats} runs each; wall clock of a fresh process\n")
        print("| command | exit | median s | best s | median / python -c pass | under 0.5 s |")
        print("|---|---:|---:|---:|---:|---|")
        for label, cmd, want in cases:
            med, best, code = _time(cmd, args.repeats)
            floor = floor or med
            ok = "yes" if med < TARGET_S else "NO"
            mark = "" if code == want else f" (expected {want})"
            print(f"| {label} | {code}{mark} | {med:.3f} | {best:.3f} | {med / floor:.1f} | {ok} |")


if __name__ == "__main__":
    main()
