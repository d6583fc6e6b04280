"""``tiremodel run`` as a CI job: parallel workers, -k, JUnit XML, the HTML report (opened in headless Chromium),
exit codes with failures and bad files mixed in, and pytest collecting scenario files through the plugin."""

from __future__ import annotations

import csv
import json
import math
import os
import re
import shutil
import subprocess
import sys
import xml.etree.ElementTree as ET
from pathlib import Path
from typing import Any

import pytest

from scenarios.cli import main
from scenarios.library import library_path, shipped_scenarios
from scenarios.runner import report_stems
from test_cli import merged, scenario, write

ROOT = Path(__file__).resolve().parents[1]
A = 200.0 / (0.3 * 400.0 + 1.2 / 0.3)  # the base scenario's acceleration in traction, 1.6129 m/s^2


def _passing(name: str = "passes") -> dict[str, Any]:
    return dict(scenario(name=name), expect={"min_mean_acceleration": f"{A - 0.01} m/s^2", "final_mode": "traction"})


def _impossible() -> dict[str, Any]:
    return dict(scenario(name="impossible"), expect={"min_mean_acceleration": "30 m/s^2"})


@pytest.fixture
def mixed(tmp_path):
    """Two good scenarios, one with an impossible expectation, one broken file (a TOML syntax error)."""
    d = tmp_path / "scn"
    d.mkdir()
    write(d, "good.toml", _passing())
    write(d, "also_good.toml", _passing("passes too"))
    write(d, "impossible.toml", _impossible())
    write(d, "broken.toml", "name = 'broken'\n[tire\n[expect]\nmax_abs_slip = 1\n")
    return d


ENDLESS = scenario(name="endless", input={"torque": "1000 N*m"}, simulation={"stop_time": "1e5 s", "output_step": "1 s"},
                   controller={"type": "mpc", "sample_time": "10 ms"})
"""A closed-loop run of 1e7 controller samples (hours): what only a Ctrl-C ends."""


def _lines(out: str, kind: str) -> list[str]:
    return [line for line in out.splitlines() if line.startswith(kind)]


def test_failures_and_bad_files_are_reported_the_others_run_and_the_exit_code_is_2(mixed, tmp_path, capsys):
    junit, report = tmp_path / "out" / "junit.xml", tmp_path / "out"
    code = main(["run", str(mixed), "--workers", "2", "--junit", str(junit), "--report", str(report)])
    out = capsys.readouterr().out
    assert code == 2
    assert len(_lines(out, "PASS")) == 2
    (fail,) = _lines(out, "FAIL")
    assert "impossible.toml" in fail and re.search(r"mean_acceleration = 1\.61\d* >= 30 FAIL", fail), fail
    (error,) = _lines(out, "ERROR")
    assert "broken.toml" in error and "TOML syntax error" in error
    # JUnit: one testcase per scenario, a failure for the broken bound, an error for the bad file
    suite = ET.parse(junit).getroot().find("testsuite")
    assert suite is not None and suite.get("tests") == "4"
    cases = {c.get("name"): c for c in suite.iter("testcase")}
    assert set(cases) == {"good.toml", "also_good.toml", "impossible.toml", "broken.toml"}
    failure = cases["impossible.toml"].find("failure")
    assert failure is not None and ">= 30 FAIL" in (failure.get("message") or "")
    assert cases["broken.toml"].find("error") is not None and cases["good.toml"].find("failure") is None
    # report.json is strict JSON (no Infinity: the stopping distance of a run that did not stop is null)
    rows = json.loads((report / "report.json").read_text(), parse_constant=lambda c: pytest.fail(c))
    assert {r["status"] for r in rows} == {"pass", "fail", "error"}
    assert all(r["figures"].get("stopping_distance") is None for r in rows if r["status"] != "error")
    # the page lists failures first
    page = (report / "index.html").read_text()
    order = [page.index(f"{s.upper()}</td>") for s in ("error", "fail", "pass")]
    assert order == sorted(order)


def test_an_impossible_expectation_alone_exits_1(tmp_path, capsys):
    write(tmp_path, "good.toml", _passing())
    write(tmp_path, "impossible.toml", _impossible())
    assert main(["run", str(tmp_path), "--workers", "2"]) == 1
    assert main(["run", str(tmp_path / "good.toml")]) == 0


def test_k_selects_scenarios_by_path(mixed, capsys):
    assert main(["run", str(mixed), "-k", "good", "--workers", "1"]) == 0
    out = capsys.readouterr().out
    assert len(_lines(out, "PASS")) == 2 and not _lines(out, "FAIL") and not _lines(out, "ERROR")
    assert main(["run", str(mixed), "-k", "nothing-matches"]) == 2


def test_two_scenarios_of_the_same_name_keep_their_own_report_files(tmp_path, capsys):
    for d in ("d1", "d2"):
        (tmp_path / d).mkdir()
        write(tmp_path / d, "a.toml", _passing(f"from {d}"))
    report = tmp_path / "rep"
    assert main(["run", str(tmp_path / "d1"), str(tmp_path / "d2"), "--report", str(report)]) == 0
    assert (report / "d1" / "a.csv").is_file() and (report / "d2" / "a.csv").is_file()
    assert (report / "d1" / "a.png").is_file() and (report / "d2" / "a.png").is_file()


def test_report_stems_are_unique_relative_paths(tmp_path):
    files = [tmp_path / "x" / "a.toml", tmp_path / "y" / "z" / "a.toml", tmp_path / "x" / "b.toml"]
    assert report_stems(files) == {files[0]: "x/a", files[1]: "y/z/a", files[2]: "x/b"}


def test_a_scenario_given_twice_is_run_once(tmp_path, capsys):
    path = write(tmp_path, "good.toml", _passing())
    assert main(["run", str(path), str(tmp_path)]) == 0
    assert len(_lines(capsys.readouterr().out, "PASS")) == 1


# -- the report in a real browser -----------------------------------------------------------
CHROMIUM = shutil.which("chromium") or shutil.which("chromium-browser")


@pytest.mark.skipif(CHROMIUM is None and not os.environ.get("TIREMODEL_REQUIRE_BROWSER"),
                    reason="headless Chromium is not installed (.ci/run installs Debian's chromium)")
def test_the_report_loads_in_headless_chromium_with_every_figure(mixed, tmp_path, capsys):
    report = tmp_path / "report"
    assert main(["run", str(mixed), "--report", str(report)]) == 2
    page = report / "index.html"
    n_img = page.read_text().count("<img ")
    assert n_img == 3  # one figure per scenario that ran (the broken file has none)
    home = tmp_path / "home"
    home.mkdir()
    proc = subprocess.run(
        [str(CHROMIUM), "--headless", "--no-sandbox", "--disable-gpu", "--no-first-run", "--disable-extensions",
         f"--user-data-dir={home / 'profile'}", "--enable-logging=stderr", "--v=0",
         "--virtual-time-budget=10000", "--dump-dom", page.as_uri()],
        capture_output=True, text=True, timeout=120, env={**os.environ, "HOME": str(home)})
    assert proc.returncode == 0, proc.stderr[-2000:]
    # the page's own check, run on load: every image complete with a size
    found = re.search(r'data-images="(\d+) of (\d+) loaded"', proc.stdout)
    assert found, proc.stdout[:500]
    assert found.group(1) == found.group(2) == str(n_img)
    console = [line for line in proc.stderr.splitlines() if "CONSOLE" in line or "Failed to load" in line
               or "Uncaught" in line]
    assert not console, console


# -- pytest collects scenario files ---------------------------------------------------------
def test_pytest_collects_scenarios_with_expect_ids_are_file_names(mixed, tmp_path):
    write(mixed, "no_expect.toml", scenario())
    proc = subprocess.run([sys.executable, "-m", "pytest", "-q", "-p", "no:cacheprovider", "-rA", str(mixed)],
                          capture_output=True, text=True, cwd=tmp_path, timeout=300)
    out = proc.stdout
    assert proc.returncode == 1, out
    assert re.search(r"PASSED .*good\.toml::good\.toml", out) and re.search(r"PASSED .*also_good\.toml", out)
    assert re.search(r"FAILED .*impossible\.toml::impossible\.toml", out)
    assert re.search(r"mean_acceleration = 1\.61\d* >= 30 FAIL", out)  # the measured figure and its bound
    assert re.search(r"FAILED .*broken\.toml::broken\.toml", out) and "TOML syntax error" in out
    assert "no_expect.toml" not in out
    assert "2 failed, 2 passed" in out


def test_the_library_is_installed_with_the_package_and_found_from_anywhere(tmp_path, capsys):
    files = shipped_scenarios()
    assert {p.parent.name for p in files} == {"traction", "braking", "characterisation"} and len(files) >= 24
    assert library_path("braking/optimal_dry.toml") == ROOT / "scenarios" / "braking" / "optimal_dry.toml"
    proc = subprocess.run([sys.executable, "-m", "scenarios", "library", "braking/optimal_dry.toml"],
                          capture_output=True, text=True, cwd=tmp_path)
    assert proc.returncode == 0 and Path(proc.stdout.strip()).is_file()
    assert main(["library", "--list"]) == 0
    assert "braking/optimal_dry.toml" in capsys.readouterr().out.splitlines()


def test_every_shipped_scenario_is_package_data_and_runs_from_another_directory(tmp_path):
    import fnmatch
    import tomllib

    globs = tomllib.loads((ROOT / "pyproject.toml").read_text())["tool"]["setuptools"]["package-data"]["scenarios"]
    for path in shipped_scenarios():
        rel = path.relative_to(library_path()).as_posix()
        assert any(fnmatch.fnmatch(rel, g) for g in globs), rel
        assert "expect" in tomllib.loads(path.read_text()), rel  # every one is a test
    proc = subprocess.run([sys.executable, "-m", "scenarios", "run", str(library_path("characterisation")),
                           "--workers", "1"], capture_output=True, text=True, cwd=tmp_path, timeout=300)
    assert proc.returncode == 0 and len(_lines(proc.stdout, "PASS")) == 3, proc.stdout + proc.stderr


def test_an_unforeseen_error_in_one_scenario_is_its_error_and_the_others_run(tmp_path, capsys, monkeypatch):
    import scenarios.dispatch as dispatch

    real = dispatch.run_scenario

    def buggy(scn, **kw):
        if scn.name == "buggy":
            raise ZeroDivisionError("a bug")
        return real(scn, **kw)

    monkeypatch.setattr(dispatch, "run_scenario", buggy)
    write(tmp_path, "a.toml", _passing("buggy"))
    write(tmp_path, "b.toml", _passing())
    assert main(["run", str(tmp_path), "--workers", "1"]) == 3
    out = capsys.readouterr().out
    assert len(_lines(out, "PASS")) == 1
    (error,) = _lines(out, "ERROR")
    assert "a.toml: internal error: ZeroDivisionError: a bug" in error


def ctrl_c_to_the_group(cmd: list[str], ready: Any) -> tuple[int, str]:
    """Run ``cmd`` in a process group of its own, wait for ``ready(proc)``, then send the group a Ctrl-C (SIGINT),
    as a terminal does; return the exit code and stderr. A command that is still running after two minutes is
    killed (the caller's assertions then fail)."""
    import signal

    proc = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, start_new_session=True)
    try:
        ready(proc)
        os.killpg(proc.pid, signal.SIGINT)
        _, err = proc.communicate(timeout=120)
    finally:
        if proc.poll() is None:
            os.killpg(proc.pid, signal.SIGKILL)
            proc.wait()
    return proc.returncode, err


def test_ctrl_c_to_the_whole_command_ends_it_without_a_traceback_from_an_idle_worker(tmp_path):
    """The terminal's Ctrl-C reaches every process of the command's group. The worker running a scenario (one of
    hours) stops it; the one that has finished its scenario and waits for work only notes it (before, it died
    printing a multiprocessing traceback); the command exits 130 with its one line."""
    d = tmp_path / "scn"
    d.mkdir()
    write(d, "a_long.toml", ENDLESS)
    write(d, "b_short.toml", _passing("short"))

    def short_passed(proc: subprocess.Popen[str]) -> None:  # its worker is idle from then on
        first = proc.stdout.readline() if proc.stdout else ""
        assert first.startswith("PASS short"), first

    code, err = ctrl_c_to_the_group([sys.executable, "-m", "scenarios", "run", str(d), "--workers", "2"],
                                    short_passed)
    assert code == 130
    assert "Traceback" not in err, err
    assert err.strip().splitlines()[-1] == "error: interrupted after 1 of 2 scenarios"


def test_a_worker_that_a_ctrl_c_reached_starts_no_further_task(monkeypatch):
    from scenarios.runner import in_worker
    from tiremodel import interrupts

    ran = []
    monkeypatch.setattr(interrupts, "_latched", False)
    assert in_worker(ran.append, "first") is None and ran == ["first"]
    monkeypatch.setattr(interrupts, "_latched", True)
    with pytest.raises(KeyboardInterrupt):
        in_worker(ran.append, "second")
    assert ran == ["first"]


def test_ctrl_c_in_a_scenario_ends_the_whole_run_with_130_and_reports_those_finished(tmp_path, capsys,
                                                                                     monkeypatch):
    """A run interrupted by Ctrl-C (RunInterrupted, what the engine raises) is not that scenario's error: the
    command stops there (it went on to the next scenario and exited 2, in one process), and the report and
    JUnit XML have the scenarios that finished."""
    import scenarios.dispatch as dispatch
    from tiremodel.errors import RunInterrupted

    real = dispatch.run_scenario
    ran = []

    def interrupted(scn, **kw):
        ran.append(scn.name)
        if scn.name == "second":
            raise RunInterrupted("interrupted at t = 0.1 s", 0.1)
        return real(scn, **kw)

    monkeypatch.setattr(dispatch, "run_scenario", interrupted)
    d = tmp_path / "scn"
    d.mkdir()
    for i, name in enumerate(("first", "second", "third")):
        write(d, f"{i}.toml", _passing(name))
    report, junit = tmp_path / "report", tmp_path / "junit.xml"
    assert main(["run", str(d), "--workers", "1", "--report", str(report), "--junit", str(junit)]) == 130
    assert ran == ["first", "second"]
    last = capsys.readouterr().err.strip().splitlines()[-1]
    assert last == f"error: interrupted after 1 of 3 scenarios; theirs written to {report / 'index.html'}, {junit}"
    assert [r["name"] for r in json.loads((report / "report.json").read_text())] == ["first"]
    assert [c.get("name") for c in ET.parse(junit).iter("testcase")] == ["0.toml"]


ORACLE = scenario(name="oracle launch", input={"torque": "600 N*m"}, simulation={"stop_time": "0.5 s"},
                  controller={"type": "pi", "sample_time": "10 ms", "road": "known"},
                  expect={"final_mode": "traction"})
"""A PI controller handed the road: every figure of its run is the oracle's bound (control.md)."""


def test_a_run_with_the_road_known_is_labelled_the_oracle_bound_everywhere(tmp_path, capsys):
    from scenarios.dispatch import ORACLE_LABEL

    d = tmp_path / "scn"
    d.mkdir()
    write(d, "oracle.toml", ORACLE)
    write(d, "estimated.toml", merged(ORACLE, name="estimating launch", controller={"road": "estimated"}))
    report, junit = tmp_path / "report", tmp_path / "junit.xml"
    assert main(["run", str(d), "--workers", "1", "--report", str(report), "--junit", str(junit)]) == 0
    out = capsys.readouterr().out
    label = f"[{ORACLE_LABEL}]"
    assert [line.startswith(f"PASS oracle launch {label} (") for line in _lines(out, "PASS")] == [False, True]
    assert label not in _lines(out, "PASS")[0]
    rows = {Path(r["file"]).name: r for r in json.loads((report / "report.json").read_text())}
    assert rows["oracle.toml"]["name"] == f"oracle launch {label}"
    assert rows["oracle.toml"]["summary"]["oracle_bound"] is True
    assert rows["estimated.toml"]["summary"]["oracle_bound"] is False
    html = (report / "index.html").read_text()
    assert html.count(ORACLE_LABEL) >= 2  # the table's row and the scenario's heading
    cases = {c.get("name"): c for c in ET.parse(junit).getroot().iter("testcase")}
    assert label in cases["oracle.toml"].find("system-out").text
    assert label not in cases["estimated.toml"].find("system-out").text

    code = main(["simulate", str(d / "oracle.toml"), "--out", str(tmp_path / "r.csv")])
    assert code == 0
    assert f"oracle launch {label}: " in capsys.readouterr().out

    results = tmp_path / "sweep.csv"
    assert main(["sweep", str(d / "estimated.toml"), "--grid", "controller.road=estimated,known", "--out",
                 str(results), "--workers", "1"]) == 0
    with open(results, newline="") as fh:
        roads = [row["road"] for row in csv.DictReader(fh)]
    assert roads == ["estimated", f"known ({ORACLE_LABEL})"]


def test_a_controller_whose_solver_fails_is_warned_of_with_its_first_failure(tmp_path, capsys):
    # one QP iteration allowed: no sample's QP converges, the controller holds its fallback throughout
    data = scenario(name="starved", input={"torque": "600 N*m"}, simulation={"stop_time": "0.1 s"},
                    controller={"type": "mpc", "sample_time": "10 ms", "max_qp_iterations": 1})
    path = write(tmp_path, "starved.toml", data)
    assert main(["simulate", str(path), "--out", str(tmp_path / "r.csv")]) == 0
    captured = capsys.readouterr()
    warnings = [line for line in captured.err.splitlines() if line.startswith("warning: ")]
    assert len(warnings) == 1, captured.err
    assert re.fullmatch(rf"warning: {re.escape(str(path))}: the controller's solver failed at 10 of 10 samples \(the "
                        r"first at t = 0 s: .+\); at each the controller applied its fallback torque", warnings[0])
    assert "10 failures" in captured.out


def test_an_estimate_bound_on_a_run_with_no_estimate_fails_saying_so(tmp_path, capsys):
    write(tmp_path, "open.toml", dict(scenario(name="open loop"), expect={"max_estimate_error_mu_s": 0.03}))
    assert main(["run", str(tmp_path / "open.toml"), "--workers", "1"]) == 1
    (line,) = _lines(capsys.readouterr().out, "FAIL")
    assert "estimate_error_mu_s = no estimate after a first breakaway <= 0.03 FAIL" in line


# a stop is where a car moving forward comes to rest, not the run's end: braked to rest and held there for
# seconds, or rolling back down a slope, it was the end (stopping_time = the stop time, a negative distance)
_BRAKED = (800 / 0.3) / (400 + 1.2 / 0.09)  # T/r over m + J/r^2 [m/s^2]: 6.452
_ROLLED = 9.80665 * math.sin(math.atan(0.2)) * 400 / (400 + 1.2 / 0.09)  # the slope's deceleration, rolling
STOPS = {
    "braked and held": (scenario(input={"torque": "-800 N*m"}, simulation={"stop_time": "5 s"}), 10.0, _BRAKED),
    "rolled back down a slope": (scenario(input={"torque": None}, vehicle={"grade": 0.2}, initial={"speed": "2 m/s"},
                                          simulation={"stop_time": "3 s"}), 2.0, _ROLLED),
}


@pytest.mark.parametrize("data, v0, a", STOPS.values(), ids=STOPS.keys())
def test_the_stopping_figures_are_those_of_the_first_rest(tmp_path, data, v0, a):
    from scenarios.dispatch import run_scenario
    from scenarios.expect import measure
    from scenarios.format import parse_scenario

    fig = measure(run_scenario(parse_scenario(data, "stop.toml")).result)
    t_stop, distance = v0 / a, v0**2 / (2 * a)
    assert t_stop <= fig["stopping_time"] < t_stop + 0.01  # the first 10 ms row at rest
    # at that row (rolled back: a little way back down, at most a*dt^2/2)
    assert distance - a * 0.01**2 / 2 - 1e-6 <= fig["stopping_distance"] <= distance + 1e-6


TABLE_LEFT = scenario(name="table left", tire={"friction_model": "Table lookup kinetic friction coefficient",
                                                "static_friction_coefficient": 0.95, "slip_vector": [0, 0.1, 0.3],
                                                "kinetic_friction_coefficient_vector": [0.8, 0.85, 0.7],
                                                "friction_extrapolation_type": "Error",
                                                "kinetic_friction_coefficient": None},
                      input={"torque": {"t": [0, 0.1], "value": [0, -3000], "unit": "N*m"}},
                      simulation={"stop_time": "1 s"})
"""Braked hard onto the end of a table under Error: a bad-input error at t = 0.061 s, rows computed before it."""


def test_a_scenario_that_fails_midway_keeps_its_rows_in_the_report(tmp_path, capsys):
    path = write(tmp_path, "table.toml", TABLE_LEFT)
    report = tmp_path / "report"
    assert main(["run", str(path), "--workers", "1", "--report", str(report)]) == 2
    (row,) = json.loads((report / "report.json").read_text())
    assert (row["status"], row["name"]) == ("error", "table left")
    assert row["outputs"] == {"csv": "table.csv", "events": "table.events.csv", "figure": "table.png"}
    with open(report / "table.csv", newline="") as fh:
        t = [float(r["t"]) for r in csv.DictReader(fh)]
    assert t[0] == 0.0 and 0.06 <= t[-1] <= 0.0610  # every row up to the failure (it kept none)
    assert (report / "table.png").stat().st_size > 0


def test_a_slip_bound_is_in_the_slip_s_unit_and_the_final_mode_line_shows_its_bound(tmp_path, capsys):
    # an absolute slip S is in rad/s (tire-model.md, section 4): its bound is too (a dimensionless one was taken)
    absolute = scenario(name="absolute", tire={"slip_friction_parameterization": "Absolute"},
                        expect={"max_abs_slip": "5 rad/s", "final_mode": "slipping"})
    write(tmp_path, "absolute.toml", absolute)
    assert main(["run", str(tmp_path / "absolute.toml"), "--workers", "1"]) == 1
    (line,) = _lines(capsys.readouterr().out, "FAIL")
    assert re.search(r"max_abs_slip = \S+ <= 5; ", line) and line.endswith("final_mode = 0 in {-1 or 1} FAIL")


def test_report_files_that_would_be_one_path_are_refused_before_any_work(tmp_path, capsys):
    # s.toml's events and s.events.toml's rows were both report/s.events.csv; --junit over index.html won
    d = tmp_path / "scn"
    d.mkdir()
    write(d, "s.toml", _passing())
    write(d, "s.events.toml", _passing("events"))
    assert main(["run", str(d), "--report", str(tmp_path / "r")]) == 2
    (line,) = capsys.readouterr().err.strip().splitlines()
    assert "s.events.csv is also" in line and "rename one of the scenario files" in line
    assert main(["run", str(d / "s.toml"), "--report", str(tmp_path / "r"), "--junit",
                 str(tmp_path / "r" / "index.html")]) == 2
    assert "--junit" in capsys.readouterr().err and not (tmp_path / "r" / "index.html").exists()


def test_a_junit_path_on_a_scenario_s_report_file_and_dotted_stems_keep_their_files(tmp_path, capsys):
    d = tmp_path / "scn"
    d.mkdir()
    write(d, "a.x.toml", _passing("x"))
    write(d, "a.y.toml", _passing("y"))
    report = tmp_path / "r"
    assert main(["run", str(d / "a.x.toml"), "--report", str(report), "--junit", str(report / "a.x.csv")]) == 2
    assert "--junit" in capsys.readouterr().err
    assert main(["run", str(d), "--report", str(report)]) == 0
    rows = json.loads((report / "report.json").read_text())
    assert sorted(r["outputs"]["csv"] for r in rows) == ["a.x.csv", "a.y.csv"]
    assert all((report / r["outputs"]["csv"]).is_file() for r in rows)  # a.x was written a.csv, for both
