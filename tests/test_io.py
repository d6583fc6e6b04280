"""Inputs and outputs a user can trust (issue 10): outputs checked before any work, no silent misreading of
[controller], [optimal_control] or [expect], one clear line per bad input, files with Unix line ends."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import pytest

from scenarios.cli import main
from test_cli import scenario, stderr_lines, write

ROOT = Path(__file__).resolve().parents[1]
DRY = ROOT / "scenarios" / "braking" / "optimal_dry.toml"
LAUNCH_PI = ROOT / "scenarios" / "traction" / "launch_snow_pi.toml"


def _one_error(capsys, *needles: str) -> str:
    lines = stderr_lines(capsys.readouterr())
    assert len(lines) == 1 and lines[0].startswith("error: "), lines
    for needle in needles:
        assert needle in lines[0], (needle, lines[0])
    return lines[0]


# -- outputs: never over an input or another output, checked before any work --------------------
@pytest.mark.parametrize("command", ["simulate", "optimize"])
def test_an_output_equal_to_the_input_is_refused_and_the_scenario_kept(tmp_path, capsys, command):
    path = tmp_path / "case.toml"
    path.write_text(DRY.read_text())
    before = path.read_bytes()
    assert main([command, str(path), "--out", str(path)]) == 2
    _one_error(capsys, "--out", "is the input")
    assert path.read_bytes() == before


def test_out_equal_to_events_is_refused(tmp_path, capsys):
    path = write(tmp_path, "s.toml", scenario())
    out = tmp_path / "r.csv"
    assert main(["simulate", str(path), "--out", str(out), "--events", str(out)]) == 2
    _one_error(capsys, "--events", "--out")
    assert not out.exists()


@pytest.mark.parametrize(
    ("extra", "needles"),
    [(["--events", "nodir/e.csv"], ["--events", "does not exist"]),
     (["--plot", "fig.xyz"], ["--plot", "unknown figure format", ".xyz"]),
     (["--plot", "nodir/fig.png"], ["--plot", "does not exist"])],
    ids=["events-dir", "plot-format", "plot-dir"],
)
def test_bad_output_options_fail_before_results_are_written(tmp_path, capsys, monkeypatch, extra, needles):
    monkeypatch.chdir(tmp_path)
    path = write(tmp_path, "s.toml", scenario())
    out = tmp_path / "r.csv"
    assert main(["simulate", str(path), "--out", str(out), *extra]) == 2
    _one_error(capsys, *needles)
    assert not out.exists()


@pytest.mark.parametrize("command", ["study", "sweep"])
def test_a_sweep_into_a_missing_directory_fails_before_any_solve(tmp_path, capsys, monkeypatch, command):
    import scenarios.sweep as sweep

    monkeypatch.setattr(sweep, "run_sweep", lambda *a, **k: pytest.fail("a case ran"))
    code = main([command, str(DRY), "--grid", "initial.speed=20,25", "--out", str(tmp_path / "nodir" / "t.csv")])
    assert code == 2
    _one_error(capsys, "--out", "does not exist")


# -- misread silently: the bad cases of issue 10 are in tests/test_cli.py's BAD_INPUTS table --------
def test_an_ignored_table_is_not_checked_against_the_slip_vector(tmp_path, capsys):
    path = write(tmp_path, "s.toml", scenario(tire={"kinetic_friction_coefficient_vector": [0.5, 0.4]}))
    assert main(["simulate", str(path), "--out", str(tmp_path / "r.csv")]) == 0
    err = capsys.readouterr().err
    assert "tire.kinetic_friction_coefficient_vector is ignored" in err


def test_version():
    proc = subprocess.run([sys.executable, "-m", "scenarios", "--version"], capture_output=True, text=True)
    assert proc.returncode == 0 and proc.stdout.strip() == "tiremodel 0.1.0"


# -- files --------------------------------------------------------------------------------------
def test_csv_files_have_unix_line_ends(tmp_path):
    path = write(tmp_path, "s.toml", scenario(input={"torque": "2000 N*m"}))
    out, events = tmp_path / "r.csv", tmp_path / "e.csv"
    assert main(["simulate", str(path), "--out", str(out), "--events", str(events)]) == 0
    for f in (out, events):
        data = f.read_bytes()
        assert b"\r" not in data and data.endswith(b"\n") and data.count(b"\n") >= 2


def test_the_controller_summary_names_qp_iterations_apart_from_real_time_iterations(tmp_path):
    text = LAUNCH_PI.read_text().replace('stop_time = "3 s"', 'stop_time = "0.2 s"')
    path = tmp_path / "pi.toml"
    path.write_text(text)
    out = tmp_path / "r.csv"
    assert main(["simulate", str(path), "--out", str(out)]) == 0
    summary = json.loads((tmp_path / "r.controller.json").read_text())
    assert "qp_iterations" in summary and "iterations" not in summary


@pytest.mark.parametrize("path", sorted((ROOT / "scenarios").glob("*/*_[mp][pi]*.toml")), ids=lambda p: p.name)
def test_controlled_scenarios_describe_their_controller(path):
    import tomllib

    data = tomllib.loads(path.read_text())
    kind = data["controller"]["type"]
    word = {"mpc": "MPC", "pi": "PI"}[kind]
    assert word in data["description"], path


# -- a failed or interrupted run keeps what it computed -------------------------------------------
@pytest.mark.parametrize(("error", "code"), [("SolverError", 3), ("RunInterrupted", 130)])
def test_a_failed_or_interrupted_simulation_writes_its_partial_rows_and_events(tmp_path, capsys, monkeypatch,
                                                                               error, code):
    import tiremodel.errors as errors
    from tiremodel import runner

    real = runner.simulate
    path = write(tmp_path, "s.toml", scenario(input={"torque": {"t": [0, 0.1], "value": [0, 3000],
                                                                 "unit": "N*m"}}))

    def failing(scn, **kw):
        partial = real(scn, **kw)
        err = getattr(errors, error)(f"stopped at t = {partial.t[-1]:g} s", time=float(partial.t[-1]))
        err.partial_result = partial
        raise err

    monkeypatch.setattr(runner, "simulate", failing)
    out, events = tmp_path / "r.csv", tmp_path / "e.csv"
    assert main(["simulate", str(path), "--out", str(out), "--events", str(events)]) == code
    line = _one_error(capsys, str(path), "written to", str(out), str(events))
    assert "t = 0.2" in line
    assert out.read_text().count("\n") == 22 and events.read_text().count("\n") >= 2  # 21 rows; a breakaway


def test_a_failed_closed_loop_writes_the_controller_summary_it_carries(tmp_path, capsys, monkeypatch):
    """The CLI's side: a closed loop that fails with ``controller_summary`` on its error (the steps taken so
    far) gets RESULT.controller.json beside the partial rows."""
    import mpc.closed_loop as closed_loop
    import tiremodel.errors as errors
    from tiremodel import runner

    def failing(scn):
        err = errors.SolverError("IDAS failed at t = 0.1 s", time=0.1)
        err.partial_result = runner.simulate(scn)
        err.controller_summary = {"type": "pi", "steps": 10, "failures": 0,
                                  "solve_time_ms": {"median": 0.1, "p99": 0.2, "max": 0.3}}
        raise err

    monkeypatch.setattr(closed_loop, "simulate_closed_loop", failing)
    path = write(tmp_path, "s.toml", scenario(controller={"type": "pi"}))
    out = tmp_path / "r.csv"
    assert main(["simulate", str(path), "--out", str(out)]) == 3
    line = _one_error(capsys, "r.controller.json")
    assert "written to" in line and out.exists()
    assert json.loads((tmp_path / "r.controller.json").read_text())["steps"] == 10


@pytest.mark.parametrize(("argv", "needle"), [(["simulate"], "required: file, --out"),
                                              (["run", "--workers", "0", "x"], "--workers: '0' must be >= 1"),
                                              (["bogus"], "invalid choice: 'bogus'")],
                         ids=["missing-arguments", "workers-0", "unknown-command"])
def test_a_command_line_error_is_one_line_exit_2(capsys, argv, needle):
    with pytest.raises(SystemExit) as exc:
        main(argv)
    assert exc.value.code == 2
    _one_error(capsys, needle, "--help")


# -- Ctrl-C while the rows computed are written -----------------------------------------------------
def _interrupted_writes(monkeypatch, presses: int) -> list[int]:
    """SimulationResult.write_csv with ``presses`` Ctrl-Cs as it starts writing; the rows it wrote."""
    import signal

    from tiremodel.results import SimulationResult

    real = SimulationResult.write_csv
    rows: list[int] = []

    def write_csv(self, path):
        for _ in range(presses):
            signal.raise_signal(signal.SIGINT)
        real(self, path)
        rows.append(len(self))

    monkeypatch.setattr(SimulationResult, "write_csv", write_csv)
    return rows


def test_ctrl_c_while_the_results_are_written_finishes_them_and_exits_130(tmp_path, capsys, monkeypatch,
                                                                          default_sigint):
    rows = _interrupted_writes(monkeypatch, 1)
    path = write(tmp_path, "s.toml", scenario())
    out, events = tmp_path / "r.csv", tmp_path / "e.csv"
    assert main(["simulate", str(path), "--out", str(out), "--events", str(events)]) == 130
    lines = stderr_lines(capsys.readouterr())
    assert lines[0] == f"interrupted: finishing {out} (Ctrl-C again to abandon it)"
    assert len(lines) == 2 and lines[1].startswith(f"error: {path}: interrupted after the run") \
        and "written in full" in lines[1] and str(events) in lines[1]
    assert out.read_text().count("\n") == rows[0] + 1 and events.exists()  # every row and the header


def test_a_second_ctrl_c_abandons_the_files(tmp_path, capsys, monkeypatch, default_sigint):
    _interrupted_writes(monkeypatch, 2)
    path = write(tmp_path, "s.toml", scenario())
    out = tmp_path / "r.csv"
    assert main(["simulate", str(path), "--out", str(out)]) == 130
    assert stderr_lines(capsys.readouterr())[-1] == "error: interrupted"
