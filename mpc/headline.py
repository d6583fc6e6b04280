"""The headline figures of traction control and ABS, each a function of a :class:`~tiremodel.results.SimulationResult`.

``benchmarks/headline_figures.py`` prints the README's table of them for the
shipped scenarios (no control, the baseline, the MPC on its sensors, the oracle).

- :func:`launch_figure`: mean acceleration over the run as a fraction of
  ``mu_s*g``, and the fraction of rows in traction;
- :func:`regain_time`: seconds from reaching the road change (a distance) to
  the first row back in traction;
- :func:`grip_time`: seconds from reaching the road change to the first row
  whose road force reaches ``fraction * mu_s * N`` of the new road (its last row's);
- :func:`stop_excess`: stopping distance over ``v0^2/(2 mu_s g)``, in percent.
"""

from __future__ import annotations

import math

import numpy as np

from tiremodel import GRAVITY
from tiremodel.results import SimulationResult

__all__ = ["launch_figure", "regain_time", "grip_time", "stop_excess"]


def launch_figure(result: SimulationResult) -> tuple[float, float]:
    """(mean acceleration / (mu_s g) [-], fraction of rows in traction [-]); mu_s of the first row."""
    t, V = result.t, result.V_x
    acc = (V[-1] - V[0]) / (t[-1] - t[0])
    return acc / (float(result.mu_s[0]) * GRAVITY), float(np.mean(result.mode == 0))


def _change_index(result: SimulationResult, x_change: float) -> int:
    reached = np.nonzero(result.x >= x_change)[0]
    if not len(reached):
        raise ValueError(f"the run never reaches x = {x_change:g} m")
    return int(reached[0])


def regain_time(result: SimulationResult, x_change: float) -> float:
    """Seconds from reaching ``x_change`` [m] to the first row in traction after the first slip there (inf if never)."""
    i = _change_index(result, x_change)
    t, mode = result.t[i:], result.mode[i:]
    slipping = np.nonzero(mode != 0)[0]
    if not len(slipping):
        return 0.0
    back = np.nonzero(mode[slipping[0]:] == 0)[0]
    return float(t[slipping[0] + back[0]] - t[0]) if len(back) else math.inf


def grip_time(result: SimulationResult, x_change: float, fraction: float = 0.9) -> float:
    """Seconds from reaching ``x_change`` [m] to the first row with |F_x| >= fraction*mu_s*N (inf if never).

    ``mu_s`` is the new road's: the last row's.
    """
    i = _change_index(result, x_change)
    F, limit = np.abs(result.F_x[i:]), fraction * float(result.mu_s[-1]) * result.N[i:]
    hit = np.nonzero(F >= limit)[0]
    return float(result.t[i + hit[0]] - result.t[i]) if len(hit) else math.inf


def stop_excess(result: SimulationResult) -> float:
    """Stopping distance over the ideal v0^2/(2 mu_s g) [%]; mu_s of the first row."""
    v0 = float(result.V_x[0])
    ideal = v0**2 / (2 * float(result.mu_s[0]) * GRAVITY)
    return 100.0 * (float(result.x[-1]) / ideal - 1.0)
