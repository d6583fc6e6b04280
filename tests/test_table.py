"""The kinetic-friction table law (tire-model.md, section 5) of ``tiremodel.table``."""

from __future__ import annotations

import casadi as ca
import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy.interpolate import Akima1DInterpolator

from tiremodel.errors import ParameterError
from tiremodel.options import Extrapolation, Interpolation
from tiremodel.table import FrictionTable, makima_slopes

DEFAULT = ([0.0, 0.02, 0.06, 0.15, 0.6, 1.0], [0.89, 0.88, 0.8, 0.75, 0.7, 0.7])
TABLES = {
    "default": DEFAULT,
    "negative": ([-1.0, -0.3, 0.0, 0.2, 0.9], [0.6, 0.8, 0.9, 0.85, 0.7]),
    "two-points": ([0.0, 1.0], [0.9, 0.7]),
    "two-points-negative": ([-0.5, 0.5], [0.6, 0.8]),
    "three-points": ([0.0, 0.1, 0.5], [0.8, 0.9, 0.6]),
    "three-points-negative": ([-2.0, -1.0, 3.0], [0.3, 0.9, 0.6]),
    "flat-runs": ([0.0, 0.1, 0.2, 0.3, 0.5, 0.8, 1.1], [0.9, 0.8, 0.8, 0.8, 0.7, 0.7, 0.7]),
    "constant": ([0.0, 0.5, 1.0, 1.5], [0.7, 0.7, 0.7, 0.7]),
    "collinear": ([0.0, 1.0, 2.0, 4.0], [0.9, 0.8, 0.7, 0.5]),
    "offset-symmetric": ([0.05, 0.2, 0.5, 1.0], [0.5, 0.9, 0.8, 0.75]),
    "uneven": ([-0.3, -0.299, 0.0, 0.001, 2.0], [0.5, 0.6, 0.9, 0.88, 0.4]),
}
SYMMETRIC = [name for name, (x, _) in TABLES.items() if x[0] >= 0.0]
INTERPOLATIONS = list(Interpolation)
EXTRAPOLATIONS = list(Extrapolation)
HELD = [Extrapolation.NEAREST, Extrapolation.ERROR]

tables = pytest.mark.parametrize("name", list(TABLES))
symmetric_tables = pytest.mark.parametrize("name", SYMMETRIC)
interpolations = pytest.mark.parametrize("interpolation", INTERPOLATIONS)
extrapolations = pytest.mark.parametrize("extrapolation", EXTRAPOLATIONS)
linear = pytest.mark.parametrize("interpolation", [Interpolation.LINEAR])
smooth = pytest.mark.parametrize("interpolation", [Interpolation.SMOOTH])
extrapolate_linearly = pytest.mark.parametrize("extrapolation", [Extrapolation.LINEAR])
hold = pytest.mark.parametrize("extrapolation", HELD)
error = pytest.mark.parametrize("extrapolation", [Extrapolation.ERROR])


@pytest.fixture
def table(name: str, interpolation: Interpolation, extrapolation: Extrapolation) -> FrictionTable:
    """The table ``name`` of :data:`TABLES` with the parametrized options."""
    x, y = TABLES[name]
    return FrictionTable(x, y, interpolation, extrapolation)


def xy(table: FrictionTable) -> tuple[np.ndarray, np.ndarray]:
    return np.array(table.breakpoints), np.array(table.values)


def makima(table: FrictionTable) -> Akima1DInterpolator:
    return Akima1DInterpolator(*xy(table), method="makima")


def inside(table: FrictionTable, count: int = 200) -> np.ndarray:
    """Random points of the range (seeded: the same for every test), then the breakpoints."""
    x, _ = xy(table)
    return np.concatenate([np.random.default_rng(count).uniform(x[0], x[-1], count), x])


def derivative(table: FrictionTable, s: np.ndarray, order: int = 1) -> np.ndarray:
    """The ``order``-th casadi derivative of the table law at each point of ``s``."""
    sym = ca.SX.sym("s")
    expression = table(sym)
    for _ in range(order):
        expression = ca.jacobian(expression, sym)
    law = ca.Function("law", [sym], [expression]).map(s.size)
    return np.asarray(law(s.reshape(1, -1))).ravel()


def end_slopes(table: FrictionTable) -> tuple[float, float]:
    """Slope the Linear extrapolation must continue with, left and right."""
    if table.interpolation is Interpolation.LINEAR:
        return table.slopes[0], table.slopes[-1]
    left, right = makima(table).derivative()(table.range)
    return left, right


def without_kink(table: FrictionTable, s: np.ndarray) -> np.ndarray:
    """``s`` without 0 for a symmetric table: there d|s|/ds is taken as 0."""
    return s[s != 0.0] if table.symmetric else s


# --- the law row by row -------------------------------------------------------


@tables
@interpolations
@extrapolations
def test_every_breakpoint_gives_its_table_value(table):
    x, y = xy(table)
    np.testing.assert_array_equal(table(x), y)


@tables
@linear
@extrapolations
def test_linear_between_breakpoints_is_numpy_interp(table):
    s = inside(table)
    np.testing.assert_allclose(table(s), np.interp(s, *xy(table)), rtol=0, atol=1e-14)


@tables
@smooth
@extrapolations
def test_smooth_inside_range_is_scipy_makima(table):
    s = inside(table)
    np.testing.assert_allclose(table(s), makima(table)(s), rtol=0, atol=1e-12)


@tables
@smooth
@extrapolate_linearly
def test_smooth_slopes_are_scipy_makima_slopes(table):
    x, y = xy(table)
    reference = makima(table)
    slopes = makima_slopes(x, y)
    np.testing.assert_array_equal(slopes[:-1], reference.c[2])
    np.testing.assert_array_equal(table.slopes, slopes)
    np.testing.assert_allclose(slopes, reference.derivative()(x), rtol=1e-12, atol=1e-12)


@tables
@smooth
@extrapolations
def test_smooth_jacobian_inside_range_is_scipy_derivative(table):
    s = without_kink(table, inside(table))
    if table.extrapolation is not Extrapolation.LINEAR:
        s = s[s < table.range[1]]  # the last breakpoint starts the held piece
    expected = makima(table).derivative()(s)
    np.testing.assert_allclose(derivative(table, s), expected, rtol=1e-9, atol=1e-9)


@tables
@interpolations
@extrapolations
def test_extrapolation_beyond_both_ends(table):
    x, y = xy(table)
    distance = np.array([1e-9, 0.01, 0.5, 3.0, 1e3])
    left, right = end_slopes(table)
    linear = table.extrapolation is Extrapolation.LINEAR
    expected_right = y[-1] + (right * distance if linear else 0.0)
    np.testing.assert_allclose(table(x[-1] + distance), expected_right, rtol=1e-12, atol=1e-12)
    if not table.symmetric:
        expected_left = y[0] - (left * distance if linear else 0.0)
        np.testing.assert_allclose(table(x[0] - distance), expected_left, rtol=1e-12, atol=1e-12)


@pytest.mark.parametrize("name", ["offset-symmetric"])
@interpolations
@hold
def test_symmetric_table_with_positive_first_breakpoint_holds_below_it(table):
    np.testing.assert_array_equal(table(np.linspace(-0.05, 0.05, 11)), 0.5)


@tables
@interpolations
@error
def test_error_extrapolation_holds_and_margin_is_negative_outside(table):
    x, y = xy(table)
    above = [x[-1] + 1e-6, x[-1] + 10.0]
    outside = np.array(above + ([] if table.symmetric else [x[0] - 1e-6, x[0] - 10.0]))
    assert np.all(table.in_range_margin(outside) < 0.0)
    assert not np.any(table.in_range(outside))
    np.testing.assert_array_equal(table(np.array(above)), y[-1])
    assert table.in_range_margin(x[-1]) == 0.0
    assert np.all(table.in_range_margin(inside(table)[: -x.size]) > 0.0)
    assert np.all(table.in_range(x))


@symmetric_tables
@linear
@error
def test_symmetric_margin_is_positive_at_zero_slip_when_range_starts_at_zero(table):
    first, last = table.range
    assert table.symmetric
    assert table.in_range_margin(0.0) == (last if first == 0.0 else -first)
    assert table.in_range_margin(-(last + 1.0)) < 0.0


@symmetric_tables
@interpolations
@extrapolations
def test_symmetric_table_is_even_in_slip(table):
    s = np.concatenate([inside(table), [0.0, 2.0, 50.0]])
    np.testing.assert_array_equal(table(-s), table(s))
    np.testing.assert_array_equal(table.in_range_margin(-s), table.in_range_margin(s))


@pytest.mark.parametrize("name", sorted(set(TABLES) - set(SYMMETRIC)))
@linear
@extrapolate_linearly
def test_table_with_a_negative_breakpoint_is_not_symmetric(table):
    x, y = xy(table)
    assert not table.symmetric
    assert table.range == (x[0], x[-1])
    assert table(x[0] - 1.0) != table(1.0 - x[0])


# --- input kinds and derivatives -------------------------------------------------


@tables
@interpolations
@extrapolations
def test_sx_mx_dm_float_and_array_inputs_agree(table):
    first, last = table.range
    s = np.concatenate([inside(table, 5), [first - 1.0, last + 1.0, 0.0, -last - 0.5]])
    sx, mx = ca.SX.sym("s"), ca.MX.sym("s")
    row = s.reshape(1, -1)
    results = [
        np.asarray(ca.Function("sx", [sx], [table(sx)]).map(s.size)(row)).ravel(),
        np.asarray(ca.Function("mx", [mx], [table(mx)]).map(s.size)(row)).ravel(),
        np.asarray(table.casadi_function().map(s.size)(row)).ravel(),
        np.asarray(table(ca.DM(s))).ravel(),
        np.array([table(float(v)) for v in s]),
    ]
    for result in results:
        np.testing.assert_allclose(result, table(s), rtol=0, atol=1e-15)
    assert isinstance(table(0.3), float)
    assert isinstance(table.evaluate(ca.DM(0.3)), ca.DM)
    assert isinstance(table(sx), ca.SX) and isinstance(table(mx), ca.MX)
    assert table(np.zeros((2, 3))).shape == (2, 3)


@tables
@interpolations
@extrapolations
def test_value_and_jacobian_are_finite_at_breakpoints_and_zero(table):
    x, _ = xy(table)
    s = np.concatenate([x, -x, [0.0, -0.0]])
    sym = ca.MX.sym("s")
    function = ca.Function("f", [sym], [table(sym), ca.jacobian(table(sym), sym)]).map(s.size)
    value, slope = (np.asarray(out).ravel() for out in function(s.reshape(1, -1)))
    assert np.all(np.isfinite(value)) and np.all(np.isfinite(slope))
    assert np.all(np.isfinite(derivative(table, s)))


@tables
@smooth
@extrapolations
def test_smooth_first_derivative_is_continuous_across_breakpoints(table):
    x, _ = xy(table)
    nodes = without_kink(table, x if table.extrapolation is Extrapolation.LINEAR else x[1:-1])
    if nodes.size == 0:
        pytest.skip("no breakpoint where the derivative must be continuous")
    step = 1e-7
    at, left, right = (derivative(table, nodes + offset) for offset in (0.0, -step, step))
    forward = (table(nodes + step) - table(nodes)) / step
    backward = (table(nodes) - table(nodes - step)) / step
    bound = [
        np.maximum(*(np.abs(derivative(table, nodes + offset, order)) for offset in (-step, step)))
        for order in (2, 3)
    ]
    # |f'(x +- step) - f'(x)| <= step * max |f''| over the step; a jump is O(slope), not O(step)
    tolerance = 1e-8 * (1.0 + np.abs(at)) + 2.0 * (step * bound[0] + step**2 * bound[1])
    for one_sided in (left, right, forward, backward):
        assert np.all(np.abs(one_sided - at) <= tolerance), (one_sided, at, tolerance)


@tables
@linear
@extrapolate_linearly
def test_linear_jacobian_is_the_slope_of_the_segment_that_starts_there(table):
    x, _ = xy(table)
    slopes = np.append(table.slopes, table.slopes[-1])
    keep = (x != 0.0) | (not table.symmetric)  # d|s|/ds is taken as 0 at s = 0
    np.testing.assert_allclose(derivative(table, x[keep]), slopes[keep], rtol=1e-14)


def test_symmetric_jacobian_at_zero_slip_is_zero():
    table = FrictionTable(*DEFAULT, Interpolation.SMOOTH, Extrapolation.LINEAR)
    np.testing.assert_array_equal(derivative(table, np.array([0.0])), [0.0])


def test_casadi_function_names():
    function = FrictionTable(*DEFAULT).casadi_function("mu")
    assert function.name() == "mu"
    assert function.name_in() == ["S"] and function.name_out() == ["mu_k"]
    assert FrictionTable(*DEFAULT).casadi_function().name() == "mu_k_table"


# --- facts worth knowing about makima ------------------------------------------------


def test_default_smooth_table_leaves_the_value_range_as_makima_does():
    """makima's end slopes come from extrapolated secants: the default curve rises
    above 0.89 just after 0, dips below 0.7 before 1.0 and, with Linear
    extrapolation, climbs beyond 1.0. The caller clamps to [0, mu_s]."""
    table = FrictionTable(*DEFAULT, Interpolation.SMOOTH, Extrapolation.LINEAR)
    s = np.linspace(0.0, 1.0, 2001)
    assert table.slopes[0] == pytest.approx(0.1875) and table.slopes[-1] == pytest.approx(1 / 24)
    assert 0.89 < table(s).max() < 0.8903
    assert 0.6968 < table(s).min() < 0.7
    assert table(2.0) == pytest.approx(0.7 + 1 / 24)


def test_makima_can_overshoot_monotone_data():
    x, y = [0.0, 1.5, 1.51, 3.5], [1.4, 1.5, 8.8, 8.9]
    table = FrictionTable(x, y, Interpolation.SMOOTH)
    s = np.linspace(x[0], x[-1], 3001)
    np.testing.assert_allclose(table(s), Akima1DInterpolator(x, y, method="makima")(s), atol=1e-12)
    assert table(s).max() > max(y) or table(s).min() < min(y)


# --- construction ------------------------------------------------------------------


@pytest.mark.parametrize(
    ("breakpoints", "values", "parameter"),
    [
        ([0.0], [0.9], "slip_vector"),
        ([0.0, 0.0, 1.0], [0.9, 0.8, 0.7], "slip_vector"),
        ([0.0, 1.0, 0.5], [0.9, 0.8, 0.7], "slip_vector"),
        ([0.0, np.nan], [0.9, 0.8], "slip_vector"),
        ([[0.0, 1.0]], [0.9, 0.8], "slip_vector"),
        (["a", "b"], [0.9, 0.8], "slip_vector"),
        ([0.0, 1.0], [0.9, 0.8, 0.7], "kinetic_friction_coefficient_vector"),
        ([0.0, 1.0], [0.9, np.inf], "kinetic_friction_coefficient_vector"),
    ],
)
def test_bad_tables_are_rejected_naming_the_parameter(breakpoints, values, parameter):
    with pytest.raises(ParameterError) as raised:
        FrictionTable(breakpoints, values)
    assert raised.value.name == parameter


def test_options_may_be_given_as_strings_and_the_table_is_a_value():
    table = FrictionTable(np.array(DEFAULT[0]), DEFAULT[1], "smooth", "nearest")
    same = FrictionTable(*DEFAULT, Interpolation.SMOOTH, Extrapolation.NEAREST)
    assert table.interpolation is Interpolation.SMOOTH
    assert table.extrapolation is Extrapolation.NEAREST
    assert table == same and hash(table) == hash(same)
    assert table.breakpoints == tuple(DEFAULT[0]) and table.range == (0.0, 1.0)
    assert not table.slopes.flags.writeable
    with pytest.raises(ParameterError):
        FrictionTable(*DEFAULT, "cubic")


# --- properties ----------------------------------------------------------------------

PROPERTY = settings(max_examples=60, deadline=None, database=None)
fractions = st.floats(0.0, 1.0)
options = st.tuples(st.sampled_from(INTERPOLATIONS), st.sampled_from(EXTRAPOLATIONS))


@st.composite
def random_tables(draw, min_points: int = 2, max_points: int = 8):
    count = draw(st.integers(min_points, max_points))
    start = draw(st.floats(-5.0, 5.0))
    gaps = draw(st.lists(st.floats(1e-3, 5.0), min_size=count - 1, max_size=count - 1))
    values = draw(st.lists(st.floats(0.01, 2.0), min_size=count, max_size=count))
    return start + np.concatenate([[0.0], np.cumsum(gaps)]), np.array(values)


@PROPERTY
@given(random_tables(), st.data())
def test_property_linear_stays_between_the_neighbours(table_data, data):
    x, y = table_data
    law = FrictionTable(x, y, Interpolation.LINEAR, data.draw(st.sampled_from(EXTRAPOLATIONS)))
    k = data.draw(st.integers(0, x.size - 2))
    s = x[k] + data.draw(fractions) * (x[k + 1] - x[k])
    value = law(min(s, x[k + 1]))
    assert min(y[k], y[k + 1]) - 1e-12 <= value <= max(y[k], y[k + 1]) + 1e-12


@PROPERTY
@given(random_tables(), options, st.floats(-1e100, 1e100))
def test_property_value_and_jacobian_are_finite_for_finite_slip(table_data, option, s):
    law = FrictionTable(*table_data, *option)
    assert np.isfinite(law(s)) and np.isfinite(derivative(law, np.array([s]))[0])


@PROPERTY
@given(random_tables(), st.lists(fractions, min_size=1, max_size=20))
def test_property_smooth_is_scipy_makima(table_data, positions):
    x, y = table_data
    s = x[0] + np.array(positions) * (x[-1] - x[0])
    reference = Akima1DInterpolator(x, y, method="makima")(s)
    law = FrictionTable(x, y, Interpolation.SMOOTH)
    np.testing.assert_allclose(law(s), reference, rtol=0, atol=1e-11)


@PROPERTY
@given(random_tables(min_points=3))
def test_property_interior_makima_slopes_lie_between_the_adjacent_secants(table_data):
    x, y = table_data
    secant = np.diff(y) / np.diff(x)
    interior = FrictionTable(x, y, Interpolation.SMOOTH).slopes[1:-1]
    slack = 1e-8 * np.max(np.abs(secant))  # scipy's fill slope where f1 + f2 <= 1e-9 max
    assert np.all(interior >= np.minimum(secant[:-1], secant[1:]) - slack)
    assert np.all(interior <= np.maximum(secant[:-1], secant[1:]) + slack)


@PROPERTY
@given(random_tables(max_points=5), random_tables(min_points=3, max_points=3), st.data())
def test_property_smooth_is_flat_on_a_run_of_three_equal_values(head, run, data):
    x = np.concatenate([head[0], head[0][-1] + 1e-3 + run[0] - run[0][0]])
    y = np.concatenate([head[1], np.full(3, run[1][0])])
    law = FrictionTable(x, y, Interpolation.SMOOTH, data.draw(st.sampled_from(EXTRAPOLATIONS)))
    s = x[-3] + np.array(data.draw(st.lists(fractions, min_size=1, max_size=10))) * (x[-1] - x[-3])
    np.testing.assert_allclose(law(s), y[-1], rtol=0, atol=1e-9)
