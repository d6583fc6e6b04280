"""The standard figure of a run: speeds, slip, road force against its limits, mode."""

from __future__ import annotations

from pathlib import Path

from .results import SimulationResult

__all__ = ["plot_result"]


def plot_result(result: SimulationResult, path: str | Path, *, title: str = "", tire_radius: float = 1.0) -> None:
    """Draw the figure an engineer looks at first and save it to ``path`` (PNG, PDF, SVG...).

    Parameters
    ----------
    result : SimulationResult
    path : str or Path
    title : str, optional
    tire_radius : float
        r [m], to draw the wheel's surface speed r*Omega beside V_x.
    """
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    r = result
    fig, axes = plt.subplots(4, 1, figsize=(9, 10), sharex=True, height_ratios=[3, 2, 3, 1.2])
    ax = axes[0]
    ax.plot(r.t, r.V_x, label="vehicle speed $V_x$")
    ax.plot(r.t, tire_radius * r.Omega, "--", label=r"wheel surface speed $r\Omega$")
    if "Omega_t" in r.signals:
        ax.plot(r.t, tire_radius * r.Omega_t, ":", label=r"tread speed $r\Omega_t$")
    ax.set_ylabel("speed [m/s]")
    ax.legend(loc="best", fontsize=8)
    ax.grid(alpha=0.3)

    ax = axes[1]
    ax.plot(r.t, r.S, color="tab:purple")
    ax.set_ylabel("slip S")
    ax.grid(alpha=0.3)

    ax = axes[2]
    ax.plot(r.t, r.F_x, color="k", label="road force $F_x$")
    ax.plot(r.t, r.F_s, color="tab:red", lw=0.8, label=r"static limit $\pm\mu_s N$")
    ax.plot(r.t, -r.F_s, color="tab:red", lw=0.8)
    ax.plot(r.t, r.F_k, color="tab:orange", lw=0.8, ls="--", label=r"kinetic $\pm\mu_k N$")
    ax.plot(r.t, -r.F_k, color="tab:orange", lw=0.8, ls="--")
    ax.set_ylabel("force [N]")
    ax.legend(loc="best", fontsize=8)
    ax.grid(alpha=0.3)

    ax = axes[3]
    ax.step(r.t, r.mode, where="post", color="tab:green")
    ax.set_yticks([-1, 0, 1], ["slip −", "traction", "slip +"])
    ax.set_ylim(-1.5, 1.5)
    ax.set_xlabel("time [s]")
    ax.grid(alpha=0.3)
    for e in r.mode_changes:
        for a in axes:
            a.axvline(e.t, color="0.6", lw=0.5)
    if title:
        fig.suptitle(title)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
