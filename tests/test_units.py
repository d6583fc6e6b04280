"""Tests of tiremodel.units: values with units to SI floats."""

from __future__ import annotations

import math
from collections.abc import Callable

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from tiremodel.errors import ParameterError
from tiremodel.units import Kind, to_si, ureg, vector_to_si

LBF = 0.45359237 * 9.80665  # pound-force [N]

# Units the reference page lists for the tire radius.
LENGTH_UNITS = ["m", "um", "mm", "cm", "km", "in", "ft", "yd", "mi", "nmi"]


@pytest.mark.parametrize(
    ("text", "kind", "expected"),
    [
        ("13 in", Kind.LENGTH, 0.3302),
        ("32 psi", Kind.PRESSURE, 32 * LBF / 0.0254**2),
        ("3000 rpm", Kind.ANGULAR_VELOCITY, 100 * math.pi),
        ("1 rps", Kind.ANGULAR_VELOCITY, 2 * math.pi),
        ("180 deg/s", Kind.ANGULAR_VELOCITY, math.pi),
        ("60 rad/min", Kind.ANGULAR_VELOCITY, 1.0),
        ("2 rad/s", Kind.ANGULAR_VELOCITY, 2.0),
        ("90 km/h", Kind.VELOCITY, 25.0),
        ("36 km/hr", Kind.VELOCITY, 10.0),
        ("1 kn", Kind.VELOCITY, 1852 / 3600),
        ("2 kN/m", Kind.STIFFNESS, 2000.0),
        ("1 lbf/in", Kind.STIFFNESS, LBF / 0.0254),
        ("1 lbf*s/ft", Kind.DAMPING, LBF / 0.3048),
        ("1 lbf", Kind.FORCE, LBF),
        ("1 kgf", Kind.FORCE, 9.80665),
        ("1200 N*m", Kind.TORQUE, 1200.0),
        ("1 lbm*ft^2", Kind.INERTIA, 0.45359237 * 0.3048**2),
        ("1 slug*ft^2", Kind.INERTIA, LBF / 0.3048 * 0.3048**2),
        ("400 kg", Kind.MASS, 400.0),
        ("10 ms", Kind.TIME, 0.01),
        ("0.6 m^2", Kind.AREA, 0.6),
        ("1.2 kg/m^3", Kind.DENSITY, 1.2),
        ("1 s/ft", Kind.INVERSE_VELOCITY, 1 / 0.3048),
        ("1 (s/ft)^2", Kind.INVERSE_VELOCITY_SQUARED, 1 / 0.3048**2),
        ("9.81 m/s^2", Kind.ACCELERATION, 9.81),
        ("2.5 bar", Kind.PRESSURE, 250000.0),
        ("2 %", Kind.DIMENSIONLESS, 0.02),
        ("2 percent", Kind.DIMENSIONLESS, 0.02),
        ("2%", Kind.DIMENSIONLESS, 0.02),
        ("0.3", Kind.LENGTH, 0.3),
        ("  7e-3  ", Kind.VELOCITY, 0.007),
        ("-0.003", Kind.DIMENSIONLESS, -0.003),
    ],
)
def test_to_si_converts_strings_with_units(text: str, kind: Kind, expected: float) -> None:
    assert to_si(text, kind, "x") == pytest.approx(expected, rel=1e-9)


@pytest.mark.parametrize("value", [3, 0.3, -2.5, np.float64(1.5), np.int64(4)])
def test_bare_number_is_taken_as_si_and_returned_as_float(value: object) -> None:
    result = to_si(value, Kind.LENGTH, "tire_radius")
    assert type(result) is float
    assert result == float(value)  # type: ignore[arg-type]


# Every unit the reference page lists, by kind.
REFERENCE_UNITS = {
    Kind.LENGTH: LENGTH_UNITS,
    Kind.ANGULAR_VELOCITY: ["rad/s", "deg/s", "rad/min", "deg/min", "rpm", "rps"],
    Kind.STIFFNESS: ["N/m", "mN/m", "kN/m", "MN/m", "GN/m", "kgf/m", "lbf/ft", "lbf/in"],
    Kind.DAMPING: ["N*s/m", "kgf*s/m", "lbf*s/ft", "lbf*s/in"],
    Kind.INERTIA: ["kg*m^2", "g*m^2", "kg*cm^2", "g*cm^2", "lbm*in^2", "lbm*ft^2", "slug*in^2", "slug*ft^2"],
    Kind.VELOCITY: "m/s mm/s cm/s km/s m/hr km/hr in/s ft/s mi/s ft/min mi/hr kn".split(),
    Kind.PRESSURE: (
        "Pa uPa hPa kPa MPa GPa kgf/m^2 kgf/cm^2 kgf/mm^2 mbar bar kbar atm ksi psi mmHg inHg".split()
    ),
    Kind.INVERSE_VELOCITY: ["s/m", "s/ft"],
    Kind.INVERSE_VELOCITY_SQUARED: ["(s/m)^2", "(s/ft)^2"],
    Kind.FORCE: ["N", "nN", "uN", "mN", "kN", "MN", "GN", "dyn", "lbf", "kgf"],
}


@pytest.mark.parametrize(
    ("kind", "unit"), [(kind, unit) for kind, units in REFERENCE_UNITS.items() for unit in units]
)
def test_every_unit_of_the_reference_page_is_accepted(kind: Kind, unit: str) -> None:
    expected = ureg.Quantity(1.0, unit.replace("lbm", "lb")).to(kind.si_unit).magnitude
    assert to_si(f"1 {unit}", kind, "x") == pytest.approx(expected, rel=1e-12)


@pytest.mark.parametrize("kind", list(Kind))
def test_one_si_unit_of_every_kind_is_one(kind: Kind) -> None:
    assert to_si(f"1 {kind.si_unit}", kind, "x") == pytest.approx(1.0)


@pytest.mark.parametrize(
    ("value", "kind", "match"),
    [
        ("0.3 psi", Kind.LENGTH, r'has unit "psi" \(a pressure\), expected a length such as "m"'),
        ("1 kg/s", Kind.LENGTH, r"\(a damping\), expected a length"),
        ("1 Hz", Kind.ANGULAR_VELOCITY, r"\(a frequency\), expected an angular velocity"),
        ("5 1/s", Kind.ANGULAR_VELOCITY, r"a frequency"),
        ("0.1 rad", Kind.DIMENSIONLESS, r"\(an angle\), expected a dimensionless number"),
        ("1 rad*m", Kind.LENGTH, r"expected a length"),
        ("1 W", Kind.FORCE, r"has unit \"W\" \(a torque rate\), expected a force"),
        ("20 degC", Kind.LENGTH, r"temperature"),
        ("1 km**9999999", Kind.LENGTH, r"expected a length"),
        ("1 foo", Kind.LENGTH, r'has an unknown unit "foo"'),
        ("1 kg/", Kind.MASS, r"unknown unit"),
        ("m", Kind.LENGTH, r"is not a number or a quantity with a unit"),
        ("", Kind.LENGTH, r"is not a number or a quantity with a unit"),
        (True, Kind.DIMENSIONLESS, r"is not a number or a quantity with a unit"),
        (None, Kind.LENGTH, r"is not a number"),
        ([0.3], Kind.LENGTH, r"is not a number"),
        (float("nan"), Kind.LENGTH, r"is not finite"),
        (float("inf"), Kind.LENGTH, r"is not finite"),
        ("nan m", Kind.LENGTH, r"is not finite"),
        ("-inf", Kind.LENGTH, r"is not finite"),
        ("1e308 km", Kind.LENGTH, r"is not finite"),
    ],
)
def test_to_si_rejects(value: object, kind: Kind, match: str) -> None:
    with pytest.raises(ParameterError, match=match):
        to_si(value, kind, "tire_radius")


def test_error_names_the_parameter_and_the_value_as_given() -> None:
    with pytest.raises(ParameterError) as info:
        to_si("0.3 psi", Kind.LENGTH, "tire_radius")
    assert (info.value.name, info.value.value) == ("tire_radius", "0.3 psi")
    assert isinstance(info.value, ValueError)
    assert str(info.value).startswith("tire_radius = '0.3 psi': has unit")


@pytest.mark.parametrize(
    ("value", "kind", "expected"),
    [
        ([0, "60 rpm", 2.5], Kind.ANGULAR_VELOCITY, (0.0, 2 * math.pi, 2.5)),
        ((1, 2), Kind.LENGTH, (1.0, 2.0)),
        (np.array([0.5, 1.5]), Kind.LENGTH, (0.5, 1.5)),
        ([], Kind.LENGTH, ()),
        ("[0, 0.02, 0.06] rad/s", Kind.ANGULAR_VELOCITY, (0.0, 0.02, 0.06)),
        ("[0, 60] rpm", Kind.ANGULAR_VELOCITY, (0.0, 2 * math.pi)),
        ("[1, 2] %", Kind.DIMENSIONLESS, (0.01, 0.02)),
        ("[0.1, 0.2]", Kind.DIMENSIONLESS, (0.1, 0.2)),
        ("[1 in, 1 ft]", Kind.LENGTH, (0.0254, 0.3048)),
        ("[]", Kind.LENGTH, ()),
        ({"value": [0, 30], "unit": "rpm"}, Kind.ANGULAR_VELOCITY, (0.0, math.pi)),
        ({"value": [0.5]}, Kind.LENGTH, (0.5,)),
    ],
)
def test_vector_to_si_accepts(value: object, kind: Kind, expected: tuple[float, ...]) -> None:
    result = vector_to_si(value, kind, "slip_vector")
    assert result == pytest.approx(expected)
    assert type(result) is tuple
    assert all(type(x) is float for x in result)


@pytest.mark.parametrize(
    ("value", "match"),
    [
        ([0, "1 psi"], r"element 1 \('1 psi'\) has unit \"psi\" \(a pressure\)"),
        ([0, True], r"element 1 \(True\) is not a number"),
        ([0, float("nan")], r"element 1 \(nan\) is not finite"),
        ("[0, x] rad/s", r"element 1 \('x'\) is not a number"),
        ("[0, 1 rpm] rad/s", r"element 1 \('1 rpm'\) is not a number"),
        ("[0, 1] psi", r'has unit "psi" \(a pressure\), expected an angular velocity'),
        ({"value": [0, "1 rpm"], "unit": "rpm"}, r"element 1 .* is not a number"),
        ({"value": [0, 1], "unit": 3}, r'"unit" that is not a string'),
        ({"values": [0, 1]}, r'keys "value"'),
        ({"value": 1}, r"is not a list"),
        ("0 rad/s", r"is not a list of numbers"),
        (3.0, r"is not a list"),
        (np.zeros((2, 2)), r"is not a list"),
        (None, r"is not a list"),
    ],
)
def test_vector_to_si_rejects(value: object, match: str) -> None:
    with pytest.raises(ParameterError, match=match) as info:
        vector_to_si(value, Kind.ANGULAR_VELOCITY, "slip_vector")
    assert info.value.name == "slip_vector"


@given(
    magnitude=st.floats(min_value=1e-200, max_value=1e200, allow_subnormal=False),
    unit=st.sampled_from(LENGTH_UNITS),
)
def test_length_with_any_unit_matches_pint(magnitude: float, unit: str) -> None:
    expected = ureg.Quantity(magnitude, unit).to("m").magnitude
    assert to_si(f"{magnitude!r} {unit}", Kind.LENGTH, "tire_radius") == pytest.approx(expected, rel=1e-12)


@given(number=st.floats(allow_nan=False, allow_infinity=False), kind=st.sampled_from(list(Kind)))
def test_number_string_without_unit_is_si(number: float, kind: Kind) -> None:
    assert to_si(repr(number), kind, "x") == number
    assert to_si(number, kind, "x") == number


@pytest.mark.parametrize("convert", [to_si, vector_to_si])
@settings(max_examples=150)
@given(value=st.text(max_size=20) | st.text(alphabet="0123456789.e+-*/^() %[],abkmsNrpd", max_size=20))
def test_junk_raises_only_parameter_error(convert: Callable[[object, Kind, str], object], value: str) -> None:
    try:
        convert(value, Kind.LENGTH, "x")
    except ParameterError:
        pass
