"""Simulation results: named arrays, the event log, solver statistics, CSV files."""

from __future__ import annotations

import csv
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

__all__ = ["Event", "SimulationResult", "RESULT_COLUMNS"]

RESULT_COLUMNS = ("t", "x", "V_x", "Omega", "S", "F_x", "F_rr", "N", "mu_s", "mu_k", "mode", "T")
"""The columns every RESULT.csv has (scenario-format.md), in this order."""

EXTRA_COLUMNS = ("v_s", "F_s", "F_k", "brake")
"""Columns written after the required ones (and after ``u``/``Omega_t`` when present)."""

CSV_BLOCK = 65536
"""Rows turned into text and written at a time by :meth:`SimulationResult.write_csv`."""


@dataclass(frozen=True)
class Event:
    """One discrete change during a run.

    Parameters
    ----------
    t : float
        Time [s].
    kind : str
        ``"mode"`` for a change of the tire's traction state, ``"brake"`` for the
        friction brake locking or releasing, ``"stop"`` for the end of a run.
    from_mode, to_mode : int
        Tire mode before and after (0 traction, +1/-1 slipping with v_s > 0 / < 0).
    reason : str
        What triggered it (``"breakaway"``, ``"lock"``, ``"slip reversal"``...).
    energy_lost : float
        Kinetic energy lost in the plastic impulse of locking [J], else 0.
    """

    t: float
    kind: str
    from_mode: int
    to_mode: int
    reason: str
    energy_lost: float = 0.0


@dataclass
class SimulationResult:
    """What a run of the hybrid simulator returns.

    Attributes
    ----------
    signals : dict of str to numpy.ndarray
        One array per output, all of the same length as ``t`` (SI units):
        ``t, x, V_x, Omega, S, F_x, F_rr, N, mu_s, mu_k, mode, T``, plus ``u``
        [m] with compliance and ``Omega_t`` [rad/s] with tread inertia, and
        ``v_s, F_s, F_k, brake`` and the energy integrals.
    events : list of Event
    stats : dict
        Solver statistics: integrator calls, events, wall time, integrators built.
    success : bool
    message : str
    diagnostics : dict
        Counters, such as the rows where a physical-signal coefficient was corrected.
    """

    signals: dict[str, np.ndarray]
    events: list[Event] = field(default_factory=list)
    stats: dict[str, Any] = field(default_factory=dict)
    success: bool = True
    message: str = ""
    diagnostics: dict[str, Any] = field(default_factory=dict)
    columns: tuple[str, ...] = RESULT_COLUMNS

    def __getattr__(self, name: str) -> np.ndarray:
        signals = self.__dict__.get("signals", {})
        if name in signals:
            return signals[name]
        raise AttributeError(name)

    def __len__(self) -> int:
        return len(self.signals["t"])

    @property
    def mode_changes(self) -> list[Event]:
        """The events that changed the tire's traction state (EVENTS.csv)."""
        return [e for e in self.events if e.kind == "mode"]

    def energy_balance(self) -> np.ndarray:
        """Residual of the energy balance at every row [J].

        stored(t) - stored(0) - (axle work + the rig's hub work - friction, rolling, drag and damper
        dissipation - energy lost in plastic locks up to t). It closes to the
        integrator's tolerance.
        """
        s = self.signals
        lost = np.zeros_like(s["t"])
        for e in self.events:
            lost += np.where(s["t"] >= e.t, e.energy_lost, 0.0)
        hub = s.get("W_hub", 0.0)  # the rig's work on the tire through the hub (0 in a quarter car)
        supplied = s["W_axle"] + hub - s["E_friction"] - s["E_rolling"] - s["E_drag"] - s["E_damper"] - lost
        return (s["E_stored"] - s["E_stored"][0]) - supplied

    def write_csv(self, path: str | Path) -> None:
        """Write RESULT.csv: a header, one row per output time, SI units.

        The rows are turned into text and written :data:`CSV_BLOCK` at a time, so
        that a long run's text is never held whole (a million rows of 20 columns
        are some 3 GB as Python strings).
        """
        cols = list(self.columns)
        # integers for the discrete states, the shortest exact repr otherwise
        arrays = [(np.asarray(self.signals[c]).astype(int), str) if c in ("mode", "brake", "slip_region")
                  else (np.asarray(self.signals[c], dtype=float), repr) for c in cols]
        with open(path, "w", newline="") as fh:
            fh.write(",".join(cols) + "\n")  # Unix line ends, which awk and cut read as they are
            for start in range(0, len(self), CSV_BLOCK):
                text = [map(fmt, a[start:start + CSV_BLOCK].tolist()) for a, fmt in arrays]
                fh.write("".join([",".join(row) + "\n" for row in zip(*text)]))

    def write_events_csv(self, path: str | Path) -> None:
        """Write EVENTS.csv: ``t, from_mode, to_mode, reason``, one row per mode change."""
        with open(path, "w", newline="") as fh:
            w = csv.writer(fh, lineterminator="\n")
            w.writerow(["t", "from_mode", "to_mode", "reason"])
            for e in self.mode_changes:
                w.writerow([repr(float(e.t)), e.from_mode, e.to_mode, e.reason])
