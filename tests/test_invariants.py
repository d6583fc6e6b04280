"""Physical invariants of the hybrid simulation over a set of scenarios (tire-model.md, sections 5, 6, 10).

Each scenario is run once (cached) and every invariant is checked on it:

- in traction |F_x| <= mu_s*N (section 6: traction breaks when |F_req| > F_s);
- while slipping |F_x| = mu_k*N, with mu_k computed here from the spec (fixed
  value, the table at the slip of section 5, or the clamped signal);
- the sign of F_x while slipping is the sign of v_s (SLIP+ / SLIP-);
- the modes written to results are -1, 0, +1;
- the energy balance closes (section 10), the stored energy is the kinetic
  and spring energy of the states, friction only dissipates, plastic locks only lose;
- speed changes at most at the friction-limited rate, and braking from v0 takes
  at least v0^2/(2 mu_s g) (section 10), corrected for rolling resistance and
  for the plastic jumps of locking.

Quantities the package reports about itself (F_s, F_k, mu_s columns) are not
used as references: mu_s, mu_k and N are recomputed from the scenario's inputs.
"""

from __future__ import annotations

import functools
from dataclasses import dataclass, field

import numpy as np
import pytest
from scipy.interpolate import Akima1DInterpolator

from tiremodel import (
    GRAVITY,
    HybridSimulator,
    InitialState,
    Profile,
    ProfileInterpolation,
    QuarterCar,
    Tire,
    TireParameters,
    VehicleParameters,
)

pytestmark = pytest.mark.filterwarnings("ignore:Event support is experimental")

from quarter_car import M, J, N, R, TRACTION, V_TOL, VEHICLE  # noqa: E402  (the shared quarter car)
TABLE = "Table lookup kinetic friction coefficient"
SIGNAL = "Physical signal friction coefficients"
SAE = "Pressure and velocity dependent (SAE J2452)"
TABLE_SLIP = (0.0, 0.02, 0.06, 0.15, 0.6, 1.0)  # the default table (relative slip)
TABLE_MU = (0.89, 0.88, 0.8, 0.75, 0.7, 0.7)
ABS_SLIP = (0.0, 1.0, 3.0, 8.0, 20.0, 70.0)  # rad/s: a locked wheel at 20 m/s has S = 66.7 rad/s


def lin(bp, val) -> Profile:
    return Profile(tuple(bp), tuple(val))


def held(bp, val) -> Profile:
    return Profile(tuple(bp), tuple(val), ProfileInterpolation.PREVIOUS)


# torque programmes: a launch that breaks traction and, falling back, locks again;
# a brake ramp that breaks traction and locks the wheel; a brake that releases
LAUNCH = lin((0.0, 0.3, 0.5), (0.0, 1500.0, 300.0))
BRAKE = lin((0.0, 0.3), (0.0, -3000.0))
BRAKE_RELEASE = lin((0.0, 0.3, 0.6, 0.7), (0.0, -2000.0, -2000.0, -300.0))


@dataclass
class Scenario:
    params: dict
    initial: InitialState
    torque: Profile
    t_end: float
    dt_out: float
    visits: frozenset  # the modes the run must go through (derived below)
    vehicle: VehicleParameters = VEHICLE
    inputs: dict = field(default_factory=dict)  # mu_s / mu_k profiles (physical-signal model)
    stop: bool = False

    @property
    def braking(self) -> bool:
        return min(self.torque.values) < 0 and self.initial.speed > 0


# Modes each scenario visits, with MOBILITY = 1/m + r^2/J = 0.0775 1/kg. Traction breaks when
# F_req = (r T/J)/MOBILITY exceeds mu_s N = 3530 N, i.e. at |T| = 1094 N*m (0.219 s into LAUNCH,
# 0.109 s into BRAKE, 0.164 s into BRAKE_RELEASE): SLIP+ when driving, SLIP- when braking.
# Every scenario ends in traction: the final demands need |F_req| = 968 N (300 N*m) or
# 1935 N (600 N*m) < mu_s N, the slip velocity returns to the band (LAUNCH: dv_s/dt =
# r T/J - mu_k N MOBILITY = 75 - 213 < 0 at 300 N*m; BRAKE_RELEASE: the released wheel spins
# back up; BRAKE: the slide ends at rest), and a slipping start (v_s0 < 0, or > 0 from a
# spinning wheel) is driven to the band by the kinetic force within a few tens of ms.
LAUNCHING = frozenset({0, 1})
BRAKING = frozenset({-1, 0})
TR = {"initial_traction_state": TRACTION}
TAB = {"friction_model": TABLE}
SMOOTH = {"friction_model": TABLE, "friction_interpolation_type": "Smooth"}
COMPLIANT = {"enable_compliance": True}
INERTIA = {"enable_compliance": True, "enable_inertia": True}

SCENARIOS = {
    "fixed-launch": Scenario(TR, InitialState(2.0), LAUNCH, 1.5, 0.005, LAUNCHING),
    "fixed-brake-stop": Scenario(TR, InitialState(20.0), BRAKE, 4.0, 0.005, BRAKING, stop=True),
    "fixed-brake-release": Scenario(TR, InitialState(20.0), BRAKE_RELEASE, 2.0, 0.005, BRAKING),
    "fixed-slipping-start": Scenario({}, InitialState(20.0, wheel_speed=50.0), BRAKE_RELEASE, 2.0, 0.005, BRAKING),
    "table-linear-brake": Scenario({**TR, **TAB}, InitialState(20.0), BRAKE_RELEASE, 2.0, 0.005, BRAKING),
    "table-smooth-launch": Scenario({**TR, **SMOOTH}, InitialState(2.0), LAUNCH, 1.5, 0.005, LAUNCHING),
    "table-smooth-brake": Scenario({**TR, **SMOOTH}, InitialState(20.0), BRAKE, 4.0, 0.005, BRAKING, stop=True),
    "table-absolute-brake": Scenario({**TR, **TAB, "slip_friction_parameterization": "Absolute",
                                      "slip_vector": list(ABS_SLIP)}, InitialState(20.0), BRAKE_RELEASE, 2.0, 0.005,
                                     BRAKING),
    # mu_s steps down and up, mu_k ramps down through the capped range: steps off the output grid
    "signal-launch": Scenario({**TR, "friction_model": SIGNAL}, InitialState(2.0), LAUNCH, 1.5, 0.005, LAUNCHING,
                              inputs={"mu_s": held((0.0, 0.6002, 1.1002), (0.9, 0.5, 0.8)),
                                      "mu_k": lin((0.0, 1.0, 1.5), (0.7, 0.45, 0.2))}),
    "signal-brake": Scenario({**TR, "friction_model": SIGNAL}, InitialState(20.0), BRAKE, 4.0, 0.005, BRAKING,
                             stop=True,
                             inputs={"mu_s": held((0.0, 1.0002), (0.9, 0.6)), "mu_k": held((0.0, 1.0002), (0.7, 0.5))}),
    "compliance-launch": Scenario({**TR, **COMPLIANT}, InitialState(2.0), LAUNCH, 1.5, 0.005, LAUNCHING),
    "compliance-spin-start": Scenario(COMPLIANT, InitialState(0.0, wheel_speed=20.0), LAUNCH, 1.5, 0.002,
                                      LAUNCHING),
    "compliance-brake": Scenario({**TR, **COMPLIANT}, InitialState(20.0), BRAKE_RELEASE, 2.0, 0.005, BRAKING),
    "inertia-launch": Scenario({**TR, **INERTIA}, InitialState(2.0), LAUNCH, 1.5, 0.005, LAUNCHING),
    "inertia-brake": Scenario({**TR, **INERTIA}, InitialState(20.0), BRAKE, 4.0, 0.005, BRAKING, stop=True),
    "inertia-slipping-start": Scenario(INERTIA, InitialState(10.0, wheel_speed=20.0), lin((0.0,), (600.0,)), 1.0,
                                       0.001, BRAKING),
    "resistance-const-brake": Scenario({**TR, "enable_resistance": True}, InitialState(20.0), BRAKE_RELEASE, 2.0,
                                       0.005, BRAKING),
    "resistance-sae-launch": Scenario({**TR, "enable_resistance": True, "rolling_resistance_parameterization": SAE},
                                      InitialState(2.0), LAUNCH, 1.5, 0.005, LAUNCHING),
    "drag-launch": Scenario(TR, InitialState(2.0), LAUNCH, 1.5, 0.005, LAUNCHING,
                            vehicle=VehicleParameters(mass=M, wheel_inertia=J, drag_area=0.8)),
}

def cases(invariant: str):
    return list(SCENARIOS)


@functools.lru_cache(maxsize=None)
def run(name: str):
    """(scenario, parameters, result) of a scenario, simulated once."""
    sc = SCENARIOS[name]
    tp = TireParameters.from_mapping(sc.params, warn=False)
    sim = HybridSimulator(QuarterCar(Tire(tp), sc.vehicle, stop_when_stopped=sc.stop).build(), tp)
    inputs = {"T": sc.torque, "N": Profile.constant(N), **sc.inputs}
    res = sim.run(sc.initial, inputs, t_end=sc.t_end, dt_out=sc.dt_out)
    return sc, tp, res


def expected_mu(name: str):
    """mu_s and mu_k on every row, from the scenario's inputs and states (spec section 5)."""
    sc, tp, res = run(name)
    n_rows = len(res.t)
    if tp.uses_signal:
        mu_s = np.maximum(sc.inputs["mu_s"].value(res.t), 0.0)
        mu_k = np.minimum(np.maximum(sc.inputs["mu_k"].value(res.t), 0.0), mu_s)
        return mu_s, mu_k, np.ones(n_rows, bool)
    mu_s = np.full(n_rows, tp.static_friction_coefficient)
    if not tp.uses_table:
        return mu_s, np.full(n_rows, tp.kinetic_friction_coefficient), np.ones(n_rows, bool)
    # the slip the table sees: the tread ring's with tread inertia; the axle's (S_0) with
    # a massless tread behind compliance; the wheel's for a rigid tire
    omega = res.Omega_t if tp.enable_inertia else res.Omega
    v_s = R * omega - res.V_x
    if tp.slip_friction_parameterization.value == "Absolute":
        slip = np.abs(v_s / R)
    else:
        slip = np.abs(v_s / np.maximum(np.abs(res.V_x), V_TOL))
    x, y = np.array(tp.slip_vector), np.array(tp.kinetic_friction_coefficient_vector)
    inside = slip <= x[-1]  # extrapolation is not checked here
    if tp.friction_interpolation_type.value == "Smooth":
        mu_k = Akima1DInterpolator(x, y, method="makima")(np.minimum(slip, x[-1]))
    else:
        mu_k = np.interp(slip, x, y)
    return mu_s, np.clip(mu_k, 0.0, mu_s), inside


# -- the invariants ----------------------------------------------------------------------------
@pytest.mark.parametrize("name", cases("modes"))
def test_modes(name):
    # Written modes are -1, 0, +1; the run visits the modes derived above and ends in traction.
    sc, _, res = run(name)
    assert set(np.unique(res.mode)) <= {-1, 0, 1}
    assert set(np.unique(res.mode)) >= sc.visits
    assert res.mode[-1] == 0
    assert res.t[-1] == pytest.approx(sc.t_end) or sc.stop


@pytest.mark.parametrize("name", cases("traction_limit"))
def test_traction_force_within_static_limit(name):
    # |F_x| <= mu_s N in traction, up to the algebraic solve (1e-6 relative).
    _, _, res = run(name)
    mu_s, _, _ = expected_mu(name)
    traction = res.mode == 0
    assert np.all(np.abs(res.F_x[traction]) <= mu_s[traction] * N * (1 + 1e-6))


@pytest.mark.parametrize("name", cases("slip_force"))
def test_slip_force_is_kinetic(name):
    # |F_x| = mu_k N while slipping (spec section 5); the table is checked within its range.
    _, _, res = run(name)
    _, mu_k, inside = expected_mu(name)
    rows = (res.mode != 0) & inside
    assert rows.sum() >= 10
    np.testing.assert_allclose(np.abs(res.F_x[rows]), mu_k[rows] * N, rtol=1e-6)


@pytest.mark.parametrize("name", cases("slip_force_sign"))
def test_slip_force_sign_follows_slip_velocity(name):
    # SLIP+ is v_s > 0 with F_x = +F_k, SLIP- the mirror (spec section 6): the road force
    # always opposes the tread's sliding. The reported mode agrees with the force's sign.
    _, _, res = run(name)
    rows = (res.mode != 0) & (np.abs(res.v_s) > 1e-9) & (np.abs(res.F_x) > 1e-6)
    assert rows.any()
    bad = rows & (np.sign(res.F_x) != np.sign(res.v_s))
    assert not bad.any(), f"{bad.sum()} rows, first at t = {res.t[bad][0]:.4f} s"
    np.testing.assert_array_equal(np.sign(res.F_x[rows]), res.mode[rows])


@pytest.mark.parametrize("name", cases("energy"))
def test_energy_balance_closes(name):
    # Section 10: stored(t) - stored(0) = axle work - friction, rolling, drag and damper
    # losses - plastic-lock losses. Residual below 1e-5 of the largest stored energy.
    sc, tp, res = run(name)
    stored = 0.5 * M * res.V_x**2 + 0.5 * J * res.Omega**2
    if tp.enable_compliance:
        stored = stored + 0.5 * tp.k_longitudinal * res.u**2
    if tp.enable_inertia:
        stored = stored + 0.5 * tp.I_tire * res.Omega_t**2
    scale = np.max(np.abs(stored))
    np.testing.assert_allclose(res.E_stored, stored, rtol=1e-9, atol=1e-9 * scale)
    assert np.max(np.abs(res.energy_balance())) <= 1e-5 * scale


@pytest.mark.parametrize("name", cases("dissipation"))
def test_friction_only_dissipates(name):
    # Section 10: slipping friction dissipates F_k |v_s| >= 0, traction nothing, a plastic
    # lock loses the kinetic energy of its velocity jump: the friction integral never falls.
    _, _, res = run(name)
    scale = np.max(np.abs(res.E_stored))
    assert np.all(np.diff(res.E_friction) >= -1e-9 * scale)
    assert all(e.energy_lost >= 0 for e in res.events)


def n_locks(res) -> int:
    return sum(1 for e in res.events if e.reason == "lock")


def max_deceleration(name) -> float:
    """mu_s g plus the rolling resistance and drag at their largest [m/s^2]."""
    sc, tp, res = run(name)
    mu_s, _, _ = expected_mu(name)
    v_max = np.max(np.abs(res.V_x))
    drag = 0.5 * sc.vehicle.air_density * sc.vehicle.drag_area * v_max**2
    return mu_s.max() * GRAVITY + (np.max(np.abs(res.F_rr)) + drag) / M


@pytest.mark.parametrize("name", cases("speed_bound"))
def test_speed_changes_at_most_at_friction_limit(name):
    # m |dV/dt| <= mu_s N + F_rr + drag (section 10), plus a jump < v_tol per plastic lock.
    _, _, res = run(name)
    v0 = res.V_x[0]
    bound = max_deceleration(name) * res.t + n_locks(res) * V_TOL
    assert np.all(np.abs(res.V_x - v0) <= bound * (1 + 1e-6) + 1e-9)


@pytest.mark.parametrize("name", [n for n in cases("stopping_distance")
                                  if SCENARIOS[getattr(n, "values", (n,))[0]].braking])
def test_braking_distance_at_least_ideal(name):
    # Work on the hub: (v0^2 - V^2)/2 <= a_max x with a_max = mu_s g (+ resistances), so
    # x >= (v0^2 - V^2)/(2 a_max); the stopping distance is >= v0^2/(2 mu_s g). Each
    # plastic lock drops V by < v_tol, i.e. v^2/2 by < v0 v_tol.
    sc, tp, res = run(name)
    v0 = sc.initial.speed
    a_max = max_deceleration(name)
    forward = np.cumprod(res.V_x >= -1e-9).astype(bool)  # up to the first reversal
    slack = n_locks(res) * v0 * V_TOL
    need = (v0**2 - res.V_x[forward] ** 2) / 2 - slack
    assert np.all(res.x[forward] >= need / a_max * (1 - 1e-6))
    if sc.stop:
        assert res.V_x[-1] == pytest.approx(0.0, abs=1e-6)  # the run ends at standstill
        assert res.x[-1] >= v0**2 / (2 * a_max) - slack / a_max
