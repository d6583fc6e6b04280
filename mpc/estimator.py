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
    hub equation, ``F_hat = m*a_x + hub_resistance(V, N) + G``, with ``G`` the slope's force, which the
    controller is not told (control.md): where the tire rolls at the first sample, the wheel's and the hub's
    equations differ by ``G*m/(m + J/r^2)``, and a difference beyond the force test's threshold is taken for
    it (a grade is constant). The tire is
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

import casadi as ca
import numpy as np

from tiremodel import GRAVITY, QuarterCar, Tire, VehicleParameters
from tiremodel.errors import ParameterError, positive, require
from tiremodel.fastcall import BufferedFunction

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
        inertia = vehicle.wheel_inertia / self.r**2  # the wheel's mass at the contact [kg]
        self._slope_factor = (self.mass + inertia) / self.mass  # G from the rolling mismatch -G*m/(m + J/r^2)
        self._slope_share = inertia / (self.mass + inertia)  # of G, what the rolling tire's force carries
        self.reset()

        self.function = self._build()
        self._call = BufferedFunction(self.function)
        self.reset()

    STATE = ("started", "V_hat", "V_ref", "a_prev", "kinematic", "slipping", "slope_force")
    """The observer's memory, in the order of :attr:`function`'s ``state``."""

    def reset(self) -> None:
        """Forget the state estimate."""
        self.state = np.zeros(len(self.STATE))

    @property
    def slipping(self) -> bool:
        """The slip state of the last sample."""
        return bool(self.state[5])

    def _build(self) -> ca.Function:
        """``observer(state, measurement[V_x, Omega, a_x], torque) -> (state', observed)`` (class docstring).

        ``observed`` is ``[V_x, Omega, F_x, F_required, slipping, force_mismatch]``.
        """
        r, dt = self.r, self.dt
        s = ca.SX.sym("state", len(self.STATE))
        m = ca.SX.sym("measurement", 3)
        torque = ca.SX.sym("torque")
        V_x, Omega, a_x = m[0], m[1], m[2]
        # the first sample: rolling unless the two speeds differ by more than the speed sensor's noise
        rolling_first = ca.fabs(V_x - r * Omega) < self.v_tol + 4.0 * self.sigma_speed
        first = ca.if_else(rolling_first, r * Omega, V_x)
        started = s[0]
        V_hat = ca.if_else(started, s[1], first)
        a_prev = ca.if_else(started, s[3], a_x)
        # a_x at this instant is the hub's acceleration under the torque held since the last sample
        # between two samples of a_x (trapezoid: a slip that closes within the sample sits between them)
        V_ref = ca.if_else(started, s[2], first) + 0.5 * dt * (a_prev + a_x)
        V_ref = V_ref + self.gain_ref * (V_x - V_ref)
        V = V_hat + dt * a_x
        # a brake opposes the rotation
        F_req_flat = self._required(V, ca.if_else(ca.logic_or(torque >= 0, Omega >= 0), torque, -torque), self.N0)
        F_hub = self.mass * a_x + self._resistance(V, self.N0)
        # the slope's force G on the hub, which the model (the vehicle's own parameters, no grade) does not know:
        # while the tire rolls the wheel and hub equations see it, F_hub - F_req_flat = -G*m/(m + J/r^2); taken
        # at the first sample if the tire rolls there (a grade is constant; followed sample by sample, a_x's noise
        # through it moved the noisy headline figures by up to 0.2 s and 0.7 %)
        mismatch = F_hub - F_req_flat
        G_seen = -mismatch * self._slope_factor
        # (a first sample's force mismatch within the force test's threshold is noise, not a slope)
        G = ca.if_else(started, s[6], ca.if_else(ca.logic_and(rolling_first, ca.fabs(G_seen) > self.force_threshold),
                                                 G_seen, 0.0))
        # the road force and the rolling one, the slope's force included
        F_x = F_hub + G
        F_req = F_req_flat + G * self._slope_share
        # the force tells at once (it drops by (mu_s - mu_k)*N at breakaway); the speeds tell a slip the
        # force does not (a small drop on ice under noise, a torque near the kinetic balance)
        kinematic = ca.fabs(r * Omega - V_ref) > self.slip_threshold
        dynamic = ca.fabs(F_x - F_req) > self.force_threshold
        # speeds alone count from their second sample in a row: one may be V_ref's error
        slipping = ca.logic_or(dynamic, ca.logic_and(kinematic, s[4]))
        rolling = V + self.gain_wheel * (r * Omega - V)  # rolling: r*Omega = V_x, so both estimates are one
        V_out = ca.if_else(slipping, V_ref, rolling)
        Omega_out = ca.if_else(slipping, Omega, rolling / r)
        new = ca.vertcat(1.0, V_out, V_ref, a_x, kinematic, slipping, G)
        observed = ca.vertcat(V_out, Omega_out, F_x, F_req, slipping, dynamic)
        return ca.Function("slip_observer", [s, m, torque], [new, observed],
                           ["state", "measurement", "torque"], ["next", "observed"])

    def update(self, meas: Measurement, torque: float) -> ObservedState:
        """The state after this sample's measurement; ``torque`` was applied over the last sample [N*m]."""
        new, observed = self._call(self.state, (meas.V_x, meas.Omega, meas.a_x), torque)
        self.state = new.ravel().copy()
        V, Omega, F_x, F_req, slipping, dynamic = (float(v) for v in observed.ravel())
        return ObservedState(V, Omega, F_x, F_req, bool(slipping), bool(dynamic))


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
        if not self.max_mu > self.prior.mu_static:  # (a scenario sets the prior, not the cap: name the prior)
            raise ParameterError("initial_mu_static", self.prior.mu_static,
                                 f"must be below {self.max_mu:g}, the largest coefficient the belief may reach")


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

    STATE = ("mu_k", "lo", "hi", "t_fail", "step", "ask", "n_slip", "was_slipping", "rolling", "asked", "stale",
             "probing", "breakaways")
    """The estimator's memory, in the order of :attr:`function`'s ``state``."""

    def __init__(self, observer: SlipObserver, config: EstimatorConfig | None = None) -> None:
        self.observer = observer
        self.config = config or EstimatorConfig()
        self.function = self._build()
        self._call = BufferedFunction(self.function)
        self.reset()

    def initial_state(self) -> np.ndarray:
        """The memory of the prior: nothing carried, the prior's mu_s the upper end and the first ask."""
        prior = self.config.prior
        # the prior is no evidence (t_fail = -inf): it may be exceeded once the tire holds it
        values = {"mu_k": prior.mu_kinetic, "hi": prior.mu_static, "t_fail": -math.inf,
                  "step": self.config.prior_step, "ask": prior.mu_static, "stale": 1.0}
        return np.array([values.get(name, 0.0) for name in self.STATE])

    def reset(self) -> None:
        """Back to the prior."""
        self.state = self.initial_state()

    def __getattr__(self, name: str) -> float:
        """The memory by name (``mu_k``, ``lo``, ``hi``, ``breakaways`` ...)."""
        if name in FrictionEstimator.STATE and "state" in self.__dict__:
            value = float(self.__dict__["state"][FrictionEstimator.STATE.index(name)])
            return int(value) if name == "breakaways" else value
        raise AttributeError(name)

    def _build(self) -> ca.Function:
        """``friction_estimator(state, t, observed, torque) -> (state', belief)`` (module docstring).

        ``observed`` is :class:`SlipObserver`'s (``[V_x, Omega, F_x,
        F_required, slipping, force_mismatch]``); ``belief`` is ``[mu_s, mu_k,
        ask, lo, hi]``.
        """
        cfg = self.config
        N0 = self.observer.N0
        s = ca.SX.sym("state", len(self.STATE))
        t, torque = ca.SX.sym("t"), ca.SX.sym("torque")
        o = ca.SX.sym("observed", 6)
        mu_k, lo, hi, t_fail, step, ask, n_slip, was_slipping, rolling, asked_last, stale, probing, breakaways = (
            s[i] for i in range(len(self.STATE)))
        V_x, F_x, F_required, slipping, mismatch = o[0], o[2], o[3], o[4], o[5]
        when = ca.if_else
        asked = ca.fabs(F_required) / N0
        new_slip = ca.logic_and(slipping, ca.logic_not(was_slipping))
        # seen by the speeds on their second sample: it broke away under the earlier torque
        asked = when(ca.logic_and(new_slip, ca.logic_not(mismatch)), asked_last, asked)
        # slipping: a breakaway under the force asked over the last sample (unless no force was asked)
        breakaway = ca.logic_and(new_slip, asked >= cfg.min_ratio)
        # no more than it carried before (a probe asks probe_step more): the road changed
        worse = ca.logic_and(breakaway, ca.logic_and(asked <= lo * (1 + 0.5 * cfg.probe_step), rolling >= 2))
        lo_b = when(worse, 0.0, lo)
        # else a slip that an instant of noise had split in two
        hi_b = when(ca.logic_and(breakaway, ca.logic_or(asked > lo_b, lo_b == 0.0)), ca.fmax(asked, 1e-3), hi)
        breakaways_b = when(breakaway, breakaways + 1, breakaways)
        n_slip_b = when(breakaway, 0.0, n_slip)
        t_fail_b = when(breakaway, t, t_fail)
        step_b = when(breakaway, cfg.probe_step, step)
        # the force is the kinetic one only when it is not the rolling one, and above the noise
        learn = ca.logic_and(mismatch, ca.fabs(F_x) > cfg.min_ratio * N0)
        n_slip_l = when(learn, n_slip_b + 1, n_slip_b)
        mu_k_l = when(learn, mu_k + ca.fmax(1.0 / n_slip_l, 0.2) * (ca.fabs(F_x) / N0 - mu_k), mu_k)
        # roads hold mu_s within max_static_ratio of mu_k: bisect from there
        hi_l = when(ca.logic_and(learn, n_slip_l == 1), ca.fmax(ca.fmin(hi_b, cfg.max_static_ratio * mu_k_l), lo_b),
                    hi_b)
        lo_l = ca.fmax(lo_b, ca.fmin(mu_k_l, hi_l))
        # a whole sample in traction: the force asked was carried
        carried = ca.logic_and(ca.logic_not(slipping), ca.logic_not(was_slipping))
        at_limit = ca.logic_and(carried, asked >= 0.95 * ask)
        held = ca.logic_and(at_limit, ca.logic_and(probing, ask > lo * (1 + 0.5 * cfg.probe_step)))
        step_c = when(held, ca.fmin(2 * step, 1.0), step)  # a probe held: the next one asks twice as much more
        lo_c = when(carried, ca.fmax(lo, asked), lo)
        mu_k = when(slipping, mu_k_l, mu_k)
        lo = when(slipping, lo_l, lo_c)
        hi = when(slipping, hi_l, hi)
        n_slip = when(slipping, n_slip_l, n_slip)
        breakaways = when(slipping, breakaways_b, breakaways)
        t_fail = when(slipping, t_fail_b, t_fail)
        step = when(slipping, step_b, step_c)
        rolling = when(slipping, 0.0, rolling + 1)
        stale = t - t_fail >= cfg.probe_interval
        hi = when(lo >= hi, lo, hi)
        probe = ca.logic_and(ca.logic_and(lo > 0.0, stale), at_limit)
        ask = when(lo <= 0.0, hi,  # nothing carried yet: use the prior (or the last breakaway)
                   when(probe, ca.fmin(lo * (1 + step), cfg.max_mu),  # probe above what the tire carried
                        when(stale, ca.fmax(ask, lo),
                             when(hi - lo > cfg.resolution * hi, 0.5 * (lo + hi),  # a wide bracket: bisect
                                  lo))))  # converged: hold what the tire carried until the next probe
        new = ca.vertcat(mu_k, lo, hi, t_fail, step, ask, n_slip, slipping, rolling, ca.fabs(F_required) / N0,
                         stale, probe, breakaways)
        # the end of a stop: the brake may hold the wheel, and the force is no friction coefficient's
        hold = ca.logic_and(torque < 0, V_x < cfg.min_braking_speed)
        new = when(hold, s, new)
        return ca.Function("friction_estimator", [s, t, o, torque], [new, self._belief_of(new)],
                           ["state", "t", "observed", "torque"], ["next", "belief"])

    @staticmethod
    def _belief_of(s: ca.SX) -> ca.SX:
        """``[mu_s, mu_k, ask, lo, hi]`` of a memory."""
        lo, hi, ask, stale = s[1], s[2], s[5], s[10]
        # the upper bound forgotten: the lower one is the estimate, or the probe that holds
        mu_s = ca.if_else(lo <= 0, ca.fmax(hi, lo),
                          ca.if_else(stale, ca.fmax(lo, ca.fmin(hi, ask)), 0.5 * (lo + hi)))
        return ca.vertcat(mu_s, ca.fmin(s[0], mu_s), ask, lo, hi)

    def update(self, t: float, state: ObservedState, torque: float) -> Belief:
        """Learn from this sample (``torque`` was applied over the last one) and return the belief."""
        observed = (state.V_x, state.Omega, state.F_x, state.F_required, float(state.slipping),
                    float(state.force_mismatch))
        new, belief = self._call(self.state, t, observed, torque)
        self.state = new.ravel().copy()
        return Belief(*(float(v) for v in belief.ravel()))
