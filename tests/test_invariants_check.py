"""tiremodel.invariants on synthetic results: each invariant broken alone is named with its time; clean rows pass.

The base result below is clean and holds the rows the checker must accept:
a traction row at the static limit, a breakaway instant (slipping at v_s = 0),
a reversal instant (SLIP- with v_s a location error above zero), a lifted
wheel (N < F_vertical_threshold: no force, slipping on a side that disagrees
with v_s), a reloaded slide, and a table-model row whose F_k is the table's
value at that row's slip.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from tiremodel import SimulationResult, SolverError, TireParameters
from tiremodel.invariants import FORCE_RTOL, VELOCITY_RTOL, check_invariants, find_violations

PARAMS = TireParameters()  # v_traction_threshold 0.01 m/s, F_vertical_threshold 10 N
V_SIGN = VELOCITY_RTOL * PARAMS.v_traction_threshold  # slip-velocity tolerance [m/s]

#        t      mode  F_x      v_s      N       mu_s  mu_k
BASE = [(0.00,  0,   1000.0,  0.0,     4000.0, 0.9,  0.7),    # traction
        (0.01,  0,   3600.0,  1e-4,    4000.0, 0.9,  0.7),    # traction at F_s exactly
        (0.02,  1,   2800.0,  0.0,     4000.0, 0.9,  0.7),    # breakaway instant
        (0.03,  1,   2800.0,  0.5,     4000.0, 0.9,  0.7),    # SLIP+
        (0.04, -1,  -2800.0,  0.5e-5,  4000.0, 0.9,  0.7),    # reversal instant: v_s within tolerance
        (0.05,  1,   0.0,    -0.3,     5.0,    0.9,  0.7),    # lifted: N_eff = 0, side not compared
        (0.06, -1,  -2800.0, -0.3,     4000.0, 0.9,  0.7),    # reloaded slide
        (0.07, -1,  -3000.0, -0.4,     4000.0, 0.9,  0.75)]   # table model: F_k at this row's slip


def result(changes: dict[tuple[int, str], float] | None = None) -> SimulationResult:
    """The base result with ``{(row, column): value}`` changed; F_s and F_k follow mu and N unless given."""
    cols = dict(zip(("t", "mode", "F_x", "v_s", "N", "mu_s", "mu_k"), map(np.array, zip(*BASE))))
    cols = {k: v.astype(float) for k, v in cols.items()}
    for (i, c), v in (changes or {}).items():
        if c in cols:
            cols[c][i] = v
    n_eff = np.where(cols["N"] >= PARAMS.F_vertical_threshold, cols["N"], 0.0)
    cols["F_s"], cols["F_k"] = cols["mu_s"] * n_eff, cols["mu_k"] * n_eff
    for (i, c), v in (changes or {}).items():
        if c in ("F_s", "F_k"):
            cols[c][i] = v
    cols["mode"] = cols["mode"].astype(int) if np.all(np.isfinite(cols["mode"])) else cols["mode"]
    return SimulationResult(cols)


CLEAN = {
    "base": {},
    "traction at F_s within rtol": {(1, "F_x"): 3600.0 * (1 + 0.5 * FORCE_RTOL)},
    "traction braking at -F_s": {(1, "F_x"): -3600.0},
    "SLIP+ with v_s a location error below zero": {(3, "v_s"): -0.5 * V_SIGN},
    "kinetic force within rtol": {(3, "F_x"): 2800.0 * (1 + 0.5 * FORCE_RTOL)},
    "lifted with N <= 0": {(5, "N"): -20.0},
    "lifted and spinning fast, F_x a round-off from zero": {(5, "F_x"): -1e-9, (5, "v_s"): 250.0},
    "signal model with mu_k = 0 slipping at v_s = 0": {(3, "mu_k"): 0.0, (3, "F_x"): 0.0, (3, "v_s"): 0.0},
    "traction inside the band": {(0, "v_s"): -0.9 * PARAMS.v_traction_threshold},
    "N exactly at F_vertical_threshold": {(0, "N"): 10.0, (0, "F_x"): 9.0},
}


@pytest.mark.parametrize("changes", CLEAN.values(), ids=CLEAN.keys())
def test_clean_results_pass(changes):
    res = result(changes)
    check_invariants(res, PARAMS)
    assert find_violations(res, PARAMS) == []


def test_an_empty_result_passes():
    empty = SimulationResult({c: np.zeros(0) for c in ("t", "mode", "F_x", "v_s", "F_s", "F_k", "N", "mu_s", "mu_k")})
    check_invariants(empty, PARAMS)


# (changes, row expected, invariant expected, words and values the message must hold)
BROKEN = {
    "missed reversal doing positive work": ({(3, "v_s"): -0.2}, 3, "positive work",
                                            ["friction does positive work while slipping", "F_x = 2800 N",
                                             "v_s = -0.2 m/s"]),
    "missed reversal with no force (mu_k = 0)": ({(3, "mu_k"): 0.0, (3, "F_x"): 0.0, (3, "v_s"): -0.2}, 3,
                                                  "missed reversal", ["slip reversal missed", "mode = 1"]),
    "reversal late by twice the tolerance": ({(4, "v_s"): 2 * V_SIGN}, 4, "positive work", ["F_x = -2800 N"]),
    "kinetic force too small": ({(3, "F_x"): 2500.0}, 3, "kinetic force", ["F_x = 2500 N", "F_k = 2800 N"]),
    "kinetic force of the wrong side at v_s = 0": ({(2, "F_x"): -2800.0}, 2, "kinetic force", ["mode = 1"]),
    "table row not at its own F_k": ({(7, "F_x"): -2800.0}, 7, "kinetic force", ["F_k = 3000 N"]),
    "lifted wheel carrying force": ({(5, "F_x"): 50.0, (5, "v_s"): 0.3}, 5, "kinetic force", ["F_k = 0 N"]),
    "traction above F_s": ({(1, "F_x"): 3700.0}, 1, "static limit", ["F_x = 3700 N", "F_s = 3600 N"]),
    "traction below -F_s beyond rtol": ({(1, "F_x"): -3600.0 * (1 + 10 * FORCE_RTOL)}, 1, "static limit", []),
    "traction with the wheel lifted": ({(0, "N"): 5.0, (0, "F_x"): 0.0}, 0, "traction unloaded",
                                       ["N = 5 N", "F_vertical_threshold = 10 N"]),
    "traction outside the band": ({(0, "v_s"): 0.05}, 0, "traction slipping", ["v_s = 0.05 m/s"]),
    "an internal mode code": ({(3, "mode"): 9}, 3, "mode value", ["mode = 9"]),
    "a band code": ({(6, "mode"): -2}, 6, "mode value", ["mode = -2"]),
    "a NaN force": ({(3, "F_x"): math.nan}, 3, "non-finite", ["F_x = nan"]),
    "an infinite speed": ({(6, "v_s"): -math.inf}, 6, "non-finite", ["v_s = -inf"]),
    "F_s not mu_s*N_eff": ({(3, "F_s"): 3000.0}, 3, "friction limits", ["F_s = 3000 N", "N_eff = 4000 N"]),
    "F_k not mu_k*N_eff": ({(6, "F_k"): 2000.0}, 6, "friction limits", ["F_k = 2000 N"]),
    "the earliest of two": ({(6, "F_x"): -1000.0, (1, "F_x"): 4000.0}, 1, "static limit", []),
}


@pytest.mark.parametrize("changes, row, invariant, words", BROKEN.values(), ids=BROKEN.keys())
def test_a_broken_invariant_is_named_with_its_time(changes, row, invariant, words):
    res = result(changes)
    t = BASE[row][0]
    with pytest.raises(SolverError) as info:
        check_invariants(res, PARAMS)
    err = info.value
    message = str(err)
    assert err.time == t
    assert err.status == f"invariant violated: {invariant}"
    assert message.startswith(f"t = {t:.6g} s: invariant violated: ")
    assert "\n" not in message
    for w in words:
        assert w in message
    first = find_violations(res, PARAMS)[0]
    assert (first.row, first.invariant, first.message) == (row, invariant, message)


def test_every_invariant_broken_is_listed_once():
    # a missed reversal by a wide margin breaks both the work and the side rules, each reported once
    res = result({(3, "v_s"): -0.2, (6, "v_s"): 0.4})
    found = find_violations(res, PARAMS)
    assert [(v.row, v.invariant) for v in found] == [(3, "positive work"), (3, "missed reversal")]


def test_tolerances_are_keywords():
    res = result({(1, "F_x"): 3601.0})  # 2.8e-4 above F_s
    with pytest.raises(SolverError):
        check_invariants(res, PARAMS)
    check_invariants(res, PARAMS, rtol=1e-3)
    reversal = result({(3, "v_s"): -2e-4})
    with pytest.raises(SolverError):
        check_invariants(reversal, PARAMS)
    check_invariants(reversal, PARAMS, v_rtol=0.05)
