"""tiremodel: the Tire (Friction Parameterized) block on CasADi, simulated with IDAS.

The public API, in the order the data flows: parameters (:class:`TireParameters`),
the tire's symbolic functions (:class:`Tire`), a plant (:class:`QuarterCar`,
:class:`TestRig`), the hybrid simulator (:class:`HybridSimulator`) and its
:class:`SimulationResult`.
"""

from .errors import (
    ExtrapolationError,
    InconsistentStateError,
    ParameterError,
    ScenarioError,
    SolverError,
    TireModelError,
)
from .hybrid import HybridSimulator, InitialState, SolverOptions
from .options import (
    Extrapolation,
    FrictionModel,
    InitialTractionState,
    Interpolation,
    Mode,
    RollingResistanceModel,
    SlipParameterization,
)
from .parameters import IgnoredParameterWarning, TireParameters
from .plants import GRAVITY, QuarterCar, TestRig, VehicleParameters
from .profiles import Basis, Profile, ProfileInterpolation
from .results import Event, SimulationResult
from .tire import Tire

__version__ = "0.1.0"

__all__ = [
    "Basis",
    "Event",
    "Extrapolation",
    "ExtrapolationError",
    "FrictionModel",
    "GRAVITY",
    "HybridSimulator",
    "IgnoredParameterWarning",
    "InconsistentStateError",
    "InitialState",
    "InitialTractionState",
    "Interpolation",
    "Mode",
    "ParameterError",
    "Profile",
    "ProfileInterpolation",
    "QuarterCar",
    "RollingResistanceModel",
    "ScenarioError",
    "SimulationResult",
    "SlipParameterization",
    "SolverError",
    "SolverOptions",
    "TestRig",
    "Tire",
    "TireModelError",
    "TireParameters",
    "VehicleParameters",
]
