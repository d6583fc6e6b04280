"""What a controller sees: the sensors of control.md, built in one place.

Every sample the closed loop calls :meth:`Sensors.measure` with the plant's
state and inputs by name (the hybrid simulator's measurement dict). It returns
a :class:`Measurement`: the wheel speed ``Omega``, the hub speed ``V_x`` and
the hub acceleration ``a_x``, each with white Gaussian noise drawn from one
seeded generator (the same seed gives the same run, bit for bit), and the
driver's demand. The road (``mu_s``, ``mu_k`` and the true ``N``) is in it
only with ``road = "known"``, the oracle. No controller reads the scenario's
inputs: this module is the one place that does.

``a_x`` is ``dV_x/dt`` of the hub at the sample instant, under the torque
held over the last sample: the hybrid simulator's own (its ``measure`` gives
it from the plant's equations in the current mode, compliance included).
"""

from __future__ import annotations

import enum
import math
from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

import numpy as np

from tiremodel import Tire, VehicleParameters
from tiremodel.errors import ParameterError, ScenarioError, nonnegative, require
from tiremodel.profiles import Basis, Profile
from tiremodel.units import Kind, to_si

__all__ = ["Road", "MeasurementSpec", "Measurement", "Sensors", "parse_measurement", "parse_road",
           "ROAD_KEYS", "BeliefPrior"]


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
            if isinstance(raw, bool) or not isinstance(raw, int) or raw < 0:
                raise ScenarioError(f"{dotted}: {raw!r} must be a whole number >= 0", file, dotted)
            values[key] = raw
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


@dataclass(frozen=True)
class Measurement:
    """What a controller gets at one sample.

    Attributes
    ----------
    t : float
        [s].
    Omega, V_x, a_x : float
        Measured axle angular velocity [rad/s], hub speed [m/s] and hub
        acceleration [m/s^2], with their noise.
    demand : float
        The driver's torque demand [N*m].
    N, mu_s, mu_k : float or None
        The true normal force [N] and road coefficients: only for ``road = "known"``.
    """

    t: float
    Omega: float
    V_x: float
    a_x: float
    demand: float
    N: float | None = None
    mu_s: float | None = None
    mu_k: float | None = None


class Sensors:
    """Builds the :class:`Measurement` of each sample from the plant's state (the one place).

    Parameters
    ----------
    tire : Tire
        The plant's tire (the truth, never handed on).
    vehicle : VehicleParameters
    inputs : mapping of str to Profile
        The scenario's inputs: ``"T"`` the driver's demand, ``"N"``, and
        ``"mu_s"``, ``"mu_k"`` over time or distance.
    spec : MeasurementSpec
    road : Road
    """

    def __init__(self, tire: Tire, vehicle: VehicleParameters, inputs: Mapping[str, Profile],
                 spec: MeasurementSpec, road: Road) -> None:
        self.tire = tire
        self.vehicle = vehicle
        self.inputs = inputs
        self.spec = spec
        self.road = road
        self._rng = np.random.Generator(np.random.PCG64(spec.seed))
        self._sigma = np.array([spec.wheel_speed_noise, spec.vehicle_speed_noise, spec.acceleration_noise])

    def _input(self, channel: str, t: float, x: float) -> float:
        prof = self.inputs.get(channel)
        if prof is None:
            return 0.0
        return float(prof.value(x if prof.basis is Basis.DISTANCE else t))

    def acceleration(self, t: float, plant: Mapping[str, float]) -> float:
        """dV_x/dt of the hub [m/s^2] at this instant: the plant's own (:meth:`HybridSimulator.measure`)."""
        return float(plant["a_x"])

    def measure(self, t: float, plant: Mapping[str, float]) -> Measurement:
        """The sample at ``t``: noisy Omega, V_x, a_x and the demand (and the road if known)."""
        noise = self._rng.standard_normal(3) * self._sigma
        x = plant.get("x", 0.0)
        extra: dict[str, Any] = {}
        if self.road is Road.KNOWN:
            extra = {"N": self._input("N", t, x), "mu_s": self._input("mu_s", t, x),
                     "mu_k": self._input("mu_k", t, x)}
        return Measurement(
            t=t, Omega=plant["Omega"] + float(noise[0]), V_x=plant["V_x"] + float(noise[1]),
            a_x=self.acceleration(t, plant) + float(noise[2]), demand=self._input("T", t, x), **extra,
        )
