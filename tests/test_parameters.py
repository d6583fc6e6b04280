"""Tests of tiremodel.parameters: TireParameters, its rules and its ignored parameters."""

from __future__ import annotations

import dataclasses
import math
import pickle
import warnings
from typing import Any

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from tiremodel.errors import ParameterError
from tiremodel.options import (
    Extrapolation,
    FrictionModel,
    InitialTractionState,
    Interpolation,
    RollingResistanceModel,
    SlipParameterization,
)
from tiremodel.parameters import IgnoredParameterWarning, TireParameters

TABLE = {"friction_model": "Table lookup kinetic friction coefficient"}
COMPLIANCE = {"enable_compliance": True}
INERTIA = {"enable_compliance": True, "enable_inertia": True}
SAE = {
    "enable_resistance": True,
    "rolling_resistance_parameterization": "Pressure and velocity dependent (SAE J2452)",
}
NAMES = [f.name for f in dataclasses.fields(TireParameters)]


def build(**mapping: Any) -> TireParameters:
    """from_mapping with the ignored-parameter warnings turned into errors."""
    with warnings.catch_warnings():
        warnings.simplefilter("error", IgnoredParameterWarning)
        return TireParameters.from_mapping(mapping)


# The default column of tire-model.md, section 1, written out.
@pytest.mark.parametrize(
    ("name", "default"),
    [
        ("tire_radius", 0.3),
        ("slip_friction_parameterization", SlipParameterization.RELATIVE),
        ("friction_model", FrictionModel.FIXED),
        ("static_friction_coefficient", 0.9),
        ("kinetic_friction_coefficient", 0.7),
        ("slip_vector", (0.0, 0.02, 0.06, 0.15, 0.6, 1.0)),
        ("kinetic_friction_coefficient_vector", (0.89, 0.88, 0.8, 0.75, 0.7, 0.7)),
        ("friction_interpolation_type", Interpolation.LINEAR),
        ("friction_extrapolation_type", Extrapolation.LINEAR),
        ("enable_compliance", False),
        ("enable_inertia", False),
        ("k_longitudinal", 1e6),
        ("C_longitudinal", 1000.0),
        ("I_tire", 1.0),
        ("w_start", None),
        ("enable_resistance", False),
        ("rolling_resistance_parameterization", RollingResistanceModel.CONSTANT),
        ("const_rolling_resistance_coefficient", 0.015),
        ("v_threshold", 0.001),
        ("p_tire", 250000.0),
        ("alpha", -0.003),
        ("beta", 0.97),
        ("coefficient_a", 0.0084),
        ("coefficient_b", 0.00062),
        ("coefficient_c", 0.00016),
        ("v_traction_threshold", 0.01),
        ("F_vertical_threshold", 10.0),
        ("initial_traction_state", InitialTractionState.SLIPPING),
    ],
)
def test_default_is_the_spec_table(name: str, default: object) -> None:
    assert getattr(TireParameters(), name) == default
    assert name in NAMES


def test_every_field_has_a_default_checked_above() -> None:
    assert len(NAMES) == 28


def test_empty_mapping_gives_the_defaults() -> None:
    assert build() == TireParameters()


@pytest.mark.parametrize(
    ("mapping", "name", "expected"),
    [
        ({"tire_radius": "13 in"}, "tire_radius", 0.3302),
        ({"tire_radius": 0.31}, "tire_radius", 0.31),
        ({"tire_radius": 1}, "tire_radius", 1.0),
        ({**SAE, "p_tire": "32 psi"}, "p_tire", 220632.2333814),
        ({**SAE, "p_tire": "2.5 bar"}, "p_tire", 250000.0),
        ({**COMPLIANCE, "k_longitudinal": "2 kN/m"}, "k_longitudinal", 2000.0),
        ({**COMPLIANCE, "C_longitudinal": "1 kN*s/m"}, "C_longitudinal", 1000.0),
        ({**INERTIA, "I_tire": "1000 kg*cm^2"}, "I_tire", 0.1),
        ({**INERTIA, "w_start": "3000 rpm"}, "w_start", 100 * math.pi),
        ({"enable_resistance": True, "v_threshold": "3.6 km/h"}, "v_threshold", 1.0),
        ({**SAE, "coefficient_b": "1 s/ft"}, "coefficient_b", 1 / 0.3048),
        ({**SAE, "coefficient_c": "1 (s/ft)^2"}, "coefficient_c", 1 / 0.3048**2),
        ({"v_traction_threshold": "1 cm/s"}, "v_traction_threshold", 0.01),
        ({"F_vertical_threshold": "1 kN"}, "F_vertical_threshold", 1000.0),
        ({"kinetic_friction_coefficient": "50 %"}, "kinetic_friction_coefficient", 0.5),
    ],
)
def test_from_mapping_converts_to_si(mapping: dict[str, Any], name: str, expected: float) -> None:
    value = getattr(build(**mapping), name)
    assert type(value) is float
    assert value == pytest.approx(expected, rel=1e-9)


@pytest.mark.parametrize(
    ("mapping", "expected"),
    [
        ({**TABLE, "slip_friction_parameterization": "Absolute", "slip_vector": "[0, 60, 120] rpm"},
         (0.0, 2 * math.pi, 4 * math.pi)),
        ({**TABLE, "slip_friction_parameterization": "Absolute", "slip_vector": [0, "1 rps", 7]},
         (0.0, 2 * math.pi, 7.0)),
        ({**TABLE, "slip_vector": "[0, 5, 10] %"}, (0.0, 0.05, 0.1)),
        ({**TABLE, "slip_vector": {"value": [0, 50, 100], "unit": "%"}}, (0.0, 0.5, 1.0)),
        ({**TABLE, "slip_vector": [-1, 0, 1]}, (-1.0, 0.0, 1.0)),
    ],
)
def test_slip_vector_kind_follows_the_parameterization(
    mapping: dict[str, Any], expected: tuple[float, ...]
) -> None:
    n = len(expected)
    params = build(**mapping, kinetic_friction_coefficient_vector=[0.8] * n)
    assert params.slip_vector == pytest.approx(expected)
    assert type(params.slip_vector) is tuple


@pytest.mark.parametrize(
    ("mapping", "name", "match"),
    [
        ({"tire_radius": "0.3 psi"}, "tire_radius", r'has unit "psi" \(a pressure\), expected a length'),
        ({"tire_radius": -0.3}, "tire_radius", r"tire_radius = -0.3: must be > 0"),
        ({"tire_radius": "-1 in"}, "tire_radius", r"tire_radius = '-1 in': must be > 0"),
        ({"tire_radius": 0}, "tire_radius", r"must be > 0"),
        ({"tire_radius": True}, "tire_radius", r"is not a number"),
        ({"tire_radius": [0.3]}, "tire_radius", r"is not a number"),
        ({"tire_radius": float("nan")}, "tire_radius", r"is not finite"),
        ({"w_start": "1 Hz"}, "w_start", r"a frequency"),
        ({"static_friction_coefficient": 0.7}, "static_friction_coefficient",
         r"must be > kinetic_friction_coefficient \(0.7\)"),
        ({"static_friction_coefficient": 0.5, "kinetic_friction_coefficient": 0.6},
         "static_friction_coefficient", r"must be > kinetic_friction_coefficient"),
        ({**TABLE, "static_friction_coefficient": 0.89}, "static_friction_coefficient",
         r"must be > the largest element of kinetic_friction_coefficient_vector \(0.89\)"),
        ({"kinetic_friction_coefficient": 0}, "kinetic_friction_coefficient", r"must be > 0"),
        ({**TABLE, "slip_vector": [0, 0.1, 0.1, 0.2, 0.3, 0.4]}, "slip_vector",
         r"must be strictly increasing \(element 2 = 0.1 is not above element 1 = 0.1\)"),
        ({**TABLE, "slip_vector": [0, 0.2, 0.1, 0.3, 0.4, 0.5]}, "slip_vector", r"strictly increasing"),
        ({**TABLE, "slip_vector": [0], "kinetic_friction_coefficient_vector": [0.8]}, "slip_vector",
         r"at least 2 points, has 1"),
        ({**TABLE, "slip_vector": [], "kinetic_friction_coefficient_vector": []}, "slip_vector",
         r"at least 2 points, has 0"),
        ({**TABLE, "slip_vector": [0, 0.5, 1]}, "kinetic_friction_coefficient_vector",
         r"must have as many elements as slip_vector \(3\), has 6"),
        ({**TABLE, "kinetic_friction_coefficient_vector": [0.8, 0.7]}, "kinetic_friction_coefficient_vector",
         r"as many elements as slip_vector \(6\), has 2"),
        ({**TABLE, "kinetic_friction_coefficient_vector": [0.8, 0.7, 0, 0.5, 0.5, 0.5]},
         "kinetic_friction_coefficient_vector", r"every element must be > 0 \(element 2 is 0\)"),
        ({**TABLE, "slip_friction_parameterization": "Absolute", "slip_vector": "[0, 1, 2, 3, 4, 5] psi"},
         "slip_vector", r"expected an angular velocity"),
        ({**TABLE, "slip_vector": "[0, 1, 2, 3, 4, 5] rad/s"}, "slip_vector",
         r"expected a dimensionless number"),
        ({"enable_inertia": True}, "enable_inertia", r"requires enable_compliance = true"),
        ({"enable_compliance": "true"}, "enable_compliance", r"must be a boolean"),
        ({"enable_resistance": 1}, "enable_resistance", r"must be a boolean"),
        ({"friction_model": "sticky"}, "friction_model",
         r'must be one of "Fixed kinetic friction coefficient"'),
        ({"friction_model": 1}, "friction_model", r"must be one of"),
        ({"initial_traction_state": "locked"}, "initial_traction_state", r"must be one of"),
        ({"tire_radiu": 0.3}, "tire_radiu", r'is not a parameter of the tire; did you mean "tire_radius"\?'),
        ({"c_longitudinal": 1000}, "c_longitudinal", r'did you mean "C_longitudinal"\?'),
        ({"colour": "red"}, "colour", r"is not a parameter of the tire \(see tire-model.md"),
        ({**COMPLIANCE, "k_longitudinal": "-1 kN/m"}, "k_longitudinal", r"must be > 0"),
        ({**COMPLIANCE, "C_longitudinal": 0}, "C_longitudinal", r"must be > 0"),
        ({**INERTIA, "I_tire": -1}, "I_tire", r"must be > 0"),
        ({**SAE, "p_tire": "0 psi"}, "p_tire", r"must be > 0"),
        ({**SAE, "coefficient_a": -0.1}, "coefficient_a", r"must be > 0"),
        ({**SAE, "coefficient_b": "1 s"}, "coefficient_b", r"expected an inverse velocity"),
        ({**SAE, "coefficient_c": 0}, "coefficient_c", r"must be > 0"),
        ({"enable_resistance": True, "v_threshold": "0 m/s"}, "v_threshold", r"must be > 0"),
        ({"enable_resistance": True, "const_rolling_resistance_coefficient": 0},
         "const_rolling_resistance_coefficient", r"must be > 0"),
        ({"v_traction_threshold": -0.01}, "v_traction_threshold", r"must be > 0"),
        ({"F_vertical_threshold": "10 N*m"}, "F_vertical_threshold", r"\(a torque\), expected a force"),
    ],
)
def test_bad_input_is_rejected_naming_the_parameter(mapping: dict[str, Any], name: str, match: str) -> None:
    with pytest.raises(ParameterError, match=match) as info:
        build(**mapping)
    assert info.value.name == name


@pytest.mark.parametrize("mapping", [None, [("tire_radius", 0.3)], "tire_radius = 0.3"])
def test_from_mapping_needs_a_mapping(mapping: Any) -> None:
    with pytest.raises(ParameterError, match="must be a table of parameters"):
        TireParameters.from_mapping(mapping)


def test_direct_construction_validates_too() -> None:
    with pytest.raises(ParameterError, match="static_friction_coefficient"):
        TireParameters(static_friction_coefficient=0.5)


def test_replace_validates() -> None:
    with pytest.raises(ParameterError, match="enable_inertia"):
        dataclasses.replace(TireParameters(), enable_inertia=True)


def test_parameters_are_frozen_and_hashable() -> None:
    params = TireParameters()
    with pytest.raises(dataclasses.FrozenInstanceError):
        params.tire_radius = 0.4  # type: ignore[misc]
    assert hash(params) == hash(TireParameters())


def test_static_coefficient_is_not_checked_for_the_signal_model() -> None:
    params = TireParameters(friction_model=FrictionModel.SIGNAL, static_friction_coefficient=0.1)
    assert params.uses_signal
    assert not params.uses_table


@pytest.mark.parametrize(
    ("name", "text", "member"),
    [
        ("friction_model", "table", FrictionModel.TABLE),
        ("friction_model", "TABLE LOOKUP KINETIC FRICTION COEFFICIENT", FrictionModel.TABLE),
        ("friction_model", "  physical   signal friction coefficients ", FrictionModel.SIGNAL),
        ("friction_model", "fixed", FrictionModel.FIXED),
        ("slip_friction_parameterization", "absolute", SlipParameterization.ABSOLUTE),
        ("friction_interpolation_type", "SMOOTH", Interpolation.SMOOTH),
        ("friction_extrapolation_type", "nearest", Extrapolation.NEAREST),
        ("initial_traction_state", "traction", InitialTractionState.TRACTION),
        ("initial_traction_state", "Tire is initially in traction", InitialTractionState.TRACTION),
        ("rolling_resistance_parameterization", "sae j2452", RollingResistanceModel.SAE_J2452),
    ],
)
def test_option_strings_are_case_insensitive_with_aliases(name: str, text: str, member: object) -> None:
    params = TireParameters.from_mapping({name: text}, warn=False)
    assert getattr(params, name) is member


@pytest.mark.parametrize(
    ("mapping", "name", "reason"),
    [
        ({"k_longitudinal": "2 kN/m"}, "k_longitudinal", "only used when enable_compliance is true"),
        ({"C_longitudinal": 500}, "C_longitudinal", "only used when enable_compliance is true"),
        ({"enable_inertia": False}, "enable_inertia", "only used when enable_compliance is true"),
        ({**COMPLIANCE, "I_tire": 2}, "I_tire", "only used when enable_inertia is true"),
        ({"w_start": "10 rpm"}, "w_start", "only used when enable_inertia is true"),
        ({"slip_vector": [0, 1, 2, 3, 4, 5]}, "slip_vector",
         'only used when friction_model is "Table lookup kinetic friction coefficient"'),
        ({"kinetic_friction_coefficient_vector": [0.8] * 6}, "kinetic_friction_coefficient_vector",
         "only used when friction_model is"),
        ({"friction_interpolation_type": "Smooth"}, "friction_interpolation_type", "when friction_model"),
        ({"friction_extrapolation_type": "Error"}, "friction_extrapolation_type", "when friction_model"),
        ({**TABLE, "kinetic_friction_coefficient": 0.5}, "kinetic_friction_coefficient",
         'only used when friction_model is "Fixed kinetic friction coefficient"'),
        ({"friction_model": "signal", "static_friction_coefficient": 0.5}, "static_friction_coefficient",
         'only used when friction_model is "Fixed kinetic friction coefficient" or '
         '"Table lookup kinetic friction coefficient"'),
        ({"rolling_resistance_parameterization": "sae"}, "rolling_resistance_parameterization",
         "only used when enable_resistance is true"),
        ({"v_threshold": "1 mm/s"}, "v_threshold", "only used when enable_resistance is true"),
        ({"const_rolling_resistance_coefficient": 0.01}, "const_rolling_resistance_coefficient",
         'only used when enable_resistance is true and '
         'rolling_resistance_parameterization is "Constant coefficient"'),
        ({"enable_resistance": True, "p_tire": "32 psi"}, "p_tire",
         'rolling_resistance_parameterization is "Pressure and velocity dependent (SAE J2452)"'),
        ({"alpha": -0.1}, "alpha", "only used when enable_resistance is true"),
        ({"beta": 1.0}, "beta", "only used when enable_resistance is true"),
        ({"coefficient_a": 0.01}, "coefficient_a", "only used when enable_resistance is true"),
        ({"coefficient_b": "0.001 s/m"}, "coefficient_b", "only used when enable_resistance is true"),
        ({"coefficient_c": 0.001}, "coefficient_c", "only used when enable_resistance is true"),
    ],
)
def test_unused_parameter_is_warned_as_ignored(mapping: dict[str, Any], name: str, reason: str) -> None:
    with pytest.warns(IgnoredParameterWarning, match=f"^{name} is ignored: ") as record:
        TireParameters.from_mapping(mapping)
    (warning,) = [w.message for w in record if isinstance(w.message, IgnoredParameterWarning)]
    assert warning.name == name
    assert reason in warning.reason
    assert record[0].filename == __file__  # stacklevel points at the caller


@pytest.mark.parametrize(
    "mapping",
    [
        {**TABLE, "slip_vector": [0, 1, 2, 3, 4, 5], "friction_interpolation_type": "Smooth"},
        {**INERTIA, "k_longitudinal": 1e5, "I_tire": 0.5, "w_start": 10},
        {**SAE, "p_tire": "32 psi", "alpha": -0.1, "coefficient_c": 0.001, "v_threshold": 0.01},
        {"enable_resistance": True, "const_rolling_resistance_coefficient": 0.01},
        {"friction_model": "fixed", "kinetic_friction_coefficient": 0.5, "static_friction_coefficient": 0.6},
        {"tire_radius": 0.3, "v_traction_threshold": 0.02, "initial_traction_state": "traction"},
    ],
)
def test_used_parameters_are_not_warned(mapping: dict[str, Any]) -> None:
    build(**mapping)  # raises if any IgnoredParameterWarning is emitted


def test_warn_false_is_silent() -> None:
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        TireParameters.from_mapping({"k_longitudinal": 1e5}, warn=False)


def test_ignored_parameters_lists_names_in_order_and_skips_unknown_ones() -> None:
    given_names = ["p_tire", "tire_radius", "nonsense", "k_longitudinal", "p_tire"]
    ignored = TireParameters().ignored_parameters(given_names)
    assert [name for name, _ in ignored] == ["p_tire", "k_longitudinal"]


@pytest.mark.parametrize(
    ("slips", "symmetric"),
    [((0.0, 0.5, 1.0), True), ((-1.0, 0.0, 1.0), False), ((0.1, 0.2), True)],
)
def test_table_properties(slips: tuple[float, ...], symmetric: bool) -> None:
    params = TireParameters(
        friction_model=FrictionModel.TABLE,
        slip_vector=slips,
        kinetic_friction_coefficient_vector=(0.8,) * len(slips),
    )
    assert params.uses_table
    assert params.table_is_symmetric is symmetric
    assert params.slip_range == (slips[0], slips[-1])


junk = st.recursive(
    st.none() | st.booleans() | st.integers() | st.floats() | st.text(max_size=12),
    lambda kids: st.lists(kids, max_size=4) | st.dictionaries(st.text(max_size=6), kids, max_size=3),
    max_leaves=8,
)


@settings(max_examples=150)
@given(mapping=st.dictionaries(st.sampled_from(NAMES) | st.text(max_size=10), junk, max_size=4))
def test_from_mapping_raises_only_parameter_error_on_junk(mapping: dict[str, Any]) -> None:
    try:
        TireParameters.from_mapping(mapping, warn=False)
    except ParameterError as err:
        assert err.name in NAMES or err.name in map(str, mapping)


@settings(max_examples=50)
@given(
    steps=st.lists(st.floats(min_value=1e-3, max_value=10), min_size=2, max_size=8),
    start=st.floats(min_value=-5, max_value=5),
    mu=st.floats(min_value=0.05, max_value=0.85),
)
def test_any_increasing_table_is_accepted(steps: list[float], start: float, mu: float) -> None:
    slips = [start + sum(steps[:i]) for i in range(len(steps))]
    params = build(**TABLE, slip_vector=slips, kinetic_friction_coefficient_vector=[mu] * len(slips))
    assert params.slip_range == pytest.approx((slips[0], slips[-1]))
    assert params.table_is_symmetric is (slips[0] >= 0)


def test_parameters_and_warning_pickle() -> None:
    params = TireParameters(tire_radius="13 in", friction_model="table")
    assert pickle.loads(pickle.dumps(params)) == params
    warning = pickle.loads(pickle.dumps(IgnoredParameterWarning("p_tire", "only used when ...")))
    assert (warning.name, str(warning)) == ("p_tire", "p_tire is ignored: only used when ...")
