"""tiremodel: the Tire (Friction Parameterized) block on CasADi, simulated with IDAS.

The public API, in the order the data flows: parameters (:class:`TireParameters`),
the tire's symbolic functions (:class:`Tire`), a plant (:class:`QuarterCar`,
:class:`TestRig`), the hybrid simulator (:class:`HybridSimulator`) and its
:class:`SimulationResult`.

Importing the package is cheap: each name is imported from its module on
first use (PEP 562), so that ``tiremodel.errors`` loads without CasADi and
pint, and a command line that only reports bad input answers at once.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

from .lazy import lazy_exports

if TYPE_CHECKING:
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

_EXPORTS: dict[str, str] = {
    "ExtrapolationError": "errors",
    "InconsistentStateError": "errors",
    "ParameterError": "errors",
    "ScenarioError": "errors",
    "SolverError": "errors",
    "TireModelError": "errors",
    "HybridSimulator": "hybrid",
    "InitialState": "hybrid",
    "SolverOptions": "hybrid",
    "Extrapolation": "options",
    "FrictionModel": "options",
    "InitialTractionState": "options",
    "Interpolation": "options",
    "Mode": "options",
    "RollingResistanceModel": "options",
    "SlipParameterization": "options",
    "IgnoredParameterWarning": "parameters",
    "TireParameters": "parameters",
    "GRAVITY": "plants",
    "QuarterCar": "plants",
    "TestRig": "plants",
    "VehicleParameters": "plants",
    "Basis": "profiles",
    "Profile": "profiles",
    "ProfileInterpolation": "profiles",
    "Event": "results",
    "SimulationResult": "results",
    "Tire": "tire",
}
"""Each public name and the module it lives in."""


__getattr__, __dir__ = lazy_exports(__name__, globals(), _EXPORTS)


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
