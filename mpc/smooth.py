"""The smooth form of the friction law, for optimisation (tire-model.md, section 9).

The hybrid law is set-valued at v_s = 0 (any force up to F_s in traction) and
kinetic outside the traction band |v_s| <= v_traction_threshold. Its smooth
form is a force-slip curve built from the same functions of
:class:`tiremodel.Tire` (``slip``, ``friction_limits``)::

    F(v_s) = tanh(v_s / rise) * (F_k + (F_s - F_k) * plateau(v_s))
    plateau(v_s) = (1 - tanh((|v_s| - v_traction_threshold) / decay)) / 2

It rises to F_s within a few ``rise`` of v_s = 0, holds F_s across the
traction band, and falls to the kinetic law (F_k = mu_k(S)*N_eff, the table
when there is one) within a few ``decay`` past the band's edge. As both widths
shrink it tends to the hybrid law: F_s (the most traction can carry) inside
the band, the kinetic force outside it.

The smooth quarter car takes the hub and axle equations
(``quarter_car_dynamics``), the hub resistance and the traction force required
from :class:`tiremodel.QuarterCar`, so no equation is retyped.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import casadi as ca

from tiremodel import QuarterCar, Tire, TireParameters, VehicleParameters
from tiremodel.errors import positive, require

__all__ = ["SmoothingWidths", "SmoothQuarterCar"]


@dataclass(frozen=True)
class SmoothingWidths:
    """Widths of the smooth force law.

    Parameters
    ----------
    rise : float
        Slip velocity [m/s] over which the force rises to the static limit
        (tanh width). Default 0.001 m/s, a tenth of the block's default
        traction tolerance: the smooth law carries 98 % of F_s at 2.3 mm/s of
        slip, well inside the band where the hybrid tire locks.
    decay : float
        Slip velocity [m/s] over which the force falls from F_s to the kinetic
        law past the band's edge (tanh width). Default 0.002 m/s.

    Scenarios default the widths to 0.1 and 0.2 times the tire's
    ``v_traction_threshold``.
    """

    rise: float = 0.001
    decay: float = 0.002

    def __post_init__(self) -> None:
        require(self, ("rise", "decay"), positive, "must be > 0 [m/s]")

    @classmethod
    def for_tire(cls, params: TireParameters, rise: float | None = None,
                 decay: float | None = None) -> SmoothingWidths:
        """The widths a scenario uses: given ones, else 0.1 and 0.2 times the tire's v_traction_threshold."""
        v_tol = params.v_traction_threshold
        return cls(0.1 * v_tol if rise is None else rise, 0.2 * v_tol if decay is None else decay)

    def slip_at(self, fraction: float) -> float:
        """Slip velocity [m/s] at which the rising branch reaches ``fraction`` of F_s (decay neglected)."""
        return self.rise * math.atanh(fraction)


class SmoothQuarterCar:
    """The quarter car with the smooth friction law: an explicit ODE for optimisation.

    State ``X = [V_x, Omega]`` (rigid tire: compliance and tread inertia are
    left out of the prediction model), input ``T`` axle torque [N*m],
    parameters ``N`` [N] and ``M = [mu_s, mu_k]`` (used by the physical-signal
    model; ignored by the fixed and table models, as in the simulator).

    Parameters
    ----------
    tire : Tire
    vehicle : VehicleParameters
    widths : SmoothingWidths, optional

    Attributes
    ----------
    smooth_force : casadi.Function
        (V_x, Omega, N, M) -> F_x [N].
    ode : casadi.Function
        (X, T, N, M) -> dX/dt.
    traction_force_required, hub_resistance : casadi.Function
        The quarter car's own (:class:`tiremodel.QuarterCar`).
    """

    def __init__(self, tire: Tire, vehicle: VehicleParameters, widths: SmoothingWidths | None = None) -> None:
        self.tire = tire
        self.vehicle = vehicle
        self.widths = widths or SmoothingWidths()
        plant = QuarterCar(tire, vehicle)
        self.traction_force_required = plant.traction_force_required
        self.hub_resistance = plant.hub_resistance
        V, W, N = ca.SX.sym("V_x"), ca.SX.sym("Omega"), ca.SX.sym("N")
        M = ca.SX.sym("M", 2)
        S, v_s = tire.slip(V, W)
        F_s, F_k = tire.friction_limits(S, N, M)
        w = self.widths
        magnitude = ca.sqrt(v_s**2 + (0.1 * w.rise) ** 2)  # |v_s|, smooth at 0
        plateau = 0.5 * (1 - ca.tanh((magnitude - tire.params.v_traction_threshold) / w.decay))
        F = ca.tanh(v_s / w.rise) * (F_k + (F_s - F_k) * plateau)
        self.smooth_force = ca.Function("smooth_force", [V, W, N, M], [F], ["V_x", "Omega", "N", "M"], ["F_x"])
        X = ca.SX.sym("X", 2)
        T = ca.SX.sym("T")
        F_x = self.smooth_force(X[0], X[1], N, M)
        dX = ca.vertcat(*plant.dynamics(X[0], X[1], F_x, F_x, T, N))  # the plant's hub and axle equations
        self.ode = ca.Function("smooth_quarter_car", [X, T, N, M], [dX], ["X", "T", "N", "M"], ["dX"])
        self.slip_velocity = ca.Function("slip_velocity", [X], [tire.slip(X[0], X[1])[1]], ["X"], ["v_s"])
