"""IDAS against an independent integration of the same hybrid quarter car.

The reference below is written from tire-model.md alone (sections 5 to 8),
shares no code with the package, and integrates with a fixed-step classical
Runge-Kutta (RK4, h = 0.2 ms, every input breakpoint and comparison time on the
step grid). Mode switches are located by bisection of the guard on the RK4
sub-step (60 halvings: to round-off), then the transition of the spec is
applied and the step resumed. Modes: tire in traction (0) or slipping on side
sigma = +-1; friction brake turning in direction b = +-1 or holding (b = 0).

Cases: (a) launches that break traction on a torque ramp and lock again when the
torque falls; (b) brakings that break traction, stop the wheel on the brake,
release it and lock the tire again; (c) a spinning wheel braked hard, whose
slip sweeps through the traction band and reverses before the brake holds it. Rolling resistance and aerodynamic drag make
the hub dynamics nonlinear.

Tolerances. The reference's RK4 error is far below 1e-8 relative at this step
(its trajectories are smooth between events, and the events are located to
round-off); IDAS runs at reltol 1e-9. States are compared at 1e-4 of each
signal's scale (10x tighter than the brief's 1e-3, still 1e4 above both
integrators' errors); event times to 1e-6 s.
"""

from __future__ import annotations

import functools
import math
from dataclasses import dataclass

import numpy as np
import pytest

from tiremodel import (
    HybridSimulator,
    InitialState,
    Profile,
    QuarterCar,
    Tire,
    TireParameters,
    VehicleParameters,
)

pytestmark = pytest.mark.filterwarnings("ignore:Event support is experimental")

from quarter_car import M, J, N, R, V_TOL  # noqa: E402  (the shared quarter car)
RHO = 1.2
MU_S, MU_K = 0.9, 0.7  # the defaults
TABLE_SLIP = (0.0, 0.02, 0.06, 0.15, 0.6, 1.0)
TABLE_MU = (0.89, 0.88, 0.8, 0.75, 0.7, 0.7)
H = 2e-4


@dataclass(frozen=True)
class Case:
    torque: tuple[tuple[float, ...], tuple[float, ...]]  # piecewise linear breakpoints, values
    v0: float
    t_end: float
    compare: tuple[float, ...]
    table: bool = False
    c_rr: float = 0.0  # constant rolling resistance coefficient (0: disabled)
    drag_area: float = 0.0


class Reference:
    """The quarter car of spec section 8 with the mode logic of section 6, integrated by RK4."""

    def __init__(self, case: Case) -> None:
        self.case = case
        self.bp, self.val = case.torque
        self.events: list[tuple[float, str]] = []

    # -- the model --------------------------------------------------------------------------
    def demand(self, t: float) -> float:
        return float(np.interp(t, self.bp, self.val))

    def resist(self, v: float) -> float:
        c = self.case
        rolling = c.c_rr * N * math.tanh(4 * v / 0.001) if c.c_rr else 0.0
        return rolling + 0.5 * RHO * c.drag_area * v * abs(v)

    def mu_k(self, v: float, w: float) -> float:
        if not self.case.table:
            return MU_K
        slip = abs(v - R * w) / max(abs(v), V_TOL)  # relative slip, symmetric table (all breakpoints >= 0)
        # linear interpolation; linear extrapolation continues the last segment, which is flat
        return min(max(float(np.interp(slip, TABLE_SLIP, TABLE_MU)), 0.0), MU_S)

    def forces(self, t, y, tire, brake):
        """(F_x, axle torque, hub resistance): F_x from the mode, the axle torque from the brake."""
        _, v, w = y
        res = self.resist(v)
        T = self.demand(t)
        if brake == 0:  # wheel held: it only rolls with the hub at rest
            F = res if tire == 0 else (1 if tire > 0 else -1) * self.mu_k(v, w) * N
            return F, R * F, res
        T_ax = T if T >= 0 else brake * T  # the brake acts against the rotation, b = sign(Omega)
        if tire == 0:
            F = (R * T_ax / J + res / M) / (1 / M + R**2 / J)  # keeps r dOmega/dt = dV/dt
        else:
            F = (1 if tire > 0 else -1) * self.mu_k(v, w) * N
        return F, T_ax, res

    def rhs(self, t, y, tire, brake):
        F, T_ax, res = self.forces(t, y, tire, brake)
        dw = 0.0 if brake == 0 else (T_ax - R * F) / J
        return (y[1], (F - res) / M, dw)

    def rk4(self, t, y, h, tire, brake):
        def add(a, k, s):
            return tuple(ai + s * ki for ai, ki in zip(a, k))

        k1 = self.rhs(t, y, tire, brake)
        k2 = self.rhs(t + h / 2, add(y, k1, h / 2), tire, brake)
        k3 = self.rhs(t + h / 2, add(y, k2, h / 2), tire, brake)
        k4 = self.rhs(t + h, add(y, k3, h), tire, brake)
        return tuple(yi + h / 6 * (a + 2 * b + 2 * c + d) for yi, a, b, c, d in zip(y, k1, k2, k3, k4))

    def guards(self, t, y, tire, brake) -> dict[str, float]:
        """Positive while the modes hold (spec section 6 and the brake of section 8).

        ``tire``: 0 traction, +-1 slipping outside the band, +-2 slipping inside it (on the side of the sign).
        """
        _, v, w = y
        F, _, _ = self.forces(t, y, tire, brake)
        T = self.demand(t)
        side = 1 if tire > 0 else -1
        v_s = R * w - v
        g = {}
        if tire == 0:
            g["breakaway"] = MU_S * N - abs(F)
        elif abs(tire) == 1:
            g["band"] = side * v_s - V_TOL
        else:
            g["reverse"] = side * v_s
            g["leave"] = (1 + 1e-3) * V_TOL - side * v_s
            g["lock"] = abs(self.forces(t, self.locked(y, brake), 0, brake)[0]) - (1 - 1e-6) * MU_S * N
        if brake != 0 and T < 0:
            g["wheel stops"] = brake * w
        if brake == 0:
            g["release"] = -T - abs(R * F)
        return g

    @staticmethod
    def locked(y, brake):
        """The state after the plastic impulse of locking (momentum conserving), or onto a held wheel."""
        x, v, w = y
        vp = 0.0 if brake == 0 else (M * v + (J / R) * w) / (M + J / R**2)
        return (x, vp, vp / R)

    def try_lock(self, t, y, tire, brake):
        locked = self.locked(y, brake)
        F, _, _ = self.forces(t, locked, 0, brake)
        if abs(F) > MU_S * N:
            return y, tire, False
        self.events.append((t, "lock"))
        return locked, 0, True

    def transition(self, name, t, y, tire, brake):
        x, v, w = y
        side = 1 if tire > 0 else -1
        if name == "breakaway":
            F, _, _ = self.forces(t, y, tire, brake)
            tire = 2 if F > 0 else -2
            self.events.append((t, name))
        elif name in ("band", "lock"):  # into the band, or the force falls to F_s inside it: lock if it holds
            y, tire, _ = self.try_lock(t, y, 2 * side, brake)
        elif name == "reverse":  # v_s through zero inside the band: lock, or slip on the other side
            y, tire, ok = self.try_lock(t, y, tire, brake)
            if not ok:
                tire = -2 * side
                self.events.append((t, "reversal"))
        elif name == "leave":
            tire = side
        elif name == "wheel stops":
            F, _, _ = self.forces(t, y, tire, 0)
            if abs(R * F) <= -self.demand(t):  # the brake can hold it
                brake = 0
                y = (x, 0.0 if tire == 0 else v, 0.0)
                self.events.append((t, name))
            else:
                brake = -brake
        elif name == "release":
            F, _, _ = self.forces(t, y, tire, 0)
            brake = 1 if -R * F > 0 else -1  # it turns the way the road force drives it
            self.events.append((t, name))
        return y, tire, brake

    def run(self, stops):
        """States (x, V, Omega) at the sorted times ``stops`` (the first is 0)."""
        c = self.case
        t, y, tire, brake = 0.0, (0.0, c.v0, c.v0 / R), 0, 1  # rolling, in traction
        out = [y]
        for ts in stops[1:]:
            n = max(1, math.ceil((ts - t) / H - 1e-9))
            grid = [t + (ts - t) * k / n for k in range(1, n + 1)]
            for t_next in grid:
                while True:
                    h = t_next - t
                    g0 = self.guards(t, y, tire, brake)
                    y1 = self.rk4(t, y, h, tire, brake)
                    g1 = self.guards(t_next, y1, tire, brake)
                    hit = [k for k in g0 if g0[k] > 0 and g1[k] <= 0]
                    if not hit:
                        t, y = t_next, y1
                        break
                    first = None
                    for k in hit:
                        lo, hi = 0.0, h
                        for _ in range(60):
                            mid = 0.5 * (lo + hi)
                            if self.guards(t + mid, self.rk4(t, y, mid, tire, brake), tire, brake)[k] > 0:
                                lo = mid
                            else:
                                hi = mid
                        if first is None or hi < first[0]:
                            first = (hi, k)
                    dt, k = first
                    y = self.rk4(t, y, dt, tire, brake)
                    t += dt
                    y, tire, brake = self.transition(k, t, y, tire, brake)
            t = ts
            out.append(y)
        return np.array(out)


# (a) launches: 0 -> 1500 N*m in 0.3 s breaks traction at 1094 N*m (F_req = 0.9 N); falling to
# 300 N*m by 0.5 s the wheel spins down (dv_s/dt = r T/J - mu_k N MOBILITY < 0) and relocks.
LAUNCH = ((0.0, 0.3, 0.5), (0.0, 1500.0, 300.0))
# (b) brakings: breakaway at -1094 N*m, the wheel stops on the brake, the demand falls below the
# holding torque r mu_k N = 824 N*m, the brake releases, the wheel spins up, the tire relocks.
BRAKE_RELEASE = ((0.0, 0.3, 0.6, 0.7), (0.0, -2000.0, -2000.0, -300.0))
BRAKE_SHORT = ((0.0, 0.3, 0.4), (0.0, -1800.0, -200.0))
# (c) a spinning wheel braked hard: 3000 N*m spins it (breakaway at 0.19 s), -3000 N*m from 2.2 s
# sweeps v_s through the band and through zero (the slip reverses near 3.074 s), the brake then
# stops the wheel and holds it: a locked-wheel skid to rest
SPIN_THEN_BRAKE = ((0.0, 0.5, 2.0, 2.2), (0.0, 3000.0, 3000.0, -3000.0))

CASES = {
    "launch-rolling-resistance": Case(LAUNCH, 2.0, 1.5, (0.1, 0.25, 0.4, 0.55, 0.6, 0.8, 1.5), c_rr=0.015),
    "launch-drag": Case(LAUNCH, 2.0, 1.5, (0.1, 0.25, 0.4, 0.55, 0.6, 0.8, 1.5), drag_area=0.8),
    "brake-table-drag": Case(BRAKE_SHORT, 20.0, 2.0, (0.1, 0.25, 0.35, 0.5, 1.0, 2.0), table=True, drag_area=0.8),
    "brake-release": Case(BRAKE_RELEASE, 20.0, 2.0, (0.1, 0.25, 0.5, 0.65, 0.75, 1.0, 2.0)),
    "brake-release-resistance-drag": Case(BRAKE_RELEASE, 20.0, 2.0, (0.1, 0.25, 0.5, 0.65, 0.75, 1.0, 2.0),
                                          c_rr=0.015, drag_area=0.8),
    "spin-brake-reversal": Case(SPIN_THEN_BRAKE, 20.0, 3.3, (0.1, 0.5, 2.0, 2.5, 3.05, 3.1, 3.2, 3.3),
                                c_rr=0.015, drag_area=0.6),
}
PARAMS = list(CASES)
IDAS_NAMES = {"breakaway": "breakaway", "lock": "lock", "reversal": "slip reversal",
              "wheel stops": "brake locks wheel", "release": "brake releases"}


@functools.lru_cache(maxsize=None)
def both(name: str):
    case = CASES[name]
    params = {"initial_traction_state": "Tire is initially in traction"}
    if case.table:
        params["friction_model"] = "Table lookup kinetic friction coefficient"
    if case.c_rr:
        params.update(enable_resistance=True, const_rolling_resistance_coefficient=case.c_rr)
    tp = TireParameters.from_mapping(params, warn=False)
    vehicle = VehicleParameters(mass=M, wheel_inertia=J, drag_area=case.drag_area, air_density=RHO)
    sim = HybridSimulator(QuarterCar(Tire(tp), vehicle).build(), tp)
    res = sim.run(InitialState(case.v0), {"T": Profile(*case.torque), "N": Profile.constant(N)},
                  t_end=case.t_end, dt_out=0.005)
    ref = Reference(case)
    stops = sorted({0.0, *case.torque[0], *case.compare, case.t_end})
    states = ref.run(stops)
    at = {s: states[i] for i, s in enumerate(stops)}
    return res, ref, at


@pytest.mark.parametrize("name", PARAMS)
def test_states_match_reference(name):
    case = CASES[name]
    res, _, at = both(name)
    ref = np.array([at[t] for t in case.compare])
    rows = [int(np.argmin(np.abs(res.t - t))) for t in case.compare]
    assert np.allclose(res.t[rows], case.compare, atol=1e-12)
    for k, signal in ((1, res.V_x), (2, res.Omega)):
        scale = np.max(np.abs(ref[:, k]))
        np.testing.assert_allclose(signal[rows], ref[:, k], rtol=0, atol=1e-4 * scale)
    np.testing.assert_allclose(res.x[rows], ref[:, 0], rtol=0, atol=1e-4 * np.max(ref[:, 0]))


@pytest.mark.parametrize("name", PARAMS)
def test_events_match_reference(name):
    res, ref, _ = both(name)
    idas = [(e.t, e.reason) for e in res.events if e.kind in ("mode", "brake")]
    mine = [(t, IDAS_NAMES[k]) for t, k in ref.events]
    assert [r for _, r in idas] == [r for _, r in mine]
    np.testing.assert_allclose([t for t, _ in idas], [t for t, _ in mine], rtol=0, atol=1e-6)
