"""Tests of scenarios.format: scenario data (as read from TOML) to a typed Scenario in SI units.

The interface is scenario-format.md ("Values and units", "Sections"); the
parameter rules are tire-model.md, section 1. Every test calls
``parse_scenario(dict, "f.toml")`` directly: no files, no simulation.
"""

from __future__ import annotations

import copy
import math
from typing import Any

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from tiremodel.errors import ScenarioError
from tiremodel.options import (
    FrictionModel,
    InitialTractionState,
    RollingResistanceModel,
    SlipParameterization,
)
from tiremodel.plants import GRAVITY
from tiremodel.profiles import Basis, ProfileInterpolation
from scenarios.format import parse_scenario, with_override

PSI = 6894.757293168361  # Pa
FILE = "f.toml"

from scenario_data import merged  # noqa: E402

BASE: dict[str, Any] = {
    "tire": {"tire_radius": "0.3 m"},
    "vehicle": {"mass": "400 kg", "wheel_inertia": "1.2 kg*m^2"},
    "initial": {"speed": "10 m/s"},
    "simulation": {"stop_time": "1 s", "output_step": "10 ms"},
}


def scenario(**sections: Any) -> dict[str, Any]:
    """BASE with the given sections' keys merged in (a value of None deletes the key)."""
    return merged(BASE, **sections)


def parse(**sections: dict[str, Any]):
    return parse_scenario(scenario(**sections), FILE)


def rejects(data: dict[str, Any], key: str) -> ScenarioError:
    """parse_scenario must raise a one-line ScenarioError naming FILE and ``key``."""
    with pytest.raises(ScenarioError) as info:
        parse_scenario(data, FILE)
    err = info.value
    text = str(err)
    assert "\n" not in text
    assert text.startswith(f"{FILE}: ")
    assert key in text
    assert err.file == FILE
    assert err.key is not None and err.key.startswith(key)
    return err


# -- the base case -----------------------------------------------------------------------------
def test_base_scenario_is_a_quarter_car_in_si():
    scn = parse_scenario(scenario(), FILE)
    assert not scn.is_rig
    assert scn.file == FILE
    assert scn.name == "f"  # the file's stem when there is no name
    assert scn.tire.tire_radius == 0.3
    assert scn.vehicle.mass == 400.0
    assert scn.vehicle.wheel_inertia == 1.2
    assert scn.stop_time == 1.0
    assert scn.output_step == pytest.approx(0.01, rel=1e-15)
    assert scn.initial.speed == 10.0
    assert scn.initial.wheel_speed is None  # "auto" by default
    assert scn.inputs["T"].value(0.0) == 0.0  # no torque: zero demand
    assert not scn.stop_when_stopped
    assert scn.controller_type == "none"
    assert scn.warnings == ()


def test_name_is_read():
    data = scenario()
    data["name"] = "a launch"
    assert parse_scenario(data, FILE).name == "a launch"


# -- values with units ----------------------------------------------------------------------
@pytest.mark.parametrize(
    ("section", "key", "raw", "attribute", "expected"),
    [
        ("tire", "tire_radius", "11.8 in", ("tire", "tire_radius"), 11.8 * 0.0254),
        ("tire", "tire_radius", "310 mm", ("tire", "tire_radius"), 0.31),
        ("tire", "tire_radius", 0.31, ("tire", "tire_radius"), 0.31),  # a bare number is SI
        ("vehicle", "mass", "0.4 t", ("vehicle", "mass"), 400.0),
        ("vehicle", "mass", "400000 g", ("vehicle", "mass"), 400.0),
        ("vehicle", "mass", "881.849 lb", ("vehicle", "mass"), 881.849 * 0.45359237),
        ("vehicle", "wheel_inertia", "12000 kg*cm^2", ("vehicle", "wheel_inertia"), 1.2),
        ("vehicle", "grade", "2 %", ("vehicle", "grade"), 0.02),
        ("vehicle", "grade", -0.05, ("vehicle", "grade"), -0.05),
        ("vehicle", "drag_area", "0.6 m^2", ("vehicle", "drag_area"), 0.6),
        ("vehicle", "air_density", "1.25 kg/m^3", ("vehicle", "air_density"), 1.25),
        ("initial", "speed", "90 km/h", ("initial", "speed"), 25.0),
        ("initial", "speed", "36 km/h", ("initial", "speed"), 10.0),
        ("initial", "wheel_speed", "3000 rpm", ("initial", "wheel_speed"), 100.0 * math.pi),
        ("initial", "wheel_speed", "0 rad/s", ("initial", "wheel_speed"), 0.0),
        ("initial", "wheel_speed", "180 deg/s", ("initial", "wheel_speed"), math.pi),
        ("simulation", "stop_time", "1500 ms", ("stop_time",), 1.5),
        ("simulation", "output_step", "1 ms", ("output_step",), 1e-3),
    ],
)
def test_values_with_units_are_converted_to_si(section, key, raw, attribute, expected):
    scn = parse(**{section: {key: raw}})
    obj = scn
    for part in attribute:
        obj = getattr(obj, part)
    assert obj == pytest.approx(expected, rel=1e-12, abs=1e-15)


def test_pressure_in_psi():
    scn = parse(tire={"enable_resistance": True, "rolling_resistance_parameterization": "sae", "p_tire": "36 psi"})
    assert scn.tire.p_tire == pytest.approx(36 * PSI, rel=1e-12)
    assert scn.warnings == ()


def test_torque_value_with_unit_is_a_constant_profile():
    scn = parse(input={"torque": "1200 N*m"})
    prof = scn.inputs["T"]
    assert prof.is_constant
    assert prof.basis is Basis.TIME
    assert [float(v) for v in prof.value([0.0, 0.5, 100.0])] == [1200.0] * 3


def test_torque_in_other_units():
    assert parse(input={"torque": "1.2 kN*m"}).inputs["T"].value(0.0) == pytest.approx(1200.0)
    assert parse(input={"torque": "-885.075 lbf*ft"}).inputs["T"].value(0.0) == pytest.approx(-1200.0, rel=1e-5)


def test_quantity_of_the_wrong_dimension_names_the_key():
    err = rejects(scenario(tire={"tire_radius": "0.3 psi"}), "tire.tire_radius")
    assert "psi" in str(err)
    rejects(scenario(vehicle={"wheel_inertia": "5 kg"}), "vehicle.wheel_inertia")
    rejects(scenario(vehicle={"grade": "2 m"}), "vehicle.grade")
    rejects(scenario(initial={"speed": "10 rad/s"}), "initial.speed")
    rejects(scenario(initial={"wheel_speed": "10 m/s"}), "initial.wheel_speed")
    # pint's Hz has no angle: not an angular velocity
    rejects(scenario(initial={"wheel_speed": "1 Hz"}), "initial.wheel_speed")
    rejects(scenario(input={"torque": "1200 N"}), "input.torque")
    rejects(scenario(simulation={"stop_time": "3 m"}), "simulation.stop_time")


@pytest.mark.parametrize("raw", ["-400 kg", 0, "0 kg", "nan kg", "inf kg"])
def test_mass_must_be_positive_and_finite(raw):
    rejects(scenario(vehicle={"mass": raw}), "vehicle.mass")


def test_missing_required_keys():
    rejects(scenario(vehicle={"wheel_inertia": None}), "vehicle.wheel_inertia")
    rejects(scenario(vehicle={"mass": None}), "vehicle.mass")
    rejects(scenario(simulation={"stop_time": None}), "simulation.stop_time")
    data = scenario()
    del data["vehicle"]
    rejects(data, "vehicle")


# -- profiles -------------------------------------------------------------------------------
def test_profile_over_time_with_unit_linear():
    scn = parse(input={"torque": {"t": [0, 0.5, 3.0], "value": [0, 1.2, 1.2], "unit": "kN*m",
                                  "interpolation": "linear"}})
    prof = scn.inputs["T"]
    assert prof.basis is Basis.TIME
    assert prof.interpolation is ProfileInterpolation.LINEAR
    assert prof.breakpoints == (0.0, 0.5, 3.0)
    assert prof.values == pytest.approx((0.0, 1200.0, 1200.0))
    assert [float(v) for v in prof.value([-1.0, 0.25, 1.0, 10.0])] == pytest.approx([0.0, 600.0, 1200.0, 1200.0])


def test_profile_default_interpolation_is_linear():
    prof = parse(input={"torque": {"t": [0, 1], "value": [0, 100]}}).inputs["T"]
    assert prof.interpolation is ProfileInterpolation.LINEAR
    assert float(prof.value(0.5)) == pytest.approx(50.0)


def test_profile_previous_holds_values():
    prof = parse(input={"torque": {"t": [0, 0.5, 1.0], "value": [10, 20, 30], "interpolation": "previous"}}).inputs["T"]
    assert prof.interpolation is ProfileInterpolation.PREVIOUS
    assert [float(v) for v in prof.value([0.0, 0.49, 0.5, 0.99, 1.0, 5.0])] == [10, 10, 20, 20, 30, 30]


def test_profile_interpolation_is_case_insensitive():
    prof = parse(input={"torque": {"t": [0, 1], "value": [0, 1], "interpolation": "Previous"}}).inputs["T"]
    assert prof.interpolation is ProfileInterpolation.PREVIOUS


def test_profile_breakpoints_with_units():
    prof = parse(input={"torque": {"t": "[0, 500] ms", "value": ["0 N*m", "1.2 kN*m"]}}).inputs["T"]
    assert prof.breakpoints == pytest.approx((0.0, 0.5))
    assert prof.values == pytest.approx((0.0, 1200.0))


def test_profile_speed_in_kmh_on_the_rig():
    data = {
        "tire": {"tire_radius": "0.25 m", "friction_model": "table"},
        "rig": {"speed": {"t": [0, 1], "value": [36, 72], "unit": "km/h"},
                "wheel_speed": {"t": [0, 1], "value": [382.0, 764.0], "unit": "rpm"},
                "normal_force": "4 kN"},
        "simulation": {"stop_time": "1 s"},
    }
    scn = parse_scenario(data, FILE)
    assert scn.is_rig and scn.vehicle is None
    assert scn.inputs["V_x"].values == pytest.approx((10.0, 20.0))
    assert scn.inputs["Omega"].values == pytest.approx((382.0 * math.pi / 30, 764.0 * math.pi / 30))
    assert scn.inputs["N"].value(0.0) == 4000.0
    assert "T" not in scn.inputs


def test_mu_profiles_over_distance_for_the_physical_signal_model():
    scn = parse(
        tire={"friction_model": "Physical signal friction coefficients"},
        input={"mu_static": {"x": [0, 50, 50.001], "value": [0.9, 0.9, 0.3]},
               "mu_kinetic": {"x": ["0 m", "50 m", "50.001 m"], "value": [0.7, 0.7, 0.2]}},
    )
    assert scn.tire.friction_model is FrictionModel.SIGNAL
    mu_s, mu_k = scn.inputs["mu_s"], scn.inputs["mu_k"]
    assert mu_s.basis is Basis.DISTANCE and mu_k.basis is Basis.DISTANCE
    assert mu_s.breakpoints == (0.0, 50.0, 50.001)
    assert mu_k.values == (0.7, 0.7, 0.2)
    assert set(scn.distance_profiles) == {"mu_s", "mu_k"}
    assert scn.warnings == ()


def test_mu_over_distance_in_feet():
    scn = parse(tire={"friction_model": "signal"},
                input={"mu_static": {"x": "[0, 100] ft", "value": [0.9, 0.5]}, "mu_kinetic": 0.4})
    assert scn.inputs["mu_s"].breakpoints == pytest.approx((0.0, 30.48))
    assert scn.inputs["mu_k"].basis is Basis.TIME and scn.inputs["mu_k"].is_constant
    assert set(scn.distance_profiles) == {"mu_s"}


def test_mu_over_time_for_the_physical_signal_model():
    scn = parse(tire={"friction_model": "signal"},
                input={"mu_static": {"t": [0, 1], "value": [0.9, 0.3], "interpolation": "previous"},
                       "mu_kinetic": "20 %"})
    assert scn.inputs["mu_s"].basis is Basis.TIME
    assert scn.inputs["mu_k"].value(0.0) == pytest.approx(0.2)
    assert scn.distance_profiles == {}


def test_mu_inputs_without_the_signal_model_are_ignored_with_a_warning():
    scn = parse(input={"mu_static": 0.5, "mu_kinetic": 0.4})
    assert len(scn.warnings) == 2
    assert all(w.startswith(f"{FILE}: input.mu_") and "ignored" in w for w in scn.warnings)


@pytest.mark.parametrize("missing", ["mu_static", "mu_kinetic"])
def test_signal_model_needs_both_coefficients(missing):
    inputs = {"mu_static": 0.9, "mu_kinetic": 0.7}
    del inputs[missing]
    rejects(scenario(tire={"friction_model": "signal"}, input=inputs), f"input.{missing}")


@pytest.mark.parametrize(
    ("profile", "key"),
    [
        ({"t": [0, 1], "value": [0, 1, 2]}, "input.torque"),  # lengths differ
        ({"t": [0, 1, 0.5], "value": [0, 1, 2]}, "input.torque.t"),  # decreasing
        ({"t": [0, 1], "value": [0, 1], "interpolation": "cubic"}, "input.torque.interpolation"),
        ({"x": [0, 1], "value": [0, 1]}, "input.torque"),  # torque over distance
        ({"t": [0, 1], "x": [0, 1], "value": [0, 1]}, "input.torque"),  # both bases
        ({"value": [0, 1]}, "input.torque"),  # no breakpoints
        ({"t": [0, 1]}, "input.torque.value"),
        ({"t": [0, 1], "value": [0, 1], "unit": "kg"}, "input.torque.value"),
        ({"t": [0, 1], "value": [0, 1], "units": "N*m"}, "input.torque.units"),
        ({"t": [], "value": []}, "input.torque"),
        ({"t": ["0 m", "1 m"], "value": [0, 1]}, "input.torque.t"),
    ],
)
def test_bad_profiles_name_the_key(profile, key):
    rejects(scenario(input={"torque": profile}), key)


def test_decreasing_distance_profile_is_rejected():
    data = scenario(tire={"friction_model": "signal"},
                    input={"mu_static": {"x": [0, 50, 40], "value": [0.9, 0.9, 0.3]}, "mu_kinetic": 0.2})
    rejects(data, "input.mu_static.x")


def test_repeated_breakpoint_is_a_step():
    prof = parse(input={"torque": {"t": [0, 1, 1, 2], "value": [0, 0, 100, 100]}}).inputs["T"]
    assert prof.steps() == (1.0,)


# -- "auto" ---------------------------------------------------------------------------------
@pytest.mark.parametrize("grade", [0, "2 %", "-5 %", 0.3, "100 %"])
def test_auto_normal_force_is_m_g_cos_atan_grade(grade):
    scn = parse(vehicle={"grade": grade, "normal_force": "auto"})
    g = scn.vehicle.grade
    expected = 400.0 * GRAVITY * math.cos(math.atan(g))
    assert scn.inputs["N"].is_constant
    assert float(scn.inputs["N"].value(0.0)) == pytest.approx(expected, rel=1e-14)


def test_auto_normal_force_is_the_default_and_case_insensitive():
    a = parse(vehicle={"grade": "2 %"})
    b = parse(vehicle={"grade": "2 %", "normal_force": " AUTO "})
    expected = 400.0 * GRAVITY / math.sqrt(1 + 0.02**2)
    assert float(a.inputs["N"].value(0)) == pytest.approx(expected, rel=1e-14)
    assert float(b.inputs["N"].value(0)) == pytest.approx(expected, rel=1e-14)


def test_normal_force_as_value_and_profile():
    assert float(parse(vehicle={"normal_force": "4 kN"}).inputs["N"].value(0)) == 4000.0
    assert float(parse(vehicle={"normal_force": "899.24 lbf"}).inputs["N"].value(0)) == pytest.approx(4000.0, rel=1e-5)
    prof = parse(vehicle={"normal_force": {"t": [0, 1], "value": [4, 2], "unit": "kN"}}).inputs["N"]
    assert prof.values == (4000.0, 2000.0)


@pytest.mark.parametrize("raw", ["auto", "Auto", " auto "])
def test_auto_wheel_speed(raw):
    scn = parse(initial={"speed": "36 km/h", "wheel_speed": raw})
    assert scn.initial.speed == pytest.approx(10.0)
    assert scn.initial.wheel_speed is None  # the simulator takes speed / tire_radius


def test_auto_wheel_speed_starts_rolling():
    from tiremodel.runner import build_simulator

    scn = parse(initial={"speed": "36 km/h", "wheel_speed": "auto"}, tire={"tire_radius": "0.25 m"})
    sim = build_simulator(scn)
    X0 = sim._x0(scn.initial, scn.inputs)
    names = sim.model.state_names
    assert X0[names.index("V_x")] == pytest.approx(10.0)
    assert X0[names.index("Omega")] == pytest.approx(40.0)


def test_bad_auto_spelling_is_rejected():
    rejects(scenario(vehicle={"normal_force": "automatic"}), "vehicle.normal_force")
    rejects(scenario(initial={"wheel_speed": "autp"}), "initial.wheel_speed")


# -- option strings and aliases -------------------------------------------------------------
@pytest.mark.parametrize(
    ("key", "raw", "attr", "member"),
    [
        ("friction_model", "Table lookup kinetic friction coefficient", "friction_model", FrictionModel.TABLE),
        ("friction_model", "table lookup KINETIC friction coefficient", "friction_model", FrictionModel.TABLE),
        ("friction_model", "table", "friction_model", FrictionModel.TABLE),
        ("friction_model", "fixed", "friction_model", FrictionModel.FIXED),
        ("friction_model", "Physical signal friction coefficients", "friction_model", FrictionModel.SIGNAL),
        ("initial_traction_state", "Tire is initially in traction", "initial_traction_state",
         InitialTractionState.TRACTION),
        ("initial_traction_state", "traction", "initial_traction_state", InitialTractionState.TRACTION),
        ("initial_traction_state", "slipping", "initial_traction_state", InitialTractionState.SLIPPING),
        ("slip_friction_parameterization", "absolute", "slip_friction_parameterization",
         SlipParameterization.ABSOLUTE),
    ],
)
def test_option_strings_and_aliases(key, raw, attr, member):
    tire: dict[str, Any] = {key: raw}
    inputs: dict[str, Any] = {}
    if member is FrictionModel.SIGNAL:
        inputs = {"mu_static": 0.9, "mu_kinetic": 0.7}
    scn = parse(tire=tire, input=inputs)
    assert getattr(scn.tire, attr) is member


@pytest.mark.parametrize("raw", ["Pressure and velocity dependent (SAE J2452)", "sae", "SAE J2452"])
def test_rolling_resistance_aliases(raw):
    scn = parse(tire={"enable_resistance": True, "rolling_resistance_parameterization": raw})
    assert scn.tire.rolling_resistance_parameterization is RollingResistanceModel.SAE_J2452


def test_unknown_option_names_the_key_and_lists_the_options():
    err = rejects(scenario(tire={"friction_model": "magic"}), "tire.friction_model")
    assert "Table lookup kinetic friction coefficient" in str(err)


# -- tire rules and ignored parameters ------------------------------------------------------
@pytest.mark.parametrize(("mu_s", "mu_k"), [(0.7, 0.7), (0.5, 0.6)])
def test_static_must_exceed_kinetic(mu_s, mu_k):
    rejects(scenario(tire={"static_friction_coefficient": mu_s, "kinetic_friction_coefficient": mu_k}),
            "tire.static_friction_coefficient")


def test_static_must_exceed_the_table():
    rejects(scenario(tire={"friction_model": "table", "static_friction_coefficient": 0.85}),
            "tire.static_friction_coefficient")


def test_inertia_needs_compliance():
    rejects(scenario(tire={"enable_inertia": True}), "tire.enable_inertia")
    scn = parse(tire={"enable_inertia": True, "enable_compliance": True, "I_tire": "0.5 kg*m^2"})
    assert scn.tire.enable_inertia and scn.tire.I_tire == 0.5


def test_unknown_tire_parameter_suggests_a_name():
    err = rejects(scenario(tire={"tire_radus": "0.3 m"}), "tire.tire_radus")
    assert "tire_radius" in str(err)


def test_ignored_parameter_is_a_warning_naming_file_and_key():
    scn = parse(tire={"k_longitudinal": "200 kN/m"})
    assert len(scn.warnings) == 1
    (note,) = scn.warnings
    assert note.startswith(f"{FILE}: tire.k_longitudinal")
    assert "ignored" in note and "enable_compliance" in note


# -- sections and keys ----------------------------------------------------------------------
def test_unknown_top_level_section():
    data = scenario()
    data["bogus"] = {"a": 1}
    rejects(data, "bogus")


def test_unknown_vehicle_key_suggests_a_name():
    data = scenario()
    data["vehicle"]["mas"] = "400 kg"
    err = rejects(data, "vehicle.mas")
    assert "did you mean 'mass'" in str(err)


def test_section_that_is_not_a_table():
    data = scenario()
    data["initial"] = 5
    rejects(data, "initial")


def test_rig_and_vehicle_together_are_rejected():
    data = scenario()
    data["rig"] = {"speed": 10, "wheel_speed": 33, "normal_force": 4000}
    rejects(data, "rig")


def test_rig_needs_its_three_inputs_and_no_initial_or_torque():
    rig = {"speed": 10, "wheel_speed": 33, "normal_force": 4000}
    base = {"rig": rig, "simulation": {"stop_time": 1}}
    assert parse_scenario(base, FILE).is_rig
    for key in rig:
        data = copy.deepcopy(base)
        del data["rig"][key]
        rejects(data, f"rig.{key}")
    rejects(dict(base, initial={"speed": 10}), "initial")
    rejects(dict(base, input={"torque": 10}), "input.torque")
    rejects({"rig": rig, "simulation": {"stop_time": 1, "stop_when": "stopped"}}, "simulation.stop_when")


def test_stop_when():
    assert parse(simulation={"stop_when": "stopped"}).stop_when_stopped
    rejects(scenario(simulation={"stop_when": "halted"}), "simulation.stop_when")


def test_output_step_longer_than_stop_time():
    rejects(scenario(simulation={"output_step": "2 s"}), "simulation.output_step")


def test_expect_is_kept_raw_for_the_checker():
    scn = parse(expect={"max_abs_slip": 0.05, "final_mode": "traction"})
    assert scn.expect == {"max_abs_slip": 0.05, "final_mode": "traction"}


def test_with_override_sets_a_key():
    data = with_override(scenario(), "vehicle.mass", "0.5 t")
    assert parse_scenario(data, FILE).vehicle.mass == pytest.approx(500.0)
    with pytest.raises(ScenarioError):
        with_override(scenario(), "vehicle", 1)


# -- a property -----------------------------------------------------------------------------
MASS_UNITS = {"kg": 1.0, "g": 1e-3, "t": 1e3, "mg": 1e-6}


@settings(max_examples=60, deadline=None)
@given(mass_kg=st.floats(min_value=1e-3, max_value=1e6, allow_nan=False, allow_infinity=False),
       unit=st.sampled_from(sorted(MASS_UNITS)))
def test_any_positive_mass_in_any_mass_unit_parses_to_the_same_si_value(mass_kg, unit):
    magnitude = mass_kg / MASS_UNITS[unit]
    scn = parse_scenario(scenario(vehicle={"mass": f"{magnitude!r} {unit}"}), FILE)
    assert scn.vehicle.mass == pytest.approx(mass_kg, rel=1e-12)
    assert float(scn.inputs["N"].value(0.0)) == pytest.approx(mass_kg * GRAVITY, rel=1e-12)
