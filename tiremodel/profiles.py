"""Input profiles over time or distance: constant, piecewise linear or held.

A profile is what a scenario's ``{ t = [...], value = [...] }`` table becomes.
Over time, the simulator integrates one segment between breakpoints at a time
and feeds the profile as ``value + slope * (t - t_start)``, which is exact for
both interpolations. Over distance, the profile enters the equations
symbolically as a function of the distance state ``x``, and each step of a
``previous`` profile is a zero-crossing event.

NumPy and CasADi are imported by the methods that compute with them, so that
reading and checking a scenario's profiles loads neither (a bad input is
reported before they load).
"""

from __future__ import annotations

import bisect
import enum
import math
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

if TYPE_CHECKING:
    import casadi as ca

__all__ = ["Basis", "ProfileInterpolation", "Profile", "PLAUSIBLE"]


class Basis(enum.Enum):
    """What a profile's breakpoints are measured in."""

    TIME = "t"
    DISTANCE = "x"


PLAUSIBLE = {
    "T": 1e6,  # N*m: a hundred times a truck's wheel torque
    "N": 1e7,  # N: a thousand tonnes on one wheel
    "V_x": 1e3,  # m/s: three times the speed of sound
    "Omega": 1e4,  # rad/s: about 95 000 rpm
    "mu_s": 1e3,
    "mu_k": 1e3,
}
"""Largest magnitude of each input and initial speed the engine accepts (SI); beyond it a run is refused."""


class ProfileInterpolation(enum.Enum):
    """How a profile goes from one breakpoint to the next."""

    LINEAR = "linear"
    PREVIOUS = "previous"


@dataclass(frozen=True)
class Profile:
    """A scalar input over time [s] or distance [m], in SI units.

    Parameters
    ----------
    breakpoints : tuple of float
        Non-decreasing breakpoints [s or m]; a single breakpoint is a constant.
    values : tuple of float
        Values at the breakpoints, in SI units of the quantity.
    interpolation : ProfileInterpolation
        ``LINEAR`` between breakpoints, or ``PREVIOUS`` (zero-order hold).
    basis : Basis
        ``TIME`` or ``DISTANCE``.

    Before the first breakpoint the first value holds; after the last, the last.

    Examples
    --------
    >>> p = Profile((0.0, 1.0), (0.0, 10.0), ProfileInterpolation.LINEAR)
    >>> float(p.value(0.25)), float(p.value(5.0))
    (2.5, 10.0)
    """

    breakpoints: tuple[float, ...]
    values: tuple[float, ...]
    interpolation: ProfileInterpolation = ProfileInterpolation.LINEAR
    basis: Basis = Basis.TIME

    def __post_init__(self) -> None:
        if len(self.breakpoints) != len(self.values) or not self.breakpoints:
            raise ValueError("a profile needs as many values as breakpoints, at least one")
        if any(b2 < b1 for b1, b2 in zip(self.breakpoints, self.breakpoints[1:])):
            raise ValueError("profile breakpoints must be non-decreasing")
        if not all(map(math.isfinite, self.breakpoints)) or not all(map(math.isfinite, self.values)):
            raise ValueError("profile breakpoints and values must be finite")

    @classmethod
    def constant(cls, value: float) -> Profile:
        """A profile that is ``value`` at every time."""
        return cls((0.0,), (float(value),))

    @property
    def is_constant(self) -> bool:
        """True when the profile takes one value everywhere."""
        return len(set(self.values)) == 1

    def value(self, s: Any) -> Any:
        """Numeric value at time or distance ``s`` (array-like)."""
        import numpy as np

        s = np.asarray(s, dtype=float)
        bp, val = np.asarray(self.breakpoints), np.asarray(self.values)
        if self.interpolation is ProfileInterpolation.LINEAR:
            return np.interp(s, bp, val)
        idx = np.searchsorted(bp, s, side="right") - 1
        return val[np.clip(idx, 0, len(val) - 1)]

    def segment(self, s: float) -> tuple[float, float]:
        """Value and slope of the piece that starts at ``s`` and runs to the next breakpoint.

        Returns
        -------
        value : float
            The profile's value just after ``s`` (right limit).
        slope : float
            d(value)/ds on that piece [unit per s or per m]; 0 for held profiles
            and outside the breakpoints.
        """
        bp, val = self.breakpoints, self.values
        k = bisect.bisect_right(bp, s) - 1  # (the breakpoints are sorted: numpy's searchsorted on a tuple copies it)
        if k < 0:
            return val[0], 0.0
        if k >= len(bp) - 1:
            return val[-1], 0.0
        if self.interpolation is ProfileInterpolation.PREVIOUS:
            return val[k], 0.0
        slope = (val[k + 1] - val[k]) / (bp[k + 1] - bp[k])
        return val[k] + slope * (s - bp[k]), slope

    def breaks(self) -> tuple[float, ...]:
        """Breakpoints where the value or its slope changes (segment boundaries)."""
        return tuple(sorted(set(self.breakpoints))) if len(self.breakpoints) > 1 else ()

    def crossings(self, level: float) -> tuple[float, ...]:
        """Times (or distances) where a linear profile passes through ``level``."""
        if self.interpolation is ProfileInterpolation.PREVIOUS:
            return ()
        out = []
        bp, val = self.breakpoints, self.values
        for k in range(len(bp) - 1):
            a, b = val[k] - level, val[k + 1] - level
            if a * b < 0 and bp[k + 1] > bp[k]:
                out.append(bp[k] + (bp[k + 1] - bp[k]) * a / (a - b))
        return tuple(out)

    def steps(self) -> tuple[float, ...]:
        """Breakpoints where the value jumps (every one of a held profile, repeated ones of a linear one)."""
        bp, val = self.breakpoints, self.values
        if self.interpolation is ProfileInterpolation.PREVIOUS:
            return tuple(b for k, b in enumerate(bp[1:], 1) if val[k] != val[k - 1])
        return tuple(b for k, b in enumerate(bp[1:], 1) if b == bp[k - 1] and val[k] != val[k - 1])

    def symbolic(self, s: ca.SX) -> ca.SX:
        """The profile as a CasADi expression of ``s`` (used for profiles over distance)."""
        import casadi as ca

        bp, val = self.breakpoints, self.values
        if self.is_constant:
            return ca.SX(val[0])
        if self.interpolation is ProfileInterpolation.PREVIOUS:
            expr = ca.SX(val[0])
            for k in range(1, len(bp)):
                expr = ca.if_else(s >= bp[k], val[k], expr)
            return expr
        expr = ca.SX(val[0])
        for k in range(len(bp) - 1):
            if bp[k + 1] == bp[k]:
                expr = ca.if_else(s >= bp[k], val[k + 1], expr)
                continue
            slope = (val[k + 1] - val[k]) / (bp[k + 1] - bp[k])
            expr = ca.if_else(s >= bp[k], val[k] + slope * (s - bp[k]), expr)
        return ca.if_else(s >= bp[-1], val[-1], expr)
