"""The transitions of the mode table (:mod:`tiremodel.modes`), applied to numeric states.

:class:`ModeMachine` is called by the engine at t = 0, at every input
discontinuity and at every located guard crossing. ``settle`` applies the
transition of every crossed guard, in the table's order, until no guard of the
state reached is crossed; a state that cannot settle is a
:class:`~tiremodel.errors.SolverError` naming the time and the guards.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field

import casadi as ca
import numpy as np

from .fastcall import BufferedFunction
from .errors import ExtrapolationError, InconsistentStateError, SolverError, TireModelError
from .modes import (
    GUARDS,
    BAND_HYSTERESIS,
    BrakeState,
    GuardScales,
    IN_BAND,
    GuardSpec,
    TireMode,
    Transition,
    armed_in,
    guard_expressions,
    public_mode,
)
from .options import FrictionModel, InitialTractionState
from .parameters import TireParameters
from .plants import PlantModel
from .results import Event

__all__ = ["EventLog", "ModeMachine", "MAX_SETTLE"]

MAX_SETTLE = 16
"""Most transitions at one instant before the state is declared unable to settle."""


def _sign(v: float) -> float:
    return 1.0 if v >= 0 else -1.0


@dataclass
class EventLog:
    """What the transitions of one run leave behind: its events, and whether and why it ended.

    Attributes
    ----------
    t0 : float
        Start time of the run [s].
    t_segment : float
        Start of the current input segment [s] (the origin of the inputs' time).
    events : list of Event
    stop : tuple of (float, numpy.ndarray) or None
        Time and state at which the run ended (stop_when, or an error stop).
    error : TireModelError or None
        The error that ended the run (a table left under Error extrapolation).
    inputs_at : callable
        (segment time [s], X) -> U, the inputs at a state within the current
        segment (the pieces of the profiles over distance depend on x).
    """

    t0: float = 0.0
    t_segment: float = 0.0
    events: list[Event] = field(default_factory=list)
    stop: tuple[float, np.ndarray] | None = None
    error: TireModelError | None = None
    inputs_at: Callable[[float, np.ndarray], np.ndarray] | None = None
    disarmed: frozenset[int] = frozenset()
    """Guards not watched in the current segment (the stop guard of a run that starts at rest or backwards,
    until its first output step)."""

    def record(self, t: float, kind: str, before: float, after: float, reason: str, lost: float = 0.0) -> None:
        """Append an event (modes as codes; written as public modes)."""
        self.events.append(Event(t, kind, public_mode(before), public_mode(after), reason, lost))


class ModeMachine:
    """The stick/slip machine of tire-model.md, section 6, and the friction brake of section 8.

    Parameters
    ----------
    model : PlantModel
    params : TireParameters
    guard_tol : float
        A guard (scaled to order one) counts as crossed below ``-guard_tol``.

    Attributes
    ----------
    specs : tuple of GuardSpec
        The rows of the mode table this plant has (its capabilities decide).
    guards : casadi.Function
        (t, X, U) -> the guard vector, in the order of ``specs``.
    """

    def __init__(self, model: PlantModel, params: TireParameters, guard_tol: float = 1e-9) -> None:
        self.model = model
        self.params = params
        self.guard_tol = guard_tol
        self.i_mode = model.index("tire_mode")
        self.i_brake = model.index("brake")
        self.i_w = model.index("Omega") if "Omega" in model.state_names else None
        self.specs: tuple[GuardSpec, ...] = tuple(g for g in GUARDS if not g.needs or g.needs in model.capabilities)
        t, X, U = ca.SX.sym("t"), ca.SX.sym("X", len(model.state_names)), ca.SX.sym("U", model.n_inputs)
        q = model.info(t=t, X=X, U=U)
        v_tol = params.v_traction_threshold
        scales = GuardScales(force=model.force_scale, torque=model.torque_scale, v_tol=v_tol,
                             wheel_speed=v_tol / params.tire_radius)
        g = guard_expressions(self.specs, q, X[self.i_mode], X[self.i_brake], scales)
        self.guards = ca.Function("guards", [t, X, U], [g], ["t", "X", "U"], ["g"])
        # the smallest armed guard of each discrete state: only its own indicators are computed
        offset = ca.SX.sym("offset", len(self.specs))  # 1e30 disarms a guard for a segment
        self._min_parts = (t, X, U, offset, q, scales)
        self._min: dict[tuple[int, ...], ca.Function] = {}
        self._offsets: dict[frozenset[int], np.ndarray] = {}
        self.names = tuple(s.name for s in self.specs)
        # the mode quantities stacked in one vector: one buffer to read instead of one per output
        self._info_names = model.info.name_out()
        self._info = BufferedFunction(ca.Function("mode_info_stacked", [t, X, U], [ca.vertcat(*model.info(t, X, U))]))
        self._guards = BufferedFunction(self.guards)
        self._lock_reset, self._brake_lock = BufferedFunction(model.lock_reset), BufferedFunction(model.brake_lock)
        self._stored, self._z = BufferedFunction(model.stored_energy), BufferedFunction(model.z_guess)
        self._handlers: dict[Transition, Callable[..., np.ndarray]] = {
            Transition.BREAK_AWAY: self._break_away,
            Transition.ENTER_BAND: self._enter_band,
            Transition.LEAVE_BAND: self._leave_band,
            Transition.REVERSE: self._reverse,
            Transition.LOCK: self._lock,
            Transition.TABLE_LEFT: self._table_left,
            Transition.WHEEL_STOPS: self._wheel_stops,
            Transition.BRAKE_RELEASE: self._brake_release,
            Transition.STOP: self._stop,
        }
        self.table_range = (
            (params.slip_vector[0], params.slip_vector[-1]) if params.friction_model is FrictionModel.TABLE
            else (0.0, 0.0)
        )

    # -- numeric views of the plant's functions -------------------------------------------
    def info(self, t: float, X: np.ndarray, U: np.ndarray) -> dict[str, float]:
        """The plant's mode quantities at (t, X, U), as floats."""
        return dict(zip(self._info_names, self._info(t, X, U)[0].ravel().tolist()))

    @staticmethod
    def state_after(reset: BufferedFunction, X: np.ndarray) -> np.ndarray:
        """The state a reset function (lock_reset, brake_lock) gives, as a new array."""
        return reset(X)[0].ravel().copy()

    def z(self, t: float, X: np.ndarray, U: np.ndarray) -> np.ndarray:
        """The algebraic states of (t, X, U) in closed form (the plant's z_guess), as a new array."""
        return self._z(t, X, U)[0].ravel().copy()

    def guard_values(self, t: float, X: np.ndarray, U: np.ndarray) -> np.ndarray:
        """The guard vector at one state."""
        return self._guards(t, X, U)[0].ravel().copy()

    def armed(self, mode: int, brake: int) -> tuple[int, ...]:
        """Positions (in :attr:`specs`) of the guards armed in the discrete state (mode, brake)."""
        return tuple(i for i, s in enumerate(self.specs) if armed_in(s, mode, brake))

    def guard_min(self, mode: int, brake: int) -> ca.Function:
        """(t, X, U, offset) -> the smallest guard armed in (mode, brake), each plus its offset, and its rate.

        The rate d/dt [1/s] is the smallest guard's along the DAE in this mode
        (the algebraic states in closed form): the engine uses it to see a
        guard that dips below zero and back between two detection points.
        Discrete states that arm the same guards share one function (the
        indicators read the mode from X).
        """
        armed = self.armed(mode, brake)
        f = self._min.get(armed)
        if f is None:
            t, X, U, offset, q, scales = self._min_parts
            Z = self.model.z_guess(t, X, U)
            xdot = self.model.dae(t, X, Z, U)[0]
            best, rate = ca.SX(1.0), ca.SX(0.0)
            for i in armed:
                g = self.specs[i].indicator(q, scales) + offset[i]
                g_rate = ca.jacobian(g, t) + ca.jtimes(g, X, xdot)
                smaller = g < best
                best, rate = ca.if_else(smaller, g, best), ca.if_else(smaller, g_rate, rate)
            f = self._min[armed] = ca.Function(
                "guard_min_" + "_".join(map(str, armed)), [t, X, U, offset], [best, rate],
                ["t", "X", "U", "offset"], ["g_min", "rate"])
        return f

    def index(self, transition: Transition) -> int | None:
        """Position in the guard vector of the (first) guard with ``transition``; None if the plant has none."""
        return next((i for i, s in enumerate(self.specs) if s.transition is transition), None)

    def offsets(self, log: EventLog) -> np.ndarray:
        """What is added to each guard before it is compared with ``-guard_tol``.

        1e30 for a guard disarmed in this segment; ``-2 * guard_tol`` for the stop
        guard, so that V_x = 0 exactly has stopped too ("the first t > 0 with
        V_x <= 0"); 0 for the others.
        """
        off = self._offsets.get(log.disarmed)
        if off is None:
            off = np.zeros(len(self.specs))
            stop = self.index(Transition.STOP)
            if stop is not None:
                off[stop] = -2 * self.guard_tol
            off[list(log.disarmed)] = 1e30
            off.setflags(write=False)  # shared by every call with these guards disarmed
            self._offsets[log.disarmed] = off
        return off

    def crossed(self, t: float, X: np.ndarray, U: np.ndarray, log: EventLog) -> list[int]:
        """Indices of the guards crossed at (t, X, U), in the table's order."""
        g = self.guard_values(t, X, U) + self.offsets(log)
        return [int(i) for i in np.flatnonzero(g < -self.guard_tol)]

    # -- settling -------------------------------------------------------------------------
    def settle_at_step(self, log: EventLog, X: np.ndarray, U: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """:meth:`settle` at the start of a segment, after the inputs may have jumped.

        A tire slipping inside the band locks here if the static limit holds
        it, ``|F_req| <= F_s`` (tire-model.md, section 6: a guard an input jump
        violates switches the mode at that instant). The lock guard's
        hysteresis (``FORCE_HYSTERESIS``) is for the crossings located in
        continuous time only: across it a torque step or a touchdown that left
        ``|F_req|`` within 0.1 % below ``F_s`` never locked, and the wheel spun up.
        """
        if TireMode(int(X[self.i_mode])) in IN_BAND:
            X = self._try_lock(log, 0.0, np.array(X, dtype=float).ravel(), U)
        return self.settle(log, 0.0, X, U)

    def settle(self, log: EventLog, t: float, X: np.ndarray, U: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Apply every transition due at segment time ``t``; return the settled state and inputs.

        Raises
        ------
        SolverError
            When the state still crosses a guard after ``MAX_SETTLE`` transitions.
        """
        X = np.array(X, dtype=float).ravel()
        for _ in range(MAX_SETTLE):
            if log.stop is not None:
                return X, U
            due = self.crossed(t, X, U, log)
            if not due:
                return X, U
            spec = self.specs[due[0]]
            if spec.transition is Transition.INPUT_STEP:
                assert log.inputs_at is not None
                U = log.inputs_at(t, X)
                continue
            X = self._handlers[spec.transition](log, t, X, U, spec)
        t_abs = log.t_segment + t
        g = self.guard_values(t, X, U)
        crossed = ", ".join(f"{self.names[i]} = {g[i]:.3g}" for i in self.crossed(t, X, U, log))
        raise SolverError(
            f"t = {t_abs:.6g} s: the mode machine did not settle after {MAX_SETTLE} transitions "
            f"(mode {public_mode(X[self.i_mode])}, crossed guards: {crossed})", t_abs, "mode chattering")

    # -- the transitions (one per Transition) ---------------------------------------------
    def _break_away(self, log: EventLog, t: float, X: np.ndarray, U: np.ndarray, spec: GuardSpec) -> np.ndarray:
        side = _sign(self.info(t, X, U)["F_req"])
        X[self.i_mode] = TireMode.slipping(side, in_band=True)
        log.record(log.t_segment + t, "mode", 0, side, spec.reason)
        return X

    def _enter_band(self, log: EventLog, t: float, X: np.ndarray, U: np.ndarray, spec: GuardSpec) -> np.ndarray:
        X[self.i_mode] = TireMode.slipping(_sign(X[self.i_mode]), in_band=True)
        return self._try_lock(log, t, X, U)

    def _leave_band(self, log: EventLog, t: float, X: np.ndarray, U: np.ndarray, spec: GuardSpec) -> np.ndarray:
        X[self.i_mode] = TireMode.slipping(_sign(X[self.i_mode]), in_band=False)
        return X

    def _reverse(self, log: EventLog, t: float, X: np.ndarray, U: np.ndarray, spec: GuardSpec) -> np.ndarray:
        side = _sign(X[self.i_mode])
        locked = self._try_lock(log, t, X, U)
        if locked[self.i_mode] == TireMode.TRACTION:
            return locked
        new = self._slip_direction(t, X, U, prefer=-side)
        if new is None:  # neither side agrees with itself (a massless compliant tread): the tread sticks
            return self._try_lock(log, t, X, U, in_band_only=False)
        if new == side:
            return X
        self._set_slip(t, X, U, new)
        log.record(log.t_segment + t, "mode", side, new, spec.reason)
        return X

    def _lock(self, log: EventLog, t: float, X: np.ndarray, U: np.ndarray, spec: GuardSpec) -> np.ndarray:
        return self._try_lock(log, t, X, U)

    def _table_left(self, log: EventLog, t: float, X: np.ndarray, U: np.ndarray, spec: GuardSpec) -> np.ndarray:
        t_abs = log.t_segment + t
        log.error = ExtrapolationError(t_abs, self.info(t, X, U)["S_table"], self.table_range)
        return self._end(log, t_abs, X, spec.reason)

    def _stop(self, log: EventLog, t: float, X: np.ndarray, U: np.ndarray, spec: GuardSpec) -> np.ndarray:
        return self._end(log, log.t_segment + t, X, spec.reason)

    def _wheel_stops(self, log: EventLog, t: float, X: np.ndarray, U: np.ndarray, spec: GuardSpec) -> np.ndarray:
        """The wheel's rotation crosses zero: the brake holds it, or it turns the other way."""
        torque = self.info(t, X, U)["T"]
        if torque < 0:
            trial = X.copy()
            trial[self.i_brake] = BrakeState.HELD
            trial = self.state_after(self._brake_lock, trial)
            if abs(self.info(t, trial, U)["T_hold"]) <= -torque:
                log.record(log.t_segment + t, "brake", X[self.i_mode], X[self.i_mode], spec.reason)
                return trial
        X[self.i_brake] = -X[self.i_brake]
        return X

    def _brake_release(self, log: EventLog, t: float, X: np.ndarray, U: np.ndarray, spec: GuardSpec) -> np.ndarray:
        info = self.info(t, X, U)
        X[self.i_brake] = BrakeState.FORWARD if max(info["T"], 0.0) - info["T_hold"] >= 0 else BrakeState.BACKWARD
        log.record(log.t_segment + t, "brake", X[self.i_mode], X[self.i_mode], spec.reason)
        return X

    # -- helpers --------------------------------------------------------------------------
    def _end(self, log: EventLog, t_abs: float, X: np.ndarray, reason: str) -> np.ndarray:
        log.stop = (t_abs, X.copy())
        log.record(t_abs, "stop", X[self.i_mode], X[self.i_mode], reason)
        return X

    def _slip_direction(self, t: float, X: np.ndarray, U: np.ndarray, prefer: float) -> float | None:
        """The slip side whose slip velocity agrees with it, ``prefer`` first; None if neither does.

        Without tread inertia and with compliance the tread's slip velocity
        depends on the side's kinetic force, (F_req - sigma*F_k)/c, so a side can
        contradict itself; then the tire can only stick.
        """
        trial = X.copy()
        for side in (prefer, -prefer):
            trial[self.i_mode] = TireMode.slipping(side, in_band=True)
            info = self.info(t, trial, U)
            # at v_s = 0 exactly the side is the one the slip moves into
            moving = info["v_s"] if abs(info["v_s"]) > 1e-12 else info["dv_s"]
            if side * moving >= 0:
                return side
        return None

    def _set_slip(self, t: float, X: np.ndarray, U: np.ndarray, side: float) -> None:
        """Put X in the slipping mode on ``side``, inside or outside the band."""
        X[self.i_mode] = TireMode.slipping(side, in_band=True)
        if side * self.info(t, X, U)["v_s"] > self.params.v_traction_threshold:
            X[self.i_mode] = TireMode.slipping(side, in_band=False)

    def _try_lock(self, log: EventLog, t: float, X: np.ndarray, U: np.ndarray,
                  in_band_only: bool = True) -> np.ndarray:
        """Lock the tire if it is inside the band (unless ``in_band_only`` is False) and the static limit holds it."""
        if not self.model.can_lock:
            return X
        before = self.info(t, X, U)
        if in_band_only and abs(before["v_s"]) > self.params.v_traction_threshold * (1 + BAND_HYSTERESIS):
            return X
        trial = X.copy()
        trial[self.i_mode] = TireMode.TRACTION
        trial = self.state_after(self._lock_reset, trial)
        after = self.info(t, trial, U)
        if after["N_eff"] <= 0 or abs(after["F_req"]) > after["F_s"]:
            return X
        lost = float(self._stored(X)[0][0, 0]) - float(self._stored(trial)[0][0, 0])
        log.record(log.t_segment + t, "mode", X[self.i_mode], 0, "lock", lost)
        return trial

    # -- the initial state ----------------------------------------------------------------
    def initial(self, log: EventLog, X: np.ndarray, U: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Set the initial modes from ``initial_traction_state`` and settle them at t0."""
        p = self.params
        X = X.copy()
        X[self.i_brake] = BrakeState.FORWARD
        if self.model.has_brake and self.i_w is not None and X[self.i_w] < 0:
            X[self.i_brake] = BrakeState.BACKWARD
        X[self.i_mode] = TireMode.SLIP_POS_BAND
        v_s = self.info(0.0, X, U)["v_kin"]
        v_tol = p.v_traction_threshold
        traction = p.initial_traction_state is InitialTractionState.TRACTION
        if traction and (self.model.can_lock or abs(v_s) > v_tol):
            # (inconsistent velocities are an error on every plant, the rigid rig's too, which cannot hold
            # traction at all and slips from consistent ones)
            if abs(v_s) > v_tol:
                raise InconsistentStateError(
                    f"tire.initial_traction_state = \"{p.initial_traction_state.value}\" but the initial slip velocity "
                    f"r*Omega - V_x = {v_s:.6g} m/s exceeds v_traction_threshold = {v_tol:.6g} m/s; "
                    + ("set initial.wheel_speed = \"auto\" or start slipping" if self.model.has_brake else
                       "prescribe rig.speed and rig.wheel_speed that roll together at t = 0 (r*Omega = V_x), "
                       "or start slipping")
                )
            X[self.i_mode] = TireMode.TRACTION
            X = self.state_after(self._lock_reset, X)
        else:
            side = self._slip_direction(0.0, X, U, prefer=_sign(v_s))
            if side is None:  # no slip side is consistent: the tire sticks
                X[self.i_mode] = TireMode.TRACTION
                log.record(log.t0, "mode", _sign(v_s), 0, "lock")
            else:
                self._set_slip(0.0, X, U, side)
                if abs(X[self.i_mode]) == 2:
                    X = self._try_lock(log, 0.0, X, U)
        if self.model.has_brake and self.i_w is not None and X[self.i_w] == 0.0 and self.info(0.0, X, U)["T"] < 0:
            X = self._start_at_rest_braked(log, X, U)
        return self.settle(log, 0.0, X, U)

    def _start_at_rest_braked(self, log: EventLog, X: np.ndarray, U: np.ndarray) -> np.ndarray:
        """A wheel that starts at Omega = 0 under a brake: held if the brake can, else turning as the road drives it."""
        spec = next(s for s in self.specs if s.transition is Transition.WHEEL_STOPS)
        trial = X.copy()
        trial[self.i_brake] = BrakeState.HELD
        trial = self.state_after(self._brake_lock, trial)
        hold = self.info(0.0, trial, U)["T_hold"]
        if abs(hold) <= -self.info(0.0, X, U)["T"]:
            log.record(log.t0, "brake", X[self.i_mode], X[self.i_mode], spec.reason)
            return trial
        # the road's torque on the axle is -T_hold: it turns the wheel its way against the brake
        X[self.i_brake] = BrakeState.FORWARD if hold <= 0 else BrakeState.BACKWARD
        return X
