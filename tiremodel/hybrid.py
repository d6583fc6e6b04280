"""The hybrid simulator: the plant's DAE on CasADi's IDAS, switched by the mode table's guards.

How a run goes (tire-model.md, sections 6 and 11):

1. The time axis is cut into segments at every breakpoint of an input profile
   over time, every controller sample, and every time a normal-force profile
   crosses ``F_vertical_threshold``. Within a segment every input is
   ``offset + slope * t`` (or ``* x`` for a profile over distance, whose
   breakpoints are guards of their own), so the DAE is smooth.
2. At the start of each segment the mode machine settles the state: a guard
   that an input jump crossed switches the mode at that instant.
3. IDAS integrates the DAE without event handling over a stretch of
   detection points (the output grid, subdivided so that no two points are
   more than ``SolverOptions.check_step`` apart, a twentieth of the carcass's
   period for a compliant tire), in one call of up to ``SolverOptions.chunk``
   points. The smallest armed guard and its rate are evaluated at every
   point, and between points wherever the guard's cubic interpolant could
   dip below zero. At the first point where one is crossed, the crossing is
   estimated on the cubic Hermite interpolant of the states (one compiled
   kernel per set of armed guards), bracketed by one IDAS call from the point
   before (with outputs a hair either side of the estimate), or else located
   by regula falsi (Illinois) on IDAS's solution; the state just past the
   crossing goes to the mode machine, and IDAS restarts there, unless the
   transition kept the equations (the band entered or left without a lock:
   only the armed guards change; the band's exit is then placed on the
   interpolant), where the stretch's points past it are kept.
4. The outputs are evaluated on the grid from the plant's ``outputs`` function,
   and the physical invariants are checked on every row
   (:func:`tiremodel.invariants.check_invariants`).

The guards, their rates, the outputs and the plant's ODE are evaluated over
many points at once by :mod:`tiremodel.kernels`: compiled to C (one cached
library per plant structure, the parameters passed in) when a C compiler is
there, else on CasADi's VM, with the same numbers.

Why not CasADi's own events: in CasADi 3.8.2 the ``transition`` mechanism of
``integrator`` locates a crossing only when it lies in IDAS's last internal
step; otherwise it calls the transition at a point that is not a root (the
first indicator of a toy problem fired at t = 0.457 for a root at 0.6), or
fails with IDA_ILL_INPUT ("tout too far back"), and a second event after a
transition in the same call fails likewise. A tire braked hard enters the
traction band and reverses its slip within microseconds of each other, so both
happen on real scenarios (issue 9: a missed reversal, held distance steps
failing). The zero-crossing indicators are the same; the engine locates them.
"""

from __future__ import annotations

import io
import math
import sys
import time
from collections import deque
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from typing import Any

import casadi as ca
import numpy as np

from .errors import RunInterrupted, ScenarioError, SolverError, TireModelError
from .fastcall import BufferedFunction
from .interrupts import InterruptNote
from .invariants import check_invariants
from .kernels import Kernel, build_kernels, call_size
from .machine import EventLog, ModeMachine
from .modes import BrakeState, TireMode, Transition, public_mode
from .parameters import TireParameters
from .plants import NO_BREAK, PlantModel
from .profiles import PLAUSIBLE, Basis, Profile
from .results import EXTRA_COLUMNS, RESULT_COLUMNS, SimulationResult

__all__ = ["SolverOptions", "InitialState", "HybridSimulator", "public_mode", "PLAUSIBLE"]

ZENO_COUNT, ZENO_SPAN = 1000, 1e-4
"""A run whose last ZENO_COUNT guard crossings fall within ZENO_SPAN [s] (relative to t) chatters without end."""

FIRST_STEP = 3e-8
"""IDAS's first step [s] after a restart from consistent derivatives (rounded down to a power of 4 of a step).
A first step of 1e-6 s passes the error test and is some 5 % faster on the stick/slip benchmark, but each restart
then leaves up to ten times the tolerance in one state (Omega after a breakaway): over 40 mode changes V_x drifted
2e-7 m/s from a reltol-1e-12 run (1.7e-9 from zero derivatives). From 3e-8 s the drift is that of the start from
zero derivatives (V_x 7e-10, Omega 1e-8; energies closer), and the restart still takes fewer steps."""

MAX_RETRY_DEPTH = 8
"""A failed IDAS call is retried in smaller steps down to 2**-7 of its step before it is reported."""

Controller = Callable[[float, dict[str, float]], float]
"""A sampled controller: (t [s], measurement) -> axle torque demand [N*m], held until the next sample."""


@dataclass(frozen=True)
class SolverOptions:
    """Settings of the hybrid simulator.

    Parameters
    ----------
    reltol : float
        Relative tolerance of IDAS.
    abstol_scale : float
        Factor on the per-state absolute tolerances of the plant.
    chunk : int
        Most detection points integrated in one IDAS call (an integrator is
        built, once, for each number of points a run asks for).
    check_step : float
        Largest distance between two detection points [s]: the guards are
        evaluated at least this often, whatever the output step; for a
        compliant tire at most a twentieth of the carcass's natural period
        (:attr:`PlantModel.natural_period`), so that no oscillation can take a
        guard across zero and back between two points.
    guard_tol : float
        A guard (scaled to order one) counts as crossed below ``-guard_tol``.
    time_tol : float
        Width of the bracket in which a crossing is located [s] (times
        max(1, t)), whatever the distance between detection points.
    max_events : int
        Most located crossings in one run (a bound on the work any input can cause).
    max_steps : int
        Most IDAS internal steps in one call.
    compiled : bool
        Evaluate the guards, their rates and the outputs compiled to C
        (:mod:`tiremodel.kernels`: one library per plant structure, cached on
        disk, built the third time a simulator of that structure is made on
        this machine) when a C compiler is found; False, no compiler, or the
        first simulators of a structure: CasADi's VM (the same numbers).
    """

    reltol: float = 1e-9
    abstol_scale: float = 1.0
    chunk: int = 16384
    check_step: float = 1e-2
    guard_tol: float = 1e-9
    time_tol: float = 1e-10
    max_events: int = 100000
    max_steps: int = 20000
    compiled: bool = True

    def __post_init__(self) -> None:
        if self.chunk < 1:
            raise ValueError("SolverOptions.chunk must be >= 1")


@dataclass(frozen=True)
class InitialState:
    """The state at t = 0.

    Parameters
    ----------
    speed : float
        V_x(0) [m/s] (ignored on the rig, where V_x is prescribed).
    wheel_speed : float or None
        Omega(0) [rad/s]; None means speed / tire_radius (rolling).
    x : float
        Distance travelled at t = 0 [m].
    """

    speed: float = 0.0
    wheel_speed: float | None = None
    x: float = 0.0


@dataclass
class _Run:
    """The state of one simulation: buffers, event log, statistics and the current segment.

    A run lives only inside :meth:`HybridSimulator.run`, so one simulator can run
    several scenarios one after another (or be called again from a controller).
    """

    grid: np.ndarray
    Xo: np.ndarray
    Uo: np.ndarray
    To: np.ndarray
    log: EventLog
    wall: float
    interrupt: InterruptNote
    row: int = 0
    recent_crossings: deque[float] = field(default_factory=lambda: deque(maxlen=ZENO_COUNT))
    stats: dict[str, int] = field(default_factory=lambda: {
        "integrator_calls": 0, "failed_calls": 0, "crossings": 0, "dips": 0, "location_calls": 0,
        "integrators_built": 0, "kept_stretches": 0})

    def store(self, X: np.ndarray, U: np.ndarray, tau: np.ndarray, cols: np.ndarray | slice) -> None:
        """Append the points ``cols`` of a stretch (states as columns) as output rows.

        A row keeps its state, inputs and segment time; its algebraic states are
        its closed form, evaluated with the outputs."""
        k = len(range(*cols.indices(X.shape[1]))) if isinstance(cols, slice) else len(cols)
        if k:
            rows = slice(self.row, self.row + k)
            self.Xo[:, rows], self.To[rows] = X[:, cols], tau[cols]
            self.Uo[:, rows] = U[:, None]
            self.row += k


class _QuietFailure:
    """A call whose failure's message, which CasADi prints through ``sys.stderr``, is dropped with the failure.

    Every IDAS call is made through one: a failed call is retried (a stretch
    from consistent derivatives first, then from zero ones,
    :meth:`HybridSimulator._starts`; a failed step in halves), so IDAS's
    message ("The linesearch algorithm failed with too small a step.",
    "mxstep steps taken before reaching tout") is not the user's; the
    failure that ends a run is reported as its SolverError, with IDAS's status.
    (A stiff case printed 38 such lines before its one-line error.) A call that
    succeeds passes on whatever was written.
    """

    def __init__(self, call: Callable[..., list[np.ndarray]]) -> None:
        self.call = call
        self._sink = io.StringIO()  # one per call site, emptied before each call (a stretch's hot path)

    def __call__(self, *args: Any) -> list[np.ndarray]:
        sink = self._sink
        sink.seek(0)
        sink.truncate()
        saved, sys.stderr = sys.stderr, sink
        try:
            out = self.call(*args)
        finally:
            sys.stderr = saved
        if sink.tell():
            saved.write(sink.getvalue())
        return out


class HybridSimulator:
    """Simulates a plant's hybrid DAE with IDAS, switched by the mode table's guards.

    Parameters
    ----------
    model : PlantModel
        The plant's functions (:meth:`QuarterCar.build` or :meth:`TestRig.build`).
    params : TireParameters
        The tire's parameters (for tolerances and the initial state).
    options : SolverOptions, optional

    Examples
    --------
    >>> from tiremodel import Tire, TireParameters, QuarterCar, VehicleParameters, Profile
    >>> tire = Tire(TireParameters(initial_traction_state="Tire is initially in traction"))
    >>> sim = HybridSimulator(QuarterCar(tire, VehicleParameters(400.0, 1.0)).build(), tire.params)
    >>> res = sim.run(InitialState(10.0), {"T": Profile.constant(100.0), "N": Profile.constant(3922.66)},
    ...               t_end=1.0, dt_out=0.01)
    >>> bool((res.mode == 0).all())
    True
    """

    def __init__(self, model: PlantModel, params: TireParameters, options: SolverOptions | None = None) -> None:
        self.model = model
        self.params = params
        self.options = options or SolverOptions()
        self.machine = ModeMachine(model, params, self.options.guard_tol)
        self.nx = len(model.state_names)
        self.nu = model.n_inputs
        self._integrators: dict[tuple[int, bool, int, int], ca.Function] = {}
        # every output and the stored energy, evaluated on all rows at once; the algebraic states of a row are
        # its closed form (F_x and T of the mode), exact where IDAS's z is only as good as its last Newton iteration
        ts, Xs, Zs, Us = ca.SX.sym("t"), ca.SX.sym("X", self.nx), ca.SX.sym("Z", 2), ca.SX.sym("U", self.nu)
        self._output_names = list(model.outputs.name_out()) + ["E_stored"]
        Z_rows = model.z_guess(ts, Xs, Us)
        # (each output on its own: the kernel writes each as a contiguous row, which the invariants and every
        # user of the result's columns read faster than a strided row of one table)
        row_outputs = ca.Function("row_outputs", [ts, Xs, Us],
                                  [*model.outputs(ts, Xs, Z_rows, Us), model.stored_energy(Xs)])
        # p: segment time at tau = 0 [s], step length [s], then the inputs' piece U (a parameter of the call, not a
        # control: IDAS is given one vector, not a copy of U per output point)
        tau, P = ca.SX.sym("tau"), ca.SX.sym("P", 2)
        ode, alg = model.dae(P[0] + P[1] * tau, Xs, Zs, Us)
        self._dae = {"t": tau, "x": Xs, "z": Zs, "p": ca.vertcat(P, Us), "ode": P[1] * ode, "alg": alg}
        self._channel = {ch: k for k, ch in enumerate(model.channels)}
        self._buffered: dict[tuple[Any, ...], Callable[..., list[np.ndarray]]] = {}
        self._last_grid: tuple[tuple[float, float] | None, np.ndarray] = (None, np.zeros(0))
        # the functions evaluated at many points (or often): compiled together into one library shared by every
        # plant of this structure when there is a C compiler (tiremodel.kernels), else on CasADi's VM
        ode_f = ca.Function("plant_ode", [ts, Xs, Zs, Us], [model.dae(ts, Xs, Zs, Us)[0]])
        hermite = self._hermite_state(ode_f)
        hot: dict[Any, ca.Function] = {"outputs": row_outputs, "hermite_state": hermite}
        self._armed = {(int(m), int(b)): self.machine.armed(int(m), int(b)) for m in TireMode for b in BrakeState}
        for state, armed in self._armed.items():
            hot[armed] = self.machine.guard_min(*state)
            hot[("hermite", armed)] = self._hermite_guard(hot[armed], hermite)
        self._band_exit = self.machine.index(Transition.LEAVE_BAND)
        self._kernels = build_kernels(f"tiremodel_{model.name.lower()}", hot, compiled=self.options.compiled)

    def _hermite_state(self, ode: ca.Function) -> ca.Function:
        """(s, t_a, h, X_a, Z_a, X_b, Z_b, U) -> the states' cubic Hermite interpolant at fraction ``s`` of the interval.

        The interpolant runs through (t_a, X_a) and (t_a + h, X_b) with the
        derivatives of the DAE there (``ode`` at the given Z); the discrete
        states are X_a's.
        """
        s, ta, h = ca.SX.sym("s"), ca.SX.sym("t_a"), ca.SX.sym("h")
        Xa, Xb = ca.SX.sym("X_a", self.nx), ca.SX.sym("X_b", self.nx)
        Za, Zb, U = ca.SX.sym("Z_a", 2), ca.SX.sym("Z_b", 2), ca.SX.sym("U", self.nu)
        Da, Db = h * ode(ta, Xa, Za, U), h * ode(ta + h, Xb, Zb, U)
        s2 = s * s
        s3 = s2 * s
        X = (2 * s3 - 3 * s2 + 1) * Xa + (s3 - 2 * s2 + s) * Da + (3 * s2 - 2 * s3) * Xb + (s3 - s2) * Db
        held = [self.machine.i_mode, self.machine.i_brake]
        X = ca.vertcat(*[Xa[i] if i in held else X[i] for i in range(self.nx)])
        return ca.Function("hermite_state", [s, ta, h, Xa, Za, Xb, Zb, U], [X],
                           ["s", "t_a", "h", "X_a", "Z_a", "X_b", "Z_b", "U"], ["X"])

    def _hermite_guard(self, guard_min: ca.Function, state: ca.Function) -> ca.Function:
        """(s, t_a, h, X_a, Z_a, X_b, Z_b, U, offset) -> the smallest guard on the states' interpolant ``state``.

        One function, so that a round of the crossing's estimate is one call.
        """
        args = [ca.SX.sym(state.name_in(i), state.sparsity_in(i)) for i in range(state.n_in())]
        offset = ca.SX.sym("offset", guard_min.numel_in(3))
        s, ta, h, U = args[0], args[1], args[2], args[7]
        g = guard_min(ta + s * h, state(*args), U, offset)[0]
        return ca.Function("hermite_" + guard_min.name(), [*args, offset], [g], [*state.name_in(), "offset"],
                           ["g_min"])

    def integrator(self, n: int, calc_ic: bool = False, narrow: int = 0, first_step: int = 0) -> ca.Function:
        """The IDAS integrator over ``n`` equal steps (built on first use, then reused).

        Its outputs are the start (column 0: X as given, Z as IDAS starts from
        it) and the ``n`` points. ``narrow = k > 0``: two points instead, at 1 - 2**-k and 1 of the step
        (the two sides of a bracket around a crossing, in one call).

        ``calc_ic``: IDAS computes consistent initial derivatives (IDACalcIC)
        first, and its first step is ``4**-first_step`` of a step (IDAS's own
        estimate for ``first_step = 0``); without it IDAS starts from the given z
        (the mode's closed form, consistent) and zero derivatives, with a first
        step of 1e-7 of a step (small enough to pass the error test from a wrong
        derivative).
        """
        key = (n, calc_ic, narrow, first_step if calc_ic else 0)
        F = self._integrators.get(key)
        if F is None:
            opts: dict[str, Any] = {
                "reltol": self.options.reltol,
                "abstolv": list(np.concatenate([self.model.abstol, [1e-9, 1e-9]]) * self.options.abstol_scale),
                "max_num_steps": self.options.max_steps,
                "calc_ic": calc_ic,
                # z (F_x, T) follows x algebraically: its error is the Newton solve's, not the error test's
                "suppress_algebraic": True,
            }
            if not calc_ic:
                opts["step0"] = 1e-7
            elif first_step:
                opts["step0"] = 4.0 ** -first_step
            # a stretch's grid starts with its start (IDAS copies it out): its columns are the stretch's own table
            grid = [1.0 - 2.0**-narrow, 1.0] if narrow else [float(k) for k in range(n + 1)]
            name = (f"tire_idas_bracket{narrow}" if narrow else f"tire_idas_{n}") + (
                f"_ic{first_step}" if calc_ic else "_given_ic")
            F = ca.integrator(name, "idas", self._dae, 0.0, grid, opts)
            self._integrators[key] = F
        return F

    def stepper(self, n: int, calc_ic: bool = False, narrow: int = 0,
                first_step: int = 0) -> Callable[..., list[np.ndarray]]:
        """The integrator as a buffered call: (x0, z0, [pos, h, *U]) -> [xf, zf, ...] (see :meth:`integrator`)."""
        key = ("idas", n, calc_ic, narrow, first_step if calc_ic else 0)
        f = self._buffered.get(key)
        if f is None:
            f = self._buffered[key] = _QuietFailure(BufferedFunction(self.integrator(n, calc_ic, narrow, first_step)))
        return f

    @staticmethod
    def _starts(h: float, location: bool = False) -> tuple[tuple[bool, int], ...]:
        """How a call of steps of ``h`` [s] starts IDAS, in the order tried: (calc_ic, first_step).

        A stretch first from consistent derivatives (IDACalcIC) with a first
        step of about :data:`FIRST_STEP` (a power of 4 of the step, so that few
        integrators are built): fewer IDAS steps a restart; then,
        if that fails, from zero derivatives (IDACalcIC's line search fails where
        a road's friction rises over a millimetre). A ``location`` call (a
        crossing's bracket, regula falsi) the other way round: from zero
        derivatives IDAS's first steps are tiny, so its solution near the left
        point agrees with the stretch's interpolant to far below the tolerance,
        and the bracket about the interpolant's estimate holds (from consistent
        derivatives one bracket in six to one in two missed, each costing two
        more calls).
        """
        if location:
            return (False, 0), (True, 0)
        k = min(20, max(1, math.ceil(math.log(max(h, 1e-300) / FIRST_STEP, 4))))
        return (True, k), (False, 0)

    def _discrete(self, X: np.ndarray) -> tuple[int, int]:
        """The discrete state (tire mode code, brake state) of ``X``."""
        return int(round(X[self.machine.i_mode])), int(round(X[self.machine.i_brake]))

    def _guard_min(self, X: np.ndarray) -> Kernel:
        """(n, t, X, U, offsets) -> the smallest guard armed in the discrete state of ``X`` and its rate, at n points."""
        return self._kernels[self._armed[self._discrete(X)]]

    # -- inputs ---------------------------------------------------------------------------
    def _inputs(self, inputs: Mapping[str, Profile], t_abs: float, x: float, held_torque: float | None,
                nudge: bool = True) -> np.ndarray:
        """U for the piece of every input that starts at time ``t_abs`` and distance ``x``."""
        U = np.zeros(self.nu)
        x_next, x_prev = NO_BREAK, -NO_BREAK
        for ch, k in self._channel.items():
            prof = inputs.get(ch)
            if prof is None:
                continue
            if prof.basis is Basis.DISTANCE:
                value, slope = prof.segment(x)
                U[2 * k], U[2 * k + 1] = value - slope * x, slope
                bp = np.asarray(prof.breaks())
                if bp.size:
                    ahead, behind = bp[bp > x], bp[bp <= x]
                    x_next = min(x_next, float(ahead[0])) if ahead.size else x_next
                    x_prev = max(x_prev, float(behind[-1])) if behind.size else x_prev
            else:
                U[2 * k], U[2 * k + 1] = prof.segment(t_abs)
        U[-2], U[-1] = x_next, x_prev
        if held_torque is not None:
            k = self._channel["T"]
            U[2 * k], U[2 * k + 1] = held_torque, 0.0
        # a segment that starts where N crosses the engagement threshold starts on the side it heads
        # to, so that N_eff does not jump within IDAS's first step
        k = self._channel["N"]
        thr = self.params.F_vertical_threshold
        if nudge and "N" not in self.model.distance_channels and U[2 * k + 1] != 0.0 \
                and abs(U[2 * k] - thr) <= 1e-9 * thr:
            U[2 * k] = thr + math.copysign(1e-9 * thr, U[2 * k + 1])
        return U

    def _x0(self, initial: InitialState, inputs: Mapping[str, Profile]) -> np.ndarray:
        names = self.model.state_names
        X = np.zeros(self.nx)
        X[names.index("x")] = initial.x
        if "V_x" in names:
            omega = initial.wheel_speed
            if omega is None:
                omega = initial.speed / self.params.tire_radius
            X[names.index("V_x")] = initial.speed
            X[names.index("Omega")] = omega
        if "Omega_t" in names:
            if self.params.w_start is not None:
                X[names.index("Omega_t")] = self.params.w_start
            elif "Omega" in names:
                X[names.index("Omega_t")] = X[names.index("Omega")]
            else:
                X[names.index("Omega_t")] = inputs["Omega"].value(0.0) if "Omega" in inputs else 0.0
        return X

    def _check_plausible(self, initial: InitialState, inputs: Mapping[str, Profile]) -> None:
        """Refuse inputs and initial speeds no physical scenario has (they would only exhaust the solver)."""
        checks: list[tuple[str, str, tuple[float, ...]]] = [
            ("initial speed V_x", "V_x", (initial.speed,)),
            ("initial wheel speed Omega", "Omega", (initial.wheel_speed or 0.0,))]
        names = {"T": "torque demand T", "N": "normal force N", "mu_s": "mu_s", "mu_k": "mu_k",
                 "V_x": "rig speed V_x", "Omega": "rig wheel speed Omega"}
        checks += [(names.get(ch, ch), ch, prof.values) for ch, prof in inputs.items()]
        for label, ch, values in checks:
            bound = PLAUSIBLE.get(ch)
            worst = max((abs(v) for v in values), default=0.0)
            if bound is not None and worst > bound:
                raise ScenarioError(f"{label} = {worst:.6g} (SI) is beyond the plausible range +/- {bound:g}; "
                                    f"check its value and unit")

    # -- the run --------------------------------------------------------------------------
    def run(
        self,
        initial: InitialState,
        inputs: Mapping[str, Profile],
        t_end: float,
        dt_out: float,
        *,
        controller: Controller | None = None,
        sample_time: float | None = None,
    ) -> SimulationResult:
        """Simulate from t = 0 to ``t_end`` with outputs every ``dt_out``.

        Parameters
        ----------
        initial : InitialState
        inputs : mapping of channel name to Profile
            ``"T"`` axle torque demand [N*m], ``"N"`` normal force [N],
            ``"mu_s"``/``"mu_k"`` (physical-signal friction), and on the rig
            ``"V_x"`` [m/s] and ``"Omega"`` [rad/s]. Profiles over distance
            must also have been given to the plant.
        t_end, dt_out : float
            Stop time and output step [s].
        controller : callable, optional
            Called at every sample with (t, measurement); its torque is held
            until the next sample (zero-order hold).
        sample_time : float, optional
            The controller's sample time [s].

        Returns
        -------
        SimulationResult

        Raises
        ------
        ExtrapolationError
            The slip left the friction table under Error extrapolation.
        SolverError
            IDAS failed, the mode machine could not settle, the work bound was
            reached, or a physical invariant was violated.
        RunInterrupted
            Ctrl-C.

        Each carries what was computed up to it as ``error.partial_result``
        (``success=False``, the reason as its message).
        """
        if not (t_end > 0 and dt_out > 0 and math.isfinite(t_end) and math.isfinite(dt_out)):
            raise ValueError("t_end and dt_out must be finite and > 0")
        self._check_plausible(initial, inputs)
        grid = self._grid(t_end, dt_out)
        n = len(grid)
        # Ctrl-C noted, and acted on at the next stretch or segment (tiremodel.interrupts: inside an IDAS call it
        # would become the call's failure, which the retries take for a hard step)
        with InterruptNote() as interrupt:
            # rows as contiguous columns (column-major), as CasADi reads and writes them
            run = _Run(grid, np.empty((self.nx, n), order="F"), np.empty((self.nu, n), order="F"), np.empty(n),
                       EventLog(), time.perf_counter(), interrupt)
            try:
                self._simulate(run, initial, inputs, t_end, controller, sample_time)
                interrupt.check()
            except (TireModelError, KeyboardInterrupt) as exc:
                t_last = float(run.grid[run.row - 1]) if run.row else 0.0
                err = exc if isinstance(exc, TireModelError) else RunInterrupted(
                    f"interrupted at t = {t_last:.6g} s", t_last)
                err.partial_result = self._result(run, False, str(err))
                if err is exc:
                    raise
                raise err from None
        result = self._result(run, run.log.error is None, str(run.log.error or ""))
        if run.log.error is not None:
            run.log.error.partial_result = result
            raise run.log.error
        try:
            check_invariants(result, self.params)
        except SolverError as err:
            result.success, result.message = False, str(err)
            err.partial_result = result
            raise
        return result

    def _grid(self, t_end: float, dt_out: float) -> np.ndarray:
        """The output times [s]: every ``dt_out`` to 12 significant digits, and ``t_end`` (the last grid, kept)."""
        key = (t_end, dt_out)
        if self._last_grid[0] != key:
            n_out = int(math.floor(t_end / dt_out + 1e-9))
            grid = _round_significant(np.arange(n_out + 1) * dt_out)
            if grid[-1] < t_end - 1e-12:
                grid = np.append(grid, t_end)
            grid.setflags(write=False)  # a run that stops early writes its stop time into a copy
            self._last_grid = (key, grid)
        return self._last_grid[1]

    def _simulate(self, run: _Run, initial: InitialState, inputs: Mapping[str, Profile], t_end: float,
                  controller: Controller | None, sample_time: float | None) -> None:
        grid, log = run.grid, run.log
        breaks = {0.0, t_end}
        for prof in inputs.values():
            if prof.basis is Basis.TIME:
                breaks.update(b for b in prof.breaks() if 0.0 < b < t_end)
        normal = inputs.get("N")
        if normal is not None and normal.basis is Basis.TIME:
            # N_eff jumps where N crosses the engagement threshold: restart IDAS there
            breaks.update(b for b in normal.crossings(self.params.F_vertical_threshold) if 0.0 < b < t_end)
        if controller is not None:
            if not sample_time or sample_time <= 0:
                raise ValueError("a controller needs a sample_time > 0")
            n_samples = int(math.ceil(t_end / sample_time - 1e-9))
            breaks.update(k * sample_time for k in range(n_samples) if k * sample_time < t_end)
        if self.model.stop_when_stopped and initial.speed <= 0.0 and len(grid) > 1:
            breaks.add(float(grid[1]))  # "the first t > 0 with V_x <= 0": look again after one output step
        bounds = sorted(breaks)
        i_x = self.model.index("x")
        held: float | None = 0.0 if controller is not None else None
        X = self._x0(initial, inputs)
        # within a segment the pieces over time are the segment's (their time runs from its start); only the
        # pieces over distance change, with x
        log.inputs_at = lambda tau, Xs: self._inputs(inputs, log.t_segment, float(Xs[i_x]), held)
        i_stop = self.machine.index(Transition.STOP)
        for s, (ta, tb) in enumerate(zip(bounds[:-1], bounds[1:])):
            run.interrupt.check()
            log.t_segment = ta
            # a run that starts at rest or backwards is judged stopped only from its first output step on
            log.disarmed = frozenset({i_stop}) if s == 0 and i_stop is not None and initial.speed <= 0 else frozenset()
            if controller is not None and _is_sample(ta, sample_time):
                # the controller measures the state as the plant has it: at t0 its modes settled under the torque
                # held so far (on a log of its own: the run's t0 is settled below, under the controller's torque),
                # not the state vector's defaults (a wheel held by the brake: a car rolling down a slope read 0)
                seen = X if s else self.machine.initial(EventLog(t0=log.t0, t_segment=ta, inputs_at=log.inputs_at,
                                                                 disarmed=log.disarmed),
                                                        X, self._inputs(inputs, ta, X[i_x], held))[0]
                held = float(controller(ta, self.measure(seen, self._inputs(inputs, ta, X[i_x], held))))
                if not math.isfinite(held):
                    raise SolverError(f"t = {ta:.6g} s: the controller returned a torque of {held}", ta)
            U = self._inputs(inputs, ta, X[i_x], held)
            X, U = self.machine.initial(log, X, U) if s == 0 else self.machine.settle_at_step(log, X, U)
            if log.stop is not None:
                self._store_stop(run, U)
                return
            # the points of this segment: output rows in (ta, tb) (tb itself at the end of the run),
            # subdivided so that the guards are looked at every check_step at least
            if run.row < len(grid) and abs(grid[run.row] - ta) <= 1e-9:
                # a row at the segment's start shows the state after the input's step (right-continuous)
                U_row = self._inputs(inputs, ta, X[i_x], held, nudge=False)
                U_row[-2:] = U[-2:]
                run.store(X[:, None], U_row, np.zeros(1), np.zeros(1, dtype=int))
            end = tb + 1e-12 if s == len(bounds) - 2 else tb - 1e-9
            last = int(np.searchsorted(grid, end, side="right"))
            points, is_row = self._points(grid[run.row:last] - ta, tb - ta)
            X = self._integrate(run, X, U, points, is_row)
            if log.stop is not None:
                return

    def _points(self, rows: np.ndarray, length: float) -> tuple[np.ndarray, np.ndarray]:
        """Detection points of a segment [s since its start] and which of them are output rows.

        The output rows in the segment and its end, each gap split evenly so
        that no two points are more than ``check_step`` apart.
        """
        ends = np.asarray(rows, dtype=float)
        if not len(ends) or abs(ends[-1] - length) > 1e-12:
            ends = np.append(ends, length)
            flags = np.ones(len(ends), dtype=bool)
            flags[-1] = False
        else:
            flags = np.ones(len(ends), dtype=bool)
        starts = np.concatenate([[0.0], ends[:-1]])
        step = min(self.options.check_step, self.model.natural_period / 20)
        if (ends - starts).max() <= step * (1 + 1e-9):  # one part each (no gap beyond a step)
            return ends, flags
        parts = np.maximum(1, np.ceil((ends - starts) / step - 1e-9)).astype(int)
        owner = np.repeat(np.arange(len(ends)), parts)
        j = np.arange(len(owner)) - np.repeat(np.cumsum(parts) - parts, parts) + 1  # 1..parts within each gap
        points = starts[owner] + (ends - starts)[owner] * j / parts[owner]
        last = j == parts[owner]
        points[last] = ends[owner[last]]
        return points, flags[owner] & last

    def _integrate(self, run: _Run, X: np.ndarray, U: np.ndarray, points: np.ndarray,
                   is_row: np.ndarray) -> np.ndarray:
        """Integrate one segment through ``points``, handling every guard crossing on the way."""
        log, machine = run.log, self.machine
        pos = 0.0
        Z = self.machine.z(0.0, X, U)
        offsets = machine.offsets(log)  # (the disarmed guards change only from one segment to the next)
        runs = _gap_runs(points)
        i = 0
        while i < len(points):
            run.interrupt.check()
            h = points[i] - pos
            if h <= 1e-13 * max(1.0, abs(pos)):  # a crossing located on a point: the point shows the new state
                run.store(X[:, None], U, np.array([pos]), np.flatnonzero(is_row[i:i + 1]))
                i += 1
                continue
            # the stretch's states with the start as column 0, and its times
            P, Q = self._stretch(run, self._equal_steps(runs, i, h), X, Z, U, pos, h)
            n = P.shape[1] - 1
            ts = pos + h * np.arange(n + 1)
            ts[0], ts[-1] = pos, points[i + n - 1]
            while True:  # the stretch, then what is left of it after a transition that keeps the equations
                j, right, g_left = self._first_crossed(run, U, ts, P, Q, offsets)
                rows = is_row[i:i + j]
                run.store(P[:, 1:], U, ts[1:], slice(0, j) if rows.all() else np.flatnonzero(rows))
                if j == n:
                    X, Z, pos = P[:, -1], Q[:, -1], points[i + n - 1]
                    i += n
                    break
                # a guard crossed between point j - 1 (or pos) and ``right`` (point j, or a dip before it):
                # locate it, settle, restart there
                left = (ts[j], P[:, j], Q[:, j])
                pos, X_past = self._locate(run, left, g_left, right, U, offsets)
                i += j
                run.stats["crossings"] += 1
                self._bound_work(run, log.t_segment + pos)
                X, U_after = machine.settle(log, pos, X_past, U)
                if log.stop is not None:
                    self._store_stop(run, U_after)
                    return X
                Z = self.machine.z(pos, X, U_after)
                if U_after is U and pos < ts[j + 1] - 1e-13 * max(1.0, abs(pos)) \
                        and self._same_equations(X_past, X):
                    # only the armed guards changed (the band entered or left): the stretch's points past the
                    # crossing were integrated with the equations of the new mode, so IDAS need not restart;
                    # they are looked at again with the new mode's guards
                    ts = np.concatenate([[pos], ts[j + 1:]])
                    P, Q = np.column_stack([X, P[:, j + 1:]]), np.column_stack([Z, Q[:, j + 1:]])
                    P[machine.i_mode] = X[machine.i_mode]
                    n -= j
                    run.stats["kept_stretches"] += 1
                    continue
                U = U_after
                break
        return X

    def _same_equations(self, before: np.ndarray, after: np.ndarray) -> bool:
        """Whether a transition from state ``before`` to ``after`` leaves the plant's DAE as it was.

        The DAE reads the tire mode only as traction or not and as the side of
        the slip (tiremodel.plants): entering or leaving the band changes the
        armed guards, not the equations. Every other state must be unchanged.
        """
        im = self.machine.i_mode
        a, b = float(before[im]), float(after[im])
        if (abs(a) < 0.5) != (abs(b) < 0.5) or (a > 0) != (b > 0):
            return False
        changed = before != after
        changed[im] = False
        return not changed.any()

    def _bound_work(self, run: _Run, t_abs: float) -> None:
        """Refuse a run whose crossings pile up: Zeno chatter, or more than ``max_events`` in all."""
        recent = run.recent_crossings
        recent.append(t_abs)
        if len(recent) == recent.maxlen and recent[-1] - recent[0] <= ZENO_SPAN * max(1.0, abs(t_abs)):
            reasons = sorted({e.reason for e in run.log.events[-20:]})
            raise SolverError(
                f"t = {t_abs:.6g} s: {recent.maxlen} guard crossings within {recent[-1] - recent[0]:.3g} s: the tire "
                f"chatters without end (Zeno) between {', '.join(reasons) or 'its modes'}; the scenario drives the "
                f"stick/slip machine where it has no solution that moves on", t_abs, "Zeno chatter")
        if run.stats["crossings"] > self.options.max_events:
            raise SolverError(f"t = {t_abs:.6g} s: more than {self.options.max_events} guard crossings in one "
                              f"run; the inputs make the tire chatter", t_abs, "too many events")

    def _first_crossed(self, run: _Run, U: np.ndarray, ts: np.ndarray, P: np.ndarray, Q: np.ndarray,
                       offsets: np.ndarray) -> tuple[int, tuple[float, np.ndarray, np.ndarray, float], float]:
        """The first point of a stretch where a guard has crossed, and the crossed state to locate it from.

        ``ts``, ``P`` and ``Q`` are the times, X and Z of the stretch's start
        (column 0) and of its points. Returns ``(j, (t, X, Z, g), g_j)``: point
        j (counted from 0 after the start: column j + 1) is the first at or
        before which a guard crossed, (t, X, Z) a state past the crossing (point
        j itself, or the bottom of a dip between points j - 1 and j) and g the
        smallest guard there, g_j the smallest guard at the point before (column
        j); ``j = len(ts) - 1`` when nothing crossed. A dip is a guard that goes
        below zero and back between two points: it shows on the cubic Hermite
        interpolant of the smallest guard through its values and rates at the
        points, and is confirmed by integrating to the interpolant's lowest
        point.
        """
        n, tol = len(ts) - 1, self.options.guard_tol
        X0 = P[:, 0]
        g, rate = self._guards_at(X0, U, ts, P, offsets)
        if n == 1:  # one step (the part of a step to the next row, mostly): the same tests on two numbers
            g0, g1 = float(g[0]), float(g[1])
            if g1 < -tol:
                return 0, (float(ts[1]), P[:, 1], Q[:, 1], g1), g0
            if _dip_bound(g0, g1, ts[1] - ts[0], float(rate[0]), float(rate[1])) >= -tol:
                return 1, (float(ts[1]), P[:, 1], Q[:, 1], g1), g0
        crossed = g[1:] < -tol
        j_cross = int(crossed.argmax()) if crossed.any() else n
        # the interpolant on the intervals up to the first crossing, at a few interior points; only where it can
        # dip at all (_dip_bound)
        h = np.diff(ts[: j_cross + 1])
        if j_cross and _dip_bound(g[: j_cross + 1].min(), np.inf, 2 * h.max(), np.abs(rate[: j_cross + 1]).max(),
                                  0.0) >= -tol:  # (the bound of every interval at once: no interval can dip)
            dips = np.zeros(0, dtype=bool)
        else:
            dips = _dip_bound(g[:j_cross], g[1: j_cross + 1], h, rate[:j_cross], rate[1: j_cross + 1]) < -tol
        if dips.any():
            k = np.flatnonzero(dips)
            s, (b00, b10, b01, b11) = _DIP_POINTS, _DIP_BASIS
            hk = h[k]
            cubic = b00 * g[k] + b10 * (hk * rate[k]) + b01 * g[k + 1] + b11 * (hk * rate[k + 1])
            for i in np.flatnonzero((cubic < -tol).any(axis=0)):
                c = int(k[i])
                t_dip = ts[c] + h[c] * s[int(np.argmin(cubic[:, i])), 0]
                xd, zd = self._call(run, 1, P[:, c], Q[:, c], U, ts[c], t_dip - ts[c], location=True)
                g_dip = float(self._guards_at(X0, U, np.array([t_dip]), xd, offsets)[0][0])
                if g_dip < -tol:
                    run.stats["dips"] += 1
                    return int(c), (float(t_dip), xd[:, 0], zd[:, 0], g_dip), float(g[c])
        j = min(j_cross + 1, n)
        return j_cross, (float(ts[j]), P[:, j], Q[:, j], float(g[j])), float(g[j_cross])

    def _guards_at(self, X: np.ndarray, U: np.ndarray, ts: np.ndarray, xs: np.ndarray,
                   offsets: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """The smallest guard armed in the discrete state of ``X`` and its rate, at the points (ts, xs).

        """
        g, rate = self._guard_min(X)(len(ts), ts, xs, U, offsets)
        return g[0], rate[0]

    def _equal_steps(self, runs: tuple[np.ndarray, np.ndarray], i: int, h: float) -> int:
        """How many points from ``i`` on are ``h`` apart (up to ``chunk``): what one IDAS call can take.

        ``runs`` is :func:`_gap_runs` of the segment's points.
        """
        gaps, changes = runs
        limit = min(self.options.chunk, len(gaps) + 1 - i)
        if i >= len(gaps) or abs(gaps[i] - h) > 1e-9 * h:
            return 1
        k = int(np.searchsorted(changes, i, side="right"))
        return min(limit, (int(changes[k]) if k < len(changes) else len(gaps)) - i + 1)

    def _stretch(self, run: _Run, m: int, X: np.ndarray, Z: np.ndarray, U: np.ndarray, pos: float,
                 h: float) -> tuple[np.ndarray, np.ndarray]:
        """X and Z at the start and at up to ``m`` steps of ``h`` from ``pos``, in one IDAS call (as columns).

        The arrays may be views of the integrator's buffers, valid until that
        integrator is called again (a stretch of the same size and start; a
        location call never uses a stretch's integrator).

        Integrators are built for few sizes (:func:`~tiremodel.kernels.call_size`),
        so the call is made over the next size up and the steps past ``m`` are
        dropped (at most an eighth more, on the current inputs' piece: one
        call instead of several restarts). If that call fails, the steps past
        ``m`` may be why: it is made again over the size down (with the
        retries of :meth:`_call`), which may return fewer than ``m`` steps.
        """
        n = call_size(m, up=True)
        if n > m:
            built = len(self._integrators)
            try:
                calc_ic, first = self._starts(h)[0]
                out = self.stepper(n, calc_ic, 0, first)(X, Z, _params(pos, h, U))
                run.stats["integrator_calls"] += 1
                return out[0][:, :m + 1], out[1][:, :m + 1]  # (views of the integrator's buffers: no copy)
            except RuntimeError:
                run.stats["failed_calls"] += 1
            finally:
                run.stats["integrators_built"] += len(self._integrators) - built
        return self._call(run, call_size(m), X, Z, U, pos, h, start=True)

    def _locate(self, run: _Run, left: tuple[float, np.ndarray, np.ndarray], g_left: float,
                right: tuple[float, np.ndarray, np.ndarray, float], U: np.ndarray,
                offsets: np.ndarray) -> tuple[float, np.ndarray]:
        """The first guard crossing in (left, right]: its time and the state just past it.

        ``left`` is (t, X, Z) and ``right`` (t, X, Z, g); ``g_left`` and ``g``
        are the smallest armed guard (plus its offset) at the two.

        The crossing is first estimated on the cubic Hermite interpolant of the
        states at the two points (their derivatives from the DAE), then
        bracketed by one IDAS integration from the left point with an output a
        hair either side of the estimate. When the interpolant misjudges it, regula falsi
        (Illinois) on IDAS's solution finds it in what is left of the bracket.
        Either way the state returned has crossed.
        """
        tol = self.options.guard_tol
        ta, Xa, Za = left
        gmin = self._guard_min(Xa)

        def f(X: np.ndarray, tau: float) -> float:
            return float(gmin(1, tau, X, U, offsets)[0][0, 0]) + tol  # (the rate, its second output, unused)

        t_right, X_right, Z_right, g_right = right
        fa = g_left + tol
        if fa < 0:  # the left point has crossed already (only at a restart on an input jump): it is the event
            return ta, Xa
        tb, fb, Xb = t_right, g_right + tol, X_right
        width = tb - ta
        t_est = self._hermite_root(ta, Xa, Za, tb, X_right, Z_right, U, offsets, fa, fb)
        if t_est is not None:
            # a bracket [t_lo, t_hi] of width delta..2*delta about the estimate, both ends from one IDAS call (time_tol
            # however wide the interval: a bracket of 1e-7 of a 10 ms interval put a breakaway 1 ns late, Omega
            # 1e-7 rad/s off)
            delta = self.options.time_tol * max(1.0, abs(run.log.t_segment + tb))
            t_hi = min(tb, t_est + delta)
            if self._band_exit in self._armed[self._discrete(Xa)]:
                # leaving the band changes only the armed guards (the equations stay, so IDAS goes on past it,
                # _same_equations): the interpolant's state just past its estimate will do, if that is the guard
                X_hi = self._kernels["hermite_state"](1, (t_hi - ta) / width, ta, width, Xa, Za, X_right, Z_right,
                                                      U)[0][:, 0]
                if self.machine.crossed(t_hi, X_hi, U, run.log) == [self._band_exit]:
                    return t_hi, X_hi
            narrow = max(1, math.ceil(math.log2((t_hi - ta) / (2 * delta))))
            t_lo = t_hi - (t_hi - ta) * 2.0**-narrow
            X_lo, X_hi = self._bracket(run, Xa, Za, U, ta, t_hi, narrow)
            f_hi = f(X_hi, t_hi)
            if f_hi < 0:
                f_lo = f(X_lo, t_lo)
                if f_lo >= 0:
                    return t_hi, X_hi
                tb, fb, Xb = t_lo, f_lo, X_lo  # crossed earlier than the interpolant said
            else:
                ta, fa = t_hi, f_hi
        return self._illinois(run, left, (ta, fa), (tb, fb, Xb), U, f)

    def _bracket(self, run: _Run, X: np.ndarray, Z: np.ndarray, U: np.ndarray, ta: float, tb: float,
                 narrow: int) -> tuple[np.ndarray, np.ndarray]:
        """The states at tb - (tb - ta) * 2**-narrow and at tb, integrating from (ta, X, Z) in one IDAS call.

        When that call fails, each is integrated on its own (:meth:`_call`, with its retries).
        """
        built = len(self._integrators)
        try:
            calc_ic, first = self._starts(tb - ta, location=True)[0]
            out = self.stepper(2, calc_ic, narrow, first)(X, Z, _params(ta, tb - ta, U))
            run.stats["location_calls"] += 1
            return out[0][:, 0].copy(), out[0][:, 1].copy()
        except RuntimeError:
            run.stats["failed_calls"] += 1
        finally:
            run.stats["integrators_built"] += len(self._integrators) - built
        t_lo = tb - (tb - ta) * 2.0**-narrow
        return (self._call(run, 1, X, Z, U, ta, t_lo - ta, location=True)[0][:, 0],
                self._call(run, 1, X, Z, U, ta, tb - ta, location=True)[0][:, 0])

    def _hermite_root(self, ta: float, Xa: np.ndarray, Za: np.ndarray, tb: float, Xb: np.ndarray, Zb: np.ndarray,
                      U: np.ndarray, offsets: np.ndarray, fa: float, fb: float) -> float | None:
        """Where the smallest guard first crosses on the cubic Hermite interpolant of the states; None if not found.

        ``fa`` and ``fb`` are the guard (plus ``guard_tol``: crossed below 0) at
        the two ends. The first crossing is bracketed by rounds of 32 points on
        the interpolant (each one call of :meth:`_hermite_guard`'s kernel), each
        round within the bracket the last one left (1/33 of it), and found by
        linear interpolation in the last (a bracket of 3e-5 of the interval: the
        interpolation's error is some 1e-9 of it, far inside the bracket the
        estimate gets on IDAS's solution).
        """
        h, tol = tb - ta, self.options.guard_tol
        kernel = self._kernels[("hermite", self._armed[self._discrete(Xa)])]
        lo, f_lo, hi, f_hi = 0.0, fa, 1.0, fb
        for _ in range(_ROOT_ROUNDS):
            s = lo + (hi - lo) * _ROOT_GRID
            g = kernel(len(s), s, ta, h, Xa, Za, Xb, Zb, U, offsets)[0][0] + tol
            below = np.flatnonzero(g < 0)
            if below.size:
                k = int(below[0])
                hi, f_hi = float(s[k]), float(g[k])
                if k:
                    lo, f_lo = float(s[k - 1]), float(g[k - 1])
            else:
                lo, f_lo = float(s[-1]), float(g[-1])
        if not (f_lo >= 0 > f_hi):
            return None
        return ta + (lo + (hi - lo) * f_lo / (f_lo - f_hi)) * h

    def _illinois(self, run: _Run, left: tuple[float, np.ndarray, np.ndarray], a: tuple[float, float],
                  b: tuple[float, float, np.ndarray], U: np.ndarray,
                  f: Callable[[np.ndarray, float], float]) -> tuple[float, np.ndarray]:
        """Regula falsi (Illinois) on IDAS's solution in the bracket a (not crossed) .. b (crossed)."""
        (ta, fa), (tb, fb, Xb) = a, b

        def evaluate(tm: float) -> tuple[float, np.ndarray]:
            xs, _ = self._call(run, 1, left[1], left[2], U, left[0], tm - left[0], location=True)
            return f(xs[:, 0], tm), xs[:, 0]

        tb, Xb, _ = illinois(evaluate, ta, fa, tb, fb, Xb,
                             self.options.time_tol * max(1.0, abs(run.log.t_segment + tb)), clamp=0.01)
        return tb, Xb

    def _call(self, run: _Run, n: int, X: np.ndarray, Z: np.ndarray, U: np.ndarray, pos: float, h: float,
              location: bool = False, depth: int = 0, start: bool = False) -> tuple[np.ndarray, np.ndarray]:
        """One IDAS call over ``n`` steps of length ``h`` from segment time ``pos``: X and Z after each.

        ``start``: the start as column 0 too.

        The attempts start IDAS as :meth:`_starts` orders them (a stretch from
        consistent derivatives, then from zero ones; a location call the other
        way round). A failed call of several steps is redone
        step by step, and a failed single step in halves, at most
        ``MAX_RETRY_DEPTH`` deep; every failed
        attempt is counted in the run's statistics, and the last is reported.
        """
        built = len(self._integrators)
        try:
            for calc_ic, first in self._starts(h, location):
                try:
                    out = self.stepper(n, calc_ic, 0, first)(X, Z, _params(pos, h, U))
                    run.stats["location_calls" if location else "integrator_calls"] += 1
                    cols = slice(0 if start else 1, None)
                    return out[0][:, cols].copy(), out[1][:, cols].copy()
                except RuntimeError as exc:
                    run.stats["failed_calls"] += 1
                    error = exc
        finally:
            run.stats["integrators_built"] += len(self._integrators) - built
        if depth >= MAX_RETRY_DEPTH:
            t_fail = run.log.t_segment + pos
            lines = [ln.strip() for ln in str(error).strip().splitlines() if ln.strip()]
            msg = lines[-1] if lines else "IDAS failed"
            raise SolverError(f"t = {t_fail:.6g} s: IDAS failed: {msg}", t_fail, msg) from None
        parts, length = (n, h) if n > 1 else (2, h / 2)
        xs, zs = np.zeros((self.nx, parts + 1)), np.zeros((2, parts + 1))
        xs[:, 0], zs[:, 0] = X, Z
        for j in range(1, parts + 1):
            xj, zj = self._call(run, 1, X, Z, U, pos, length, location, depth + 1)
            X, Z = xj[:, 0], zj[:, 0]
            xs[:, j], zs[:, j] = X, Z
            pos += length
        keep: slice | list[int] = slice(0 if start else 1, None) if n > 1 else ([0, -1] if start else [-1])
        return xs[:, keep], zs[:, keep]

    def _store_stop(self, run: _Run, U: np.ndarray) -> None:
        """The last row at the instant the run ended (the stop, or the error stop)."""
        assert run.log.stop is not None
        t_stop, X_stop = run.log.stop
        i = min(run.row, len(run.grid) - 1)
        if i < run.row:  # the grid is full: the stop replaces the last row
            run.row -= 1
        run.grid = run.grid.copy()
        run.grid[i] = t_stop
        tau = t_stop - run.log.t_segment
        run.store(X_stop[:, None], U, np.array([tau]), np.zeros(1, dtype=int))

    def measure(self, X: np.ndarray, U: np.ndarray) -> dict[str, float]:
        """What a sampled controller can be given: the state by name, ``a_x`` and the current inputs.

        ``a_x`` is the hub's acceleration dV_x/dt [m/s^2] in the current mode
        (the quarter car's own equations). The inputs are the plant's channels
        (the road included): a controller that may not know the road is given
        only what :mod:`mpc` lets it see.
        """
        m = {name: float(v) for name, v in zip(self.model.state_names, X)}
        m.update({ch: float(U[2 * k]) for k, ch in enumerate(self.model.channels)
                  if ch not in self.model.distance_channels})
        info = self.machine.info(0.0, X, U)
        for ch in self.model.distance_channels:
            m[ch] = float(U[2 * self._channel[ch]] + U[2 * self._channel[ch] + 1] * info["x"])
        m["a_x"] = info["a_x"]
        return m

    def _result(self, run: _Run, success: bool, message: str) -> SimulationResult:
        n = run.row
        names = self.model.state_names
        Xo, Uo, To = run.Xo[:, :n], run.Uo[:, :n], run.To[:n]
        sig: dict[str, np.ndarray] = {"t": np.array(run.grid[:n], dtype=float)}
        table = self._kernels["outputs"](n, To, Xo, Uo) if n else [np.zeros((1, 0))] * len(self._output_names)
        vals = {name: row[0] for name, row in zip(self._output_names, table)}
        stored = vals.pop("E_stored")
        sig.update(vals)
        states = np.array(Xo, order="C")  # one copy: each state a contiguous row
        for name, row in zip(names, states):
            if name not in ("tire_mode", "brake"):
                sig[name] = row
        codes = np.rint(states[names.index("tire_mode")]).astype(int)
        if n and not (_MODE_CODES[0] <= codes.min() and codes.max() <= _MODE_CODES[-1]):  # pragma: no cover
            raise SolverError(f"internal tire mode codes {sorted(set(codes.tolist()))} are not TireMode codes")
        sig["mode"] = np.sign(codes)
        sig["brake"] = np.rint(states[names.index("brake")]).astype(int)
        sig["E_stored"] = stored
        if "V_x" not in names:
            sig["V_x"], sig["Omega"] = vals["V_x"], vals["Omega"]
        columns = list(RESULT_COLUMNS) + [c for c in ("u", "Omega_t") if c in names] + list(EXTRA_COLUMNS)
        if "Omega_t" not in names:
            sig.pop("Omega_t", None)
        diagnostics = {"corrected_rows": int(np.count_nonzero(vals["corrected"] > 0.5)) if "corrected" in vals else 0}
        stats: dict[str, Any] = dict(run.stats)
        stats["events"] = len(run.log.events)
        stats["wall_time_s"] = time.perf_counter() - run.wall
        return SimulationResult(sig, list(run.log.events), stats, success, message, diagnostics, tuple(columns))


def illinois(evaluate: Callable[[float], tuple[float, Any]], a: float, fa: float, b: float, fb: float,
             payload: Any, width: float, clamp: float, max_iter: int = 80) -> tuple[float, Any, bool]:
    """Regula falsi with the Illinois modification on a bracket a (fa >= 0) .. b (fb < 0).

    Parameters
    ----------
    evaluate : callable
        t -> (f(t), payload): the function and what to keep with a crossed point.
    a, fa, b, fb : float
        The bracket and the function's values at its ends.
    payload : any
        What belongs to b.
    width : float
        The bracket width at which to stop.
    clamp : float
        A trial point stays this fraction of the bracket away from its ends.

    Returns
    -------
    b : float
        The crossed end of the final bracket.
    payload : any
        Its payload.
    converged : bool
        False when ``max_iter`` trials did not shrink the bracket to ``width``.
    """
    kept = 0  # +1 / -1: the right / left end was kept last time (Illinois halves a twice-kept end's value)
    for _ in range(max_iter):
        if b - a <= width:
            return b, payload, True
        m = b - fb * (b - a) / (fb - fa) if fb != fa else 0.5 * (a + b)
        m = min(max(m, a + clamp * (b - a)), b - clamp * (b - a))
        fm, pm = evaluate(m)
        if fm < 0:
            b, fb, payload = m, fm, pm
            fa = fa / 2 if kept == -1 else fa
            kept = -1
        else:
            a, fa = m, fm
            fb = fb / 2 if kept == 1 else fb
            kept = 1
    return b, payload, b - a <= width


def _dip_bound(g_a: Any, g_b: Any, h: Any, rate_a: Any, rate_b: Any) -> Any:
    """A lower bound of the cubic Hermite through (g_a, rate_a) and (g_b, rate_b) over an interval of h [s].

    On [0, 1] the cubic stays above min(g_a, g_b) - 4/27 * (|m_a| + |m_b|), m = h * rate (its Hermite basis
    functions for the slopes reach 4/27 at most): where this bound is not below zero, the interpolant cannot dip.
    Numbers or arrays (intervals elementwise).
    """
    return np.minimum(g_a, g_b) - (4 / 27) * h * (np.abs(rate_a) + np.abs(rate_b))


def _gap_runs(points: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The gaps between consecutive points, and the indices k where gap k differs from gap k - 1 (1e-9 relative)."""
    gaps = np.diff(points)
    return gaps, np.flatnonzero(np.abs(gaps[1:] - gaps[:-1]) > 1e-9 * gaps[:-1]) + 1


def _params(pos: float, h: float, U: np.ndarray) -> np.ndarray:
    """The integrators' parameter vector: segment time at the call's start [s], step [s], the inputs' piece."""
    p = np.empty(2 + len(U))
    p[0], p[1], p[2:] = pos, h, U
    return p


_MODE_CODES = sorted(int(m) for m in TireMode)
assert _MODE_CODES == list(range(_MODE_CODES[0], _MODE_CODES[-1] + 1))  # an interval: a code is valid if inside it

_ROOT_GRID = np.linspace(0.0, 1.0, 34)[1:-1]
"""Where a round of the crossing's estimate looks at the interpolant (fractions of the bracket)."""

_ROOT_ROUNDS = 3
"""Rounds of the crossing's estimate on the interpolant (each narrows the bracket 33 times)."""

_DIP_POINTS = np.linspace(0.0, 1.0, 10)[1:-1, None]
"""Where the interpolant of the smallest guard is looked at between two detection points (fractions)."""

_DIP_BASIS = (2 * _DIP_POINTS**3 - 3 * _DIP_POINTS**2 + 1, _DIP_POINTS**3 - 2 * _DIP_POINTS**2 + _DIP_POINTS,
              3 * _DIP_POINTS**2 - 2 * _DIP_POINTS**3, _DIP_POINTS**3 - _DIP_POINTS**2)
"""The cubic Hermite basis at those points: the weights of g_a, h*rate_a, g_b and h*rate_b."""


def _round_significant(values: np.ndarray, digits: int = 12) -> np.ndarray:
    """``values`` to ``digits`` significant digits, as the nearest floats (0.3, not 0.30000000000000004)."""
    mag = np.floor(np.log10(np.maximum(np.abs(values), 1e-300)))
    decimals = np.clip(digits - 1 - mag, 0, 22)
    scale = 10.0 ** decimals
    return np.where(values == 0, 0.0, np.round(values * scale) / scale)


def _is_sample(t: float, sample_time: float | None) -> bool:
    if not sample_time:
        return False
    k = round(t / sample_time)
    return abs(k * sample_time - t) <= 1e-9 * max(1.0, t)
