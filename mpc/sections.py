"""The sections of a scenario file that the controllers read: their keys, units and rules (no engine).

``[controller]`` (:data:`CONTROLLER_KEYS`, the road and the prior belief),
``[measurement]`` and the keys of ``[optimal_control]``. This module imports
only the unit layer, so that a scenario is checked, and a wrong unit in these
sections reported, before NumPy, CasADi or the controllers load.
"""

from __future__ import annotations

import enum
import math
from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

from tiremodel.errors import ParameterError, ScenarioError, nonnegative, require
from tiremodel.profiles import PLAUSIBLE
from tiremodel.units import Kind, to_si

__all__ = ["CONTROLLER_KEYS", "OPTIMAL_CONTROL_KEYS", "ROAD_KEYS", "BeliefPrior", "MeasurementSpec", "Road",
           "parse_measurement", "parse_road"]


class Road(enum.Enum):
    """What a controller is told about the road (control.md)."""

    ESTIMATED = "estimated"
    """Sensors only; the grip is estimated. The default, and every headline figure."""
    KNOWN = "known"
    """The oracle: the true mu_s, mu_k and N beside the same noisy sensors."""

    @classmethod
    def parse(cls, value: Any, name: str = "road") -> Road:
        """``"estimated"`` or ``"known"`` (any case)."""
        if isinstance(value, str):
            for member in cls:
                if value.strip().lower() == member.value:
                    return member
        raise ParameterError(name, value, "must be \"estimated\" or \"known\"")


@dataclass(frozen=True)
class BeliefPrior:
    """The belief an estimating controller starts from: ``initial_mu_static``, ``initial_mu_kinetic``.

    Defaults 0.9 / 0.7 (dry asphalt), never the ``[tire]`` coefficients.
    """

    mu_static: float = 0.9
    mu_kinetic: float = 0.7

    def __post_init__(self) -> None:
        if not (math.isfinite(self.mu_kinetic) and self.mu_kinetic > 0):
            raise ParameterError("initial_mu_kinetic", self.mu_kinetic, "must be > 0")
        if not (math.isfinite(self.mu_static) and self.mu_static > self.mu_kinetic):
            raise ParameterError("initial_mu_static", self.mu_static,
                                 f"must be > initial_mu_kinetic ({self.mu_kinetic:g})")


ROAD_KEYS: dict[str, Kind | type] = {"road": str, "initial_mu_static": Kind.DIMENSIONLESS,
                                     "initial_mu_kinetic": Kind.DIMENSIONLESS, "probe_interval": Kind.TIME}
"""The ``[controller]`` keys of every controller type about the road and the belief."""


def parse_road(cfg: Mapping[str, Any], file: str) -> tuple[Road, BeliefPrior]:
    """The road setting and the prior belief from a checked ``[controller]`` mapping (SI values).

    Raises
    ------
    ScenarioError
        ``controller.road`` is not ``"estimated"`` / ``"known"``, or the
        initial coefficients break ``initial_mu_static > initial_mu_kinetic > 0``.
    """
    try:
        road = Road.parse(cfg.get("road", Road.ESTIMATED.value))
        prior = BeliefPrior(cfg.get("initial_mu_static", 0.9), cfg.get("initial_mu_kinetic", 0.7))
    except ParameterError as exc:
        raise ScenarioError(f"controller.{exc.name}: {exc.value!r} {exc.rule}", file,
                            f"controller.{exc.name}") from None
    return road, prior


NOISE_BOUNDS = {"wheel_speed_noise": (PLAUSIBLE["Omega"], "rad/s"), "vehicle_speed_noise": (PLAUSIBLE["V_x"], "m/s"),
                "acceleration_noise": (1e4, "m/s^2")}
"""The largest standard deviation of each sensor's noise [SI]: the engine's largest speeds, a thousand g."""


@dataclass(frozen=True)
class MeasurementSpec:
    """The ``[measurement]`` section: white Gaussian noise, one draw per sample.

    Parameters
    ----------
    wheel_speed_noise : float
        Standard deviation on Omega [rad/s].
    vehicle_speed_noise : float
        On V_x [m/s].
    acceleration_noise : float
        On a_x [m/s^2].
    seed : int
        Of the noise generator.
    """

    wheel_speed_noise: float = 0.0
    vehicle_speed_noise: float = 0.0
    acceleration_noise: float = 0.0
    seed: int = 0

    def __post_init__(self) -> None:
        require(self, ("wheel_speed_noise", "vehicle_speed_noise", "acceleration_noise"), nonnegative,
                "must be >= 0 (a standard deviation)")
        for key, (bound, unit) in NOISE_BOUNDS.items():
            if getattr(self, key) > bound:
                raise ParameterError(key, getattr(self, key), f"is beyond the plausible range [0, {bound:g}] {unit} of a "
                                                               "sensor's noise; check its value and unit")
        if isinstance(self.seed, bool) or not isinstance(self.seed, int) or self.seed < 0:
            raise ParameterError("seed", self.seed, "must be a whole number >= 0")

    @property
    def noisy(self) -> bool:
        """True when any signal has noise."""
        return bool(self.wheel_speed_noise or self.vehicle_speed_noise or self.acceleration_noise)


_MEASUREMENT_KINDS = {"wheel_speed_noise": Kind.ANGULAR_VELOCITY, "vehicle_speed_noise": Kind.VELOCITY,
                      "acceleration_noise": Kind.ACCELERATION}


def parse_measurement(section: Mapping[str, Any], file: str) -> MeasurementSpec:
    """The ``[measurement]`` section of a scenario file as a :class:`MeasurementSpec`.

    Raises
    ------
    ScenarioError
        One line naming ``measurement.KEY``: an unknown key, a wrong unit, a
        negative standard deviation, a seed that is not a whole number.
    """
    values: dict[str, Any] = {}
    for key, raw in section.items():
        dotted = f"measurement.{key}"
        if key == "seed":
            whole = isinstance(raw, int) or (isinstance(raw, float) and raw.is_integer())  # 1.0 is whole
            if isinstance(raw, bool) or not whole or raw < 0:
                raise ScenarioError(f"{dotted}: {raw!r} must be a whole number >= 0", file, dotted)
            values[key] = int(raw)
            continue
        kind = _MEASUREMENT_KINDS.get(key)
        if kind is None:
            raise ScenarioError(f"{dotted}: unknown key; allowed: {', '.join([*_MEASUREMENT_KINDS, 'seed'])}",
                                file, dotted)
        try:
            values[key] = to_si(raw, kind, dotted)
        except ParameterError as exc:
            raise ScenarioError(f"{dotted}: {exc.value!r} {exc.rule}", file, dotted) from None
    try:
        return MeasurementSpec(**values)
    except ParameterError as exc:
        dotted = f"measurement.{exc.name}"
        raise ScenarioError(f"{dotted}: {section.get(exc.name)!r} {exc.rule}", file, dotted) from None


CONTROLLER_KEYS: dict[str, dict[str, Kind | type]] = {
    "mpc": {
        "type": str, "sample_time": Kind.TIME, "horizon": int, "weight_tracking": Kind.DIMENSIONLESS,
        "weight_rate": Kind.DIMENSIONLESS, "weight_slip": Kind.DIMENSIONLESS,
        "traction_margin": Kind.DIMENSIONLESS, "torque_rate_limit": Kind.TORQUE_RATE,
        "smoothing_rise": Kind.VELOCITY, "smoothing_decay": Kind.VELOCITY, "qp_solver": str, "iterations": int,
        "max_solve_time": Kind.TIME, "max_qp_iterations": int, "implementation": str,
        "qp_retry": str, "max_warm_iterations": int, **ROAD_KEYS,
    },
    "pi": {
        "type": str, "sample_time": Kind.TIME, "dump_fraction": Kind.DIMENSIONLESS,
        "reapply_fraction": Kind.DIMENSIONLESS, "reapply_rate": Kind.FREQUENCY, "ramp_doubling": Kind.TIME,
        **ROAD_KEYS,
    },
}
"""The keys each controller type takes in ``[controller]``, with the kind of their values."""

OPTIMAL_CONTROL_KEYS: dict[str, Kind | type] = {
    "objective": str, "max_brake_torque": Kind.TORQUE, "max_torque_rate": Kind.TORQUE_RATE, "intervals": int,
    "smoothing_rise": Kind.VELOCITY, "smoothing_decay": Kind.VELOCITY, "refine_tolerance": Kind.DIMENSIONLESS,
    "traction_margin": Kind.DIMENSIONLESS,
}
"""The keys of ``[optimal_control]`` with the kind of their values."""
