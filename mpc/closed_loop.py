"""A sampled controller against the hybrid IDAS plant: the truth every controller is judged by.

``simulate_closed_loop(scenario)`` reads the scenario's ``[controller]``
section, builds the controller once, and runs the hybrid simulator with the
controller's torque held between samples (zero-order hold); the guards are
checked at every sample. It returns the simulation result and the
controller's summary (``RESULT.controller.json``).
"""

from __future__ import annotations

from collections.abc import Callable, Mapping
from typing import Any

import numpy as np

from tiremodel import Tire
from tiremodel.errors import ParameterError, ScenarioError
from tiremodel.profiles import Basis
from tiremodel.results import SimulationResult
from tiremodel.runner import build_simulator, quiet_casadi
from tiremodel.scenario import Scenario, read_section
from tiremodel.units import Kind

from .linear import OperatingPoint, PISlipController, design_pi, linearize
from .smooth import SmoothingWidths, SmoothQuarterCar
from .traction import MPCConfig, TractionMPC

__all__ = ["CONTROLLER_KEYS", "build_controller", "simulate_closed_loop", "summarize"]

CONTROLLER_KEYS: dict[str, dict[str, Kind | type]] = {
    "mpc": {
        "type": str, "sample_time": Kind.TIME, "horizon": int, "weight_tracking": Kind.DIMENSIONLESS,
        "weight_rate": Kind.DIMENSIONLESS, "weight_slip": Kind.DIMENSIONLESS,
        "traction_margin": Kind.DIMENSIONLESS, "torque_rate_limit": Kind.TORQUE_RATE,
        "smoothing_rise": Kind.VELOCITY, "smoothing_decay": Kind.VELOCITY, "qp_solver": str, "iterations": int,
        "max_solve_time": Kind.TIME,
    },
    "pi": {
        "type": str, "sample_time": Kind.TIME, "crossover": Kind.FREQUENCY, "target_slip": Kind.VELOCITY,
        "smoothing_rise": Kind.VELOCITY, "smoothing_decay": Kind.VELOCITY,
    },
}
"""The keys each controller type takes in ``[controller]``, with the kind of their values."""


def build_controller(scn: Scenario) -> tuple[Callable[..., float], float, str]:
    """The scenario's controller, its sample time [s] and a line describing its design.

    Raises
    ------
    ScenarioError
        A key of ``[controller]`` is unknown or has the wrong unit or rule.
    """
    ctype = scn.controller_type
    if scn.vehicle is None:
        raise ScenarioError("controller.type: a controller needs the quarter car, not the test rig", scn.file)
    cfg = read_section(scn.controller, "controller", CONTROLLER_KEYS[ctype], scn.file, f" for type = \"{ctype}\"")
    tire = Tire(scn.tire)
    sample_time = cfg.get("sample_time", 0.01)
    try:
        widths = SmoothingWidths.for_tire(scn.tire, cfg.get("smoothing_rise"), cfg.get("smoothing_decay"))
        if ctype == "mpc":
            config = MPCConfig(
                horizon=cfg.get("horizon", 20), sample_time=sample_time,
                weight_tracking=cfg.get("weight_tracking", 1.0), weight_rate=cfg.get("weight_rate", 0.01),
                weight_slip=cfg.get("weight_slip", 1.0), traction_margin=cfg.get("traction_margin", 0.99),
                torque_rate_limit=cfg.get("torque_rate_limit"), widths=widths,
                qp_solver=cfg.get("qp_solver", "qrqp"), iterations=cfg.get("iterations", 1),
                max_solve_time=cfg.get("max_solve_time"),
            )
            ctl = TractionMPC(tire, scn.vehicle, config)
            return ctl, sample_time, f"MPC: horizon {config.horizon}, sample {sample_time * 1e3:g} ms, " \
                                     f"traction margin {config.traction_margin:g}, QP {config.qp_solver}"
        model = SmoothQuarterCar(tire, scn.vehicle, widths)
        N0 = float(scn.inputs["N"].value(0.0)) if scn.inputs["N"].basis is Basis.TIME else \
            scn.vehicle.default_normal_force
        M0 = (_value(scn, "mu_s", 0.0, 0.0), _value(scn, "mu_k", 0.0, 0.0))
        target = cfg.get("target_slip", 0.5 * scn.tire.v_traction_threshold)
        plant = linearize(model, OperatingPoint(max(scn.initial.speed, 1.0), widths.rise, N0, M0))
        design = design_pi(plant, sample_time, cfg.get("crossover", 5.0))
        return PISlipController(design, target, scn.tire.tire_radius), sample_time, design.summary()
    except ParameterError as exc:
        raise ScenarioError(f"controller.{exc.name}: {exc.value!r} {exc.rule}", scn.file,
                            f"controller.{exc.name}") from None


def _value(scn: Scenario, channel: str, t: float, x: float) -> float:
    prof = scn.inputs.get(channel)
    if prof is None:
        return 0.0
    return float(prof.value(x if prof.basis is Basis.DISTANCE else t))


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
        "iterations": {"median": float(np.median(iters)), "max": int(np.max(iters))},
        "failure_log": [{"t": t, "status": s, "V_x": v, "Omega": w} for t, s, (v, w) in controller.failures[:20]],
    }


def simulate_closed_loop(scn: Scenario) -> tuple[SimulationResult, dict[str, Any] | None]:
    """Run the scenario's controller against the hybrid IDAS plant.

    Returns
    -------
    result : SimulationResult
    summary : dict or None
        ``{"type", "steps", "failures", "solve_time_ms": {...}, "iterations": {...}, ...}``;
        None for ``type = "none"`` (the open-loop simulation).
    """
    if scn.controller_type == "none":
        from tiremodel.runner import simulate

        return simulate(scn), None
    controller, sample_time, design = build_controller(scn)
    demand = scn.inputs["T"]

    def law(t: float, meas: Mapping[str, float]) -> float:
        x = meas["x"]
        return controller(
            t, V_x=meas["V_x"], Omega=meas["Omega"], demand=float(demand.value(t)),
            N=_value(scn, "N", t, x), M=(_value(scn, "mu_s", t, x), _value(scn, "mu_k", t, x)),
        )

    sim = build_simulator(scn)
    with quiet_casadi():
        result = sim.run(scn.initial, scn.inputs, scn.stop_time, scn.output_step, controller=law,
                         sample_time=sample_time)
    summary = summarize(scn.controller_type, controller)
    summary["design"] = design
    summary["sample_time_s"] = sample_time
    return result, summary
