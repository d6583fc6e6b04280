"""Random scenarios through the command line's path, judged by the physics (issue 9, property-based).

Hypothesis generates scenario mappings covering every option of the block and
the quarter car: slip parameterization, the three friction models (fixed; the
table with both interpolations and all three extrapolations; physical-signal
coefficients as constants or profiles over time or distance, linear or held),
compliance and tread inertia (with and without ``w_start``), both rolling
resistance models, drag, grades up and down, both initial traction states,
initial speeds at, above and below zero, torque programmes of drive and brake
with steps and ramps, normal forces with lift-off ramps and steps through
``F_vertical_threshold``, and ``stop_when = "stopped"``.

Each one is parsed by :func:`scenarios.format.parse_scenario` and run by
:func:`tiremodel.runner.simulate` in a guarded worker (tests/guarded_run.py),
and must either succeed or end in an error the scenario allows
(``ExtrapolationError`` under Error extrapolation, ``InconsistentStateError``
for a traction start given inconsistent speeds); its rows, partial ones
included, must break no invariant of :mod:`tiremodel.invariants`, its energy
balance must close and x and V_x stay finite. A failure prints the scenario
as TOML for ``tiremodel simulate``.

The examples are derandomized (the same on every machine and every run) and
not shrunk, so a failing engine costs one failing example, not a search; the
runs are short (0.3 to 1.5 s at 5 or 10 ms) to keep the three tests near a
minute of CPU together.
"""

from __future__ import annotations

from typing import Any

from hypothesis import HealthCheck, Phase, given, settings
from hypothesis import strategies as st

from guarded_run import RUNNER, problems, report

GRAVITY = 9.80665
TRACTION = "Tire is initially in traction"
SLIPPING = "Tire is initially slipping"
FIXED = "Fixed kinetic friction coefficient"
TABLE = "Table lookup kinetic friction coefficient"
SIGNAL = "Physical signal friction coefficients"
SAE = "Pressure and velocity dependent (SAE J2452)"

SETTINGS = dict(derandomize=True, database=None, deadline=None, print_blob=False,
                phases=(Phase.explicit, Phase.generate), suppress_health_check=[HealthCheck.too_slow])


def grid(lo: float, hi: float, step: float) -> st.SearchStrategy[float]:
    """Round numbers from lo to hi in steps (readable TOML, exact reproduction)."""
    n = int(round((hi - lo) / step))
    return st.integers(0, n).map(lambda k: float(f"{lo + k * step:.10g}"))


def profile(draw: Any, key: str, stop: float, values: st.SearchStrategy[float], *, n_max: int = 4,
            interpolation: str | None = None) -> dict[str, Any]:
    """A profile over ``key`` ("t" up to ``stop``, or "x") with 1 to ``n_max`` breakpoints."""
    n = draw(st.integers(1, n_max))
    span = stop if key == "t" else 15.0
    bps = sorted(draw(st.lists(grid(0.0, span, span / 200), min_size=n, max_size=n)))
    out: dict[str, Any] = {key: bps, "value": draw(st.lists(values, min_size=n, max_size=n))}
    out["interpolation"] = interpolation or draw(st.sampled_from(["linear", "previous"]))
    return out


@st.composite
def torque(draw: Any, stop: float) -> Any:
    """A constant, or a programme of drive and brake steps and ramps [N*m]."""
    values = grid(-3000.0, 3000.0, 50.0)
    if draw(st.booleans()):
        return draw(values)
    return profile(draw, "t", stop, values, n_max=5)


@st.composite
def normal_force(draw: Any, stop: float, weight: float) -> Any:
    """auto, a constant, or a lift-off through F_vertical_threshold (ramp or step) and back [N]."""
    kind = draw(st.sampled_from(["auto", "auto", "constant", "lift-off", "lift-off", "wander"]))
    if kind == "auto":
        return "auto"
    if kind == "constant":
        return draw(grid(0.5 * weight, 1.5 * weight, weight / 20))
    if kind == "wander":  # anything from pressing hard to pulling (N < 0)
        return profile(draw, "t", stop, grid(-200.0, 6000.0, 100.0), n_max=4)
    t0 = draw(grid(0.0, stop, stop / 20))
    ramp = draw(st.sampled_from([0.0, 0.01, 0.1]))
    low = draw(st.sampled_from([0.0, 5.0, -50.0]))
    hold = draw(grid(0.0, stop / 2, stop / 20))
    bps = [0.0, t0, t0 + ramp, t0 + ramp + hold, t0 + 2 * ramp + hold]
    vals = [weight, weight, low, low, weight]
    return {"t": [float(f"{b:.10g}") for b in bps], "value": vals,
            "interpolation": "previous" if ramp == 0.0 else "linear"}


@st.composite
def friction(draw: Any, model: str, absolute: bool, stop: float) -> tuple[dict[str, Any], dict[str, Any]]:
    """The [tire] friction keys of ``model`` and the [input] keys it needs."""
    mu_s = draw(grid(0.2, 1.1, 0.05))
    tire: dict[str, Any] = {"friction_model": model}
    inputs: dict[str, Any] = {}
    if model == FIXED:
        tire |= {"static_friction_coefficient": mu_s,
                 "kinetic_friction_coefficient": float(f"{mu_s * draw(grid(0.5, 0.95, 0.05)):.4g}")}
    elif model == TABLE:
        n = draw(st.integers(2, 6))
        top = (70.0 if absolute else 1.0) * draw(st.sampled_from([1.0, 1.0, 100.0]))  # wide tables for Error
        slips = sorted(set(draw(st.lists(grid(0.0, top, top / 100), min_size=n, max_size=n))))
        if len(slips) < 2:
            slips = [0.0, top]
        if draw(st.booleans()):  # a signed (asymmetric) table, evaluated at S itself
            slips = sorted({-s for s in slips[1:]} | set(slips))
        mus = draw(st.lists(grid(0.1, mu_s - 0.05, 0.01), min_size=len(slips), max_size=len(slips)))
        tire |= {"static_friction_coefficient": mu_s, "slip_vector": slips,
                 "kinetic_friction_coefficient_vector": mus,
                 "friction_interpolation_type": draw(st.sampled_from(["Linear", "Smooth"])),
                 "friction_extrapolation_type": draw(st.sampled_from(["Linear", "Nearest", "Error"]))}
    else:
        for key, lo, hi in (("mu_static", 0.2, 1.1), ("mu_kinetic", -0.1, 0.9)):  # corrections included
            kind = draw(st.sampled_from(["constant", "t", "x", "x"]))
            values = grid(lo, hi, 0.05)
            inputs[key] = draw(values) if kind == "constant" else profile(draw, kind, stop, values)
    return tire, inputs


@st.composite
def scenarios(draw: Any, model: str) -> dict[str, Any]:
    """A quarter-car scenario of friction ``model`` with every other option drawn."""
    stop = draw(grid(0.3, 1.5, 0.1))
    radius = draw(grid(0.25, 0.35, 0.01))
    absolute = draw(st.booleans())
    tire: dict[str, Any] = {"tire_radius": radius,
                            "slip_friction_parameterization": "Absolute" if absolute else "Relative",
                            "initial_traction_state": draw(st.sampled_from([TRACTION, SLIPPING]))}
    fr, inputs = draw(friction(model, absolute, stop))
    tire |= fr
    if draw(st.booleans()):
        tire["enable_compliance"] = True
        tire["k_longitudinal"] = draw(st.sampled_from([1e5, 3e5, 1e6, 3e6]))
        tire["C_longitudinal"] = draw(st.sampled_from([300.0, 1000.0, 3000.0]))
        if draw(st.booleans()):
            tire["enable_inertia"] = True
            tire["I_tire"] = draw(st.sampled_from([0.05, 0.2, 1.0]))
    if draw(st.booleans()):
        tire["enable_resistance"] = True
        if draw(st.booleans()):
            tire["rolling_resistance_parameterization"] = SAE
            tire["p_tire"] = draw(st.sampled_from(["32 psi", "2.5 bar", 180000.0]))
        else:
            tire["const_rolling_resistance_coefficient"] = draw(grid(0.005, 0.03, 0.005))
    if draw(st.integers(0, 3)) == 0:
        tire["v_traction_threshold"] = draw(st.sampled_from([0.002, 0.05]))
    if draw(st.integers(0, 3)) == 0:
        tire["F_vertical_threshold"] = draw(st.sampled_from([1.0, 200.0]))

    mass = draw(grid(200.0, 600.0, 50.0))
    vehicle: dict[str, Any] = {"mass": mass, "wheel_inertia": draw(grid(0.5, 2.0, 0.1))}
    if draw(st.booleans()):
        vehicle["drag_area"] = draw(grid(0.2, 0.8, 0.1))
    if draw(st.booleans()):
        vehicle["grade"] = draw(st.sampled_from(["-8 %", "-3 %", "3 %", "10 %", -0.05, 0.05]))
    vehicle["normal_force"] = draw(normal_force(stop, round(mass * GRAVITY, 2)))

    speed = draw(st.sampled_from([0.0, 0.0, -1.0, -3.0, 0.5, 5.0, 10.0, 20.0, 30.0]))
    initial: dict[str, Any] = {"speed": speed}
    wheel = draw(st.sampled_from(["auto", "auto", "auto", "locked", "spinning", "slower"]))
    if wheel != "auto":
        factor = {"locked": 0.0, "spinning": 1.5, "slower": 0.8}[wheel]
        initial["wheel_speed"] = float(f"{factor * speed / radius + (5.0 if wheel == 'spinning' else 0.0):.6g}")
    if tire.get("enable_inertia") and draw(st.booleans()):
        tire["w_start"] = draw(st.sampled_from(["auto-speed", 0.0, 30.0]))
        if tire["w_start"] == "auto-speed":  # a tread ring that starts rolling with the road
            tire["w_start"] = float(f"{speed / radius:.6g}")

    data = {"name": f"random {model}", "tire": tire, "vehicle": vehicle, "initial": initial,
            "input": {"torque": draw(torque(stop)), **inputs},
            "simulation": {"stop_time": stop, "output_step": draw(st.sampled_from([0.005, 0.01]))}}
    if draw(st.booleans()):
        data["simulation"]["stop_when"] = "stopped"
    return data


def allowed_errors(data: dict[str, Any]) -> frozenset[str]:
    """The errors that are a legitimate end of ``data``.

    ExtrapolationError under Error extrapolation; InconsistentStateError for a
    traction start whose wheel or tread speed is given (it may not roll with
    the road) or whose load needs more than the static limit at t = 0.
    """
    tire = data["tire"]
    out = set()
    if tire.get("friction_extrapolation_type") == "Error":
        out.add("ExtrapolationError")
    if tire["initial_traction_state"] == TRACTION:
        out.add("InconsistentStateError")
    return frozenset(out)


def required_error(data: dict[str, Any]) -> str:
    """InconsistentStateError when a traction start's slip velocity exceeds twice the tolerance.

    The slip velocity at t = 0 is the tread's: r*Omega_t - V_x with tread
    inertia (Omega_t = w_start when set), r*Omega - V_x otherwise (u = 0).
    """
    tire, initial = data["tire"], data["initial"]
    if tire["initial_traction_state"] != TRACTION:
        return ""
    r, v = tire["tire_radius"], initial["speed"]
    omega = initial.get("wheel_speed", v / r)
    if tire.get("enable_inertia"):
        omega = tire.get("w_start", omega)
    v_tol = tire.get("v_traction_threshold", 0.01)
    return "InconsistentStateError" if abs(r * omega - v) > 2 * v_tol else ""


def check(data: dict[str, Any]) -> None:
    found = problems(data, RUNNER.run(data), allowed_errors(data), required_error(data))
    assert not found, report(data, found)



@settings(max_examples=100, **SETTINGS)
@given(scenarios(FIXED))
def test_random_fixed_friction(data):
    check(data)



@settings(max_examples=100, **SETTINGS)
@given(scenarios(TABLE))
def test_random_table_friction(data):
    check(data)



@settings(max_examples=100, **SETTINGS)
@given(scenarios(SIGNAL))
def test_random_signal_friction(data):
    check(data)
