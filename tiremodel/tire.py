"""The tire's equations, written once as named CasADi functions.

Everything the simulator, the MPC and the optimal braking study know about the
tire comes from the functions built here from one :class:`TireParameters`:

========================  =====================================  ==========================
function                  inputs                                 outputs
========================  =====================================  ==========================
``slip``                  V_x [m/s], Omega_t [rad/s]             S (as configured), v_s [m/s]
``normal_effective``      N [N]                                  N_eff [N] (engagement gate)
``friction_coefficients`` S, M = [mu_s, mu_k] (signal port)      mu_s, mu_k, corrected (0/1)
``friction_limits``       S, N, M                                F_s = mu_s*N_eff, F_k = mu_k*N_eff [N]
``rolling_resistance``    V_x, N                                 F_rr [N]
``table_margin``          S                                      > 0 while S is inside the table
========================  =====================================  ==========================

Sign conventions (tire-model.md, sections 2 and 4): Omega_t is the angular
velocity of the tread ring (equal to the axle's without compliance), the slip
velocity is v_s = r*Omega_t - V_x (positive when driving), and the slip output
S has the opposite sign: positive under braking.
"""

from __future__ import annotations

import casadi as ca

from .options import FrictionModel, RollingResistanceModel, SlipParameterization
from .parameters import TireParameters
from .table import FrictionTable

__all__ = ["Tire"]


class Tire:
    """The Tire (Friction Parameterized) block as symbolic functions.

    Parameters
    ----------
    params : TireParameters
        The block's parameters, SI units.

    Attributes
    ----------
    params : TireParameters
    table : FrictionTable or None
        The kinetic-friction table when ``friction_model`` is table lookup.
    slip, normal_effective, friction_coefficients, friction_limits,
    rolling_resistance, table_margin : casadi.Function
        See the module docstring.

    Examples
    --------
    >>> tire = Tire(TireParameters())
    >>> S, v_s = tire.slip(20.0, 60.0)           # 0.3 m radius: r*Omega = 18 m/s
    >>> round(float(S), 6), round(float(v_s), 6)  # braking: 10 % relative slip
    (0.1, -2.0)
    """

    def __init__(self, params: TireParameters) -> None:
        self.params = params
        p = params
        self.table: FrictionTable | None = None
        if p.friction_model is FrictionModel.TABLE:
            self.table = FrictionTable(
                p.slip_vector,
                p.kinetic_friction_coefficient_vector,
                p.friction_interpolation_type,
                p.friction_extrapolation_type,
            )

        V = ca.SX.sym("V_x")
        W = ca.SX.sym("Omega_t")
        N = ca.SX.sym("N")
        S = ca.SX.sym("S")
        M = ca.SX.sym("M", 2)

        v_s = p.tire_radius * W - V
        if p.slip_friction_parameterization is SlipParameterization.ABSOLUTE:
            slip = -v_s / p.tire_radius
        else:
            slip = -v_s / ca.fmax(ca.fabs(V), p.v_traction_threshold)
        self.slip = ca.Function("slip", [V, W], [slip, v_s], ["V_x", "Omega_t"], ["S", "v_s"])

        n_eff = ca.if_else(N >= p.F_vertical_threshold, N, 0.0)
        self.normal_effective = ca.Function("normal_effective", [N], [n_eff], ["N"], ["N_eff"])

        mu_s, mu_k, corrected = self._coefficients(S, M)
        self.friction_coefficients = ca.Function(
            "friction_coefficients", [S, M], [mu_s, mu_k, corrected], ["S", "M"], ["mu_s", "mu_k", "corrected"]
        )
        self.friction_limits = ca.Function(
            "friction_limits", [S, N, M], [mu_s * n_eff, mu_k * n_eff], ["S", "N", "M"], ["F_s", "F_k"]
        )
        self.rolling_resistance = ca.Function(
            "rolling_resistance", [V, N], [self._rolling(V, N)], ["V_x", "N"], ["F_rr"]
        )
        margin = self.table.in_range_margin(S) if self.table is not None else ca.SX(1.0)
        self.table_margin = ca.Function("table_margin", [S], [margin], ["S"], ["margin"])

    # -- friction -------------------------------------------------------------------------
    def _coefficients(self, S: ca.SX, M: ca.SX) -> tuple[ca.SX, ca.SX, ca.SX]:
        p = self.params
        if p.friction_model is FrictionModel.SIGNAL:
            mu_s = ca.fmax(M[0], 0.0)
            mu_k = ca.fmin(ca.fmax(M[1], 0.0), mu_s)
            corrected = ca.logic_or(ca.logic_or(M[0] < 0, M[1] < 0), M[1] > mu_s)
            return mu_s, mu_k, corrected
        mu_s = ca.SX(p.static_friction_coefficient)
        if self.table is not None:
            mu_k = ca.fmin(ca.fmax(self.table(S), 0.0), mu_s)
        else:
            mu_k = ca.SX(p.kinetic_friction_coefficient)
        return mu_s, mu_k, ca.SX(0.0)

    # -- rolling resistance ---------------------------------------------------------------
    def _rolling(self, V: ca.SX, N: ca.SX) -> ca.SX:
        p = self.params
        if not p.enable_resistance:
            return ca.SX(0.0)
        n_pos = ca.fmax(N, 0.0)
        direction = ca.tanh(4.0 * V / p.v_threshold)
        if p.rolling_resistance_parameterization is RollingResistanceModel.CONSTANT:
            return p.const_rolling_resistance_coefficient * n_pos * direction
        # SAE J2452 with P0 = 1 Pa, N0 = 1 N; n_pos**beta written as exp(beta*log) only where N > 0
        load = ca.if_else(N > 0, ca.exp(p.beta * ca.log(ca.fmax(n_pos, 1e-300))), 0.0)
        speed = p.coefficient_a + p.coefficient_b * ca.fabs(V) + p.coefficient_c * V**2
        return p.p_tire**p.alpha * load * speed * direction
