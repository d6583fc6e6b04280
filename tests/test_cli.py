"""End-to-end tests of the ``tiremodel`` command line (scenario-format.md, "Command line").

Most tests call :func:`scenarios.cli.main` in-process on scenario files written
to ``tmp_path``; a few run ``python -m tiremodel`` in a subprocess to prove the
real entry point (exit code, one line on stderr, no traceback unless --debug).

Exit codes: 0 ok, 1 an [expect] failed (``run``), 2 bad input (one line on
stderr starting with ``error: `` naming the file and the key or time), 3 solver
failure.
"""

from __future__ import annotations

import csv
import json
import os
import re
import subprocess
import sys
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from scenarios.cli import main
from tiremodel.plants import GRAVITY

ROOT = Path(__file__).resolve().parents[1]
CHARACTERISATION = ROOT / "scenarios" / "characterisation"

REQUIRED = ["t", "x", "V_x", "Omega", "S", "F_x", "F_rr", "N", "mu_s", "mu_k", "mode", "T"]


# -- writing and reading files --------------------------------------------------------------
# A quarter car rolling at 10 m/s, in traction, with a gentle drive torque; 0.2 s, 21 rows.
from scenario_data import dump_toml, merged  # noqa: E402

BASE: dict[str, Any] = {
    "name": "base",
    "tire": {"tire_radius": "0.3 m", "static_friction_coefficient": 0.9, "kinetic_friction_coefficient": 0.7,
             "initial_traction_state": "Tire is initially in traction"},
    "vehicle": {"mass": "400 kg", "wheel_inertia": "1.2 kg*m^2", "normal_force": "auto"},
    "initial": {"speed": "10 m/s", "wheel_speed": "auto"},
    "input": {"torque": "200 N*m"},
    "simulation": {"stop_time": "0.2 s", "output_step": "10 ms"},
}


def scenario(**sections: Any) -> dict[str, Any]:
    """BASE with keys merged into its sections (None deletes a key)."""
    return merged(BASE, **sections)


def write(tmp_path: Path, name: str, data: dict[str, Any] | str | bytes) -> Path:
    path = tmp_path / name
    if isinstance(data, bytes):
        path.write_bytes(data)
    else:
        path.write_text(data if isinstance(data, str) else dump_toml(data))
    return path


def read_csv(path: Path) -> tuple[list[str], dict[str, np.ndarray]]:
    with open(path, newline="") as fh:
        rows = list(csv.reader(fh))
    header, body = rows[0], rows[1:]
    cols = {h: np.array([float(r[i]) for r in body]) for i, h in enumerate(header)}
    return header, cols


def simulate(tmp_path: Path, data: dict[str, Any], *extra: str, name: str = "scn.toml"):
    """Write a scenario, run ``tiremodel simulate`` in-process; return (exit code, header, columns)."""
    path = write(tmp_path, name, data)
    out = tmp_path / (path.stem + ".csv")
    code = main(["simulate", str(path), "--out", str(out), *extra])
    if not out.exists():
        return code, None, None
    header, cols = read_csv(out)
    return code, header, cols


SOLVER_NOISE = re.compile(r"^(CasADi - .*Event support is experimental|Illegal value for t\. |Trouble interpolating at )")


def stderr_lines(captured) -> list[str]:
    """The non-empty lines of captured stderr, without CasADi's and IDAS's own chatter.

    In-process, CasADi writes its construction warning ("Event support is
    experimental") and IDAS's messages through Python's sys.stderr, which pytest
    replaces; the CLI's quiet_casadi silences file descriptor 2 only, which is
    where they go in a real run. The subprocess tests check that a real run
    prints nothing but its own lines.
    """
    return [line for line in captured.err.splitlines() if line.strip() and not SOLVER_NOISE.match(line)]


# -- simulate: the result file ---------------------------------------------------------------
@pytest.mark.parametrize(
    ("tire", "extra_columns"),
    [
        ({}, []),
        ({"enable_compliance": True}, ["u"]),
        ({"enable_compliance": True, "enable_inertia": True, "I_tire": "0.8 kg*m^2"}, ["u", "Omega_t"]),
    ],
    ids=["rigid", "compliance", "compliance+inertia"],
)
def test_simulate_writes_the_required_columns(tmp_path, capsys, tire, extra_columns):
    code, header, cols = simulate(tmp_path, scenario(tire=tire))
    assert code == 0
    assert header[: len(REQUIRED)] == REQUIRED
    for optional in ("u", "Omega_t"):
        assert (optional in header) == (optional in extra_columns), header
    assert header[len(REQUIRED): len(REQUIRED) + len(extra_columns)] == extra_columns
    # one row per output time: stop_time / output_step + 1
    assert len(cols["t"]) == 21
    np.testing.assert_allclose(cols["t"], np.arange(21) * 0.01, atol=1e-12)
    assert set(np.unique(cols["mode"])) <= {-1.0, 0.0, 1.0}
    out = capsys.readouterr().out
    assert "21 rows" in out


def test_simulate_results_in_si_units_and_physics(tmp_path):
    # rolling in traction under 200 N*m: a = T / (r*m + J/r), F_x = m*a, N = m*g
    code, _, c = simulate(tmp_path, scenario())
    assert code == 0
    a = 200.0 / (0.3 * 400.0 + 1.2 / 0.3)
    assert (c["mode"] == 0).all()
    np.testing.assert_allclose(c["V_x"], 10.0 + a * c["t"], rtol=1e-9)
    np.testing.assert_allclose(c["x"], 10.0 * c["t"] + 0.5 * a * c["t"] ** 2, rtol=1e-8, atol=1e-7)
    np.testing.assert_allclose(c["Omega"], c["V_x"] / 0.3, rtol=1e-9)
    np.testing.assert_allclose(c["F_x"][1:], 400.0 * a, rtol=1e-8)
    np.testing.assert_allclose(c["N"], 400.0 * GRAVITY, rtol=1e-14)
    np.testing.assert_allclose(c["T"][1:], 200.0, rtol=1e-12)
    assert (c["mu_s"] == 0.9).all() and (c["mu_k"] == 0.7).all()
    assert (c["F_rr"] == 0).all()
    np.testing.assert_allclose(c["S"], 0.0, atol=1e-9)


def test_mass_in_tonnes_gives_the_same_results_as_in_kilograms(tmp_path):
    _, _, kg = simulate(tmp_path, scenario(vehicle={"mass": "400 kg"}), name="kg.toml")
    _, _, tonne = simulate(tmp_path, scenario(vehicle={"mass": "0.4 t"}), name="t.toml")
    _, _, bare = simulate(tmp_path, scenario(vehicle={"mass": 400}), name="bare.toml")
    for col in REQUIRED:
        np.testing.assert_allclose(tonne[col], kg[col], rtol=1e-12, atol=1e-12, err_msg=col)
        np.testing.assert_allclose(bare[col], kg[col], rtol=1e-12, atol=1e-12, err_msg=col)
    _, _, heavy = simulate(tmp_path, scenario(vehicle={"mass": "0.5 t"}), name="heavy.toml")
    assert heavy["V_x"][-1] < kg["V_x"][-1]  # the unit is not dropped


def test_speed_in_kmh_and_other_units(tmp_path):
    data = scenario(initial={"speed": "36 km/h"}, tire={"tire_radius": "11.8 in"},
                    input={"torque": "147.5 lbf*ft"}, vehicle={"wheel_inertia": "4100 lb*in^2"})
    code, _, c = simulate(tmp_path, data)
    assert code == 0
    r = 11.8 * 0.0254
    assert c["V_x"][0] == pytest.approx(10.0, rel=1e-12)
    assert c["Omega"][0] == pytest.approx(10.0 / r, rel=1e-12)
    assert c["T"][-1] == pytest.approx(147.5 * 1.3558179483314004, rel=1e-9)


def test_events_csv(tmp_path):
    # a launch with twice the torque the road carries: one breakaway into SLIP+ (v_s > 0)
    data = scenario(initial={"speed": "0 m/s"},
                    input={"torque": {"t": [0, 0.1], "value": [0, 2200], "unit": "N*m"}},
                    simulation={"stop_time": "0.3 s"})
    events = tmp_path / "events.csv"
    code, _, c = simulate(tmp_path, data, "--events", str(events))
    assert code == 0
    with open(events, newline="") as fh:
        rows = list(csv.reader(fh))
    assert rows[0] == ["t", "from_mode", "to_mode", "reason"]
    assert len(rows) == 2
    t, from_mode, to_mode, reason = rows[1]
    assert (int(from_mode), int(to_mode), reason) == (0, 1, "breakaway")
    # breakaway when the traction force reaches mu_s*N: T(t) = 22000 t, a = T/(r m + J/r)
    t_break = 0.9 * 400 * GRAVITY * (0.3 + 1.2 / (0.3 * 400)) / 22000
    assert float(t) == pytest.approx(t_break, rel=1e-6)
    # the result's mode column agrees
    assert (c["mode"][c["t"] < float(t)] == 0).all()
    assert (c["mode"][c["t"] > float(t)] == 1).all()


def test_events_csv_without_mode_changes_has_a_header_only(tmp_path):
    events = tmp_path / "events.csv"
    code, _, _ = simulate(tmp_path, scenario(), "--events", str(events))
    assert code == 0
    assert events.read_text().splitlines() == ["t,from_mode,to_mode,reason"]


def test_plot_writes_a_png(tmp_path):
    fig = tmp_path / "fig.png"
    code, _, _ = simulate(tmp_path, scenario(), "--plot", str(fig))
    assert code == 0
    data = fig.read_bytes()
    assert data[:8] == b"\x89PNG\r\n\x1a\n"
    assert len(data) > 1000


def test_stop_when_stopped_ends_the_run_at_rest(tmp_path):
    # a brake of 800 N*m in traction: a = T/(r m + J/r) = -6.4516 m/s^2, stops at 1.55 s after 7.75 m
    data = scenario(input={"torque": "-800 N*m"},
                    simulation={"stop_time": "5 s", "output_step": "10 ms", "stop_when": "stopped"})
    code, _, c = simulate(tmp_path, data)
    assert code == 0
    a = 800.0 / (0.3 * 400 + 1.2 / 0.3)
    assert c["t"][-1] < 5.0
    assert c["t"][-1] == pytest.approx(10.0 / a, rel=1e-6)
    assert abs(c["V_x"][-1]) < 1e-6
    assert (c["V_x"][:-1] > 0).all()
    assert c["x"][-1] == pytest.approx(100.0 / (2 * a), rel=1e-6)
    assert np.all(np.diff(c["t"]) > 0)


def test_stop_when_stopped_with_a_locked_wheel(tmp_path):
    # a brake far above what the road carries: the wheel locks and the car slides at mu_k*g
    data = scenario(input={"torque": "-3000 N*m"},
                    simulation={"stop_time": "5 s", "output_step": "10 ms", "stop_when": "stopped"})
    code, _, c = simulate(tmp_path, data)
    assert code == 0
    t_stop = 10.0 / (0.7 * GRAVITY)
    assert c["t"][-1] < 5.0
    # the last lock (|v_s| <= v_traction_threshold) stops the hub 0.01 m/s early
    assert c["t"][-1] == pytest.approx(t_stop, abs=0.01 / (0.7 * GRAVITY) + 1e-6)
    assert abs(c["V_x"][-1]) < 1e-6


# -- bad input: exit 2, one line naming file and key ---------------------------------------
def _table_error_rig() -> dict[str, Any]:
    return {
        "name": "rig leaves the table",
        "tire": {"tire_radius": "0.25 m", "friction_model": "table", "static_friction_coefficient": 0.95,
                 "slip_vector": [0, 0.05, 0.1], "kinetic_friction_coefficient_vector": [0.9, 0.85, 0.8],
                 "friction_extrapolation_type": "Error"},
        # S = 1 - r*Omega/V_x = 0.025 at t = 0, 0.2 at t = 1; it leaves the table (0.1) at Omega = 36, t = 3/7
        "rig": {"speed": "10 m/s", "wheel_speed": {"t": [0, 1], "value": [39, 32], "unit": "rad/s"},
                "normal_force": "4 kN"},
        "simulation": {"stop_time": "1 s", "output_step": "10 ms"},
    }


def _bad(**sections) -> dict[str, Any]:
    return scenario(**sections)


def _signal_friction(**inputs: Any) -> dict[str, Any]:
    return _bad(tire={"friction_model": "Physical signal friction coefficients", "static_friction_coefficient": None,
                      "kinetic_friction_coefficient": None}, input=inputs)


WRONG_UNITS: list[tuple[str, Any, list[str]]] = [
    ("radius-in-s", _bad(tire={"tire_radius": "0.3 s"}), ["tire.tire_radius", "(a time), expected a length"]),
    ("traction-threshold-in-n", _bad(tire={"v_traction_threshold": "0.01 N"}),
     ["tire.v_traction_threshold", "(a force), expected a velocity"]),
    ("mass-in-m", _bad(vehicle={"mass": "400 m"}), ["vehicle.mass", "(a length), expected a mass"]),
    ("normal-force-in-kg", _bad(vehicle={"normal_force": "4000 kg"}),
     ["vehicle.normal_force", "(a mass), expected a force"]),
    ("drag-area-in-m", _bad(vehicle={"drag_area": "0.6 m"}), ["vehicle.drag_area", "(a length), expected an area"]),
    ("grade-in-deg", _bad(vehicle={"grade": "5 deg"}), ["vehicle.grade", "(an angle), expected a dimensionless"]),
    ("speed-in-kg", _bad(initial={"speed": "20 kg"}), ["initial.speed", "'20 kg'", "(a mass), expected a velocity"]),
    ("wheel-speed-in-m-per-s", _bad(initial={"wheel_speed": "30 m/s"}),
     ["initial.wheel_speed", "(a velocity), expected an angular velocity"]),
    ("wheel-speed-in-hz", _bad(initial={"wheel_speed": "5 Hz"}), ["initial.wheel_speed", "a frequency"]),
    ("torque-in-m", _bad(input={"torque": "200 m"}), ["input.torque", "(a length), expected a torque"]),
    ("torque-profile-t-in-kg", _bad(input={"torque": {"t": "[0, 1] kg", "value": [0, 1]}}),
     ["input.torque.t", "(a mass), expected a time"]),
    ("torque-profile-element-in-psi", _bad(input={"torque": {"t": [0, 1], "value": ["0 N*m", "1 psi"]}}),
     ["input.torque.value", "element 1", "(a pressure), expected a torque"]),
    ("mu-static-in-n", _signal_friction(mu_static="0.9 N", mu_kinetic=0.7),
     ["input.mu_static", "(a force), expected a dimensionless"]),
    ("stop-time-in-m", _bad(simulation={"stop_time": "0.2 m"}), ["simulation.stop_time", "(a length), expected a time"]),
    ("output-step-in-hz", _bad(simulation={"output_step": "100 Hz"}),
     ["simulation.output_step", "(a frequency), expected a time"]),
    ("rig-speed-in-rpm", dict(_table_error_rig(), rig={"speed": "3000 rpm", "wheel_speed": 33, "normal_force": 4000}),
     ["rig.speed", "(an angular velocity), expected a velocity"]),
    ("expect-distance-in-kg", dict(scenario(), expect={"max_stopping_distance": "40 kg"}),
     ["expect.max_stopping_distance", "(a mass), expected a length"]),
    ("controller-sample-time-in-kg", _bad(controller={"type": "mpc", "sample_time": "10 kg"}),
     ["controller.sample_time", "(a mass), expected a time"]),
    ("controller-rate-limit-in-n", _bad(controller={"type": "mpc", "torque_rate_limit": "5000 N"}),
     ["controller.torque_rate_limit", "(a force)"]),
    ("measurement-noise-in-m", _bad(controller={"type": "pi"}, measurement={"wheel_speed_noise": "0.02 m"}),
     ["measurement.wheel_speed_noise", "(a length), expected an angular velocity"]),
    ("optimal-control-torque-in-m", _bad(optimal_control={"max_brake_torque": "3000 m"}),
     ["optimal_control.max_brake_torque", "(a length), expected a torque"]),
]
"""Wrong units in the sections the scenario layer and the controllers' sections (mpc.sections) read: reported
before NumPy, CasADi, the controllers (and, for a unit seen before, pint) are loaded."""


BAD_INPUTS: list[tuple[str, Any, list[str]]] = [
    ("missing-file", None, ["no such file"]),
    ("toml-syntax", "[tire\ntire_radius = 0.3\n", ["TOML", "line 1"]),
    ("unknown-section", dict(scenario(), bogus={"a": 1}), ["bogus"]),
    ("unknown-vehicle-key", _bad(vehicle={"mas": "400 kg"}), ["vehicle.mas", "did you mean 'mass'"]),
    ("radius-in-psi", _bad(tire={"tire_radius": "0.3 psi"}), ["tire.tire_radius", "psi"]),
    ("inertia-in-kg", _bad(vehicle={"wheel_inertia": "5 kg"}), ["vehicle.wheel_inertia", "kg"]),
    ("negative-mass", _bad(vehicle={"mass": "-400 kg"}), ["vehicle.mass", "> 0"]),
    ("static-equals-kinetic", _bad(tire={"static_friction_coefficient": 0.7}),
     ["tire.static_friction_coefficient", "kinetic_friction_coefficient"]),
    ("static-below-kinetic", _bad(tire={"static_friction_coefficient": 0.5}),
     ["tire.static_friction_coefficient"]),
    ("unknown-friction-model", _bad(tire={"friction_model": "Magic friction"}),
     ["tire.friction_model", "Magic friction"]),
    ("inertia-without-compliance", _bad(tire={"enable_inertia": True}),
     ["tire.enable_inertia", "enable_compliance"]),
    ("profile-lengths", _bad(input={"torque": {"t": [0, 1], "value": [0, 100, 200]}}), ["input.torque"]),
    ("profile-decreasing-t", _bad(input={"torque": {"t": [0, 1, 0.5], "value": [0, 100, 200]}}),
     ["input.torque.t"]),
    ("profile-interpolation", _bad(input={"torque": {"t": [0, 1], "value": [0, 1], "interpolation": "cubic"}}),
     ["input.torque.interpolation", "cubic"]),
    ("torque-over-distance", _bad(input={"torque": {"x": [0, 10], "value": [0, 100]}}), ["input.torque", "x"]),
    ("signal-without-mu-static", _bad(tire={"friction_model": "Physical signal friction coefficients",
                                            "static_friction_coefficient": None,
                                            "kinetic_friction_coefficient": None},
                                      input={"mu_kinetic": 0.5}),
     ["input.mu_static"]),
    ("inconsistent-initial-traction", _bad(initial={"wheel_speed": "0 rad/s"}),
     ["initial_traction_state", "wheel_speed"]),
    ("unknown-expect-key", dict(scenario(), expect={"max_slip": 0.1}), ["expect.max_slip"]),
    ("bad-final-mode", dict(scenario(), expect={"final_mode": "flying"}), ["expect.final_mode", "flying"]),
    ("expect-wrong-unit", dict(scenario(), expect={"max_stopping_distance": "3 s"}),
     ["expect.max_stopping_distance"]),
    ("profile-value-unit", _bad(input={"torque": {"t": [0, 1], "value": [0, 1], "unit": "N"}}),
     ["input.torque.value"]),
    ("rig-and-vehicle", dict(scenario(), rig={"speed": 10, "wheel_speed": 33, "normal_force": 4000}), ["rig"]),
    # the rigid rig never holds traction, but inconsistent velocities under "in traction" are an error there too
    ("rigid-rig-traction-inconsistent", {"name": "rig", "tire": BASE["tire"], "simulation": BASE["simulation"],
                                         "rig": {"speed": 10, "wheel_speed": 25, "normal_force": 4000}},
     ["tire.initial_traction_state", "r*Omega - V_x = -2.5 m/s", "rig.speed and rig.wheel_speed"]),
    # issue 10: nothing misread silently, one clear line
    ("controller-typo-type", _bad(controller={"typ": "mpc"}), ["controller.typ", "did you mean 'type'"]),
    ("controller-none-with-keys", _bad(controller={"type": "none", "horizon": 10}),
     ["controller.horizon", 'type = "none"']),
    ("controller-mpc-typo", _bad(controller={"type": "mpc", "horizn": 10}), ["controller.horizn", "'horizon'"]),
    ("pi-negative-sample-time", _bad(controller={"type": "pi", "sample_time": "-10 ms"}),
     ["controller.sample_time", "must be > 0"]),
    ("unknown-qp-solver", _bad(controller={"type": "mpc", "qp_solver": "nosuchsolver"}),
     ["controller.qp_solver", "nosuchsolver", "qrqp"]),
    ("optimal-control-typo", _bad(optimal_control={"max_brake_torqe": 1}), ["optimal_control.max_brake_torqe"]),
    ("expect-min-above-max", dict(scenario(), expect={"min_stopping_distance": "50 m",
                                                      "max_stopping_distance": "40 m"}),
     ["expect.min_stopping_distance", "expect.max_stopping_distance", "no run can meet both"]),
    ("mass-1e300", _bad(vehicle={"mass": 1e300}), ["vehicle.mass", "plausible"]),
    ("radius-1e300", _bad(tire={"tire_radius": 1e300}), ["tire.tire_radius", "plausible"]),
    ("radius-3-km", _bad(tire={"tire_radius": "3 km"}), ["tire.tire_radius", "3 km", "plausible"]),
    ("speed-1e300", _bad(initial={"speed": 1e300}), ["initial.speed", "plausible"]),
    ("wheel-inertia-1e-300", _bad(vehicle={"wheel_inertia": 1e-300}), ["vehicle.wheel_inertia", "plausible"]),
    ("wheel-speed-5e4", _bad(initial={"wheel_speed": "5e4 rad/s"}), ["initial.wheel_speed", "[-10000, 10000] rad/s"]),
    ("carcass-stiffness-1e12", _bad(tire={"enable_compliance": True, "k_longitudinal": 1e12}),
     ["tire.k_longitudinal", "plausible range [1, 1e+09] N/m"]),
    # found by a review against scenario-format.md: each was accepted
    ("slip-bound-in-percent-for-an-absolute-slip", _bad(tire={"slip_friction_parameterization": "Absolute"},
                                                        expect={"max_abs_slip": "5 %"}),
     ["expect.max_abs_slip", "expected an angular velocity"]),
    ("final-mode-boolean", dict(scenario(), expect={"final_mode": False}), ["expect.final_mode", "False must be"]),
    ("slip-bound-negative", dict(scenario(), expect={"max_abs_slip": -1}),
     ["expect.max_abs_slip: -1 can never be met: max_abs_slip is in [0, inf]"]),
    ("traction-fraction-above-1", dict(scenario(), expect={"min_traction_fraction": 1.5}),
     ["expect.min_traction_fraction", "can never be met", "[0, 1]"]),
    ("measurement-key-without-controller", dict(scenario(), measurement={"wheel_sped_noise": "0.1 rad/s"}),
     ["measurement.wheel_sped_noise: unknown key"]),
    ("measurement-seed-without-controller", dict(scenario(), measurement={"seed": 1.5}), ["measurement.seed"]),
    ("description-not-a-string", dict(scenario(), description=[1, 2]), ["description: [1, 2] must be a string"]),
    # an input profile beyond the engine's bounds names its key, value and breakpoint (it named the channel)
    ("torque-1e300", _bad(input={"torque": 1e300}), ["input.torque: 1e+300 N*m is outside the plausible range"]),
    ("torque-profile-1e9", _bad(input={"torque": {"t": [0, 1, 2], "value": [0, 1e9, 0]}}),
     ["input.torque: 1e+09 N*m (at t = 1 s)", "plausible"]),
    ("normal-force-1e300", _bad(vehicle={"normal_force": "1e300 N"}), ["vehicle.normal_force: 1e+300 N", "plausible"]),
    ("mu-kinetic-over-distance-1e6", _bad(tire={"friction_model": "Physical signal friction coefficients",
                                                "static_friction_coefficient": None,
                                                "kinetic_friction_coefficient": None},
                                          input={"mu_static": 0.9, "mu_kinetic": {"x": [0, 5], "value": [0.5, 1e6]}}),
     ["input.mu_kinetic: 1e+06 (at x = 5 m) is outside the plausible range [-1000, 1000];"]),
    ("not-utf8", 'name = "caf\xe9"\n'.encode("latin-1"), ["not UTF-8"]),
    # issue 10: a wrong unit, of any kind and anywhere, names its key and the unit
    *WRONG_UNITS,
    ("speed-unknown-unit", _bad(initial={"speed": "20 kmh"}), ["initial.speed", 'unknown unit "kmh"']),
    ("radius-offset-unit", _bad(tire={"tire_radius": "20 degC"}), ["tire.tire_radius", "degC", "expected a length"]),
    ("pi-sample-time-in-kg", _bad(controller={"type": "pi", "sample_time": "10 kg"}),
     ["controller.sample_time", "(a mass), expected a time"]),
    ("measurement-noise-in-kg", _bad(controller={"type": "mpc"}, measurement={"wheel_speed_noise": "3 kg"}),
     ["measurement.wheel_speed_noise", "(a mass), expected an angular velocity"]),
    ("optimal-control-torque-in-m", _bad(optimal_control={"max_brake_torque": "5 m"}),
     ["optimal_control.max_brake_torque", "(a length), expected a torque"]),
]


@pytest.mark.parametrize(("text", "needles"), [(t, n) for _, t, n in BAD_INPUTS],
                         ids=[case for case, _, _ in BAD_INPUTS])
def test_bad_input_exits_2_with_one_line(tmp_path, capsys, text, needles):
    path = tmp_path / "bad_scenario.toml"
    if text is not None:
        write(tmp_path, path.name, text)
    out = tmp_path / "result.csv"
    code = main(["simulate", str(path), "--out", str(out)])
    captured = capsys.readouterr()
    lines = stderr_lines(captured)
    assert code == 2
    assert len(lines) == 1, captured.err
    (line,) = lines
    assert line.startswith("error: ")
    assert str(path) in line
    for needle in needles:
        assert needle in line, line
    assert "Traceback" not in captured.err
    assert not out.exists()  # nothing was simulated


def test_bad_input_in_run_is_reported_and_exits_2(tmp_path, capsys):
    path = write(tmp_path, "bad.toml", scenario(vehicle={"mass": "-1 kg"}))
    code = main(["run", str(path)])
    out = capsys.readouterr().out
    assert code == 2
    assert any("bad.toml" in line and "vehicle.mass" in line for line in out.splitlines())


def test_table_left_under_error_extrapolation(tmp_path, capsys):
    path = write(tmp_path, "leaves_table.toml", _table_error_rig())
    out = tmp_path / "result.csv"
    code = main(["simulate", str(path), "--out", str(out)])
    lines = stderr_lines(capsys.readouterr())
    assert code == 2
    assert len(lines) == 1
    (line,) = lines
    assert line.startswith("error: ") and "leaves_table.toml" in line
    t_cross = 3.0 / 7.0
    m = re.search(r"t = ([0-9.eE+-]+) s", line)
    assert m and float(m.group(1)) == pytest.approx(t_cross, abs=1e-5), line
    m = re.search(r"slip ([0-9.eE+-]+)", line)
    assert m and float(m.group(1)) == pytest.approx(0.1, abs=1e-5), line
    assert "[0, 0.1]" in line
    # the partial result is written up to that time
    _, c = read_csv(out)
    assert c["t"][-1] == pytest.approx(t_cross, abs=1e-5)
    assert len(c["t"]) == 44  # rows at 0, 0.01, ..., 0.42 and the row at the error
    assert (c["S"] <= 0.1 + 1e-6).all()
    np.testing.assert_allclose(c["S"], 1 - 0.25 * (39 - 7 * c["t"]) / 10, atol=1e-9)


def test_table_left_under_error_extrapolation_on_the_quarter_car(tmp_path, capsys):
    data = scenario(
        tire={"friction_model": "table", "slip_vector": [0, 0.1, 0.3],
              "kinetic_friction_coefficient_vector": [0.7, 0.65, 0.6],
              "friction_extrapolation_type": "Error", "kinetic_friction_coefficient": None},
        input={"torque": {"t": [0, 0.1], "value": [0, -3000], "unit": "N*m"}},
        simulation={"stop_time": "0.5 s"},
    )
    path = write(tmp_path, "qc_leaves_table.toml", data)
    out = tmp_path / "result.csv"
    code = main(["simulate", str(path), "--out", str(out)])
    lines = stderr_lines(capsys.readouterr())
    assert code == 2, lines
    assert len(lines) == 1, lines
    (line,) = lines
    assert line.startswith("error: ") and "qc_leaves_table.toml" in line and "[0, 0.3]" in line
    m = re.search(r"t = ([0-9.eE+-]+) s: slip ([0-9.eE+-]+)", line)
    assert m, line
    t_err, slip = float(m.group(1)), float(m.group(2))
    assert slip == pytest.approx(0.3, abs=1e-5)
    # traction until |T|/(r + J/(m r)) = mu_s*N with T = -30000 t; then the wheel slows until S leaves the table
    t_break = 0.9 * 400 * GRAVITY * (0.3 + 1.2 / (400 * 0.3)) / 30000
    assert t_break < t_err < 0.1
    _, c = read_csv(out)  # the partial result, up to the error
    assert c["t"][-1] == pytest.approx(t_err, abs=1e-5)
    assert c["S"][-1] == pytest.approx(0.3, abs=1e-5)
    assert (c["S"][:-1] < 0.3).all()
    assert (c["mode"][c["t"] < t_break] == 0).all() and (c["mode"][c["t"] > t_break] == -1).all()


def test_braking_breakaway_with_kinetic_close_to_static(tmp_path):
    data = scenario(tire={"kinetic_friction_coefficient": 0.85},
                    input={"torque": {"t": [0, 0.1], "value": [0, -3000], "unit": "N*m"}},
                    simulation={"stop_time": "0.3 s"})
    events = tmp_path / "events.csv"
    code, _, c = simulate(tmp_path, data, "--events", str(events))
    assert code == 0
    assert len(c["t"]) == 31
    # traction while |T| / (r + J/(m r)) <= mu_s*N, with T = -30000 t
    N = 400 * GRAVITY
    t_break = 0.9 * N * (0.3 + 1.2 / (400 * 0.3)) / 30000
    rows = list(csv.DictReader(open(events, newline="")))
    assert [(r["from_mode"], r["to_mode"], r["reason"]) for r in rows] == [("0", "-1", "breakaway")]
    assert float(rows[0]["t"]) == pytest.approx(t_break, rel=1e-6)
    # then the hub slides at mu_k*g
    V_break = 10.0 - 30000 * t_break**2 / (2 * (0.3 * 400 + 1.2 / 0.3))
    slipping = c["t"] > t_break
    assert (c["mode"][slipping] == -1).all() and (c["mode"][~slipping] == 0).all()
    np.testing.assert_allclose(c["F_x"][slipping], -0.85 * N, rtol=1e-7)
    np.testing.assert_allclose(c["V_x"][slipping], V_break - 0.85 * GRAVITY * (c["t"][slipping] - t_break),
                               rtol=1e-7)


def test_braking_from_rolling_when_initially_slipping(tmp_path):
    # default initial_traction_state (slipping), rolling start, a brake far above the static limit:
    # the wheel slows at once, v_s < 0 from t = 0+, F_x = -mu_k*N and the hub slows at mu_k*g throughout
    data = scenario(tire={"initial_traction_state": "Tire is initially slipping"},
                    input={"torque": "-3000 N*m"}, simulation={"stop_time": "0.3 s"})
    code, _, c = simulate(tmp_path, data)
    assert code == 0
    assert (np.diff(c["V_x"]) < 0).all()
    np.testing.assert_allclose(c["F_x"], -0.7 * 400 * GRAVITY, rtol=1e-7)
    np.testing.assert_allclose(c["V_x"], 10.0 - 0.7 * GRAVITY * c["t"], rtol=1e-7)
    assert (c["mode"] == -1).all()


def test_ignored_parameter_warns_but_exits_0(tmp_path, capsys):
    code, header, _ = simulate(tmp_path, scenario(tire={"k_longitudinal": "200 kN/m"}), name="ignored.toml")
    captured = capsys.readouterr()
    lines = stderr_lines(captured)
    assert code == 0
    assert header is not None
    assert len(lines) == 1
    assert lines[0].startswith("warning: ")
    assert "ignored.toml" in lines[0] and "k_longitudinal" in lines[0] and "ignored" in lines[0]


def test_solver_failure_exits_3(tmp_path, capsys, monkeypatch):
    from tiremodel import runner
    from tiremodel.errors import SolverError

    def failing(scn, **kw):
        raise SolverError("t = 0.1 s: IDAS failed: IDA_CONV_FAIL", 0.1, "IDA_CONV_FAIL")

    monkeypatch.setattr(runner, "simulate", failing)
    path = write(tmp_path, "solver.toml", scenario())
    code = main(["simulate", str(path), "--out", str(tmp_path / "r.csv")])
    lines = stderr_lines(capsys.readouterr())
    assert code == 3
    assert len(lines) == 1 and lines[0].startswith("error: ") and "solver.toml" in lines[0]
    assert "t = 0.1 s" in lines[0]


# -- run ------------------------------------------------------------------------------------
def _passing() -> dict[str, Any]:
    a = 200.0 / (0.3 * 400.0 + 1.2 / 0.3)  # 1.6129 m/s^2
    return dict(scenario(name="passes"), expect={"min_mean_acceleration": f"{a - 0.01} m/s^2",
                                                  "max_mean_acceleration": f"{a + 0.01} m/s^2",
                                                  "final_mode": "traction", "max_abs_slip": 1e-6})


def _failing() -> dict[str, Any]:
    return dict(scenario(name="fails"), expect={"min_mean_acceleration": "3 m/s^2", "final_mode": "traction"})


def test_run_all_pass_exits_0_and_writes_the_report(tmp_path, capsys):
    scn_dir = tmp_path / "scenarios"
    scn_dir.mkdir()
    write(scn_dir, "one.toml", _passing())
    write(scn_dir, "two.toml", dict(_passing(), name="passes too"))
    report = tmp_path / "report"
    code = main(["run", str(scn_dir), "--report", str(report)])
    out = capsys.readouterr().out.splitlines()
    assert code == 0
    lines = [line for line in out if line.startswith(("PASS", "FAIL", "ERROR"))]
    assert len(lines) == 2 and all(line.startswith("PASS") for line in lines)
    assert any("passes (" in line and "one.toml" in line for line in lines)
    assert any("mean_acceleration = 1.6129" in line for line in lines)  # the measured figures
    for stem in ("one", "two"):
        assert (report / f"{stem}.csv").exists()
        assert (report / f"{stem}.events.csv").exists()
        header, cols = read_csv(report / f"{stem}.csv")
        assert header[: len(REQUIRED)] == REQUIRED and len(cols["t"]) == 21
    rows = json.loads((report / "report.json").read_text())
    assert sorted(r["status"] for r in rows) == ["pass", "pass"]


def test_run_with_a_failure_exits_1(tmp_path, capsys):
    good = write(tmp_path, "good.toml", _passing())
    bad = write(tmp_path, "bad.toml", _failing())
    code = main(["run", str(good), str(bad)])
    out = capsys.readouterr().out.splitlines()
    assert code == 1
    verdicts = {line.split()[0] for line in out if line.startswith(("PASS", "FAIL"))}
    assert verdicts == {"PASS", "FAIL"}
    (fail_line,) = [line for line in out if line.startswith("FAIL")]
    assert "fails" in fail_line and "bad.toml" in fail_line
    assert "mean_acceleration = 1.6129" in fail_line and "FAIL" in fail_line[4:]
    assert main(["run", str(good)]) == 0


def test_run_scenario_without_expect_passes(tmp_path, capsys):
    path = write(tmp_path, "plain.toml", scenario())
    assert main(["run", str(path)]) == 0
    assert "no [expect]" in capsys.readouterr().out


def test_run_on_an_empty_directory_is_bad_input(tmp_path, capsys):
    empty = tmp_path / "empty"
    empty.mkdir()
    assert main(["run", str(empty)]) == 2
    lines = stderr_lines(capsys.readouterr())
    assert len(lines) == 1 and lines[0].startswith("error: ") and "empty" in lines[0]


# -- the shipped characterisation scenarios -------------------------------------------------
@pytest.fixture(scope="module")
def characterisation_report(tmp_path_factory):
    report = tmp_path_factory.mktemp("characterisation")
    code = main(["run", str(CHARACTERISATION), "--report", str(report)])
    return code, report


def test_characterisation_scenarios_pass(characterisation_report, capsys):
    code, report = characterisation_report
    assert code == 0
    rows = json.loads((report / "report.json").read_text())
    names = {Path(r["file"]).name for r in rows}
    assert names == {"rig_slip_sweep_table.toml", "coastdown_sae_j2452.toml",
                     "traction_compliance_constant_torque.toml"}
    assert all(r["status"] == "pass" for r in rows), rows
    assert all(r["checks"] and r["checks"] != ["no [expect]"] for r in rows)


def _rig_table(S: np.ndarray) -> np.ndarray:
    return np.interp(np.abs(S), [0, 0.05, 0.1, 0.2, 0.5, 1.0], [0.6, 0.95, 0.9, 0.8, 0.7, 0.65])


def test_characterisation_rig_sweep_force_magnitude(characterisation_report):
    _, report = characterisation_report
    header, c = read_csv(report / "rig_slip_sweep_table.csv")
    assert header[: len(REQUIRED)] == REQUIRED and "u" not in header
    assert len(c["t"]) == 101
    np.testing.assert_allclose(c["V_x"], 10.0)
    np.testing.assert_allclose(c["Omega"], 40.0 - 8.0 * c["t"], rtol=1e-12)
    np.testing.assert_allclose(c["S"], 0.2 * c["t"], atol=1e-12)
    np.testing.assert_allclose(c["N"], 4000.0)
    np.testing.assert_allclose(c["mu_k"], _rig_table(c["S"]), rtol=1e-9)
    np.testing.assert_allclose(np.abs(c["F_x"]), _rig_table(c["S"]) * 4000.0, rtol=1e-7)
    i = int(np.argmax(np.abs(c["F_x"])))
    assert c["t"][i] == pytest.approx(0.25) and abs(c["F_x"][i]) == pytest.approx(3800.0)
    assert (c["mode"] != 0).all()  # a rigid tire on the rig only slips


def test_characterisation_rig_sweep_force_sign(characterisation_report):
    _, report = characterisation_report
    _, c = read_csv(report / "rig_slip_sweep_table.csv")
    braking = c["S"] > 1e-9  # wheel slower than the road: v_s < 0, the road pushes the hub back
    assert braking.sum() == 100
    np.testing.assert_allclose(c["F_x"][braking], -_rig_table(c["S"][braking]) * 4000.0, rtol=1e-7)
    assert (c["mode"][braking] == -1).all()


def test_characterisation_coastdown_rolling_resistance(characterisation_report):
    _, report = characterisation_report
    _, c = read_csv(report / "coastdown_sae_j2452.csv")
    p = 36 * 6894.757293168361
    N = 400 * GRAVITY
    V = c["V_x"]
    F_rr = p**-0.003 * N**0.97 * (0.0084 + 0.00062 * V + 0.00016 * V**2)
    np.testing.assert_allclose(c["F_rr"], F_rr, rtol=1e-6)
    assert c["F_rr"][0] == pytest.approx(250.0257, rel=1e-5)
    assert (c["mode"] == 0).all() and (np.diff(V) < 0).all()
    assert V[-1] == pytest.approx(11.88167, abs=2e-4)  # scipy solve_ivp of (m + J/r^2) dV/dt = -F_rr(V)


def test_characterisation_compliance_steady_state(characterisation_report):
    _, report = characterisation_report
    header, c = read_csv(report / "traction_compliance_constant_torque.csv")
    assert "u" in header and "Omega_t" not in header
    a = 500.0 / (0.3 * 400.0 + 1.2 / 0.3)
    late = c["t"] > 0.5
    np.testing.assert_allclose(c["F_x"][late], 400.0 * a, rtol=1e-5)
    np.testing.assert_allclose(c["u"][late], 400.0 * a / 1e6, rtol=1e-5)
    np.testing.assert_allclose(c["Omega"][late], c["V_x"][late] / 0.3, rtol=1e-6)
    assert c["u"][0] == 0.0
    assert c["F_x"].max() < 0.9 * 400 * GRAVITY  # never near breakaway
    assert (c["mode"] == 0).all()


# -- the real entry point ------------------------------------------------------------------
def _run_module(*args: str, cwd: Path) -> subprocess.CompletedProcess[str]:
    return subprocess.run([sys.executable, "-m", "tiremodel", *args], capture_output=True, text=True, cwd=cwd,
                          timeout=120)


def test_module_entry_point_simulates(tmp_path):
    write(tmp_path, "ok.toml", scenario())
    proc = _run_module("simulate", "ok.toml", "--out", "result.csv", "--events", "events.csv", cwd=tmp_path)
    assert proc.returncode == 0, proc.stderr
    assert proc.stderr == ""  # not even CasADi's "Event support is experimental"
    assert "21 rows" in proc.stdout
    header, cols = read_csv(tmp_path / "result.csv")
    assert header[: len(REQUIRED)] == REQUIRED and len(cols["t"]) == 21
    assert (tmp_path / "events.csv").exists()


def test_module_entry_point_bad_input_one_line_no_traceback(tmp_path):
    write(tmp_path, "bad.toml", scenario(tire={"tire_radius": "0.3 psi"}))
    proc = _run_module("simulate", "bad.toml", "--out", "result.csv", cwd=tmp_path)
    assert proc.returncode == 2
    lines = proc.stderr.splitlines()
    assert len(lines) == 1, proc.stderr
    assert lines[0].startswith("error: bad.toml: tire.tire_radius")
    assert "Traceback" not in proc.stderr
    assert proc.stdout == ""


_PROBE = """import sys
from scenarios.cli import main
code = main(["simulate", sys.argv[1], "--out", sys.argv[2]])
print(code, *sorted(name for name in ("pint", "numpy", "casadi", "mpc.closed_loop", "mpc.braking", "mpc.traction")
                    if name in sys.modules))
"""


def _probe(path: Path, cache: Path) -> subprocess.CompletedProcess[str]:
    """Run ``tiremodel simulate`` on ``path`` in a fresh process with its own cache; it prints its exit code and
    which of pint, NumPy, CasADi and the controllers it loaded."""
    env = dict(os.environ, XDG_CACHE_HOME=str(cache))
    return subprocess.run([sys.executable, "-c", _PROBE, str(path), str(path.with_suffix(".csv"))], env=env,
                          capture_output=True, text=True, cwd=path.parent)


@pytest.fixture(scope="module")
def wrong_unit_files(tmp_path_factory) -> tuple[dict[str, Path], Path, dict[str, subprocess.CompletedProcess[str]]]:
    """The WRONG_UNITS cases as files, each run once in a fresh cache (so pint has seen their units)."""
    folder, cache = tmp_path_factory.mktemp("wrong_units"), tmp_path_factory.mktemp("cache")
    files = {case: write(folder, f"{case}.toml", data) for case, data, _ in WRONG_UNITS}
    return files, cache, {case: _probe(path, cache) for case, path in files.items()}


@pytest.mark.parametrize("case", [case for case, _, _ in WRONG_UNITS])
def test_a_wrong_unit_seen_before_loads_neither_pint_numpy_nor_casadi(wrong_unit_files, case):
    files, cache, first_runs = wrong_unit_files
    first, again = first_runs[case], _probe(files[case], cache)
    assert first.stdout.split()[0] == "2" and first.stderr.startswith("error: ")
    assert again.stdout.split() == ["2"], again.stdout  # nothing loaded but the scenario layer and the memo
    assert again.stderr == first.stderr and len(again.stderr.splitlines()) == 1


def test_the_first_wrong_unit_asks_pint_and_the_memo_remembers(tmp_path):
    path = write(tmp_path, "bad.toml", scenario(initial={"speed": "20 kg"}))
    first, again = _probe(path, tmp_path / "cache"), _probe(path, tmp_path / "cache")
    assert first.stdout.split() == ["2", "numpy", "pint"]  # pint (which loads NumPy), not CasADi nor mpc
    assert again.stdout.split() == ["2"]
    assert first.stderr == again.stderr == f"error: {path}: initial.speed: '20 kg' has unit \"kg\" (a mass), " \
                                            "expected a velocity such as \"m/s\"\n"
    assert any((tmp_path / "cache" / "tiremodel").glob("pint-*.verdicts"))


def test_module_entry_point_debug_shows_the_traceback(tmp_path):
    write(tmp_path, "bad.toml", scenario(tire={"tire_radius": "0.3 psi"}))
    proc = _run_module("simulate", "bad.toml", "--out", "result.csv", "--debug", cwd=tmp_path)
    assert proc.returncode == 2
    assert "Traceback" in proc.stderr
    assert proc.stderr.splitlines()[-1].startswith("error: bad.toml: tire.tire_radius")


def test_top_level_debug_flag_shows_the_traceback(tmp_path, capsys):
    path = write(tmp_path, "bad.toml", scenario(tire={"tire_radius": "0.3 psi"}))
    assert main(["--debug", "simulate", str(path), "--out", str(tmp_path / "r.csv")]) == 2
    assert "Traceback" in capsys.readouterr().err


def test_a_run_prints_no_solver_chatter(tmp_path, capsys):
    # onto ice: the road's friction falls over a millimetre, where a stretch's start from consistent derivatives
    # (IDACalcIC) fails and is retried from zero ones; CasADi prints the failure through sys.stderr
    src = Path(__file__).resolve().parents[1] / "scenarios" / "traction" / "onto_ice_mpc_high.toml"
    assert main(["simulate", str(src), "--out", str(tmp_path / "r.csv")]) == 0
    err = capsys.readouterr().err
    assert "linesearch" not in err and "IDA" not in err, err
