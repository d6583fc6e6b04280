"""mpc: control and optimisation on top of the tire's own CasADi functions.

- :mod:`mpc.smooth`: the smooth form of the friction law and the smooth quarter car;
- :mod:`mpc.traction`: the traction-control / ABS MPC, built once, solved many times;
- :mod:`mpc.linear`: linearisation to a python-control StateSpace and the PI baseline;
- :mod:`mpc.closed_loop`: a sampled controller against the hybrid IDAS plant.
"""

from .linear import OperatingPoint, PIDesign, PISlipController, design_pi, linearize
from .smooth import SmoothingWidths, SmoothQuarterCar
from .traction import MPCConfig, SolveRecord, TractionMPC

__all__ = [
    "MPCConfig",
    "OperatingPoint",
    "PIDesign",
    "PISlipController",
    "SmoothQuarterCar",
    "SmoothingWidths",
    "SolveRecord",
    "TractionMPC",
    "design_pi",
    "linearize",
]
