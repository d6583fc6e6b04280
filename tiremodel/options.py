"""Option enums of the block, with the exact strings of the reference page.

Each enum's value is the option string as the reference page spells it. The
:meth:`_Option.parse` class method matches a user's string without regard to
case, and accepts a few short aliases (``"table"``, ``"traction"``).
"""

from __future__ import annotations

import enum
from typing import TypeVar

__all__ = [
    "SlipParameterization",
    "FrictionModel",
    "Interpolation",
    "Extrapolation",
    "RollingResistanceModel",
    "InitialTractionState",
    "Mode",
    "BrakeState",
]

_E = TypeVar("_E", bound="_Option")


class _Option(enum.Enum):
    """An option whose value is the reference page's string."""

    @classmethod
    def _aliases(cls) -> dict[str, str]:
        return {}

    @classmethod
    def parse(cls: type[_E], text: object, name: str = "") -> _E:
        """Return the member named by ``text``, case-insensitively.

        Parameters
        ----------
        text : str or member
            The option string of the reference page, an alias, or a member.
        name : str, optional
            The parameter's program usage name, for the error message.

        Raises
        ------
        ParameterError
            If ``text`` names no option; the message lists the allowed strings.
        """
        from .errors import ParameterError

        if isinstance(text, cls):
            return text
        if isinstance(text, str):
            key = " ".join(text.strip().lower().split())
            for member in cls:
                if member.value.lower() == key:
                    return member
            alias = cls._aliases().get(key)
            if alias is not None:
                return cls(alias)
        allowed = ", ".join(f'"{m.value}"' for m in cls)
        raise ParameterError(name or cls.__name__, text, f"must be one of {allowed}")


class SlipParameterization(_Option):
    """``slip_friction_parameterization``: how slip S is expressed."""

    RELATIVE = "Relative"
    ABSOLUTE = "Absolute"


class FrictionModel(_Option):
    """``friction_model``: where the kinetic (and static) coefficients come from."""

    FIXED = "Fixed kinetic friction coefficient"
    TABLE = "Table lookup kinetic friction coefficient"
    SIGNAL = "Physical signal friction coefficients"

    @classmethod
    def _aliases(cls) -> dict[str, str]:
        return {
            "fixed": cls.FIXED.value,
            "table": cls.TABLE.value,
            "table lookup": cls.TABLE.value,
            "signal": cls.SIGNAL.value,
            "physical signal": cls.SIGNAL.value,
        }


class Interpolation(_Option):
    """``friction_interpolation_type``: Linear, or Smooth (modified Akima, C1)."""

    LINEAR = "Linear"
    SMOOTH = "Smooth"


class Extrapolation(_Option):
    """``friction_extrapolation_type``: beyond the table's ends."""

    LINEAR = "Linear"
    NEAREST = "Nearest"
    ERROR = "Error"


class RollingResistanceModel(_Option):
    """``rolling_resistance_parameterization``."""

    CONSTANT = "Constant coefficient"
    SAE_J2452 = "Pressure and velocity dependent (SAE J2452)"

    @classmethod
    def _aliases(cls) -> dict[str, str]:
        return {
            "constant": cls.CONSTANT.value,
            "sae j2452": cls.SAE_J2452.value,
            "sae": cls.SAE_J2452.value,
            "j2452": cls.SAE_J2452.value,
        }


class InitialTractionState(_Option):
    """``initial_traction_state``: the mode at t = 0."""

    SLIPPING = "Tire is initially slipping"
    TRACTION = "Tire is initially in traction"

    @classmethod
    def _aliases(cls) -> dict[str, str]:
        return {"slipping": cls.SLIPPING.value, "slip": cls.SLIPPING.value, "traction": cls.TRACTION.value}


class Mode(enum.IntEnum):
    """Traction state of the tire as written to results (tire-model.md, section 6)."""

    SLIP_NEGATIVE = -1
    TRACTION = 0
    SLIP_POSITIVE = 1


class BrakeState(enum.IntEnum):
    """State of the quarter car's friction brake (tire-model.md, section 8).

    ``TURNING_FORWARD`` / ``TURNING_BACKWARD``: the wheel turns, and a brake
    demand applies its torque against that direction. ``LOCKED``: the brake
    holds the wheel at Omega = 0.
    """

    TURNING_BACKWARD = -1
    LOCKED = 0
    TURNING_FORWARD = 1
