"""A sampled controller against the hybrid IDAS plant: the truth every controller is judged by.

``simulate_closed_loop(scenario)`` reads the scenario's ``[controller]``
section, builds the controller once, and runs the hybrid simulator with the
controller's torque held between samples (zero-order hold); the guards are
checked at every sample. It returns the simulation result and the
controller's summary (``RESULT.controller.json``).
"""

from __future__ import annotations

import enum
import time
from collections.abc import Callable, Mapping
from dataclasses import replace
from typing import Any

import numpy as np

from tiremodel import Tire
from tiremodel.errors import ParameterError, ScenarioError, TireModelError
from tiremodel.options import FrictionModel
from tiremodel.results import SimulationResult
from tiremodel.runner import build_simulator
from tiremodel.scenario import Scenario, read_section

from .baseline import CycleConfig, SlipCycleController
from .estimator import Belief, EstimatorConfig, FrictionEstimator, SlipObserver
from .measurement import Road, Sensors, parse_measurement, parse_road
from .sections import CONTROLLER_KEYS
from .smooth import SmoothingWidths
from .traction import MPCConfig, TractionMPC

__all__ = ["CONTROLLER_KEYS", "ClosedLoop", "Implementation", "build_controller", "build_step",
           "simulate_closed_loop", "summarize"]




class Implementation(enum.Enum):
    """How the MPC's control step runs (``[controller] implementation``)."""

    PYTHON = "python"
    """The reference: the step's CasADi functions on CasADi's virtual machine, the iterations in Python."""
    COMPILED = "compiled"
    """The same functions and iterations generated to C, compiled once (cached), one call per sample."""

    @classmethod
    def parse(cls, value: Any) -> Implementation:
        """``"python"`` or ``"compiled"``."""
        for member in cls:
            if isinstance(value, str) and value.strip().lower() == member.value:
                return member
        raise ParameterError("implementation", value, "must be \"python\" or \"compiled\"")


class ClosedLoop:
    """The controller hook of the hybrid simulator: sensors -> observer -> belief -> controller.

    Each sample: the :class:`~mpc.measurement.Sensors` build the measurement
    (the one place that reads the plant and the scenario's inputs), the
    :class:`~mpc.estimator.SlipObserver` turns it into a hub speed and a slip
    state, the :class:`~mpc.estimator.FrictionEstimator` (``road =
    "estimated"``) updates the belief, and the controller is called with the
    observed state, the demand, the normal force it may assume (m*g, or the
    true N for the oracle) and ``M = (mu_s, mu_k)`` (the belief, or the truth).
    The belief's ``ask`` is the force ratio the road is to carry; a controller
    that keeps ``headroom`` (the MPC's traction margin) below its ``mu_s`` is
    handed ``ask / headroom``, so that it asks the road for ``ask`` itself.

    Attributes
    ----------
    beliefs : list of (t, Belief)
        The belief at every sample (estimated road only).
    """

    def __init__(self, law: Callable[..., float], sensors: Sensors, observer: SlipObserver,
                 estimator: FrictionEstimator | None, headroom: float = 1.0) -> None:
        self.law = law
        self.sensors = sensors
        self.observer = observer
        self.estimator = estimator
        self.headroom = headroom
        self.beliefs: list[tuple[float, Belief]] = []
        self.step_times: list[float] = []
        self.step_cpu_times: list[float] = []
        self._torque = 0.0

    def __call__(self, t: float, plant: Mapping[str, float]) -> float:
        meas = self.sensors.measure(t, plant)
        start, cpu = time.perf_counter(), time.thread_time()
        state = self.observer.update(meas, self._torque)
        if self.estimator is not None:
            belief = self.estimator.update(t, state, self._torque)
            self.beliefs.append((t, belief))
            N, M = self.observer.N0, (belief.ask / self.headroom, belief.mu_k)
        else:
            assert meas.N is not None and meas.mu_s is not None and meas.mu_k is not None
            N, M = meas.N, (meas.mu_s, meas.mu_k)
        self._torque = float(self.law(t, V_x=state.V_x, Omega=state.Omega, demand=meas.demand, N=N, M=M,
                                      slipping=state.slipping))
        self.step_times.append((time.perf_counter() - start) * 1e3)
        self.step_cpu_times.append((time.thread_time() - cpu) * 1e3)
        return self._torque

    @property
    def breakaways(self) -> int:
        """Breakaways the estimator has seen (0 for the known road)."""
        return 0 if self.estimator is None else int(self.estimator.breakaways)

    @property
    def known_road(self) -> bool:
        """Whether the controller is handed the road (the oracle)."""
        return self.estimator is None

    def belief_columns(self, t: np.ndarray) -> dict[str, np.ndarray]:
        """``mu_s_est``, ``mu_k_est`` at the rows ``t``: the belief of the last sample at or before each."""
        return belief_columns(self.beliefs, t)


def belief_columns(beliefs: list[tuple[float, Belief]], t: np.ndarray) -> dict[str, np.ndarray]:
    """``mu_s_est``, ``mu_k_est`` at the rows ``t``: the belief of the last sample at or before each."""
    times = np.array([b[0] for b in beliefs])
    idx = np.clip(np.searchsorted(times, np.asarray(t) + 1e-9, side="right") - 1, 0, len(times) - 1)
    return {"mu_s_est": np.array([b[1].mu_s for b in beliefs])[idx],
            "mu_k_est": np.array([b[1].mu_k for b in beliefs])[idx]}


def build_controller(scn: Scenario) -> tuple[Any, Any, float, str]:
    """The scenario's closed loop, its controller, its sample time [s] and a line describing its design.

    Raises
    ------
    ScenarioError
        A key of ``[controller]`` or ``[measurement]`` is unknown or has the wrong unit or rule.
    """
    ctype = scn.controller_type
    if scn.vehicle is None:
        raise ScenarioError("controller.type: a controller needs the quarter car, not the test rig", scn.file)
    cfg = read_section(scn.controller, "controller", CONTROLLER_KEYS[ctype], scn.file, f" for type = \"{ctype}\"")
    road, prior = parse_road(cfg, scn.file)
    spec = parse_measurement(scn.measurement, scn.file)
    plant_tire = Tire(scn.tire)
    # the estimating controller's model has the belief for its friction: a physical-signal tire
    own = plant_tire if road is Road.KNOWN else Tire(replace(scn.tire, friction_model=FrictionModel.SIGNAL))
    # the vehicle as the controller knows it: its own parameters, never the road's grade (control.md: not even the
    # oracle, which is handed mu_s, mu_k and N); on a slope the grade's force is what its model does not explain
    vehicle = replace(scn.vehicle, grade=0.0)
    sample_time = cfg.get("sample_time", 0.01)
    try:
        observer = SlipObserver(own, vehicle, spec, sample_time)
        estimator = None if road is Road.KNOWN else FrictionEstimator(
            observer, EstimatorConfig(prior, probe_interval=cfg.get("probe_interval", 0.5)))
        if ctype == "mpc":
            widths = SmoothingWidths.for_tire(scn.tire, cfg.get("smoothing_rise"), cfg.get("smoothing_decay"))
            config = MPCConfig(
                horizon=cfg.get("horizon", 20), sample_time=sample_time,
                weight_tracking=cfg.get("weight_tracking", 1.0), weight_rate=cfg.get("weight_rate", 0.01),
                weight_slip=cfg.get("weight_slip", 1.0), traction_margin=cfg.get("traction_margin", 0.99),
                torque_rate_limit=cfg.get("torque_rate_limit"), widths=widths,
                qp_solver=cfg.get("qp_solver", "qrqp"), iterations=cfg.get("iterations", 1),
                max_solve_time=cfg.get("max_solve_time"), max_qp_iterations=cfg.get("max_qp_iterations", 40),
                qp_retry=cfg.get("qp_retry", "ipm"), max_warm_iterations=cfg.get("max_warm_iterations", MPCConfig.max_warm_iterations),
            )
            implementation = Implementation.parse(cfg.get("implementation", Implementation.PYTHON.value))
            ctl: Any = TractionMPC(own, vehicle, config)
            design = f"MPC: horizon {config.horizon}, sample {sample_time * 1e3:g} ms, " \
                     f"traction margin {config.traction_margin:g}, QP {config.qp_solver}" \
                     f"{', retry ' + config.cold_solver if config.cold_solver != config.qp_solver else ''} (at most " \
                     f"{config.max_qp_iterations} iterations), road {road.value}, {implementation.value}"
        else:
            cycle = CycleConfig(cfg.get("dump_fraction", 0.5), cfg.get("reapply_fraction", 0.9),
                                cfg.get("reapply_rate", 0.5), cfg.get("ramp_doubling", 0.1))
            ctl = SlipCycleController(scn.tire.tire_radius, scn.vehicle.mass, sample_time, cycle)
            design = f"slip cycle: dump to {cycle.dump_fraction:g} x r*mu_k*m*g, reapply at " \
                     f"{cycle.reapply_fraction:g} x the breakaway torque + {cycle.reapply_rate:g}/s doubling every " \
                     f"{cycle.ramp_doubling:g} s, road {road.value}"
    except ParameterError as exc:
        raise ScenarioError(f"controller.{exc.name}: {exc.value!r} {exc.rule}", scn.file,
                            f"controller.{exc.name}") from None
    sensors = Sensors(plant_tire, scn.vehicle, scn.inputs, spec, road)
    headroom = ctl.config.traction_margin if ctype == "mpc" else 1.0
    if ctype == "mpc" and implementation is Implementation.COMPILED:
        from .compiled import CompiledLoop, ControlStep

        try:
            compiled = CompiledLoop(ControlStep(observer, estimator, ctl, headroom), sensors)
        except TireModelError as exc:
            raise ScenarioError(f"controller.implementation = \"compiled\": {exc}", scn.file,
                                "controller.implementation") from None
        return compiled, compiled, sample_time, design
    loop = ClosedLoop(ctl, sensors, observer, estimator, headroom=headroom)
    return loop, ctl, sample_time, design


def build_step(scn: Scenario, name: str = "tiremodel_mpc") -> tuple[Any, str]:
    """The scenario's MPC control step as fused CasADi functions (:class:`mpc.compiled.ControlStep`) and its design.

    Raises
    ------
    ScenarioError
        The scenario has no MPC controller, or its ``[controller]`` cannot be compiled.
    """
    from .compiled import ControlStep

    if scn.controller_type != "mpc":
        raise ScenarioError(f"controller.type: the C export is of the MPC (type = \"mpc\"), not "
                            f"{scn.controller_type!r}", scn.file, "controller.type")
    python = replace(scn, controller={**scn.controller, "implementation": Implementation.PYTHON.value})
    loop, ctl, _, design = build_controller(python)
    design = design.rsplit(", ", 1)[0] + ", the step as C"  # not the Python implementation it was built from
    try:
        return ControlStep(loop.observer, loop.estimator, ctl, loop.headroom, name), design
    except TireModelError as exc:
        raise ScenarioError(str(exc), scn.file) from None


def summarize(ctype: str, controller: Any) -> dict[str, Any]:
    """The controller summary of scenario-format's ``RESULT.controller.json``."""
    times = np.array([r.solve_time_ms for r in controller.records]) if controller.records else np.zeros(1)
    iters = np.array([r.iterations for r in controller.records]) if controller.records else np.zeros(1)
    return {
        "type": ctype,
        "steps": len(controller.records),
        "failures": len(controller.failures),
        "solve_time_ms": {"median": float(np.median(times)), "p99": float(np.percentile(times, 99)),
                          "max": float(np.max(times))},
        # the solver's QP iterations per step, named apart from [controller] iterations (real-time iterations)
        "qp_iterations": {"median": float(np.median(iters)), "max": int(np.max(iters))},
        # samples whose QP was cut at max_qp_iterations (the shifted plan was applied)
        "capped": sum(bool(getattr(r, "capped", False)) for r in controller.records),
        "failure_log": [{"t": t, "status": s, "V_x": v, "Omega": w} for t, s, (v, w) in controller.failures[:20]],
    }


def simulate_closed_loop(scn: Scenario) -> tuple[SimulationResult, dict[str, Any] | None]:
    """Run the scenario's controller against the hybrid IDAS plant.

    Returns
    -------
    result : SimulationResult
        With ``road = "estimated"`` also the columns ``mu_s_est``, ``mu_k_est``.
    summary : dict or None
        ``{"type", "steps", "failures", "solve_time_ms": {...}, "qp_iterations": {...}, "road", ...}``
        (and ``"belief"`` at the end for the estimated road); None for
        ``type = "none"`` (the open-loop simulation).
    """
    if scn.controller_type == "none":
        from tiremodel.runner import simulate

        return simulate(scn), None
    loop, controller, sample_time, design = build_controller(scn)
    sim = build_simulator(scn)
    try:
        result = sim.run(scn.initial, scn.inputs, scn.stop_time, scn.output_step, controller=loop,
                         sample_time=sample_time)
    except TireModelError as err:
        # a failed run keeps what the controller did up to it: the belief columns and the summary
        partial = getattr(err, "partial_result", None)
        if partial is not None and not loop.known_road and loop.beliefs:
            _add_belief(partial, loop)
        err.controller_summary = _summary(scn, controller, loop, design, sample_time)  # type: ignore[attr-defined]
        raise
    if not loop.known_road and loop.beliefs:
        _add_belief(result, loop)
    return result, _summary(scn, controller, loop, design, sample_time)


def _summary(scn: Scenario, controller: Any, loop: Any, design: Any, sample_time: float) -> dict[str, Any]:
    """The controller summary: solve times and statuses, the design, what the controller knew of the road."""
    summary = summarize(scn.controller_type, controller)
    # the whole step of a sample (observer, estimator, controller), as a real controller would spend it: wall
    # clock, and the thread's CPU time (which a shared machine's other processes do not lengthen)
    for key, times in (("step_time_ms", loop.step_times), ("step_cpu_time_ms", loop.step_cpu_times)):
        steps = np.array(times) if times else np.zeros(1)
        summary[key] = {"median": float(np.median(steps)), "p99": float(np.percentile(steps, 99)),
                        "max": float(np.max(steps))}
    summary["design"] = design
    summary["sample_time_s"] = sample_time
    summary["road"] = Road.KNOWN.value if loop.known_road else Road.ESTIMATED.value
    summary["oracle_bound"] = loop.known_road  # control.md: a figure with the road handed over is the oracle's
    if not loop.known_road and loop.beliefs:
        last = loop.beliefs[-1][1]
        summary["belief"] = {"mu_s_est": last.mu_s, "mu_k_est": last.mu_k, "mu_s_lower": last.lo,
                             "mu_s_upper": last.hi, "breakaways": loop.breakaways}
    return summary


def _add_belief(result: SimulationResult, loop: Any) -> None:
    result.signals.update(belief_columns(loop.beliefs, result.t))
    result.columns = tuple(result.columns) + ("mu_s_est", "mu_k_est")
