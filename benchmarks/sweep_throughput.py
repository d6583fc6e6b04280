"""Sweep throughput: cases per second with 1 and 2 local worker processes and on a Dask cluster.

Two sweeps of ``tiremodel sweep`` (the command line, as a user runs it), each on every executor:

- open loop: the quarter car driven at 15 torques x 4 speeds (60 cases, 2 s at 1 ms each);
- optimal control: ``scenarios/braking/optimal_dry.toml`` over 6 speeds x 2 friction levels (12 cases),
  each solved with IPOPT and replayed on the hybrid plant.

The Dask cluster is a real one: ``dask scheduler`` and ``dask worker --nworkers 2 --nthreads 1`` started as
processes of this environment, and the sweep given its address (``--dask tcp://127.0.0.1:PORT``). The table
gives cases/s and the ratio to one local worker, measured in this one run, and the mean time a case took
in its worker (from RESULTS.csv's wall_time: when it grows with the workers, they competed for the cores);
each sweep's RESULTS.csv is compared with the 1-worker one (same figures).

Usage: ``python benchmarks/sweep_throughput.py``
"""

from __future__ import annotations

import csv
import shutil
import socket
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

OPEN_LOOP = """
name = "drive"
[tire]
tire_radius = "0.3 m"
static_friction_coefficient = 0.9
kinetic_friction_coefficient = 0.7
[vehicle]
mass = "400 kg"
wheel_inertia = "1.2 kg*m^2"
[initial]
speed = "10 m/s"
[input]
torque = "200 N*m"
[simulation]
stop_time = "2 s"
output_step = "1 ms"
[expect]
min_mean_acceleration = "1 m/s^2"
"""
GRIDS = {
    "open loop (60 cases)": ("drive.toml", ["--grid", "input.torque=" + ",".join(f"{t} N*m" for t in range(20, 320, 20)),
                                            "--grid", "initial.speed=5,10,15,20"]),
    "optimal control (12 cases)": (str(ROOT / "scenarios" / "braking" / "optimal_dry.toml"),
                                   ["--grid", "initial.speed=10,15,20,25,30,35",
                                    "--grid", "tire.static_friction_coefficient:tire.kinetic_friction_coefficient="
                                              "0.9:0.7,0.5:0.4"]),
}


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


def _sweep(exe: str, file: str, grid: list[str], out: Path, where: list[str]) -> tuple[float, int, float]:
    """Wall time of the sweep, its cases, and the mean wall time of a case in its worker (RESULTS.csv)."""
    start = time.perf_counter()
    proc = subprocess.run([exe, "sweep", file, *grid, "--out", str(out), *where], capture_output=True, text=True)
    wall = time.perf_counter() - start
    if proc.returncode not in (0, 1):
        sys.exit(f"sweep failed ({proc.returncode}): {proc.stderr.strip()}")
    with open(out, newline="") as fh:
        rows = list(csv.DictReader(fh))
    return wall, len(rows), sum(float(r["wall_time"]) for r in rows) / len(rows)


def _figures(path: Path) -> dict[str, tuple[str, ...]]:
    keys = ("status", "stopping_distance", "mean_acceleration", "traction_fraction", "final_speed")
    with open(path, newline="") as fh:
        return {r["case"]: tuple(r[k] for k in keys) for r in csv.DictReader(fh)}


def main() -> None:
    exe = shutil.which("tiremodel") or sys.exit("the tiremodel console script is not installed")
    dask_cli = shutil.which("dask")
    with tempfile.TemporaryDirectory() as tmp:
        d = Path(tmp)
        (d / "drive.toml").write_text(OPEN_LOOP)
        procs = []
        address = None
        if dask_cli:
            port = _free_port()
            address = f"tcp://127.0.0.1:{port}"
            procs.append(subprocess.Popen([dask_cli, "scheduler", "--host", "127.0.0.1", "--port", str(port),
                                           "--dashboard-address", ":0"], stdout=subprocess.DEVNULL,
                                          stderr=subprocess.DEVNULL))
            time.sleep(3)
            procs.append(subprocess.Popen([dask_cli, "worker", address, "--nworkers", "2", "--nthreads", "1",
                                           "--no-dashboard"], cwd=d, stdout=subprocess.DEVNULL,
                                          stderr=subprocess.DEVNULL))
            time.sleep(5)
        try:
            print("| sweep | executor | cases | wall s | cases/s | vs 1 worker | mean case s in its worker | "
                  "same figures |")
            print("|---|---|---:|---:|---:|---:|---:|---|")
            for label, (file, grid) in GRIDS.items():
                path = file if Path(file).is_absolute() else str(d / file)
                base = None
                ref = None
                runs = [("1 worker", ["--workers", "1"]), ("2 workers", ["--workers", "2"])]
                if address:
                    runs.append(("Dask, 2 worker processes", ["--dask", address]))
                for name, where in runs:
                    out = d / f"{abs(hash((label, name)))}.csv"
                    wall, n, per_case = _sweep(exe, path, grid, out, where)
                    rate = n / wall
                    base = base or rate
                    ref = ref or _figures(out)
                    same = "yes" if _figures(out) == ref else "NO"
                    print(f"| {label} | {name} | {n} | {wall:.2f} | {rate:.2f} | {rate / base:.2f} | {per_case:.3f} | "
                          f"{same} |")
        finally:
            for p in reversed(procs):
                p.terminate()
                p.wait(timeout=20)
    if not dask_cli:
        print("\n(the dask command is not installed: pip install -e \".[dask]\" to measure on Dask)")


if __name__ == "__main__":
    main()
