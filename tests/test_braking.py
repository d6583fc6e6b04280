"""Optimal braking (mpc.braking) and its commands, ``tiremodel optimize`` and ``tiremodel study``.

The references are closed forms of tire-model.md, section 10: on a flat road
without resistance a quarter car stops in no less than v0^2/(2*mu_s*g) (the
hub is never pushed back by more than F_s), and a locked wheel slides
v0^2/(2*mu_k*g). The smooth friction law reaches 99.9 % of F_s at best (its
peak sits between the rise and the decay widths), so the optimum lies a
little above the ideal: the issue asks for no more than 1 % above it and never
below it by more than 0.2 % (the allowance for the discretisation, whose
estimate the summary reports and which is far smaller here).
"""

from __future__ import annotations

import csv
import json
import math
from pathlib import Path

import numpy as np
import pytest

import mpc.braking as braking
from mpc.braking import SIGNALS, BrakingProblem
from scenarios.grid import parse_grid, serpentine
from tiremodel import GRAVITY
from scenarios.cli import main
from tiremodel.errors import ScenarioError, SolverError
from tiremodel.results import RESULT_COLUMNS
from tiremodel.runner import simulate
from scenarios.format import load_scenario, parse_scenario, with_override

BRAKING = Path(__file__).resolve().parents[1] / "scenarios" / "braking"
DRY, SNOW, STUDY = (BRAKING / f"{n}.toml" for n in ("optimal_dry", "optimal_snow", "study_friction_speed"))
SUMMARY_KEYS = {"objective", "stopping_distance_m", "stopping_time_s", "status", "solve_time_s", "iterations",
                "ideal_distance_m", "locked_wheel_distance_m", "discretisation_error_estimate"}
BELOW, ABOVE = 0.002, 0.01  # the issue's bounds on the optimum, relative to the ideal


def solve(path: Path = DRY, **overrides):
    """Solve a shipped scenario with ``section.field`` overrides (``tire__enable_resistance=True``)."""
    data = load_scenario(path).data
    for key, value in overrides.items():
        data = with_override(data, key.replace("__", "."), value)
    return BrakingProblem(parse_scenario(data, str(path))).solve()


@pytest.fixture(scope="module")
def dry():
    return solve(DRY)


def relative(value: float, reference: float) -> float:
    return value / reference - 1


# -- the optimum against the closed forms --------------------------------------------------------
@pytest.mark.parametrize(("path", "mu_s", "mu_k"), [(DRY, 0.9, 0.7), (SNOW, 0.3, 0.2)], ids=["dry", "snow"])
def test_optimal_distance_is_within_the_issue_bounds_of_the_ideal(path, mu_s, mu_k, dry):
    sol = dry if path == DRY else solve(path)
    s = sol.summary
    assert SUMMARY_KEYS <= set(s)
    assert s["status"] in ("Solve_Succeeded", "Solved_To_Acceptable_Level")
    v0 = 25.0
    assert s["ideal_distance_m"] == pytest.approx(v0**2 / (2 * mu_s * GRAVITY), rel=1e-12)
    assert s["locked_wheel_distance_m"] == pytest.approx(v0**2 / (2 * mu_k * GRAVITY), rel=1e-12)
    excess = relative(s["stopping_distance_m"], s["ideal_distance_m"])
    assert -BELOW <= excess <= ABOVE, excess
    # the plan asks at most traction_margin (0.995) of F_s of the rolling tire: 1/0.995 - 1 = 0.503 % longer
    assert s["traction_margin"] == 0.995
    assert excess == pytest.approx(1 / 0.995 - 1, abs=3e-4)
    assert s["discretisation_error_estimate"] < 1e-4
    assert s["stopping_time_s"] == pytest.approx(v0 / (mu_s * GRAVITY), rel=ABOVE)


def test_without_a_margin_the_optimum_sits_at_the_peak_of_the_smooth_law():
    """traction_margin = 1: the smooth law's peak (99.8 to 99.9 % of F_s) is the optimum, 0.05 to 0.3 % over the
    ideal; the margin's constraint is not active there."""
    data = with_override(load_scenario(DRY).data, "optimal_control.traction_margin", 1.0)
    pb = BrakingProblem(parse_scenario(data, str(DRY)))
    sol = pb.solve()
    excess = relative(sol.summary["stopping_distance_m"], sol.summary["ideal_distance_m"])
    assert 0.0005 < excess < 0.003
    replay = pb.replay(sol)
    assert relative(replay.x[-1], pb.ideal_distance) >= 0  # the hybrid tire never beats the static limit


@pytest.mark.parametrize("path", [DRY, SNOW], ids=["dry", "snow"])
def test_the_plan_played_on_the_hybrid_plant_stays_in_traction_and_stops_within_1_percent(path, dry):
    pb = BrakingProblem(load_scenario(path))
    sol = dry if path == DRY else pb.solve()
    replay = pb.replay(sol)
    assert not replay.mode_changes  # in traction from start to stop
    assert np.mean(replay.mode == 0) >= 0.99
    assert any(e.kind == "stop" for e in replay.events) and replay.V_x[-1] == 0
    excess = relative(replay.x[-1], pb.ideal_distance)
    assert 0 <= excess <= 0.01, excess
    # the rolling tire never carries more than the static limit: the stop is never shorter than the ideal
    assert np.all(np.abs(replay.F_x) <= replay.F_s * (1 + 1e-9))


def test_trajectory_is_the_model_evaluated_on_the_grid(dry):
    sig, s = dry.signals, dry.summary
    assert set(SIGNALS) <= set(sig) and "mode" not in SIGNALS  # the hybrid state's name is not reused
    assert SIGNALS[: len(RESULT_COLUMNS)] == tuple("slip_region" if c == "mode" else c for c in RESULT_COLUMNS)
    t, x, V = sig["t"], sig["x"], sig["V_x"]
    assert t[0] == 0 and np.all(np.diff(t) > 0) and t[-1] == pytest.approx(s["stopping_time_s"])
    assert x[-1] == pytest.approx(s["stopping_distance_m"]) and np.all(np.diff(x) >= -1e-9)
    assert V[0] == 25.0 and abs(V[-1]) < 1e-9
    assert np.all((sig["T"] >= -2500 - 1e-6) & (sig["T"] <= 1e-9))
    assert np.all(np.abs(sig["F_x"]) <= sig["F_s"] + 1e-9)
    # the force is the smooth law's own at the written state, and the tire stays in its traction band
    pb = BrakingProblem(load_scenario(DRY))
    F = np.asarray(pb.model.smooth_force(V[None, :], sig["Omega"][None, :], sig["N"][None, :],
                                         np.zeros((2, len(t))))).ravel()
    np.testing.assert_allclose(sig["F_x"], F, rtol=1e-12, atol=1e-9)
    assert set(np.unique(sig["slip_region"])) == {0}
    # a hub decelerating at the road force (m = 400 kg), away from the settling of the slip at either end
    inner = slice(4, -4)
    np.testing.assert_allclose((np.diff(V) / np.diff(t))[inner], (sig["F_x"][1:] + sig["F_x"][:-1])[inner] / 800,
                               rtol=1e-4)


def test_a_locked_wheel_in_the_hybrid_simulator_slides_mu_s_over_mu_k_farther(dry):
    # the [input] of the shipped scenario is a panic stop without ABS: the wheel locks within a few ms
    result = simulate(load_scenario(DRY))
    ratio = result.x[-1] / dry.summary["ideal_distance_m"]
    assert 0.9 / 0.7 <= ratio <= 0.9 / 0.7 * 1.01


def test_rolling_resistance_shortens_the_stop(dry):
    sol = solve(tire__enable_resistance=True)
    d = sol.summary["stopping_distance_m"]
    assert d < dry.summary["stopping_distance_m"]
    # constant coefficient 0.015: the hub is held back by (mu_s + C_rr)*N
    reference = 25.0**2 / (2 * (0.9 + 0.015) * GRAVITY)
    assert -BELOW <= relative(d, reference) <= ABOVE


def test_minimum_stopping_time():
    sol = solve(optimal_control__objective="min_stopping_time")
    s = sol.summary
    assert s["objective"] == "min_stopping_time"
    assert -BELOW <= relative(s["stopping_time_s"], 25.0 / (0.9 * GRAVITY)) <= ABOVE
    assert -BELOW <= relative(s["stopping_distance_m"], s["ideal_distance_m"]) <= ABOVE


def test_torque_rate_limit_starts_released_and_costs_the_ramp(dry):
    rate = 10_000.0
    sig = solve(optimal_control__max_torque_rate=f"{rate} N*m/s").signals
    assert sig["T"][0] == 0.0
    assert np.max(np.abs(np.diff(sig["T"]) / np.diff(sig["t"]))) <= rate * (1 + 1e-6)
    # the brake needs ~T_hold/rate = 0.11 s to build up: about v0*t_ramp/2 = 1.4 m more
    extra = sig["x"][-1] - dry.summary["stopping_distance_m"]
    assert 1.0 < extra < 2.0


def test_friction_over_distance_a_step_onto_snow():
    # dry (0.9/0.7) for 20 m, then snow (0.3/0.2): the ideal stop brakes at mu_s*g on each stretch
    road = {"tire__friction_model": "Physical signal friction coefficients",
            "input__mu_static": {"x": [0, 20, 20], "value": [0.9, 0.9, 0.3]},
            "input__mu_kinetic": {"x": [0, 20, 20], "value": [0.7, 0.7, 0.2]}}
    s = solve(**road).summary
    v1_sq = 25.0**2 - 2 * 0.9 * GRAVITY * 20
    reference = 20 + v1_sq / (2 * 0.3 * GRAVITY)
    assert -BELOW <= relative(s["stopping_distance_m"], reference) <= ABOVE
    assert s["ideal_distance_m"] == pytest.approx(25.0**2 / (2 * 0.9 * GRAVITY))  # the coefficients at x = 0


def test_warm_start_from_a_neighbour_reaches_the_same_optimum(dry):
    data = with_override(load_scenario(DRY).data, "initial.speed", 20)
    problem = BrakingProblem(parse_scenario(data, "v20"))
    cold, warm = problem.solve(), problem.solve(dry)
    assert warm.summary["stopping_distance_m"] == pytest.approx(cold.summary["stopping_distance_m"], rel=1e-7)
    assert not any("warm_start" in lv for lv in warm.summary["levels"])  # the warm start did not fail


def test_a_failed_solve_raises_with_the_status(monkeypatch, tmp_path, capsys):
    monkeypatch.setitem(braking.IPOPT_OPTIONS, "max_iter", 2)
    with pytest.raises(SolverError) as info:
        BrakingProblem(load_scenario(DRY)).solve()
    assert info.value.status == "Maximum_Iterations_Exceeded"
    out = tmp_path / "traj.csv"
    assert main(["optimize", str(DRY), "--out", str(out)]) == 3
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "Maximum_Iterations_Exceeded" in err[0] and str(DRY) in err[0]
    assert not out.exists()


# -- tiremodel optimize -------------------------------------------------------------------------
def test_optimize_writes_the_trajectory_its_summary_and_plot(tmp_path, capsys):
    out, fig = tmp_path / "traj.csv", tmp_path / "traj.png"
    assert main(["optimize", str(SNOW), "--out", str(out), "--plot", str(fig)]) == 0
    with open(out, newline="") as fh:
        header = next(csv.reader(fh))
    assert tuple(header) == SIGNALS
    with open(tmp_path / "traj.hybrid.csv", newline="") as fh:
        replay = list(csv.DictReader(fh))
    assert tuple(replay[0])[: len(RESULT_COLUMNS)] == RESULT_COLUMNS
    summary = json.loads((tmp_path / "traj.summary.json").read_text())
    assert SUMMARY_KEYS <= set(summary)
    assert -BELOW <= relative(summary["stopping_distance_m"], summary["ideal_distance_m"]) <= ABOVE
    hybrid = summary["hybrid"]
    assert {"stopping_distance_m", "stopping_time_s", "traction_fraction"} <= set(hybrid)
    assert hybrid["stopping_distance_m"] == pytest.approx(float(replay[-1]["x"]))
    assert hybrid["traction_fraction"] == pytest.approx(np.mean([r["mode"] == "0" for r in replay]))
    assert 0 <= relative(hybrid["stopping_distance_m"], summary["ideal_distance_m"]) <= 0.01
    assert fig.stat().st_size > 10_000
    line = capsys.readouterr().out.strip()
    assert "\n" not in line and "plan" in line and "hybrid replay" in line


@pytest.mark.parametrize(
    ("edit", "key"),
    [
        (("[optimal_control]\n", "[optimal_control]\nmax_brake_torqe = 1\n"), "optimal_control.max_brake_torqe"),
        (('max_brake_torque = "2500 N*m"', 'max_brake_torque = "-5 N*m"'), "optimal_control.max_brake_torque"),
        (('max_brake_torque = "2500 N*m"', 'max_brake_torque = "2500 m"'), "optimal_control.max_brake_torque"),
        (('max_brake_torque = "2500 N*m"\n', ""), "optimal_control.max_brake_torque"),
        (('objective = "min_stopping_distance"', 'objective = "shortest"'), "optimal_control.objective"),
        (("[optimal_control]\n", "[optimal_control]\nintervals = 2.5\n"), "optimal_control.intervals"),
        (("[optimal_control]\n", "[optimal_control]\nsmoothing_rise = 0\n"), "optimal_control.smoothing_rise"),
    ],
    ids=["unknown", "negative", "unit", "missing", "objective", "intervals", "width"],
)
def test_bad_optimal_control_keys_exit_2_naming_the_key(tmp_path, capsys, edit, key):
    text = DRY.read_text()
    assert edit[0] in text
    path = tmp_path / "bad.toml"
    path.write_text(text.replace(edit[0], edit[1]))
    out = tmp_path / "traj.csv"
    assert main(["optimize", str(path), "--out", str(out)]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith(f"error: {path}: {key}"), err
    assert not out.exists()


# -- tiremodel study ----------------------------------------------------------------------------
def test_a_2x2_study_writes_its_table_and_plot(tmp_path, capsys):
    table, fig = tmp_path / "study.csv", tmp_path / "study.png"
    code = main(["study", str(STUDY), "--grid", "tire.static_friction_coefficient=0.3,0.9",
                 "--grid", "initial.speed=36 km/h,20", "--out", str(table), "--plot", str(fig)])
    assert code == 0
    with open(table, newline="") as fh:
        rows = sorted(csv.DictReader(fh), key=lambda r: int(r["case"]))  # written as they finish
    assert [r["case"] for r in rows] == ["0", "1", "2", "3"]
    assert [(r["tire.static_friction_coefficient"], r["initial.speed"]) for r in rows] == [
        ("0.3", "36 km/h"), ("0.3", "20"), ("0.9", "36 km/h"), ("0.9", "20")]
    for r in rows:
        mu_s, v0 = float(r["mu_s"]), float(r["v0"])
        assert float(r["ideal_distance"]) == pytest.approx(v0**2 / (2 * mu_s * GRAVITY))
        assert -BELOW <= relative(float(r["plan_stopping_distance"]), float(r["ideal_distance"])) <= ABOVE
        # judged on the hybrid replay: never below the ideal, within 1 %
        assert 0 <= relative(float(r["stopping_distance"]), float(r["ideal_distance"])) <= 0.01
        assert float(r["over_ideal_percent"]) == pytest.approx(
            100 * relative(float(r["stopping_distance"]), float(r["ideal_distance"])))
        assert float(r["traction_fraction"]) >= 0.99 and r["status"] == "pass"
        assert float(r["mu_k"]) == pytest.approx(mu_s * 0.7 / 0.9)  # follows mu_s at the file's ratio
    assert fig.stat().st_size > 10_000
    captured = capsys.readouterr()
    assert "4 cases" in captured.out
    assert "follows tire.static_friction_coefficient" in captured.err


def test_an_axis_can_step_two_keys_together():
    grid = parse_grid(["tire.static_friction_coefficient:tire.kinetic_friction_coefficient=0.3:0.2,0.9:0.7",
                       "initial.speed=36 km/h, 20"])
    assert grid == [(("tire.static_friction_coefficient", "tire.kinetic_friction_coefficient"),
                     [(0.3, 0.2), (0.9, 0.7)]), (("initial.speed",), [("36 km/h",), (20,)])]


@pytest.mark.parametrize(
    ("grid", "named"),
    [
        (["tire.static_friction_coefficient:tire.kinetic_friction_coefficient=0.5:0.6,0.9:0.7"],
         "tire.static_friction_coefficient"),  # mu_s 0.5 < mu_k 0.6
        (["tire.static_friction_coefficient:tire.kinetic_friction_coefficient=0.5"], "tire.static_friction_coefficient"),
        (["tire.nope=1"], "tire.nope"),
        (["initial.speed=fast"], "initial.speed"),
        (["initial.speed=0"], "initial.speed"),
        (["optimal_control.intervals=1"], "optimal_control.intervals"),
        (["speed=10"], "speed"),
        (["initial.speed"], "initial.speed"),
        (["initial.speed=10,,20"], "initial.speed"),
        (["initial.speed=10", "initial.speed=20"], "initial.speed"),
    ],
    ids=["kinetic-rule", "pair-length", "unknown-key", "bad-value", "not-moving", "oc-rule", "no-section",
         "no-values", "empty-value", "twice"],
)
def test_bad_grid_keys_and_values_exit_2_before_any_solve(tmp_path, capsys, grid, named):
    args = [a for g in grid for a in ("--grid", g)]
    table = tmp_path / "study.csv"
    assert main(["study", str(DRY), *args, "--out", str(table)]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and named in err[0], err
    assert not table.exists()
    if grid[0].endswith("0.5:0.6,0.9:0.7"):
        assert "kinetic" in err[0]


def test_serpentine_visits_every_case_stepping_one_value_at_a_time():
    order = list(serpentine([4, 3, 2]))
    assert sorted(order) == sorted(np.ndindex(4, 3, 2))
    for a, b in zip(order, order[1:]):
        assert sum(abs(i - j) for i, j in zip(a, b)) == 1


def test_problem_needs_a_moving_quarter_car():
    with pytest.raises(ScenarioError, match="initial.speed"):
        BrakingProblem(parse_scenario(with_override(load_scenario(DRY).data, "initial.speed", 0), "x"))
    assert math.isfinite(BrakingProblem(load_scenario(DRY)).ideal_distance)
