"""The error hierarchy of the toolkit.

Every error the toolkit raises on purpose derives from :class:`TireModelError`,
so a caller can catch the toolkit's errors without catching programming errors.
Errors about input refine :class:`ValueError` (as pint's ``DimensionalityError``
does), so code written against the standard library still catches them. Each
carries the offending values as fields and renders as one line.
"""

from __future__ import annotations

import difflib
import math
from collections.abc import Callable
from typing import Any

__all__ = [
    "TireModelError",
    "ParameterError",
    "ScenarioError",
    "ExtrapolationError",
    "InconsistentStateError",
    "SolverError",
    "RunInterrupted",
    "require",
]


class TireModelError(Exception):
    """Base class of every error raised on purpose by the toolkit.

    Attributes
    ----------
    partial_result : SimulationResult or None
        For an error raised during a run, what was computed up to it.
    """

    partial_result: Any = None


class ParameterError(TireModelError, ValueError):
    """A block parameter breaks a rule of tire-model.md, section 1.

    Parameters
    ----------
    name : str
        Program usage name of the parameter (``"tire_radius"``).
    value : Any
        The value as the user gave it.
    rule : str
        What is wrong, in words (``"must be > 0"``).
    """

    def __init__(self, name: str, value: Any, rule: str) -> None:
        self.name = name
        self.value = value
        self.rule = rule
        super().__init__(f"{name} = {spell(value)}: {rule}")

    def __reduce__(self) -> tuple[Any, ...]:
        return (type(self), (self.name, self.value, self.rule))


class ScenarioError(TireModelError, ValueError):
    """A scenario file cannot be read: missing, bad TOML, unknown key, wrong unit.

    Parameters
    ----------
    message : str
        What is wrong, naming the key or the time.
    file : str, optional
        The scenario file; prefixed to the message when given.
    key : str, optional
        The dotted key (``"vehicle.mass"``) that is wrong.
    """

    def __init__(self, message: str, file: str | None = None, key: str | None = None) -> None:
        self.file = file
        self.key = key
        self.reason = message
        prefix = f"{file}: " if file else ""
        super().__init__(prefix + message)

    def __reduce__(self) -> tuple[Any, ...]:
        return (type(self), (self.reason, self.file, self.key))


class ExtrapolationError(TireModelError):
    """The kinetic-friction table was left under ``friction_extrapolation_type = Error``.

    Parameters
    ----------
    time : float
        Simulation time [s] at which the slip left the table.
    slip : float
        The slip value (relative [-] or absolute [rad/s]) that left the table.
    table_range : tuple of float
        The first and last breakpoint of ``slip_vector``.
    """

    def __init__(self, time: float, slip: float, table_range: tuple[float, float]) -> None:
        self.time = time
        self.slip = slip
        self.table_range = table_range
        lo, hi = table_range
        super().__init__(
            f"t = {time:.6g} s: slip {slip:.6g} reached the end of the kinetic friction table "
            f"range [{lo:.6g}, {hi:.6g}] and would leave it (tire.friction_extrapolation_type = Error)"
        )

    def __reduce__(self) -> tuple[Any, ...]:
        return (type(self), (self.time, self.slip, self.table_range))


class InconsistentStateError(TireModelError, ValueError):
    """The initial state contradicts ``initial_traction_state``.

    Raised when the tire is said to be initially in traction but its slip
    velocity is outside the traction tolerance, or the force needed to hold
    traction exceeds the static limit.
    """


class SolverError(TireModelError, RuntimeError):
    """An integrator or optimiser failed; the message names the time and the solver status.

    Parameters
    ----------
    message : str
        What failed, with the time and status.
    time : float, optional
        Simulation time [s] reached before the failure.
    status : str, optional
        The solver's own status string.
    """

    def __init__(self, message: str, time: float | None = None, status: str | None = None) -> None:
        self.time = time
        self.status = status
        super().__init__(message)

    def __reduce__(self) -> tuple[Any, ...]:
        return (type(self), (str(self), self.time, self.status))


def suggest(key: str, allowed: Any) -> str:
    """The tail of an unknown-key message: `` (did you mean 'x'?)`` for a near miss, else the allowed keys."""
    close = difflib.get_close_matches(key, list(allowed), n=1)
    return f" (did you mean {close[0]!r}?)" if close else f"; allowed: {', '.join(allowed)}"


def require(obj: Any, names: tuple[str, ...], ok: Callable[[float], bool], rule: str) -> None:
    """Raise :class:`ParameterError` for the first of ``obj``'s fields ``names`` that is not finite or not ``ok``.

    Parameters
    ----------
    obj : object
        A parameter dataclass, checked in its ``__post_init__``.
    names : tuple of str
        The fields, by their (program usage) names.
    ok : callable
        value -> whether the rule holds (finiteness is checked first).
    rule : str
        The rule in words, for the message (``"must be > 0 [s]"``).
    """
    for name in names:
        value = getattr(obj, name)
        if not (math.isfinite(value) and ok(value)):
            raise ParameterError(name, value, rule)


def positive(value: float) -> bool:
    """> 0."""
    return value > 0


def nonnegative(value: float) -> bool:
    """>= 0."""
    return value >= 0


def spell(value: Any) -> str:
    """A value as the user wrote it in TOML (true/false for booleans)."""
    if isinstance(value, bool):
        return "true" if value else "false"
    return repr(value)


class RunInterrupted(TireModelError):
    """A run stopped by the user (Ctrl-C); the rows computed so far are its ``partial_result``.

    Parameters
    ----------
    message : str
    time : float, optional
        Simulation time reached [s].
    """

    def __init__(self, message: str, time: float | None = None) -> None:
        self.time = time
        super().__init__(message)

    def __reduce__(self) -> tuple[Any, ...]:
        return (type(self), (str(self), self.time))
