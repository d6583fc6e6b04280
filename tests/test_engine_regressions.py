"""The defects of issue 9 ("Defects found"), each as the scenario that showed it, run as ``tiremodel simulate`` runs it.

Every case runs in the guarded worker of tests/guarded_run.py (a hang is a
failure after a time limit, not a stuck suite) and is judged by
:func:`guarded_run.problems`: no invariant of :mod:`tiremodel.invariants`
broken on any row, the energy balance closed, x and V_x finite, and no error
but the ones the case expects. A case that must run to its stop time also
checks that it did; the absurd inputs of item 5 must end in a one-line
TireModelError within a bound. Cases that fail on the engine of today are
marked ``xfail`` one by one (strict=False), to be removed as the engine is
fixed.
"""

from __future__ import annotations

import csv
import sys
from pathlib import Path
from typing import Any

import pytest

from guarded_run import RUNNER, problems, report
from scenario_data import dump_toml, merged
from tiremodel.cli import main
from tiremodel.scenario import load_scenario, parse_scenario

if sys.version_info >= (3, 11):
    import tomllib
else:  # pragma: no cover
    import tomli as tomllib

ROOT = Path(__file__).resolve().parents[1]
TRACTION = "Tire is initially in traction"
SIGNAL = "Physical signal friction coefficients"
ENGINE = "issue 9: engine defect"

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
    # found by the random scenarios: a slipping start at 20 m/s, braking slip, 1000 N*m
    "4 compliance and tread inertia open loop": (merged(BASE, tire={"enable_compliance": True, "enable_inertia": True,
                                                                    "C_longitudinal": 3000.0, "tire_radius": None,
                                                                    "initial_traction_state": None},
                                                        initial={"speed": 20.0, "wheel_speed": 50.0},
                                                        input={"torque": 1000.0},
                                                        simulation={"stop_time": 0.06, "output_step": 0.01}),
                                                 "stop time"),
    "7 rolling backwards with stop_when": (BACKWARDS_STOP, "first step"),
    "7 braking to a stop with stop_when": (BRAKE_TO_STOP, ""),
}
FAILING_TODAY: set[str] = set()


def cases(table: dict[str, Any], failing: set[str]) -> list[Any]:
    """pytest params of ``table``, the ones in ``failing`` marked xfail (engine defects of today)."""
    return [pytest.param(*v, id=k, marks=[pytest.mark.xfail(strict=False, reason=ENGINE)] if k in failing else [])
            for k, v in table.items()]


def run_clean(data: dict[str, Any], end: str, time_limit: float | None = None) -> None:
    """Run ``data``; fail with its TOML unless it is clean and ends where ``end`` says (see RUNS)."""
    outcome = RUNNER.run(data) if time_limit is None else RUNNER.run(data, time_limit=time_limit)
    found = problems(data, outcome)
    res = outcome.result
    scn = parse_scenario(data, "<regression>")
    expected = {"stop time": scn.stop_time, "first step": scn.output_step}.get(end)
    if expected is not None and res is not None and not found and abs(res.t[-1] - expected) > 1e-9:
        found.append(f"the run ended at t = {res.t[-1]:.6g} s, not at {expected:g} s ({end})")
    assert not found, report(data, found)


@pytest.mark.parametrize("data, end", cases(RUNS, FAILING_TODAY))
def test_reproduction_runs_clean(data, end):
    run_clean(data, end)


def test_the_slip_reversal_fires_where_v_s_crosses_zero():
    # item 1 (and 7: the reversal never fired in any test): v_s crosses 0 near t = 3.074 s
    outcome = RUNNER.run(REVERSAL)
    assert outcome.result is not None, outcome.message
    reversals = [e.t for e in outcome.result.mode_changes if e.reason == "slip reversal"]
    assert reversals and 3.07 < reversals[0] < 3.075, reversals


# Defects the random scenarios found beyond the list, minimised (/work/team/random-failures/ has
# them as files with notes): each must run to its stop time clean.
RANDOM_FINDS = {
    "touch-down ramp at rest": """
        [tire]
        initial_traction_state = "Tire is initially slipping"
        [vehicle]
        mass = 400.0
        wheel_inertia = 0.8
        normal_force = { t = [0.15, 0.16], value = [5.0, 4000.0], interpolation = "linear" }
        [simulation]
        stop_time = 0.2
        output_step = 0.01""",
    "missed reversal after the brake releases": """
        [tire]
        initial_traction_state = "Tire is initially slipping"
        [vehicle]
        mass = 600.0
        wheel_inertia = 2.0
        [initial]
        speed = 20.0
        [input]
        torque = { t = [0.273, 0.338, 1.2545], value = [-2000.0, 2400.0, 2000.0], interpolation = "linear" }
        [simulation]
        stop_time = 0.4
        output_step = 0.01""",
    "missed reversal in the first step, signed table": """
        [tire]
        initial_traction_state = "Tire is initially slipping"
        friction_model = "Table lookup kinetic friction coefficient"
        slip_vector = [-70.0, 49.0, 70.0]
        kinetic_friction_coefficient_vector = [0.15, 0.17, 0.18]
        [vehicle]
        mass = 400.0
        wheel_inertia = 1.0
        [initial]
        speed = 0.5
        wheel_speed = 1.5
        [input]
        torque = 2000.0
        [simulation]
        stop_time = 0.055
        output_step = 0.005""",
    "locked wheel under a brake at the start": """
        [tire]
        initial_traction_state = "Tire is initially slipping"
        [vehicle]
        mass = 200.0
        wheel_inertia = 0.9
        [initial]
        speed = 0.5
        wheel_speed = 0.0
        [input]
        torque = -400.0
        [simulation]
        stop_time = 0.055
        output_step = 0.005""",
    "compliance, traction launch above mu_s*N": """
        [tire]
        tire_radius = 0.3
        initial_traction_state = "Tire is initially in traction"
        enable_compliance = true
        [vehicle]
        mass = 400.0
        wheel_inertia = 0.8
        [input]
        torque = 1000.0
        [simulation]
        stop_time = 1.0
        output_step = 0.01""",
    "rolling backwards under a brake, compliance and inertia": """
        [tire]
        tire_radius = 0.3
        initial_traction_state = "Tire is initially in traction"
        static_friction_coefficient = 0.3
        kinetic_friction_coefficient = 0.2
        enable_compliance = true
        k_longitudinal = 100000.0
        enable_inertia = true
        I_tire = 0.05
        [vehicle]
        mass = 600.0
        wheel_inertia = 1.0
        [initial]
        speed = -1.0
        [input]
        torque = -1000.0
        [simulation]
        stop_time = 0.8
        output_step = 0.01""",
    "held mu_s step over distance while spinning": """
        [tire]
        initial_traction_state = "Tire is initially slipping"
        friction_model = "Physical signal friction coefficients"
        [vehicle]
        mass = 400.0
        wheel_inertia = 2.0
        [initial]
        speed = 30.0
        [input]
        torque = 3000.0
        mu_static = { x = [0.075, 5.625], value = [1.0, 0.2], interpolation = "previous" }
        mu_kinetic = 0.6
        [simulation]
        stop_time = 0.2
        output_step = 0.005""",
    "unloaded compliant wheel braked (runs for minutes)": """
        [tire]
        kinetic_friction_coefficient = 0.2
        enable_compliance = true
        [vehicle]
        mass = 200.0
        wheel_inertia = 1.0
        normal_force = { t = [0.009, 0.009], value = [6000.0, 0.0], interpolation = "previous" }
        [initial]
        speed = 30.0
        wheel_speed = 130.0
        [input]
        torque = -3000.0
        [simulation]
        stop_time = 0.9
        output_step = 0.005""",
    "test rig, light tread ring thrown through v_s = 0": """
        [tire]
        tire_radius = 0.25
        enable_compliance = true
        k_longitudinal = 100000.0
        C_longitudinal = 300.0
        enable_inertia = true
        I_tire = 0.05
        [rig]
        speed = 18.0
        wheel_speed = 85.0
        normal_force = 4000.0
        [simulation]
        stop_time = 0.055
        output_step = 0.005""",
    "test rig, light tread ring and friction profiles over distance (hangs)": """
        [tire]
        tire_radius = 0.34
        initial_traction_state = "Tire is initially slipping"
        friction_model = "Physical signal friction coefficients"
        enable_compliance = true
        k_longitudinal = 100000.0
        C_longitudinal = 3000.0
        enable_inertia = true
        I_tire = 0.05
        v_traction_threshold = 0.05
        [rig]
        speed = { t = [0.084, 0.357, 0.651], value = [22.5, 25.0, 20.5], interpolation = "linear" }
        wheel_speed = { t = [0.413, 0.595, 0.7, 1.015], value = [98.0, 80.0, 25.0, 40.0], interpolation = "linear" }
        normal_force = { t = [0.0, 1.33, 1.43, 1.43, 1.53], value = [4000.0, 4000.0, 5.0, 5.0, 4000.0] }
        [input]
        mu_static = { x = [7.125, 8.85, 9.0], value = [1.05, 0.3, 0.75] }
        mu_kinetic = { x = [3.075, 5.475, 8.925, 14.325], value = [0.85, 0.85, 0.4, 0.1] }
        [simulation]
        stop_time = 1.4
        output_step = 0.005""",
}
FINDS_FAILING = {"test rig, light tread ring and friction profiles over distance (hangs)"}

FIND_LIMIT = 10.0
"""Seconds a minimised random find may take [s]: each runs in well under a second when right (one that
hangs costs this long until it is fixed)."""


@pytest.mark.parametrize("text", cases({k: (v,) for k, v in RANDOM_FINDS.items()}, FINDS_FAILING))
def test_random_find_runs_clean(text):
    run_clean(tomllib.loads("\n".join(line.strip() for line in text.splitlines())), "stop time", FIND_LIMIT)


ABSURD = {
    "torque 1e300": merged(BASE, input={"torque": 1e300}),
    "torque 1e100": merged(BASE, input={"torque": 1e100}),
    "initial speed 1e300": merged(BASE, initial={"speed": 1e300}),
}


@pytest.mark.parametrize("data", cases({k: (v,) for k, v in ABSURD.items()}, set()))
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


@pytest.mark.xfail(strict=False, reason=ENGINE)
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


def shipped(failing: set[str]) -> list[Any]:
    """The shipped open-loop scenario files as pytest params, the ones named in ``failing`` xfail."""
    return [pytest.param(p, id=p.name, marks=[pytest.mark.xfail(strict=False, reason=ENGINE)]
                         if p.name in failing else []) for p in SHIPPED]


@pytest.mark.parametrize("path", shipped(set()))
def test_shipped_open_loop_scenario_runs_clean(path):
    data = load_scenario(path).data
    outcome = RUNNER.run(data)
    found = problems(data, outcome)
    assert not found, report(data, found)


@pytest.mark.parametrize("path", shipped(set()))
def test_shipped_scenario_gives_no_idas_error(path):
    # IDAS's own messages, which the command line hides: "tout too far back" and the like
    outcome = RUNNER.run(load_scenario(path).data, how="raw")
    assert not outcome.error, outcome.message
    lines = [ln for ln in outcome.stderr.splitlines() if ln.strip() and "Event support is experimental" not in ln]
    assert not lines, "\n".join(lines[:5])
