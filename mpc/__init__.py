"""mpc: control and optimisation on top of the tire's own CasADi functions.

- :mod:`mpc.smooth`: the smooth form of the friction law and the smooth quarter car;
- :mod:`mpc.traction`: the traction-control / ABS MPC, built once, solved many times;
- :mod:`mpc.measurement`: what a controller sees (sensors, noise, ``road``);
- :mod:`mpc.estimator`: the slip observer and the friction estimator (the belief, the probe);
- :mod:`mpc.baseline`: the classical baseline, a rule-based ABS / traction-control cycle;
- :mod:`mpc.linear`: linearisation to a python-control StateSpace and a PI design on it;
- :mod:`mpc.closed_loop`: a sampled controller against the hybrid IDAS plant;
- :mod:`mpc.compiled`: the whole control step generated to C, compiled, exported;
- :mod:`mpc.sections`: the scenario sections the controllers read (keys, units, rules; no engine).
"""


from tiremodel.lazy import lazy_exports

_EXPORTS = {
    "CycleConfig": "baseline", "SlipCycleController": "baseline",
    "Belief": "estimator", "EstimatorConfig": "estimator", "FrictionEstimator": "estimator",
    "SlipObserver": "estimator",
    "OperatingPoint": "linear", "PIDesign": "linear", "design_pi": "linear", "linearize": "linear",
    "BeliefPrior": "sections", "MeasurementSpec": "sections", "Road": "sections",
    "Measurement": "measurement", "Sensors": "measurement",
    "SmoothingWidths": "smooth", "SmoothQuarterCar": "smooth",
    "MPCConfig": "traction", "SolveRecord": "traction", "TractionMPC": "traction",
}
"""Each public name and its module: a module loads when one of its names is first used (``import mpc`` stays
cheap, so that the command line checks a scenario before the controllers load)."""


__getattr__, __dir__ = lazy_exports(__name__, globals(), _EXPORTS)


__all__ = [
    "Belief",
    "BeliefPrior",
    "CycleConfig",
    "EstimatorConfig",
    "FrictionEstimator",
    "MPCConfig",
    "Measurement",
    "MeasurementSpec",
    "OperatingPoint",
    "PIDesign",
    "Road",
    "Sensors",
    "SlipCycleController",
    "SlipObserver",
    "SmoothQuarterCar",
    "SmoothingWidths",
    "SolveRecord",
    "TractionMPC",
    "design_pi",
    "linearize",
]
