"""Plants the tire sits in: the quarter car with its friction brake, and the test rig.

A plant turns the tire's functions (:mod:`tiremodel.tire`) into the hybrid DAE of
tire-model.md, sections 3, 6 and 8, as named CasADi functions of

- ``t``: time since the start of the current input segment [s];
- ``X``: the differential states (:attr:`PlantModel.state_names`), SI units,
  with the discrete state (tire mode code, brake state) carried as states of
  zero derivative so that IDAS's event transitions can change them;
- ``Z``: the algebraic states, the road force F_x [kN] and the axle torque T [kN*m];
- ``U``: the inputs of the current piece, each channel as an offset and a
  slope, ``[T, dT/dt, N, dN/dt, mu_s, dmu_s/dt, mu_k, dmu_k/dt]``, then the
  distances of the profile breakpoints ahead and behind, ``[x_next, x_prev]``.
  A channel over time is ``U[2k] + U[2k+1] * t``; a channel given over distance
  is ``U[2k] + U[2k+1] * x`` (its slope per metre): within a piece every input
  is smooth, so IDAS never integrates across a step.

The hybrid engine (:mod:`tiremodel.hybrid`) never writes an equation: it calls
these functions. The quantities the mode table (:mod:`tiremodel.modes`) builds
its guards from are the outputs of ``info``, closed-form functions of t, X and
U (the traction force the guards need is written in closed form, never taken
from Z).

The discrete states are carried in X as states of zero derivative:
``tire_mode`` (a :class:`~tiremodel.modes.TireMode` code) and ``brake`` (a
:class:`~tiremodel.modes.BrakeState` code).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import casadi as ca
import numpy as np

from .errors import nonnegative, positive, require
from .options import Extrapolation
from .profiles import Profile
from .tire import Tire

__all__ = [
    "GRAVITY",
    "CHANNELS",
    "VehicleParameters",
    "PlantModel",
    "QuarterCar",
    "TestRig",
]

GRAVITY = 9.80665
"""Standard gravity [m/s^2]."""

CHANNELS = ("T", "N", "mu_s", "mu_k")
"""Input channels of a quarter car, in the order of ``U``; the rig has ``V_x`` and ``Omega`` too."""

N_DISTANCE = 2
"""Entries of U after the channels: the next and the previous breakpoint of the profiles over distance [m]."""

NO_BREAK = 1e30
"""x_next / -x_prev when there is no breakpoint ahead / behind [m]."""


@dataclass(frozen=True)
class VehicleParameters:
    """The quarter car of tire-model.md, section 8.

    Parameters
    ----------
    mass : float
        The share of the vehicle mass on this wheel [kg], > 0.
    wheel_inertia : float
        Wheel, hub and driveline inertia on the axle [kg*m^2], > 0 (the tire's
        own ``I_tire`` comes on top when tread inertia is enabled).
    drag_area : float
        Aerodynamic Cd*A share [m^2], >= 0; drag is 0.5*rho*Cd*A*V_x*|V_x|.
    air_density : float
        [kg/m^3], > 0.
    grade : float
        Road grade, rise over run [-], positive uphill; the road angle is atan(grade).
    """

    mass: float = 400.0
    wheel_inertia: float = 1.0
    drag_area: float = 0.0
    air_density: float = 1.2
    grade: float = 0.0

    def __post_init__(self) -> None:
        require(self, ("mass", "wheel_inertia", "air_density"), positive, "must be > 0")
        require(self, ("drag_area",), nonnegative, "must be >= 0")
        require(self, ("grade",), lambda v: True, "must be finite")

    @property
    def angle(self) -> float:
        """Road angle [rad]."""
        return math.atan(self.grade)

    @property
    def default_normal_force(self) -> float:
        """m*g*cos(angle) [N], the normal force when the scenario says ``"auto"``."""
        return self.mass * GRAVITY * math.cos(self.angle)


@dataclass
class PlantModel:
    """The named CasADi functions of a plant, as the hybrid engine uses them.

    Attributes
    ----------
    name : str
    state_names : tuple of str
        Names of the entries of X (SI units).
    channels : tuple of str
        Input channels; U holds an offset and a slope for each, then ``[x_next, x_prev]``.
    distance_channels : tuple of str
        The channels given over distance (their U entries are per metre of x).
    dae : casadi.Function
        (t, X, Z, U) -> (ode, alg).
    info : casadi.Function
        (t, X, U) -> the closed-form quantities the mode table decides with (named outputs).
    outputs : casadi.Function
        (t, X, Z, U) -> the named output signals.
    lock_reset : casadi.Function
        X -> X after the plastic impulse of locking (tire-model.md, section 6).
    brake_lock : casadi.Function
        X -> X with the wheel held at Omega = 0.
    z_guess : casadi.Function
        (t, X, U) -> a consistent Z for the current mode.
    stored_energy : casadi.Function
        X -> kinetic, spring and potential energy [J] (the energy balance's left side).
    abstol : numpy.ndarray
        Absolute tolerance per state.
    force_scale, torque_scale : float
        Scales of Z [N per unit, N*m per unit].
    capabilities : frozenset of str
        What the plant has, for the guards that need it: ``"brake"``, ``"lock"``,
        ``"table_error"``, ``"stop"``, ``"distance"``.
    """

    name: str
    state_names: tuple[str, ...]
    channels: tuple[str, ...]
    distance_channels: tuple[str, ...]
    dae: ca.Function
    info: ca.Function
    outputs: ca.Function
    lock_reset: ca.Function
    brake_lock: ca.Function
    z_guess: ca.Function
    stored_energy: ca.Function
    abstol: np.ndarray
    force_scale: float
    torque_scale: float
    capabilities: frozenset[str] = frozenset()
    natural_period: float = math.inf
    """Period of the fastest oscillation of the plant's states [s] (the carcass spring's; inf when rigid)."""

    @property
    def has_brake(self) -> bool:
        """True for a plant with the friction brake (the quarter car)."""
        return "brake" in self.capabilities

    @property
    def can_lock(self) -> bool:
        """True when the tire can lock into traction (not a rigid tire on the rig)."""
        return "lock" in self.capabilities

    @property
    def stop_when_stopped(self) -> bool:
        """True when the run ends at the first t > 0 with V_x <= 0."""
        return "stop" in self.capabilities

    @property
    def n_inputs(self) -> int:
        """Length of U."""
        return 2 * len(self.channels) + N_DISTANCE

    def index(self, name: str) -> int:
        """Position of state ``name`` in X."""
        return self.state_names.index(name)


def _sign(c: ca.SX) -> ca.SX:
    return ca.if_else(c > 0, 1.0, -1.0)


class _PlantBuilder:
    """Shared construction of the quarter car and the test rig."""

    rig = False
    force_scale: float
    """Scale of Z[0], the road force [N per unit]."""
    torque_scale: float
    """Scale of Z[1], the axle torque [N*m per unit]."""

    def __init__(
        self,
        tire: Tire,
        *,
        distance_profiles: dict[str, Profile] | None = None,
        stop_when_stopped: bool = False,
    ) -> None:
        self.tire = tire
        self.distance_profiles = dict(distance_profiles or {})
        self.stop_when_stopped = stop_when_stopped
        p = tire.params
        self.compliance = p.enable_compliance
        self.inertia = p.enable_inertia and p.enable_compliance
        names = ["x"]
        if not self.rig:
            names += ["V_x", "Omega"]
        if self.compliance:
            names.append("u")
        if self.inertia:
            names.append("Omega_t")
        names += ["W_axle"] + (["W_hub"] if self.rig else [])
        names += ["E_friction", "E_rolling", "E_drag", "E_damper", "tire_mode", "brake"]
        self.state_names = tuple(names)
        self.channels = CHANNELS + (("V_x", "Omega") if self.rig else ())

    # -- helpers --------------------------------------------------------------------------
    def _unpack(self, t: ca.SX, X: ca.SX, U: ca.SX) -> dict[str, ca.SX]:
        s = {name: X[i] for i, name in enumerate(self.state_names)}
        x_next, x_prev = U[2 * len(self.channels)], U[2 * len(self.channels) + 1]
        for k, ch in enumerate(self.channels):
            if ch in self.distance_profiles:
                # the piece of a profile over distance, offset + slope * x, held beyond the piece's ends: IDAS
                # steps past the breakpoint before the engine restarts it there, and must not meet the piece
                # extrapolated (a road friction driven negative, clamped)
                s["in_" + ch] = U[2 * k] + U[2 * k + 1] * ca.fmin(ca.fmax(s["x"], x_prev), x_next)
                s["slope_" + ch] = ca.SX(0.0)  # only a rig's prescribed V_x/Omega slopes are used
            else:
                s["in_" + ch] = U[2 * k] + U[2 * k + 1] * t
                s["slope_" + ch] = U[2 * k + 1]
            s["start_" + ch] = U[2 * k]  # the value at the piece's start (over time)
        s["x_next"], s["x_prev"] = x_next, x_prev
        if self.rig:
            s["V_x"] = s["in_V_x"]
            s["Omega"] = s["in_Omega"]
        # kinematic slip velocity of the tread ring's own state (the axle's without tread inertia)
        s["v_kin"] = self.tire.params.tire_radius * s.get("Omega_t", s["Omega"]) - s["V_x"]
        return s

    def _resistances(self, s: dict[str, ca.SX]) -> ca.SX:
        """Rolling resistance, drag and grade force on the hub [N] (rig: rolling only)."""
        return self.tire.rolling_resistance(s["V_x"], s["in_N"])

    def _equations(self, t: ca.SX, X: ca.SX, U: ca.SX, Z: ca.SX | None) -> dict[str, ca.SX]:
        """Every quantity of the plant; with Z=None the closed-form traction force is used."""
        s = self._unpack(t, X, U)
        V, W = s["V_x"], s["Omega"]
        code, b = s["tire_mode"], s["brake"]
        # the discrete states are compared in bands: IDAS's corrector may move them by round-off
        traction = ca.fabs(code) < 0.5
        sigma = _sign(code)
        locked = ca.fabs(b) < 0.5
        T = s["in_T"]
        M = ca.vertcat(s["in_mu_s"], s["in_mu_k"])
        N = s["in_N"]
        # the engagement gate is decided on N at the piece's start: the engine cuts the time axis where N
        # crosses F_vertical_threshold, so within a piece this is the gate of N itself, and IDAS, which
        # steps past the piece's end, never meets the jump of N_eff inside its step
        thr = self.tire.params.F_vertical_threshold
        engaged = s["start_N"] >= thr
        N_fric = ca.if_else(engaged, ca.fmax(N, thr), 0.0)
        n_eff = self.tire.normal_effective(N_fric)
        F_rr = self.tire.rolling_resistance(V, N)
        resist = self._resistances(s)
        # drive torque as the brake passes it on while the wheel turns in direction b
        T_free = ca.if_else(T >= 0, T, _sign(b) * T)
        s["T_free"] = T_free

        # the table's slip: the tread's with tread inertia; the axle's otherwise, which with a massless
        # compliant tread is S_0, without the deformation rate (spec section 5)
        S_table = self.tire.slip(V, s["Omega_t"] if self.inertia else W)[0]
        F_s, F_k = self.tire.friction_limits(S_table, N_fric, M)
        mu_s, mu_k, corrected = self.tire.friction_coefficients(S_table, M)

        F_req, F_c_state = self._required_force(s, resist)
        if Z is None:
            F_x = ca.if_else(traction, F_req, sigma * F_k)
        else:
            F_x = Z[0] * self.force_scale
        # the carcass force: the tread ring's spring and damper with tread inertia, else F_x itself
        F_c = F_x if F_c_state is None else F_c_state
        if Z is None:
            T_ax = ca.if_else(locked, self.tire.params.tire_radius * F_c, T_free)
        else:
            T_ax = Z[1] * self.torque_scale
        eq = dict(s)
        eq.update(
            F_s=F_s, F_k=F_k, mu_s=mu_s, mu_k=mu_k, corrected=corrected, N_eff=n_eff, F_rr=F_rr,
            resist=resist, F_req=F_req, F_x=F_x, F_c=F_c, T_ax=T_ax, T_free=T_free, S_table=S_table, engaged=engaged,
            traction=traction, sigma=sigma, locked=locked,
        )
        self._kinematics(eq)
        if Z is not None:
            eq["alg"] = self._residuals(eq)
        return eq

    def _required_force(self, s: dict[str, ca.SX], resist: ca.SX) -> tuple[ca.SX, ca.SX | None]:
        """F_req in closed form, and the carcass force F_c when it is a state of its own (tread inertia)."""
        p = self.tire.params
        r, k, c = p.tire_radius, p.k_longitudinal, p.C_longitudinal
        if not self.compliance:
            return self._rigid_required_force(s, resist), None
        if not self.inertia:  # massless tread: the force that keeps it rolling is the carcass force
            return k * s["u"] + c * (r * s["Omega"] - s["V_x"]), None
        F_c = k * s["u"] + c * r * (s["Omega"] - s["Omega_t"])
        return self._tread_required_force(s, F_c, resist), F_c

    def _kinematics(self, eq: dict[str, ca.SX]) -> None:
        """Derivatives of every state, slip and power terms (tire-model.md, sections 3, 8 and 10)."""
        p = self.tire.params
        r, c = p.tire_radius, p.C_longitudinal
        V, W = eq["V_x"], eq["Omega"]
        eq["d_x"] = V
        self._axle(eq)
        du, W_t = self._tread(eq)
        eq["dv_s"] = r * eq["d_Omega_t" if self.inertia else "d_Omega"] - eq["d_V_x"]
        eq["S"], eq["v_s"] = self.tire.slip(V, W_t)
        eq["d_W_axle"] = eq["T_ax"] * W
        if self.rig:  # the work the rig does on the tire through the hub, which feels F_x - F_rr
            eq["d_W_hub"] = -(eq["F_x"] - eq["F_rr"]) * V
        eq["d_E_friction"] = eq["F_x"] * eq["v_s"]
        eq["d_E_rolling"] = eq["F_rr"] * V
        eq["d_E_drag"] = self._drag(V) * V
        eq["d_E_damper"] = c * du**2 if self.compliance else ca.SX(0.0)
        eq["d_tire_mode"] = ca.SX(0.0)
        eq["d_brake"] = ca.SX(0.0)
        eq["T_hold"] = r * eq["F_c"]  # the torque that holds the axle: J*dOmega/dt = 0

    # the plant-specific parts -----------------------------------------------------------
    def _rigid_required_force(self, s, resist):  # pragma: no cover - abstract
        raise NotImplementedError

    def _tread_required_force(self, s, F_c, resist):  # pragma: no cover - abstract
        raise NotImplementedError

    def _axle(self, eq):  # pragma: no cover - abstract
        """Set d_V_x and d_Omega, the hub's and the axle's accelerations."""
        raise NotImplementedError

    def _drag(self, V):  # pragma: no cover - abstract
        raise NotImplementedError

    def _residuals(self, eq):  # pragma: no cover - abstract
        raise NotImplementedError

    # -- the functions --------------------------------------------------------------------
    def build(self) -> PlantModel:
        """Return the plant's named CasADi functions."""
        nx = len(self.state_names)
        t = ca.SX.sym("t")
        X = ca.SX.sym("X", nx)
        Z = ca.SX.sym("Z", 2)
        U = ca.SX.sym("U", 2 * len(self.channels) + N_DISTANCE)
        eq = self._equations(t, X, U, Z)
        cl = self._equations(t, X, U, None)
        # the traction force as if locked: after the plastic impulse (tire-model.md, section 6), which with
        # tread inertia moves the tread ring and so the carcass damper's force
        X_locked = ca.SX(X)
        X_locked[self.state_names.index("tire_mode")] = 0.0
        locked = self._equations(t, self._lock_reset(X_locked), U, None)
        ode = ca.vertcat(*[eq["d_" + n] for n in self.state_names])
        dae = ca.Function("plant_dae", [t, X, Z, U], [ode, eq["alg"]], ["t", "X", "Z", "U"], ["ode", "alg"])

        p = self.tire.params
        table = self.tire.table
        width = (table.range[1] - table.range[0]) if table is not None else 1.0
        info_vals = {
            "F_req": cl["F_req"], "F_req_locked": locked["F_req"], "F_s_locked": locked["F_s"],
            "F_s": cl["F_s"], "F_k": cl["F_k"], "N": cl["in_N"], "N_eff": cl["N_eff"],
            "v_s": cl["v_s"], "T": cl["in_T"], "T_hold": cl["T_hold"], "S": cl["S"], "S_table": cl["S_table"],
            "table_margin": self.tire.table_margin(cl["S_table"]) / width, "V_x": cl["V_x"], "Omega": cl["Omega"],
            "v_kin": cl["v_kin"], "dv_s": cl["dv_s"], "a_x": cl["d_V_x"], "x": cl["x"],
            "x_next": cl["x_next"], "x_prev": cl["x_prev"], "side": cl["sigma"], "brake_dir": _sign(cl["brake"]),
            "F_vertical_threshold": ca.SX(p.F_vertical_threshold), "engaged": cl["engaged"],
            "mode": cl["tire_mode"], "brake": cl["brake"],
        }
        info = ca.Function("mode_info", [t, X, U], list(info_vals.values()), ["t", "X", "U"], list(info_vals))

        out_names = ["S", "v_s", "F_x", "F_rr", "N", "mu_s", "mu_k", "T", "F_s", "F_k", "corrected", "V_x", "Omega",
                     "Omega_t"]
        out_vals = [eq["S"], eq["v_s"], eq["F_x"], eq["F_rr"], eq["in_N"], eq["mu_s"], eq["mu_k"], eq["T_ax"],
                    eq["F_s"], eq["F_k"], eq["corrected"], eq["V_x"], eq["Omega"], eq["Omega_t"]]
        outputs = ca.Function("plant_outputs", [t, X, Z, U], out_vals, ["t", "X", "Z", "U"], out_names)

        z_guess = ca.Function("z_guess", [t, X, U], [ca.vertcat(cl["F_x"] / self.force_scale,
                                                              cl["T_ax"] / self.torque_scale)],
                              ["t", "X", "U"], ["Z"])
        lock_reset = ca.Function("lock_reset", [X], [self._lock_reset(X)], ["X"], ["X_plus"])
        brake_lock = ca.Function("brake_lock", [X], [self._brake_lock(X)], ["X"], ["X_plus"])
        stored = ca.Function("stored_energy", [X], [self._stored_energy(X)], ["X"], ["E"])
        abstol = np.array([self._abstol(n) for n in self.state_names])
        caps = set()
        if not self.rig:
            caps.add("brake")
        if self._can_lock():
            caps.add("lock")
        if table is not None and p.friction_extrapolation_type is Extrapolation.ERROR:
            caps.add("table_error")
        if self.stop_when_stopped:
            caps.add("stop")
        if self.distance_profiles:
            caps.add("distance")
        return PlantModel(
            name=type(self).__name__, state_names=self.state_names, channels=self.channels,
            distance_channels=tuple(ch for ch in self.channels if ch in self.distance_profiles), dae=dae,
            info=info, outputs=outputs, lock_reset=lock_reset, brake_lock=brake_lock,
            z_guess=z_guess, stored_energy=stored, abstol=abstol, force_scale=self.force_scale,
            torque_scale=self.torque_scale, capabilities=frozenset(caps), natural_period=self._natural_period(),
        )

    def _can_lock(self) -> bool:
        return True

    def _tread(self, eq: dict[str, ca.SX]) -> tuple[ca.SX, ca.SX]:
        """Carcass deformation rate du/dt [m/s] and tread ring speed Omega_t [rad/s] (section 3).

        Sets ``d_u`` and ``d_Omega_t`` in ``eq`` where they are states.
        """
        p = self.tire.params
        r, k, c = p.tire_radius, p.k_longitudinal, p.C_longitudinal
        W, F_x, F_c = eq["Omega"], eq["F_x"], eq["F_c"]
        if not self.compliance:
            du, W_t = ca.SX(0.0), W
        elif not self.inertia:  # massless tread: F_c = F_x = k*u + c*du/dt
            du = (F_x - k * eq["u"]) / c
            eq["d_u"] = du
            W_t = W - du / r
        else:
            W_t = eq["Omega_t"]
            du = r * (W - W_t)
            eq["d_u"] = du
            eq["d_Omega_t"] = r * (F_c - F_x) / p.I_tire
        eq["Omega_t"] = W_t
        eq["du"] = du
        return du, W_t

    def _abstol(self, name: str) -> float:
        p = self.tire.params
        return {
            "x": 1e-8,
            "V_x": 1e-9,
            "Omega": 1e-9 / p.tire_radius,
            "u": 1e-12,
            "Omega_t": 1e-9 / p.tire_radius,
        }.get(name, 1e-6)

    def _lock_reset(self, X: ca.SX) -> ca.SX:  # pragma: no cover - abstract
        raise NotImplementedError

    def _brake_lock(self, X: ca.SX) -> ca.SX:
        return X

    def _state(self, X: ca.SX, name: str) -> ca.SX:
        return X[self.state_names.index(name)] if name in self.state_names else ca.SX(0.0)

    def _natural_period(self) -> float:
        """2*pi*sqrt(m/k) for the lightest mass the carcass spring moves (inf without compliance)."""
        if not self.compliance:
            return math.inf
        p = self.tire.params
        masses = [self._spring_mass()]
        if self.inertia:
            masses.append(p.I_tire / p.tire_radius**2)
        return 2 * math.pi * math.sqrt(min(masses) / p.k_longitudinal)

    def _spring_mass(self) -> float:
        """The mass [kg] the carcass spring moves at the rim (the axle inertia as a mass at the tread)."""
        return math.inf

    def _stored_energy(self, X: ca.SX) -> ca.SX:
        """Energy held by the tire's own spring and tread ring [J]."""
        p = self.tire.params
        E = 0.5 * p.k_longitudinal * self._state(X, "u") ** 2
        if self.inertia:
            E += 0.5 * p.I_tire * self._state(X, "Omega_t") ** 2
        return E


class QuarterCar(_PlantBuilder):
    """The quarter car: hub mass, axle inertia, torque demand with a friction brake.

    Parameters
    ----------
    tire : Tire
        The tire's functions.
    vehicle : VehicleParameters
        Mass, wheel inertia, drag and grade.
    distance_profiles : dict of str to Profile, optional
        Input channels (``"mu_s"``, ``"mu_k"``, ``"N"``) given over distance travelled.
    stop_when_stopped : bool
        End the run at the first t > 0 with V_x <= 0.

    Notes
    -----
    m*dV_x/dt = F_x - F_rr - drag - m*g*sin(angle) and
    J*dOmega/dt = T_axle - r*F_c (F_c = F_x without compliance). A positive demand
    drives the axle; a negative one is a friction brake that opposes the
    rotation and holds the wheel once it stops turning, as long as the holding
    torque does not exceed the demand's magnitude.
    """

    def __init__(
        self,
        tire: Tire,
        vehicle: VehicleParameters,
        *,
        distance_profiles: dict[str, Profile] | None = None,
        stop_when_stopped: bool = False,
    ) -> None:
        self.vehicle = vehicle
        self.force_scale = max(vehicle.mass * GRAVITY, 100.0)
        self.torque_scale = self.force_scale * tire.params.tire_radius
        super().__init__(tire, distance_profiles=distance_profiles, stop_when_stopped=stop_when_stopped)
        r, m, J = tire.params.tire_radius, vehicle.mass, vehicle.wheel_inertia
        V, N, T = ca.SX.sym("V_x"), ca.SX.sym("N"), ca.SX.sym("T")
        self.drag = ca.Function("drag", [V], [0.5 * vehicle.air_density * vehicle.drag_area * V * ca.fabs(V)],
                                ["V_x"], ["F_drag"])
        """Aerodynamic drag on the hub [N], 0.5*rho*Cd*A*V_x*|V_x|."""
        resist = tire.rolling_resistance(V, N) + self.drag(V) + m * GRAVITY * math.sin(vehicle.angle)
        self.hub_resistance = ca.Function("hub_resistance", [V, N], [resist], ["V_x", "N"], ["F_resist"])
        """Rolling resistance + drag + grade force on the hub [N], opposing forward motion."""
        F_x, F_c, W = ca.SX.sym("F_x"), ca.SX.sym("F_c"), ca.SX.sym("Omega")
        self.dynamics = ca.Function(
            "quarter_car_dynamics", [V, W, F_x, F_c, T, N],
            [(F_x - self.hub_resistance(V, N)) / m, (T - r * F_c) / J],
            ["V_x", "Omega", "F_x", "F_c", "T_axle", "N"], ["dV_x", "dOmega"])
        """The hub and axle equations: m*dV_x/dt = F_x - F_resist, J*dOmega/dt = T_axle - r*F_c.

        ``F_c`` is the carcass force on the rim (F_x itself for a rigid tire)."""
        F_req = (r * T / J + resist / m) / (1.0 / m + r**2 / J)
        self.traction_force_required = ca.Function(
            "traction_force_required", [V, T, N], [F_req], ["V_x", "T_axle", "N"], ["F_req"]
        )
        """Road force that keeps a rigid tire rolling (v_s = 0) under axle torque T [N]."""

    def _resistances(self, s: dict[str, ca.SX]) -> ca.SX:
        return self.hub_resistance(s["V_x"], s["in_N"])

    def _spring_mass(self) -> float:
        # the axle inertia as a mass at the rim, against the hub through the rolling tread: reduced mass
        m_axle = self.vehicle.wheel_inertia / self.tire.params.tire_radius**2
        return m_axle * self.vehicle.mass / (m_axle + self.vehicle.mass)

    def _rigid_required_force(self, s: dict[str, ca.SX], resist: ca.SX) -> ca.SX:
        # with the brake holding the wheel the hub must stand still: F_req balances the resistances
        free = self.traction_force_required(s["V_x"], s["T_free"], s["in_N"])
        return ca.if_else(ca.fabs(s["brake"]) < 0.5, resist, free)

    def _tread_required_force(self, s: dict[str, ca.SX], F_c: ca.SX, resist: ca.SX) -> ca.SX:
        r, m, I = self.tire.params.tire_radius, self.vehicle.mass, self.tire.params.I_tire
        return (r**2 * F_c / I + resist / m) / (r**2 / I + 1.0 / m)

    def _axle(self, eq: dict[str, ca.SX]) -> None:
        dV, dW = self.dynamics(eq["V_x"], eq["Omega"], eq["F_x"], eq["F_c"], eq["T_ax"], eq["in_N"])
        eq["d_V_x"] = dV
        eq["d_Omega"] = ca.if_else(eq["locked"], 0.0, dW)

    def _drag(self, V: ca.SX) -> ca.SX:
        return self.drag(V)

    def _residuals(self, eq: dict[str, ca.SX]) -> ca.SX:
        p = self.tire.params
        r = p.tire_radius
        F_x, T_ax = eq["F_x"], eq["T_ax"]
        if not self.compliance:
            constraint = r * eq["d_Omega"] - eq["d_V_x"]
        elif not self.inertia:
            constraint = F_x - eq["F_req"]
        else:
            constraint = r * eq["d_Omega_t"] - eq["d_V_x"]
        res_F = ca.if_else(eq["traction"], constraint, F_x - eq["sigma"] * eq["F_k"]) / self.force_scale
        res_T = ca.if_else(eq["locked"], T_ax - eq["T_hold"], T_ax - eq["T_free"]) / self.torque_scale
        return ca.vertcat(res_F, res_T)

    def _stored_energy(self, X: ca.SX) -> ca.SX:
        veh = self.vehicle
        E = super()._stored_energy(X)
        E += 0.5 * veh.mass * self._state(X, "V_x") ** 2 + 0.5 * veh.wheel_inertia * self._state(X, "Omega") ** 2
        return E + veh.mass * GRAVITY * math.sin(veh.angle) * self._state(X, "x")

    def _lock_reset(self, X: ca.SX) -> ca.SX:
        p = self.tire.params
        r = p.tire_radius
        m, J = self.vehicle.mass, self.vehicle.wheel_inertia
        iv, iw, ib = self.state_names.index("V_x"), self.state_names.index("Omega"), self.state_names.index("brake")
        Xp = ca.SX(X)
        if not self.compliance:
            V_plus = ca.if_else(ca.fabs(X[ib]) < 0.5, 0.0, (m * X[iv] + (J / r) * X[iw]) / (m + J / r**2))
            Xp[iv] = V_plus
            Xp[iw] = V_plus / r
        elif self.inertia:
            it = self.state_names.index("Omega_t")
            I = p.I_tire
            V_plus = (m * X[iv] + (I / r) * X[it]) / (m + I / r**2)
            Xp[iv] = V_plus
            Xp[it] = V_plus / r
        return Xp

    def _brake_lock(self, X: ca.SX) -> ca.SX:
        iv, iw, im = self.state_names.index("V_x"), self.state_names.index("Omega"), self.state_names.index("tire_mode")
        Xp = ca.SX(X)
        Xp[iw] = 0.0
        if not self.compliance:
            Xp[iv] = ca.if_else(ca.fabs(X[im]) < 0.5, 0.0, X[iv])
        return Xp


class TestRig(_PlantBuilder):
    """A tire test machine: V_x(t) and Omega(t) prescribed, giving F_x, F_rr, S and the mode.

    The channels ``V_x`` and ``Omega`` are inputs; the tire's compliance and
    tread inertia, when enabled, are simulated between the prescribed axle and
    the road. A rigid tire on the rig has its slip velocity prescribed, so it
    can only slip: its force is the kinetic law, by the sign of v_s.
    """

    rig = True
    __test__ = False  # not a pytest class

    def __init__(self, tire: Tire, *, distance_profiles: dict[str, Profile] | None = None) -> None:
        self.force_scale = max(1000.0, 10 * tire.params.F_vertical_threshold)
        self.torque_scale = self.force_scale * tire.params.tire_radius
        super().__init__(tire, distance_profiles=distance_profiles)

    def _rigid_required_force(self, s: dict[str, ca.SX], resist: ca.SX) -> ca.SX:
        return ca.SX(0.0)  # never used: a rigid tire on the rig cannot lock

    def _tread_required_force(self, s: dict[str, ca.SX], F_c: ca.SX, resist: ca.SX) -> ca.SX:
        # traction holds r*Omega_t = V_x, so I*dV_x/dt / r^2 = F_c - F_x
        p = self.tire.params
        return F_c - p.I_tire * s["slope_V_x"] / p.tire_radius**2

    def _can_lock(self) -> bool:
        return self.compliance

    def _axle(self, eq: dict[str, ca.SX]) -> None:
        eq["d_V_x"], eq["d_Omega"] = eq["slope_V_x"], eq["slope_Omega"]  # prescribed by the rig

    def _drag(self, V: ca.SX) -> ca.SX:
        return ca.SX(0.0)

    def _residuals(self, eq: dict[str, ca.SX]) -> ca.SX:
        F_x = eq["F_x"]
        res_F = ca.if_else(eq["traction"], F_x - eq["F_req"], F_x - eq["sigma"] * eq["F_k"])
        return ca.vertcat(res_F / self.force_scale, (eq["T_ax"] - eq["T_hold"]) / self.torque_scale)

    def _lock_reset(self, X: ca.SX) -> ca.SX:
        return X
