"""Offline optimal braking: the minimum stopping distance or time of the smooth quarter car.

A scenario with an ``[optimal_control]`` section describes the problem:

=====================  ==========================================================  =================
key                    meaning                                                     default
=====================  ==========================================================  =================
``objective``          ``"min_stopping_distance"`` or ``"min_stopping_time"``      min distance
``max_brake_torque``   largest brake torque |T| [N*m], > 0                         required
``max_torque_rate``    largest |dT/dt| [N*m/s], > 0; the brake starts released     none
``intervals``          collocation intervals of the first grid, 4 to 2000          40
``smoothing_rise``     rise width of the smooth friction law [m/s]                 0.1 v_tol
``smoothing_decay``    decay width of the smooth friction law [m/s]                0.2 v_tol
``refine_tolerance``   target relative change of the objective between grids       0.001
``traction_margin``    largest share of the static limit mu_s*N the plan may ask   0.995
                       of the rolling tire, in (0.5, 1]
=====================  ==========================================================  =================

(v_tol is the tire's ``v_traction_threshold``.) The initial speed comes from
``[initial]`` (the wheel rolls, Omega = V_x/r, unless ``wheel_speed`` is
given); the road friction, the normal force and the hub resistance (rolling
resistance, drag and grade, when the scenario enables them) are the scenario's,
with profiles over time or distance entering the equations symbolically.

Model. The smooth quarter car of :mod:`mpc.smooth` (rigid tire: compliance and
tread inertia are left out, as in the MPC), driven by a brake torque
-max_brake_torque <= T <= 0 that never spins the wheel backwards (Omega >= 0).
The run ends when the hub stops, V_x(t_f) = 0, at a free final time t_f.

Transcription. Radau IIA collocation of degree 3, stiffly accurate and
L-stable: the wheel-slip mode, with a time constant of microseconds at the
default widths, settles onto its quasi-steady value at every collocation point
whatever the step. The grid is uniform in time within each phase: the stop is
split at the breakpoints of the road's profiles over distance that it passes,
so that a step of the road falls between intervals. The states are the
distance x, V_x and the slip velocity v_s (scaled by v_tol, the friction law's
own scale); the wheel speed is recovered from the model's ``slip_velocity``
(affine in Omega), dv_s/dt is that function's derivative along the model's
ODE, and the torque at each point is the one the axle's collocation equation
asks for (the ODE is affine in T), so no equation is written here. The slip is
kept on the rising branch of the force-slip curve, |v_s| at most 2 % past its
peak: the falling branch carries less force at more slip and is never part of
an optimal stop, while the implicit scheme would admit spurious equilibria on
it and the flat kinetic law stationary points beyond. At the very last point
(V_x = 0) the wheel may creep backwards by a few rise widths: the smooth law
carries no force at v_s = 0, so that is how it ends the deceleration or holds
the car on a grade.

Followable by the hybrid tire. The optimum of the smooth law sits at the peak
of its force-slip curve, 99.8 to 99.9 % of F_s = mu_s*N: a torque within a hair
of the one at which the hybrid tire, which sticks until the force it must carry
exceeds F_s, breaks away (without the constraint below, the dry plan's torque
came within 1 N*m of it, and played open loop it slipped at t = 0 and slid on
the kinetic coefficient). So the plan is kept inside a traction margin, as the MPC is: at
every collocation point the road force that the planned torque asks of a
rolling tire, the quarter car's own ``traction_force_required``, is at most
``traction_margin`` times the static limit F_s. That is the hybrid model's
breakaway guard with a margin, so the plan played on the hybrid plant
(:meth:`BrakingProblem.replay`) stays in traction, and it costs a stop about
1/traction_margin - 1 (0.5 % at the default) longer than the ideal.

IPOPT solves the NLP (``print_level`` 0; the status is read from
``solver.stats()``, and a status other than success or acceptable raises
:class:`~tiremodel.errors.SolverError`); the grid is then doubled, warm-started
from the coarse solution, until the objective changes by less than
``refine_tolerance``, and the last relative change is the summary's
``discretisation_error_estimate`` (a bound on the coarse grid's error,
conservative for the fine one). A warm start that fails is retried once from
the initial guess, a stop at the road's static limit.

The result holds the trajectory at the collocation points, evaluated through
the same CasADi functions (``smooth_force``, ``slip``, ``friction_coefficients``,
``rolling_resistance``), and the summary of ``TRAJ.summary.json``. Its two
references are v0^2/(2*mu_s*g) (ideal) and v0^2/(2*mu_k*g) (locked wheel) for
the coefficients at the start (x = 0, t = 0; for a table, mu_k at the locked
wheel's slip), whatever the road does further on.

Limits. Profiles over time (a normal force, or friction given over t) enter
the equations at the collocation points' times, with no phase boundary at
their breakpoints: a step there falls inside an interval and is resolved only
as the grid is refined. A road breakpoint within 3 % of the stop is left
inside the last phase for the same reason.
"""

from __future__ import annotations

import dataclasses
import math
import time
from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Any

import casadi as ca
import numpy as np

from tiremodel import GRAVITY, Tire
from tiremodel.errors import ParameterError, ScenarioError, SolverError
from tiremodel.profiles import Basis, Profile, ProfileInterpolation
from tiremodel.results import EXTRA_COLUMNS, RESULT_COLUMNS, SimulationResult
from tiremodel.runner import simulate
from tiremodel.scenario import Scenario, read_section

from .sections import OPTIMAL_CONTROL_KEYS
from .smooth import SmoothingWidths, SmoothQuarterCar

__all__ = ["OBJECTIVES", "OPTIMAL_CONTROL_KEYS", "BrakingConfig", "BrakingProblem", "BrakingSolution",
           "solve_scenario"]

OBJECTIVES = ("min_stopping_distance", "min_stopping_time")



DEGREE = 3
"""Radau collocation points per interval."""

MAX_REFINEMENTS = 3
"""Grid doublings at most after the first solve."""

IPOPT_OPTIONS: dict[str, Any] = {"print_level": 0, "sb": "yes", "tol": 1e-8, "max_iter": 500, "mu_init": 1e-4,
                                 "bound_push": 1e-6, "bound_frac": 1e-6}
"""IPOPT's options for every grid."""

ACCEPTED_STATUS = ("Solve_Succeeded", "Solved_To_Acceptable_Level")

SIGNALS = tuple("slip_region" if c == "mode" else c for c in RESULT_COLUMNS) + tuple(
    c for c in EXTRA_COLUMNS if c != "brake")
"""The columns of TRAJ.csv: those of ``simulate``, but ``slip_region`` (0 while |v_s| <= v_traction_threshold,
else the sign of v_s) for ``mode``, the hybrid tire's state, which the smooth model has not; no brake state."""


@dataclass(frozen=True)
class BrakingConfig:
    """The checked ``[optimal_control]`` section, SI units."""

    objective: str = "min_stopping_distance"
    max_brake_torque: float = 1.0
    max_torque_rate: float | None = None
    intervals: int = 40
    widths: SmoothingWidths = field(default_factory=SmoothingWidths)
    refine_tolerance: float = 1e-3
    traction_margin: float = 0.995

    def __post_init__(self) -> None:
        if self.objective not in OBJECTIVES:
            raise ParameterError("objective", self.objective, "must be \"" + "\" or \"".join(OBJECTIVES) + "\"")
        if not (math.isfinite(self.max_brake_torque) and self.max_brake_torque > 0):
            raise ParameterError("max_brake_torque", self.max_brake_torque, "must be > 0 [N*m]")
        if self.max_torque_rate is not None and not (math.isfinite(self.max_torque_rate) and self.max_torque_rate > 0):
            raise ParameterError("max_torque_rate", self.max_torque_rate, "must be > 0 [N*m/s]")
        if isinstance(self.intervals, bool) or not (isinstance(self.intervals, int) and 4 <= self.intervals <= 2000):
            raise ParameterError("intervals", self.intervals, "must be a whole number from 4 to 2000")
        if not (0 < self.refine_tolerance < 0.1):
            raise ParameterError("refine_tolerance", self.refine_tolerance, "must be in (0, 0.1)")
        if not (0.5 < self.traction_margin <= 1):
            raise ParameterError("traction_margin", self.traction_margin, "must be in (0.5, 1]")

    @classmethod
    def from_scenario(cls, scn: Scenario) -> BrakingConfig:
        """Read ``[optimal_control]``; every error is a ScenarioError naming ``optimal_control.KEY``."""
        raw = scn.optimal_control
        if not raw:
            raise ScenarioError("optimal_control: the [optimal_control] section is missing", scn.file,
                                "optimal_control")
        if scn.vehicle is None:
            raise ScenarioError("optimal_control: optimal braking needs the quarter car ([vehicle]), not the test rig",
                                scn.file, "optimal_control")
        if not scn.initial.speed > 0:
            raise ScenarioError(f"initial.speed: {scn.initial.speed!r} m/s must be > 0 for a braking problem",
                                scn.file, "initial.speed")
        values = read_section(raw, "optimal_control", OPTIMAL_CONTROL_KEYS, scn.file)
        if "max_brake_torque" not in values:
            raise ScenarioError("optimal_control.max_brake_torque: is required (a torque, such as \"2000 N*m\")",
                                scn.file, "optimal_control.max_brake_torque")
        rise, decay = values.pop("smoothing_rise", None), values.pop("smoothing_decay", None)
        try:
            return cls(widths=SmoothingWidths.for_tire(scn.tire, rise, decay), **values)
        except ParameterError as exc:
            key = {"rise": "smoothing_rise", "decay": "smoothing_decay"}.get(exc.name, exc.name)
            raise ScenarioError(f"optimal_control.{key}: {exc.value!r} {exc.rule}", scn.file,
                                f"optimal_control.{key}") from None


@dataclass
class BrakingSolution:
    """An optimal braking trajectory and its figures.

    Attributes
    ----------
    signals : dict of str to numpy.ndarray
        ``t, x, V_x, Omega, S, F_x, F_rr, N, mu_s, mu_k, slip_region, T, v_s, F_s, F_k`` at
        the collocation points of the finest grid (SI units; ``slip_region`` 0 while
        |v_s| <= v_traction_threshold, else the sign of v_s).
    summary : dict
        ``objective, stopping_distance_m, stopping_time_s, status, solve_time_s,
        iterations, v0_m_s, mu_s, mu_k, ideal_distance_m, locked_wheel_distance_m,
        discretisation_error_estimate, traction_margin`` and the grids solved (``levels``).
    warm : dict
        The solution in normalised variables, to warm-start another problem.
    """

    signals: dict[str, np.ndarray]
    summary: dict[str, Any]
    warm: dict[str, Any]

    def result(self) -> SimulationResult:
        """The trajectory as a :class:`SimulationResult` (``write_csv`` writes TRAJ.csv)."""
        return SimulationResult(dict(self.signals), stats={"wall_time_s": self.summary["solve_time_s"]},
                                message=self.summary["status"], columns=SIGNALS)


class _Collocation:
    """The NLP on one grid, built once, solved from any initial guess.

    The stop is split into phases at the breakpoints of the road's profiles
    over distance that it passes (:meth:`BrakingProblem.phases`), each of free
    duration and ``intervals[p]`` collocation intervals, and each phase ends on
    its breakpoint: a step or kink of the road then falls between intervals,
    never inside one, where it would make the NLP nonsmooth. Within phase p
    the road is read at the distance clamped to the phase's stretch, so that
    each phase sees its own smooth piece of the profile.

    Decision variables, all normalised to order one: the states [x, V_x, v_s]
    at every collocation point (x by the ideal distance, V_x by v0, v_s by
    v_tol) and the phases' durations (by v0/(mu_s*g)). The slip velocity plays
    the control: the axle torque at each point is what the axle's collocation
    equation asks for (the model is affine in T, so it is solved for T exactly
    from two evaluations of the ODE), and the torque bounds and rate limit are
    constraints on it. This keeps the friction law's steep rise out of the
    equality constraints, and the optimum, the peak of the force-slip curve, is
    a smooth maximum in the slip.
    """

    def __init__(self, problem: BrakingProblem, intervals: tuple[int, ...], ends: tuple[float, ...]) -> None:
        pb = self.problem = problem
        cfg = pb.config
        self.intervals, self.ends = intervals, ends
        self.n = n = sum(intervals)
        self.tau_c = tau_c = np.array(ca.collocation_points(DEGREE, "radau"))
        self.npts = npts = n * DEGREE
        self.p0 = p0 = np.array([0.0, 1.0, pb.vs0 / pb.vs_ref])
        interval = _interval_function(pb, tau_c)
        P = ca.MX.sym("P", 3, npts)
        tfs = ca.MX.sym("tf", len(intervals))
        phase = [p for p, m in enumerate(intervals) for _ in range(m)]
        step = [k for m in intervals for k in range(m)]
        begins = ca.vertcat(0.0, ca.cumsum(tfs))
        H = ca.vertcat(*[tfs[p] / intervals[p] for p in phase]).T
        T0 = ca.vertcat(*[begins[p] + k * tfs[p] / intervals[p] for p, k in zip(phase, step)]).T
        edges = np.concatenate([[-np.inf], np.asarray(ends) / pb.x_ref, [np.inf]])
        lo_x = edges[phase]
        hi_x = edges[np.asarray(phase) + 1] - 1e-9  # the breakpoint itself belongs to the next piece
        starts = ca.horzcat(ca.DM(p0), P[:, DEGREE - 1:npts - 1:DEGREE])
        res, omega, torque, margins = interval.map(n)(starts, P, H, T0, ca.DM(lo_x).T, ca.DM(hi_x).T)
        times = ca.vec(ca.repmat(T0, DEGREE, 1) + ca.mtimes(ca.DM(tau_c), H))
        g: list[ca.MX] = []
        bounds: list[tuple[float, float]] = []

        def constrain(expr: ca.MX, lo: float, hi: float) -> None:
            g.append(ca.vec(expr))
            bounds.extend([(lo, hi)] * expr.numel())

        constrain(res, 0.0, 0.0)
        # the brake never spins the wheel backwards (but see the last point below)
        constrain(omega[:, :-1], 0.0, ca.inf)
        T = torque.T
        constrain(T, -1.0, 0.0)
        # the torque asks a rolling tire for at most traction_margin * F_s (followable by the hybrid tire)
        constrain(margins, 0.0, ca.inf)
        self.released = cfg.max_torque_rate is not None
        if cfg.max_torque_rate is not None:
            # from released (T = 0 at t = 0), |dT/dt| <= max_torque_rate between consecutive points
            rate = cfg.max_torque_rate * pb.t_ref / cfg.max_brake_torque * ca.diff(ca.vertcat(0.0, times))
            dT = ca.vertcat(T[0], ca.diff(T))
            constrain(dT - rate, -ca.inf, 0.0)
            constrain(dT + rate, 0.0, ca.inf)
        last = np.cumsum(intervals) * DEGREE - 1
        for k, x_k in enumerate(ends):  # each phase ends on its breakpoint
            constrain(P[0, int(last[k])] - x_k / pb.x_ref, 0.0, 0.0)
        # stopped: V_x(t_f) = 0. The smooth law carries no force at v_s = 0, so at the instant of stopping it
        # may hold the car (on a grade, or to end the deceleration) only with the wheel creeping backwards
        # at |v_s| of a few rise widths: the last point is left free of Omega >= 0.
        constrain(P[1, -1], 0.0, 0.0)
        w = ca.vertcat(ca.vec(P), tfs)
        objective = P[0, -1] if cfg.objective == "min_stopping_distance" else ca.sum1(tfs)
        opts: dict[str, Any] = {"print_time": False, "ipopt": dict(IPOPT_OPTIONS)}
        self.solver = ca.nlpsol(f"braking_{n}", "ipopt", {"x": w, "f": objective, "g": ca.vertcat(*g)}, opts)
        self.torque_and_times = ca.Function("torque_and_times", [w], [T, times])
        self.lbg, self.ubg = (np.array(b) for b in zip(*bounds))
        band = pb.slip_bound((np.arange(npts) + 1.0) / npts)
        nph = len(intervals)
        self.lbx = np.concatenate([np.column_stack([np.full(npts, -ca.inf), np.zeros(npts), -band]).ravel(),
                                   np.full(nph, 1e-4)])
        self.ubx = np.concatenate([np.column_stack([np.full(npts, ca.inf), np.full(npts, 10.0), band]).ravel(),
                                   np.full(nph, 100.0)])

    def point_times(self, durations: np.ndarray) -> np.ndarray:
        """Normalised times of the collocation points for the phases' normalised durations."""
        begins = np.concatenate([[0.0], np.cumsum(durations)])
        out = [begins[p] + (k + self.tau_c) * durations[p] / m
               for p, m in enumerate(self.intervals) for k in range(m)]
        return np.concatenate(out)

    def guess(self, warm: Mapping[str, Any]) -> np.ndarray:
        """The decision vector interpolated from a normalised solution on any grid.

        The phases take the durations in which the warm start reaches their
        breakpoints (from the initial guess if it does not reach one). The slip
        is interpolated without the fixed start (t = 0): it settles within
        microseconds, so the points of the first interval take the settled slip
        of the warm start's first collocation point, not a ramp from the
        rolling start.
        """
        x = warm["P"][0] * self.problem.x_ref
        if self.ends and self.ends[-1] >= x[-1]:
            warm = self.problem.initial_guess()
            x = warm["P"][0] * self.problem.x_ref
        t = warm["tau"] * warm["tf"]
        crossings = np.concatenate([[0.0], np.interp(self.ends, x, t), [warm["tf"]]])
        durations = np.maximum(np.diff(crossings), 1e-3 * warm["tf"])
        tau = self.point_times(durations) / durations.sum()
        P = np.vstack([np.interp(tau, warm["tau"][skip:], row[skip:]) for skip, row in zip((0, 0, 1), warm["P"])])
        return np.concatenate([P.ravel(order="F"), durations])

    def solve(self, w0: np.ndarray) -> tuple[dict[str, Any], dict[str, Any]]:
        """Solve from ``w0``; return the normalised solution and IPOPT's figures."""
        start = time.perf_counter()
        sol = self.solver(x0=np.clip(w0, self.lbx, self.ubx), lbx=self.lbx, ubx=self.ubx, lbg=self.lbg,
                          ubg=self.ubg)
        wall = time.perf_counter() - start
        stats = self.solver.stats()
        status = str(stats.get("return_status", "unknown"))
        w = np.asarray(sol["x"]).ravel()
        if status not in ACCEPTED_STATUS or not np.all(np.isfinite(w)):
            raise SolverError(f"IPOPT failed on the {self.n}-interval grid: {status}", status=status)
        T, times = (np.asarray(v).ravel() for v in self.torque_and_times(w))
        tf = float(np.sum(w[3 * self.npts:]))
        # the torque at t = 0: released under a rate limit, else the first point's (it acts at once)
        warm = {"tau": np.concatenate([[0.0], times / tf]),
                "P": np.column_stack([self.p0, w[:3 * self.npts].reshape(3, self.npts, order="F")]),
                "T": np.concatenate([[0.0 if self.released else T[0]], T]), "tf": tf}
        info = {"intervals": self.n, "objective": float(sol["f"]), "status": status,
                "iterations": int(stats.get("iter_count", 0)), "solve_time_s": wall}
        return warm, info


def _interval_function(pb: BrakingProblem, tau_c: np.ndarray) -> ca.Function:
    """One collocation interval as an SX function: the grid maps it, so its derivatives are built once.

    (start [3], pts [3 x DEGREE], h, t0, lo, hi) -> (residuals of x and V_x [2 x DEGREE], Omega >= 0
    [1 x DEGREE], T [1 x DEGREE], traction margins >= 0 [2 x DEGREE]), all normalised; h and t0 are the
    interval's duration and start, [lo, hi] the stretch of road (normalised x) its phase reads the profiles on.
    """
    C = _derivative_matrix(tau_c)
    start, pts = ca.SX.sym("start", 3), ca.SX.sym("pts", 3, DEGREE)
    h, t0, lo, hi = (ca.SX.sym(name) for name in ("h", "t0", "lo", "hi"))
    residuals, omega, torque, margins = [], [], [], []
    nodes = [start] + [pts[:, j] for j in range(DEGREE)]
    for j in range(1, DEGREE + 1):
        t = (t0 + tau_c[j - 1] * h) * pb.t_ref
        road = ca.vertcat(ca.fmin(ca.fmax(nodes[j][0], lo), hi), nodes[j][1:])  # x only reaches the road
        f0, f1 = pb.rhs_normalised(road, 0.0, t), pb.rhs_normalised(road, 1.0, t)
        slope = sum(C[r, j] * nodes[r] for r in range(DEGREE + 1)) / h
        T = (slope[2] - f0[2]) / (f1[2] - f0[2])  # the torque the slip's rate asks for
        torque.append(T)
        residuals.append(slope[:2] - (f0[:2] + (f1[:2] - f0[:2]) * T))  # in d(Y/scale)/d(t/t_ref)
        omega.append(pb.omega_normalised(nodes[j]))
        margins.append(pb.traction_margins(road, T, t))
    return ca.Function("interval", [start, pts, h, t0, lo, hi],
                       [ca.horzcat(*residuals), ca.horzcat(*omega), ca.horzcat(*torque), ca.horzcat(*margins)])


def _derivative_matrix(tau_c: np.ndarray) -> np.ndarray:
    """C[r, j]: derivative at point j of the Lagrange basis polynomial r on [0, tau_c]."""
    nodes = np.concatenate([[0.0], tau_c])
    C = np.zeros((len(nodes), len(nodes)))
    for r in range(len(nodes)):
        basis = np.poly1d([1.0])
        for s in range(len(nodes)):
            if s != r:
                basis *= np.poly1d([1.0, -nodes[s]]) / (nodes[r] - nodes[s])
        C[r] = np.polyder(basis)(nodes)
    return C


class BrakingProblem:
    """The optimal braking problem of a scenario, built once, solved (and re-solved warm) on demand.

    Parameters
    ----------
    scenario : Scenario
        With a quarter car and an ``[optimal_control]`` section.

    Raises
    ------
    ScenarioError
        An ``[optimal_control]`` key is unknown, missing or wrong, or the
        initial speed is not > 0.
    """

    def __init__(self, scenario: Scenario) -> None:
        self.scenario = scn = scenario
        self.config = cfg = BrakingConfig.from_scenario(scn)
        assert scn.vehicle is not None
        self.v0 = v0 = scn.initial.speed
        self.tire = Tire(scn.tire)
        self.model = SmoothQuarterCar(self.tire, scn.vehicle, cfg.widths)
        self.notes = [f"{scn.file}: the smooth model is rigid: tire compliance and tread inertia are left out"] \
            if scn.tire.enable_compliance else []
        r = scn.tire.tire_radius
        omega0 = scn.initial.wheel_speed if scn.initial.wheel_speed is not None else v0 / r
        self.vs0 = float(self.model.slip_velocity(ca.DM([v0, omega0])))
        mu_s0, mu_k0 = self.coefficients_at_start()
        self.ideal_distance = v0**2 / (2 * mu_s0 * GRAVITY) if mu_s0 > 0 else math.inf
        self.locked_wheel_distance = v0**2 / (2 * mu_k0 * GRAVITY) if mu_k0 > 0 else math.inf
        mu_ref = max(mu_s0, 0.05)
        self.t_ref = v0 / (mu_ref * GRAVITY)
        self.x_ref = v0 * self.t_ref / 2
        self.vs_ref = scn.tire.v_traction_threshold
        self._build_functions()
        self._peak = self.peak_slip()
        self._grids: dict[int, _Collocation] = {}

    # -- the model in the NLP's variables ------------------------------------------------------
    def _inputs(self, t: ca.SX, x: ca.SX) -> tuple[ca.SX, ca.SX]:
        """N and M = [mu_s, mu_k] at time t and distance x (profiles over either)."""
        def at(ch: str) -> ca.SX:
            prof: Profile | None = self.scenario.inputs.get(ch)
            if prof is None:
                return ca.SX(0.0)
            return prof.symbolic(x if prof.basis is Basis.DISTANCE else t)
        return at("N"), ca.vertcat(at("mu_s"), at("mu_k"))

    def _build_functions(self) -> None:
        m = self.model
        V, vs, x, t, T = (ca.SX.sym(n) for n in ("V_x", "v_s", "x", "t", "T"))
        W = ca.SX.sym("Omega")
        # the slip velocity is linear in Omega: invert the model's own function
        e = m.slip_velocity(ca.vertcat(V, W))
        omega = (vs - ca.substitute(e, W, ca.SX(0.0))) / ca.jacobian(e, W)
        N, M = self._inputs(t, x)
        X = ca.vertcat(V, omega)
        dX = m.ode(X, T, N, M)
        Xs = ca.SX.sym("X", 2)
        grad = ca.Function("slip_velocity_gradient", [Xs], [ca.jacobian(m.slip_velocity(Xs), Xs)])
        dvs = ca.mtimes(grad(X), dX)
        y = ca.vertcat(x, V, vs)
        dy = ca.vertcat(V, dX[0], dvs)
        if ca.depends_on(ca.jacobian(dy, T), T):  # the NLP solves the axle's equation for T
            raise NotImplementedError("the quarter car's ODE is expected to be affine in the axle torque")
        self.rhs = ca.Function("braking_rhs", [y, T, t], [dy], ["Y", "T", "t"], ["dY"])
        self.omega = ca.Function("wheel_speed", [y], [omega], ["Y"], ["Omega"])
        S = self.tire.slip(V, omega)[0]
        F_s, F_k = self.tire.friction_limits(S, N, M)
        mu_s, mu_k, _ = self.tire.friction_coefficients(S, M)
        outs = {"Omega": omega, "S": S, "v_s": vs, "F_x": m.smooth_force(V, omega, N, M),
                "F_rr": self.tire.rolling_resistance(V, N), "N": N, "mu_s": mu_s, "mu_k": mu_k, "F_s": F_s,
                "F_k": F_k}
        self.outputs = ca.Function("braking_outputs", [y, t], list(outs.values()), ["Y", "t"], list(outs))
        F_req = m.traction_force_required
        self._guess_forces = ca.Function("guess_forces", [t, x, V], [
            F_s, m.hub_resistance(V, N), F_req(V, 0.0, N), F_req(V, 1.0, N)])
        # normalised forms used by the NLP
        yn = ca.SX.sym("Yn", 3)
        Tn = ca.SX.sym("Tn")
        tt = ca.SX.sym("t")
        scale = ca.DM([self.x_ref, self.v0, self.vs_ref])
        dyn = self.rhs(yn * scale, Tn * self.config.max_brake_torque, tt) * self.t_ref / scale
        self.rhs_normalised = ca.Function("braking_rhs_n", [yn, Tn, tt], [dyn])
        # margin*F_s -/+ the road force the torque asks of a rolling tire, by m*g: both >= 0 within the margin
        F_ref = self.scenario.vehicle.mass * GRAVITY  # type: ignore[union-attr]
        limits = ca.Function("traction_limits", [y, T, t], [F_s, m.traction_force_required(V, T, N)])
        Fs_n, Freq_n = (f / F_ref for f in limits(yn * scale, Tn * self.config.max_brake_torque, tt))
        margin = self.config.traction_margin
        self.traction_margins = ca.Function("traction_margins_n", [yn, Tn, tt],
                                            [ca.vertcat(margin * Fs_n + Freq_n, margin * Fs_n - Freq_n)])
        self.omega_normalised = ca.Function("wheel_speed_n", [yn],
                                            [self.omega(yn * scale) * self.scenario.tire.tire_radius / self.v0])
        self._scale = np.array([self.x_ref, self.v0, self.vs_ref])

    def _friction_samples(self) -> set[tuple[float, float]]:
        """The values M = (mu_s, mu_k) the road takes, paired at the breakpoints of its profiles."""
        prof = [self.scenario.inputs.get(ch) for ch in ("mu_s", "mu_k")]
        if prof[0] is None or prof[1] is None:
            return {(0.0, 0.0)}  # fixed or table friction: M is not read
        if prof[0].basis is prof[1].basis:
            at = sorted(set(prof[0].breakpoints) | set(prof[1].breakpoints))
            return {(float(prof[0].value(s)), float(prof[1].value(s))) for s in at}
        return {(a, b) for a in prof[0].values for b in prof[1].values}

    def peak_slip(self) -> float:
        """|v_s| [m/s] at the peak of the braking force-slip curve of the smooth law.

        Sampled at the initial normal force, at speeds from v0 down to 1 m/s
        (the table lookup reads the relative slip) and at every friction value
        the road takes; the largest is returned. Where the curve has no peak
        below v_tol + 5*decay (mu_k = mu_s), the slip at 99.9 % of F_s is used.
        """
        widths = self.config.widths
        vs = -np.linspace(0.0, self.vs_ref + 5 * widths.decay, 4001)
        N0, _ = self._inputs_at_start()
        peak = 0.0
        for V in (self.v0, 0.5 * self.v0, 0.1 * self.v0, 1.0):
            W = np.asarray(self.omega(np.vstack([np.zeros_like(vs), np.full_like(vs, V), vs]))).ravel()
            for M in self._friction_samples():
                k = int(np.argmin(np.asarray(self.model.smooth_force(V, W.reshape(1, -1), N0, ca.DM(M))).ravel()))
                peak = max(peak, -vs[k] if k < len(vs) - 1 else widths.slip_at(0.999))
        return peak

    def slip_bound(self, tau: np.ndarray) -> np.ndarray:
        """Largest |v_s| / v_tol at normalised times ``tau``: the rising branch of the force-slip curve.

        Past the peak the smooth force falls to the kinetic law, less force at
        more slip, so no optimal stop goes there; the falling branch is left
        out of the search, where the implicit collocation would also admit
        spurious equilibria and the flat kinetic law stationary points. A start
        outside this range (a wheel_speed far from rolling) widens the bound at
        first; it narrows over the first quarter of the stop, ample for the
        wheel to spin up (a released wheel does so in J*|v_s|/(r^2*F_k), a few
        per cent of the stopping time).
        """
        band = 1.02 * self._peak / self.vs_ref
        start = max(abs(self.vs0) / self.vs_ref - band, 0.0)
        return band + start * np.maximum(0.0, 1.0 - 4.0 * np.asarray(tau))

    def _inputs_at_start(self) -> tuple[float, ca.DM]:
        N, M = self._inputs(ca.SX(0.0), ca.SX(0.0))
        return float(ca.evalf(N)), ca.evalf(M)

    def coefficients_at_start(self) -> tuple[float, float]:
        """mu_s and mu_k at t = 0, x = 0, what the ideal and locked-wheel references use.

        mu_k is read at the slip of a locked wheel at v0 (the table lookup's value there).
        """
        S_locked = self.tire.slip(self.v0, 0.0)[0]
        mu_s, mu_k, _ = self.tire.friction_coefficients(S_locked, self._inputs_at_start()[1])
        return float(mu_s), float(mu_k)

    # -- solving ---------------------------------------------------------------------------------
    def grid(self, n: int) -> _Collocation:
        """The NLP on about ``n`` intervals, shared among the phases (built on first use)."""
        if n not in self._grids:
            self._grids[n] = _Collocation(self, *self.phases(n))
        return self._grids[n]

    def phases(self, n: int) -> tuple[tuple[int, ...], tuple[float, ...]]:
        """Intervals per phase and the breakpoints [m] that end the phases.

        The breakpoints are those of the road's profiles over distance that
        the initial guess passes by more than 3 % of its stopping distance (one
        closer to the stop stays inside the last phase: whether the optimum
        reaches it is not known beforehand). The ``n`` intervals are shared in
        proportion to the phases' durations in the guess, at least 2 each.
        """
        guess = self.initial_guess()
        x, t = guess["P"][0] * self.x_ref, guess["tau"]
        marks = {b for p in self.scenario.distance_profiles.values() for b in p.breaks()}
        ends = tuple(sorted(b for b in marks if 0 < b < 0.97 * x[-1]))
        cross = np.concatenate([[0.0], np.interp(ends, x, t), [1.0]])
        share = np.diff(cross) / cross[-1]
        return tuple(max(2, round(n * f)) for f in share), ends

    def initial_guess(self) -> dict[str, Any]:
        """A stop at the static limit of the road wherever the car is, the slip where the smooth law carries it.

        The guess integrates the hub forward (explicit Euler, t_ref/400 steps)
        with the road force the brake asks for in traction, the quarter car's
        ``traction_force_required`` (affine in the torque), at the torque that
        asks traction_margin times the static limit F_s of the road, within max_brake_torque and
        ramped at max_torque_rate; the slip is the one at which the smooth law
        carries that force, at most 99.9 % of F_s, just below the peak of the
        force-slip curve. Normalised, as :meth:`solve` takes a warm start.
        """
        cfg = self.config
        m = self.scenario.vehicle.mass  # type: ignore[union-attr]
        dt = self.t_ref / 400
        t, x, V = 0.0, 0.0, self.v0
        rows = []
        while V > 0 and t < 100 * self.t_ref:
            F_s, R, free, unit = (float(v) for v in self._guess_forces(t, x, V))
            T = max((-cfg.traction_margin * F_s - free) / (unit - free), -cfg.max_brake_torque)
            if cfg.max_torque_rate is not None:
                T = max(T, -cfg.max_torque_rate * t)
            F = max(free + (unit - free) * T, -0.999 * F_s)
            rows.append((t, x, V, -cfg.widths.slip_at(min(abs(F) / F_s, 0.999)) if F_s > 0 else 0.0))
            t, x, V = t + dt, x + V * dt, V + (F - R) / m * dt
        t_end, x_end = (t - dt * V / (V - rows[-1][2]), x) if V <= 0 else (t, x)
        rows.append((t_end, x_end, 0.0, rows[-1][3]))
        tt, xx, VV, vs = np.array(rows).T
        scale = self._scale[:, None]
        return {"tau": tt / t_end, "P": np.vstack([xx, VV, vs]) / scale, "tf": t_end / self.t_ref}

    def solve(self, warm_start: BrakingSolution | Mapping[str, Any] | None = None) -> BrakingSolution:
        """Solve on the first grid, then refine it until the objective settles.

        Parameters
        ----------
        warm_start : BrakingSolution, optional
            A previous solution (of this or a neighbouring problem: it is used in
            normalised variables, so it fits other speeds and coefficients).

        Raises
        ------
        SolverError
            IPOPT failed on a grid (the message names the grid and the status).
        """
        start = time.perf_counter()
        given = warm_start.warm if isinstance(warm_start, BrakingSolution) else warm_start
        warm: dict[str, Any] = {}
        n = self.config.intervals
        levels: list[dict[str, Any]] = []
        error = math.nan
        for level in range(MAX_REFINEMENTS + 1):
            warm, info = self._solve_grid(n, warm or given)
            levels.append(info)
            if level:
                prev, last = levels[-2]["objective"], levels[-1]["objective"]
                error = abs(last - prev) / abs(last)
                if error < self.config.refine_tolerance:
                    break
            n *= 2
        return self._solution(warm, levels, error, time.perf_counter() - start)

    def _solve_grid(self, n: int, warm: Mapping[str, Any] | None) -> tuple[dict[str, Any], dict[str, Any]]:
        """Solve on ``n`` intervals from ``warm``; should that fail, once more from the initial guess."""
        nlp = self.grid(n)
        if warm is not None:
            try:
                return nlp.solve(nlp.guess(warm))
            except SolverError as exc:
                first = exc.status
        else:
            first = None
        sol, info = nlp.solve(nlp.guess(self.initial_guess()))
        if first is not None:
            info["warm_start"] = f"failed ({first}); solved from the initial guess"
        return sol, info

    def _solution(self, warm: dict[str, Any], levels: list[dict[str, Any]], error: float,
                  wall: float) -> BrakingSolution:
        Y = warm["P"] * self._scale[:, None]
        T = warm["T"] * self.config.max_brake_torque
        tf = warm["tf"] * self.t_ref
        t = warm["tau"] * tf
        out = self.outputs.map(Y.shape[1])(Y, t)
        sig: dict[str, np.ndarray] = {"t": t, "x": Y[0], "V_x": Y[1], "T": T}
        sig.update({name: np.asarray(v).ravel() for name, v in zip(self.outputs.name_out(), out)})
        v_tol = self.scenario.tire.v_traction_threshold
        sig["slip_region"] = np.where(np.abs(sig["v_s"]) <= v_tol, 0, np.sign(sig["v_s"])).astype(int)
        summary = {
            "objective": self.config.objective,
            "stopping_distance_m": float(Y[0, -1]),
            "stopping_time_s": float(tf),
            "status": levels[-1]["status"],
            "solve_time_s": float(sum(lv["solve_time_s"] for lv in levels)),
            "iterations": int(sum(lv["iterations"] for lv in levels)),
            "v0_m_s": self.v0,
            "mu_s": self.coefficients_at_start()[0],
            "mu_k": self.coefficients_at_start()[1],
            "ideal_distance_m": self.ideal_distance,
            "locked_wheel_distance_m": self.locked_wheel_distance,
            "discretisation_error_estimate": error,
            "intervals": levels[-1]["intervals"],
            "wall_time_s": wall,
            "levels": levels,
            "traction_margin": self.config.traction_margin,
            "notes": list(self.notes),
        }
        return BrakingSolution(sig, summary, warm)

    # -- the plan on the truth -------------------------------------------------------------------
    def replay_scenario(self, solution: BrakingSolution) -> Scenario:
        """The scenario with the plan's torque as its ``[input]`` torque, to be played on the hybrid plant.

        The torque is the plan's at its collocation points (and at t = 0),
        linear between them, up to the last point before the stop; that one
        holds until the car stops (at the instant of stopping, V_x = 0, the
        smooth law carries no force and the plan's torque there falls to
        nothing; the hybrid brake, released before the hub has stopped, would
        let the car creep on). The run stops when the car does, at the latest
        at twice the plan's stopping time (or the scenario's stop_time, if
        longer).
        """
        t, T = solution.signals["t"], solution.signals["T"]
        keep = np.concatenate([[True], np.diff(t) > 0])  # a profile's breakpoints do not repeat
        keep[-1] = False  # the instant of stopping
        torque = Profile(tuple(map(float, t[keep])), tuple(map(float, T[keep])), ProfileInterpolation.LINEAR,
                         Basis.TIME)
        scn = self.scenario
        stop = max(scn.stop_time, 2.0 * float(t[-1]))
        return dataclasses.replace(scn, inputs={**scn.inputs, "T": torque}, stop_time=stop, stop_when_stopped=True)

    def replay(self, solution: BrakingSolution) -> SimulationResult:
        """The plan played open loop on the hybrid IDAS plant (``TRAJ.hybrid.csv``): the truth it is judged by.

        Raises
        ------
        SolverError, ExtrapolationError
            From the hybrid simulation, with the partial result attached.
        """
        return simulate(self.replay_scenario(solution))


def solve_scenario(scn: Scenario, warm_start: BrakingSolution | None = None) -> BrakingSolution:
    """Build the scenario's braking problem and solve it (a convenience for one-off runs)."""
    return BrakingProblem(scn).solve(warm_start)

