"""How fast ``tiremodel`` answers when it has nothing to compute: ``--help``, ``--version`` and bad input.

Target (issue 10): ``tiremodel --help`` and a bad-input error in under 0.5 s. Each command runs ``--repeats``
times as a fresh process (the console script of this environment); the table gives the median and the best
wall time, beside the interpreter's own start (``python -c pass``), the floor no command can go below.

The processes get a private cache directory (``XDG_CACHE_HOME``), warmed by one run first as any use of the
toolkit warms it: pint's definitions cache and the memo of pint's verdicts on unit expressions
(``tiremodel/units.py``). Three rows measure the memo itself: a unit the memo has (the usual case: any unit
converted before on this machine, or one pint defines, alone or with a prefix), a unit it has never seen (each
run another one, so pint is imported and asked), and a new machine (each run an empty cache: pint's definitions
parsed, the memo seeded).

``--busy N`` keeps N other processes spinning on the CPU during the measurement (a loaded machine).
``--against DIR`` runs every command also with another checkout's ``tiremodel/`` and ``scenarios/`` first on
the path (``git archive REV tiremodel scenarios mpc | tar -x -C DIR``), alternating run by run, and gives the
ratio: on a shared machine only runs interleaved like this compare.

Usage: ``python benchmarks/cli_startup.py [--repeats 7] [--busy 0] [--against DIR]``
"""

from __future__ import annotations

import argparse
import os
import shutil
import statistics
import subprocess
import sys
import tempfile
import time
from collections.abc import Callable
from pathlib import Path

TARGET_S = 0.5

QUARTER_CAR = ('[tire]\ntire_radius = "0.3 m"\n[vehicle]\nmass = "400 kg"\nwheel_inertia = "1.2 kg*m^2"\n'
               '[initial]\nspeed = "{speed}"\n[input]\ntorque = "{torque}"\n[simulation]\nstop_time = "{stop}"\n'
               '{extra}')


def _quarter_car(speed: str = "10 m/s", torque: str = "200 N*m", stop: str = "1 s", extra: str = "") -> str:
    return QUARTER_CAR.format(speed=speed, torque=torque, stop=stop, extra=extra)


def _time(cmd: Callable[[int], list[str]], repeats: int, envs: list[dict[str, str]]) -> list[tuple[float, float, int]]:
    """Median and best wall time and the exit code of ``cmd`` under each environment, run alternately."""
    times: list[list[float]] = [[] for _ in envs]
    codes = [0] * len(envs)
    for i in range(repeats):
        for k, env in enumerate(envs):
            argv = cmd(i * len(envs) + k)
            start = time.perf_counter()
            codes[k] = subprocess.run(argv, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, env=env).returncode
            times[k].append(time.perf_counter() - start)
    return [(statistics.median(t), min(t), code) for t, code in zip(times, codes)]


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeats", type=int, default=7)
    ap.add_argument("--busy", type=int, default=0, help="processes kept spinning on the CPU meanwhile")
    ap.add_argument("--against", type=Path, help="another checkout's tiremodel/ and scenarios/, run alternately")
    args = ap.parse_args()
    exe = shutil.which("tiremodel") or sys.exit("the tiremodel console script is not installed (pip install -e .)")
    spinners = [subprocess.Popen([sys.executable, "-c", "while True: pass"]) for _ in range(args.busy)]
    try:
        with tempfile.TemporaryDirectory() as tmp:
            _measure(exe, Path(tmp), args.repeats, args.against)
    finally:
        for proc in spinners:
            proc.kill()
            proc.wait()


def _measure(exe: str, d: Path, repeats: int, against: Path | None) -> None:
    cache = d / "cache"
    env = dict(os.environ, XDG_CACHE_HOME=str(cache))
    envs = [env]
    if against is not None:
        envs.append(dict(env, PYTHONPATH=os.pathsep.join([str(against.resolve()), env.get("PYTHONPATH", "")])))
    out = str(d / "r.csv")
    files = {
        "syntax": "name = 'x'\n[tire\n",
        "section": "name = 'x'\n[vehicel]\nmass = 1\n",
        "key": _quarter_car().replace("speed =", "sped ="),
        "tire": _quarter_car().replace("tire_radius", "tire_radiu"),
        "radius_kg": _quarter_car().replace('"0.3 m"', '"0.3 kg"'),
        "speed_kg": _quarter_car(speed="20 kg"),
        "torque_m": _quarter_car(torque="200 m"),
        "stop_m": _quarter_car(stop="1 m"),
        "expect_s": _quarter_car(extra='[expect]\nmax_stopping_distance = "3 s"\n'),
        "pi_kg": _quarter_car(extra='[controller]\ntype = "pi"\nsample_time = "10 kg"\n'),
    }
    for name, text in files.items():
        (d / f"{name}.toml").write_text(text)

    def simulate(name: str) -> Callable[[int], list[str]]:
        return lambda i: [exe, "simulate", str(d / f"{name}.toml"), "--out", out]

    def new_unit(i: int) -> list[str]:  # a unit expression no run has written before
        path = d / f"new_{i}.toml"
        path.write_text(_quarter_car(speed=f"20 kg*m**{os.getpid() % 1000 + 2}/s**{time.time_ns() % 10**6 + 2}"))
        return [exe, "simulate", str(path), "--out", out]

    def new_machine(i: int) -> list[str]:  # an empty cache: pint's definitions parsed, the memo seeded
        shutil.rmtree(d / "fresh", ignore_errors=True)
        return ["env", f"XDG_CACHE_HOME={d / 'fresh'}", exe, "simulate", str(d / "speed_kg.toml"), "--out", out]

    cases: list[tuple[str, Callable[[int], list[str]], int]] = [
        ("python -c pass (the floor)", lambda i: [sys.executable, "-c", "pass"], 0),
        ("tiremodel --help", lambda i: [exe, "--help"], 0),
        ("tiremodel --version", lambda i: [exe, "--version"], 0),
        ("simulate: no such file", simulate("none"), 2),
        ("simulate: TOML syntax error", simulate("syntax"), 2),
        ("simulate: unknown section", simulate("section"), 2),
        ("simulate: --out over the input", lambda i: [exe, "simulate", str(d / "key.toml"), "--out",
                                                      str(d / "key.toml")], 2),
        ("simulate: unknown key in [initial]", simulate("key"), 2),
        ("simulate: unknown tire parameter", simulate("tire"), 2),
        ("wrong unit: tire_radius = \"0.3 kg\"", simulate("radius_kg"), 2),
        ("wrong unit: [initial] speed = \"20 kg\"", simulate("speed_kg"), 2),
        ("wrong unit: [input] torque = \"200 m\"", simulate("torque_m"), 2),
        ("wrong unit: [simulation] stop_time = \"1 m\"", simulate("stop_m"), 2),
        ("wrong unit: [expect] max_stopping_distance = \"3 s\"", simulate("expect_s"), 2),
        ("wrong unit never seen before (pint imported)", new_unit, 2),
        ("wrong unit on a new machine (empty cache)", new_machine, 2),
        ("wrong unit: [controller] sample_time = \"10 kg\" (loads mpc)", simulate("pi_kg"), 2),
    ]
    for name in files:  # the warm-up: pint's definitions cache and the memo, as earlier use leaves them
        for e in envs:
            subprocess.run([exe, "simulate", str(d / f"{name}.toml"), "--out", out], env=e, capture_output=True)
    floor = None
    print(f"{repeats} runs each; wall clock of a fresh process; load average before: {_load()}\n")
    versus = f" | {against.name}: median s | this / {against.name}" if against is not None else ""
    print(f"| command | exit | median s | best s | median / python -c pass | under 0.5 s{versus} |")
    print("|---|---:|---:|---:|---:|---|" + ("---:|---:|" if against is not None else ""))
    for label, cmd, want in cases:
        (med, best, code), *other = _time(cmd, repeats, envs)
        floor = floor or med
        ok = "yes" if med < TARGET_S else "NO"
        mark = "" if code == want else f" (expected {want})"
        row = f"| {label} | {code}{mark} | {med:.3f} | {best:.3f} | {med / floor:.1f} | {ok} |"
        for other_med, _, other_code in other:
            row += f" {other_med:.3f}{'' if other_code == want else f' (exit {other_code})'} | {med / other_med:.2f} |"
        print(row, flush=True)
    print(f"\nload average after: {_load()}")


def _load() -> str:
    try:
        return " ".join(Path("/proc/loadavg").read_text().split()[:3])
    except OSError:
        return "unknown"


if __name__ == "__main__":
    main()
