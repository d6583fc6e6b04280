"""TractionMPC's problem for acados, built from the project's own CasADi expressions, and a law that runs it.

The optimal control problem is the one :class:`mpc.traction.TractionMPC`
builds for its QP, written in acados's terms:

- state ``x = [V_x, Omega, T_last]`` (the last torque rides along so that the
  rate term ``(U_k - U_{k-1})/T_ref`` is a stage cost), control ``u = T``,
  parameters ``p = [N, mu_s, mu_k, demand, T_ref]``;
- dynamics: the implicit model ``xdot[:2] - ode(x[:2], u, N, M) = 0`` and
  ``x[2] - u = 0`` (the smooth quarter car's own ``ode``), integrated by IRK
  with one Gauss-Radau IIA stage, which is implicit Euler: with one stage the
  stage state is the end state, ``x_{k+1} = x_k + dt*f(x_{k+1}, u_k)``, the
  defect TractionMPC linearises (checked against the same step solved as its
  rollout solves it by :func:`check_integrator`); or that step itself as
  ``DISCRETE`` dynamics;
- cost (nonlinear least squares, linear residuals, so Gauss-Newton is exact):
  ``w_t*((u - demand)/T_ref)^2 + w_r*((u - T_last)/T_ref)^2 +
  1e-3*w_s*(v_s(x)/v_band)^2`` on every stage and the slip term on the end
  state; acados scales stage costs (and their slack penalties) by the step
  ``dt`` and not the terminal one, which is compensated (the objective is
  exactly twice TractionMPC's);
- the soft slip rows ``|v_s(x_k)| <= v_band`` with the quadratic penalty
  ``w_s*(E/v_traction_threshold)^2`` on their slack, as TractionMPC's ``E``;
- the torque bounds ``lo <= u <= hi`` (``TractionMPC.torque_bounds``) as
  bounds on ``u``, set at every stage each sample (as affine ``h`` rows with a
  parameter and a 1e9 open side they stalled HPIPM and the SQP); with a rate
  limit, ``|u - T_last| <= rate*dt`` as an ``h`` row.

The law wraps the solver as TractionMPC wraps its QP: the same bounds, the
same recovery move of a slipping tire, the same fallback to the shifted plan
on a failed solve.
"""

from __future__ import annotations

import ctypes
import hashlib
import math
import os
from dataclasses import dataclass
from pathlib import Path

import casadi as ca
import numpy as np

from mpc.traction import TractionMPC
from tiremodel.fastcall import BufferedFunction

__all__ = ["AcadosConfig", "AcadosLaw", "CONFIGS", "build_ocp_solver", "check_integrator"]


@dataclass(frozen=True)
class AcadosConfig:
    """One acados configuration: the NLP scheme and the QP solver."""

    name: str
    qp_solver: str
    cond_N: int | None = None      # partial condensing's horizon (None: acados's default, the full horizon)
    hpipm_mode: str = "BALANCE"
    nlp_solver: str = "SQP_RTI"
    max_iter: int = 1              # SQP iterations (SQP only)
    tol: float | None = None       # SQP and QP tolerances (None: acados's defaults)
    qp_iter_max: int = 50
    warm_start: int = 1
    newton_iter: int = 3           # the IRK's Newton iterations per step (acados's default)
    discrete: bool = False         # the implicit Euler step as DISCRETE dynamics (CasADi's fast_newton) instead of IRK
    rollout: bool = False          # start each RTI from TractionMPC's rollout of the shifted torques (its scheme)


CONFIGS = (
    AcadosConfig("rti_fc_hpipm", "FULL_CONDENSING_HPIPM", discrete=True),
    AcadosConfig("rti_fc_hpipm_speed", "FULL_CONDENSING_HPIPM", hpipm_mode="SPEED", discrete=True),
    AcadosConfig("rti_pc_hpipm", "PARTIAL_CONDENSING_HPIPM", discrete=True),
    AcadosConfig("rti_fc_qpoases", "FULL_CONDENSING_QPOASES", discrete=True),
    AcadosConfig("rti_fc_hpipm_roll", "FULL_CONDENSING_HPIPM", discrete=True, rollout=True),
    AcadosConfig("rti_pc_hpipm_roll", "PARTIAL_CONDENSING_HPIPM", discrete=True, rollout=True),
    AcadosConfig("rti_fc_qpoases_roll", "FULL_CONDENSING_QPOASES", discrete=True, rollout=True),
    AcadosConfig("rti_fc_hpipm_speed_irk", "FULL_CONDENSING_HPIPM", hpipm_mode="SPEED"),
)
"""The configurations run: the QP solvers the wheel's libacados has (HPIPM and qpOASES; no DAQP, OSQP or
qpDUNES), on the implicit Euler step as DISCRETE dynamics; and acados's own IRK (one Gauss-Radau IIA stage,
3 or 10 Newton iterations) with its fastest QP."""


def implicit_euler_step(ctl: TractionMPC) -> ca.Function:
    """(X_next guess, X_prev, U, N, M) -> X_next: the implicit Euler step of ``ctl``'s model, solved as its
    rollout solves it (CasADi's ``fast_newton``, abstol 1e-12, at most 50 iterations)."""
    Xn, Xp, Un, Nn, Mn = (ca.SX.sym(n, k) for n, k in (("X_next", 2), ("X_prev", 2), ("U", 1), ("N", 1), ("M", 2)))
    residual = ca.Function("implicit_euler", [Xn, Xp, Un, Nn, Mn],
                           [Xn - Xp - ctl.config.sample_time * ctl.model.ode(Xn, Un, Nn, Mn)])
    return ca.rootfinder("implicit_euler_step", "fast_newton", residual,
                         {"error_on_fail": False, "abstol": 1e-12, "max_iter": 50})


def rollout_function(ctl: TractionMPC) -> ca.Function:
    """(x0, U, N, M) -> X (2 x H): the states of torques ``U`` from ``x0``, one implicit Euler step each."""
    step = implicit_euler_step(ctl)
    H = ctl.config.horizon
    x0, U, N, M = ca.MX.sym("x0", 2), ca.MX.sym("U", H), ca.MX.sym("N"), ca.MX.sym("M", 2)
    last, states = x0, []
    for k in range(H):
        last = step(last, last, U[k], N, M)
        states.append(last)
    return ca.Function("rollout", [x0, U, N, M], [ca.horzcat(*states)])


def _problem(ctl: TractionMPC, discrete: bool = False):
    """The acados model, cost and constraint expressions of ``ctl``'s problem.

    With ``discrete`` the dynamics are the implicit Euler step itself, solved
    by CasADi's ``fast_newton`` from the start of the step (the rollout's
    Newton, in the one rootfinder CasADi generates C for), for acados's
    ``DISCRETE`` dynamics; ``f_impl`` is then that explicit next state (MX).
    """
    cfg = ctl.config
    model = ctl.model
    sym = ca.MX.sym if discrete else ca.SX.sym
    x, xdot, u, p = sym("x", 3), sym("xdot", 3), sym("u", 1), sym("p", 5)
    N, M, demand, T_ref = p[0], p[1:3], p[3], p[4]
    if discrete:
        dyn = ca.vertcat(implicit_euler_step(ctl)(x[:2], x[:2], u, N, M), u)
    else:
        dyn = ca.vertcat(xdot[:2] - model.ode(x[:2], u, N, M), x[2] - u)
    v_s = model.slip_velocity(x[:2])
    y = ca.vertcat((u - demand) / T_ref, (u - x[2]) / T_ref, v_s / ctl.v_band)
    h = [v_s]
    lh, uh = [-ctl.v_band], [ctl.v_band]
    if cfg.torque_rate_limit:
        rate = cfg.torque_rate_limit * cfg.sample_time
        h.append(u - x[2])
        lh.append(-rate)
        uh.append(rate)
    return x, xdot, u, p, dyn, y, v_s, ca.vertcat(*h), np.array(lh), np.array(uh)


def build_ocp_solver(ctl: TractionMPC, config: AcadosConfig, build_root: Path, verbose: bool = False,
                     salt: str = ""):
    """Generate, compile and load acados's solver of ``ctl``'s problem; cached by a hash of the problem and ``salt``.

    A solver object serves one closed-loop run: reused for a second run (even
    after ``reset()``), or created twice from one library, it gave wrong
    torques (ice_onto_dry after launch_snow, the same problem: no
    acceleration at all). ``salt`` (the scenario and the repeat) gives each
    run its own library.
    """
    from acados_template import AcadosModel, AcadosOcp, AcadosOcpSolver

    cfg = ctl.config
    x, xdot, u, p, f_impl, y, v_s, h, lh, uh = _problem(ctl, config.discrete)
    H, dt = cfg.horizon, cfg.sample_time
    v_tt = ctl.tire.params.v_traction_threshold
    # acados's 0.5*||y||_W^2 and 0.5*Z*s^2, scaled by dt on the stages (not at the end): 2/dt for
    # exactly twice TractionMPC's objective, so that acados's absolute tolerances see its magnitudes
    W = 2.0 / dt * np.diag([cfg.weight_tracking, cfg.weight_rate, 1e-3 * cfg.weight_slip])
    Z = 2.0 / dt * cfg.weight_slip / v_tt**2
    key = hashlib.sha256(repr((str(f_impl), str(y), str(h), lh.tolist(), uh.tolist(), W.tolist(), Z, H, dt,
                               config, salt)).encode()).hexdigest()[:12]
    name = f"tm_{key}"
    if name in _LOADED:  # one solver object per library: a second one created from the same .so corrupts the first
        return _LOADED[name]
    folder = build_root / name
    json_file = folder / f"{name}.json"

    model = AcadosModel()
    model.name = name
    model.x, model.u, model.p = x, u, p
    if config.discrete:
        model.disc_dyn_expr = f_impl
    else:
        model.xdot = xdot
        model.f_impl_expr = f_impl
    model.cost_y_expr = y
    model.cost_y_expr_e = v_s / ctl.v_band
    model.con_h_expr = h
    model.con_h_expr_e = v_s

    ocp = AcadosOcp()
    ocp.model = model
    ocp.dims.N = H
    ocp.parameter_values = np.array([1.0, 1.0, 1.0, 0.0, 1.0])
    ocp.cost.cost_type = "NONLINEAR_LS"
    ocp.cost.cost_type_e = "NONLINEAR_LS"
    ocp.cost.W = W
    ocp.cost.W_e = dt * W[2:, 2:]
    ocp.cost.yref = np.zeros(3)
    ocp.cost.yref_e = np.zeros(1)
    ocp.constraints.x0 = np.zeros(3)
    ocp.constraints.idxbu = np.array([0])
    ocp.constraints.lbu, ocp.constraints.ubu = np.array([-1.0]), np.array([1.0])
    ocp.constraints.lh, ocp.constraints.uh = lh, uh
    ocp.constraints.idxsh = np.array([0])
    ocp.constraints.lh_e, ocp.constraints.uh_e = np.array([-ctl.v_band]), np.array([ctl.v_band])
    ocp.constraints.idxsh_e = np.array([0])
    ocp.cost.Zl = ocp.cost.Zu = np.array([Z])
    ocp.cost.zl = ocp.cost.zu = np.zeros(1)
    ocp.cost.Zl_e = ocp.cost.Zu_e = np.array([dt * Z])
    ocp.cost.zl_e = ocp.cost.zu_e = np.zeros(1)

    so = ocp.solver_options
    so.tf = H * dt
    if config.discrete:
        so.integrator_type = "DISCRETE"
    else:
        so.integrator_type = "IRK"
        so.collocation_type = "GAUSS_RADAU_IIA"
        so.sim_method_num_stages = 1
        so.sim_method_num_steps = 1
        so.sim_method_newton_iter = config.newton_iter
    so.hessian_approx = "GAUSS_NEWTON"
    so.nlp_solver_type = config.nlp_solver
    so.nlp_solver_max_iter = config.max_iter
    so.qp_solver = config.qp_solver
    if config.cond_N is not None:
        so.qp_solver_cond_N = config.cond_N
    so.hpipm_mode = config.hpipm_mode
    so.qp_solver_iter_max = config.qp_iter_max
    so.qp_solver_warm_start = config.warm_start
    so.print_level = 0
    if config.tol is not None:
        so.nlp_solver_tol_stat = so.nlp_solver_tol_eq = so.nlp_solver_tol_ineq = so.nlp_solver_tol_comp = config.tol
        so.qp_solver_tol_stat = so.qp_solver_tol_eq = so.qp_solver_tol_ineq = so.qp_solver_tol_comp = config.tol
    ocp.code_export_directory = str(folder / "c_generated_code")

    library = folder / "c_generated_code" / f"libacados_ocp_solver_{name}.so"
    cwd = os.getcwd()
    folder.mkdir(parents=True, exist_ok=True)
    os.chdir(folder)  # acados_template writes some files into the working directory
    try:
        fresh = not library.exists()
        solver = AcadosOcpSolver(ocp, json_file=str(json_file), build=fresh, generate=fresh, verbose=verbose)
    finally:
        os.chdir(cwd)
    _LOADED[name] = solver
    return solver


_LOADED: dict[str, object] = {}


_GLUE = r"""
/* One acados RTI sample: the iterate's warm start, the parameters and bounds of every stage, the solve, the
   torques; the calls acados's Python interface would make one by one, made here in one C call. */
typedef int (*update_t)(void *, int, double *, int);
typedef int (*solve_t)(void *);
typedef int (*set_t)(void *, void *, void *, int, const char *, void *);
typedef void (*io_t)(void *, void *, void *, int, const char *, void *);

/* mode 0: cold (x = x0 and u = x0[2] at every stage); 1: the previous iterate shifted one stage;
   2: the given states X (2 x H, column-major) and torques U (H), x_0 = x0 */
int tm_acados_step(void **h, int H, int np, double *p, double lo, double hi, double *x0, int mode,
                   const double *X, const double *U, double *U_out) {
    void *capsule = h[0], *cfg = h[1], *dims = h[2], *in = h[3], *out = h[4];
    update_t update = (update_t) h[5];
    solve_t solve = (solve_t) h[6];
    set_t set = (set_t) h[7];
    io_t get = (io_t) h[8], put = (io_t) h[9];
    double x[3], u[1];
    int k, status;
    if (mode == 1) {
        for (k = 0; k < H; k++) { get(cfg, dims, out, k + 1, "x", x); put(cfg, dims, out, k, "x", x); }
        for (k = 0; k < H - 1; k++) { get(cfg, dims, out, k + 1, "u", u); put(cfg, dims, out, k, "u", u); }
    } else if (mode == 2) {
        put(cfg, dims, out, 0, "x", x0);
        for (k = 0; k < H; k++) {
            u[0] = U[k];
            put(cfg, dims, out, k, "u", u);
            x[0] = X[2 * k]; x[1] = X[2 * k + 1]; x[2] = U[k];
            put(cfg, dims, out, k + 1, "x", x);
        }
    } else {
        u[0] = x0[2];
        for (k = 0; k <= H; k++) put(cfg, dims, out, k, "x", x0);
        for (k = 0; k < H; k++) put(cfg, dims, out, k, "u", u);
    }
    for (k = 0; k <= H; k++) update(capsule, k, p, np);
    for (k = 0; k < H; k++) { set(cfg, dims, in, k, "lbu", &lo); set(cfg, dims, in, k, "ubu", &hi); }
    set(cfg, dims, in, 0, "lbx", x0);
    set(cfg, dims, in, 0, "ubx", x0);
    status = solve(capsule);
    for (k = 0; k < H; k++) { get(cfg, dims, out, k, "u", u); U_out[k] = u[0]; }
    return status;
}
"""


class _Glue:
    """:data:`_GLUE` compiled (tiremodel.compiler's cache) and bound to one solver's handles."""

    def __init__(self, solver) -> None:
        from tiremodel.compiler import compile_source

        self.lib = ctypes.CDLL(str(compile_source("tm_acados_glue", _GLUE).path))
        self.step = self.lib.tm_acados_step
        vp, ci, cd = ctypes.c_void_p, ctypes.c_int, ctypes.c_double
        self.step.argtypes = [vp, ci, ci, vp, cd, cd, vp, ci, vp, vp, vp]
        self.step.restype = ci
        lib, name = solver.shared_lib, solver.model_name

        def address(f) -> int:
            return ctypes.cast(f, ctypes.c_void_p).value

        self.handles = (ctypes.c_void_p * 10)(
            solver.capsule, solver.nlp_config, solver.nlp_dims, solver.nlp_in, solver.nlp_out,
            address(getattr(lib, f"{name}_acados_update_params")), address(getattr(lib, f"{name}_acados_solve")),
            address(lib.ocp_nlp_constraints_model_set), address(lib.ocp_nlp_out_get), address(lib.ocp_nlp_out_set))


class AcadosLaw:
    """acados's RTI as a control law with TractionMPC's signature, around TractionMPC's bounds and recovery.

    Per sample: the torque bounds and ``T_ref`` from the controller's own
    CasADi functions (through their buffers), the recovery move of a slipping
    tire as TractionMPC makes it, then one C call (:data:`_GLUE`) that warm
    starts the iterate, sets every stage's parameters and bounds, solves and
    returns the torques. A failed solve falls back to the shifted plan.

    Parameters
    ----------
    ctl : TractionMPC
        The scenario's controller: its problem is the one solved.
    solver : acados_template.AcadosOcpSolver
    rollout : bool
        Warm start from TractionMPC's rollout of the shifted torques (clipped
        to the bounds) from the measured state, as TractionMPC linearises: a
        consistent trajectory, no shooting gaps. False: acados's previous
        iterate shifted one stage.
    """

    def __init__(self, ctl: TractionMPC, solver, rollout: bool = False) -> None:
        self.ctl = ctl
        self.solver = solver
        self.glue = _Glue(solver)
        self.rollout = BufferedFunction(rollout_function(ctl)) if rollout else None
        self.bounds = BufferedFunction(ctl.bounds)
        self.mu = BufferedFunction(ctl.tire.friction_coefficients)
        H = ctl.config.horizon
        self.H = H
        self._p = np.zeros(5)
        self._x0 = np.zeros(3)
        self._X = np.zeros(2 * H)
        self._U = np.zeros(H)
        self._U_out = np.zeros(H)
        self._plan = np.zeros(H)  # the torques of the last successful solve
        self._ptrs = [a.ctypes.data for a in (self._p, self._x0, self._X, self._U, self._U_out)]
        self._T_prev = 0.0
        self._have_plan = False
        self.records: list[tuple[float, str, float]] = []  # t, status, torque
        self.failures: list[tuple[float, str, tuple[float, float]]] = []

    def __call__(self, t: float, *, V_x: float, Omega: float, demand: float, N: float,
                 M: tuple[float, float] = (0.0, 0.0), slipping: bool = False) -> float:
        ctl = self.ctl
        if not all(math.isfinite(v) for v in (V_x, Omega, demand, N, *M)):
            return self._fail(t, "non-finite measurement", V_x, Omega, 0.0, 0.0)
        lo_, hi_ = self.bounds(V_x, demand, N, M)
        lo, hi = float(lo_[0, 0]), float(hi_[0, 0])
        if slipping and abs(float(ctl.tire.slip(V_x, Omega)[1])) > ctl.tire.params.v_traction_threshold:
            T_rec = ctl.recovery_torque(V_x, Omega, N, M)
            if math.isfinite(T_rec):
                torque = min(max(T_rec, lo), hi)
                self._T_prev = torque
                self.records.append((t, "recovery", torque))
                return torque
        mu_s = float(self.mu(0.0, M)[0][0, 0])
        p = ctl.tire.params
        T_ref = max(mu_s * max(N, p.F_vertical_threshold) * p.tire_radius, 1.0)
        self._p[:] = (N, M[0], M[1], demand, T_ref)
        T_prev = min(max(self._T_prev, lo), hi)
        self._x0[:] = (V_x, Omega, T_prev)
        mode = 1 if self._have_plan else 0
        if self.rollout is not None and self._have_plan:
            self._U[:-1], self._U[-1] = self._plan[1:], self._plan[-1]
            np.clip(self._U, lo, hi, out=self._U)
            X = self.rollout(self._x0[:2], self._U, N, M)[0]
            if np.all(np.isfinite(X)):
                self._X[:] = X.ravel(order="F")
                mode = 2
        pp, px0, pX, pU, pout = self._ptrs
        status = self.glue.step(self.glue.handles, self.H, 5, pp, lo, hi, px0, mode, pX, pU, pout)
        torque = float(self._U_out[0])
        if status not in (0, 2) or not math.isfinite(torque):
            return self._fail(t, f"acados status {status}", V_x, Omega, lo, hi)
        self._have_plan = True
        self._plan[:] = self._U_out
        torque = min(max(torque, lo), hi)
        self._T_prev = torque
        self.records.append((t, "success", torque))
        return torque

    def _fail(self, t: float, status: str, V_x: float, Omega: float, lo: float, hi: float) -> float:
        self.failures.append((t, status, (V_x, Omega)))
        torque = min(max(0.0, lo), hi)
        if self._have_plan and math.isfinite(self._plan[1]):  # the shifted plan: the previous second torque
            torque = min(max(float(self._plan[1]), lo), hi)
            self._plan[:-1] = self._plan[1:].copy()
        self._T_prev = torque
        self.records.append((t, status, torque))
        return torque


def check_integrator(ctl: TractionMPC, solver_dir: Path, samples: int = 100, seed: int = 0,
                     slipping: bool = False) -> dict[str, float]:
    """acados's IRK (1 stage Gauss-Radau IIA, 20 Newton iterations) step against TractionMPC's implicit Euler.

    One step from random states and torques, acados's AcadosSimSolver on the
    model of :func:`build_ocp_solver` against one step of the rollout
    (:func:`implicit_euler_step`, CasADi's ``fast_newton`` to 1e-12). States in traction (|v_s| within
    the slip band, torque within ``torque_bounds``), or with ``slipping``
    from 2 to 40 cm/s of slip and any torque up to 2000 N*m. Returns the
    largest relative difference where both converged (implicit-Euler residual
    under 1e-8), and how many samples each converged on.
    """
    from acados_template import AcadosModel, AcadosSim, AcadosSimSolver

    x, xdot, u, p, f_impl, *_ = _problem(ctl)
    model = AcadosModel()
    model.name = "tm_sim_" + hashlib.sha256(str(f_impl).encode()).hexdigest()[:10]
    model.x, model.xdot, model.u, model.p, model.f_impl_expr = x, xdot, u, p, f_impl
    sim = AcadosSim()
    sim.model = model
    sim.parameter_values = np.zeros(5)
    dt = ctl.config.sample_time
    sim.solver_options.T = dt
    sim.solver_options.integrator_type = "IRK"
    sim.solver_options.collocation_type = "GAUSS_RADAU_IIA"
    sim.solver_options.num_stages = 1
    sim.solver_options.num_steps = 1
    sim.solver_options.newton_iter = 20
    folder = solver_dir / model.name
    sim.code_export_directory = str(folder / "c_generated_code")
    cwd = os.getcwd()
    folder.mkdir(parents=True, exist_ok=True)
    os.chdir(folder)
    try:
        sim_solver = AcadosSimSolver(sim, json_file=f"{model.name}.json", verbose=False)
    finally:
        os.chdir(cwd)
    rng = np.random.default_rng(seed)
    step = implicit_euler_step(ctl)
    r = ctl.tire.params.tire_radius
    N = ctl.vehicle.default_normal_force
    worst, both, ours_ok, acados_ok = 0.0, 0, 0, 0

    def residual(x_next, x_prev, T, M):
        return float(np.max(np.abs(x_next - x_prev - dt * np.asarray(ctl.model.ode(x_next, T, N, M)).ravel())))

    for _ in range(samples):
        V = rng.uniform(1.0, 30.0)
        mu = rng.uniform(0.1, 1.0)
        M = [mu, 0.8 * mu]
        if slipping:
            v_s = rng.choice([-1.0, 1.0]) * rng.uniform(0.02, 0.4)
            T = rng.uniform(-2000.0, 2000.0)
        else:
            v_s = rng.uniform(-ctl.v_band, ctl.v_band)
            lo, hi = ctl.torque_bounds(V, -1e5 if rng.random() < 0.5 else 1e5, N, tuple(M))
            T = rng.uniform(lo, hi)
        x_prev = np.array([V, (V + v_s) / r])
        sim_solver.set("x", np.r_[x_prev, 0.0])
        sim_solver.set("xdot", np.zeros(3))  # Newton from the start of the step, as the rollout's
        sim_solver.set("u", np.array([T]))
        sim_solver.set("p", np.array([N, M[0], M[1], 0.0, 1.0]))
        sim_solver.solve()
        x_next = np.asarray(sim_solver.get("x"))
        ref = np.asarray(step(x_prev, x_prev, T, N, M)).ravel()
        ok_ref = residual(ref, x_prev, T, M) < 1e-8
        ok_acados = residual(x_next[:2], x_prev, T, M) < 1e-8 and abs(x_next[2] - T) <= 1e-9 * max(1.0, abs(T))
        ours_ok += ok_ref
        acados_ok += ok_acados
        if ok_ref and ok_acados:
            both += 1
            worst = max(worst, float(np.max(np.abs(x_next[:2] - ref) / np.maximum(1.0, np.abs(ref)))))
    return {"samples": samples, "casadi_fast_newton_converged": ours_ok, "acados_irk_converged": acados_ok,
            "both": both, "max_rel_diff": worst}
