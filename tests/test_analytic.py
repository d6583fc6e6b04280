"""Closed-form cases of the tire model (tire-model.md, sections 3 to 8).

Every expected value here is derived by hand in the comments from the spec's
equations, never read back from the package. The common quarter car is
m = 400 kg on the hub, J = 1.2 kg*m^2 on the axle, r = 0.3 m (the default
radius), N = m*g on flat ground.

Tolerances. IDAS runs at reltol 1e-9 with absolute tolerances of 1e-9 m/s on
V_x, so on these piecewise-polynomial trajectories the integration error is of
order 1e-9 relative; ``REL`` = 1e-6 leaves three decades of margin and is still
far below any modelling error a test is meant to catch (a wrong inertia, a
missing term, a misplaced event are all >= 1e-3). The DAE's algebraic unknowns
(F_x, the axle torque T) are solved by IDAS's Newton iteration to its own
tolerance, a few 1e-9 relative: ``ALG`` = 1e-7. Values computed directly from
inputs (F_s, F_k, the tire functions) are exact to round-off: ``EXACT`` = 1e-12.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy.integrate import solve_ivp

from tiremodel import (
    GRAVITY,
    Basis,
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
SLIPPING = "Tire is initially slipping"
REL = 1e-6
ALG = 1e-7
EXACT = 1e-12

# Rigid tire in traction (r*Omega = V_x): eliminating dOmega/dt between
#   m dV/dt = F_x - F_res     and     J dOmega/dt = T - r F_x,   r dOmega/dt = dV/dt
# gives F_req = (r T/J + F_res/m) / (1/m + r^2/J). While slipping with F_x = sigma*F_k
# and no resistances, the slip velocity v_s = r Omega - V_x obeys
#   dv_s/dt = r T/J - F_x * (1/m + r^2/J).
MOBILITY = 1.0 / M + R**2 / J  # 0.0775 1/kg


def traction_force(torque: float, resist: float = 0.0) -> float:
    """F_req of a rigid tire in traction [N] (derivation above)."""
    return (R * torque / J + resist / M) / MOBILITY


def const(value: float) -> Profile:
    return Profile.constant(value)


def held(breakpoints, values, basis: Basis = Basis.TIME) -> Profile:
    return Profile(tuple(breakpoints), tuple(values), ProfileInterpolation.PREVIOUS, basis)


@pytest.fixture(scope="module")
def make():
    """A cached factory: make(plant options..., **tire parameters) -> (simulator, tire)."""
    cache: dict[str, tuple[HybridSimulator, Tire]] = {}

    def _make(*, vehicle: VehicleParameters = VEHICLE, distance_profiles=None, stop_when_stopped=False, **params):
        key = repr((sorted(params.items()), vehicle, distance_profiles, stop_when_stopped))
        if key not in cache:
            tp = TireParameters.from_mapping(params, warn=False)
            tire = Tire(tp)
            plant = QuarterCar(tire, vehicle, distance_profiles=distance_profiles,
                               stop_when_stopped=stop_when_stopped).build()
            cache[key] = (HybridSimulator(plant, tp), tire)
        return cache[key]

    return _make


def mode_events(res):
    return [e for e in res.events if e.kind == "mode"]


# -- 1. constant torque in traction ------------------------------------------------------------
@pytest.mark.parametrize(
    "torque, v0",
    [(200.0, 0.0), (600.0, 0.0), (1000.0, 5.0), (-600.0, 10.0)],
    ids=["200Nm", "600Nm", "1000Nm-from-5", "brake-600Nm-from-10"],
)
def test_constant_torque_traction(make, torque, v0):
    # F = (r T/J)/(1/m + r^2/J) is constant: 645, 1935, 3226 and -1935 N, all below
    # mu_s*N = 0.9*3922.66 = 3530 N, so the tire never breaks away. Then
    # V(t) = v0 + F t/m, x(t) = v0 t + F t^2/(2m), Omega = V/r. The brake case
    # (negative demand) stops the wheel at t = v0*m/|F| = 2.07 s > t_end: the
    # brake applies T_axle = T = -600 N*m against the forward rotation throughout.
    sim, _ = make(initial_traction_state=TRACTION)
    F = traction_force(torque)
    assert abs(F) < 0.9 * N
    res = sim.run(InitialState(speed=v0), {"T": const(torque), "N": const(N)}, t_end=1.5, dt_out=0.005)
    t = res.t
    assert t[-1] == pytest.approx(1.5)
    assert mode_events(res) == []
    assert np.all(res.mode == 0)
    np.testing.assert_allclose(res.F_x, F, rtol=ALG)
    np.testing.assert_allclose(res.T, torque, rtol=ALG)
    scale = max(abs(v0), abs(F) * 1.5 / M)
    np.testing.assert_allclose(res.V_x, v0 + F * t / M, rtol=0, atol=REL * scale)
    np.testing.assert_allclose(R * res.Omega, v0 + F * t / M, rtol=0, atol=REL * scale)
    np.testing.assert_allclose(res.x, v0 * t + F * t**2 / (2 * M), rtol=0, atol=REL * scale * 1.5)


# -- 2. breakaway on a torque ramp -------------------------------------------------------------
@pytest.mark.parametrize("ramp_time", [0.5, 1.0])
def test_breakaway_on_torque_ramp(make, ramp_time):
    # mu_s = 0.3, mu_k = 0.2. T = 1200 t/ramp_time up to ramp_time, then 1200 N*m.
    # In traction F_req(t) = (r/J) T(t)/MOBILITY = a t, a = r*1200/(J ramp_time MOBILITY);
    # it reaches mu_s*N (1176.8 N) at t_b = mu_s N / a (0.1520 s for the 0.5 s ramp,
    # twice that for 1 s; both inside the ramp since F_req(ramp) = 3226 N > mu_s N).
    # Then SLIP+ with F_x = mu_k N: v_s grows (dv_s/dt = r T/J - mu_k N MOBILITY > 0
    # for T > 243 N*m), so there is no re-lock.
    # Speed: V(t_b) = a t_b^2/(2m), then V(t) = V(t_b) + mu_k N (t - t_b)/m.
    # Wheel: angular momentum J Omega + m r V = integral of T (no resistances).
    mu_s, mu_k = 0.3, 0.2
    sim, _ = make(static_friction_coefficient=mu_s, kinetic_friction_coefficient=mu_k,
                  initial_traction_state=TRACTION)
    t_end = 2.0
    torque = Profile((0.0, ramp_time, t_end), (0.0, 1200.0, 1200.0))
    res = sim.run(InitialState(speed=0.0), {"T": torque, "N": const(N)}, t_end=t_end, dt_out=0.002)

    a = R * 1200.0 / (J * ramp_time * MOBILITY)
    t_b = mu_s * N / a
    assert t_b < ramp_time
    events = mode_events(res)
    assert [(e.reason, e.from_mode, e.to_mode) for e in events] == [("breakaway", 0, 1)]
    assert events[0].t == pytest.approx(t_b, rel=REL)

    before, after = res.t < t_b, res.t > t_b
    assert np.all(res.mode[before] == 0) and np.all(res.mode[after] == 1)
    np.testing.assert_allclose(res.F_x[before], a * res.t[before], rtol=ALG, atol=ALG * N)
    np.testing.assert_allclose(res.F_x[after], mu_k * N, rtol=ALG)

    v_b = a * t_b**2 / (2 * M)
    v_end = v_b + mu_k * N * (t_end - t_b) / M
    impulse = 1200.0 * (t_end - ramp_time / 2)  # integral of T from 0 to t_end
    assert res.V_x[-1] == pytest.approx(v_end, rel=REL)
    assert res.Omega[-1] == pytest.approx((impulse - M * R * v_end) / J, rel=REL)


@pytest.mark.parametrize("dt_out", [0.001, 0.01, 0.1])
def test_breakaway_is_located_to_time_tol_whatever_the_output_step(make, dt_out):
    # The breakaway above (0.5 s ramp: F_req = a t) seen from output grids of 1 ms to 0.1 s: the guards are looked
    # at every row or every check step (10 ms), so the first bracket of the crossing is 1 to 10 ms wide, and it
    # must still end within SolverOptions.time_tol (1e-10 s) of the crossing, the same instant on every grid.
    # The guard (F_s - |F_req|) / (m g) counts as crossed below -guard_tol, i.e. at F_req = mu_s N + guard_tol m g,
    # reached guard_tol m g / a after t_b; the instant returned is the crossed end of a bracket of width
    # time_tol .. 2 time_tol about it.
    sim, _ = make(static_friction_coefficient=0.3, kinetic_friction_coefficient=0.2, initial_traction_state=TRACTION)
    torque = Profile((0.0, 0.5, 2.0), (0.0, 1200.0, 1200.0))
    res = sim.run(InitialState(speed=0.0), {"T": torque, "N": const(N)}, t_end=2.0, dt_out=dt_out)
    a = R * 1200.0 / (J * 0.5 * MOBILITY)
    t_cross = 0.3 * N / a + sim.options.guard_tol * M * GRAVITY / a
    (event,) = mode_events(res)
    assert 0.0 <= event.t - t_cross <= 2 * sim.options.time_tol + 1e-15


# -- 3. a slipping wheel locks by a plastic impulse --------------------------------------------
@pytest.mark.parametrize("omega0", [30.0, 32.0, 36.0], ids=["braking-1.0", "braking-0.4", "driving+0.8"])
def test_slipping_wheel_locks(make, omega0):
    # V0 = 10 m/s, T = 0, mu_k = 0.2: v_s(0) = r*omega0 - V0 = -1.0, -0.4, +0.8 m/s, so
    # the tire slips on side sigma = sign(v_s0) with F_x = sigma*F_k. The friction
    # drives v_s towards 0 at the constant rate F_k*MOBILITY = 784.5*0.0775 = 60.8 m/s^2:
    #   t_lock = (|v_s0| - v_tol) / (F_k MOBILITY)      (the band edge |v_s| = v_tol),
    #   V(t_lock) = V0 + sigma F_k t_lock/m,  Omega(t_lock) = omega0 - sigma r F_k t_lock/J.
    # Locking with T = 0 needs F_req = 0 <= F_s, so it locks at the band edge, and the
    # plastic reset gives V+ = (m V + (J/r) Omega)/(m + J/r^2), Omega+ = V+/r; afterwards
    # nothing acts, V stays V+. The impulse dissipates
    #   dE = 1/2 m V^2 + 1/2 J Omega^2 - 1/2 (m + J/r^2) V+^2.
    mu_k = 0.2
    sim, _ = make(static_friction_coefficient=0.3, kinetic_friction_coefficient=mu_k)
    v0 = 10.0
    res = sim.run(InitialState(speed=v0, wheel_speed=omega0), {"T": const(0.0), "N": const(N)},
                  t_end=0.2, dt_out=0.001)
    v_s0 = R * omega0 - v0
    sigma = 1 if v_s0 > 0 else -1
    F_k = mu_k * N
    t_lock = (abs(v_s0) - V_TOL) / (F_k * MOBILITY)
    v_lock = v0 + sigma * F_k * t_lock / M
    w_lock = omega0 - sigma * R * F_k * t_lock / J
    v_plus = (M * v_lock + (J / R) * w_lock) / (M + J / R**2)
    lost = 0.5 * M * v_lock**2 + 0.5 * J * w_lock**2 - 0.5 * (M + J / R**2) * v_plus**2

    events = mode_events(res)
    assert [(e.reason, e.from_mode, e.to_mode) for e in events] == [("lock", sigma, 0)]
    assert events[0].t == pytest.approx(t_lock, rel=REL)
    assert events[0].energy_lost == pytest.approx(lost, rel=1e-4)  # ~6.45e-4 J: a difference of large terms

    before, after = res.t < t_lock, res.t > t_lock
    assert np.all(res.mode[before] == sigma) and np.all(res.mode[after] == 0)
    np.testing.assert_allclose(res.F_x[before], sigma * F_k, rtol=ALG)
    np.testing.assert_allclose(res.V_x[before], v0 + sigma * F_k * res.t[before] / M, rtol=REL)
    np.testing.assert_allclose(res.V_x[after], v_plus, rtol=REL)
    np.testing.assert_allclose(R * res.Omega[after], v_plus, rtol=REL)


# -- 4. sliding on a locked brake to a stop ----------------------------------------------------
BRAKE_V0 = 20.0
BRAKE_TORQUE = -3000.0


@pytest.mark.parametrize("omega0", [0.0, 0.9 * BRAKE_V0 / R], ids=["locked-at-start", "rolling-slower"])
def test_locked_brake_sliding_distance(make, omega0):
    # Defaults mu_s = 0.9, mu_k = 0.7; V0 = 20 m/s, slipping (v_s0 = r*omega0 - V0 < 0),
    # brake demand -3000 N*m. The hub sees F_x = -mu_k N from t = 0, so
    # dV/dt = -mu_k g whatever the wheel does. The wheel: J dOmega/dt = -3000 + r mu_k N
    # = -2176 N*m, so it stops at t_w = omega0 J / 2176 (0.0331 s from 60 rad/s), and
    # the brake holds it (holding torque r mu_k N = 824 N*m < 3000). At V = v_tol the
    # tire locks on a held wheel: V+ = 0 (spec section 6). Hence
    #   t_stop = (V0 - v_tol)/(mu_k g),  x_stop = (V0^2 - v_tol^2)/(2 mu_k g) ~ V0^2/(2 mu_k g)
    # (the lock shortens the slide by v_tol^2/(2 mu_k g) = 7e-6 m).
    mu_k = 0.7
    sim, _ = make(stop_when_stopped=True)
    res = sim.run(InitialState(speed=BRAKE_V0, wheel_speed=omega0), {"T": const(BRAKE_TORQUE), "N": const(N)},
                  t_end=4.0, dt_out=0.01)
    a = mu_k * GRAVITY
    t_stop = (BRAKE_V0 - V_TOL) / a
    sliding = res.t < t_stop
    assert np.all(res.mode[sliding] == -1)
    np.testing.assert_allclose(res.V_x[sliding], BRAKE_V0 - a * res.t[sliding], rtol=0, atol=REL * BRAKE_V0)
    np.testing.assert_allclose(res.F_x[sliding], -mu_k * N, rtol=ALG)

    brake = [e for e in res.events if e.kind == "brake"]
    assert brake and brake[0].reason == "brake locks wheel"
    assert brake[0].t == pytest.approx(omega0 * J / (-BRAKE_TORQUE - R * mu_k * N), abs=REL)
    lock = [e for e in mode_events(res) if e.reason == "lock"]
    assert len(lock) == 1 and lock[0].t == pytest.approx(t_stop, rel=REL)

    x_stop = res.x.max()
    assert x_stop == pytest.approx((BRAKE_V0**2 - V_TOL**2) / (2 * a), rel=REL)
    assert x_stop == pytest.approx(BRAKE_V0**2 / (2 * a), rel=1e-6)
    assert np.all(np.abs(res.V_x[res.t > t_stop]) < 1e-9)  # held at rest after the lock


def test_stop_when_stopped_ends_run_at_standstill(make):
    # Same slide as above from a locked wheel: V_x reaches 0 (exactly, by the lock on a
    # held wheel) at t_stop = (V0 - v_tol)/(mu_k g) = 2.9120 s; with stop_when_stopped
    # the run must end there, with a "stop" event, not run on to t_end.
    sim, _ = make(stop_when_stopped=True)
    res = sim.run(InitialState(speed=BRAKE_V0, wheel_speed=0.0), {"T": const(BRAKE_TORQUE), "N": const(N)},
                  t_end=4.0, dt_out=0.01)
    t_stop = (BRAKE_V0 - V_TOL) / (0.7 * GRAVITY)
    stops = [e for e in res.events if e.kind == "stop"]
    assert len(stops) == 1 and stops[0].t == pytest.approx(t_stop, rel=REL)
    assert res.t[-1] == pytest.approx(t_stop, rel=REL)


# -- 5. coast-down with rolling resistance -----------------------------------------------------
@pytest.mark.parametrize("v0", [5.0, 20.0])
def test_coast_down_constant_coefficient(make, v0):
    # Constant model: F_rr = C_rr N tanh(4 V/v_threshold) = C_rr N exactly (in double)
    # for V > 0.005 m/s. In traction, T = 0: m dV/dt = F_x - F_rr, J dOmega/dt = -r F_x,
    # r Omega = V  =>  dV/dt = -C_rr N / (m + J/r^2) = -58.84/413.3 = -0.1424 m/s^2,
    # and F_x = -(J/r^2) dV/dt = +(J/r^2) a (the road spins the wheel down). The tire
    # force 1.9 N is far inside mu_s N, so traction holds; after 5 s V >= 4.29 m/s.
    c_rr = 0.015
    sim, _ = make(initial_traction_state=TRACTION, enable_resistance=True,
                  const_rolling_resistance_coefficient=c_rr)
    res = sim.run(InitialState(speed=v0), {"T": const(0.0), "N": const(N)}, t_end=5.0, dt_out=0.01)
    a = c_rr * N / (M + J / R**2)
    assert np.all(res.mode == 0)
    np.testing.assert_allclose(res.V_x, v0 - a * res.t, rtol=REL)
    np.testing.assert_allclose(res.F_rr, c_rr * N, rtol=EXACT)
    np.testing.assert_allclose(res.F_x, (J / R**2) * a, rtol=REL)


def sae_force(v, n, p=250000.0, alpha=-0.003, beta=0.97, a=0.0084, b=0.00062, c=0.00016, v_th=0.001):
    """SAE J2452 rolling resistance as written in tire-model.md, section 7 (P0 = 1 Pa, N0 = 1 N)."""
    v = np.asarray(v, dtype=float)
    n_pos = max(n, 0.0)
    return p**alpha * n_pos**beta * (a + b * np.abs(v) + c * v**2) * np.tanh(4 * v / v_th)


@pytest.mark.parametrize("v0", [10.0, 25.0])
def test_coast_down_sae_j2452(make, v0):
    # Same coast-down, F_rr(V) from the SAE formula: dV/dt = -F_rr(V)/(m + J/r^2), with
    # F_rr 90-390 N here, so the tire stays in traction. Reference: scipy's DOP853 at
    # rtol 1e-12 on the same scalar ODE.
    sim, _ = make(initial_traction_state=TRACTION, enable_resistance=True,
                  rolling_resistance_parameterization="Pressure and velocity dependent (SAE J2452)")
    res = sim.run(InitialState(speed=v0), {"T": const(0.0), "N": const(N)}, t_end=5.0, dt_out=0.01)
    ref = solve_ivp(lambda t, y: -sae_force(y, N) / (M + J / R**2), (0.0, 5.0), [v0], method="DOP853",
                    t_eval=res.t, rtol=1e-12, atol=1e-12)
    assert ref.success
    assert np.all(res.mode == 0)
    np.testing.assert_allclose(res.V_x, ref.y[0], rtol=REL)
    np.testing.assert_allclose(res.F_rr, sae_force(res.V_x, N), rtol=REL)
    # the SAE deceleration is speed dependent: the run is not a straight line
    assert v0 - res.V_x[-1] > 1.05 * sae_force(res.V_x[-1], N) / (M + J / R**2) * 5.0


@pytest.mark.parametrize(
    "v, expected, tol",
    [(0.002, 25.0, 0.5), (10.0, 92.0, 0.5), (20.0, 255.0, 0.5)],
    ids=["just-above-v_threshold", "10m/s", "20m/s"],
)
def test_sae_sanity_values(v, expected, tol):
    # Spec section 7, SAE defaults, N = 4000 N: (250000)^-0.003 = 0.9634,
    # 4000^0.97 = 3117.6, so F = 3003.6 (A + B|V| + C V^2): 25.24 N at 2 mm/s
    # (tanh(8) = 0.9999998), 91.94 N at 10 m/s, 254.80 N at 20 m/s.
    tire = Tire(TireParameters(enable_resistance=True, rolling_resistance_parameterization="SAE J2452"))
    force = float(tire.rolling_resistance(v, 4000.0))
    assert abs(force - expected) < tol
    assert force == pytest.approx(float(sae_force(v, 4000.0)), rel=1e-12)
    assert float(tire.rolling_resistance(-v, 4000.0)) == pytest.approx(-force, rel=1e-12)  # opposes motion


@pytest.mark.parametrize("v", [0.01, 1.0, 10.0, 20.0, 40.0])
def test_constant_rolling_resistance_value(v):
    # C_rr N = 0.015 * 4000 = 60 N at any speed above v_threshold (tanh(40) = 1 in double),
    # opposing motion, and zero for N <= 0.
    tire = Tire(TireParameters(enable_resistance=True))
    assert float(tire.rolling_resistance(v, 4000.0)) == pytest.approx(60.0, rel=1e-12)
    assert float(tire.rolling_resistance(-v, 4000.0)) == pytest.approx(-60.0, rel=1e-12)
    assert float(tire.rolling_resistance(v, -4000.0)) == 0.0
    assert float(tire.rolling_resistance(0.0, 4000.0)) == 0.0


# -- 6. the engagement threshold F_vertical_threshold ------------------------------------------
@pytest.mark.parametrize("initial", [TRACTION, SLIPPING], ids=["from-traction", "from-slipping"])
@pytest.mark.parametrize("normal", [0.0, 5.0, 9.99])
def test_below_engagement_threshold_no_force(make, initial, normal):
    # N < F_vertical_threshold = 10 N: N_eff = 0, F_s = F_k = 0, the tire transmits no
    # force and slips (spec section 5). With T = 100 N*m from rolling at 5 m/s, the
    # wheel spins up freely: Omega = V0/r + T t/J, V stays V0, mode +1 (v_s > 0).
    sim, _ = make(initial_traction_state=initial)
    v0 = 5.0
    res = sim.run(InitialState(speed=v0), {"T": const(100.0), "N": const(normal)}, t_end=1.0, dt_out=0.01)
    assert np.all(res.mode == 1)
    np.testing.assert_array_equal(res.F_s, 0.0)
    np.testing.assert_array_equal(res.F_k, 0.0)
    np.testing.assert_allclose(res.F_x, 0.0, atol=ALG)
    np.testing.assert_allclose(res.V_x, v0, rtol=REL)
    np.testing.assert_allclose(res.Omega, v0 / R + 100.0 * res.t / J, rtol=REL)


def test_at_engagement_threshold_friction_engages(make):
    # N = F_vertical_threshold exactly: N_eff = N (the gate is N >= threshold), so
    # F_s = 0.9*10 = 9 N. T = 2 N*m needs F_req = (0.3*2/1.2)/0.0775 = 6.45 N < 9 N:
    # the tire stays in traction and drives the car with that force.
    sim, _ = make(initial_traction_state=TRACTION)
    res = sim.run(InitialState(speed=5.0), {"T": const(2.0), "N": const(10.0)}, t_end=1.0, dt_out=0.01)
    assert np.all(res.mode == 0)
    np.testing.assert_allclose(res.F_x, traction_force(2.0), rtol=ALG)
    np.testing.assert_allclose(res.F_s, 9.0, rtol=EXACT)


def test_normal_force_step_below_threshold_breaks_traction(make):
    # Traction at 5 m/s with T = 100 N*m (F_req = 322.6 N, well inside 0.9*N); at
    # t = 0.5005 s the normal force steps from N to 5 N < threshold: traction must
    # break at that instant (a guard an input jump violates, spec section 6), then
    # F_x = 0 and the wheel spins up at T/J.
    sim, _ = make(initial_traction_state=TRACTION)
    t_step = 0.5005
    res = sim.run(InitialState(speed=5.0), {"T": const(100.0), "N": held((0.0, t_step), (N, 5.0))},
                  t_end=1.0, dt_out=0.01)
    events = mode_events(res)
    assert len(events) == 1 and events[0].from_mode == 0 and events[0].to_mode == 1
    assert events[0].t == pytest.approx(t_step, abs=1e-12)
    before, after = res.t < t_step, res.t > t_step
    assert np.all(res.mode[before] == 0) and np.all(res.mode[after] == 1)
    np.testing.assert_allclose(res.F_x[before], traction_force(100.0), rtol=ALG)
    np.testing.assert_allclose(res.F_x[after], 0.0, atol=ALG)
    v_step = 5.0 + traction_force(100.0) * t_step / M
    np.testing.assert_allclose(res.V_x[after], v_step, rtol=REL)


def test_normal_force_ramp_through_threshold_while_slipping(make):
    # Slipping (V0 = 5 m/s, Omega0 = 30 rad/s: v_s = +4 m/s), T = 0, N ramps from 100 N
    # to 0 over 1 s and crosses F_vertical_threshold = 10 N at t = 0.9 s. Until then
    # F_x = mu_k N = 0.7 N(t); after, N_eff = 0 and F_x = 0. The slip velocity only
    # falls by MOBILITY * integral(F_k) <= 0.0775*0.7*49.5 = 2.7 m/s, so the tire
    # keeps slipping forward the whole run.
    sim, _ = make()
    normal = Profile((0.0, 1.0), (100.0, 0.0))
    res = sim.run(InitialState(speed=5.0, wheel_speed=30.0), {"T": const(0.0), "N": normal}, t_end=1.5, dt_out=0.01)
    assert res.t[-1] == pytest.approx(1.5)
    assert np.all(res.mode == 1)
    n_in = normal.value(res.t)
    expected = np.where(n_in >= 10.0, 0.7 * n_in, 0.0)
    np.testing.assert_allclose(res.F_x, expected, rtol=ALG, atol=ALG * 100.0)


# -- 7. physical-signal friction coefficients --------------------------------------------------
SIGNAL = "Physical signal friction coefficients"
HOLD_TORQUE = 600.0  # F_req = 1935.5 N = 0.493 N: held by mu_s = 0.8, not by 0.3


@pytest.mark.parametrize("t_step", [0.5, 1.0005])
def test_signal_friction_step_breaks_traction(make, t_step):
    # mu_s steps 0.8 -> 0.3 (held profile) at t_step, mu_k = 0.2, T = 600 N*m from rest
    # in traction: F_req = 1935.5 N < 0.8 N = 3138 N before, > 0.3 N = 1177 N after,
    # so traction breaks exactly at t_step (evaluated at the input jump, spec section 6);
    # then F_x = mu_k N = 784.5 N.
    sim, _ = make(friction_model=SIGNAL, initial_traction_state=TRACTION)
    inputs = {"T": const(HOLD_TORQUE), "N": const(N), "mu_s": held((0.0, t_step), (0.8, 0.3)),
              "mu_k": const(0.2)}
    res = sim.run(InitialState(speed=0.0), inputs, t_end=1.5, dt_out=0.01)
    F = traction_force(HOLD_TORQUE)
    events = mode_events(res)
    assert [(e.reason, e.from_mode, e.to_mode) for e in events] == [("breakaway", 0, 1)]
    assert events[0].t == pytest.approx(t_step, abs=1e-12)
    before, after = res.t < t_step, res.t > t_step
    assert np.all(res.mode[before] == 0) and np.all(res.mode[after] == 1)
    np.testing.assert_allclose(res.F_x[before], F, rtol=ALG)
    np.testing.assert_allclose(res.F_x[after], 0.2 * N, rtol=ALG)
    np.testing.assert_allclose(res.mu_s[after], 0.3, rtol=EXACT)


def test_signal_friction_step_over_distance(make):
    # The same step, placed at x = 2 m of a profile over distance. In traction
    # x(t) = F t^2/(2m), so the step (and the breakaway) is at t = sqrt(2 m x/F) = 0.90921 s.
    # The step is a zero-crossing of the distance, located by IDAS between output
    # rows (dt_out = 10 ms, i.e. 1.1 % of t); 1e-4 relative is loose for IDAS's root
    # location yet 100 times finer than snapping to an output row.
    x_step = 2.0
    mu_s = held((0.0, x_step), (0.8, 0.3), Basis.DISTANCE)
    sim, _ = make(friction_model=SIGNAL, initial_traction_state=TRACTION, distance_profiles={"mu_s": mu_s})
    inputs = {"T": const(HOLD_TORQUE), "N": const(N), "mu_s": mu_s, "mu_k": const(0.2)}
    res = sim.run(InitialState(speed=0.0), inputs, t_end=1.5, dt_out=0.01)
    F = traction_force(HOLD_TORQUE)
    t_step = math.sqrt(2 * M * x_step / F)
    events = mode_events(res)
    assert [(e.reason, e.from_mode, e.to_mode) for e in events] == [("breakaway", 0, 1)]
    assert events[0].t == pytest.approx(t_step, rel=1e-4)
    assert np.all(res.mode[res.x < x_step * (1 - 1e-4)] == 0)
    assert np.all(res.mode[res.x > x_step * (1 + 1e-4)] == 1)


# -- 8. carcass compliance at steady state -----------------------------------------------------
@pytest.mark.parametrize("torque, k", [(600.0, 1e6), (300.0, 2e5)])
def test_compliance_steady_state(make, torque, k):
    # Start spinning (V0 = 0, Omega0 = 20 rad/s): the tire slips, the spring loads up,
    # and it locks within ~0.1 s. In traction the tread rolls on the road, so
    # du/dt = r Omega - V and, with F_x = F_c = k u + c du/dt,
    #   d^2u/dt^2 + c MOBILITY du/dt + k MOBILITY u = r T/J,
    # a damped oscillator (decay rate c MOBILITY/2 = 38.75 1/s, for any k) whose
    # steady state is u = F/k with F = (r T/J)/MOBILITY, the rigid closed form.
    # After > 1.5 s of traction the transient is below e^-58.
    sim, _ = make(enable_compliance=True, k_longitudinal=k)
    res = sim.run(InitialState(speed=0.0, wheel_speed=20.0), {"T": const(torque), "N": const(N)},
                  t_end=2.0, dt_out=0.001)
    events = mode_events(res)
    assert events and events[-1].reason == "lock" and events[-1].t < 0.5
    assert np.all(res.mode[res.t > events[-1].t] == 0)
    F = traction_force(torque)
    assert res.F_x[-1] == pytest.approx(F, rel=REL)
    assert res.u[-1] == pytest.approx(F / k, rel=REL)
    # and the spring force is not the rigid one during the transient (the test can fail)
    first = np.flatnonzero(res.t > events[-1].t)[0]
    assert abs(res.F_x[first] - F) > 1e-3 * F


def test_compliance_traction_start_at_rest(make):
    # "Initially in traction" at rest with u = 0 is consistent: r Omega = V = 0 and the
    # spring is relaxed, so v_s = 0 (spec sections 3 and 6). The run must start in
    # traction and stay there (F = 1935 N < mu_s N), reaching u = F/k.
    sim, _ = make(enable_compliance=True, initial_traction_state=TRACTION)
    res = sim.run(InitialState(speed=0.0), {"T": const(HOLD_TORQUE), "N": const(N)}, t_end=2.0, dt_out=0.001)
    assert np.all(res.mode == 0)
    F = traction_force(HOLD_TORQUE)
    assert res.F_x[-1] == pytest.approx(F, rel=REL)
    assert res.u[-1] == pytest.approx(F / 1e6, rel=REL)


# -- 9. slip definitions ------------------------------------------------------------------------
@pytest.mark.parametrize(
    "param, v, omega, s_expected, vs_expected",
    [
        # Relative: S = -v_s / max(|V|, v_tol), v_s = r Omega - V
        ("Relative", 20.0, 60.0, 0.1, -2.0),  # braking: 18 m/s wheel on a 20 m/s road
        ("Relative", 20.0, 70.0, -0.05, 1.0),  # driving spin
        ("Relative", 0.005, 0.1, -2.5, 0.025),  # below the floor: divided by 0.01, not 0.005
        ("Relative", 0.0, 1.0, -30.0, 0.3),  # standstill: finite thanks to the floor
        ("Relative", 0.02, 0.0, 1.0, -0.02),  # locked wheel just above the floor
        ("Relative", -5.0, -10.0, -0.4, 2.0),  # reversing: |V| in the denominator
        # Absolute: S = V/r - Omega = -v_s/r [rad/s]
        ("Absolute", 20.0, 60.0, 20.0 / 3.0, -2.0),
        ("Absolute", 0.005, 0.1, -0.025 / 0.3, 0.025),
        ("Absolute", -5.0, -10.0, -2.0 / 0.3, 2.0),
    ],
)
def test_slip_definition(param, v, omega, s_expected, vs_expected):
    tire = Tire(TireParameters(slip_friction_parameterization=param))
    s, v_s = (float(q) for q in tire.slip(v, omega))
    assert v_s == pytest.approx(vs_expected, rel=1e-12, abs=1e-15)
    assert s == pytest.approx(s_expected, rel=1e-12, abs=1e-15)


@pytest.mark.parametrize("param", ["Relative", "Absolute"])
@pytest.mark.parametrize(
    "v0, omega0, t_end, dt",
    [(0.0, 1.0, 0.01, 1e-4), (10.0, 30.0, 0.05, 1e-3)],
    ids=["from-standstill", "braking-at-10"],
)
def test_slip_output_in_simulation(make, param, v0, omega0, t_end, dt):
    # The S output of a run against section 4 on every row. From standstill (v_s = 0.3 m/s,
    # T = 0, mu_k = 0.2) the tire locks at t = (0.3 - 0.01)/60.8 = 4.8 ms with V still
    # below 0.01 m/s, so every slipping row exercises the floor; the second run slips at
    # V ~ 10 m/s, above it.
    sim, _ = make(static_friction_coefficient=0.3, kinetic_friction_coefficient=0.2,
                  slip_friction_parameterization=param)
    res = sim.run(InitialState(speed=v0, wheel_speed=omega0), {"T": const(0.0), "N": const(N)},
                  t_end=t_end, dt_out=dt)
    slipping = res.mode != 0
    assert slipping.sum() >= 5
    v_s = R * res.Omega - res.V_x
    np.testing.assert_allclose(res.v_s, v_s, rtol=1e-9, atol=1e-12)
    if param == "Relative":
        expected = -v_s / np.maximum(np.abs(res.V_x), V_TOL)
        if v0 == 0.0:
            assert np.all(np.abs(res.V_x[slipping]) < V_TOL)
    else:
        expected = -v_s / R
    np.testing.assert_allclose(res.S[slipping], expected[slipping], rtol=1e-9)
    np.testing.assert_allclose(res.S[~slipping], 0.0, atol=1e-9)


# -- 10. tread-ring inertia ---------------------------------------------------------------------
@pytest.mark.parametrize("i_tire", [0.5, 1.0, 2.0])
def test_tread_inertia_adds_to_wheel_inertia(make, i_tire):
    # Compliance + inertia, traction from rest, T = 600 N*m. Summing
    #   J dOmega/dt = T - r F_c,  I dOmega_t/dt = r (F_c - F_x),  m r dV/dt = r F_x
    # gives d/dt (J Omega + I Omega_t + m r V) = T exactly, so on every row
    #   J Omega + I Omega_t + m r V = T t.
    # In traction r Omega_t = V; once the carcass transient decays (rate c r^2/(2 J_red)
    # ~ 38.7 1/s, J_red = J (I + m r^2)/(J + I + m r^2)) Omega = Omega_t too, so
    #   V(t) = r T t / (J + I + m r^2),   F_x = m r T / (J + I + m r^2)
    # (1884.8 N for I = 1, against 1935.5 N without the tread ring).
    sim, _ = make(enable_compliance=True, enable_inertia=True, I_tire=i_tire, initial_traction_state=TRACTION)
    t_end = 1.5
    res = sim.run(InitialState(speed=0.0), {"T": const(HOLD_TORQUE), "N": const(N)}, t_end=t_end, dt_out=0.001)
    j_total = J + i_tire + M * R**2
    assert np.all(res.mode == 0)
    momentum = J * res.Omega + i_tire * res.Omega_t + M * R * res.V_x
    np.testing.assert_allclose(momentum, HOLD_TORQUE * res.t, rtol=0, atol=REL * HOLD_TORQUE * t_end)
    np.testing.assert_allclose(R * res.Omega_t, res.V_x, rtol=0, atol=1e-9)
    assert res.F_x[-1] == pytest.approx(M * R * HOLD_TORQUE / j_total, rel=REL)
    assert res.V_x[-1] == pytest.approx(R * HOLD_TORQUE * t_end / j_total, rel=REL)
