"""The scenario file format: TOML to a typed :class:`~tiremodel.scenario.Scenario` (scenario-format.md).

Every error names the file and the dotted key (``vehicle.mass``) and says what
is wrong, as one line; it is a :class:`~tiremodel.errors.ScenarioError`.

Every value is read and converted (units, profiles) before the engine's modules
are imported to build the plant and the initial state: they load CasADi and
NumPy, and a bad input is reported without them.
"""

from __future__ import annotations

import copy
import warnings
from collections.abc import Mapping
from pathlib import Path
from typing import TYPE_CHECKING, Any

from tiremodel.errors import ParameterError, ScenarioError, spell, suggest
from tiremodel.options import FrictionModel
from tiremodel.parameters import IgnoredParameterWarning, TireParameters
from tiremodel.profiles import PLAUSIBLE as ENGINE_PLAUSIBLE
from tiremodel.profiles import Basis, Profile, ProfileInterpolation
from tiremodel.scenario import Scenario, read_section
from tiremodel.units import Kind, to_si, vector_to_si

from .expect import parse_expectations
from .reading import SECTIONS, check_sections, read_toml

if TYPE_CHECKING:
    from tiremodel.plants import VehicleParameters

__all__ = ["SECTIONS", "Scenario", "load_scenario", "parse_scenario", "read_section", "read_toml", "with_override"]

PLAUSIBLE: dict[str, tuple[float, float, str]] = {
    "tire.tire_radius": (1e-3, 10.0, "m"),
    # a carcass's stiffness (a car's tire 1e5 to 1e7, a steel wheel on rail 1e9): beyond, the carcass's period is
    # microseconds and a run takes minutes to end in IDAS's failure (k 1e12 with C 1e-6: 184 s for 0.04 s)
    "tire.k_longitudinal": (1.0, 1e9, "N/m"),
    "tire.C_longitudinal": (0.0, 1e7, "N*s/m"),
    "vehicle.mass": (1e-3, 1e6, "kg"),
    "vehicle.wheel_inertia": (1e-6, 1e5, "kg*m^2"),
    "vehicle.drag_area": (0.0, 1e3, "m^2"),
    "vehicle.air_density": (1e-3, 1e2, "kg/m^3"),
    "vehicle.grade": (-10.0, 10.0, "(rise over run)"),
    "initial.speed": (-ENGINE_PLAUSIBLE["V_x"], ENGINE_PLAUSIBLE["V_x"], "m/s"),  # the engine's own bounds
    "initial.wheel_speed": (-ENGINE_PLAUSIBLE["Omega"], ENGINE_PLAUSIBLE["Omega"], "rad/s"),
    "simulation.stop_time": (0.0, 1e7, "s"),
}
"""Plausibility bounds [SI] of physical quantities: a value outside (a unit slip, 1e300) is bad input naming
its key, before it overflows the model's arithmetic."""


def _plausible(scn: Scenario, data: Mapping[str, Any]) -> None:
    vehicle = scn.vehicle
    values = {
        "tire.tire_radius": scn.tire.tire_radius,
        "tire.k_longitudinal": scn.tire.k_longitudinal if scn.tire.enable_compliance else None,
        "tire.C_longitudinal": scn.tire.C_longitudinal if scn.tire.enable_compliance else None,
        "vehicle.mass": vehicle.mass if vehicle else None,
        "vehicle.wheel_inertia": vehicle.wheel_inertia if vehicle else None,
        "vehicle.drag_area": vehicle.drag_area if vehicle else None,
        "vehicle.air_density": vehicle.air_density if vehicle else None,
        "vehicle.grade": vehicle.grade if vehicle else None,
        "initial.speed": scn.initial.speed,
        "initial.wheel_speed": scn.initial.wheel_speed,
        "simulation.stop_time": scn.stop_time,
    }
    for key, value in values.items():
        lo, hi, unit = PLAUSIBLE[key]
        if value is not None and not lo <= value <= hi:
            section, name = key.split(".")
            raw = data.get(section, {}).get(name, value)
            given = f"{value:.6g} {unit}" if isinstance(raw, (int, float)) else f"{spell(raw)} = {value:.6g} {unit}"
            raise ScenarioError(f"{key}: {given} is outside the plausible range [{lo:g}, {hi:g}] {unit}; check its "
                                "value and unit", scn.file, key)
    # the inputs, against the engine's own bounds (which would refuse them naming the channel, not the key)
    place = "rig" if "rig" in data else "vehicle"
    keys = {"T": ("input.torque", "N*m"), "N": (f"{place}.normal_force", "N"), "mu_s": ("input.mu_static", ""),
            "mu_k": ("input.mu_kinetic", ""), "V_x": ("rig.speed", "m/s"), "Omega": ("rig.wheel_speed", "rad/s")}
    for ch, prof in scn.inputs.items():
        bound = ENGINE_PLAUSIBLE.get(ch)
        worst = max(range(len(prof.values)), key=lambda i: abs(prof.values[i]))
        if bound is None or ch not in keys or abs(prof.values[worst]) <= bound:
            continue
        key, unit = keys[ch]
        at = "" if len(prof.values) == 1 else (
            f" (at {'x' if prof.basis is Basis.DISTANCE else 't'} = {prof.breakpoints[worst]:g} "
            f"{'m' if prof.basis is Basis.DISTANCE else 's'})")
        raise ScenarioError(f"{key}: {prof.values[worst]:.6g}{' ' + unit if unit else ''}{at} is outside the plausible "
                            f"range [{-bound:g}, {bound:g}]{' ' + unit if unit else ''}; check its value and unit",
                            scn.file, key)


def load_scenario(path: str | Path) -> Scenario:
    """Read and check a scenario file.

    Raises
    ------
    ScenarioError
        Missing file, TOML syntax error, unknown key, wrong unit, broken rule.
    """
    file = str(path)
    data = read_toml(path)
    return parse_scenario(data, file)


def with_override(data: Mapping[str, Any], key: str, value: Any, file: str = "") -> dict[str, Any]:
    """A copy of the scenario data with ``section.field`` set to ``value``."""
    out = copy.deepcopy(dict(data))
    parts = key.split(".")
    if len(parts) != 2 or not all(parts):
        raise ScenarioError(f"grid key {key!r}: expected section.field, such as tire.static_friction_coefficient",
                            file, key)
    section, name = parts
    if section not in SECTIONS or SECTIONS[section] is None and section not in ("tire", "optimal_control",
                                                                               "controller", "measurement", "expect"):
        raise ScenarioError(f"grid key {key!r}: unknown section {section!r}", file, key)
    out.setdefault(section, {})
    if not isinstance(out[section], dict):
        raise ScenarioError(f"grid key {key!r}: {section} is not a table", file, key)
    out[section][name] = value
    return out


# -- parsing ------------------------------------------------------------------------------
class _Reader:
    def __init__(self, data: Mapping[str, Any], file: str) -> None:
        self.data = data
        self.file = file

    def fail(self, key: str, message: str) -> ScenarioError:
        return ScenarioError(f"{key}: {message}", self.file, key)

    def section(self, name: str, required: bool = False) -> dict[str, Any]:
        sec = self.data.get(name)
        if sec is None:
            if required:
                raise self.fail(name, f"the [{name}] section is missing")
            return {}
        if not isinstance(sec, dict):
            raise self.fail(name, f"must be a table [{name}], not {type(sec).__name__}")
        allowed = SECTIONS.get(name)
        if allowed is not None:
            for key in sec:
                if key not in allowed:
                    raise self.fail(f"{name}.{key}", "unknown key" + suggest(key, allowed))
        return sec

    def quantity(self, sec: str, key: str, kind: Kind, default: Any = None, *, positive: bool = False,
                 nonneg: bool = False) -> float:
        raw = self.data.get(sec, {}).get(key, default)
        name = f"{sec}.{key}"
        if raw is None:
            raise self.fail(name, "is required")
        try:
            value = to_si(raw, kind, name)
        except ParameterError as exc:
            raise self.fail(name, f"{raw!r} {exc.rule}") from None
        if positive and not value > 0:
            raise self.fail(name, f"{raw!r} must be > 0")
        if nonneg and not value >= 0:
            raise self.fail(name, f"{raw!r} must be >= 0")
        return value

    def profile(self, sec: str, key: str, kind: Kind, *, distance_ok: bool = False) -> Profile | None:
        raw = self.data.get(sec, {}).get(key)
        name = f"{sec}.{key}"
        if raw is None:
            return None
        if not isinstance(raw, dict):
            return Profile.constant(self.quantity(sec, key, kind))
        allowed = ("t", "x", "value", "unit", "interpolation")
        for k in raw:
            if k not in allowed:
                raise self.fail(f"{name}.{k}", "unknown key in a profile" + suggest(k, allowed))
        if ("t" in raw) == ("x" in raw):
            raise self.fail(name, "a profile needs breakpoints over time (t = [...]) or distance (x = [...]), "
                                  "exactly one of them")
        basis = Basis.TIME if "t" in raw else Basis.DISTANCE
        if basis is Basis.DISTANCE and not distance_ok:
            raise self.fail(name, "cannot be given over distance (x = [...]); use t = [...]")
        bkey = basis.value
        try:
            breaks = vector_to_si(raw[bkey], Kind.TIME if basis is Basis.TIME else Kind.LENGTH, f"{name}.{bkey}")
        except ParameterError as exc:
            raise self.fail(f"{name}.{bkey}", exc.rule) from None
        if "value" not in raw:
            raise self.fail(f"{name}.value", "is required in a profile")
        values_raw = raw["value"]
        if "unit" in raw:
            if not isinstance(raw["unit"], str):
                raise self.fail(f"{name}.unit", f"{raw['unit']!r} must be a string such as \"N*m\"")
            values_raw = {"value": values_raw, "unit": raw["unit"]}
        try:
            values = vector_to_si(values_raw, kind, f"{name}.value")
        except ParameterError as exc:
            raise self.fail(f"{name}.value", exc.rule) from None
        if len(values) != len(breaks):
            raise self.fail(name, f"has {len(breaks)} breakpoints but {len(values)} values")
        if len(breaks) == 0:
            raise self.fail(name, "needs at least one breakpoint")
        if any(b2 < b1 for b1, b2 in zip(breaks, breaks[1:])):
            raise self.fail(f"{name}.{bkey}", f"breakpoints {list(raw[bkey])} must be non-decreasing")
        interp_raw = raw.get("interpolation", "linear")
        try:
            interp = ProfileInterpolation(str(interp_raw).lower())
        except ValueError:
            raise self.fail(f"{name}.interpolation", f"{interp_raw!r} must be \"linear\" or \"previous\"") from None
        return Profile(tuple(breaks), tuple(values), interp, basis)


def parse_scenario(data: Mapping[str, Any], file: str = "<scenario>") -> Scenario:
    """Check scenario data as read from TOML and return a :class:`Scenario`.

    Parameters
    ----------
    data : mapping
        The parsed TOML document.
    file : str
        Its name, for messages.

    Raises
    ------
    ScenarioError
        For any bad input, naming the file and the key.
    """
    rd = _Reader(data, file)
    check_sections(data, file)
    name = data.get("name", Path(file).stem)
    if not isinstance(name, str):
        raise rd.fail("name", f"{name!r} must be a string")
    if not isinstance(data.get("description", ""), str):
        raise rd.fail("description", f"{data['description']!r} must be a string")

    # tire ---------------------------------------------------------------------------------
    tire_raw = rd.section("tire")
    notes: list[str] = []
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always", IgnoredParameterWarning)
        try:
            tire = TireParameters.from_mapping(tire_raw)
        except ParameterError as exc:
            raise rd.fail(f"tire.{exc.name}", f"{spell(exc.value)}: {exc.rule}") from None
    for w in caught:
        if issubclass(w.category, IgnoredParameterWarning):
            notes.append(f"{file}: tire.{w.message}")

    # plant --------------------------------------------------------------------------------
    has_vehicle, has_rig = "vehicle" in data, "rig" in data
    if has_vehicle and has_rig:
        raise rd.fail("rig", "a scenario has either a [vehicle] (quarter car) or a [rig] (test rig), not both")
    inputs: dict[str, Profile] = {}
    vehicle_values: dict[str, float] = {}
    normal: Profile | None = None  # the quarter car's, None for "auto" (its weight)
    speed, omega = 0.0, None
    initial_sec = rd.section("initial")
    input_sec = rd.section("input")
    if has_rig:
        rd.section("rig")
        for key, ch, kind in (("speed", "V_x", Kind.VELOCITY), ("wheel_speed", "Omega", Kind.ANGULAR_VELOCITY)):
            prof = rd.profile("rig", key, kind)
            if prof is None:
                raise rd.fail(f"rig.{key}", "is required on the test rig (a value or a profile over time)")
            inputs[ch] = prof
        normal = rd.profile("rig", "normal_force", Kind.FORCE)
        if normal is None:
            raise rd.fail("rig.normal_force", "is required on the test rig")
        inputs["N"] = normal
        if initial_sec:
            raise rd.fail("initial", "the test rig prescribes V_x and Omega; remove [initial]")
        if "torque" in input_sec:
            raise rd.fail("input.torque", "the test rig prescribes Omega; it takes no torque")
    else:
        rd.section("vehicle", required=True)
        vehicle_values = {
            "mass": rd.quantity("vehicle", "mass", Kind.MASS, positive=True),
            "wheel_inertia": rd.quantity("vehicle", "wheel_inertia", Kind.INERTIA, positive=True),
            "drag_area": rd.quantity("vehicle", "drag_area", Kind.AREA, 0.0, nonneg=True),
            "air_density": rd.quantity("vehicle", "air_density", Kind.DENSITY, 1.2, positive=True),
            "grade": rd.quantity("vehicle", "grade", Kind.DIMENSIONLESS, 0.0),
        }
        nf = data["vehicle"].get("normal_force", "auto")
        if not (isinstance(nf, str) and nf.strip().lower() == "auto"):
            normal = rd.profile("vehicle", "normal_force", Kind.FORCE)
        speed = rd.quantity("initial", "speed", Kind.VELOCITY, 0.0)
        ws = initial_sec.get("wheel_speed", "auto")
        if not (isinstance(ws, str) and ws.strip().lower() == "auto"):
            omega = rd.quantity("initial", "wheel_speed", Kind.ANGULAR_VELOCITY)
        torque = rd.profile("input", "torque", Kind.TORQUE)
        inputs["T"] = torque if torque is not None else Profile.constant(0.0)

    for key, ch in (("mu_static", "mu_s"), ("mu_kinetic", "mu_k")):
        prof = rd.profile("input", key, Kind.DIMENSIONLESS, distance_ok=True)
        if prof is not None:
            if tire.friction_model is not FrictionModel.SIGNAL:
                notes.append(f"{file}: input.{key} is ignored: only used when tire.friction_model is "
                             f"\"{FrictionModel.SIGNAL.value}\"")
            inputs[ch] = prof
        elif tire.friction_model is FrictionModel.SIGNAL:
            raise rd.fail(f"input.{key}", f"is required when tire.friction_model is \"{FrictionModel.SIGNAL.value}\" "
                                          "(a value or a profile over t or x)")

    # simulation ---------------------------------------------------------------------------
    sim = rd.section("simulation")
    has_oc = "optimal_control" in data
    stop_time = rd.quantity("simulation", "stop_time", Kind.TIME, None if not has_oc else 10.0, positive=True)
    output_step = rd.quantity("simulation", "output_step", Kind.TIME, "1 ms", positive=True)
    if output_step > stop_time:
        raise rd.fail("simulation.output_step", f"{sim.get('output_step')!r} is longer than stop_time")
    if stop_time / output_step > 5_000_000:
        raise rd.fail("simulation.output_step", "asks for more than 5 million output rows")
    stop_when = sim.get("stop_when")
    if stop_when is not None and stop_when != "stopped":
        raise rd.fail("simulation.stop_when", f"{stop_when!r} must be \"stopped\" (or absent)")
    if stop_when == "stopped" and has_rig:
        raise rd.fail("simulation.stop_when", "does not apply to the test rig")
    reltol = rd.quantity("simulation", "reltol", Kind.DIMENSIONLESS, 1e-9, positive=True)
    if not reltol < 1e-2:
        raise rd.fail("simulation.reltol", f"{reltol!r} must be < 0.01")

    controller = rd.section("controller")
    ctype = str(controller.get("type", "none")).lower()
    if ctype not in ("none", "pi", "mpc"):
        raise rd.fail("controller.type", f"{controller.get('type')!r} must be \"mpc\", \"pi\" or \"none\"")
    if ctype != "none" and has_rig:
        raise rd.fail("controller.type", "a controller needs the quarter car, not the test rig")
    measurement = rd.section("measurement")
    if measurement and ctype == "none":
        notes.append(f"{file}: [measurement] is ignored: there is no controller to read the sensors")
    expect = rd.section("expect")
    # its bounds and their units (checked again by dispatch.validate)
    parse_expectations(expect, file, slip_kind=tire.slip_kind)
    optimal_control = rd.section("optimal_control")
    from .dispatch import validate_sections  # the controllers' sections: their keys and units, no engine

    validate_sections(controller, measurement, optimal_control, file)

    # the model: every value is read and converted, the engine's modules (CasADi) load now ---------
    from tiremodel.hybrid import InitialState

    vehicle: VehicleParameters | None = None
    if vehicle_values:
        from tiremodel.plants import VehicleParameters

        try:
            vehicle = VehicleParameters(**vehicle_values)
        except ParameterError as exc:
            raise rd.fail(f"vehicle.{exc.name}", f"{spell(exc.value)}: {exc.rule}") from None
        inputs = {"N": normal if normal is not None else Profile.constant(vehicle.default_normal_force), **inputs}
    initial = InitialState(speed=speed, wheel_speed=omega)

    scn = Scenario(
        file=file, name=name, tire=tire, vehicle=vehicle, initial=initial, inputs=inputs,
        stop_time=stop_time, output_step=output_step, stop_when_stopped=stop_when == "stopped", reltol=reltol,
        controller=dict(controller), measurement=dict(measurement), optimal_control=dict(optimal_control),
        expect=dict(expect),
        data=copy.deepcopy(dict(data)), warnings=tuple(notes),
    )
    _plausible(scn, data)
    return scn
