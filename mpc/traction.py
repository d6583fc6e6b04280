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

import enum
import time
from dataclasses import dataclass, field
from typing import Any

import casadi as ca
import numpy as np

from tiremodel import Tire, VehicleParameters
from tiremodel.errors import ParameterError, nonnegative, positive, require
from tiremodel.fastcall import BufferedFunction

from .ipm import InteriorPointQP, RowKinds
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
        Largest |dT/dt| [N*m/s] of the torques the QP plans (from the last
        torque applied); None for no limit. It bounds the plan, not safety:
        a recovery from a slip beyond the traction band, and the torque's
        bounds when they fall (the driver's demand lifting off, a lower
        belief of the road after a breakaway), are followed at once.
    widths : SmoothingWidths
        Of the prediction model's friction law.
    qp_solver : str
        The QP solver of the warm start: ``"qrqp"`` (CasADi's active-set
        solver, one iteration from a good warm start), ``"ipm"`` (this
        project's interior-point solver, :mod:`mpc.ipm`, for every QP, no
        warm start), or another CasADi conic plugin (``"osqp"`` ...; Python
        implementation only).
    qp_retry : str
        The solver of a QP without a warm start (the first, and each one
        whose warm start failed): ``"ipm"`` (default: 8 to 21 iterations
        whatever the active set) or ``"qrqp"`` (a cold active-set solve,
        20 to 40 iterations when the active set has moved). Used with
        ``qp_solver = "qrqp"``.
    max_warm_iterations : int
        The QP iterations a warm start may take before the retry takes over
        (default 1: on the shipped scenarios a warm start takes one
        iteration or stalls).
    iterations : int
        Real-time iterations (QP solves) per sample.
    max_solve_time : float or None
        [s]. A solve that takes longer counts as a failure: its answer would
        come too late on a real controller, so the shifted previous plan is
        applied instead. None: no budget (the default, since simulations on a
        shared machine are not real time).
    max_qp_iterations : int
        The budget of QP solver iterations (qrqp's active-set changes, the
        interior point's Newton steps) of one sample: its real-time
        iterations, warm starts and retries together never make more. A QP
        cut by it counts as a failure: the shifted previous plan is applied
        and the sample is counted as ``capped`` (so is a warm start cut at
        ``max_warm_iterations``, which leaves the retry the rest). It bounds
        a sample's time (``benchmarks/RESULTS.md``). Default 40.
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
    max_qp_iterations: int = 40
    qp_retry: str = "ipm"
    max_warm_iterations: int = 1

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
        if not (isinstance(self.max_qp_iterations, int) and 1 <= self.max_qp_iterations <= 100000):
            raise ParameterError("max_qp_iterations", self.max_qp_iterations, "must be a whole number from 1 to 100000")
        if self.qp_retry not in QP_RETRIES:
            raise ParameterError("qp_retry", self.qp_retry, f"must be one of {', '.join(map(repr, QP_RETRIES))}")
        if not (isinstance(self.max_warm_iterations, int) and 1 <= self.max_warm_iterations <= 100000):
            raise ParameterError("max_warm_iterations", self.max_warm_iterations,
                                 "must be a whole number from 1 to 100000")

    @property
    def cold_solver(self) -> str:
        """The solver of a QP without a warm start: ``"ipm"`` or ``"qrqp"`` (or the plugin of ``qp_solver``)."""
        if self.qp_solver == IPM:
            return IPM
        return self.qp_retry if self.qp_solver == "qrqp" else self.qp_solver


@dataclass(frozen=True)
class SolveRecord:
    """One controller sample: when, how long, how many QP iterations, and how it ended.

    ``capped``: a QP of the sample was cut at ``max_qp_iterations``.
    """

    t: float
    solve_time_ms: float
    iterations: int
    status: str
    success: bool
    torque: float
    capped: bool = False


IPM = "ipm"
"""``qp_solver`` / ``qp_retry``: the interior-point solver of :mod:`mpc.ipm`."""
QP_RETRIES = (IPM, "qrqp")
"""The values of ``qp_retry``."""

QP_FEASIBILITY = 1e-6
"""The largest violation of its own constraints a QP answer may have [the constraint's unit] to be used."""


class Action(enum.IntEnum):
    """What a sample does, as :attr:`TractionMPC.prepare` decides it."""

    SOLVE = 0
    """The real-time iterations of the QP."""
    RECOVER = 1
    """The recovery move of a slipping tire (:meth:`TractionMPC.recovery_torque`); no QP."""
    INVALID = 2
    """A non-finite measurement: the fallback."""


class TractionMPC:
    """Traction control and ABS by MPC on the smooth quarter car, built once, solved many times.

    A sample is three CasADi functions and the QP between them, the same for
    this Python path and the compiled one (:mod:`mpc.compiled`):

    - :attr:`prepare` ``(memory, sample) -> (action, lo, hi, w, p0, lbx, ubx, lbg, ubg)``:
      the torque bounds, the recovery move, the shifted previous plan rolled
      out through the nonlinear model (the first linearisation point ``w``);
    - :attr:`qp_data` ``(p, lbg, ubg) -> (h, g, a, lba, uba)`` and :attr:`conic`:
      the QP of one real-time iteration, linearised at ``p = [p0, w]``;
    - :attr:`finish` ``(memory, sample, action, lo, hi, ok, w, lam_x, lam_a) -> (torque, memory')``:
      the torque and the new memory, the shifted plan when the QP failed.

    ``sample`` is ``[t, V_x, Omega, demand, N, mu_s, mu_k, slipping]``;
    ``memory`` is ``[has_plan, has_multipliers, T_prev, plan w, lam_x, lam_a]``.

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

    N_SAMPLE = 8
    """Length of ``sample``: t, V_x, Omega, demand, N, mu_s, mu_k, slipping."""

    def __init__(self, tire: Tire, vehicle: VehicleParameters, config: MPCConfig | None = None) -> None:
        self.tire = tire
        self.vehicle = vehicle
        self.config = cfg = config or MPCConfig()
        self.model = SmoothQuarterCar(tire, vehicle, cfg.widths)
        p = tire.params
        H = cfg.horizon
        # slip beyond this is penalised: inside the traction tolerance, so that a slipping tire is
        # steered to where it can lock, and above the smooth law's own slip at the margin
        self.v_band = max(0.5 * p.v_traction_threshold, cfg.widths.slip_at(min(cfg.traction_margin, 0.999)))
        nx = 2
        self._n = (nx * H, H, H)  # states X_1..X_H, torques U_0..U_{H-1}, excess slip E_1..E_H
        self._n_g = (nx * H, 2 * H, H)
        self.n_w, self.n_g = sum(self._n), sum(self._n_g)
        self.n_memory = 3 + 2 * self.n_w + self.n_g
        self._build_bounds()
        self._build_qp()
        self._build_prepare()
        self._build_finish()
        self._prepare = BufferedFunction(self.prepare)
        self._violation = BufferedFunction(self.qp_violation)
        self._finish = BufferedFunction(self.finish)
        self.records: list[SolveRecord] = []
        self.failures: list[tuple[float, str, tuple[float, float]]] = []
        self.reset()

    # -- the symbolic pieces -------------------------------------------------------------
    def _build_bounds(self) -> None:
        V, W, demand, N = (ca.SX.sym(n) for n in ("V_x", "Omega", "demand", "N"))
        M = ca.SX.sym("M", 2)
        lo, hi = ca.fmin(0.0, demand), ca.fmax(0.0, demand)
        F_s = self.tire.friction_limits(0.0, N, M)[0]
        b = self.model.traction_force_required(V, 0.0, N)
        a = self.model.traction_force_required(V, 1.0, N) - b
        limit = self.config.traction_margin * F_s
        t1, t2 = (-limit - b) / a, (limit - b) / a
        lo2, hi2 = ca.fmax(lo, ca.fmin(t1, t2)), ca.fmin(hi, ca.fmax(t1, t2))
        # traction cannot be kept (a grade beyond the friction): stay within the demand
        keep = ca.fmin(ca.fmax(0.0, lo), hi)
        lo2, hi2 = ca.if_else(lo2 > hi2, keep, lo2), ca.if_else(lo2 > hi2, keep, hi2)
        self.bounds = ca.Function("torque_bounds", [V, demand, N, M], [lo2, hi2],
                                  ["V_x", "demand", "N", "M"], ["lo", "hi"])
        S, v_s = self.tire.slip(V, W)
        F = ca.sign(v_s) * self.tire.friction_limits(S, N, M)[1]
        K = self.tire.params.tire_radius / (self.vehicle.wheel_inertia * a)
        self.recovery = ca.Function("recovery_torque", [V, W, N, M],
                                    [(F - v_s / (K * self.config.sample_time) - b) / a],
                                    ["V_x", "Omega", "N", "M"], ["T"])

    def _build_qp(self) -> None:
        """The QP of one real-time iteration, as data (h, g, a, bounds) for a conic solver."""
        cfg = self.config
        p = self.tire.params
        H, dt, nx = cfg.horizon, cfg.sample_time, 2
        w = ca.SX.sym("w", self.n_w)
        wb = ca.SX.sym("w_bar", self.n_w)
        x0 = ca.SX.sym("x0", nx)
        demand, N, T_prev, T_ref = (ca.SX.sym(n) for n in ("demand", "N", "T_prev", "T_ref"))
        M = ca.SX.sym("M", 2)
        X, U, E = self._split(w)
        Xb = self._split(wb)[0]
        # the dynamics (implicit Euler) linearised at w_bar
        prev, defects = x0, []
        for k in range(H):
            defects.append(Xb[:, k] - prev - dt * self.model.ode(Xb[:, k], self._split(wb)[1][k], N, M))
            prev = Xb[:, k]
        d_bar = ca.vertcat(*defects)
        dynamics = d_bar + ca.mtimes(ca.jacobian(d_bar, wb), w - wb)
        obj = ca.SX(0.0)
        slip: list[ca.SX] = []
        rate: list[ca.SX] = []
        for k in range(H):
            v_s = self.model.slip_velocity(X[:, k])
            before = T_prev if k == 0 else U[k - 1]
            obj += cfg.weight_tracking * ((U[k] - demand) / T_ref) ** 2
            obj += cfg.weight_rate * ((U[k] - before) / T_ref) ** 2
            obj += cfg.weight_slip * ((E[k] / p.v_traction_threshold) ** 2 + 1e-3 * (v_s / self.v_band) ** 2)
            slip += [v_s - E[k], -v_s - E[k]]
            rate.append(U[k] - before)
        g = ca.vertcat(dynamics, *slip, *rate)
        params = ca.vertcat(x0, demand, N, M, T_prev, T_ref, wb)
        self.n_p0 = params.numel() - self.n_w
        lbg, ubg = ca.SX.sym("lbg", self.n_g), ca.SX.sym("ubg", self.n_g)
        h = ca.hessian(obj, w)[0]
        q = ca.substitute(ca.gradient(obj, w), w, ca.DM.zeros(self.n_w))
        A = ca.jacobian(g, w)
        b = ca.substitute(g, w, ca.DM.zeros(self.n_w))
        self.qp_data = ca.Function("mpc_qp_data", [params, lbg, ubg], [h, q, A, lbg - b, ubg - b],
                                   ["p", "lbg", "ubg"], ["h", "g", "a", "lba", "uba"])
        # the largest violation of the QP's own constraints by an answer: qrqp has been seen to report
        # success on answers that break the linearised dynamics by 1 m/s (an ill-conditioned KKT system)
        lbx, ubx = ca.SX.sym("lbx", self.n_w), ca.SX.sym("ubx", self.n_w)
        violation = ca.mmax(ca.vertcat(lbg - g, g - ubg, lbx - w, w - ubx))
        self.qp_violation = ca.Function("mpc_qp_violation", [params, lbg, ubg, lbx, ubx, w], [violation],
                                        ["p", "lbg", "ubg", "lbx", "ubx", "w"], ["violation"])
        self.conic: ca.Function | None = None
        self.ipm: InteriorPointQP | None = None
        if cfg.qp_solver != IPM:
            opts: dict[str, Any] = {"error_on_fail": False}
            if cfg.qp_solver == "osqp":
                opts.update({"osqp": {"verbose": False, "eps_abs": 1e-7, "eps_rel": 1e-7,
                                      "max_iter": max(cfg.max_qp_iterations, 10000)}})
            try:
                if cfg.qp_solver == "qrqp":
                    self.conic = qrqp("mpc_qp", {"h": h.sparsity(), "a": A.sparsity()}, cfg.max_qp_iterations)
                else:
                    self.conic = ca.conic("mpc_qp", cfg.qp_solver, {"h": h.sparsity(), "a": A.sparsity()}, opts)
            except RuntimeError as exc:
                raise ParameterError("qp_solver", cfg.qp_solver,
                                     f"is not a usable CasADi conic plugin: {exc}") from None
        if cfg.cold_solver == IPM:
            self.ipm = InteriorPointQP("mpc_ipm", h.sparsity(), A.sparsity(), kinds=self._row_kinds())
        self._qp = _ConicQP(self)

    def _row_kinds(self) -> RowKinds:
        """What the QP's rows can be: dynamics equalities, slip rows bounded above, rate rows and torques both
        ways (a torque fixed when its bounds meet), free states, excess slips bounded below."""
        H = self.config.horizon
        kinds = [("eq", 2 * H), ("upper", 2 * H), ("both", H), ("free", 2 * H), ("torque", H), ("lower", H)]
        lower, upper, equality = [], [], []
        for kind, count in kinds:
            lower += [kind in ("both", "torque", "lower")] * count
            upper += [kind in ("upper", "both", "torque")] * count
            equality += [kind in ("eq", "torque")] * count
        return RowKinds(tuple(lower), tuple(upper), tuple(equality))

    def _split(self, v: Any) -> tuple[Any, Any, Any]:
        n_x, n_u, _ = self._n
        return ca.reshape(v[:n_x], 2, self.config.horizon), v[n_x:n_x + n_u], v[n_x + n_u:]

    def _memory(self, m: Any) -> tuple[Any, Any, Any, Any, Any, Any]:
        """has_plan, has_multipliers, T_prev, w, lam_x, lam_a of a memory vector."""
        nw = self.n_w
        return m[0], m[1], m[2], m[3:3 + nw], m[3 + nw:3 + 2 * nw], m[3 + 2 * nw:]

    def _shifted(self, memory: ca.SX, x0: ca.SX, lo: ca.SX, hi: ca.SX) -> ca.SX:
        """The previous plan one sample on (its torques within the bounds), or a flat guess without one."""
        H = self.config.horizon
        has_plan, _, T_prev, w, _, _ = self._memory(memory)
        X, U, E = self._split(w)
        shifted = ca.vertcat(ca.vec(ca.horzcat(X[:, 1:], X[:, -1])), ca.fmin(ca.fmax(_shift(U), lo), hi), _shift(E))
        flat = ca.vertcat(ca.repmat(x0, H, 1), ca.repmat(ca.fmin(ca.fmax(T_prev, lo), hi), H, 1), ca.DM.zeros(H))
        return ca.if_else(has_plan, shifted, flat)

    def _build_prepare(self) -> None:
        cfg = self.config
        p = self.tire.params
        nx = self._n[0]
        n_x, n_u, n_e = self._n
        memory = ca.SX.sym("memory", self.n_memory)
        sample = ca.SX.sym("sample", self.N_SAMPLE)
        V_x, Omega, demand, N, slipping = sample[1], sample[2], sample[3], sample[4], sample[7]
        M = sample[5:7]
        x0 = ca.vertcat(V_x, Omega)
        finite = _all_finite(sample[:7])
        lo_b, hi_b = self.bounds(V_x, demand, N, M)
        d_ok = _all_finite(demand)
        lo = ca.if_else(finite, lo_b, ca.if_else(d_ok, ca.fmin(0.0, demand), 0.0))
        hi = ca.if_else(finite, hi_b, ca.if_else(d_ok, ca.fmax(0.0, demand), 0.0))
        T_rec = self.recovery(V_x, Omega, N, M)
        v_s = self.tire.slip(V_x, Omega)[1]
        # while the tire slips beyond the traction band the first move closes the slip (the smooth model's
        # implicit Euler step cannot resolve a slip that closes within one sample); the QP plans the rest
        recover = ca.logic_and(ca.logic_and(slipping, ca.fabs(v_s) > p.v_traction_threshold), _all_finite(T_rec))
        action = ca.if_else(finite, ca.if_else(recover, float(Action.RECOVER), float(Action.SOLVE)),
                            float(Action.INVALID))
        first = ca.fmin(ca.fmax(T_rec, lo), hi)
        guess = self._shifted(memory, x0, lo, hi)
        has_plan = memory[0]
        recovery_plan = ca.if_else(has_plan, guess, ca.DM.zeros(self.n_w))
        recovery_plan[nx] = first  # the previous plan, shifted, stays the warm start
        mu_s = self.tire.friction_coefficients(0.0, M)[0]
        T_ref = ca.fmax(mu_s * ca.fmax(N, p.F_vertical_threshold) * p.tire_radius, 1.0)
        # the rate limit runs from the last torque as the new bounds allow it: a demand that
        # drops faster than the limit (the driver lifting off) is followed at once
        T_prev = ca.fmin(ca.fmax(memory[2], lo), hi)
        p0 = ca.vertcat(x0, demand, N, M, T_prev, T_ref)
        lbx = ca.vertcat(ca.DM.ones(n_x) * -ca.inf, ca.repmat(lo, n_u, 1), ca.DM.zeros(n_e))
        ubx = ca.vertcat(ca.DM.ones(n_x) * ca.inf, ca.repmat(hi, n_u, 1), ca.DM.ones(n_e) * ca.inf)
        ng_d, ng_s, ng_r = self._n_g
        rate = cfg.torque_rate_limit * cfg.sample_time if cfg.torque_rate_limit else ca.inf
        lbg = ca.vertcat(ca.DM.zeros(ng_d), ca.DM.ones(ng_s) * -ca.inf, ca.DM.ones(ng_r) * -rate)
        ubg = ca.vertcat(ca.DM.zeros(ng_d), ca.DM.ones(ng_s) * self.v_band, ca.DM.ones(ng_r) * rate)
        # the previous multipliers, shifted with the plan they belong to: the warm start of the first QP
        _, _, _, _, lam_x, lam_a = self._memory(memory)
        H = cfg.horizon
        lam_x = ca.vertcat(_shift(lam_x[:n_x], 2), _shift(lam_x[n_x:n_x + H]), _shift(lam_x[n_x + H:]))
        lam_a = ca.vertcat(_shift(lam_a[:ng_d], 2), _shift(lam_a[ng_d:ng_d + ng_s], 2), _shift(lam_a[ng_d + ng_s:]))
        pieces = ca.Function("mpc_prepare_pieces", [memory, sample],
                             [action, lo, hi, guess, recovery_plan, p0, lbx, ubx, lbg, ubg, lam_x, lam_a])
        # the guess's states follow from its torques through the nonlinear model (implicit Euler, Newton per
        # step), so that every QP linearises a consistent trajectory; fast_newton, which CasADi generates to C
        Xn, Xp, Un = ca.SX.sym("X_next", 2), ca.SX.sym("X_prev", 2), ca.SX.sym("U")
        Ns, Ms = ca.SX.sym("N"), ca.SX.sym("M", 2)
        step = ca.Function("implicit_euler", [Xn, Xp, Un, Ns, Ms],
                           [Xn - Xp - cfg.sample_time * self.model.ode(Xn, Un, Ns, Ms)])
        solve_step = ca.rootfinder("implicit_euler_step", "fast_newton", step,
                                   {"error_on_fail": False, "abstol": 1e-12, "max_iter": 50})
        m, smp = ca.MX.sym("memory", self.n_memory), ca.MX.sym("sample", self.N_SAMPLE)
        act, lo_m, hi_m, guess_m, rec_m, p0_m, lbx_m, ubx_m, lbg_m, ubg_m, lam_x_m, lam_a_m = pieces(m, smp)
        last, states = smp[1:3], []
        for k in range(cfg.horizon):
            last = solve_step(last, last, guess_m[nx + k], smp[4], smp[5:7])
            states.append(last)
        X_roll = ca.vertcat(*states)
        rolled = ca.vertcat(X_roll, guess_m[nx:])
        w = ca.if_else(_all_finite(X_roll), rolled, guess_m)
        w = ca.if_else(act == float(Action.RECOVER), rec_m, w)
        self.prepare = ca.Function("mpc_prepare", [m, smp],
                                   [act, lo_m, hi_m, w, p0_m, lbx_m, ubx_m, lbg_m, ubg_m, lam_x_m, lam_a_m],
                                   ["memory", "sample"],
                                   ["action", "lo", "hi", "w", "p0", "lbx", "ubx", "lbg", "ubg", "lam_x", "lam_a"])

    def _build_finish(self) -> None:
        nx = self._n[0]
        memory = ca.SX.sym("memory", self.n_memory)
        sample = ca.SX.sym("sample", self.N_SAMPLE)
        action, lo, hi, ok = (ca.SX.sym(n) for n in ("action", "lo", "hi", "ok"))
        w, lam_x, lam_a = ca.SX.sym("w", self.n_w), ca.SX.sym("lam_x", self.n_w), ca.SX.sym("lam_a", self.n_g)
        has_plan, has_lam, _, _, lam_x_old, lam_a_old = self._memory(memory)
        solved = ca.logic_and(action == float(Action.SOLVE), ok)
        success = ca.logic_or(action == float(Action.RECOVER), solved)
        shifted = self._shifted(memory, sample[1:3], lo, hi)
        fallback = ca.if_else(has_plan, shifted[nx], ca.fmin(ca.fmax(0.0, lo), hi))
        torque = ca.if_else(success, w[nx], fallback)
        torque = ca.if_else(_all_finite(torque), ca.fmin(ca.fmax(torque, lo), hi), ca.fmin(ca.fmax(0.0, lo), hi))
        new = ca.vertcat(
            ca.if_else(solved, 1.0, has_plan),
            ca.if_else(solved, 1.0, ca.if_else(success, has_lam, 0.0)),
            torque,
            ca.if_else(success, w, shifted),
            ca.if_else(solved, lam_x, lam_x_old),
            ca.if_else(solved, lam_a, lam_a_old),
        )
        self.finish = ca.Function("mpc_finish", [memory, sample, action, lo, hi, ok, w, lam_x, lam_a], [torque, new],
                                  ["memory", "sample", "action", "lo", "hi", "ok", "w", "lam_x", "lam_a"],
                                  ["torque", "next"])

    # -- state of the controller ---------------------------------------------------------
    def reset(self) -> None:
        """Forget the previous plan and the records."""
        self.memory = np.zeros(self.n_memory)
        self.records = []
        self.failures = []

    @property
    def _w(self) -> np.ndarray | None:
        """The stored plan ``[X_1..X_H, U_0..U_{H-1}, E_1..E_H]``, None before the first."""
        return self.memory[3:3 + self.n_w].copy() if self.memory[0] else None

    def torque_bounds(self, V_x: float, demand: float, N: float, M: tuple[float, float]) -> tuple[float, float]:
        """Axle torques [N*m] the demand allows and that keep |F_req| <= margin*F_s."""
        lo, hi = self.bounds(V_x, demand, N, list(M))
        return float(lo), float(hi)

    def recovery_torque(self, V_x: float, Omega: float, N: float, M: tuple[float, float]) -> float:
        """Axle torque [N*m] that brings a slipping tire back into traction at the end of the sample.

        While the tire slips the road force is ``sigma*F_k`` and the slip
        velocity moves at ``dv_s/dt = K*(F_req(T) - sigma*F_k)``, with
        ``F_req`` the quarter car's traction force required (affine in T) and
        ``K = 1/m + r^2/J``. The torque that closes the slip in one sample,
        ``v_s + dt*dv_s/dt = 0``, relocks the tire at the next sample instead
        of part-way through it with a torque that then carries little.
        """
        return float(self.recovery(V_x, Omega, N, list(M)))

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
            the bounds) and the QP plans the rest.
        """
        cfg = self.config
        start = time.perf_counter()
        sample = np.array([t, V_x, Omega, demand, N, M[0], M[1], float(slipping)], dtype=float)
        action_, lo_, hi_, w0, p0, lbx, ubx, lbg, ubg, lam_x0, lam_a0 = self._prepare(self.memory, sample)
        action, lo, hi = Action(int(action_[0, 0])), float(lo_[0, 0]), float(hi_[0, 0])
        w = w0.ravel().copy()
        lam_x, lam_a = np.zeros(self.n_w), np.zeros(self.n_g)
        iterations, capped, ok = 0, False, True
        status = {Action.RECOVER: "recovery", Action.INVALID: "non-finite measurement"}.get(action, "success")
        if action is Action.SOLVE:
            bounds = dict(lbx=lbx.ravel().copy(), ubx=ubx.ravel().copy(), lbg=lbg.ravel().copy(),
                          ubg=ubg.ravel().copy())
            p0 = p0.ravel().copy()
            warm = bool(self.memory[1])
            if warm:
                lam_x, lam_a = lam_x0.ravel().copy(), lam_a0.ravel().copy()
            for _ in range(cfg.iterations):
                w_new, lam, it, cap, why = self._iterate(np.concatenate([p0, w]), w, bounds,
                                                         (lam_x, lam_a) if warm else None,
                                                         cfg.max_qp_iterations - iterations)
                iterations += it
                capped = capped or cap
                if w_new is None:
                    ok, status = False, why
                    break
                w, (lam_x, lam_a), warm = w_new, lam, True
        elapsed = (time.perf_counter() - start) * 1e3
        if ok and cfg.max_solve_time is not None and elapsed > cfg.max_solve_time * 1e3:
            ok, status = False, f"slow: {elapsed:.3g} ms > max_solve_time"
        torque_, memory = self._finish(self.memory, sample, float(action), lo, hi, float(ok), w, lam_x, lam_a)
        self.memory = memory.ravel().copy()
        torque = float(torque_[0, 0])
        success = ok and action is not Action.INVALID
        if not success:
            self.failures.append((t, status, (V_x, Omega)))
        self.records.append(SolveRecord(t, elapsed, iterations, status, success, torque, capped))
        return torque

    def _iterate(self, p: np.ndarray, w: np.ndarray, bounds: dict[str, np.ndarray],
                 lam: tuple[np.ndarray, np.ndarray] | None, budget: int
                 ) -> tuple[np.ndarray | None, tuple[np.ndarray, np.ndarray], int, bool, str]:
        """One real-time iteration: the QP from the warm start, and by the retry solver if that fails.

        qrqp stalls when the active set has moved (20 to 40 iterations from
        a cold start); the retry (:attr:`MPCConfig.cold_solver`) solves
        without the warm start. The attempts share ``budget`` QP iterations,
        the warm start at most ``max_warm_iterations``. Returns the new
        iterate (None on failure), its multipliers, the QP iterations,
        whether a solve was cut by the budget, and the status.
        """
        cfg = self.config
        iterations, capped, status = 0, False, "failed"
        warm_first = lam is not None and cfg.qp_solver != IPM
        for warm in (True, False) if warm_first else (False,):
            if budget - iterations <= 0:
                return None, (w, w), iterations, True, "Maximum number of iterations reached"
            limit = min(budget, cfg.max_warm_iterations) if warm else budget - iterations
            try:
                sol, stats = self._qp(cfg.qp_solver if warm else cfg.cold_solver, x0=w, p=p, max_iter=limit,
                                      lam=lam if warm else None, **bounds)
            except RuntimeError as exc:  # CasADi refuses the problem (ill-posed bounds, a NaN inside)
                text = str(exc).strip().splitlines()
                return None, (w, w), iterations, capped, f"exception: {text[-1] if text else type(exc).__name__}"
            iterations += stats.iterations
            status = stats.status
            capped = capped or stats.capped
            w_new = sol[0]
            if not np.all(np.isfinite(w_new)):
                status = "non-finite solution"
            elif not stats.success:
                pass
            elif (violation := float(self._violation(p, bounds["lbg"], bounds["ubg"], bounds["lbx"], bounds["ubx"],
                                                     w_new)[0][0, 0])) > QP_FEASIBILITY:
                status = f"infeasible answer: a constraint broken by {violation:.3g}"
            else:
                return w_new, (sol[1], sol[2]), iterations, capped, "success"
        return None, (w, w), iterations, capped, status


@dataclass(frozen=True)
class QPStats:
    """How one QP solve went."""

    iterations: int
    success: bool
    capped: bool
    status: str


class _ConicQP:
    """The QP of one real-time iteration: data from :attr:`TractionMPC.qp_data`, solved by qrqp (or another
    conic) or :attr:`TractionMPC.ipm`, exactly as the compiled step does."""

    def __init__(self, mpc: TractionMPC) -> None:
        self._data = mpc.qp_data
        self._mpc = mpc
        self._capped: dict[int, ca.Function] = {}

    def __call__(self, solver: str, *, x0: np.ndarray, p: np.ndarray, lbx: np.ndarray, ubx: np.ndarray,
                 lbg: np.ndarray, ubg: np.ndarray, lam: tuple[np.ndarray, np.ndarray] | None, max_iter: int
                 ) -> tuple[tuple[np.ndarray, np.ndarray, np.ndarray], QPStats]:
        """``(x, lam_x, lam_a)`` and the statistics of the QP at ``p`` solved by ``solver`` from ``x0`` (and ``lam``)."""
        h, g, a, lba, uba = self._data(p, lbg, ubg)
        if solver == IPM:
            assert self._mpc.ipm is not None
            r = self._mpc.ipm.solve(h=h, g=g.full().ravel(), a=a, lba=lba.full().ravel(), uba=uba.full().ravel(),
                                    lbx=lbx, ubx=ubx, x0=x0, max_iter=max_iter)
            status = "success" if r["success"] else (f"interior point not converged in {r['iterations']} "
                                                     f"iterations (residual {r['residual']:.3g})")
            return ((r["x"], r["lam_x"], r["lam_a"]),
                    QPStats(r["iterations"], r["success"], not r["success"] and r["iterations"] >= max_iter, status))
        args = {"h": h, "g": g, "a": a, "lba": lba, "uba": uba, "lbx": lbx, "ubx": ubx, "x0": x0}
        if lam is not None:
            args.update(lam_x0=lam[0], lam_a0=lam[1])
        conic = self._solver(max_iter)
        sol = conic(**args)
        stats = conic.stats()
        status = str(stats.get("return_status", "failed"))
        capped = stats.get("unified_return_status") == "SOLVER_RET_LIMITED" \
            or status == "Maximum number of iterations reached"
        out = tuple(np.asarray(sol[k], dtype=float).ravel() for k in ("x", "lam_x", "lam_a"))
        return out, QPStats(int(stats.get("iter_count", 0)), bool(stats.get("success", False)), capped,  # type: ignore[return-value]
                             status)

    def _solver(self, max_iter: int) -> ca.Function:
        """The conic solver allowed ``max_iter`` iterations (qrqp; another plugin keeps its own limits)."""
        cfg = self._mpc.config
        conic = self._mpc.conic
        assert conic is not None
        if cfg.qp_solver != "qrqp" or max_iter == cfg.max_qp_iterations:
            return conic
        if max_iter not in self._capped:
            self._capped[max_iter] = qrqp(f"mpc_qp_{max_iter}", conic, max_iter)
        return self._capped[max_iter]


def qrqp(name: str, structure: ca.Function | dict[str, ca.Sparsity], max_iter: int) -> ca.Function:
    """qrqp, silent, allowed ``max_iter`` iterations, for the QP structure of ``structure`` (a conic or its sparsities)."""
    if isinstance(structure, ca.Function):
        structure = {"h": structure.sparsity_in("h"), "a": structure.sparsity_in("a")}
    return ca.conic(name, "qrqp", structure, {"error_on_fail": False, "print_iter": False, "print_header": False,
                                              "print_info": False, "max_iter": max_iter})


def _shift(v: ca.SX, stride: int = 1) -> ca.SX:
    """``v`` (stages of ``stride`` elements) one stage on, its last stage held."""
    return v if v.numel() == stride else ca.vertcat(v[stride:], v[-stride:])


def _all_finite(v: Any) -> Any:
    """1 where every element of ``v`` is finite (NaN and inf compare false), symbolically."""
    flags = ca.fabs(v) < ca.inf
    return ca.sum1(ca.vec(flags)) == v.numel()
