"""The figures an engineer needs: torque applied and demanded, a labelled slip axis that does not magnify
numerical noise, mode changes shown thinly, the optimal brake torque, the study's excess in plain percent."""

from __future__ import annotations

import numpy as np
import pytest

from scenarios.figures import MAX_EVENT_LINES, MIN_SLIP_SPAN, plan_figure, result_figure, study_figure
from tiremodel.results import Event, SimulationResult

matplotlib = pytest.importorskip("matplotlib")


def _result(n_changes: int = 0, S: np.ndarray | None = None) -> SimulationResult:
    t = np.linspace(0.0, 1.0, 101)
    sig = {"t": t, "x": t, "V_x": 10 - t, "Omega": (10 - t) / 0.3, "S": np.full_like(t, 2e-15) if S is None else S,
           "F_x": -np.ones_like(t), "F_s": 2 * np.ones_like(t), "F_k": np.ones_like(t), "T": -100 * t,
           "mode": np.zeros_like(t)}
    events = [Event(float(k) / (n_changes + 1), "mode", 0, 1, "breakaway") for k in range(1, n_changes + 1)]
    return SimulationResult(sig, events)


def _lines(ax) -> dict[str, np.ndarray]:
    return {line.get_label(): line.get_ydata() for line in ax.get_lines()}


def test_the_torque_panel_shows_the_demand_and_the_applied_torque():
    r = _result()
    fig = result_figure(r, demand=np.full(len(r), -300.0))
    torque = fig.axes[3]
    assert "torque" in torque.get_ylabel() and "N·m" in torque.get_ylabel()
    lines = _lines(torque)
    np.testing.assert_array_equal(lines["applied $T$"], r.T)
    np.testing.assert_array_equal(lines["demand"], -300.0)


@pytest.mark.parametrize("slip", ["relative", "absolute"])
def test_the_slip_axis_is_labelled_and_noise_is_not_magnified(slip):
    fig = result_figure(_result(), slip=slip)
    ax = fig.axes[1]
    assert slip in ax.get_ylabel() and ("m/s" in ax.get_ylabel()) == (slip == "absolute")
    lo, hi = ax.get_ylim()
    assert hi - lo >= MIN_SLIP_SPAN[slip] * 0.999  # +-2e-15 of noise is drawn as the flat line it is


def test_a_real_slip_swing_keeps_its_own_scale():
    S = np.linspace(0.0, 0.3, 101)
    ax = result_figure(_result(S=S)).axes[1]
    lo, hi = ax.get_ylim()
    assert lo <= 0.0 and hi >= 0.3 and hi - lo < 0.5


@pytest.mark.parametrize(("changes", "marked_panels"), [(3, 5), (MAX_EVENT_LINES + 1, 1), (300, 1)])
def test_many_mode_changes_are_marked_on_the_mode_panel_only(changes, marked_panels):
    fig = result_figure(_result(changes))
    marked = [ax for ax in fig.axes if sum(1 for ln in ax.get_lines() if len(set(ln.get_xdata())) == 1) == changes]
    assert len(marked) == marked_panels
    assert fig.axes[-1] in marked


def test_the_plan_figure_shows_the_optimal_brake_torque_beside_the_replay():
    plan, replay = _result(), _result()
    fig = plan_figure(plan, replay, ideal_distance=1.0)
    labels = _lines(fig.axes[1])
    assert "optimal brake torque (plan)" in labels and "applied (hybrid replay)" in labels


def test_the_study_excess_axis_is_plain_percent():
    rows = [{"mu_s": mu, "v0": 20.0, "status": "pass", "stopping_distance": 400 / (2 * mu * 9.80665) * 1.005,
             "plan_stopping_distance": 400 / (2 * mu * 9.80665) * 1.005, "ideal_distance": 400 / (2 * mu * 9.80665),
             "locked_wheel_distance": 400 / (2 * 0.7 * mu * 9.80665), "over_ideal_percent": 0.5 + 1e-7 * k,
             "tire.static_friction_coefficient": mu}
            for k, mu in enumerate((0.3, 0.6, 0.9))]
    fig = study_figure(rows, ["tire.static_friction_coefficient"])
    ax = fig.axes[1]
    fig.canvas.draw()
    ticks = [t.get_text() for t in ax.get_yticklabels() if t.get_text()]
    assert ticks and all(t.endswith("%") and "e" not in t for t in ticks), ticks
    assert len(set(ticks)) == len(ticks)  # no two ticks read the same
    assert ax.yaxis.get_offset_text().get_text() == ""
    assert ax.get_ylim()[0] <= 0.0  # the excess drawn from zero: 1e-7 points of spread is no slope
