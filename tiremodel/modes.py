"""The mode machine of the tire and its friction brake, as one declarative table.

This module is the only place that pairs a guard with its transition
(tire-model.md, section 6, and the friction brake of section 8). The plant
(:mod:`tiremodel.plants`) supplies the physical quantities a guard is built from
(``F_req``, ``F_s``, ``v_s`` ...) as the named outputs of its ``info``
function; the engine (:mod:`tiremodel.hybrid`) integrates with IDAS, watches
the guards and calls :class:`ModeMachine` when one crosses zero. Neither knows
the other's positions: a guard is found by its name here, a quantity by its
name in the plant.

Every guard is positive while the discrete state it watches holds, and is
armed only in the tire modes and brake states listed in its row; a disarmed
guard reads 1. A crossing is a guard going from positive to at most zero.

Modes
-----
:class:`TireMode` refines the spec's three modes so that every guard can be
written signed per mode: slipping is split into outside and inside the
traction band ``|v_s| <= v_traction_threshold``. The band is entered at
``v_traction_threshold`` and left at ``(1 + BAND_HYSTERESIS)`` times it, and a
slipping tire locks at ``|F_req| <= (1 - FORCE_HYSTERESIS) * F_s``: a crossing
is located to a small error, and without this hysteresis a state found just
past an edge would start its next guard already crossed. (That is the guard
of continuous time; at a segment's start, after an input's jump, the mode
machine locks an in-band tire at the spec's ``|F_req| <= F_s``:
:meth:`tiremodel.machine.ModeMachine.settle_at_step`.)
"""

from __future__ import annotations

import enum
from collections.abc import Callable, Mapping
from dataclasses import dataclass

import casadi as ca

__all__ = [
    "BAND_HYSTERESIS",
    "FORCE_HYSTERESIS",
    "TireMode",
    "BrakeState",
    "Transition",
    "GuardSpec",
    "GUARDS",
    "GuardScales",
    "guard_expressions",
    "armed_in",
    "public_mode",
]

BAND_HYSTERESIS = 1e-3
"""The band is left at (1 + this) * v_traction_threshold and entered at v_traction_threshold."""

FORCE_HYSTERESIS = 1e-3
"""A slipping tire locks once |F_req| <= (1 - this) * F_s; it breaks away at |F_req| > F_s.

0.1 % of F_s: a compliant tire unloading at the friction limit sticks and slips
across this gap (a few thousand times in a 0.1 s unloading); at 1e-6 it did so
every few nanoseconds, for ever."""


class TireMode(enum.IntEnum):
    """The tire's traction state, as carried in the state vector (``tire_mode``)."""

    TRACTION = 0
    SLIP_POS = 1
    """Slipping with v_s > v_traction_threshold (driving spin)."""
    SLIP_POS_BAND = 2
    """Slipping with 0 < v_s <= v_traction_threshold: may lock."""
    SLIP_NEG = -1
    """Slipping with v_s < -v_traction_threshold (braking)."""
    SLIP_NEG_BAND = -2
    """Slipping with -v_traction_threshold <= v_s < 0: may lock."""

    @property
    def public(self) -> int:
        """The mode as written to results: 0 traction, +1 / -1 slipping with v_s > 0 / < 0."""
        return 0 if self.value == 0 else (1 if self.value > 0 else -1)

    @property
    def side(self) -> int:
        """+1 / -1 the side of the slip (+1 for traction, where it is not used)."""
        return -1 if self.value < 0 else 1

    @classmethod
    def slipping(cls, side: float, in_band: bool) -> TireMode:
        """The slipping mode on ``side`` (sign of v_s), inside or outside the band."""
        return cls((2 if in_band else 1) * (1 if side >= 0 else -1))


SLIPPING = frozenset(m for m in TireMode if m is not TireMode.TRACTION)
IN_BAND = frozenset({TireMode.SLIP_POS_BAND, TireMode.SLIP_NEG_BAND})
OUT_OF_BAND = frozenset({TireMode.SLIP_POS, TireMode.SLIP_NEG})


class BrakeState(enum.IntEnum):
    """The friction brake's state, as carried in the state vector (``brake``)."""

    HELD = 0
    """The wheel is stopped and held by the brake (Omega = 0)."""
    FORWARD = 1
    """The wheel turns forward (or is at rest, not held); a brake demand opposes it."""
    BACKWARD = -1
    """The wheel turns backward; a brake demand opposes it."""


TURNING = frozenset({BrakeState.FORWARD, BrakeState.BACKWARD})


def public_mode(code: float) -> int:
    """Tire mode code as written to results: 0 traction, +1/-1 slipping by the sign of v_s."""
    return TireMode(int(round(code))).public


class Transition(enum.Enum):
    """What the mode machine does when a guard crosses zero (:class:`ModeMachine` implements each)."""

    BREAK_AWAY = "break away"
    """Traction -> slipping on the side of F_req."""
    ENTER_BAND = "enter band"
    """Slipping outside the band -> inside it, then the lock test."""
    LEAVE_BAND = "leave band"
    """Slipping inside the band -> outside it."""
    REVERSE = "reverse"
    """v_s crosses 0 inside the band: lock if the static limit holds, else slip on the other side."""
    LOCK = "lock"
    """|F_req| falls to F_s inside the band: lock (plastic impulse) if possible."""
    TABLE_LEFT = "table left"
    """The slip leaves the kinetic-friction table under Error extrapolation: stop with an error."""
    WHEEL_STOPS = "wheel stops"
    """The wheel's rotation crosses 0 under a brake: the brake holds it, or it turns the other way."""
    BRAKE_RELEASE = "brake release"
    """The holding torque exceeds the brake demand (or the demand is no longer a brake)."""
    STOP = "stop"
    """stop_when = "stopped": V_x reaches 0 after t = 0."""
    INPUT_STEP = "input step"
    """A breakpoint of a profile over distance: the inputs' piece changes (no mode change by itself)."""


@dataclass(frozen=True)
class GuardScales:
    """Scales that make every guard of order one.

    Parameters
    ----------
    force : float
        [N], the plant's force scale.
    torque : float
        [N*m].
    v_tol : float
        v_traction_threshold [m/s].
    wheel_speed : float
        [rad/s], v_tol / tire_radius.
    distance : float
        [m].
    """

    force: float
    torque: float
    v_tol: float
    wheel_speed: float
    distance: float = 1.0


Quantities = Mapping[str, ca.SX]
Indicator = Callable[[Quantities, GuardScales], ca.SX]


@dataclass(frozen=True)
class GuardSpec:
    """One row of the mode table.

    Parameters
    ----------
    name : str
        The guard's name (used in logs and messages).
    modes : frozenset of TireMode or None
        Tire modes in which the guard is armed; None: every mode.
    brake : frozenset of BrakeState or None
        Brake states in which it is armed; None: every state.
    indicator : callable
        (plant quantities, scales) -> an expression positive while the state holds.
    transition : Transition
        What happens when it crosses zero.
    reason : str
        The reason written to the event log.
    hysteresis : str
        The gap that keeps the state reached from re-crossing at once ("" when none is needed).
    needs : str
        The plant capability it needs (:attr:`PlantModel.capabilities`), "" for none.
    """

    name: str
    modes: frozenset[TireMode] | None
    brake: frozenset[BrakeState] | None
    indicator: Indicator
    transition: Transition
    reason: str
    hysteresis: str = ""
    needs: str = ""


def _grip(q: Quantities, s: GuardScales) -> ca.SX:
    return (q["F_s"] - ca.fabs(q["F_req"])) / s.force


def _lock(q: Quantities, s: GuardScales) -> ca.SX:
    # "F_req evaluated as if locked" (tire-model.md, section 6): after the lock's plastic impulse
    return (ca.fabs(q["F_req_locked"]) - (1 - FORCE_HYSTERESIS) * q["F_s_locked"]) / s.force


GUARDS: tuple[GuardSpec, ...] = (
    # an input step first: the guards after it are judged on the new inputs
    GuardSpec("distance_ahead", None, None,
              lambda q, s: (q["x_next"] - q["x"]) / s.distance,
              Transition.INPUT_STEP, "profile breakpoint", needs="distance"),
    GuardSpec("distance_behind", None, None,
              lambda q, s: (q["x"] - q["x_prev"]) / s.distance,
              Transition.INPUT_STEP, "profile breakpoint", needs="distance"),
    # N under the threshold; or a piece that starts disengaged (N has just crossed it, nudged below)
    GuardSpec("unload", frozenset({TireMode.TRACTION}), None,
              lambda q, s: ca.if_else(q["engaged"], (q["N"] - q["F_vertical_threshold"]) / s.force, -1.0),
              Transition.BREAK_AWAY, "normal force below threshold"),
    GuardSpec("breakaway", frozenset({TireMode.TRACTION}), None, _grip,
              Transition.BREAK_AWAY, "breakaway", "locks only at (1 - FORCE_HYSTERESIS) F_s"),
    GuardSpec("enter_band", OUT_OF_BAND, None,
              lambda q, s: (q["side"] * q["v_s"] - s.v_tol) / s.v_tol,
              Transition.ENTER_BAND, "enters traction band"),
    GuardSpec("leave_band", IN_BAND, None,
              lambda q, s: ((1 + BAND_HYSTERESIS) * s.v_tol - q["side"] * q["v_s"]) / s.v_tol,
              Transition.LEAVE_BAND, "leaves traction band", "left at (1 + BAND_HYSTERESIS) v_tol"),
    GuardSpec("reverse", IN_BAND, None,
              lambda q, s: q["side"] * q["v_s"] / s.v_tol,
              Transition.REVERSE, "slip reversal"),
    GuardSpec("lock", IN_BAND, None, _lock,
              Transition.LOCK, "lock", "breaks away only above F_s", needs="lock"),
    GuardSpec("table", SLIPPING, None,
              lambda q, s: q["table_margin"],
              Transition.TABLE_LEFT, "friction table left", needs="table_error"),
    GuardSpec("wheel_stops", None, TURNING,
              lambda q, s: q["brake_dir"] * q["Omega"] / s.wheel_speed,
              Transition.WHEEL_STOPS, "brake locks wheel", needs="brake"),
    GuardSpec("brake_release", None, frozenset({BrakeState.HELD}),
              lambda q, s: (-q["T"] - ca.fabs(q["T_hold"])) / s.torque,
              Transition.BRAKE_RELEASE, "brake releases", needs="brake"),
    GuardSpec("stop", None, None,
              lambda q, s: q["V_x"] / s.v_tol,
              Transition.STOP, "stopped", needs="stop"),
)
"""The mode table: every guard, where it is armed, its indicator, its transition, its reason."""


def _armed(spec: GuardSpec, mode: ca.SX, brake: ca.SX) -> ca.SX:
    """1 where the guard is armed for the discrete state (mode, brake) (codes compared in bands)."""
    cond = ca.SX(1)
    if spec.modes is not None:
        cond = ca.logic_and(cond, _member(mode, spec.modes))
    if spec.brake is not None:
        cond = ca.logic_and(cond, _member(brake, spec.brake))
    return cond


def _member(code: ca.SX, members: frozenset) -> ca.SX:
    cond = ca.SX(0)
    for m in members:
        cond = ca.logic_or(cond, ca.fabs(code - int(m)) < 0.5)
    return cond


def armed_in(spec: GuardSpec, mode: int, brake: int) -> bool:
    """Whether ``spec`` is armed in the discrete state (mode, brake) (the numeric twin of ``_armed``)."""
    return ((spec.modes is None or mode in {int(m) for m in spec.modes})
            and (spec.brake is None or brake in {int(b) for b in spec.brake}))


def guard_expressions(specs: tuple[GuardSpec, ...], quantities: Quantities, mode: ca.SX, brake: ca.SX,
                      scales: GuardScales) -> ca.SX:
    """The guard vector for ``specs``: each indicator where armed, 1 elsewhere."""
    return ca.vertcat(*[ca.if_else(_armed(g, mode, brake), g.indicator(quantities, scales), 1.0) for g in specs])
