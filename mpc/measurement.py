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

from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

import numpy as np

from tiremodel import Tire, VehicleParameters
from tiremodel.profiles import Basis, Profile

from .sections import ROAD_KEYS, BeliefPrior, MeasurementSpec, Road, parse_measurement, parse_road

__all__ = ["Road", "MeasurementSpec", "Measurement", "Sensors", "parse_measurement", "parse_road",
           "ROAD_KEYS", "BeliefPrior"]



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

    def _road(self, t: float, plant: Mapping[str, float]) -> dict[str, float]:
        """The true road for the oracle: N, and mu_s and mu_k as the plant's tire has them at this instant.

        The tire's own coefficients (fixed, or the table at the current slip),
        or the physical signals with the tire's corrections (negative to 0,
        mu_k capped at mu_s).
        """
        x = plant.get("x", 0.0)
        S = self.tire.slip(plant["V_x"], plant.get("Omega_t", plant["Omega"]))[0]
        mu_s, mu_k, _ = self.tire.friction_coefficients(S, [self._input("mu_s", t, x), self._input("mu_k", t, x)])
        return {"N": self._input("N", t, x), "mu_s": float(mu_s), "mu_k": float(mu_k)}

    def acceleration(self, t: float, plant: Mapping[str, float]) -> float:
        """dV_x/dt of the hub [m/s^2] at this instant: the plant's own (:meth:`HybridSimulator.measure`)."""
        return float(plant["a_x"])

    def measure(self, t: float, plant: Mapping[str, float]) -> Measurement:
        """The sample at ``t``: noisy Omega, V_x, a_x and the demand (and the road if known)."""
        noise = self._rng.standard_normal(3) * self._sigma
        x = plant.get("x", 0.0)
        extra: dict[str, Any] = {}
        if self.road is Road.KNOWN:
            extra = self._road(t, plant)
        return Measurement(
            t=t, Omega=plant["Omega"] + float(noise[0]), V_x=plant["V_x"] + float(noise[1]),
            a_x=self.acceleration(t, plant) + float(noise[2]), demand=self._input("T", t, x), **extra,
        )
