"""The figures of scenario runs: the standard figure of a run, the optimal plan beside its hybrid replay, a study.

Matplotlib is imported when a figure is drawn (with the Agg backend: files, no
window), never at import.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np

from tiremodel.results import SimulationResult

__all__ = ["plan_figure", "plot_plan", "plot_result", "plot_study", "result_figure", "save", "study_figure"]

MIN_SLIP_SPAN = {"relative": 0.02, "absolute": 0.02}
"""Smallest span of the slip axis (relative: 2 %; absolute: 0.02 m/s), so numerical noise is not magnified."""

MAX_EVENT_LINES = 30
"""At most this many mode changes are marked across the panels; more are shown on the mode panel only."""


def _pyplot() -> Any:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def _slip_axis(ax: Any, S: np.ndarray, slip: str) -> None:
    unit = "relative, 1" if slip == "relative" else "absolute, m/s"
    ax.set_ylabel(f"slip S [{unit}]")
    lo, hi = (float(np.min(S)), float(np.max(S))) if len(S) else (0.0, 0.0)
    span = MIN_SLIP_SPAN[slip]
    if hi - lo < span:
        mid = 0.5 * (hi + lo)
        ax.set_ylim(mid - span / 2, mid + span / 2)


def _finish(fig: Any, axes: Any, title: str) -> Any:
    """Grid every panel and title the figure."""
    for a in axes:
        a.grid(alpha=0.3)
    if title:
        fig.suptitle(title)
    fig.tight_layout()
    return fig


def save(fig: Any, path: str | Path) -> None:
    """Write a figure to ``path`` (its suffix gives the format) and free it."""
    import matplotlib.pyplot as plt

    fig.savefig(path, dpi=100)
    plt.close(fig)


def _mode_panel(ax: Any, t: np.ndarray, mode: np.ndarray, label: str) -> None:
    ax.step(t, mode, where="post", color="tab:green", label=label)
    ax.set_yticks([-1, 0, 1], ["slip −", "traction", "slip +"])
    ax.set_ylim(-1.5, 1.5)


def plot_result(result: SimulationResult, path: str | Path, **options: Any) -> None:
    """:func:`result_figure` saved to ``path`` (PNG, PDF, SVG...)."""
    save(result_figure(result, **options), path)


def plot_plan(plan: SimulationResult, replay: SimulationResult, path: str | Path, **options: Any) -> None:
    """:func:`plan_figure` saved to ``path``."""
    save(plan_figure(plan, replay, **options), path)


def result_figure(result: SimulationResult, *, title: str = "", tire_radius: float = 1.0,
                  demand: np.ndarray | None = None, slip: str = "relative") -> Any:
    """The figure an engineer looks at first (a matplotlib Figure).

    Five panels over time: the vehicle and wheel surface speeds; the slip S
    (labelled relative or absolute, its axis at least :data:`MIN_SLIP_SPAN`
    wide); the road force against its limits +-mu_s*N and +-mu_k*N; the axle
    torque, applied and demanded; the tire's mode. The mode changes are marked
    on every panel when there are at most :data:`MAX_EVENT_LINES` of them
    (a sampled controller makes hundreds: then the mode panel shows them).

    Parameters
    ----------
    result : SimulationResult
    title : str, optional
    tire_radius : float
        r [m], to draw the wheel's surface speed r*Omega beside V_x.
    demand : numpy.ndarray, optional
        The torque demand [N*m] at ``result.t`` (the scenario's ``[input]`` torque).
    slip : {"relative", "absolute"}
        How S is parameterised (``slip_friction_parameterization``).
    """
    plt = _pyplot()
    r = result
    fig, axes = plt.subplots(5, 1, figsize=(9, 12), sharex=True, height_ratios=[3, 2, 3, 2, 1.2])
    ax = axes[0]
    ax.plot(r.t, r.V_x, label="vehicle speed $V_x$")
    ax.plot(r.t, tire_radius * r.Omega, "--", label=r"wheel surface speed $r\Omega$")
    if "Omega_t" in r.signals:
        ax.plot(r.t, tire_radius * r.Omega_t, ":", label=r"tread speed $r\Omega_t$")
    ax.set_ylabel("speed [m/s]")
    ax.legend(loc="best", fontsize=8)

    _slip_axis(axes[1], r.S, slip)
    axes[1].plot(r.t, r.S, color="tab:purple")

    ax = axes[2]
    ax.plot(r.t, r.F_x, color="k", label="road force $F_x$")
    ax.plot(r.t, r.F_s, color="tab:red", lw=0.8, label=r"static limit $\pm\mu_s N$")
    ax.plot(r.t, -r.F_s, color="tab:red", lw=0.8)
    ax.plot(r.t, r.F_k, color="tab:orange", lw=0.8, ls="--", label=r"kinetic $\pm\mu_k N$")
    ax.plot(r.t, -r.F_k, color="tab:orange", lw=0.8, ls="--")
    ax.set_ylabel("force [N]")
    ax.legend(loc="best", fontsize=8)

    ax = axes[3]
    if demand is not None:
        ax.plot(r.t, demand, color="0.5", ls="--", label="demand")
    ax.plot(r.t, r.T, color="tab:blue", label="applied $T$")
    ax.set_ylabel("axle torque [N·m]")
    ax.legend(loc="best", fontsize=8)

    _mode_panel(axes[4], r.t, r.mode, "mode")
    axes[4].set_xlabel("time [s]")
    changes = r.mode_changes
    for a in axes if len(changes) <= MAX_EVENT_LINES else axes[-1:]:
        for e in changes:
            a.axvline(e.t, color="0.6", lw=0.5)
    return _finish(fig, axes, title)


def plan_figure(plan: SimulationResult, replay: SimulationResult, *, title: str = "",
                ideal_distance: float | None = None, slip: str = "relative") -> Any:
    """The optimal plan (smooth model) beside its replay on the hybrid plant.

    Four panels over time: V_x of both; the optimal brake torque, planned and
    applied in the replay; the road force of both against the static limit;
    the hybrid tire's mode in the replay.
    """
    plt = _pyplot()
    fig, axes = plt.subplots(4, 1, figsize=(9, 10), sharex=True, height_ratios=[3, 3, 3, 1.2])
    ax = axes[0]
    ax.plot(plan.t, plan.V_x, label="plan (smooth model)")
    ax.plot(replay.t, replay.V_x, "--", label="hybrid replay")
    ax.set_ylabel("$V_x$ [m/s]")
    if ideal_distance:
        ax.set_title(f"stopping distance: plan {plan.x[-1]:.3f} m, hybrid {replay.x[-1]:.3f} m, "
                     f"ideal {ideal_distance:.3f} m", fontsize=9)
    ax.legend(loc="best", fontsize=8)
    ax = axes[1]
    ax.plot(plan.t, plan.T, label="optimal brake torque (plan)")
    ax.plot(replay.t, replay.T, "--", label="applied (hybrid replay)")
    ax.set_ylabel("axle torque [N·m]")
    ax.legend(loc="best", fontsize=8)
    ax = axes[2]
    ax.plot(plan.t, plan.F_x, label="$F_x$ plan")
    ax.plot(replay.t, replay.F_x, "--", label="$F_x$ hybrid")
    ax.plot(replay.t, -replay.F_s, color="tab:red", lw=0.8, label=r"$-\mu_s N$")
    ax.set_ylabel("force [N]")
    ax.legend(loc="best", fontsize=8)
    _mode_panel(axes[3], replay.t, replay.mode, "hybrid mode")
    axes[3].set_xlabel("time [s]")
    return _finish(fig, axes, title)


def _number(v: Any) -> float:
    try:
        return float(v)
    except (TypeError, ValueError):
        return math.nan


def _label(key: str, value: Any) -> str:
    if key == "initial.speed":  # a bare number is in m/s
        return f"$v_0$ = {value}" + (" m/s" if math.isfinite(_number(value)) else "")
    return f"{key} = {value}"


def plot_study(rows: Sequence[dict[str, Any]], keys: list[str], path: str | Path, title: str = "") -> None:
    """:func:`study_figure` saved to ``path``."""
    save(study_figure(rows, keys, title), path)


def study_figure(rows: Sequence[dict[str, Any]], keys: list[str], title: str = "") -> Any:
    """Stopping distance against friction, one colour per speed (or other grid value), beside the references.

    The abscissa is the road's static coefficient when the grid changes it
    (else the first grid key); each group of the other grid keys has one
    colour: the hybrid replay of the optimum as markers, the plan as a thin
    line, the ideal v0^2/(2*mu_s*g) dashed, the locked wheel v0^2/(2*mu_k*g)
    dotted. A lower panel shows the replay's excess over the ideal in percent.
    Rows of failed cases are left out.
    """
    plt = _pyplot()
    from matplotlib.lines import Line2D
    from matplotlib.ticker import PercentFormatter

    rows = [r for r in rows if r.get("status") != "error"]
    friction = [k for k in keys if "friction" in k or "mu_" in k]
    if friction and len({r["mu_s"] for r in rows}) > 1:
        xkey, xkeys = "mu_s", friction
    else:
        xkey, xkeys = keys[0], keys[:1]
    others = [k for k in keys if k not in xkeys]
    groups: dict[tuple[Any, ...], list[dict[str, Any]]] = {}
    for r in rows:
        groups.setdefault(tuple(r[k] for k in others), []).append(r)
    fig, (ax, ax2) = plt.subplots(2, 1, figsize=(8, 8), sharex=True, height_ratios=[3, 1.3])
    for n, (label, grp) in enumerate(sorted(groups.items(), key=lambda kv: [_number(v) for v in kv[0]])):
        grp = sorted(grp, key=lambda r: _number(r[xkey]))
        x = [_number(r[xkey]) for r in grp]
        color = f"C{n % 10}"
        name = ", ".join(_label(k, v) for k, v in zip(others, label)) or "optimum"
        ax.plot(x, [_number(r["stopping_distance"]) for r in grp], "o", color=color, label=name)
        ax.plot(x, [_number(r["plan_stopping_distance"]) for r in grp], "-", color=color, lw=0.8)
        speeds = {r["v0"] for r in grp}
        if xkey == "mu_s" and len(speeds) == 1 and min(x) > 0:  # the ideal as the curve it is
            mu = np.linspace(min(x), max(x), 200)
            ax.plot(mu, _number(speeds.pop()) ** 2 / (2 * mu * 9.80665), "--", color=color, lw=1)
        else:
            ax.plot(x, [_number(r["ideal_distance"]) for r in grp], "--", color=color, lw=1)
        ax.plot(x, [_number(r["locked_wheel_distance"]) for r in grp], ":", marker=".", color=color, lw=1.2)
        ax2.plot(x, [_number(r["over_ideal_percent"]) for r in grp], "o-", color=color)
    distances = [_number(r[k]) for r in rows for k in ("stopping_distance", "locked_wheel_distance")]
    distances = [d for d in distances if math.isfinite(d) and d > 0]
    if distances and max(distances) / min(distances) > 20:
        ax.set_yscale("log")
    styles = [Line2D([], [], color="k", marker="o", ls="", label="optimum on the hybrid plant"),
              Line2D([], [], color="k", lw=0.8, label="plan (smooth model)"),
              Line2D([], [], color="k", ls="--", lw=1, label=r"ideal $v_0^2/(2\mu_s g)$"),
              Line2D([], [], color="k", ls=":", marker=".", lw=1.2, label=r"locked wheel $v_0^2/(2\mu_k g)$")]
    first = ax.legend(loc="upper right", fontsize=8)
    ax.add_artist(first)
    ax.legend(handles=styles, loc="lower left", fontsize=8)
    ax.set_ylabel("stopping distance [m]")
    ax.grid(alpha=0.3, which="both")
    ax2.set_ylabel("over the ideal [%]")
    lo, hi = ax2.get_ylim()  # the excess from 0, so that a spread of 1e-4 points reads as the flat line it is
    ax2.set_ylim(min(lo, 0.0), max(hi, 0.0) + 0.05 * (max(hi, 0.0) - min(lo, 0.0) or 1.0))
    ax2.yaxis.set_major_formatter(PercentFormatter(xmax=100))
    ax2.set_xlabel(r"static friction coefficient $\mu_s$" if xkey == "mu_s" else xkey)
    ax2.grid(alpha=0.3)
    ax.set_title(title)
    fig.tight_layout()
    return fig
