"""``tiremodel sweep``: the Cartesian product on a process pool and on Dask, rows as cases finish, --resume after
kill -9 with every case exactly once, and RESULTS.csv's columns (scenario-format.md)."""

from __future__ import annotations

import csv
import os
import signal
import subprocess
import sys
import time
from pathlib import Path
from typing import Any

import pytest

from scenarios.cli import main
from scenarios.expect import SWEEP_FIGURES
from test_cli import scenario, write
from test_run import ENDLESS, ctrl_c_to_the_group

TORQUES = [f"{t} N*m" for t in range(20, 320, 20)]  # 15 values
SPEEDS = ["5 m/s", "10 m/s", "15 m/s", "20 m/s"]  # 4 values: 60 cases


def _rows(path: Path) -> list[dict[str, str]]:
    with open(path, newline="") as fh:
        return list(csv.DictReader(fh))


def _grid(torques=TORQUES, speeds=SPEEDS) -> list[str]:
    return ["--grid", "input.torque=" + ",".join(torques), "--grid", "initial.speed=" + ",".join(speeds)]


@pytest.fixture
def case_file(tmp_path):
    return write(tmp_path, "drive.toml", dict(scenario(name="drive"), expect={"min_mean_acceleration": "1 m/s^2"}))


def _accel(torque: float) -> float:
    return torque / (0.3 * 400.0 + 1.2 / 0.3)  # in traction: T / (r m + J / r)


def test_a_60_case_sweep_on_two_workers_writes_every_case_once(case_file, tmp_path, capsys):
    out = tmp_path / "results.csv"
    assert main(["sweep", str(case_file), *_grid(), "--out", str(out), "--workers", "2"]) == 1  # some fail
    rows = _rows(out)
    header = list(rows[0])
    assert header[:3] == ["case", "input.torque", "initial.speed"] and header[3] == "status"
    assert set(SWEEP_FIGURES) <= set(header)
    assert sorted(int(r["case"]) for r in rows) == list(range(60))
    for r in rows:
        i = int(r["case"])
        assert r["input.torque"] == TORQUES[i // 4] and r["initial.speed"] == SPEEDS[i % 4]  # first key slowest
        torque = float(r["input.torque"].split()[0])
        assert float(r["mean_acceleration"]) == pytest.approx(_accel(torque), rel=1e-4)
        assert r["status"] == ("pass" if _accel(torque) >= 1 else "fail")
        assert r["stopping_distance"] == "" and r["stopping_time"] == ""  # it does not apply: never stopped
        assert float(r["traction_fraction"]) == 1.0
    assert "60 cases run" in capsys.readouterr().out


def test_the_same_sweep_on_dask_gives_the_same_figures(case_file, tmp_path, capsys):
    distributed = pytest.importorskip("distributed")
    local, remote = tmp_path / "local.csv", tmp_path / "dask.csv"
    grid = _grid(TORQUES[:6], SPEEDS[:2])
    assert main(["sweep", str(case_file), *grid, "--out", str(local), "--workers", "1"]) == 1
    with distributed.LocalCluster(n_workers=2, threads_per_worker=1, processes=True, dashboard_address=None) as cl:
        assert main(["sweep", str(case_file), *grid, "--out", str(remote), "--dask", cl.scheduler_address]) == 1
    figures = ("case", "status", *SWEEP_FIGURES)

    def by_case(path: Path) -> dict[str, tuple[str, ...]]:
        return {r["case"]: tuple(r[k] for k in figures) for r in _rows(path)}

    assert by_case(remote) == by_case(local) and len(by_case(local)) == 12


def test_an_unreachable_dask_scheduler_is_one_line_exit_2(case_file, tmp_path, capsys):
    pytest.importorskip("distributed")
    out = tmp_path / "r.csv"
    assert main(["sweep", str(case_file), *_grid(TORQUES[:1], SPEEDS[:1]), "--out", str(out),
                 "--dask", "tcp://127.0.0.1:9"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "--dask tcp://127.0.0.1:9" in err[0]


def _slow_case(tmp_path: Path) -> Path:
    data: dict[str, Any] = scenario(name="slow", simulation={"stop_time": "2 s", "output_step": "1 ms"})
    return write(tmp_path, "slow.toml", data)


def test_kill_9_mid_sweep_then_resume_completes_it_with_every_case_exactly_once(tmp_path):
    path, out = _slow_case(tmp_path), tmp_path / "results.csv"
    cmd = [sys.executable, "-m", "scenarios", "sweep", str(path), *_grid(), "--out", str(out), "--workers", "2"]
    proc = subprocess.Popen(cmd, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, start_new_session=True)
    try:
        for _ in range(1200):  # until about a sixth of the cases are written, at most 2 minutes
            if out.exists() and out.read_text().count("\n") > 10:
                break
            time.sleep(0.1)
    finally:
        os.killpg(proc.pid, signal.SIGKILL)  # the sweep and its workers, mid-way
        proc.wait()
    before = _rows(out)
    assert 10 <= len(before) < 60, "the sweep was not killed mid-way"
    assert main(["sweep", str(path), *_grid(), "--out", str(out), "--workers", "2", "--resume"]) == 0
    after = _rows(out)
    assert sorted(int(r["case"]) for r in after) == list(range(60))  # none lost, none twice
    assert after[: len(before)] == before  # the rows written before the kill are kept as they were


def test_resume_cuts_a_torn_last_line_and_reruns_that_case(case_file, tmp_path, capsys):
    out = tmp_path / "r.csv"
    grid = _grid(TORQUES[:3], SPEEDS[:1])
    assert main(["sweep", str(case_file), *grid, "--out", str(out), "--workers", "1"]) == 1
    lines = out.read_text().splitlines(keepends=True)
    out.write_text("".join(lines[:-1]) + lines[-1][:7])  # killed while writing the last row
    assert main(["sweep", str(case_file), *grid, "--out", str(out), "--workers", "1", "--resume"]) == 1
    assert sorted(int(r["case"]) for r in _rows(out)) == [0, 1, 2]
    assert "1 cases run" in capsys.readouterr().out


def test_resume_refuses_a_file_of_another_sweep(case_file, tmp_path, capsys):
    out = tmp_path / "r.csv"
    assert main(["sweep", str(case_file), *_grid(TORQUES[:2], SPEEDS[:1]), "--out", str(out), "--workers", "1"]) == 1
    capsys.readouterr()
    code = main(["sweep", str(case_file), *_grid(TORQUES[2:4], SPEEDS[:1]), "--out", str(out), "--workers", "1",
                 "--resume"])
    err = capsys.readouterr().err.strip().splitlines()
    assert code == 2 and len(err) == 1 and "written by another sweep" in err[0]


def test_a_bad_case_is_rejected_before_any_runs(case_file, tmp_path, capsys):
    out = tmp_path / "r.csv"
    assert main(["sweep", str(case_file), "--grid", "initial.speed=10 m/s,fast", "--out", str(out)]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "initial.speed" in err[0] and "fast" in err[0]
    assert not out.exists()


def test_ctrl_c_to_the_whole_sweep_ends_it_without_running_the_queued_cases(tmp_path):
    """The terminal's Ctrl-C reaches the sweep and its workers: the cases that run stop, and a worker starts no
    case queued to it (it ran the next one to its end: here hours), so the command ends with exit 130."""
    path = write(tmp_path, "endless.toml", ENDLESS)
    cmd = [sys.executable, "-m", "scenarios", "sweep", str(path), "--grid", "input.torque=500 N*m,1000 N*m,1500 N*m",
           "--out", str(tmp_path / "r.csv"), "--workers", "2"]
    # (after 2 s the workers are running their cases, or still starting: either way they must stop)
    code, err = ctrl_c_to_the_group(cmd, lambda proc: time.sleep(2.0))
    assert code == 130
    assert "Traceback" not in err, err
    assert err.strip().splitlines()[-1] == "error: interrupted"


def test_ctrl_c_in_a_case_ends_the_sweep_with_130(case_file, tmp_path, capsys, monkeypatch):
    """A case interrupted by Ctrl-C (RunInterrupted) is not an error row: the sweep stops there."""
    import scenarios.sweep as sweep
    from tiremodel.errors import RunInterrupted

    ran = []

    def interrupted(scn, **kw):
        ran.append(scn.initial.speed)
        raise RunInterrupted("interrupted at t = 0.1 s", 0.1)

    monkeypatch.setattr(sweep, "run_scenario", interrupted)
    out = tmp_path / "r.csv"
    assert main(["sweep", str(case_file), *_grid(TORQUES[-2:], SPEEDS[:2]), "--out", str(out), "--workers", "1"]) \
        == 130
    assert len(ran) == 1 and capsys.readouterr().err.strip().splitlines()[-1] == "error: interrupted"


def test_a_case_whose_solver_fails_is_an_error_row_and_the_others_run(case_file, tmp_path, capsys, monkeypatch):
    import scenarios.sweep as sweep
    from tiremodel.errors import SolverError

    real = sweep.run_scenario

    def flaky(scn, **kw):
        if scn.initial.speed == 10.0:
            raise SolverError("IDAS failed at t = 0.1 s: too much work", time=0.1)
        return real(scn, **kw)

    monkeypatch.setattr(sweep, "run_scenario", flaky)
    out = tmp_path / "r.csv"
    code = main(["sweep", str(case_file), *_grid(TORQUES[-2:], SPEEDS[:2]), "--out", str(out), "--workers", "1"])
    rows = {int(r["case"]): r for r in _rows(out)}
    assert code == 3 and sorted(rows) == [0, 1, 2, 3]
    assert [rows[i]["status"] for i in range(4)] == ["pass", "error", "pass", "error"]
    assert "too much work" in rows[1]["message"] and rows[1]["mean_acceleration"] == ""
    err = capsys.readouterr().err
    assert "case 1" in err and "too much work" in err


def test_a_case_that_is_bad_input_at_run_time_exits_2_naming_the_file(tmp_path, capsys):
    # a table left under Error is bad input (scenario-format.md: exit 2), as simulate and run have it, not a
    # solver failure; a solver failure elsewhere in the sweep does not hide it
    from test_run import TABLE_LEFT

    path = write(tmp_path, "table.toml", TABLE_LEFT)
    out = tmp_path / "r.csv"
    assert main(["sweep", str(path), "--grid", "initial.speed=10,12", "--out", str(out), "--workers", "1"]) == 2
    rows = _rows(out)
    assert [r["status"] for r in rows] == ["error", "error"]
    assert all(r["message"].startswith("bad input: t = ") for r in rows)
    (line,) = capsys.readouterr().err.strip().splitlines()
    assert line.startswith(f"error: {path}: case 0: bad input: t = 0.06")


def test_a_swept_boolean_is_written_as_toml_spells_it(case_file, tmp_path):
    out = tmp_path / "r.csv"
    assert main(["sweep", str(case_file), "--grid", "tire.enable_resistance=true,false", "--out", str(out),
                 "--workers", "1"]) in (0, 1)
    assert [r["tire.enable_resistance"] for r in _rows(out)] == ["true", "false"]


@pytest.mark.parametrize("name, chunked", [("braking/optimal_dry.toml", True), ("braking/abs_dry_none.toml", False)])
def test_only_optimal_control_cases_share_a_task(name, chunked):
    # a row is written as its task ends (scenario-format.md: as each case finishes); an optimal-control case
    # shares its task with neighbours it warm-starts
    from scenarios.format import load_scenario
    from scenarios.grid import parse_grid
    from scenarios.sweep import plan_sweep

    root = Path(__file__).resolve().parents[1] / "scenarios"
    plan = plan_sweep(load_scenario(root / name), parse_grid(["initial.speed=" + ",".join(map(str, range(10, 26)))]))
    sizes = {len(c) for c in plan.chunks}
    assert (max(sizes) > 1) is chunked and sum(len(c) for c in plan.chunks) == 16


def test_resume_refuses_a_file_another_scenario_wrote(case_file, tmp_path, capsys):
    # the same columns and grid values, another scenario: it was taken, and its cases mixed into the file
    out = tmp_path / "r.csv"
    grid = ["--grid", "initial.speed=1,2"]
    assert main(["sweep", str(case_file), *grid, "--out", str(out), "--workers", "1"]) in (0, 1)
    other = write(tmp_path, "other.toml", scenario(name="other", input={"torque": "-300 N*m"}))
    lines = out.read_text().splitlines()
    out.write_text("\n".join(lines[:2]) + "\n")  # as if killed after case 0
    assert main(["sweep", str(other), *grid, "--out", str(out), "--workers", "1", "--resume"]) == 2
    (line,) = capsys.readouterr().err.strip().splitlines()[-1:]
    assert "--resume" in line and "written by another sweep" in line
    assert out.read_text().splitlines() == lines[:2]  # nothing added
    assert main(["sweep", str(case_file), *grid, "--out", str(out), "--workers", "1", "--resume"]) in (0, 1)
    assert len(_rows(out)) == 2


def test_an_expect_bound_can_be_swept(case_file, tmp_path):
    out = tmp_path / "r.csv"
    assert main(["sweep", str(case_file), "--grid", "expect.min_mean_acceleration=0.1,30", "--out", str(out),
                 "--workers", "1"]) == 1
    assert [r["status"] for r in _rows(out)] == ["pass", "fail"]
