"""mpc: control and optimisation on top of the tire's own CasADi functions.

- :mod:`mpc.smooth`: the smooth form of the friction law and the smooth quarter car;
- :mod:`mpc.traction`: the traction-control / ABS MPC, built once, solved many times;
- :mod:`mpc.measurement`: what a controller sees (sensors, noise, ``road``);
- :mod:`mpc.estimator`: the slip observer and the friction estimator (the belief, the probe);
- :mod:`mpc.baseline`: the classical baseline, a rule-based ABS / traction-control cycle;
- :mod:`mpc.linear`: linearisation to a python-control StateSpace and a PI design on it;
- :mod:`mpc.closed_loop`: a sampled controller against the hybrid IDAS plant.
"""

from .baseline import CycleConfig, SlipCycleController
from .estimator import Belief, EstimatorConfig, FrictionEstimator, SlipObserver
from .linear import OperatingPoint, PIDesign, design_pi, linearize
from .measurement import BeliefPrior, Measurement, MeasurementSpec, Road, Sensors
from .smooth import SmoothingWidths, SmoothQuarterCar
from .traction import MPCConfig, SolveRecord, TractionMPC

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
