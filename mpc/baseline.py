"""The classical baseline: a rule-based ABS / traction-control cycle (``[controller].type = "pi"``).

What production ABS and traction control do, on the same sensors and belief
as the MPC (the slip state of :class:`~mpc.estimator.SlipObserver`, the
kinetic coefficient of :class:`~mpc.estimator.FrictionEstimator`):

1. **Apply**: until the first breakaway the driver's demand goes straight to
   the axle.
2. **Dump**: when the tire slips, the torque that broke it away is remembered
   and the torque falls to ``dump_fraction`` of the torque the kinetic force
   balances (``r * mu_k_est * m*g``), so the wheel's slip closes; it stays
   there while the tire slips.
3. **Reapply**: back in traction the torque restarts at ``reapply_fraction``
   of the breakaway torque and ramps, at first by ``reapply_rate`` (a
   fraction of the breakaway torque per second), the rate doubling every
   ``ramp_doubling`` seconds the tire holds (the stepped pressure rise of a
   production ABS, which finds a higher grip after a slippery patch), until
   the tire breaks away again or the demand is met; then the cycle repeats.

The torque never exceeds the demand nor has the other sign. The cycle's
mean force lies between ``reapply_fraction`` and 1 times the static limit,
less each dump's slip: below the MPC's, which holds the limit it has found,
and above no control's, which slides at ``mu_k``.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass

from tiremodel import GRAVITY
from tiremodel.errors import ParameterError

from .traction import SolveRecord

__all__ = ["CycleConfig", "SlipCycleController"]


@dataclass(frozen=True)
class CycleConfig:
    """Settings of :class:`SlipCycleController`.

    Parameters
    ----------
    dump_fraction : float
        Dump torque as a fraction of r*mu_k_est*m*g, in [0, 1). Default 0.5.
    reapply_fraction : float
        Torque at reapply as a fraction of the last breakaway torque, in (0, 1]. Default 0.9.
    reapply_rate : float
        Ramp after reapply, fraction of the breakaway torque per second (> 0). Default 0.5 /s.
    ramp_doubling : float
        [s] the ramp's rate doubles every this long without a breakaway (> 0). Default 0.1 s.
    """

    dump_fraction: float = 0.5
    reapply_fraction: float = 0.9
    reapply_rate: float = 0.5
    ramp_doubling: float = 0.1

    def __post_init__(self) -> None:
        if not 0 <= self.dump_fraction < 1:
            raise ParameterError("dump_fraction", self.dump_fraction, "must be in [0, 1)")
        if not 0 < self.reapply_fraction <= 1:
            raise ParameterError("reapply_fraction", self.reapply_fraction, "must be in (0, 1]")
        if not (math.isfinite(self.reapply_rate) and self.reapply_rate > 0):
            raise ParameterError("reapply_rate", self.reapply_rate, "must be > 0 [1/s]")
        if not (math.isfinite(self.ramp_doubling) and self.ramp_doubling > 0):
            raise ParameterError("ramp_doubling", self.ramp_doubling, "must be > 0 [s]")


class SlipCycleController:
    """The rule-based apply / dump / reapply cycle (module docstring).

    Called like :class:`~mpc.traction.TractionMPC`, with the observed state,
    the demand and the belief; ``slipping`` comes from the slip observer.

    Parameters
    ----------
    tire_radius : float
        r [m].
    mass : float
        [kg]; the normal force assumed is m*g.
    sample_time : float
        [s].
    config : CycleConfig, optional
    """

    def __init__(self, tire_radius: float, mass: float, sample_time: float, config: CycleConfig | None = None) -> None:
        self.r = tire_radius
        self.N0 = mass * GRAVITY
        self.dt = sample_time
        self.config = config or CycleConfig()
        self.records: list[SolveRecord] = []
        self.failures: list[tuple[float, str, tuple[float, float]]] = []
        self.reset()

    def reset(self) -> None:
        """Back to the apply phase."""
        self.phase = "apply"
        self.T_break = math.inf
        self.level = math.inf
        self._t_reapply = 0.0
        self._T_prev = 0.0
        self.records = []
        self.failures = []

    def __call__(self, t: float, *, V_x: float, Omega: float, demand: float, N: float = 0.0,
                 M: tuple[float, float] = (0.0, 0.0), slipping: bool = False) -> float:
        """The axle torque [N*m] for this sample; ``M = (mu_s, mu_k)`` of the belief."""
        start = time.perf_counter()
        cfg = self.config
        if slipping:
            if self.phase != "dump":
                self.T_break = abs(self._T_prev)
                self.phase = "dump"
            self.level = cfg.dump_fraction * self.r * M[1] * self.N0
        elif self.phase == "dump":
            self.phase = "reapply"
            self.level = cfg.reapply_fraction * self.T_break
            self._t_reapply = t
        elif self.phase == "reapply":
            growth = 2.0 ** min((t - self._t_reapply) / cfg.ramp_doubling, 30.0)
            self.level += cfg.reapply_rate * self.T_break * self.dt * growth
        magnitude = min(abs(demand), self.level)
        torque = math.copysign(magnitude, demand) if demand else 0.0
        self._T_prev = torque
        self.records.append(SolveRecord(t, (time.perf_counter() - start) * 1e3, 0, self.phase, True, torque))
        return torque
