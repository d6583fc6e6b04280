"""The defects of issue 9 ("Defects found"), each as the scenario that showed it, run as ``tiremodel simulate`` runs it.

Every case runs in the guarded worker of tests/guarded_run.py (a hang is a
failure after a time limit, not a stuck suite) and is judged by
:func:`guarded_run.problems`: no invariant of :mod:`tiremodel.invariants`
broken on any row, the energy balance closed, x and V_x finite, and no error
but the ones the case expects. A case that must run to its stop time also
checks that it did; the absurd inputs of item 5 must end in a one-line
TireModelError within a bound. Below them, the scenarios the random searches
found, one file each in tests/data/engine/.
"""

from __future__ import annotations

import csv
import json
import sys
from pathlib import Path
from typing import Any

import pytest

if sys.version_info >= (3, 11):
    import tomllib
else:  # pragma: no cover
    import tomli as tomllib

from guarded_run import RUNNER, problems, report
from scenario_data import dump_toml, merged
from scenarios.cli import main
from scenarios.format import load_scenario, parse_scenario
from tiremodel.errors import SolverError
from tiremodel.runner import simulate

ROOT = Path(__file__).resolve().parents[1]
TRACTION = "Tire is initially in traction"
SIGNAL = "Physical signal friction coefficients"

ABSURD_LIMIT = 5.0
"""Seconds an absurd input may take to be refused [s]: a plausibility check answers at once, and the
same scenarios at sane values run in a fifth of a second; the margin is for a loaded machine. (While
the engine hangs on them, each case costs this long.)"""

# the quarter car of the reproductions: 400 kg, 1.2 kg*m^2, r = 0.31 m, 0.9 / 0.7
BASE: dict[str, Any] = {
    "tire": {"tire_radius": "0.31 m", "static_friction_coefficient": 0.9, "kinetic_friction_coefficient": 0.7,
             "initial_traction_state": TRACTION},
    "vehicle": {"mass": "400 kg", "wheel_inertia": "1.2 kg*m^2", "normal_force": "auto"},
    "initial": {"speed": "10 m/s"},
    "input": {"torque": 0.0},
    "simulation": {"stop_time": "2 s", "output_step": "1 ms"},
}

REVERSAL = merged(BASE, tire={"enable_resistance": True}, vehicle={"drag_area": "0.6 m^2"},
                  initial={"speed": "20 m/s"},
                  input={"torque": {"t": [0, 0.5, 2, 2.2], "value": [0, 3000, 3000, -3000]}},
                  simulation={"stop_time": "5 s"})
LIFT_OFF = merged(BASE, vehicle={"normal_force": {"t": [0, 0.5, 0.6, 1.0, 1.1, 2],
                                                  "value": [3922.66, 3922.66, 0, 0, 3922.66, 3922.66]}},
                  input={"torque": -500.0})
SIGNAL_BASE = merged(BASE, tire={"friction_model": SIGNAL, "static_friction_coefficient": None,
                                 "kinetic_friction_coefficient": None},
                     initial={"speed": "15 m/s"}, input={"torque": 500.0, "mu_static": 0.3})
HELD_OVER_DISTANCE = merged(SIGNAL_BASE, input={"mu_kinetic": {"x": [0, 5], "value": [0.15, 0.25],
                                                               "interpolation": "previous"}})
MANY_HELD_STEPS = merged(SIGNAL_BASE, input={"mu_kinetic": {"x": [0.25 * k for k in range(200)],
                                                            "value": [(0.15, 0.25)[k % 2] for k in range(200)],
                                                            "interpolation": "previous"}})
INERTIA = {"enable_compliance": True, "enable_inertia": True, "static_friction_coefficient": 0.1,
           "kinetic_friction_coefficient": 0.08}
MPC_INERTIA = merged(BASE, tire=INERTIA, initial={"speed": 0.0}, input={"torque": 1000.0},
                     simulation={"stop_time": "0.5 s"}, controller={"type": "mpc", "sample_time": "10 ms"})
# the open-loop case of item 4: initially slipping on a 3 % grade, traction rows above mu_s*N
GRADE_INERTIA = merged(BASE, tire={"enable_compliance": True, "enable_inertia": True,
                                   "initial_traction_state": "Tire is initially slipping"},
                       vehicle={"grade": "3 %"}, initial={"speed": "5 m/s"}, input={"torque": 2500.0},
                       simulation={"stop_time": "1 s"})
BACKWARDS_STOP = merged(BASE, initial={"speed": "-1 m/s"}, simulation={"stop_when": "stopped"})
BRAKE_TO_STOP = merged(BASE, initial={"speed": "20 m/s"}, input={"torque": -3000.0},
                       simulation={"stop_time": "5 s", "stop_when": "stopped"})

#  id: (scenario, where it must end: "stop time", "first step" (a stopped run that starts at or
#  below rest: "the first t > 0 with V_x <= 0") or "" (wherever stop_when ends it))
RUNS = {
    "1 missed slip reversal": (REVERSAL, "stop time"),
    "2 gradual lift-off": (LIFT_OFF, "stop time"),
    "3 held mu_k step over distance while slipping": (HELD_OVER_DISTANCE, "stop time"),
    "3 200 held mu_k steps over distance": (MANY_HELD_STEPS, "stop time"),
    "4 compliance and tread inertia under the MPC": (MPC_INERTIA, "stop time"),
    "7 rolling backwards with stop_when": (BACKWARDS_STOP, "first step"),
    "7 braking to a stop with stop_when": (BRAKE_TO_STOP, ""),
}


def cases(table: dict[str, Any]) -> list[Any]:
    """pytest params of ``table``, ids its keys."""
    return [pytest.param(*v, id=k) for k, v in table.items()]


@pytest.mark.parametrize("data, end", cases(RUNS))
def test_reproduction_runs_clean(data, end):
    outcome = RUNNER.run(data)
    found = problems(data, outcome)
    res = outcome.result
    scn = parse_scenario(data, "<regression>")
    expected = {"stop time": scn.stop_time, "first step": scn.output_step}.get(end)
    if expected is not None and res is not None and not found and abs(res.t[-1] - expected) > 1e-9:
        found.append(f"the run ended at t = {res.t[-1]:.6g} s, not at {expected:g} s ({end})")
    assert not found, report(data, found)


def test_the_slip_reversal_fires_where_v_s_crosses_zero():
    # item 1 (and 7: the reversal never fired in any test): v_s crosses 0 near t = 3.074 s
    outcome = RUNNER.run(REVERSAL)
    assert outcome.result is not None, outcome.message
    reversals = [e.t for e in outcome.result.mode_changes if e.reason == "slip reversal"]
    assert reversals and 3.07 < reversals[0] < 3.075, reversals


ABSURD = {
    "torque 1e300": merged(BASE, input={"torque": 1e300}),
    "torque 1e100": merged(BASE, input={"torque": 1e100}),
    "initial speed 1e300": merged(BASE, initial={"speed": 1e300}),
}


@pytest.mark.parametrize("data", cases({k: (v,) for k, v in ABSURD.items()}))
def test_absurd_input_is_refused_in_bounded_time(data):
    # item 5: never hangs; a one-line TireModelError (a ScenarioError, a ParameterError or a SolverError)
    outcome = RUNNER.run(data, time_limit=ABSURD_LIMIT)
    assert outcome.error in ("ScenarioError", "ParameterError", "SolverError", "InconsistentStateError"), (
        f"{outcome.error}: {outcome.message}\n\n{dump_toml(data)}")
    assert "\n" not in outcome.message and outcome.message


# item 6: a failure keeps what was computed. A table left under Error extrapolation is the failure
# every engine must report: braking hard from 20 m/s drives the slip past the table's end (0.3).
EXTRAPOLATION = merged(BASE, tire={"friction_model": "Table lookup kinetic friction coefficient",
                                   "slip_vector": [0, 0.1, 0.3], "kinetic_friction_coefficient_vector": [0.8, 0.7, 0.6],
                                   "friction_extrapolation_type": "Error", "kinetic_friction_coefficient": None},
                       initial={"speed": "20 m/s"}, input={"torque": {"t": [0, 0.3], "value": [0, -3000]}})


def test_a_failure_keeps_its_rows_and_says_so():
    outcome = RUNNER.run(EXTRAPOLATION)
    assert outcome.error == "ExtrapolationError", outcome.message
    res = outcome.result
    found = problems(EXTRAPOLATION, outcome, frozenset({"ExtrapolationError"}))
    assert not found, report(EXTRAPOLATION, found)
    assert res is not None and len(res) > 100  # the slip leaves the table well after 0.1 s
    assert res.success is False


def test_a_failed_simulate_writes_its_rows_and_events(tmp_path, capfd):
    path = tmp_path / "extrapolation.toml"
    path.write_text(dump_toml(EXTRAPOLATION))
    out, events = tmp_path / "r.csv", tmp_path / "e.csv"
    code = main(["simulate", str(path), "--out", str(out), "--events", str(events)])
    # one line (scenario-format.md: bad input prints one line), beside CasADi's construction warning
    err = [ln for ln in capfd.readouterr().err.strip().splitlines() if "Event support is experimental" not in ln]
    assert code == 2 and len(err) == 1 and "t = " in err[0], err
    with open(out) as fh:
        rows = list(csv.DictReader(fh))
    assert len(rows) > 100
    with open(events) as fh:
        assert next(csv.reader(fh)) == ["t", "from_mode", "to_mode", "reason"]


# item 7: the test rig's energy balance (its hub work is not a state); item 8: IDAS's errors on shipped
# scenarios, hidden by the silenced stderr. Every open-loop scenario that ships must run clean.
SHIPPED = sorted(p for p in (ROOT / "scenarios").rglob("*.toml")
                 if "controller" not in p.read_text() and "optimal_control" not in p.read_text())


def shipped() -> list[Any]:
    """The shipped open-loop scenario files as pytest params, ids their names."""
    return [pytest.param(p, id=p.name) for p in SHIPPED]


@pytest.mark.parametrize("path", shipped())
def test_shipped_open_loop_scenario_runs_clean(path):
    data = load_scenario(path).data
    outcome = RUNNER.run(data)
    found = problems(data, outcome)
    assert not found, report(data, found)


@pytest.mark.parametrize("path", shipped())
def test_shipped_scenario_gives_no_idas_error(path):
    # IDAS's own messages, which the command line hides: "tout too far back" and the like
    outcome = RUNNER.run(load_scenario(path).data, how="raw")
    assert not outcome.error, outcome.message
    lines = [ln for ln in outcome.stderr.splitlines() if ln.strip() and "Event support is experimental" not in ln]
    assert not lines, "\n".join(lines[:5])


# Scenarios the random search found (tests/test_random_scenarios.py and longer searches with other seeds),
# minimised, one file each in tests/data/engine/ with what went wrong on its first line. Each must run
# clean, or end in the error named here.
ENGINE_CASES = sorted((ROOT / "tests" / "data" / "engine").glob("*.toml"))
EXPECTED_ERROR = {
    "extrapolation-partial-says-success.toml": "ExtrapolationError",
    "rig-traction-start-error-names-initial.toml": "InconsistentStateError",
}


@pytest.mark.parametrize("path", ENGINE_CASES, ids=[p.name for p in ENGINE_CASES])
def test_found_case_runs_clean(path):
    data = tomllib.loads(path.read_text())
    outcome = RUNNER.run(data)
    found = problems(data, outcome, required=EXPECTED_ERROR.get(path.name, ""))
    assert not found, f"{path.name}: {path.read_text().splitlines()[0]}\n" + report(data, found)


def test_endless_chatter_is_a_solver_error_in_bounded_time(monkeypatch):
    # with the lock hysteresis of an earlier engine (1e-6 of F_s) a compliant tire unloading at the friction
    # limit chatters between stick and slip every few nanoseconds, for ever: refused, naming Zeno, at once
    monkeypatch.setattr("tiremodel.modes.FORCE_HYSTERESIS", 1e-6)
    scn = parse_scenario(tomllib.loads((ROOT / "tests/data/engine/compliant_unloading_chatters.toml").read_text()),
                         "chatter.toml")
    with pytest.raises(SolverError, match=r"^t = 0\.108\d* s: 1000 guard crossings within .* \(Zeno\)") as err:
        simulate(scn)
    assert err.value.partial_result is not None and err.value.partial_result.success is False


def test_a_failed_closed_loop_run_writes_its_rows_events_and_controller_summary(tmp_path):
    # a table tire under the estimating MPC whose slip leaves a tiny table under Error extrapolation at once
    data = merged(BASE, tire={"friction_model": "Table lookup kinetic friction coefficient", "slip_vector": [0, 0.001],
                              "kinetic_friction_coefficient_vector": [0.7, 0.7], "friction_extrapolation_type": "Error",
                              "kinetic_friction_coefficient": None},
                  initial={"speed": "20 m/s"}, input={"torque": -3000.0}, simulation={"stop_time": "1 s"},
                  controller={"type": "mpc", "road": "estimated"})
    path = tmp_path / "fails.toml"
    path.write_text(dump_toml(data))
    out, events = tmp_path / "r.csv", tmp_path / "e.csv"
    assert main(["simulate", str(path), "--out", str(out), "--events", str(events)]) == 2
    summary = json.loads((tmp_path / "r.controller.json").read_text())
    assert summary["type"] == "mpc" and summary["steps"] >= 1 and "qp_iterations" in summary
    with open(out) as fh:
        rows = list(csv.DictReader(fh))
    assert rows and "mu_s_est" in rows[0]
    assert events.read_text().splitlines()[0] == "t,from_mode,to_mode,reason"


# A slipping tire inside the band whose |F_req| an input step leaves within the lock hysteresis below F_s
# (0.9995 F_s here) must lock at the step (tire-model.md, section 6); it spun up instead (an independent review
# against a reference from the spec). F_req = 1093.87 N*m / 0.3 m less the wheel's share: 0.9995 * 0.9 * 3922.66 N.
_IN_BAND = {"tire": {"tire_radius": 0.3, "static_friction_coefficient": 0.9, "kinetic_friction_coefficient": 0.7},
            "vehicle": {"mass": 400.0, "wheel_inertia": 1.2}, "simulation": {"stop_time": 0.05, "output_step": 0.0005}}
LOCK_AT_A_STEP = {
    "torque step": (merged(_IN_BAND, tire={"initial_traction_state": "Tire is initially slipping"},
                           initial={"speed": 8.0, "wheel_speed": 26.68},
                           input={"torque": {"t": [0, 3e-5], "value": [1149.143247, 1093.87492893],
                                             "interpolation": "previous"}}), 3e-5),
    "touchdown": (merged(_IN_BAND, tire={"initial_traction_state": "Tire is initially in traction"},
                         initial={"speed": 8.0}, input={"torque": 1093.87492893},
                         vehicle={"normal_force": {"t": [0, 0.01, 0.01001], "value": [3922.66, 5, 3922.66],
                                                   "interpolation": "previous"}}), 0.01001),
}


@pytest.mark.parametrize("data, t_lock", LOCK_AT_A_STEP.values(), ids=LOCK_AT_A_STEP.keys())
def test_an_input_step_inside_the_band_locks_a_tire_the_static_limit_holds(data, t_lock):
    res = simulate(parse_scenario(data, "in_band.toml"))
    locks = [e for e in res.events if e.kind == "mode" and e.to_mode == 0]
    assert [round(e.t, 9) for e in locks] == [t_lock]
    after = res.t > t_lock
    assert (res.mode[after] == 0).all()
    assert abs(res.v_s[after]).max() < 1e-9  # rolling to the end (it spun up to v_s = 3 m/s)
