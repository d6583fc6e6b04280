"""The ``[expect]`` section: what an automated scenario test checks, and the figures it measures.

Checking the section imports neither NumPy nor the engine (a bad bound is reported at once); the figures are
measured with the result's own arrays.
"""

from __future__ import annotations

import math
import operator
from collections.abc import Callable, Mapping
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

from tiremodel.errors import ParameterError, ScenarioError
from tiremodel.units import Kind, to_si

if TYPE_CHECKING:
    from tiremodel.results import SimulationResult

__all__ = ["Check", "CHECKS", "FIGURES", "SWEEP_FIGURES", "measure", "check_expectations", "parse_expectations"]

_MODES = {"traction": {0}, "slipping": {1, -1}, "slip": {1, -1}, "slip+": {1}, "slip-": {-1}}


def _mean_acceleration(r: SimulationResult) -> float:
    dt = r.t[-1] - r.t[0]
    return float((r.V_x[-1] - r.V_x[0]) / dt) if dt > 0 else 0.0


def _stopping_distance(r: SimulationResult) -> float:
    k = _stop_row(r)
    return float(r.x[k] - r.x[0]) if k is not None else float("inf")


def _stopping_time(r: SimulationResult) -> float:
    k = _stop_row(r)
    return float(r.t[k] - r.t[0]) if k is not None else float("inf")


def _stop_row(r: SimulationResult) -> int | None:
    """The row at which a car moving forward came to rest: the run's stop (``stop_when = "stopped"``, its last
    row), else the first row with V_x <= 0 (to 1e-9 m/s); None for a car that never stopped, or never moved.

    (It was the last row whenever the run ended at rest or moving backwards: a car held by its brake for seconds
    after stopping, or rolled back down a slope, had the run's duration and end point as its stop.)
    """
    if any(e.kind == "stop" and e.reason == "stopped" for e in r.events):
        return len(r.t) - 1
    V = r.V_x
    if len(V) < 2 or not V[0] > 1e-9:
        return None
    k = int((V <= 1e-9).argmax())
    return k if V[k] <= 1e-9 else None


ESTIMATE_SETTLING = 0.15
"""[s] after the first breakaway, the time an estimating controller's belief is given to settle: the bisection
of its first bracket of mu_s takes a few 10 ms samples (control.md: "after the first breakaway")."""


def _estimate_error(coefficient: str) -> Callable[[SimulationResult], float]:
    """The largest |mu_est - mu| of an estimating controller after its first breakaway (control.md).

    Over the rows from :data:`ESTIMATE_SETTLING` after the first breakaway
    from traction on; the road's coefficient is the result's ``mu_s`` /
    ``mu_k`` column (a constant road: control.md's goal is for one). NaN
    without an estimate (no estimating controller), without a breakaway, or
    with no row that late.
    """
    def figure(r: SimulationResult) -> float:
        if f"{coefficient}_est" not in r.signals:
            return math.nan
        first = next((e.t for e in r.events if e.kind == "mode" and e.from_mode == 0 and e.to_mode != 0), None)
        if first is None:
            return math.nan
        settled = r.t >= first + ESTIMATE_SETTLING
        if not settled.any():
            return math.nan
        return float(abs(r.signals[f"{coefficient}_est"][settled] - r.signals[coefficient][settled]).max())
    return figure


FIGURES: dict[str, Callable[[SimulationResult], float]] = {
    "max_abs_slip": lambda r: float(abs(r.S).max()),
    "mean_acceleration": _mean_acceleration,
    "stopping_distance": _stopping_distance,
    "stopping_time": _stopping_time,
    "traction_fraction": lambda r: float((r.mode == 0).mean()),
    "final_speed": lambda r: float(r.V_x[-1]),
    "max_abs_force": lambda r: float(abs(r.F_x).max()),
    "distance": lambda r: float(r.x[-1] - r.x[0]),
    "estimate_error_mu_s": _estimate_error("mu_s"),
    "estimate_error_mu_k": _estimate_error("mu_k"),
}
"""Figures measured on every run (SI units), printed by ``tiremodel run``."""

SWEEP_FIGURES = ("stopping_distance", "stopping_time", "mean_acceleration", "max_abs_slip", "traction_fraction",
                 "final_speed")
"""The figures of a sweep's RESULTS.csv (scenario-format.md), empty where they do not apply."""


@dataclass(frozen=True)
class Check:
    """One key of ``[expect]``: a figure, a comparison and the unit kind of its bound."""

    figure: str
    compare: Callable[[float, float], bool]
    symbol: str
    kind: Kind


CHECKS: dict[str, Check] = {
    "max_abs_slip": Check("max_abs_slip", operator.le, "<=", Kind.DIMENSIONLESS),
    "min_mean_acceleration": Check("mean_acceleration", operator.ge, ">=", Kind.ACCELERATION),
    "max_mean_acceleration": Check("mean_acceleration", operator.le, "<=", Kind.ACCELERATION),
    "max_stopping_distance": Check("stopping_distance", operator.le, "<=", Kind.LENGTH),
    "min_stopping_distance": Check("stopping_distance", operator.ge, ">=", Kind.LENGTH),
    "max_stopping_time": Check("stopping_time", operator.le, "<=", Kind.TIME),
    "min_traction_fraction": Check("traction_fraction", operator.ge, ">=", Kind.DIMENSIONLESS),
    "max_traction_fraction": Check("traction_fraction", operator.le, "<=", Kind.DIMENSIONLESS),
    "max_final_speed": Check("final_speed", operator.le, "<=", Kind.VELOCITY),
    "min_final_speed": Check("final_speed", operator.ge, ">=", Kind.VELOCITY),
    "min_distance": Check("distance", operator.ge, ">=", Kind.LENGTH),
    "max_estimate_error_mu_s": Check("estimate_error_mu_s", operator.le, "<=", Kind.DIMENSIONLESS),
    "max_estimate_error_mu_k": Check("estimate_error_mu_k", operator.le, "<=", Kind.DIMENSIONLESS),
}
"""The keys ``[expect]`` accepts besides ``final_mode``."""


_NOT_DEFINED = {"estimate_error_mu_s": "no estimate after a first breakaway",
                "estimate_error_mu_k": "no estimate after a first breakaway"}
"""How a figure that is not defined for a run is shown (a stopping figure: "not stopped")."""


def measure(result: SimulationResult) -> dict[str, float]:
    """Every figure of :data:`FIGURES` for one run."""
    return {name: fn(result) for name, fn in FIGURES.items()}


_RANGES: dict[str, tuple[float, float]] = {
    "max_abs_slip": (0.0, math.inf), "traction_fraction": (0.0, 1.0), "stopping_distance": (0.0, math.inf),
    "stopping_time": (0.0, math.inf), "estimate_error_mu_s": (0.0, math.inf), "estimate_error_mu_k": (0.0, math.inf)}
"""The values a figure can take (the others: any): a bound outside them can never be met."""


def parse_expectations(expect: Mapping[str, Any], file: str, *, slip_kind: Kind = Kind.DIMENSIONLESS) -> dict[str, Any]:
    """Check the ``[expect]`` keys and convert their bounds to SI.

    Raises
    ------
    ScenarioError
        Unknown key, wrong unit, unknown final mode.
    """
    out: dict[str, Any] = {}
    for key, raw in expect.items():
        name = f"expect.{key}"
        if key == "final_mode":
            text = str(raw).strip().lower() if not isinstance(raw, int) or isinstance(raw, bool) else raw
            if isinstance(text, int) and text in (-1, 0, 1):
                out[key] = {text}
            elif text in _MODES:
                out[key] = _MODES[text]  # type: ignore[index]
            else:
                raise ScenarioError(f"{name}: {raw!r} must be \"traction\", \"slipping\", \"slip+\", \"slip-\" "
                                    "or -1, 0, 1", file, name)
            continue
        check = CHECKS.get(key)
        if check is None:
            allowed = ", ".join(["final_mode", *CHECKS])
            raise ScenarioError(f"{name}: unknown expectation; allowed: {allowed}", file, name)
        # |S| is dimensionless as a relative slip, an angular velocity as an absolute one (tire-model.md, section 4)
        kind = slip_kind if key == "max_abs_slip" else check.kind
        try:
            out[key] = to_si(raw, kind, name)
        except ParameterError as exc:
            raise ScenarioError(f"{name}: {raw!r} {exc.rule}", file, name) from None
        lo, hi = _RANGES.get(check.figure, (-math.inf, math.inf))
        if not lo <= out[key] <= hi:
            raise ScenarioError(f"{name}: {raw!r} can never be met: {check.figure} is in [{lo:g}, {hi:g}]", file, name)
    for key, check in CHECKS.items():  # a min above its max can never pass: bad input, not a failure
        if check.symbol == ">=" and key in out:
            top = next((k for k, c in CHECKS.items() if c.figure == check.figure and c.symbol == "<="), None)
            if top in out and out[key] > out[top]:
                raise ScenarioError(f"expect.{key}: {expect[key]!r} is above expect.{top} = {expect[top]!r}; "
                                    "no run can meet both", file, f"expect.{key}")
    return out


def check_expectations(result: SimulationResult, expect: Mapping[str, Any], file: str, *,
                       slip_kind: Kind = Kind.DIMENSIONLESS) -> tuple[bool, list[str]]:
    """Compare a run with its ``[expect]`` section.

    Returns
    -------
    passed : bool
    lines : list of str
        One ``figure = value op bound`` text per check, failures marked ``FAIL``.
    """
    bounds = parse_expectations(expect, file, slip_kind=slip_kind)
    figures = measure(result)
    ok = True
    lines: list[str] = []
    for key, bound in bounds.items():
        if key == "final_mode":
            final = int(result.mode[-1])
            good = final in bound
            wanted = " or ".join(str(m) for m in sorted(bound))
            lines.append(f"final_mode = {final} in {{{wanted}}}{'' if good else ' FAIL'}")
        else:
            check = CHECKS[key]
            value = figures[check.figure]
            good = bool(math.isfinite(value) and check.compare(value, bound))
            shown = _NOT_DEFINED.get(check.figure, "not stopped") if not math.isfinite(value) else f"{value:.6g}"
            lines.append(f"{check.figure} = {shown} {check.symbol} {bound:.6g}{'' if good else ' FAIL'}")
        ok = ok and good
    return ok, lines
