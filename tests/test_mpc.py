"""Tests of the ``mpc`` package: the smooth friction law, the linearisation and
PI design, the MPC against LQR, failure handling, and short closed-loop runs
against the hybrid IDAS plant (issue 3; tire-model.md, section 9).

The common quarter car is the launch-on-snow one of
``scenarios/traction/launch_snow_*.toml``: m = 400 kg, J = 1.2 kg*m^2,
r = 0.31 m, mu_s = 0.3, mu_k = 0.2, N = m*g.

Expected values are derived here from the spec and the docstrings (the smooth
law's formula in :mod:`mpc.smooth`, the MPC's cost in :mod:`mpc.traction`),
never read back from the code under test. Private attributes are touched in
two places only, and say so: the QP solver (``_qp``) is replaced to make it
fail, and the stored plan (``_w``) is read to know what "the shifted previous
plan" is.
"""

from __future__ import annotations

import json
import math
import tomllib
from pathlib import Path

import control
import numpy as np
import pytest
import scipy.linalg

from mpc import (
    MPCConfig,
    OperatingPoint,
    SmoothingWidths,
    SmoothQuarterCar,
    TractionMPC,
    design_pi,
    linearize,
)
from mpc.closed_loop import simulate_closed_loop, summarize
from mpc.traction import QPStats
from tiremodel import GRAVITY, Tire, TireParameters, VehicleParameters
from scenarios.cli import main
from tiremodel.errors import ParameterError
from tiremodel.runner import simulate
from scenarios.format import parse_scenario

pytestmark = pytest.mark.filterwarnings("ignore:Event support is experimental")

ROOT = Path(__file__).resolve().parents[1]
TRACTION_DIR = ROOT / "scenarios" / "traction"

M_CAR, J_WHEEL, R = 400.0, 1.2, 0.31
VEHICLE = VehicleParameters(mass=M_CAR, wheel_inertia=J_WHEEL)
N = M_CAR * GRAVITY
V_TOL = 0.01  # v_traction_threshold, default [m/s]
SNOW = dict(tire_radius=R, static_friction_coefficient=0.3, kinetic_friction_coefficient=0.2)
TABLE = "Table lookup kinetic friction coefficient"
SIGNAL = "Physical signal friction coefficients"


def snow_tire(**extra) -> Tire:
    return Tire(TireParameters.from_mapping({**SNOW, **extra}, warn=False))


# =====================================================================================
# 1. The smooth law tends to the hybrid law as the widths shrink
# =====================================================================================
# mpc.smooth documents F(v_s) = tanh(v_s/rise) * (F_k + (F_s - F_k)*P),
# P = (1 - tanh((|v_s| - v_tol)/decay))/2. With 1 - tanh(x) <= 2 exp(-2x) (x >= 0):
#   beyond the band, |v_s| >= v_tol + n*decay:   |F - sign*F_k| <= (F_s - F_k) e^{-2n} + 2 F_s e^{-2|v_s|/rise}
#   inside it, m*rise <= |v_s| <= v_tol - n*decay: |F - sign*F_s| <= 2 F_s e^{-2m} + (F_s - F_k) e^{-2n}
# The tests check these bounds at every width and that the errors at fixed slips
# fall as the widths shrink (down to round-off).

WIDTH_FACTORS = (2.0, 1.0, 0.7, 0.5, 0.35, 0.25)  # times the scenario defaults 0.1*v_tol, 0.2*v_tol


def widths(f: float) -> SmoothingWidths:
    return SmoothingWidths(rise=0.1 * V_TOL * f, decay=0.2 * V_TOL * f)


TIRES = {
    "fixed": (dict(SNOW), (0.0, 0.0)),
    "table-linear": (dict(tire_radius=R, friction_model=TABLE, static_friction_coefficient=0.95), (0.0, 0.0)),
    "table-smooth": (dict(tire_radius=R, friction_model=TABLE, static_friction_coefficient=0.6,
                          slip_vector=[0, 0.02, 0.06, 0.15, 0.6, 1.0],
                          kinetic_friction_coefficient_vector=[0.55, 0.54, 0.5, 0.45, 0.38, 0.35],
                          friction_interpolation_type="Smooth", friction_extrapolation_type="Nearest"),
                     (0.0, 0.0)),
    "table-absolute": (dict(tire_radius=R, friction_model=TABLE, static_friction_coefficient=0.95,
                            slip_friction_parameterization="Absolute"), (0.0, 0.0)),
    "signal": (dict(tire_radius=R, friction_model=SIGNAL), (0.3, 0.2)),
}


@pytest.fixture(scope="module")
def smooth_cars():
    """(tire, {factor: SmoothQuarterCar}) per tire case."""
    out = {}
    for name, (params, _) in TIRES.items():
        tire = Tire(TireParameters.from_mapping(params, warn=False))
        out[name] = (tire, {f: SmoothQuarterCar(tire, VEHICLE, widths(f)) for f in WIDTH_FACTORS})
    return out


def _hybrid_limits(tire: Tire, V: float, v_s: float, M) -> tuple[float, float]:
    """F_s and F_k of the hybrid law at this slip: mu from tire.friction_coefficients, times N."""
    S = float(tire.slip(V, (V + v_s) / tire.params.tire_radius)[0])
    mu_s, mu_k, _ = tire.friction_coefficients(S, list(M))
    return float(mu_s) * N, float(mu_k) * N


def _F(car: SmoothQuarterCar, V: float, v_s: float, M) -> float:
    return float(car.smooth_force(V, (V + v_s) / car.tire.params.tire_radius, N, list(M)))


@pytest.mark.parametrize("V", [0.0, 3.0, 20.0])
@pytest.mark.parametrize("name", list(TIRES))
def test_smooth_force_is_kinetic_beyond_the_band(smooth_cars, name, V):
    tire, cars = smooth_cars[name]
    M = TIRES[name][1]
    fixed_slips = [s * v for v in (0.03, 0.05, 0.2, 1.0, 4.0) for s in (1, -1)]  # beyond the band + 5 decays at f=2
    errors = []
    for f in WIDTH_FACTORS:
        car, w = cars[f], widths(f)
        for n in (4, 6, 10):
            for sign in (1, -1):
                v_s = sign * (V_TOL + n * w.decay)
                F_s, F_k = _hybrid_limits(tire, V, v_s, M)
                bound = 1.01 * ((F_s - F_k) * math.exp(-2 * n) + 2 * F_s * math.exp(-2 * abs(v_s) / w.rise))
                assert abs(_F(car, V, v_s, M) - sign * F_k) <= bound + 1e-9 * F_s, (f, v_s)
        err = 0.0
        for v_s in fixed_slips:
            F_s, F_k = _hybrid_limits(tire, V, v_s, M)
            err = max(err, abs(_F(car, V, v_s, M) - math.copysign(F_k, v_s)) / F_s)
        errors.append(err)
    for f, e0, e1 in zip(WIDTH_FACTORS[1:], errors, errors[1:]):
        assert e1 < e0 or e1 < 1e-13, f"error at width factor {f} ({e1:.3g}) did not fall from {e0:.3g}"
    assert errors[0] > 1e-9, "the widest law should still differ visibly from the hybrid one"
    assert errors[-1] < 1e-12


@pytest.mark.parametrize("V", [0.0, 3.0, 20.0])
@pytest.mark.parametrize("name", list(TIRES))
def test_smooth_force_is_static_limit_inside_the_band(smooth_cars, name, V):
    tire, cars = smooth_cars[name]
    M = TIRES[name][1]
    fixed_slips = [s * v for v in (0.0032, 0.0035, 0.0038) for s in (1, -1)]  # inside for every factor <= 1
    errors = []
    for f in WIDTH_FACTORS:
        car, w = cars[f], widths(f)
        for m_, n in ((3, 3), (4, 3), (3, 4)):
            lo, hi = m_ * w.rise, V_TOL - n * w.decay
            if lo > hi:
                continue
            for v in np.linspace(lo, hi, 3):
                for sign in (1, -1):
                    v_s = sign * v
                    F_s, F_k = _hybrid_limits(tire, V, v_s, M)
                    bound = 1.01 * (2 * F_s * math.exp(-2 * v / w.rise)
                                    + (F_s - F_k) * math.exp(-2 * (V_TOL - v) / w.decay))
                    assert abs(_F(car, V, v_s, M) - sign * F_s) <= bound + 1e-9 * F_s, (f, v_s)
        if f <= 1.0:
            errors.append(max(abs(_F(car, V, v_s, M) - math.copysign(_hybrid_limits(tire, V, v_s, M)[0], v_s))
                              for v_s in fixed_slips) / _hybrid_limits(tire, V, 0.0035, M)[0])
    for e0, e1 in zip(errors, errors[1:]):
        assert e1 < e0 or e1 < 1e-13
    assert errors[0] > 1e-4  # at the default widths the plateau is not yet flat
    assert errors[-1] < 1e-5


def test_table_friction_is_the_table_at_the_slip():
    """An independent oracle for the table case: linear interpolation of the spec's default table at |S|."""
    p = TireParameters(tire_radius=R, friction_model=TABLE, static_friction_coefficient=0.95)
    tire = Tire(p)
    car = SmoothQuarterCar(tire, VEHICLE, widths(0.25))
    V = 10.0
    for v_s in (0.05, 0.3, 1.0, 4.0, -0.5, -3.0):
        S = -v_s / V  # relative slip, tire-model.md section 4
        mu_k = np.interp(abs(S), p.slip_vector, p.kinetic_friction_coefficient_vector)
        assert _F(car, V, v_s, (0, 0)) == pytest.approx(math.copysign(mu_k * N, v_s), rel=1e-12)


def test_smooth_force_vanishes_below_the_engagement_threshold():
    car = SmoothQuarterCar(snow_tire(), VEHICLE)
    for v_s in (-1.0, -0.004, 0.0, 0.004, 1.0):
        assert float(car.smooth_force(5.0, (5.0 + v_s) / R, 5.0, [0, 0])) == 0.0  # N = 5 N < 10 N


@pytest.mark.parametrize("rise, decay", [(0.0, 0.001), (0.001, -1.0), (float("nan"), 0.001)])
def test_widths_must_be_positive(rise, decay):
    with pytest.raises(ParameterError):
        SmoothingWidths(rise, decay)


# =====================================================================================
# 2. Linearisation and the PI design
# =====================================================================================
LIN_CASES = {
    "snow": (dict(SNOW), VEHICLE, (0.0, 0.0)),
    "table+SAE+drag": (dict(tire_radius=R, friction_model=TABLE, static_friction_coefficient=0.95,
                            enable_resistance=True,
                            rolling_resistance_parameterization="Pressure and velocity dependent (SAE J2452)"),
                       VehicleParameters(mass=M_CAR, wheel_inertia=J_WHEEL, drag_area=0.6), (0.0, 0.0)),
    "signal+grade": (dict(tire_radius=R, friction_model=SIGNAL),
                     VehicleParameters(mass=M_CAR, wheel_inertia=J_WHEEL, grade=0.05), (0.5, 0.4)),
}


def _fd_jacobian(fun, x: np.ndarray, h: float) -> np.ndarray:
    """Central differences with one Richardson step (error O(h^4))."""
    cols = []
    for i in range(len(x)):
        def d(step: float) -> np.ndarray:
            e = np.zeros_like(x)
            e[i] = step
            return (fun(x + e) - fun(x - e)) / (2 * step)
        cols.append((4 * d(h / 2) - d(h)) / 3)
    return np.column_stack(cols)


@pytest.mark.parametrize("v_s", [0.0, 0.001, 0.005, 0.03, -0.004, -0.5])
@pytest.mark.parametrize("V", [2.0, 20.0])
@pytest.mark.parametrize("case", list(LIN_CASES))
def test_linearize_matches_finite_differences(case, V, v_s):
    params, vehicle, Mv = LIN_CASES[case]
    tire = Tire(TireParameters.from_mapping(params, warn=False))
    car = SmoothQuarterCar(tire, vehicle)
    sys = linearize(car, OperatingPoint(V, v_s, N, Mv))
    assert sys.isctime() and sys.nstates == 2 and sys.ninputs == 1 and sys.noutputs == 2
    x0 = np.array([V, (V + v_s) / R])
    T0 = 123.0  # the ODE is affine in T: its Jacobians do not depend on the torque

    def f(x):
        return np.asarray(car.ode(x[:2], x[2], N, list(Mv))).ravel()

    jac = _fd_jacobian(f, np.r_[x0, T0], 1e-6)
    # round-off of the differences: ~1e-16*F/h per entry; the physical scale of an entry is the
    # static limit over the rise width, divided by the row's mass (m for V_x, J for Omega)
    mu_s = float(tire.friction_coefficients(0.0, list(Mv))[0])
    stiffness = mu_s * N / car.widths.rise
    row_scale = np.array([[stiffness / vehicle.mass], [stiffness * R / vehicle.wheel_inertia]])
    assert np.all(np.abs(np.asarray(sys.A) - jac[:, :2]) <= 1e-6 * np.abs(jac[:, :2]) + 1e-9 * row_scale)
    if abs(v_s) < V_TOL:  # where the force law is steep the Jacobian is large, and matched to 1e-6
        np.testing.assert_allclose(sys.A, jac[:, :2], rtol=1e-6)
    np.testing.assert_allclose(np.asarray(sys.B).ravel(), [0.0, 1.0 / vehicle.wheel_inertia], rtol=1e-12)
    np.testing.assert_allclose(jac[:, 2], [0.0, 1.0 / vehicle.wheel_inertia], rtol=1e-6, atol=1e-12)
    # outputs [v_s, V_x]: v_s = r*Omega - V_x, the model's own slip_velocity
    vs_jac = _fd_jacobian(lambda x: np.asarray(car.slip_velocity(x)).ravel(), x0, 1e-6)
    np.testing.assert_allclose(np.asarray(sys.C)[0], vs_jac[0], rtol=1e-7)
    np.testing.assert_allclose(np.asarray(sys.C)[0], [-1.0, R], rtol=1e-15)
    np.testing.assert_allclose(np.asarray(sys.C)[1], [1.0, 0.0])
    np.testing.assert_array_equal(np.asarray(sys.D), np.zeros((2, 1)))


def _zoh_loop(plant: control.StateSpace, kp: float, ki: float, dt: float, w: np.ndarray) -> np.ndarray:
    """L(e^{jw dt}) of the PI on the ZOH-sampled T -> v_s channel, computed without python-control."""
    A, B = np.asarray(plant.A), np.asarray(plant.B)
    C = np.asarray(plant.C)[0]
    blk = np.zeros((3, 3))
    blk[:2, :2], blk[:2, 2:] = A * dt, B * dt
    E = scipy.linalg.expm(blk)
    Phi, Gam = E[:2, :2], E[:2, 2]
    z = np.exp(1j * w * dt)
    G = np.array([C @ np.linalg.solve(zi * np.eye(2) - Phi, Gam) for zi in z])
    return (kp + ki * dt * z / (z - 1)) * G


@pytest.mark.parametrize("dt", [0.01, 0.005])
@pytest.mark.parametrize("crossover", [2.0, 5.0, 15.0])
@pytest.mark.parametrize("v_s", [0.0, 0.001, 0.05])
def test_design_pi_places_crossover_with_positive_phase_margin(v_s, crossover, dt):
    car = SmoothQuarterCar(snow_tire(), VEHICLE)
    plant = linearize(car, OperatingPoint(5.0, v_s, N))
    d = design_pi(plant, dt, crossover)
    assert d.kp > 0 and d.ki > 0 and d.sample_time == dt and d.crossover_hz == crossover
    wc = 2 * math.pi * crossover
    L = _zoh_loop(plant, d.kp, d.ki, dt, np.array([0.8 * wc, wc, 1.25 * wc]))
    assert abs(L[1]) == pytest.approx(1.0, rel=1e-8)  # |L| = 1 at the crossover asked for
    assert abs(L[0]) > 1.0 > abs(L[2])  # and it is a descending crossing
    pm = 180.0 + math.degrees(np.angle(L[1]))
    pm = (pm + 180.0) % 360.0 - 180.0
    assert pm > 0 and d.phase_margin_deg > 0
    assert d.phase_margin_deg == pytest.approx(pm, abs=0.05)
    assert d.gain_margin > 1.0
    # the sampled loop is stable (the rigid-body mode, V_x and Omega together, is invisible in v_s:
    # its pole at z = 1 cancels against a zero of the T -> v_s channel and is removed first)
    G = control.tf(control.sample_system(plant[0, 0], dt, method="zoh")).minreal(1e-6)
    Cpi = d.kp + d.ki * dt * control.tf([1.0, 0.0], [1.0, -1.0], dt)
    poles = control.feedback(Cpi * G, 1).poles()
    assert len(poles) == 2
    assert np.all(np.abs(poles) < 1.0)
    assert "phase margin" in d.summary()


@pytest.mark.parametrize("crossover", [50.0, 80.0, 0.0])
def test_design_pi_rejects_crossover_beyond_nyquist(crossover):
    plant = linearize(SmoothQuarterCar(snow_tire(), VEHICLE), OperatingPoint(5.0, 0.001, N))
    with pytest.raises(ParameterError):
        design_pi(plant, 0.01, crossover)


# =====================================================================================
# 3. The MPC against LQR where no constraint is active
# =====================================================================================
# The MPC's QP (mpc/traction.py) at a sample, with states X_1..X_H after the moves
# U_0..U_{H-1} (implicit Euler on the smooth model linearised about the rollout of
# its guess) and T_ref = mu_s*N*r:
#   sum_k  w_t ((U_k - d)/T_ref)^2 + w_r ((U_k - U_{k-1})/T_ref)^2
#        + w_s ((E_k/v_tol)^2 + 1e-3 (v_s(X_{k+1})/v_band)^2),   U_{-1} = T_prev,
# with E_k >= max(0, |v_s| - v_band). From a fresh controller (T_prev = 0, the guess
# U = 0) at an equilibrium (v_s = 0, T = 0, no resistance) the rollout stays at x0,
# so the QP is the LQ problem on the *time-invariant* implicit-Euler model
#   X_{k+1} = Ad X_k + Bd U_k,  Ad = (I - dt A)^-1,  Bd = Ad dt B,
# of linearize() at that point, as long as no bound is active (then E = 0).
# Structure that prevents an exact dlqr comparison: the horizon is finite with no
# terminal cost, the tracking target d makes the cost affine, and the rate term
# needs U_{k-1} as a state. So: (a) the exact answer is a finite-horizon Riccati
# recursion on z = [dX, U_{k-1}, 1]; (b) dlqr on the reduced model (the cost sees X
# only through v_s = c'X, and c' is a left eigenvector of Ad) around the optimal
# steady state is the H -> infinity limit, reached at rate rho^H, rho the spectral
# radius of the LQR closed loop.

LQ_WEIGHTS = dict(weight_tracking=1.0, weight_rate=1.0, weight_slip=3e4)
LQ_WIDTHS = {"default": SmoothingWidths(0.001, 0.002), "soft": SmoothingWidths(1.0, 0.002)}
V0 = 5.0
LQ_DT = 0.01


def _v_band(width: str) -> float:
    # mpc/traction.py: slip beyond max(v_tol/2, the smooth law's slip at the traction margin) is "excess"
    margin = MPCConfig().traction_margin
    return max(0.5 * V_TOL, LQ_WIDTHS[width].rise * math.atanh(min(margin, 0.999)))


def _lq_problem(ctl: TractionMPC, d: float):
    """The LQ data of the MPC's QP from the weights given to it (never from the controller's own copy)."""
    width = next(k for k, w in LQ_WIDTHS.items() if w == ctl.model.widths)
    sys = linearize(SmoothQuarterCar(snow_tire(), VEHICLE, LQ_WIDTHS[width]), OperatingPoint(V0, 0.0, N))
    A, B = np.asarray(sys.A), np.asarray(sys.B)
    dt = LQ_DT
    Ad = np.linalg.inv(np.eye(2) - dt * A)
    Bd = (Ad @ (dt * B)).ravel()
    c = np.array([-1.0, R])
    T_ref = 0.3 * N * R  # mu_s*N*r
    Rt, Rr = LQ_WEIGHTS["weight_tracking"] / T_ref**2, LQ_WEIGHTS["weight_rate"] / T_ref**2
    q = LQ_WEIGHTS["weight_slip"] * 1e-3 / _v_band(width) ** 2
    assert ctl.v_band == pytest.approx(_v_band(width), rel=1e-12)
    return Ad, Bd, c, Rt, Rr, q


def _riccati_plan(ctl: TractionMPC, d: float, H: int) -> tuple[np.ndarray, np.ndarray]:
    """Exact finite-horizon solution: moves U_0..U_{H-1} and predicted v_s(X_1..X_H)."""
    Ad, Bd, c, Rt, Rr, q = _lq_problem(ctl, d)
    F = np.zeros((4, 4))
    F[:2, :2], F[3, 3] = Ad, 1.0
    G = np.zeros((4, 1))
    G[:2, 0], G[2, 0] = Bd, 1.0
    # stage cost as a quadratic form in [dV, dOmega, U_prev, 1, U]
    a_track = np.array([0, 0, 0, -d, 1.0])
    a_rate = np.array([0, 0, -1.0, 0, 1.0])
    a_slip = np.r_[c @ Ad, 0.0, 0.0, c @ Bd]
    Mq = Rt * np.outer(a_track, a_track) + Rr * np.outer(a_rate, a_rate) + q * np.outer(a_slip, a_slip)
    Q, S, Ru = Mq[:4, :4], Mq[:4, 4:], Mq[4:, 4:]
    P = np.zeros((4, 4))
    gains = []
    for _ in range(H):
        Huu = Ru + G.T @ P @ G
        Huz = S.T + G.T @ P @ F
        K = np.linalg.solve(Huu, Huz)
        P = Q + F.T @ P @ F - Huz.T @ K
        gains.append(K)
    z = np.array([0.0, 0.0, 0.0, 1.0])  # dX_0 = 0, U_{-1} = T_prev = 0
    U, vs = [], []
    for K in reversed(gains):
        u = float(-(K @ z)[0])
        z = F @ z + G[:, 0] * u
        U.append(u)
        vs.append(c @ z[:2])
    return np.array(U), np.array(vs)


def _batch_plan(ctl: TractionMPC, d: float, H: int) -> np.ndarray:
    """The same QP solved by normal equations (a second, independent exact answer)."""
    Ad, Bd, c, Rt, Rr, q = _lq_problem(ctl, d)
    Phi = np.zeros((H, H))
    for k in range(H):
        for j in range(k + 1):
            Phi[k, j] = c @ np.linalg.matrix_power(Ad, k - j) @ Bd
    D = np.eye(H) - np.eye(H, k=-1)
    Hm = Rt * np.eye(H) + Rr * D.T @ D + q * Phi.T @ Phi
    return np.linalg.solve(Hm, Rt * d * np.ones(H))


def _lqr_first_move(ctl: TractionMPC, d: float) -> tuple[float, float]:
    """Infinite-horizon first move from control.dlqr and the closed loop's spectral radius."""
    Ad, Bd, c, Rt, Rr, q = _lq_problem(ctl, d)
    alpha = float(c @ Ad @ c / (c @ c))
    np.testing.assert_allclose(c @ Ad, alpha * c, atol=1e-12 * np.abs(Ad).max())  # v_s is a mode of its own
    beta = float(c @ Bd)
    # steady state of v+ = alpha v + beta u minimising the stage cost
    g = beta / (1 - alpha)
    u_star = Rt * d / (Rt + q * g**2)
    z_star = np.array([g * u_star, u_star])  # [v_s, U_prev]
    Fz = np.array([[alpha, 0.0], [0.0, 0.0]])
    Gz = np.array([[beta], [1.0]])
    b_track, b_rate, b_slip = np.array([0, 0, 1.0]), np.array([0, -1.0, 1.0]), np.array([alpha, 0, beta])
    Mz = Rt * np.outer(b_track, b_track) + Rr * np.outer(b_rate, b_rate) + q * np.outer(b_slip, b_slip)
    K, _, poles = control.dlqr(Fz, Gz, Mz[:2, :2], Mz[2:, 2:], Mz[:2, 2:])
    u0 = u_star - float((K @ (np.zeros(2) - z_star))[0])
    return u0, float(np.max(np.abs(poles)))


@pytest.fixture(scope="module")
def lq_controllers():
    cache: dict[tuple[str, int], TractionMPC] = {}

    def get(width: str, H: int) -> TractionMPC:
        if (width, H) not in cache:
            cfg = MPCConfig(horizon=H, sample_time=LQ_DT, widths=LQ_WIDTHS[width], **LQ_WEIGHTS)
            cache[(width, H)] = TractionMPC(snow_tire(), VEHICLE, cfg)
        ctl = cache[(width, H)]
        ctl.reset()
        return ctl
    return get


@pytest.mark.parametrize("d", [100.0, -100.0])
@pytest.mark.parametrize("H", [1, 4, 20])
@pytest.mark.parametrize("width", list(LQ_WIDTHS))
def test_mpc_first_move_is_the_finite_horizon_lq_solution(lq_controllers, width, H, d):
    ctl = lq_controllers(width, H)
    U, vs = _riccati_plan(ctl, d, H)
    np.testing.assert_allclose(U, _batch_plan(ctl, d, H), rtol=1e-9, atol=1e-9)  # the oracle agrees with itself
    # the problem is one where no constraint binds: moves strictly inside the bounds, slip inside v_band
    lo, hi = ctl.torque_bounds(V0, d, N, (0.0, 0.0))
    assert (lo, hi) == ((0.0, d) if d > 0 else (d, 0.0))
    assert np.all(U > lo + 0.02 * abs(d)) and np.all(U < hi - 0.02 * abs(d)), U
    assert np.all(np.abs(vs) < 0.5 * _v_band(width))
    T = ctl(0.0, V_x=V0, Omega=V0 / R, demand=d, N=N)
    assert ctl.records[-1].success and not ctl.failures
    assert T == pytest.approx(U[0], rel=1e-7, abs=1e-7)
    # white box: the whole stored plan is the LQ plan (ctl._w = [X_1..X_H, U_0..U_{H-1}, E_1..E_H])
    w = getattr(ctl, "_w", None)
    if w is not None:
        np.testing.assert_allclose(w[2 * H: 3 * H], U, rtol=1e-7, atol=1e-7)
        np.testing.assert_allclose(w[3 * H:], 0.0, atol=1e-9)


@pytest.mark.parametrize("d", [100.0, -100.0])
@pytest.mark.parametrize("H", [20, 60])
@pytest.mark.parametrize("width", list(LQ_WIDTHS))
def test_mpc_tends_to_dlqr_for_long_horizons(lq_controllers, width, H, d):
    ctl = lq_controllers(width, H)
    u_lqr, rho = _lqr_first_move(ctl, d)
    assert 0 < rho < 1
    T = ctl(0.0, V_x=V0, Omega=V0 / R, demand=d, N=N)
    tol = 1e-7 * abs(d) + 10 * rho**H * abs(d)
    assert abs(T - u_lqr) <= tol, (T, u_lqr, rho)
    # and the short horizon is measurably different: the comparison can tell horizons apart
    assert abs(_riccati_plan(ctl, d, 1)[0][0] - u_lqr) > 1e3 * tol


# =====================================================================================
# 4. Failure handling
# =====================================================================================
class FakeQP:
    """Stands in for the controller's QP solve: returns garbage and reports a status."""

    def __init__(self, n_w: int, n_g: int, *, success: bool, status: str, value: float = float("nan"),
                 raises: bool = False) -> None:
        self.n_w, self.n_g = n_w, n_g
        self.success, self.status, self.value, self.raises = success, status, value, raises
        self.calls = 0

    def __call__(self, solver: str, **kwargs):
        self.calls += 1
        if self.raises:
            raise RuntimeError("Error in Function::call for 'traction_mpc' [Qrqp]: ill-posed problem")
        x = np.full(self.n_w, self.value)
        return (x, np.zeros(self.n_w), np.zeros(self.n_g)), QPStats(1000, self.success, False, self.status)


H_FAIL = 20


def _patch(ctl: TractionMPC, monkeypatch, **kw) -> FakeQP:
    n_w = 4 * ctl.config.horizon
    n_g = 5 * ctl.config.horizon  # dynamics 2H, slip 2H, rate H
    fake = FakeQP(n_w, n_g, **kw)
    monkeypatch.setattr(ctl, "_qp", fake)  # private: the solver the controller calls
    return fake


@pytest.fixture(scope="module")
def snow_mpc():
    return TractionMPC(snow_tire(), VEHICLE, MPCConfig(horizon=H_FAIL))


FAILURES = {
    "max-iterations": dict(success=False, status="Maximum number of iterations reached"),
    "nan-but-success": dict(success=True, status="SUCCESS"),
    "finite-but-failed": dict(success=False, status="Failed to calculate search direction", value=1e30),
}


@pytest.mark.parametrize("demand", [1460.0, -1460.0])
@pytest.mark.parametrize("kind", list(FAILURES))
def test_failure_without_a_plan_applies_zero_torque(snow_mpc, monkeypatch, kind, demand):
    ctl = snow_mpc
    ctl.reset()
    fake = _patch(ctl, monkeypatch, **FAILURES[kind])
    V, W = 8.0, 8.0 / R + (0.1 if demand > 0 else -0.1)
    T = ctl(0.37, V_x=V, Omega=W, demand=demand, N=N)
    assert fake.calls >= 1
    assert T == 0.0
    assert len(ctl.failures) == 1
    t, status, state = ctl.failures[0]
    assert t == 0.37 and state == (V, W) and isinstance(status, str) and status
    rec = ctl.records[-1]
    assert not rec.success and rec.torque == 0.0 and rec.t == 0.37 and math.isfinite(rec.solve_time_ms)
    s = summarize("mpc", ctl)
    assert s["failures"] == 1 and s["steps"] == 1
    assert s["failure_log"][0]["t"] == 0.37
    assert (s["failure_log"][0]["V_x"], s["failure_log"][0]["Omega"]) == (V, W)


@pytest.mark.parametrize("kind", list(FAILURES))
def test_failure_falls_back_to_the_shifted_previous_plan(snow_mpc, monkeypatch, kind):
    ctl = snow_mpc
    ctl.reset()
    H = ctl.config.horizon
    demand = 300.0  # below the 368 N*m the road carries: a plan that tracks it
    V = 3.0
    T0 = ctl(0.0, V_x=V, Omega=V / R, demand=demand, N=N)
    assert ctl.records[-1].success and math.isfinite(T0)
    plan = np.array(ctl._w[2 * H: 3 * H])  # private: the moves of the stored plan
    assert plan[0] == pytest.approx(T0)
    real_qp = ctl._qp
    _patch(ctl, monkeypatch, **FAILURES[kind])
    applied = []
    for k in range(1, 4):  # three failures in a row walk down the plan
        T = ctl(0.01 * k, V_x=V, Omega=V / R, demand=demand, N=N)
        applied.append(T)
        assert math.isfinite(T)
        assert T == pytest.approx(min(max(plan[k], 0.0), demand), rel=1e-12, abs=1e-12)
    assert len(ctl.failures) == 3
    assert [f[0] for f in ctl.failures] == [0.01, 0.02, 0.03]
    # a lower demand clips the fallback to the new bounds
    T = ctl(0.04, V_x=V, Omega=V / R, demand=50.0, N=N)
    assert T == pytest.approx(min(plan[4], 50.0))
    # with the real solver back the controller recovers
    monkeypatch.setattr(ctl, "_qp", real_qp)
    T = ctl(0.05, V_x=V, Omega=V / R, demand=demand, N=N)
    assert ctl.records[-1].success and 0.0 <= T <= demand
    assert len(ctl.failures) == 4 and summarize("mpc", ctl)["failures"] == 4


@pytest.mark.parametrize("how", ["nan-V_x", "nan-Omega", "inf-V_x", "solver-raises"])
def test_failure_that_raises_still_falls_back(snow_mpc, monkeypatch, how):
    ctl = snow_mpc
    ctl.reset()
    V, W = 8.0, 8.0 / R
    if how == "nan-V_x":
        V = float("nan")
    elif how == "nan-Omega":
        W = float("nan")
    elif how == "inf-V_x":
        V = float("inf")
    else:
        _patch(ctl, monkeypatch, success=False, status="", raises=True)
    T = ctl(0.5, V_x=V, Omega=W, demand=1460.0, N=N)
    assert math.isfinite(T) and 0.0 <= T <= 1460.0
    assert len(ctl.failures) == 1 and ctl.failures[0][0] == 0.5


def test_non_finite_solution_is_not_logged_as_success(snow_mpc, monkeypatch):
    ctl = snow_mpc
    ctl.reset()
    _patch(ctl, monkeypatch, success=True, status="success")
    ctl(0.0, V_x=5.0, Omega=5.0 / R, demand=1460.0, N=N)
    assert len(ctl.failures) == 1
    assert ctl.failures[0][1].lower() != "success"
    assert ctl.records[-1].status.lower() != "success"


def test_rate_limit_yields_to_a_falling_demand_without_failure():
    ctl = TractionMPC(snow_tire(), VEHICLE, MPCConfig(torque_rate_limit=5000.0))
    V = 5.0
    for k in range(30):
        ctl(0.01 * k, V_x=V, Omega=V / R, demand=300.0, N=N)
    assert not ctl.failures
    T = ctl(0.30, V_x=V, Omega=V / R, demand=100.0, N=N)  # the driver lifts off: 300 -> 100 N*m
    assert 0.0 <= T <= 100.0
    assert not ctl.failures, ctl.failures


@pytest.mark.parametrize("demand", [300.0, -300.0])
def test_rate_limit_is_respected_when_the_bounds_allow(demand):
    rate = 4700.0  # 47 N*m per sample: 300 N*m is not a multiple of it (the test below takes one that is)
    ctl = TractionMPC(snow_tire(), VEHICLE, MPCConfig(torque_rate_limit=rate))
    V, prev = 5.0, 0.0
    for k in range(12):
        T = ctl(0.01 * k, V_x=V, Omega=V / R, demand=demand, N=N)
        assert abs(T - prev) <= rate * 0.01 * (1 + 1e-9) + 1e-9
        assert (0.0 <= T <= demand) if demand > 0 else (demand <= T <= 0.0)
        prev = T
    assert T == pytest.approx(demand, rel=0.01)
    assert not ctl.failures, ctl.failures


@pytest.mark.parametrize("demand", [300.0, -300.0])
def test_rate_limit_ramp_onto_the_demand_solves(demand):
    ctl = TractionMPC(snow_tire(), VEHICLE, MPCConfig(torque_rate_limit=5000.0))  # 50 N*m per sample, 300 = 6*50
    V = 5.0
    for k in range(10):
        T = ctl(0.01 * k, V_x=V, Omega=V / R, demand=demand, N=N)
        assert (0.0 <= T <= demand) if demand > 0 else (demand <= T <= 0.0)
    assert not ctl.failures, ctl.failures


# =====================================================================================
# 5. Closed loop against the hybrid IDAS plant
# =====================================================================================
def _scenario_data(name: str) -> dict:
    with open(TRACTION_DIR / f"{name}.toml", "rb") as fh:
        return tomllib.load(fh)


MARGIN = 0.97  # set in [controller], so the tests also see that the scenario's value reaches the MPC


def _launch(ctype: str, stop: str = "1 s", **changes) -> dict:
    """The launch on snow; the MPC as the oracle (road = "known"): these tests check its bounds."""
    d = _scenario_data("launch_snow_mpc_known")
    d["simulation"]["stop_time"] = stop
    d.pop("expect", None)
    if ctype == "none":
        d.pop("controller")
    else:
        d["controller"] = {"type": ctype, "sample_time": "10 ms"}
        if ctype == "mpc":
            d["controller"].update(traction_margin=MARGIN, road="known")
    for sec, vals in changes.items():
        d[sec].update(vals)
    return d


def _run(data: dict):
    scn = parse_scenario(data, "test")
    if scn.controller_type == "none":
        return scn, simulate(scn), None
    res, summary = simulate_closed_loop(scn)
    return scn, res, summary


@pytest.fixture(scope="module")
def launch_runs():
    return {c: _run(_launch(c)) for c in ("mpc", "pi", "none")}


def test_launch_on_snow_mpc_keeps_traction(launch_runs):
    scn, res, summary = launch_runs["mpc"]
    margin = MARGIN
    assert res.success and len(res) == 1001
    assert np.all(res.mode == 0) and not res.mode_changes
    assert np.all(np.abs(res.F_x) <= margin * res.mu_s * res.N * (1 + 1e-9) + 1e-6)
    assert np.max(np.abs(res.v_s)) <= V_TOL
    # it passes on what the road carries: after the demand exceeds it the car accelerates near margin*mu_s*g
    i0, i1 = np.searchsorted(res.t, [0.3, 1.0])
    acc = (res.V_x[i1] - res.V_x[i0]) / (res.t[i1] - res.t[i0])
    assert acc >= 0.99 * MARGIN * 0.3 * GRAVITY
    assert summary["failures"] == 0


def test_launch_on_snow_without_control_spins(launch_runs):
    _, res, _ = launch_runs["none"]
    assert res.mode[-1] == 1  # slipping, v_s > 0
    assert res.v_s[-1] > 10.0  # the wheel spins up under four times the carriable torque
    breakaway = res.mode_changes[0].t
    after = res.t > breakaway + 0.01
    np.testing.assert_allclose(res.F_x[after], 0.2 * res.N[after], rtol=1e-6)  # F_x = mu_k*N while spinning
    i0, i1 = np.searchsorted(res.t, [0.3, 1.0])
    acc = (res.V_x[i1] - res.V_x[i0]) / (res.t[i1] - res.t[i0])
    assert acc == pytest.approx(0.2 * GRAVITY, rel=1e-3)
    mpc = launch_runs["mpc"][1]
    assert mpc.V_x[-1] > 1.3 * res.V_x[-1]  # and the MPC beats it


def test_launch_on_snow_pi_reported(launch_runs):
    _, res, summary = launch_runs["pi"]
    assert res.success and summary["type"] == "pi" and summary["failures"] == 0
    assert res.V_x[-1] > 0.0


def _applied_bounds(res, demand_profile, dt: float, drive: bool, tol: float = 1e-6):
    """Row t in [t_k, t_k+1) carries the torque chosen at t_k (zero-order hold) for demand(t_k)."""
    k = np.floor(res.t / dt + 1e-9)
    dem = np.array([float(demand_profile.value(kk * dt)) for kk in k])
    T = res.T
    if drive:
        assert np.all(T >= -tol) and np.all(T <= dem + tol), np.max(T - dem)
    else:
        assert np.all(T <= tol) and np.all(T >= dem - tol), np.min(T - dem)
    return dem


DRIVE_DEMAND = {"t": [0, 0.2, 0.5, 0.6, 1.0], "value": [0, 1460, 1460, 150, 150], "unit": "N*m"}
BRAKE_DEMAND = {"t": [0, 0.2, 0.5, 0.6, 1.0], "value": [0, -1460, -1460, -150, -150], "unit": "N*m"}


@pytest.mark.parametrize("ctype", ["mpc", "pi"])
@pytest.mark.parametrize("direction", ["drive", "brake"])
def test_torque_within_demand(ctype, direction):
    drive = direction == "drive"
    data = _launch(ctype, input={"torque": DRIVE_DEMAND if drive else BRAKE_DEMAND},
                   initial={"speed": "0 m/s" if drive else "12 m/s"})
    scn, res, summary = _run(data)
    assert res.success and summary["failures"] == 0
    dem = _applied_bounds(res, scn.inputs["T"], 0.01, drive)
    if ctype == "mpc":
        # in traction throughout, and at the end (demand 150 N*m < the 368 N*m the road carries) it follows it
        assert np.all(res.mode == 0)
        assert np.all(np.abs(res.F_x) <= MARGIN * res.mu_s * res.N * (1 + 1e-9) + 1e-6)
        late = res.t > 0.8
        np.testing.assert_allclose(res.T[late], dem[late], rtol=0.02)


def test_onto_ice_estimating_mpc_regains_traction_within_0_2_s():
    d = _scenario_data("onto_ice_mpc_high")
    x_drop = 5.0  # the shipped ramp at 50 m, moved to 5 m to keep the run short
    for key in ("mu_static", "mu_kinetic"):
        d["input"][key]["x"] = [0, x_drop, x_drop + 0.001]
    d["simulation"]["stop_time"] = "1.2 s"
    d.pop("expect", None)
    _, res, summary = _run(d)
    t_drop = res.t[np.argmax(res.x >= x_drop)]
    assert 0.3 < t_drop < 0.4
    before = res.t < t_drop - 0.01
    assert np.all(res.mode[before] == 0)
    assert np.any(res.mode != 0)  # the friction drop does break the tire away
    # traction regained within 0.2 s of the ice, and kept but for the probes
    back = [e.t for e in res.mode_changes if e.t > t_drop and e.to_mode == 0]
    assert back and back[0] <= t_drop + 0.2
    later = res.t >= t_drop + 0.2
    assert np.mean(res.mode[later] == 0) >= 0.8  # a probe every 0.5 s costs its slip
    ice = res.t > t_drop + 0.01
    assert np.all(res.mu_s[ice] == pytest.approx(0.1))
    assert np.all(res.T >= -1e-6) and np.all(res.T <= 300.0 + 1e-6)
    # the belief follows the road down: within 0.03 / 0.02 of the ice once it has held there
    settled = res.t >= t_drop + 0.2
    assert np.all(np.abs(res.mu_s_est[settled] - 0.1) <= 0.03)
    assert np.all(np.abs(res.mu_k_est[settled] - 0.08) <= 0.02)
    assert summary["road"] == "estimated" and summary["belief"]["mu_k_est"] == pytest.approx(0.08, abs=0.02)


SUMMARY_KEYS = {"type", "steps", "failures", "solve_time_ms", "qp_iterations"}


@pytest.mark.parametrize("ctype", ["mpc", "pi"])
def test_controller_summary(launch_runs, ctype):
    _, res, s = launch_runs[ctype]
    assert SUMMARY_KEYS <= set(s)
    assert s["type"] == ctype
    assert s["steps"] == 100  # 1 s at 10 ms
    assert isinstance(s["steps"], int) and isinstance(s["failures"], int)
    st, it = s["solve_time_ms"], s["qp_iterations"]
    assert set(st) >= {"median", "p99", "max"} and set(it) >= {"median", "max"}
    assert 0.0 <= st["median"] <= st["p99"] <= st["max"] and all(math.isfinite(v) for v in st.values())
    assert 0 <= it["median"] <= it["max"]
    if ctype == "mpc":
        assert it["median"] >= 1
    json.dumps(s)  # it is what RESULT.controller.json holds


@pytest.mark.parametrize("section", [None, {"type": "none"}])
def test_simulate_closed_loop_accepts_type_none(section):
    data = _launch("none", stop="0.3 s")
    if section is not None:
        data["controller"] = section
    res, summary = simulate_closed_loop(parse_scenario(data, "test"))
    assert res.mode[-1] == 1
    assert summary is None or summary["type"] == "none"


def _write_launch(tmp_path: Path, variant: str, stop: str = "0.3 s") -> Path:
    text = (TRACTION_DIR / f"launch_snow_{variant}.toml").read_text()  # mpc_high: the estimating MPC
    assert 'stop_time = "3 s"' in text
    path = tmp_path / f"launch_{variant}.toml"
    path.write_text(text.replace('stop_time = "3 s"', f'stop_time = "{stop}"'))
    return path


@pytest.mark.parametrize("variant", ["mpc_high", "mpc_known", "pi"])
def test_cli_writes_controller_json_beside_the_csv(tmp_path, capsys, variant):
    scn = _write_launch(tmp_path, variant)
    out = tmp_path / "out" / "run.v2.csv"
    out.parent.mkdir()
    assert main(["simulate", str(scn), "--out", str(out)]) == 0
    summary_file = tmp_path / "out" / "run.v2.controller.json"
    assert out.exists() and summary_file.exists()
    s = json.loads(summary_file.read_text())
    ctype = variant.split("_")[0]
    # the file names the QP iterations apart from [controller] iterations (real-time iterations per sample)
    assert SUMMARY_KEYS <= set(s) and s["type"] == ctype and s["steps"] == 30
    assert {"median", "p99", "max"} <= set(s["solve_time_ms"]) and {"median", "max"} <= set(s["qp_iterations"])
    printed = capsys.readouterr().out
    assert f"controller {ctype}: 30 steps" in printed
    header = out.read_text().splitlines()[0].split(",")
    known = variant.endswith("known")
    assert s["road"] == ("known" if known else "estimated")
    assert ("mu_s_est" in header and "mu_k_est" in header) != known
    assert ("belief" in s) != known


def test_cli_without_controller_writes_no_controller_json(tmp_path):
    scn = _write_launch(tmp_path, "none")
    out = tmp_path / "run.csv"
    assert main(["simulate", str(scn), "--out", str(out)]) == 0
    assert out.exists() and not (tmp_path / "run.controller.json").exists()
