"""The hybrid simulator: the stick/slip mode machine on CasADi's IDAS with events.

How a run goes (tire-model.md, sections 6 and 11):

1. The time axis is cut into segments at every breakpoint of an input profile
   over time (and, in closed loop, at every controller sample). Within a
   segment every input is ``value + slope * (t - t_start)``, exact for linear
   and held profiles.
2. At the start of each segment the guards are evaluated here, so that a guard
   an input jump violates switches the mode at that instant (IDAS would not fire
   an indicator that is already negative).
3. Each segment is integrated by IDAS on the output grid. The discrete state
   (tire mode code, brake state) is carried in X; the plant's guards are the
   DAE's zero-crossing indicators; when one crosses zero, IDAS calls the
   transition function, which is :meth:`ModeMachine.settle` — the same code
   that runs at segment starts — and continues from the state it returns.
4. The outputs are evaluated on the grid from the plant's ``outputs`` function.

Integrators are built once per number of output steps and reused (time is
scaled so that one integrator serves any step length); a run builds a handful.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from typing import Any

import casadi as ca
import numpy as np

from .errors import ExtrapolationError, InconsistentStateError, SolverError, TireModelError
from .options import FrictionModel, InitialTractionState
from .parameters import TireParameters
from .plants import BAND_HYSTERESIS, FROZEN, Guard, PlantModel
from .profiles import Basis, Profile
from .results import EXTRA_COLUMNS, RESULT_COLUMNS, Event, SimulationResult

__all__ = ["SolverOptions", "InitialState", "ModeMachine", "HybridSimulator", "public_mode"]

Controller = Callable[[float, dict[str, float]], float]
"""A sampled controller: (t [s], measurement) -> axle torque demand [N*m], held until the next sample."""


@dataclass(frozen=True)
class SolverOptions:
    """IDAS settings of the hybrid simulator.

    Parameters
    ----------
    reltol : float
        Relative tolerance of IDAS.
    abstol_scale : float
        Factor on the per-state absolute tolerances of the plant.
    max_events : int
        Most events IDAS handles in one call.
    chunk : int
        Most output steps integrated in one call.
    guard_tol : float
        A guard (scaled to order one) counts as violated below ``-guard_tol``.
    dense_split : int
        A call of at least this many output steps is first crossed with events
        and a single output; when no guard fired, its rows come from the
        event-free integrator (several times cheaper per row). A large number
        turns this off.
    """

    reltol: float = 1e-9
    abstol_scale: float = 1.0
    max_events: int = 100000
    chunk: int = 1024
    guard_tol: float = 1e-9
    dense_split: int = 16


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


def public_mode(code: float) -> int:
    """Tire mode as written to results: 0 traction, +1/-1 slipping by the sign of v_s."""
    c = int(round(code))
    return 0 if c == 0 else (1 if c > 0 else -1)


def _sign(v: float) -> float:
    return 1.0 if v >= 0 else -1.0


@dataclass
class _RunState:
    """What the transition callback needs to know about the run in progress."""

    t_segment: float = 0.0
    t0: float = 0.0
    events: list[Event] = field(default_factory=list)
    stop: tuple[float, np.ndarray] | None = None
    error: TireModelError | None = None
    transitions: int = 0
    fatal: TireModelError | None = None  # an error that no retry can mend


class ModeMachine:
    """The transitions of tire-model.md, section 6, and of the friction brake.

    ``settle`` is called at t0, at every input discontinuity and by IDAS at
    every zero crossing; it applies the crossed guard's transition, then any
    transition whose guard the new state violates, until none is violated.
    """

    def __init__(self, model: PlantModel, params: TireParameters, options: SolverOptions) -> None:
        self.model = model
        self.params = params
        self.options = options
        self.i_mode = model.index("tire_mode")
        self.i_brake = model.index("brake")
        self.i_v = model.index("V_x") if "V_x" in model.state_names else None
        self.i_w = model.index("Omega") if "Omega" in model.state_names else None
        self.run: _RunState = _RunState()
        self.table_range = (
            (params.slip_vector[0], params.slip_vector[-1]) if params.friction_model is FrictionModel.TABLE
            else (0.0, 0.0)
        )

    # -- numeric views of the plant's functions -------------------------------------------
    def info(self, t: float, X: np.ndarray, U: np.ndarray) -> dict[str, float]:
        out = self.model.info(t=t, X=X, U=U)
        return {k: float(v) for k, v in out.items()}

    def guards(self, t: float, X: np.ndarray, U: np.ndarray) -> np.ndarray:
        return np.asarray(self.model.guards(t, X, U)).ravel()

    def _record(self, t: float, kind: str, before: float, after: float, reason: str, lost: float = 0.0) -> None:
        self.run.events.append(Event(t, kind, public_mode(before), public_mode(after), reason, lost))

    # -- the transitions ------------------------------------------------------------------
    def settle(self, t: float, X: np.ndarray, U: np.ndarray, forced: int | None = None) -> np.ndarray:
        """Return the state after every transition due at segment time ``t``.

        Parameters
        ----------
        t : float
            Time since the start of the current segment [s].
        X : numpy.ndarray
            State before the transitions.
        U : numpy.ndarray
            The segment's inputs.
        forced : int, optional
            Index of the guard IDAS found crossing zero; its transition is
            applied whatever its value now.
        """
        X = np.array(X, dtype=float).ravel()
        n_tire_guards = Guard.FIRST_STEP
        for _ in range(16):
            if int(round(X[self.i_mode])) == FROZEN:
                return X
            if forced is not None:
                k, forced = forced, None
            else:
                g = self.guards(t, X, U)[:n_tire_guards]
                if self.run.t_segment + t > self.run.t0:
                    g[Guard.STOP] -= 2 * self.options.guard_tol  # V_x = 0 exactly ends the run too
                violated = np.flatnonzero(g < -self.options.guard_tol)
                if violated.size == 0:
                    return X
                k = int(violated[0])
            X = self._apply(k, t, X, U)
        t_abs = self.run.t_segment + t
        self.run.fatal = SolverError(
            f"t = {t_abs:.6g} s: the mode machine did not settle after 16 transitions "
            f"(mode {public_mode(X[self.i_mode])}, guards {np.round(self.guards(t, X, U), 6).tolist()})",
            t_abs, "mode chattering")
        raise self.run.fatal

    def _apply(self, k: int, t: float, X: np.ndarray, U: np.ndarray) -> np.ndarray:
        t_abs = self.run.t_segment + t
        code = X[self.i_mode]
        sigma = _sign(code)
        info = self.info(t, X, U)
        if k == Guard.TABLE:
            self.run.error = ExtrapolationError(t_abs, info["S"], self.table_range)
            return self._freeze(t_abs, X, "friction table left")
        if k == Guard.STOP:
            if t_abs > self.run.t0:
                return self._freeze(t_abs, X, "stopped")
            return X
        if k in (Guard.BREAKAWAY, Guard.UNLOAD):
            direction = _sign(info["F_req"])
            X[self.i_mode] = 2 * direction
            reason = "breakaway" if k == Guard.BREAKAWAY else "normal force below threshold"
            self._record(t_abs, "mode", 0, direction, reason)
            return X
        if k == Guard.ENTER_BAND:
            X[self.i_mode] = 2 * sigma
            return self._try_lock(t, t_abs, X, U)
        if k == Guard.LEAVE_BAND:
            X[self.i_mode] = sigma
            return X
        if k == Guard.REVERSE:
            locked = self._try_lock(t, t_abs, X, U)
            if locked[self.i_mode] == 0:
                return locked
            new = self._slip_direction(t, X, U, prefer=-sigma)
            if new is None or new == sigma:
                return X
            self._set_slip(t, X, U, new)
            self._record(t_abs, "mode", sigma, new, "slip reversal")
            return X
        if k == Guard.LOCK:
            return self._try_lock(t, t_abs, X, U)
        if k == Guard.BRAKE_TURN:
            return self._brake_stops_turning(t, t_abs, X, U, info)
        if k == Guard.BRAKE_HOLD:
            torque = info["T"]
            direction = _sign(max(torque, 0.0) - info["T_hold"])
            X[self.i_brake] = direction
            self._record(t_abs, "brake", code, code, "brake releases")
            return X
        return X

    def _slip_direction(self, t: float, X: np.ndarray, U: np.ndarray, prefer: float) -> float | None:
        """The slip side whose slip velocity agrees with it, ``prefer`` first; None if neither does.

        Without tread inertia and with compliance the tread's slip velocity
        depends on the side's kinetic force, (F_req - sigma*F_k)/c, so a side can
        contradict itself; then the tire can only stick.
        """
        trial = X.copy()
        for sigma in (prefer, -prefer):
            trial[self.i_mode] = 2 * sigma
            info = self.info(t, trial, U)
            # at v_s = 0 exactly the side is the one the slip moves into
            moving = info["v_s"] if abs(info["v_s"]) > 1e-12 else info["dv_s"]
            if sigma * moving >= 0:
                return sigma
        return None

    def _set_slip(self, t: float, X: np.ndarray, U: np.ndarray, sigma: float) -> None:
        """Put X in the slipping mode on side ``sigma``, inside or outside the band."""
        X[self.i_mode] = 2 * sigma
        if sigma * self.info(t, X, U)["v_s"] > self.params.v_traction_threshold:
            X[self.i_mode] = sigma

    def _try_lock(self, t: float, t_abs: float, X: np.ndarray, U: np.ndarray) -> np.ndarray:
        """Lock the tire if it is inside the band and the static limit can hold it."""
        if not self.model.can_lock:
            return X
        p = self.params
        before = self.info(t, X, U)
        if abs(before["v_s"]) > p.v_traction_threshold * (1 + BAND_HYSTERESIS):
            return X
        trial = X.copy()
        trial[self.i_mode] = 0.0
        trial = np.asarray(self.model.lock_reset(trial)).ravel()
        after = self.info(t, trial, U)
        if after["N_eff"] <= 0 or abs(after["F_req"]) > after["F_s"]:
            return X
        lost = float(self.model.stored_energy(X)) - float(self.model.stored_energy(trial))
        self._record(t_abs, "mode", X[self.i_mode], 0, "lock", lost)
        return trial

    def _brake_stops_turning(
        self, t: float, t_abs: float, X: np.ndarray, U: np.ndarray, info: dict[str, float]
    ) -> np.ndarray:
        """The wheel's rotation crosses zero: the brake holds it, or it turns the other way."""
        b = X[self.i_brake]
        torque = info["T"]
        if torque < 0:
            trial = X.copy()
            trial[self.i_brake] = 0.0
            trial = np.asarray(self.model.brake_lock(trial)).ravel()
            hold = self.info(t, trial, U)["T_hold"]
            if abs(hold) <= -torque:
                self._record(t_abs, "brake", X[self.i_mode], X[self.i_mode], "brake locks wheel")
                return trial
        X[self.i_brake] = -b
        return X

    def _freeze(self, t_abs: float, X: np.ndarray, reason: str) -> np.ndarray:
        self.run.stop = (t_abs, X.copy())
        self._record(t_abs, "stop", X[self.i_mode], X[self.i_mode], reason)
        X = X.copy()
        X[self.i_mode] = FROZEN
        return X

    # -- the initial state ----------------------------------------------------------------
    def initial(self, X: np.ndarray, U: np.ndarray) -> np.ndarray:
        """Set the initial modes from ``initial_traction_state`` and settle them at t0."""
        p = self.params
        X = X.copy()
        X[self.i_brake] = 0.0 if not self.model.has_brake else 1.0
        if self.model.has_brake and self.i_w is not None:
            X[self.i_brake] = -1.0 if X[self.i_w] < 0 else 1.0
        X[self.i_mode] = 2.0
        v_s = self.info(0.0, X, U)["v_kin"]
        v_tol = p.v_traction_threshold
        if p.initial_traction_state is InitialTractionState.TRACTION and self.model.can_lock:
            if abs(v_s) > v_tol:
                raise InconsistentStateError(
                    f"tire.initial_traction_state = \"{p.initial_traction_state.value}\" but the initial slip velocity "
                    f"r*Omega - V_x = {v_s:.6g} m/s exceeds v_traction_threshold = {v_tol:.6g} m/s; "
                    f"set initial.wheel_speed = \"auto\" or start slipping"
                )
            X[self.i_mode] = 0.0
            X = np.asarray(self.model.lock_reset(X)).ravel()
        else:
            sigma = self._slip_direction(0.0, X, U, prefer=_sign(v_s))
            if sigma is None:  # no slip side is consistent: the tire sticks
                X[self.i_mode] = 0.0
                self._record(self.run.t0, "mode", _sign(v_s), 0, "lock")
            else:
                self._set_slip(0.0, X, U, sigma)
                if abs(X[self.i_mode]) == 2:
                    X = self._try_lock(0.0, self.run.t0, X, U)
        if self.model.has_brake and self.i_w is not None and X[self.i_w] == 0.0 and self.info(0.0, X, U)["T"] < 0:
            X = self._brake_stops_turning(0.0, self.run.t0, X, U, self.info(0.0, X, U))
        return self.settle(0.0, X, U)


class _Transition(ca.Callback):
    """IDAS's transition function: hands the event to the mode machine."""

    def __init__(self, machine: ModeMachine, nx: int, nu: int) -> None:
        ca.Callback.__init__(self)
        self.machine = machine
        self.nx, self.nu = nx, nu
        self.construct("tire_transition", {})

    def get_n_in(self) -> int:
        return 6

    def get_n_out(self) -> int:
        return 2

    def get_name_in(self, i: int) -> str:
        return ca.event_in()[i]

    def get_name_out(self, i: int) -> str:
        return ca.event_out()[i]

    def get_sparsity_in(self, i: int) -> ca.Sparsity:
        sizes = (1, 1, self.nx, 2, 2, self.nu)
        return ca.Sparsity.dense(sizes[i], 1)

    def get_sparsity_out(self, i: int) -> ca.Sparsity:
        return ca.Sparsity.dense((self.nx, 2)[i], 1)

    def eval(self, arg):  # noqa: ANN001, ANN201 - CasADi's signature
        index, tau, X, _Z, P, U = arg
        self.machine.run.transitions += 1
        t = float(P[0]) + float(P[1]) * float(tau)
        U = np.asarray(U).ravel()
        X_plus = self.machine.settle(t, np.asarray(X).ravel(), U, forced=int(index))
        Z_plus = self.machine.model.z_guess(t, X_plus, U)
        return [ca.DM(X_plus), Z_plus]


class HybridSimulator:
    """Simulates a plant's hybrid DAE with IDAS and zero-crossing events.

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
        self.machine = ModeMachine(model, params, self.options)
        self.nx = len(model.state_names)
        self.nu = 2 * len(model.channels)
        self._transition = _Transition(self.machine, self.nx, self.nu)
        self._integrators: dict[tuple[int, bool], ca.Function] = {}
        # every output and the stored energy stacked in one matrix, evaluated 1024 rows per call
        ts, Xs, Zs, Us = ca.SX.sym("t"), ca.SX.sym("X", self.nx), ca.SX.sym("Z", 2), ca.SX.sym("U", self.nu)
        stacked = ca.vertcat(*model.outputs(ts, Xs, Zs, Us), model.stored_energy(Xs))
        self._output_names = list(model.outputs.name_out()) + ["E_stored"]
        self._mapped = ca.Function("stacked_outputs", [ts, Xs, Zs, Us], [stacked]).map(_BLOCK)
        tau = ca.SX.sym("tau")
        X = ca.SX.sym("X", self.nx)
        Z = ca.SX.sym("Z", 2)
        P = ca.SX.sym("P", 2)  # time offset in the segment [s], step length [s]
        U = ca.SX.sym("U", self.nu)
        t = P[0] + P[1] * tau
        ode, alg = model.dae(t, X, Z, U)
        self._dae = {"t": tau, "x": X, "z": Z, "p": P, "u": U, "ode": P[1] * ode, "alg": alg,
                     "zero": model.guards(t, X, U)}

    def integrator(self, n: int, events: bool = True) -> ca.Function:
        """The IDAS integrator over ``n`` output steps (built on first use, then reused).

        ``events=False`` gives the same DAE without its zero-crossing
        indicators, for a stretch already known to have none.
        """
        F = self._integrators.get((n, events))
        if F is None:
            opts: dict[str, Any] = {
                "reltol": self.options.reltol,
                "abstolv": list(np.concatenate([self.model.abstol, [1e-9, 1e-9]]) * self.options.abstol_scale),
                "max_num_steps": 20000,
                "calc_ic": True,
            }
            dae = dict(self._dae)
            if events:
                opts.update(transition=self._transition, max_events=self.options.max_events)
            else:
                dae.pop("zero")
            name = f"tire_idas_{n}" if events else f"tire_idas_{n}_plain"
            F = ca.integrator(name, "idas", dae, 0.0, [float(k) for k in range(1, n + 1)], opts)
            self._integrators[(n, events)] = F
        return F

    # -- inputs ---------------------------------------------------------------------------
    def _inputs(self, inputs: Mapping[str, Profile], t: float, held_torque: float | None,
                nudge: bool = True) -> np.ndarray:
        U = np.zeros(self.nu)
        for k, ch in enumerate(self.model.channels):
            prof = inputs.get(ch)
            if prof is None or prof.basis is Basis.DISTANCE:
                continue
            U[2 * k], U[2 * k + 1] = prof.segment(t)
        if held_torque is not None:
            k = self.model.channels.index("T")
            U[2 * k], U[2 * k + 1] = held_torque, 0.0
        # a segment that starts where N crosses the engagement threshold starts on the side it heads
        # to, so that N_eff does not jump within IDAS's first step
        k = self.model.channels.index("N")
        thr = self.params.F_vertical_threshold
        if nudge and U[2 * k + 1] != 0.0 and abs(U[2 * k] - thr) <= 1e-9 * thr:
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
            The slip left the friction table under Error extrapolation; the
            partial result is attached as ``error.partial_result``.
        SolverError
            IDAS failed; the partial result is attached likewise.
        """
        if not (t_end > 0 and dt_out > 0):
            raise ValueError("t_end and dt_out must be > 0")
        wall = time.perf_counter()
        machine = self.machine
        machine.run = run = _RunState()
        n_out = int(math.floor(t_end / dt_out + 1e-9))
        # output times to 12 significant digits: 0.3, not 0.30000000000000004
        grid = np.array([float(f"{k * dt_out:.12g}") for k in range(n_out + 1)])
        if grid[-1] < t_end - 1e-12:
            grid = np.append(grid, t_end)
        n_rows = len(grid)
        Xo = np.zeros((self.nx, n_rows))
        Zo = np.zeros((2, n_rows))
        Uo = np.zeros((self.nu, n_rows))
        To = np.zeros(n_rows)  # time since the row's segment start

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

        held: float | None = None
        if controller is not None:
            held = 0.0
        X = self._x0(initial, inputs)
        U = self._inputs(inputs, 0.0, held)
        self._calls = 0
        row = 0
        stopped_at: int | None = None
        try:
            for s, (ta, tb) in enumerate(zip(bounds[:-1], bounds[1:])):
                run.t_segment = ta
                if controller is not None and _is_sample(ta, sample_time):
                    held = float(controller(ta, self.measure(X, U)))
                    if not math.isfinite(held):
                        raise SolverError(f"t = {ta:.6g} s: the controller returned a torque of {held}", ta)
                U = self._inputs(inputs, ta, held)
                X = machine.initial(X, U) if s == 0 else machine.settle(0.0, X, U)
                if run.stop is not None:
                    stopped_at = row
                    break
                # a row at the segment's start shows the state after the input's step (right-continuous)
                if row < n_rows and abs(grid[row] - ta) <= 1e-9:
                    U_row = self._inputs(inputs, ta, held, nudge=False)
                    Xo[:, row], Uo[:, row], To[row] = X, U_row, 0.0
                    Zo[:, row] = np.asarray(self.model.z_guess(0.0, X, U_row)).ravel()
                    row += 1
                # output rows inside (ta, tb), and tb itself at the end of the run
                end = tb + 1e-12 if s == len(bounds) - 2 else tb - 1e-9
                last = int(np.searchsorted(grid, end, side="right"))
                stops = [grid[i] - ta for i in range(row, last)]
                if not stops or abs(stops[-1] - (tb - ta)) > 1e-12:
                    stops.append(tb - ta)
                X, row, done = self._integrate(X, U, stops, grid, row, last, Xo, Zo, Uo, To)
                if done:
                    stopped_at = row
                    break
        except TireModelError as err:
            err.partial_result = self._result(grid[:row], Xo[:, :row], Zo[:, :row], Uo[:, :row], To[:row],
                                              run, self._calls, wall, False, str(err))
            raise
        if stopped_at is not None and run.stop is not None:
            t_stop, X_stop = run.stop
            U = Uo[:, max(row - 1, 0)]
            i = min(row, n_rows - 1)
            grid = grid.copy()
            grid[i], Xo[:, i], Uo[:, i] = t_stop, X_stop, U
            To[i] = t_stop - run.t_segment
            Zo[:, i] = np.asarray(self.model.z_guess(To[i], X_stop, U)).ravel()
            row = i + 1
        result = self._result(grid[:row], Xo[:, :row], Zo[:, :row], Uo[:, :row], To[:row], run, self._calls, wall,
                              True, "")
        if run.error is not None:
            run.error.partial_result = result
            raise run.error
        return result

    def _integrate(self, X, U, stops, grid, row, last, Xo, Zo, Uo, To):
        """Integrate one segment through the offsets ``stops`` [s since segment start]."""
        machine = self.machine
        pos = 0.0
        i = 0
        Z = np.asarray(self.model.z_guess(0.0, X, U)).ravel()
        while i < len(stops):
            # a run of equal steps from here, up to ``chunk``
            h = stops[i] - pos
            n = 1
            while (i + n < len(stops) and n < self.options.chunk
                   and abs((stops[i + n] - stops[i + n - 1]) - h) <= 1e-9 * max(h, 1e-12)):
                n += 1
            xf, zf = self._advance(X, Z, U, pos, h, n)
            # the steps of this call that are output rows: those on the grid, before any stop
            offs = np.asarray(stops[i : i + n])
            t_abs = machine.run.t_segment + offs
            k = min(n, last - row)
            on_grid = np.zeros(n, dtype=bool)
            if k > 0:
                on_grid[:k] = np.abs(grid[row : row + k] - t_abs[:k]) <= 1e-9
                on_grid[:k] &= np.cumprod(on_grid[:k]).astype(bool)
            stopped = machine.run.stop is not None
            if stopped:
                on_grid &= t_abs < machine.run.stop[0] - 1e-12
            j = np.flatnonzero(on_grid)
            if j.size:
                rows = slice(row, row + j.size)
                Xo[:, rows], Zo[:, rows], To[rows] = xf[:, j], zf[:, j], offs[j]
                Uo[:, rows] = U[:, None]
                row += j.size
            if stopped:
                return X, row, True
            X, Z = xf[:, -1], zf[:, -1]
            pos = stops[i + n - 1]
            i += n
            X = machine.settle(pos, X, U)
            Z = np.asarray(self.model.z_guess(pos, X, U)).ravel()
        return X, row, False

    def _call(self, n: int, events: bool, X: np.ndarray, Z: np.ndarray, U: np.ndarray, pos: float,
              h: float) -> tuple[np.ndarray, np.ndarray]:
        """One IDAS call over ``n`` steps of length ``h`` from segment time ``pos``: X and Z after each."""
        out = self.integrator(n, events)(x0=X, z0=Z, p=[pos, h], u=np.tile(U, (n, 1)).T)
        self._calls += 1
        return np.asarray(out["xf"]).reshape(self.nx, n), np.asarray(out["zf"]).reshape(2, n)

    def _advance(self, X: np.ndarray, Z: np.ndarray, U: np.ndarray, pos: float, h: float, n: int,
                 depth: int = 0) -> tuple[np.ndarray, np.ndarray]:
        """States after each of ``n`` steps of length ``h`` from segment time ``pos``.

        CasADi's event location can fail when a second event follows a
        transition within one solver step ("tout too far back"). Then the
        interval is retried in shorter calls, the events of the failed attempt
        forgotten; between calls the guards are settled here, as at any restart.
        """
        run = self.machine.run
        saved = (len(run.events), run.stop, run.error)

        def forget() -> None:  # the events of an attempt whose result is not used
            if run.fatal is not None:
                raise run.fatal
            del run.events[saved[0]:]
            run.stop, run.error = saved[1], saved[2]

        if n >= self.options.dense_split and depth == 0:
            # every output row costs IDAS's event machinery a DAE and a derivative evaluation: first
            # cross the whole stretch with events and one output; if no guard crossed zero, the rows
            # come from the same DAE without indicators, else the stretch is redone with them
            before = run.transitions
            try:
                self._call(1, True, X, Z, U, pos, h * n)
                if run.transitions == before:
                    return self._call(n, False, X, Z, U, pos, h)
            except RuntimeError:
                pass
            forget()
        try:
            return self._call(n, True, X, Z, U, pos, h)
        except RuntimeError as exc:
            forget()
            if depth >= 6:
                t_fail = run.t_segment + pos
                text = str(exc).strip().splitlines()
                msg = text[-1] if text else "IDAS failed"
                raise SolverError(f"t = {t_fail:.6g} s: IDAS failed: {msg}", t_fail, msg) from None
        # retry: one step at a time, or a single step in 4 parts
        parts, length = (n, h) if n > 1 else (4, h / 4)
        xf = np.zeros((self.nx, parts))
        zf = np.zeros((2, parts))
        for j in range(parts):
            if j:
                X = self.machine.settle(pos, X, U)
                Z = np.asarray(self.model.z_guess(pos, X, U)).ravel()
            xs, zs = self._advance(X, Z, U, pos, length, 1, depth + 1)
            X, Z = xs[:, -1], zs[:, -1]
            xf[:, j], zf[:, j] = X, Z
            pos += length
        return (xf, zf) if n > 1 else (xf[:, -1:], zf[:, -1:])

    def measure(self, X: np.ndarray, U: np.ndarray) -> dict[str, float]:
        """What a sampled controller reads: the state by name and the current inputs."""
        m = {name: float(v) for name, v in zip(self.model.state_names, X)}
        m.update({ch: float(U[2 * k]) for k, ch in enumerate(self.model.channels)})
        return m

    def _result(self, t, Xo, Zo, Uo, To, run, calls, wall, success, message) -> SimulationResult:
        n = len(t)
        names = self.model.state_names
        sig: dict[str, np.ndarray] = {"t": np.asarray(t, dtype=float)}
        table = np.zeros((len(self._output_names), n))
        for a in range(0, n, _BLOCK):
            b = min(n, a + _BLOCK)
            pad = _BLOCK - (b - a)
            cols = [np.pad(np.atleast_2d(arr[..., a:b]), [(0, 0), (0, pad)], mode="edge")
                    for arr in (To, Xo, Zo, Uo)]
            table[:, a:b] = self._mapped(*cols).full()[:, : b - a]
        vals = dict(zip(self._output_names, table))
        stored = vals.pop("E_stored")
        for k, v in vals.items():
            sig[k] = v
        for name in names:
            if name not in ("tire_mode", "brake"):
                sig[name] = Xo[names.index(name)].copy()
        sig["mode"] = np.sign(np.rint(Xo[names.index("tire_mode")])).astype(int)
        sig["brake"] = np.rint(Xo[names.index("brake")]).astype(int)
        sig["E_stored"] = stored
        if "V_x" not in names:
            sig["V_x"], sig["Omega"] = vals["V_x"], vals["Omega"]
        columns = list(RESULT_COLUMNS) + [c for c in ("u", "Omega_t") if c in names] + list(EXTRA_COLUMNS)
        if "Omega_t" not in names:
            sig.pop("Omega_t", None)
        diagnostics = {"corrected_rows": int(np.sum(vals.get("corrected", np.zeros(0)) > 0.5))}
        stats = {
            "integrator_calls": calls,
            "events": len(run.events),
            "integrators_built": len(self._integrators),
            "wall_time_s": time.perf_counter() - wall,
        }
        return SimulationResult(sig, list(run.events), stats, success, message, diagnostics, tuple(columns))


_BLOCK = 1024
"""Output rows evaluated per call of the mapped output functions."""


def _is_sample(t: float, sample_time: float | None) -> bool:
    if not sample_time:
        return False
    k = round(t / sample_time)
    return abs(k * sample_time - t) <= 1e-9 * max(1.0, t)
