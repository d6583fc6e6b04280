"""The traction-control / ABS model-predictive controller.

At every sample the controller reads the measured V_x and Omega, the driver's
torque demand, the normal force and the road friction, and returns the axle
torque. It passes on as much of the demand as the road carries while keeping
the tire in traction:

- the prediction model is the smooth quarter car (:mod:`mpc.smooth`),
  integrated by implicit Euler over the horizon (the slip dynamics are much
  faster than the sample time, and implicit Euler is stable for them);
- the torque is bounded by the demand (0 <= T <= demand when driving,
  demand <= T <= 0 when braking) and by what traction allows: the force the
  tire needs to keep rolling, the quarter car's ``traction_force_required``
  (the very function the hybrid simulator's breakaway guard uses), is kept
  within ``traction_margin * F_s``;
- the objective follows the demand, penalises torque steps and minimises the
  slip beyond the smooth law's traction band (``weight_slip``), so a slipping
  tire is brought back into traction first;
- the problem is built once as a parametric QP of the real-time iteration
  (the dynamics linearised around the shifted previous solution) and solved
  with a warm start, ``iterations`` times per sample.

A failed or non-finite solve never reaches the plant: the controller falls
back to the shifted previous plan (or to zero torque when there is none),
counts the failure and records the time and state.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, field
from typing import Any

import casadi as ca
import numpy as np

from tiremodel import Tire, VehicleParameters
from tiremodel.errors import ParameterError, nonnegative, positive, require

from .smooth import SmoothingWidths, SmoothQuarterCar

__all__ = ["MPCConfig", "SolveRecord", "TractionMPC"]


@dataclass(frozen=True)
class MPCConfig:
    """Settings of :class:`TractionMPC` (the scenario's ``[controller]`` section).

    Parameters
    ----------
    horizon : int
        Prediction steps.
    sample_time : float
        [s].
    weight_tracking : float
        Weight on ((T - demand) / T_ref)^2, T_ref = mu_s*N*r.
    weight_rate : float
        Weight on ((T_k - T_{k-1}) / T_ref)^2.
    weight_slip : float
        Weight on (excess slip / v_traction_threshold)^2, the slip beyond the
        smooth law's traction band.
    traction_margin : float
        Fraction of the static limit the controller may ask of the road, in (0, 1].
    torque_rate_limit : float or None
        Largest |dT/dt| [N*m/s]; None for no limit.
    widths : SmoothingWidths
        Of the prediction model's friction law.
    qp_solver : str
        CasADi conic plugin (``"qrqp"``, ``"osqp"`` ...).
    iterations : int
        Real-time iterations (QP solves) per sample.
    max_solve_time : float or None
        [s]. A solve that takes longer counts as a failure: its answer would
        come too late on a real controller, so the shifted previous plan is
        applied instead. None: no budget (the default, since simulations on a
        shared machine are not real time).
    """

    horizon: int = 20
    sample_time: float = 0.01
    weight_tracking: float = 1.0
    weight_rate: float = 0.01
    weight_slip: float = 1.0
    traction_margin: float = 0.99
    torque_rate_limit: float | None = None
    widths: SmoothingWidths = field(default_factory=SmoothingWidths)
    qp_solver: str = "qrqp"
    iterations: int = 1
    max_solve_time: float | None = None

    def __post_init__(self) -> None:
        if not (isinstance(self.horizon, int) and 1 <= self.horizon <= 500):
            raise ParameterError("horizon", self.horizon, "must be a whole number from 1 to 500")
        require(self, ("sample_time",), positive, "must be > 0 [s]")
        require(self, ("weight_tracking", "weight_rate", "weight_slip"), nonnegative, "must be >= 0")
        if not (0 < self.traction_margin <= 1):
            raise ParameterError("traction_margin", self.traction_margin, "must be in (0, 1]")
        if self.torque_rate_limit is not None and not self.torque_rate_limit > 0:
            raise ParameterError("torque_rate_limit", self.torque_rate_limit, "must be > 0 [N*m/s]")
        if self.max_solve_time is not None and not self.max_solve_time > 0:
            raise ParameterError("max_solve_time", self.max_solve_time, "must be > 0 [s]")
        if not (isinstance(self.iterations, int) and 1 <= self.iterations <= 50):
            raise ParameterError("iterations", self.iterations, "must be a whole number from 1 to 50")


@dataclass(frozen=True)
class SolveRecord:
    """One controller sample: when, how long, how many QP iterations, and how it ended."""

    t: float
    solve_time_ms: float
    iterations: int
    status: str
    success: bool
    torque: float


class TractionMPC:
    """Traction control and ABS by MPC on the smooth quarter car, built once, solved many times.

    Parameters
    ----------
    tire : Tire
    vehicle : VehicleParameters
    config : MPCConfig, optional

    Examples
    --------
    >>> from tiremodel import TireParameters
    >>> tire = Tire(TireParameters(static_friction_coefficient=0.3, kinetic_friction_coefficient=0.2))
    >>> veh = VehicleParameters(mass=400.0, wheel_inertia=1.2)
    >>> ctl = TractionMPC(tire, veh)
    >>> T = ctl(0.0, V_x=0.0, Omega=0.0, demand=1460.0, N=veh.default_normal_force)
    >>> 0.0 < T < 1460.0       # passes on what the road carries, not the demand
    True
    """

    def __init__(self, tire: Tire, vehicle: VehicleParameters, config: MPCConfig | None = None) -> None:
        self.tire = tire
        self.vehicle = vehicle
        self.config = cfg = config or MPCConfig()
        self.model = SmoothQuarterCar(tire, vehicle, cfg.widths)
        p = tire.params
        H, dt = cfg.horizon, cfg.sample_time
        # slip beyond this is penalised: inside the traction tolerance, so that a slipping tire is
        # steered to where it can lock, and above the smooth law's own slip at the margin
        self.v_band = max(0.5 * p.v_traction_threshold, cfg.widths.slip_at(min(cfg.traction_margin, 0.999)))
        nx = 2
        self._n = (nx * H, H, H)  # states X_1..X_H, torques U_0..U_{H-1}, excess slip E_1..E_H
        nw = sum(self._n)
        w = ca.SX.sym("w", nw)
        wb = ca.SX.sym("w_bar", nw)
        x0 = ca.SX.sym("x0", nx)
        demand, N, T_prev, T_ref = (ca.SX.sym(n) for n in ("demand", "N", "T_prev", "T_ref"))
        M = ca.SX.sym("M", 2)

        def split(v: ca.SX) -> tuple[ca.SX, ca.SX, ca.SX]:
            return ca.reshape(v[: nx * H], nx, H), v[nx * H : nx * H + H], v[nx * H + H :]

        def defects(v: ca.SX) -> ca.SX:
            X, U, _ = split(v)
            out, prev = [], x0
            for k in range(H):
                out.append(X[:, k] - prev - dt * self.model.ode(X[:, k], U[k], N, M))
                prev = X[:, k]
            return ca.vertcat(*out)

        # the guess's states follow from its torques through the nonlinear model (implicit Euler,
        # Newton per step), so that every QP linearises a consistent trajectory
        Xn, Xp, Un = ca.SX.sym("X_next", nx), ca.SX.sym("X_prev", nx), ca.SX.sym("U")
        step = ca.Function("implicit_euler", [Xn, Xp, Un, N, M], [Xn - Xp - dt * self.model.ode(Xn, Un, N, M)])
        solve_step = ca.rootfinder("implicit_euler_step", "newton", step, {"error_on_fail": False})
        U_roll = ca.MX.sym("U", H)
        x_roll, N_roll, M_roll = ca.MX.sym("x0", nx), ca.MX.sym("N"), ca.MX.sym("M", 2)
        states: list[ca.MX] = []
        last = x_roll
        for k in range(H):
            last = solve_step(last, last, U_roll[k], N_roll, M_roll)
            states.append(last)
        self._rollout = ca.Function("rollout", [x_roll, U_roll, N_roll, M_roll], [ca.horzcat(*states)],
                                    ["x0", "U", "N", "M"], ["X"])
        d_bar = defects(wb)
        dynamics = d_bar + ca.mtimes(ca.jacobian(d_bar, wb), w - wb)
        X, U, E = split(w)
        obj = ca.SX(0.0)
        slip: list[ca.SX] = []
        rate: list[ca.SX] = []
        for k in range(H):
            v_s = self.model.slip_velocity(X[:, k])
            prev = T_prev if k == 0 else U[k - 1]
            obj += cfg.weight_tracking * ((U[k] - demand) / T_ref) ** 2
            obj += cfg.weight_rate * ((U[k] - prev) / T_ref) ** 2
            obj += cfg.weight_slip * ((E[k] / p.v_traction_threshold) ** 2 + 1e-3 * (v_s / self.v_band) ** 2)
            slip += [v_s - E[k], -v_s - E[k]]
            rate.append(U[k] - prev)
        g = ca.vertcat(dynamics, *slip, *rate)
        params = ca.vertcat(x0, demand, N, M, T_prev, T_ref, wb)
        self._n_g = (nx * H, 2 * H, H)
        opts: dict[str, Any] = {"error_on_fail": False}
        if cfg.qp_solver == "qrqp":
            opts.update(print_iter=False, print_header=False, print_info=False)
        elif cfg.qp_solver == "osqp":
            opts.update({"osqp": {"verbose": False, "eps_abs": 1e-7, "eps_rel": 1e-7, "max_iter": 10000}})
        try:
            self._qp = ca.qpsol("traction_mpc", cfg.qp_solver, {"x": w, "p": params, "f": obj, "g": g}, opts)
        except RuntimeError as exc:
            raise ParameterError("qp_solver", cfg.qp_solver, f"is not a usable CasADi conic plugin: {exc}") from None
        self.records: list[SolveRecord] = []
        self.failures: list[tuple[float, str, tuple[float, float]]] = []
        self.reset()

    # -- state of the controller ---------------------------------------------------------
    def reset(self) -> None:
        """Forget the previous plan and the records."""
        self._w: np.ndarray | None = None
        self._lam_x: np.ndarray | None = None
        self._lam_a: np.ndarray | None = None
        self._T_prev = 0.0
        self.records = []
        self.failures = []

    def torque_bounds(self, V_x: float, demand: float, N: float, M: tuple[float, float]) -> tuple[float, float]:
        """Axle torques [N*m] the demand allows and that keep |F_req| <= margin*F_s."""
        lo, hi = min(0.0, demand), max(0.0, demand)
        F_s = float(self.tire.friction_limits(0.0, N, list(M))[0])
        b = float(self.model.traction_force_required(V_x, 0.0, N))
        a = float(self.model.traction_force_required(V_x, 1.0, N)) - b
        limit = self.config.traction_margin * F_s
        t1, t2 = sorted(((-limit - b) / a, (limit - b) / a))
        lo2, hi2 = max(lo, t1), min(hi, t2)
        if lo2 > hi2:  # traction cannot be kept (a grade beyond the friction): stay within the demand
            lo2 = hi2 = min(max(0.0, lo), hi)
        return lo2, hi2

    def _guess(self, x0: np.ndarray, lo: float, hi: float) -> np.ndarray:
        H = self.config.horizon
        n_x, n_u, _ = self._n
        if self._w is None:
            X = np.tile(x0, H)
            U = np.full(H, min(max(self._T_prev, lo), hi))
            return np.concatenate([X, U, np.zeros(H)])
        w = self._w
        X = w[:n_x].reshape(H, 2)
        U = w[n_x : n_x + n_u]
        E = w[n_x + n_u :]
        X = np.vstack([X[1:], X[-1:]])
        return np.concatenate([X.ravel(), np.clip(np.r_[U[1:], U[-1]], lo, hi), np.r_[E[1:], E[-1]]])

    def recovery_torque(self, V_x: float, Omega: float, N: float, M: tuple[float, float]) -> float:
        """Axle torque [N*m] that brings a slipping tire back into traction at the end of the sample.

        While the tire slips the road force is ``sigma*F_k`` and the slip
        velocity moves at ``dv_s/dt = K*(F_req(T) - sigma*F_k)``, with
        ``F_req`` the quarter car's traction force required (affine in T) and
        ``K = 1/m + r^2/J``. The torque that closes the slip in one sample,
        ``v_s + dt*dv_s/dt = 0``, relocks the tire at the next sample instead
        of part-way through it with a torque that then carries little.
        """
        S, v_s = (float(v) for v in self.tire.slip(V_x, Omega))
        F = math.copysign(float(self.tire.friction_limits(S, N, list(M))[1]), v_s)
        b = float(self.model.traction_force_required(V_x, 0.0, N))
        a = float(self.model.traction_force_required(V_x, 1.0, N)) - b
        K = self.tire.params.tire_radius / (self.vehicle.wheel_inertia * a)
        return (F - v_s / (K * self.config.sample_time) - b) / a

    def __call__(self, t: float, *, V_x: float, Omega: float, demand: float, N: float,
                 M: tuple[float, float] = (0.0, 0.0), slipping: bool = False) -> float:
        """The axle torque [N*m] to hold until the next sample.

        Parameters
        ----------
        t : float
            Time [s] (for the records).
        V_x, Omega : float
            Measured hub speed [m/s] and axle angular velocity [rad/s].
        demand : float
            The driver's torque demand [N*m]; negative is braking.
        N : float
            Normal force [N].
        M : tuple of float
            [mu_s, mu_k] as the physical-signal port reads them (ignored by the
            fixed and table friction models).
        slipping : bool
            The slip observer's verdict. While the tire slips beyond the
            traction band the first move is :meth:`recovery_torque` (within
            the bounds) and the QP plans the rest: the smooth model's implicit
            Euler step cannot resolve a slip that closes within one sample.
        """
        cfg = self.config
        n_x = self._n[0]
        start = time.perf_counter()
        measured = np.array([t, V_x, Omega, demand, N, *M], dtype=float)
        lo, hi = (min(0.0, demand), max(0.0, demand)) if np.isfinite(demand) else (0.0, 0.0)
        w: np.ndarray | None = None
        iterations, status = 0, "success"
        if not np.all(np.isfinite(measured)):
            status = "non-finite measurement"
        else:
            lo, hi = self.torque_bounds(V_x, demand, N, M)
            first = None
            if slipping and abs(float(self.tire.slip(V_x, Omega)[1])) > self.tire.params.v_traction_threshold:
                T_rec = self.recovery_torque(V_x, Omega, N, M)
                first = min(max(T_rec, lo), hi) if math.isfinite(T_rec) else None
            if first is not None:  # the recovery move; the previous plan, shifted, stays the warm start
                status = "recovery"
                if self._w is not None:
                    self._w = self._guess(np.array([V_x, Omega]), lo, hi)
                    self._w[n_x] = first
                    w = self._w
                else:
                    w = np.zeros(sum(self._n))
                    w[n_x] = first
            else:
                try:
                    w, iterations, status = self._solve(V_x, Omega, demand, N, M, lo, hi)
                except RuntimeError as exc:  # CasADi refuses the problem (ill-posed bounds, a NaN inside)
                    text = str(exc).strip().splitlines()
                    status = f"exception: {text[-1] if text else type(exc).__name__}"
        elapsed = (time.perf_counter() - start) * 1e3
        if w is not None and cfg.max_solve_time is not None and elapsed > cfg.max_solve_time * 1e3:
            w, status = None, f"slow: {elapsed:.3g} ms > max_solve_time"
        ok = w is not None
        if w is not None:
            torque = float(w[n_x])
        else:
            shifted = self._guess(np.array([V_x, Omega]), lo, hi) if self._w is not None else None
            torque = float(shifted[n_x]) if shifted is not None else min(max(0.0, lo), hi)
            self.failures.append((t, status, (V_x, Omega)))
            self._w, self._lam_x, self._lam_a = shifted, None, None
        torque = float(min(max(torque, lo), hi)) if np.isfinite(torque) else min(max(0.0, lo), hi)
        self._T_prev = torque
        self.records.append(SolveRecord(t, elapsed, iterations, status, ok, torque))
        return torque

    def _solve(self, V_x: float, Omega: float, demand: float, N: float, M: tuple[float, float],
               lo: float, hi: float) -> tuple[np.ndarray | None, int, str]:
        """Real-time iterations from the shifted previous plan; the solution, QP iterations, status.

        A QP that fails from the warm start is tried once more from a cold one
        (no multipliers): qrqp can stall on degenerate active sets that a
        fresh start avoids.
        """
        cfg = self.config
        n_x, n_u, n_e = self._n
        x0 = np.array([V_x, Omega], dtype=float)
        mu_s = float(self.tire.friction_coefficients(0.0, list(M))[0])
        T_ref = max(mu_s * max(N, self.tire.params.F_vertical_threshold) * self.tire.params.tire_radius, 1.0)
        lbx = np.concatenate([np.full(n_x, -np.inf), np.full(n_u, lo), np.zeros(n_e)])
        ubx = np.concatenate([np.full(n_x, np.inf), np.full(n_u, hi), np.full(n_e, np.inf)])
        ng_d, ng_s, ng_r = self._n_g
        rate = cfg.torque_rate_limit * cfg.sample_time if cfg.torque_rate_limit else np.inf
        lbg = np.concatenate([np.zeros(ng_d), np.full(ng_s, -np.inf), np.full(ng_r, -rate)])
        ubg = np.concatenate([np.zeros(ng_d), np.full(ng_s, self.v_band), np.full(ng_r, rate)])
        # the rate limit runs from the last torque as the new bounds allow it: a demand that
        # drops faster than the limit (the driver lifting off) is followed at once
        T_prev = min(max(self._T_prev, lo), hi)
        w = self._guess(x0, lo, hi)
        X_roll = np.asarray(self._rollout(x0, w[n_x : n_x + n_u], N, list(M)))
        if np.all(np.isfinite(X_roll)):
            w[:n_x] = X_roll.T.ravel()
        iterations = 0
        lam_x, lam_g = self._lam_x, self._lam_a
        for _ in range(cfg.iterations):
            p = np.concatenate([x0, [demand, N], M, [T_prev, T_ref], w])
            for warm in (True, False) if lam_x is not None else (False,):
                args: dict[str, Any] = {"x0": w, "p": p, "lbx": lbx, "ubx": ubx, "lbg": lbg, "ubg": ubg}
                if warm:
                    args.update(lam_x0=lam_x, lam_g0=lam_g)
                sol = self._qp(**args)
                stats = self._qp.stats()
                iterations += int(stats.get("iter_count", 0))
                w_new = np.asarray(sol["x"]).ravel()
                finite = bool(np.all(np.isfinite(w_new)))
                if stats.get("success", False) and finite:
                    break
            else:
                status = str(stats.get("return_status", "failed")) if finite else "non-finite solution"
                return None, iterations, status
            w = w_new
            lam_x, lam_g = np.asarray(sol["lam_x"]).ravel(), np.asarray(sol["lam_g"]).ravel()
        self._w, self._lam_x, self._lam_a = w, lam_x, lam_g
        return w, iterations, "success"
