"""The kinetic-friction table law as CasADi expressions (tire-model.md, section 5).

The table (``slip_vector``, ``kinetic_friction_coefficient_vector``) is turned
once, in numpy, into a piecewise cubic in ascending powers of the distance to
each piece's anchor. The same piece list is then evaluated on any CasADi type
(:class:`casadi.SX`, :class:`casadi.MX`, :class:`casadi.DM`), on a float or on a
numpy array, so that the simulator, the MPC and the tests share one law.

The pieces, for breakpoints ``x_0 < ... < x_{n-1}``:

- ``s < x_0``: the left extrapolation, anchored at ``x_0``;
- ``x_{k-1} <= s < x_k``: the interpolant of segment ``k - 1``, anchored at
  ``x_{k-1}``;
- ``s >= x_{n-1}``: the right extrapolation, anchored at ``x_{n-1}``.

A breakpoint thus always selects the piece that starts there, whose value at
distance 0 is the table value itself, exactly. The selection is a chain of
non-short-circuit :func:`casadi.if_else`; CasADi evaluates an unselected branch
as an exact 0, even when it is infinite or NaN, so the value and its first
derivative (:func:`casadi.jacobian`) are finite wherever the selected piece is.

No clamping to ``[0, mu_s]`` happens here; the caller does it (section 5).
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable, Sequence
from numbers import Real
from typing import Any, TypeVar

import casadi as ca
import numpy as np
from numpy.typing import NDArray

from .errors import ParameterError
from .options import Extrapolation, Interpolation

__all__ = ["FrictionTable", "makima_slopes"]

_Sym = TypeVar("_Sym", ca.SX, ca.MX, ca.DM)
#: What the public laws accept, and return the same kind of.
_Input = TypeVar("_Input", float, NDArray[np.float64], ca.SX, ca.MX, ca.DM)

#: scipy's ``break_mult``: a node whose weight sum ``f1 + f2`` is at most this
#: fraction of the largest one keeps the fill slope ``(m[k-2] + m[k+1]) / 2``.
_BREAK_MULT = 1.0e-9


def makima_slopes(x: NDArray[np.float64], y: NDArray[np.float64]) -> NDArray[np.float64]:
    """Node slopes of the modified Akima ("makima") cubic, as scipy computes them.

    A one-dimensional port of ``scipy.interpolate.Akima1DInterpolator(x, y,
    method="makima")``: the same operations in the same order, so the slopes
    agree to the last bit.

    Parameters
    ----------
    x : ndarray, shape (n,)
        Strictly increasing breakpoints, ``n >= 2``.
    y : ndarray, shape (n,)
        Values at the breakpoints.

    Returns
    -------
    ndarray, shape (n,)
        The first derivative of the interpolant at each breakpoint.

    Notes
    -----
    - Two points: both slopes are the secant slope (the cubic is the line).
    - Otherwise the ``n - 1`` secant slopes ``m`` are padded with two slopes on
      each side by linear extrapolation (``m[-1] = 2 m[0] - m[1]``,
      ``m[-2] = 2 m[-1] - m[0]``, likewise on the right); three points are the
      general case with this padding.
    - The slope at node ``k`` is ``m[k-1] + f2 / (f1 + f2) * (m[k] - m[k-1])``
      with ``f1 = |m[k+1] - m[k]| + |m[k+1] + m[k]| / 2`` and
      ``f2 = |m[k-1] - m[k-2]| + |m[k-1] + m[k-2]| / 2``: a convex combination
      of the two adjacent secant slopes.
    - Where ``f1 + f2 <= 1e-9 * max(f1 + f2)`` (all four slopes around the node
      are equal and zero, or nearly, e.g. inside a flat run; or every node when
      the data lie on one line) the slope is the fill value
      ``(m[k-2] + m[k+1]) / 2``. Three or more equal consecutive values
      therefore give zero slopes on that run: no overshoot on flat runs.
    """
    x, y = np.asarray(x, dtype=float), np.asarray(y, dtype=float)
    if y.shape[0] == 2:
        return np.full(2, (y[1] - y[0]) / (x[1] - x[0]))
    m = np.empty(x.shape[0] + 3)
    m[2:-2] = np.diff(y) / np.diff(x)
    m[1] = 2.0 * m[2] - m[3]
    m[0] = 2.0 * m[1] - m[2]
    m[-2] = 2.0 * m[-3] - m[-4]
    m[-1] = 2.0 * m[-2] - m[-3]
    t = 0.5 * (m[3:] + m[:-3])
    dm = np.abs(np.diff(m))
    pm = np.abs(m[1:] + m[:-1])
    f1 = dm[2:] + 0.5 * pm[2:]
    f2 = dm[:-2] + 0.5 * pm[:-2]
    f12 = f1 + f2
    ind = np.nonzero(f12 > _BREAK_MULT * np.max(f12))[0]
    t[ind] = m[ind + 1] + (f2[ind] / f12[ind]) * (m[ind + 2] - m[ind + 1])
    return t


def _as_vector(name: str, data: Sequence[float] | NDArray[np.float64]) -> NDArray[np.float64]:
    """Return ``data`` as a finite 1-D float array, or raise a :class:`ParameterError`."""
    try:
        array = np.asarray(data, dtype=float)
    except (TypeError, ValueError) as exc:
        raise ParameterError(name, data, "must be a vector of numbers") from exc
    if array.ndim != 1:
        raise ParameterError(name, data, "must be a one-dimensional vector")
    if not np.all(np.isfinite(array)):
        raise ParameterError(name, data, "every element must be finite")
    return array


def _horner(coefficients: tuple[float, ...], dx: _Sym) -> _Sym:
    """Evaluate ``sum(coefficients[i] * dx**i)``, leaving out zero high-order terms."""
    degree = len(coefficients) - 1
    while degree > 0 and coefficients[degree] == 0.0:
        degree -= 1
    result: _Sym = coefficients[degree] + 0 * dx if degree == 0 else coefficients[degree] * dx
    for i in range(degree - 1, -1, -1):
        result = coefficients[i] + result if i == 0 else (coefficients[i] + result) * dx
    return result


@dataclasses.dataclass(frozen=True)
class FrictionTable:
    """Kinetic friction coefficient as a function of slip, from a table.

    Parameters
    ----------
    breakpoints : sequence of float
        ``slip_vector``: strictly increasing, at least 2 points, finite.
        Relative slip [-] or absolute slip [rad/s], as the caller chose.
    values : sequence of float
        ``kinetic_friction_coefficient_vector``: one value per breakpoint,
        finite. (The rule "every element > 0" is the parameter layer's.)
    interpolation : Interpolation or str, default Linear
        Linear: piecewise linear. Smooth: piecewise cubic Hermite with the
        modified Akima slopes of :func:`makima_slopes` (continuous first
        derivative; the curve of scipy's ``Akima1DInterpolator(x, y,
        method="makima")``).
    extrapolation : Extrapolation or str, default Linear
        Linear: continue with the end derivative of the interpolant (the end
        segment's slope for Linear, the cubic's end slope for Smooth), so the
        first derivative is continuous at the ends. Nearest: hold the end
        value. Error: hold the end value as well; the simulator watches
        :meth:`in_range_margin` and stops with an error when it turns
        negative.

    Attributes
    ----------
    slopes : ndarray
        What the interpolant needs, computed at construction: the ``n - 1``
        segment slopes (Linear) or the ``n`` makima node slopes (Smooth).
        Read-only.

    Raises
    ------
    ParameterError
        If the breakpoints are not a finite, strictly increasing vector of at
        least 2 points, or the values are not finite or of another length.

    Notes
    -----
    When every breakpoint is >= 0 the table is :attr:`symmetric` and is
    evaluated at ``|s|`` (section 5). The result is not clamped to
    ``[0, mu_s]``: the caller clamps it, and linear extrapolation may well
    leave that interval.
    """

    breakpoints: Sequence[float]
    values: Sequence[float]
    interpolation: Interpolation = Interpolation.LINEAR
    extrapolation: Extrapolation = Extrapolation.LINEAR
    slopes: NDArray[np.float64] = dataclasses.field(init=False, repr=False, compare=False)
    _pieces: tuple[tuple[float, tuple[float, ...]], ...] = dataclasses.field(
        init=False, repr=False, compare=False
    )

    def __post_init__(self) -> None:
        x = _as_vector("slip_vector", self.breakpoints)
        y = _as_vector("kinetic_friction_coefficient_vector", self.values)
        if x.shape[0] < 2:
            raise ParameterError("slip_vector", self.breakpoints, "must have at least 2 points")
        if not np.all(np.diff(x) > 0.0):
            raise ParameterError("slip_vector", self.breakpoints, "must be strictly increasing")
        if y.shape != x.shape:
            raise ParameterError(
                "kinetic_friction_coefficient_vector",
                self.values,
                f"must have the same length as slip_vector ({x.shape[0]})",
            )
        interpolation = Interpolation.parse(self.interpolation, "friction_interpolation_type")
        extrapolation = Extrapolation.parse(self.extrapolation, "friction_extrapolation_type")
        segments, slopes = _segments(x, y, interpolation)
        slopes.setflags(write=False)
        # Linear extrapolation continues the end derivative: the end secant or makima slope.
        held = extrapolation is not Extrapolation.LINEAR
        left = (float(x[0]), (float(y[0]), 0.0 if held else float(slopes[0])))
        right = (float(x[-1]), (float(y[-1]), 0.0 if held else float(slopes[-1])))
        fields = {
            "breakpoints": tuple(float(v) for v in x),
            "values": tuple(float(v) for v in y),
            "interpolation": interpolation,
            "extrapolation": extrapolation,
            "slopes": slopes,
            "_pieces": (left, *segments, right),
        }
        for name, value in fields.items():
            object.__setattr__(self, name, value)

    @property
    def symmetric(self) -> bool:
        """True when every breakpoint is >= 0: the curve is evaluated at ``|s|``."""
        return self.breakpoints[0] >= 0.0

    @property
    def range(self) -> tuple[float, float]:
        """The first and the last breakpoint."""
        return (self.breakpoints[0], self.breakpoints[-1])

    def evaluate(self, s: _Input) -> _Input:
        """Kinetic friction coefficient at slip ``s``, unclamped.

        Parameters
        ----------
        s : float, ndarray, casadi.DM, casadi.SX or casadi.MX
            Slip, in the table's unit; a matrix is evaluated element-wise.

        Returns
        -------
        Same kind as ``s``
            A float for a real number, an array of the same shape for an
            array, otherwise a CasADi matrix of the type of ``s``. Value and
            first derivative are finite for every finite ``s`` (at ``s = 0`` of
            a symmetric table the derivative of ``|s|`` is taken as 0).
        """
        return _apply(self._expression, s)

    __call__ = evaluate

    def in_range_margin(self, s: _Input) -> _Input:
        """Zero-crossing indicator of the table range.

        Parameters
        ----------
        s : float, ndarray, casadi.DM, casadi.SX or casadi.MX
            Slip, in the table's unit.

        Returns
        -------
        Same kind as ``s``
            ``min(s_eff - first, last - s_eff)`` with ``s_eff = |s|`` for a
            symmetric table, else ``s``: positive inside the range, 0 on its
            ends, negative outside. For a symmetric table whose first
            breakpoint is 0, ``|s|`` cannot fall below the range and the
            margin is ``last - |s|`` alone, so that it does not touch 0 at
            ``s = 0``.
        """
        return _apply(self._margin, s)

    def in_range(self, s: _Input) -> _Input:
        """Whether the table covers ``s``: ``in_range_margin(s) >= 0``.

        Parameters
        ----------
        s : float, ndarray, casadi.DM, casadi.SX or casadi.MX
            Slip, as for :meth:`in_range_margin`.

        Returns
        -------
        float, ndarray or CasADi comparison, after ``s``
            1.0 where ``s`` (``|s|`` if symmetric) lies in the closed range,
            0.0 elsewhere; a symbolic comparison for symbolic ``s``.
        """
        return _apply(lambda v: self._margin(v) >= 0, s)

    def casadi_function(self, name: str = "mu_k_table") -> ca.Function:
        """The table law as a :class:`casadi.Function` ``(S) -> (mu_k)`` on SX.

        Parameters
        ----------
        name : str, default "mu_k_table"
            Name of the function.

        Returns
        -------
        casadi.Function
            One scalar input ``"S"``, one scalar output ``"mu_k"``.
        """
        s = ca.SX.sym("S")
        return ca.Function(name, [s], [self._expression(s)], ["S"], ["mu_k"])

    def _effective(self, s: _Sym) -> _Sym:
        return ca.fabs(s) if self.symmetric else s

    def _expression(self, s: _Sym) -> _Sym:
        s_eff = self._effective(s)
        (anchor, coefficients), *rest = reversed(self._pieces)
        result = _horner(coefficients, s_eff - anchor)
        for threshold, (anchor, coefficients) in zip(reversed(self.breakpoints), rest):
            result = ca.if_else(s_eff < threshold, _horner(coefficients, s_eff - anchor), result)
        return result

    def _margin(self, s: _Sym) -> _Sym:
        s_eff = self._effective(s)
        first, last = self.range
        upper = last - s_eff
        if self.symmetric and first == 0.0:
            return upper
        return ca.fmin(s_eff - first, upper)


def _segments(
    x: NDArray[np.float64], y: NDArray[np.float64], interpolation: Interpolation
) -> tuple[list[tuple[float, tuple[float, ...]]], NDArray[np.float64]]:
    """Interior pieces ``(anchor, ascending coefficients)``, and the slopes they are made of.

    Smooth uses the coefficient formulas of scipy's ``CubicHermiteSpline``.
    """
    h = np.diff(x)
    secant = np.diff(y) / h
    if interpolation is Interpolation.LINEAR:
        coefficients = np.stack([y[:-1], secant])
        return _anchored(x, coefficients), secant
    t = makima_slopes(x, y)
    curvature = (t[:-1] + t[1:] - 2.0 * secant) / h
    coefficients = np.stack([y[:-1], t[:-1], (secant - t[:-1]) / h - curvature, curvature / h])
    return _anchored(x, coefficients), t


def _anchored(
    x: NDArray[np.float64], coefficients: NDArray[np.float64]
) -> list[tuple[float, tuple[float, ...]]]:
    """One piece per segment: its left breakpoint and the column of ``coefficients``."""
    columns = coefficients.T.tolist()
    return [(float(x[k]), tuple(column)) for k, column in enumerate(columns)]


def _apply(law: Callable[[Any], Any], s: Any) -> Any:
    """Evaluate a law written for CasADi matrices on ``s`` of any supported kind."""
    if isinstance(s, (ca.SX, ca.MX, ca.DM)):
        return law(s)
    if isinstance(s, (Real, np.number)):
        return float(law(ca.DM(float(s))))
    array = np.asarray(s, dtype=float)
    result = law(ca.DM(array.ravel()))
    return np.asarray(result, dtype=float).reshape(array.shape)
