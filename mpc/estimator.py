"""Estimating the road from the sensors: the slip observer and the friction estimator (control.md).

Two pieces, each built on the quarter car's own functions
(:class:`tiremodel.QuarterCar` ``traction_force_required`` and
``hub_resistance``), with the normal force the controller assumes, the
static load ``m*g``:

:class:`SlipObserver` (road-free, used by the oracle too)
    Two hub-speed estimates driven by the measured ``a_x`` (``V += dt*a_x``:
    a_x at a sample is the acceleration under the torque held since the last
    one): ``V_ref``, pulled only towards the measured ``V_x`` (never the
    wheel: the reference a slip is measured against), and ``V_hat``, the
    controller's speed, pulled towards ``r*Omega`` while the tire rolls (the
    encoder is the better speed in traction) and equal to ``V_ref`` while it slips. The road force is seen through the
    hub equation, ``F_hat = m*a_x + hub_resistance(V, N)``. The tire is
    judged slipping when the force is not the one that keeps it rolling under
    the torque applied over the last sample (``|F_hat - F_req(T)|``, which
    jumps by ``(mu_s - mu_k)*N`` at breakaway), or when ``r*Omega`` and
    ``V_ref`` part by more than the traction band and four standard deviations
    of their noise.

:class:`FrictionEstimator`
    The belief ``(mu_s, mu_k)``. While the tire slips the road force is
    ``mu_k*N``: ``mu_k`` is learned from ``|F_hat|/N`` (a running mean over
    the slip, restarted at each breakaway). ``mu_s`` is only bracketed: a
    lower bound ``lo``, the largest force ratio the tire was seen to carry in
    traction (and at least ``mu_k``), and an upper bound ``hi``, the ratio it
    broke away at (the prior until the first breakaway). The estimate is the
    middle of the bracket; a breakaway at or below ``lo`` means the road got
    worse, and the bracket restarts from the new ``mu_k``.

Probing
    The controller asks the road for ``ask``: the middle of the bracket, so
    that every sample the tire holds raises ``lo`` and every breakaway lowers
    ``hi`` (a bisection). Once ``hi`` is older than ``probe_interval`` with no
    breakaway, it is forgotten geometrically, by ``probe_growth`` per sample,
    so the controller asks for a little more each sample until the tire
    slips: that is how a higher grip (ice ending, a dry patch) is found.
    Before the first breakaway the prior is the upper end and grows the same
    way as soon as the tire has held it. Each probe that fails costs about
    one sample of slip at ``mu_k``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from tiremodel import GRAVITY, QuarterCar, Tire, VehicleParameters
from tiremodel.errors import ParameterError, positive, require

from .measurement import BeliefPrior, Measurement, MeasurementSpec

__all__ = ["ObservedState", "SlipObserver", "Belief", "EstimatorConfig", "FrictionEstimator"]


@dataclass(frozen=True)
class ObservedState:
    """The observer's picture at one sample.

    Attributes
    ----------
    V_x : float
        Estimated hub speed [m/s].
    Omega : float
        Axle speed [rad/s]: measured while the tire slips, V_x/r while it rolls.
    F_x : float
        Road force seen through the hub equation [N].
    F_required : float
        Force that would keep the tire rolling under the torque applied over
        the last sample [N].
    slipping : bool
    force_mismatch : bool
        The force seen is not the rolling one (the slip is certain, not a
        speed estimate's error).
    """

    V_x: float
    Omega: float
    F_x: float
    F_required: float
    slipping: bool
    force_mismatch: bool = False


class SlipObserver:
    """Hub speed and slip state from the noisy Omega, V_x and a_x (no knowledge of the road).

    Parameters
    ----------
    tire : Tire
        Only its radius and traction band are used.
    vehicle : VehicleParameters
    spec : MeasurementSpec
        The sensors' noise (design knowledge: it sets the gains and thresholds).
    sample_time : float
        [s].
    """

    def __init__(self, tire: Tire, vehicle: VehicleParameters, spec: MeasurementSpec, sample_time: float) -> None:
        self.r = tire.params.tire_radius
        self.v_tol = tire.params.v_traction_threshold
        self.mass = vehicle.mass
        self.N0 = vehicle.mass * GRAVITY
        car = QuarterCar(tire, vehicle)
        self._required = car.traction_force_required
        self._resistance = car.hub_resistance
        self.dt = sample_time
        s_w = self.r * spec.wheel_speed_noise
        s_v, s_a = spec.vehicle_speed_noise, spec.acceleration_noise
        # V_ref: the speed sensor and a_x alone (never the wheel), the reference a slip is measured against;
        # V_hat: the controller's speed, the encoder's r*Omega while the tire rolls, V_ref while it slips
        self.gain_ref = 1.0 if s_v == 0 else min(1.0, sample_time / 0.05)
        self.gain_wheel = 1.0 if s_w == 0 else 0.3
        g = self.gain_ref
        sigma_ref = math.hypot(s_v * math.sqrt(g / (2 - g)), s_a * sample_time / math.sqrt(g * (2 - g)))
        self.slip_threshold = self.v_tol + 4.0 * math.hypot(s_w, sigma_ref)
        self.force_threshold = max(0.01 * self.N0, 5.0 * self.mass * s_a)
        self.sigma_speed = math.hypot(s_v, s_w)
        self.reset()

    def reset(self) -> None:
        """Forget the state estimate."""
        self.V_hat: float | None = None
        self.V_ref = 0.0
        self._a_prev = 0.0
        self._kinematic = False
        self.slipping = False

    def required_force(self, V_x: float, torque: float, Omega: float) -> float:
        """Road force [N] that keeps a rigid tire rolling under ``torque`` (a brake opposes the rotation)."""
        T_axle = torque if torque >= 0 or Omega >= 0 else -torque
        return float(self._required(V_x, T_axle, self.N0))

    def update(self, meas: Measurement, torque: float) -> ObservedState:
        """The state after this sample's measurement; ``torque`` was applied over the last sample [N*m]."""
        r = self.r
        if self.V_hat is None:  # rolling unless the two speeds differ by more than the speed sensor's noise
            self.V_hat = self.V_ref = meas.V_x
            self._a_prev = meas.a_x
            if abs(meas.V_x - r * meas.Omega) < self.v_tol + 4.0 * self.sigma_speed:
                self.V_hat = self.V_ref = r * meas.Omega
        # a_x at this instant is the hub's acceleration under the torque held since the last sample
        # between two samples of a_x (trapezoid: a slip that closes within the sample sits between them)
        V_ref = self.V_ref + 0.5 * self.dt * (self._a_prev + meas.a_x)
        V_ref += self.gain_ref * (meas.V_x - V_ref)
        self._a_prev = meas.a_x
        V = self.V_hat + self.dt * meas.a_x
        F_x = self.mass * meas.a_x + float(self._resistance(V, self.N0))
        F_req = self.required_force(V, torque, meas.Omega)
        # the force tells at once (it drops by (mu_s - mu_k)*N at breakaway); the speeds tell a slip the
        # force does not (a small drop on ice under noise, a torque near the kinetic balance)
        kinematic = abs(r * meas.Omega - V_ref) > self.slip_threshold
        dynamic = abs(F_x - F_req) > self.force_threshold
        # speeds alone count from their second sample in a row: one may be V_ref's error
        self.slipping = dynamic or kinematic and self._kinematic
        self._kinematic = kinematic
        Omega = meas.Omega
        if self.slipping:
            V = V_ref
        else:  # rolling: r*Omega = V_x, so both estimates are one
            V += self.gain_wheel * (r * meas.Omega - V)
            Omega = V / r
        self.V_hat, self.V_ref = V, V_ref
        return ObservedState(V, Omega, F_x, F_req, self.slipping, dynamic)


@dataclass(frozen=True)
class EstimatorConfig:
    """Settings of :class:`FrictionEstimator`.

    Parameters
    ----------
    prior : BeliefPrior
        The belief before any evidence.
    probe_interval : float
        [s] how long a converged belief is held, after the breakaway that
        bounded it, before the controller asks for more. Default 0.5 s.
    probe_step : float
        First probe above the lower bound, as a fraction of it; each probe
        the tire holds doubles the next. Default 0.02.
    prior_step : float
        The same for the climb from a prior the tire has held (no upper bound
        seen yet). Default 0.5.
    resolution : float
        A bracket of mu_s narrower than this fraction of its upper end is
        converged. Default 0.02.
    max_mu : float
        The largest coefficient the belief may reach. Default 1.5.
    max_static_ratio : float
        At a breakaway the upper bound of mu_s is at most this times the
        mu_k just learned (roads have mu_s/mu_k of 1.1 to 1.5: dry 1.29,
        snow 1.5, ice 1.25); a road beyond it is found by the probes. Default 1.6.
    min_braking_speed : float
        [m/s] below this speed under a brake the belief is held: at the end
        of a stop the brake holds the wheel and the force is no friction
        coefficient's. Default 0.5 m/s.
    min_ratio : float
        A slip under a force ratio below this teaches nothing (no torque
        asked: a speed estimate's error, or a tire started slipping). Default 0.02.
    """

    prior: BeliefPrior = BeliefPrior()
    probe_interval: float = 0.5
    probe_step: float = 0.02
    prior_step: float = 0.5
    resolution: float = 0.02
    max_mu: float = 1.5
    max_static_ratio: float = 1.6
    min_braking_speed: float = 0.5
    min_ratio: float = 0.02

    def __post_init__(self) -> None:
        require(self, ("probe_interval",), positive, "must be > 0 [s]")
        require(self, ("probe_step", "prior_step", "resolution"), lambda v: 0 < v < 1, "must be in (0, 1)")
        require(self, ("max_static_ratio",), lambda v: v > 1, "must be > 1")
        if not self.max_mu > self.prior.mu_static:
            raise ParameterError("max_mu", self.max_mu, "must be above initial_mu_static")


@dataclass(frozen=True)
class Belief:
    """The estimator's belief after one sample.

    Attributes
    ----------
    mu_s, mu_k : float
        The estimate: the middle of the bracket of mu_s (the prior before any
        evidence), and the learned mu_k.
    ask : float
        The static coefficient the controller may use until the next sample
        (the lower bound, a bisection of the bracket, or a probe above it).
    lo, hi : float
        The bracket of mu_s: carried in traction, and broken away at (or the prior).
    """

    mu_s: float
    mu_k: float
    ask: float
    lo: float
    hi: float


class FrictionEstimator:
    """The belief about the road's mu_s and mu_k, and the probe to ask for (module docstring).

    Parameters
    ----------
    observer : SlipObserver
        Its force seen and force required, in [N], and the slip state.
    config : EstimatorConfig
    """

    def __init__(self, observer: SlipObserver, config: EstimatorConfig | None = None) -> None:
        self.observer = observer
        self.config = config or EstimatorConfig()
        self.reset()

    def reset(self) -> None:
        """Back to the prior."""
        prior = self.config.prior
        self.mu_k = prior.mu_kinetic
        self.lo = 0.0
        self.hi = prior.mu_static
        self._t_fail = -math.inf  # the prior is no evidence: it may be exceeded once the tire holds it
        self._step = self.config.prior_step
        self._ask = prior.mu_static
        self._n_slip = 0
        self._was_slipping = False
        self._rolling = 0  # samples in traction since the last slip
        self._asked = 0.0
        self._stale = True
        self._probing = False
        self.breakaways = 0

    def update(self, t: float, state: ObservedState, torque: float) -> Belief:
        """Learn from this sample (``torque`` was applied over the last one) and return the belief."""
        cfg = self.config
        asked = abs(state.F_required) / self.observer.N0
        at_limit = False
        if torque < 0 and state.V_x < cfg.min_braking_speed:  # the end of a stop: the brake may hold the wheel
            return self._belief()
        slipping = state.slipping
        asked_before, self._asked = self._asked, asked
        if slipping and not state.force_mismatch and not self._was_slipping:
            asked = asked_before  # seen by the speeds on their second sample: it broke away under the earlier torque
        if slipping:
            if not self._was_slipping and asked < cfg.min_ratio:  # no force asked, nothing to learn
                pass
            elif not self._was_slipping:  # breakaway under the force asked over the last sample
                self.breakaways += 1
                self._n_slip = 0
                # no more than it carried before (a probe asks probe_step more): the road changed
                if asked <= self.lo * (1 + 0.5 * cfg.probe_step) and self._rolling >= 2:
                    self.lo = 0.0
                if asked > self.lo or self.lo == 0.0:  # else a slip that an instant of noise had split in two
                    self.hi = max(asked, 1e-3)
                self._t_fail = t
                self._step = cfg.probe_step
            if state.force_mismatch and abs(state.F_x) > cfg.min_ratio * self.observer.N0:
                # the force is the kinetic one only when it is not the rolling one, and above the noise
                self._n_slip += 1
                sample = abs(state.F_x) / self.observer.N0
                self.mu_k += max(1.0 / self._n_slip, 0.2) * (sample - self.mu_k)
                if self._n_slip == 1:  # roads hold mu_s within max_static_ratio of mu_k: bisect from there
                    self.hi = max(min(self.hi, cfg.max_static_ratio * self.mu_k), self.lo)
            self.lo = max(self.lo, min(self.mu_k, self.hi))
        elif not self._was_slipping:  # a whole sample in traction: the force asked was carried
            at_limit = asked >= 0.95 * self._ask
            if at_limit and self._probing and self._ask > self.lo * (1 + 0.5 * cfg.probe_step):
                self._step = min(2 * self._step, 1.0)  # a probe held: the next one asks twice as much more
            self.lo = max(self.lo, asked)
        self._was_slipping = slipping
        self._rolling = 0 if slipping else self._rolling + 1
        stale = t - self._t_fail >= cfg.probe_interval
        if self.lo >= self.hi:
            self.hi = self.lo
        self._probing = False
        if self.lo <= 0.0:  # nothing carried yet: use the prior (or the last breakaway)
            ask = self.hi
        elif stale and at_limit:  # probe above what the tire carried
            ask = min(self.lo * (1 + self._step), cfg.max_mu)
            self._probing = True
        elif stale:
            ask = max(self._ask, self.lo)
        elif self.hi - self.lo > cfg.resolution * self.hi:  # a wide bracket: bisect
            ask = 0.5 * (self.lo + self.hi)
        else:  # converged: hold what the tire carried until the next probe
            ask = self.lo
        self._ask = ask
        self._stale = stale
        return self._belief()

    def _belief(self) -> Belief:
        if self.lo <= 0:
            mu_s = max(self.hi, self.lo)
        elif self._stale:  # the upper bound is forgotten: the lower one is the estimate, or the probe that holds
            mu_s = max(self.lo, min(self.hi, self._ask))
        else:
            mu_s = 0.5 * (self.lo + self.hi)
        return Belief(mu_s=mu_s, mu_k=min(self.mu_k, mu_s), ask=self._ask, lo=self.lo, hi=self.hi)
