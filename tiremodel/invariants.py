"""The physics a simulation result must obey on every row (tire-model.md, sections 5, 6 and 10).

:func:`find_violations` lists, for each invariant, the first row that breaks
it; :func:`check_invariants` raises a :class:`~tiremodel.errors.SolverError`
naming the earliest. Both read only the result's named arrays (``t, mode, F_x,
v_s, F_s, F_k, N, mu_s, mu_k``) and the tire's parameters, so they check a run
of any plant (quarter car, test rig) and any friction model the same way.

The invariants, in the order they are reported when several break at the same
row:

=====================  ==========================================================
name                   the rule
=====================  ==========================================================
``non-finite``         every checked column is finite (a failure is never a NaN)
``mode value``         the mode is -1, 0 or +1 (section 6; no internal code leaks)
``friction limits``    F_s = mu_s*N_eff and F_k = mu_k*N_eff, with N_eff = N if
                       N >= F_vertical_threshold, else 0 (section 5)
``positive work``      while slipping, F_x*v_s >= 0: friction never does positive
                       work on the tire (section 10)
``missed reversal``    while slipping with N_eff > 0, the mode's sign agrees with
                       v_s: a row in mode +1 with v_s < -tol crossed zero unseen
``kinetic force``      while slipping, F_x = mode*F_k (sign and magnitude); for the
                       table model F_k is the table at the row's own slip
``static limit``       in traction, |F_x| <= F_s (section 6: beyond it the tire
                       breaks away)
``traction unloaded``  in traction, N_eff > 0 (section 6: N_eff = 0 forces slipping)
``traction slipping``  in traction, |v_s| <= v_traction_threshold (v_s = 0 is
                       enforced; a tire only locks inside the band)
=====================  ==========================================================

Rows that look special, and how they are treated:

- A row at an event instant shows the state *after* the transition (a lock
  has already reset the velocities onto v_s = 0, a breakaway already slips at
  v_s = 0, a reversal already slips on the new side with v_s within the event
  location error of zero). It is checked like any other row; the tolerances
  below cover the location error.
- A row at an input step (a torque or a road-friction step) shows the inputs
  after the step and the modes they forced (right-continuous holds); checked
  like any other row.
- The row at which a run stopped (``stop_when = "stopped"``, a friction table
  left under Error extrapolation) is the state at that instant, before the run
  was frozen, at a time that may be off the output grid; checked like any
  other row. Rows of a partial result attached to an error end at the last
  row computed and are checked the same way.
- Rows with N_eff = 0 (N < F_vertical_threshold, including a lifted wheel,
  N <= 0): F_s = F_k = 0, so F_x must be 0 and the tire must be slipping. The
  *side* of the slip is not compared with v_s there, since neither side
  carries a force; the comparison resumes at the first loaded row, so a
  reversal missed during the lift-off still shows.

Tolerances (the defaults of the keyword arguments):

- forces: ``rtol`` relative to the force limit it is compared with, plus
  ``atol`` [N]. IDAS solves F_x as an algebraic state in kN to a relative
  tolerance of 1e-9 and an absolute one of 1e-9 kN; breakaway is located on
  a guard scaled by the force scale, and the simulator's locking hysteresis
  is 1e-6 of F_s. A force error of 1e-6 relative is a thousand times above
  what the solver leaves and far below anything physical.
- slip velocity: ``v_rtol * v_traction_threshold`` [m/s]. The reversal guard
  is sigma*v_s / v_traction_threshold, located by IDAS to its event tolerance
  (1e-6 of the guard or better), so after a located crossing v_s is on the
  wrong side by at most about 1e-6 * v_traction_threshold. 1e-3 of the
  threshold (the width of the band's own hysteresis) leaves a margin of a
  thousand while a missed reversal overshoots by orders of magnitude more
  within one output step.
- power: the positive-work test allows F_x*v_s down to
  -(atol*|v_s| + (F_k + atol)*v_tol'), with v_tol' the slip-velocity
  tolerance above: the work rate of the force error at the row's slip speed
  (a lifted wheel spinning at 200 m/s with F_x = -1e-11 N does no work worth
  the name) plus that of the largest force over the velocity error a located
  event may leave.
"""

from __future__ import annotations

import functools
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from .errors import SolverError
from .parameters import TireParameters
from .results import SimulationResult

__all__ = ["FORCE_RTOL", "FORCE_ATOL", "VELOCITY_RTOL", "Violation", "find_violations", "check_invariants"]

FORCE_RTOL = 1e-6
"""Relative tolerance of force comparisons (of the force limit compared with)."""

FORCE_ATOL = 1e-3
"""Absolute tolerance of force comparisons [N]."""

VELOCITY_RTOL = 1e-3
"""Slip-velocity tolerance as a fraction of ``v_traction_threshold``."""

_COLUMNS = ("t", "mode", "F_x", "v_s", "F_s", "F_k", "N", "mu_s", "mu_k")


@dataclass(frozen=True)
class Violation:
    """The first row of a result that breaks one invariant.

    Attributes
    ----------
    time : float
        The row's time [s].
    row : int
        The row's index.
    invariant : str
        Its name (module docstring's table).
    message : str
        One line: the time, the invariant in words and the values involved.
    """

    time: float
    row: int
    invariant: str
    message: str


@dataclass(frozen=True)
class _Rule:
    name: str
    words: str
    broken: Callable[[dict[str, np.ndarray]], np.ndarray]  # True on the rows that break it
    values: Callable[[dict[str, np.ndarray], int], str]  # the values to quote at a row


def _num(x: float, unit: str = "") -> str:
    return f"{x:.6g}{' ' + unit if unit else ''}"


def _quote(**cols: str) -> Callable[[dict[str, np.ndarray], int], str]:
    """A quoter of the named columns with their units: ``F_x = 2747.4 N, v_s = -0.0132 m/s``."""
    def values(s: dict[str, np.ndarray], i: int) -> str:
        return ", ".join(f"{name} = {_num(float(s[name][i]), unit)}" for name, unit in cols.items())
    return values


@functools.lru_cache(maxsize=64)
def _rules(v_traction_threshold: float, F_vertical_threshold: float, rtol: float, atol: float,
           v_rtol: float) -> tuple[_Rule, ...]:
    """The rules for a tire's thresholds [m/s, N] and the tolerances (made once for each)."""
    v_tol = v_rtol * v_traction_threshold

    def near(a: np.ndarray, b: np.ndarray) -> np.ndarray:
        return np.abs(a - b) <= rtol * np.abs(b) + atol

    # ``s`` carries the masks every rule shares, made once by find_violations: slipping, traction, loaded

    def finite(s: dict[str, np.ndarray]) -> np.ndarray:
        ok = np.isfinite(s[_COLUMNS[0]])
        for c in _COLUMNS[1:]:
            ok &= np.isfinite(s[c])
        return ~ok

    def bad_limits(s: dict[str, np.ndarray]) -> np.ndarray:
        return ~(near(s["F_s"], s["mu_s"] * s["N_eff"]) & near(s["F_k"], s["mu_k"] * s["N_eff"]))

    return (
        _Rule("non-finite", "a value is not finite", finite,
              lambda s, i: ", ".join(f"{c} = {float(s[c][i])}" for c in _COLUMNS if not np.isfinite(s[c][i]))),
        _Rule("mode value", "mode is not -1, 0 or +1", lambda s: s["slipping"] & (np.abs(s["mode"]) != 1),
              _quote(mode="")),
        _Rule("friction limits", "F_s != mu_s*N_eff or F_k != mu_k*N_eff", bad_limits,
              _quote(F_s="N", F_k="N", mu_s="", mu_k="", N_eff="N")),
        _Rule("positive work", "friction does positive work while slipping",
              lambda s: s["slipping"] & (s["F_x"] * s["v_s"] < -(atol * np.abs(s["v_s"]) + (s["F_k"] + atol) * v_tol)),
              _quote(F_x="N", v_s="m/s")),
        _Rule("missed reversal", "the mode's sign disagrees with v_s (a slip reversal missed)",
              lambda s: s["slipping"] & s["loaded"] & (s["mode"] * s["v_s"] < -v_tol),
              _quote(mode="", v_s="m/s")),
        _Rule("kinetic force", "F_x != mode*F_k while slipping",
              lambda s: s["slipping"] & ~near(s["F_x"], s["mode"] * s["F_k"]),
              _quote(mode="", F_x="N", F_k="N")),
        _Rule("static limit", "|F_x| > F_s = mu_s*N_eff in traction",
              lambda s: s["traction"] & (np.abs(s["F_x"]) > (1 + rtol) * s["F_s"] + atol),
              _quote(F_x="N", F_s="N")),
        _Rule("traction unloaded", "traction with N below F_vertical_threshold",
              lambda s: s["traction"] & ~s["loaded"],
              lambda s, i: f"N = {_num(float(s['N'][i]), 'N')}, "
                           f"F_vertical_threshold = {_num(F_vertical_threshold, 'N')}"),
        _Rule("traction slipping", "|v_s| > v_traction_threshold in traction",
              lambda s: s["traction"] & (np.abs(s["v_s"]) > v_traction_threshold),
              _quote(v_s="m/s")),
    )


def find_violations(result: SimulationResult, params: TireParameters, *, rtol: float = FORCE_RTOL,
                    atol: float = FORCE_ATOL, v_rtol: float = VELOCITY_RTOL) -> list[Violation]:
    """The first row that breaks each invariant, earliest first.

    Parameters
    ----------
    result : SimulationResult
        A run's result (complete or partial), with the columns ``t, mode, F_x,
        v_s, F_s, F_k, N, mu_s, mu_k`` [SI].
    params : TireParameters
        The tire the run simulated (``F_vertical_threshold`` [N],
        ``v_traction_threshold`` [m/s]).
    rtol : float
        Relative tolerance of force comparisons [-].
    atol : float
        Absolute tolerance of force comparisons [N].
    v_rtol : float
        Slip-velocity tolerance as a fraction of ``v_traction_threshold`` [-].

    Returns
    -------
    list of Violation
        At most one per invariant; empty when every row is clean. Ties in time
        keep the order of the module docstring's table.
    """
    s = {c: np.asarray(result.signals[c], dtype=float) for c in _COLUMNS}
    if s["t"].size == 0:
        return []
    s["mode"] = np.where(np.isfinite(s["mode"]), s["mode"], 0.5)  # a non-finite mode is no valid mode
    s["N_eff"] = np.where(s["N"] >= params.F_vertical_threshold, s["N"], 0.0)
    s["slipping"] = s["mode"] != 0
    s["traction"] = ~s["slipping"]
    s["loaded"] = s["N_eff"] > 0
    found = []
    with np.errstate(invalid="ignore"):
        for rule in _rules(params.v_traction_threshold, params.F_vertical_threshold, rtol, atol, v_rtol):
            rows = np.flatnonzero(rule.broken(s))
            if rows.size:
                i = int(rows[0])
                t = float(s["t"][i])
                found.append(Violation(t, i, rule.name, f"t = {t:.6g} s: invariant violated: {rule.words} "
                                                        f"({rule.values(s, i)})"))
    return sorted(found, key=lambda v: v.row)  # stable: ties keep the table's order


def check_invariants(result: SimulationResult, params: TireParameters, *, rtol: float = FORCE_RTOL,
                     atol: float = FORCE_ATOL, v_rtol: float = VELOCITY_RTOL) -> None:
    """Raise if any row of ``result`` breaks a physical invariant (module docstring).

    Parameters
    ----------
    result, params, rtol, atol, v_rtol
        As for :func:`find_violations`.

    Raises
    ------
    SolverError
        For the earliest violation: one line naming the time, the invariant
        and the values, with ``time`` set to the row's time [s] and ``status``
        to ``"invariant violated: NAME"``.

    Examples
    --------
    >>> import numpy as np
    >>> rows = dict(t=[0.0, 0.1], mode=[1, 1], F_x=[2800.0, 2800.0], v_s=[0.5, -0.2], F_s=[3600.0] * 2,
    ...             F_k=[2800.0] * 2, N=[4000.0] * 2, mu_s=[0.9] * 2, mu_k=[0.7] * 2)
    >>> res = SimulationResult({k: np.array(v) for k, v in rows.items()})
    >>> check_invariants(res, TireParameters())
    Traceback (most recent call last):
    ...
    tiremodel.errors.SolverError: t = 0.1 s: invariant violated: friction does positive work while slipping \
(F_x = 2800 N, v_s = -0.2 m/s)
    """
    found = find_violations(result, params, rtol=rtol, atol=atol, v_rtol=v_rtol)
    if found:
        first = found[0]
        raise SolverError(first.message, first.time, f"invariant violated: {first.invariant}")
