"""The shipped traction and ABS scenarios compared: each controller's [expect] fails without control, the MPC
beats the baseline, which beats no control, and issue 7's Done-when figures.

(Every shipped scenario's own [expect] is a test of the pytest plugin, scenarios/pytest_plugin.py.)
The runs are cached per file for the module.
"""

from __future__ import annotations

import functools
from pathlib import Path

import numpy as np
import pytest

from mpc.headline import grip_time, launch_figure, regain_time, stop_excess
from scenarios.dispatch import run_scenario
from scenarios.expect import check_expectations, measure
from scenarios.format import load_scenario
from tiremodel.results import SimulationResult
from tiremodel.scenario import Scenario

ROOT = Path(__file__).resolve().parent.parent / "scenarios"
FILES = sorted(p for d in ("traction", "braking") for p in (ROOT / d).glob("*.toml"))
CONTROLLED = [p for p in FILES if load_scenario(p).controller_type != "none"]


@functools.lru_cache(maxsize=None)
def run(path: Path) -> tuple[Scenario, SimulationResult, dict | None]:
    scn = load_scenario(path)
    outcome = run_scenario(scn, optimize=False)
    return scn, outcome.result, outcome.summary


def _run(name: str) -> SimulationResult:
    return run(ROOT / name)[1]


def _uncontrolled(path: Path) -> Path:
    stem = path.stem
    base = stem[: stem.index("_pi")] if "_pi" in stem else stem[: stem.index("_mpc")]
    return path.with_name(f"{base}_none.toml")


@pytest.mark.parametrize("path", CONTROLLED, ids=[p.name for p in CONTROLLED])
def test_each_controllers_expectation_fails_without_control(path):
    scn = load_scenario(path)
    _, uncontrolled, _ = run(_uncontrolled(path))
    ok, lines = check_expectations(uncontrolled, scn.expect, scn.file)
    assert not ok, f"no control also meets {path.name}'s [expect]: " + "; ".join(lines)


ESTIMATED = ("mpc_high", "mpc_low", "mpc_high_noise", "mpc_low_noise")


@pytest.mark.parametrize("road", ["dry", "wet", "snow"])
def test_abs_mpc_beats_the_baseline_which_beats_no_control(road):
    none, pi = _run(f"braking/abs_{road}_none.toml"), _run(f"braking/abs_{road}_pi.toml")
    assert stop_excess(pi) < stop_excess(none)
    for variant in ESTIMATED:
        mpc = _run(f"braking/abs_{road}_{variant}.toml")
        assert mpc.x[-1] <= pi.x[-1], variant
        limit = 7.0 if variant.endswith("noise") else 5.0  # control.md: within 5 %, 7 % with its noise
        assert 0.0 <= stop_excess(mpc) <= limit, variant


@pytest.mark.parametrize("case", ["launch_snow", "wet_table"])
def test_launch_mpc_beats_the_baseline_which_beats_no_control(case):
    none, pi = (launch_figure(_run(f"traction/{case}_{c}.toml"))[0] for c in ("none", "pi"))
    assert none < pi
    for variant in ESTIMATED:
        acc, in_traction = launch_figure(_run(f"traction/{case}_{variant}.toml"))
        assert acc > pi and acc >= 0.9 and in_traction >= 0.9, variant


@pytest.mark.parametrize("variant", ["mpc_high", "mpc_high_noise"])
def test_dry_onto_ice_traction_back_within_0_2_s(variant):
    mpc = _run(f"traction/onto_ice_{variant}.toml")
    assert regain_time(mpc, 50.0) <= 0.2
    assert regain_time(_run("traction/onto_ice_none.toml"), 50.0) == np.inf
    pi = _run("traction/onto_ice_pi.toml")
    assert np.mean(mpc.mode == 0) > np.mean(pi.mode == 0) or variant.endswith("noise")


@pytest.mark.parametrize("variant", ["mpc_high", "mpc_high_noise"])
def test_ice_onto_dry_uses_the_higher_grip_within_1_s(variant):
    mpc = _run(f"traction/ice_onto_dry_{variant}.toml")
    assert grip_time(mpc, 10.0) <= 1.0
    # and beats the baseline and no control on the dry road, from 1 s after reaching it
    t_dry = mpc.t[np.argmax(mpc.x >= 10.0)]

    def pull(r: SimulationResult) -> float:
        i0, i1 = np.searchsorted(r.t, [t_dry + 1.0, r.t[-1]])
        return float((r.V_x[i1] - r.V_x[i0]) / (r.t[i1] - r.t[i0]))

    none, pi = (pull(_run(f"traction/ice_onto_dry_{c}.toml")) for c in ("none", "pi"))
    assert none < pi < pull(mpc) or variant.endswith("noise") and none < pull(mpc)


CONSTANT = [p for p in CONTROLLED if "_mpc_" in p.name and not p.name.endswith("known.toml")
            and p.name.startswith(("abs_", "launch_snow"))]


@pytest.mark.parametrize("path", CONSTANT, ids=[p.name for p in CONSTANT])
def test_belief_after_the_first_breakaway_on_a_constant_road(path):
    """mu_k_est within 0.02 and mu_s_est within 0.03 of the road once the first breakaway is resolved.

    Measured by [expect]'s figures (scenarios.expect.ESTIMATE_SETTLING after the first breakaway), which each of
    these files also bounds.
    """
    scn, res, summary = run(path)
    fig = measure(res)
    assert fig["estimate_error_mu_k"] <= 0.02
    assert fig["estimate_error_mu_s"] <= 0.03
    assert (scn.expect["max_estimate_error_mu_k"], scn.expect["max_estimate_error_mu_s"]) == (0.02, 0.03)
    first = next(e.t for e in res.mode_changes if e.from_mode == 0)
    settled = res.t >= first + 0.15  # (the figure's own definition, written out)
    assert fig["estimate_error_mu_s"] == np.abs(res.mu_s_est[settled] - res.mu_s[settled]).max()
    belief = summary["belief"]
    assert belief["mu_s_lower"] <= belief["mu_s_est"] <= belief["mu_s_upper"] + 1e-12
    assert abs(belief["mu_k_est"] - res.mu_k[-1]) <= 0.02
