"""Tests of tiremodel.units: values with units to SI floats."""

from __future__ import annotations

import hashlib
import json
import math
import os
import tomllib
from collections.abc import Callable, Iterator
from pathlib import Path

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from scenarios.library import shipped_scenarios
from tiremodel import units
from tiremodel.errors import ParameterError
from tiremodel.units import Kind, to_si, ureg, vector_to_si

LBF = 0.45359237 * 9.80665  # pound-force [N]

@pytest.fixture(scope="module", autouse=True)
def _private_cache(tmp_path_factory: pytest.TempPathFactory) -> Iterator[None]:
    """This module's conversions (hypothesis's junk among them) go to a cache of its own, not the user's."""
    with pytest.MonkeyPatch.context() as mp:
        mp.setenv("XDG_CACHE_HOME", str(tmp_path_factory.mktemp("units_cache")))
        _forget_memo()
        yield
    _forget_memo()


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
        ({"value": [0, "1 rpm"], "unit": "rpm"}, r"element 1 .* is text, and the table.s \"unit\" gives every value.s unit"),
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


# -- the memo of pint's verdicts -------------------------------------------------------------
def _forget_memo() -> None:
    """Forget what this process read or derived from the memo (as a fresh process would)."""
    for cached in (units._memo_path, units._memo, units._factor):
        cached.cache_clear()


@pytest.fixture
def cache_home(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> Iterator[Path]:
    """A fresh, private cache directory (pint's definitions are parsed again, once)."""
    monkeypatch.setenv("XDG_CACHE_HOME", str(tmp_path))
    _forget_memo()
    yield tmp_path / "tiremodel"
    _forget_memo()


def _pint_must_not_answer(unit_text: str) -> units._Verdict:
    pytest.fail(f"pint was asked about {unit_text!r}")


def _shipped_units() -> set[str]:
    """Every unit written in the shipped scenarios."""
    found: set[str] = set()

    def walk(value: object) -> None:
        if isinstance(value, dict):
            if isinstance(value.get("unit"), str):
                found.add(value["unit"].strip())
            for key, item in value.items():
                if key not in ("name", "description"):
                    walk(item)
        elif isinstance(value, list):
            for item in value:
                walk(item)
        elif isinstance(value, str):
            match = units._QUANTITY_RE.fullmatch(value) or units._LIST_RE.fullmatch(value)
            if match and match["unit"]:
                found.add(match["unit"])

    for path in shipped_scenarios():
        walk(tomllib.loads(path.read_text()))
    return found


# Units beside those of the reference page and the scenarios: every kind's own, wrong ones, offset, unknown,
# overflowing, prefixed, with powers and parentheses, odd spellings.
OTHER_UNITS = [
    *(kind.si_unit for kind in Kind), *(kind.example for kind in Kind),
    "kg", "g", "t", "lb", "lbm", "oz", "N", "kN", "lbf", "J", "W", "hp", "Hz", "kHz", "1/s", "rad", "deg", "sr",
    "rpm", "rps", "deg/s", "rad/min", "km/h", "mph", "kn", "mi/hr", "ft/s^2", "g0", "G", "percent", "%",
    "ppm", "dimensionless", "degC", "degF", "kelvin", "km**9999999", "m**-2", "(s/ft)^2", "s/ft", "N*m/s",
    "lbf*ft", "kgf*m", "kg*m", "N*s", "N/m^2", "kPa", "MPa", "bar", "atm", "psi", "in", "ft", "mm", "um",
    "furlong", "parsec", "light_year", "minute", "hour", "day", "ms", "us", "ns", "mA", "V", "ohm", "mol", "cd",
    "foo", "kg/", "m m", "m/s/s", "kilogram meter ** 2", "meter / second", "1e3 m",
]
MEMO_UNITS = sorted(_shipped_units() | {u for us in REFERENCE_UNITS.values() for u in us} | set(OTHER_UNITS))


@pytest.fixture(scope="module")
def memo_on_disk(tmp_path_factory: pytest.TempPathFactory) -> Iterator[dict[str, object]]:
    """The memo after every unit of MEMO_UNITS was converted once (through pint), as a new process reads it."""
    with pytest.MonkeyPatch.context() as mp:
        mp.setenv("XDG_CACHE_HOME", str(tmp_path_factory.mktemp("cache")))
        _forget_memo()
        for unit in MEMO_UNITS:
            for kind in Kind:
                try:
                    to_si(f"1 {unit}", kind, "x")
                except ParameterError:
                    pass
        _forget_memo()
        yield units._memo()
    _forget_memo()


def test_the_memo_names_the_pint_it_was_written_by(memo_on_disk: dict[str, object]) -> None:
    import pint

    path, _ = units._memo_path()
    assert path.name == f"pint-{pint.__version__}.verdicts" and path.parent.name == "tiremodel"
    assert set(MEMO_UNITS) <= set(memo_on_disk)


@pytest.mark.parametrize("unit", MEMO_UNITS)
def test_the_memo_holds_exactly_pint_s_verdict(memo_on_disk: dict[str, object], unit: str) -> None:
    verdict = units._Verdict.from_json(memo_on_disk[unit])
    assert verdict == units._pint_verdict(unit)  # the same words, the same factors to the last bit
    for name, factor in verdict.factors:
        kind = Kind[name]
        assert factor == float(ureg.Quantity(1.0, ureg.parse_units(unit)).to(kind.si_unit).magnitude)


@pytest.mark.parametrize("unit", MEMO_UNITS)
def test_conversion_from_the_memo_is_pint_s(memo_on_disk: dict[str, object], unit: str,
                                            monkeypatch: pytest.MonkeyPatch) -> None:
    def outcome() -> list[float | str]:
        out: list[float | str] = []
        for kind in Kind:
            try:
                out.append(to_si(f"1.5 {unit}", kind, "x"))
            except ParameterError as err:
                out.append(str(err))
        return out

    monkeypatch.setattr(units, "_memo_path", lambda: None)
    monkeypatch.setattr(units, "_memo", dict)  # knows nothing: pint answers every time
    units._factor.cache_clear()
    from_pint = outcome()
    monkeypatch.setattr(units, "_memo", lambda: memo_on_disk)
    monkeypatch.setattr(units, "_pint_verdict", _pint_must_not_answer)
    units._factor.cache_clear()
    try:
        assert outcome() == from_pint
    finally:
        units._factor.cache_clear()


def test_a_unit_seen_before_is_converted_without_pint(cache_home: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    assert to_si("3 ft", Kind.LENGTH, "x") == ureg.Quantity(3.0, "ft").to("m").magnitude
    units.seed_memo()  # as the command line does once a scenario has been read without error
    _forget_memo()
    monkeypatch.setattr(units, "_pint_verdict", _pint_must_not_answer)
    assert to_si("3 ft", Kind.LENGTH, "x") == ureg.Quantity(3.0, "ft").to("m").magnitude
    with pytest.raises(ParameterError, match=r'has unit "ft" \(a length\), expected a mass such as "kg"'):
        to_si("3 ft", Kind.MASS, "x")
    # the seed: what pint defines, prefixed symbols of the kinds' units, the kinds' own units
    for text, kind in (("2 furlong", Kind.LENGTH), ("2 kN", Kind.FORCE), ("2 MPa", Kind.PRESSURE),
                       ("2 ms", Kind.TIME), ("2 kg*m^2", Kind.INERTIA)):
        magnitude, unit = text.split()
        assert to_si(text, kind, "x") == float(ureg.Quantity(1.0, unit).to(kind.si_unit).magnitude) * 2.0


def _rewrite(path: Path, change: Callable[[dict, dict], None], *, checksum: bool = True) -> None:
    """Change the memo's header and body (as parsed JSON) and write it back, with a valid checksum or not."""
    header, _, body = path.read_bytes().partition(b"\n")
    head, entries = json.loads(header), json.loads(body)
    change(head, entries)
    new_body = json.dumps(entries).encode()
    if checksum:
        head["sha256"] = hashlib.sha256(new_body).hexdigest()
    path.write_bytes(json.dumps(head).encode() + b"\n" + new_body)


def _set_inch(value: object) -> Callable[[dict, dict], None]:
    def change(head: dict, entries: dict) -> None:
        entries["in"] = value
    return change


CORRUPTIONS: dict[str, Callable[[Path], None]] = {
    "truncated": lambda p: p.write_bytes(p.read_bytes()[: len(p.read_bytes()) // 2]),
    "empty": lambda p: p.write_bytes(b""),
    "binary junk": lambda p: p.write_bytes(bytes(range(256)) * 4),
    "header only": lambda p: p.write_bytes(p.read_bytes().partition(b"\n")[0]),
    "factor changed, checksum not": lambda p: _rewrite(p, _set_inch(["a length", {"LENGTH": 0.0255}]),
                                                       checksum=False),
    "written by another pint": lambda p: _rewrite(p, lambda h, e: (h.update(fingerprint="0" * 64),
                                                                   e.update({"in": ["a length", {"LENGTH": 9.0}]}))),
    "another format": lambda p: _rewrite(p, lambda h, e: (h.update(format=0),
                                                          e.update({"in": ["a length", {"LENGTH": 9.0}]}))),
    "factor a string": lambda p: _rewrite(p, _set_inch(["a length", {"LENGTH": "0.0254"}])),
    "factor an integer": lambda p: _rewrite(p, _set_inch(["a length", {"LENGTH": 1}])),
    "factor infinite": lambda p: p.write_bytes(p.read_bytes().replace(b'"in":["a length",{"LENGTH":0.0254}]',
                                                                      b'"in":["a length",{"LENGTH":Infinity}]')),
    "unknown kind": lambda p: _rewrite(p, _set_inch(["a length", {"LENGHT": 0.0254}])),
    "not a pair": lambda p: _rewrite(p, _set_inch("a length")),
    "body a list": lambda p: _rewrite(p, lambda h, e: e.clear()) or p.write_bytes(
        p.read_bytes().replace(b"\n{}", b"\n[]")),
}


@pytest.mark.parametrize("corrupt", list(CORRUPTIONS.values()), ids=list(CORRUPTIONS))
def test_a_corrupt_or_stale_memo_is_never_believed(cache_home: Path, corrupt: Callable[[Path], None]) -> None:
    expected = ureg.Quantity(1.0, "in").to("m").magnitude
    assert to_si("1 in", Kind.LENGTH, "x") == expected
    path, _ = units._memo_path()
    before = path.read_bytes()
    corrupt(path)
    assert path.read_bytes() != before
    _forget_memo()
    assert to_si("1 in", Kind.LENGTH, "x") == expected  # pint answered
    with pytest.raises(ParameterError, match=r'has unit "in" \(a length\), expected a mass'):
        to_si("1 in", Kind.MASS, "x")
    _forget_memo()
    assert units._Verdict.from_json(units._memo()["in"]) == units._pint_verdict("in")  # and written again, right


def test_without_a_writable_cache_pint_answers_every_time(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    (tmp_path / "file").write_text("not a directory")
    monkeypatch.setenv("XDG_CACHE_HOME", str(tmp_path / "file"))
    _forget_memo()
    try:
        assert to_si("2 ft", Kind.LENGTH, "x") == ureg.Quantity(2.0, "ft").to("m").magnitude
        with pytest.raises(ParameterError, match="expected a time"):
            to_si("2 ft", Kind.TIME, "x")
    finally:
        _forget_memo()


def test_a_full_memo_forgets_unknown_units_first(cache_home: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setattr(units, "_MEMO_LIMIT", 3)
    monkeypatch.setattr(units, "_seed", dict)
    for text in ("1 m", "1 foo", "1 s", "1 bar_", "1 kg"):
        try:
            to_si(text, Kind.LENGTH, "x")
        except ParameterError:
            pass
    _forget_memo()
    assert list(units._memo()) == ["m", "s", "kg"]


_DASK_PROBE = """import sys
from scenarios.cli import main
if sys.argv[1] == "command line":
    sys.argv = ["tiremodel", "simulate", sys.argv[2], "--out", sys.argv[3]]
    code = main()
else:
    import tiremodel.units
    code = tiremodel.units.ureg and 0
import dask.base
import pint.compat
print(code, pint.compat.HAS_DASK, dask.base.__name__)
"""


@pytest.mark.parametrize(("process", "expected"), [("command line", "2 False dask.base"),
                                                    ("library", "0 True dask.base")])
def test_pint_keeps_its_dask_support_except_in_the_command_line_s_process(tmp_path: Path, process: str,
                                                                          expected: str) -> None:
    import subprocess
    import sys

    bad = tmp_path / "bad.toml"
    bad.write_text('[tire]\ntire_radius = "0.3 kg"\n[vehicle]\nmass = 400\nwheel_inertia = 1.2\n'
                   '[simulation]\nstop_time = 1\n')
    proc = subprocess.run([sys.executable, "-c", _DASK_PROBE, process, str(bad), str(tmp_path / "r.csv")],
                          env=dict(os.environ, XDG_CACHE_HOME=str(tmp_path / "cache")), capture_output=True,
                          text=True, cwd=tmp_path)
    assert proc.stdout.split() == expected.split(), proc.stderr


def _copy_of_pint(site: Path) -> Path:
    """pint's package and its dist-info copied into ``site`` (another environment with the same pint)."""
    import shutil

    import pint

    package = Path(pint.__file__).parent
    (info,) = package.parent.glob("pint-*.dist-info")
    shutil.copytree(package, site / "pint", ignore=shutil.ignore_patterns("__pycache__", "testsuite"))
    shutil.copytree(info, site / info.name)
    record = site / info.name / "RECORD"  # its console script names its environment
    record.write_text(record.read_text().replace("bin/pint-convert,sha256=", "bin/pint-convert,sha256=other"))
    return site


def test_a_memo_is_of_one_pint_not_of_one_environment(cache_home: Path, tmp_path: Path,
                                                     monkeypatch: pytest.MonkeyPatch) -> None:
    _, fingerprint = units._memo_path()
    import importlib.machinery

    site = _copy_of_pint(tmp_path / "site")
    spec = importlib.machinery.PathFinder.find_spec("pint", [str(site)])
    monkeypatch.setattr(units.importlib.util, "find_spec", lambda name: spec)  # pint, as found in that environment
    _forget_memo()
    where, same = units._memo_path()
    assert str(site) not in str(where) and same == fingerprint  # the same pint elsewhere: one memo
    definitions = site / "pint" / "default_en.txt"
    definitions.write_text(definitions.read_text() + "\nfathom_ = 6 * foot\n")  # pint's definitions edited
    _forget_memo()
    assert units._memo_path()[1] != fingerprint
    monkeypatch.setattr(units, "_MEMO_FORMAT", 2)  # another layout of the memo: another fingerprint
    _forget_memo()
    assert units._memo_path()[1] not in (fingerprint, same)


def test_the_seed_without_pint_s_private_lists_is_the_kinds_units(cache_home: Path,
                                                                 monkeypatch: pytest.MonkeyPatch) -> None:
    real = units._registry()

    class Registry:  # a pint without the registry's private lists of units and prefixes
        def __getattr__(self, name: str) -> object:
            if name in ("_units", "_prefixes"):
                raise AttributeError(name)
            return getattr(real, name)

    monkeypatch.setattr(units, "_registry", Registry)
    seed = units._seed()
    assert set(seed) == {text for kind in Kind for text in (kind.si_unit, kind.example)}
    assert all(units._Verdict.from_json(raw) == units._pint_verdict(text) for text, raw in seed.items())


def test_a_wrong_unit_on_a_new_machine_does_not_wait_for_the_seed(cache_home: Path) -> None:
    with pytest.raises(ParameterError, match="expected a velocity"):
        to_si("20 kg", Kind.VELOCITY, "speed")
    assert set(units._memo()) == {"kg"}  # the one verdict, written at once; no seed on the error's path
    _forget_memo()
    assert to_si("36 km/h", Kind.VELOCITY, "speed") == pytest.approx(10.0)
    units.seed_memo()  # what the command line does once a scenario has been read without error
    _forget_memo()
    memo = units._memo()  # as the next process reads it
    assert {"kg", "km/h", "N*m", "psi", "mm"} <= set(memo) and len(memo) > 100
    units.seed_memo()  # once: a seeded memo is left as it is
    _forget_memo()
    assert units._memo() == memo
