"""The block's parameters: :class:`TireParameters`, validated, in SI.

One field per parameter of the Tire (Friction Parameterized) block, under its
program usage name, with the defaults, units and rules of tire-model.md,
section 1. Each field declares once its kind, its rule and the options under
which the block uses it; the conversion, the validation and the report of
ignored parameters all read that declaration.
"""

from __future__ import annotations

import dataclasses
import difflib
import warnings
from collections.abc import Callable, Iterable, Mapping
from dataclasses import dataclass, field, fields
from typing import Any, NoReturn

from .errors import ParameterError
from .options import (
    Extrapolation,
    FrictionModel,
    InitialTractionState,
    Interpolation,
    RollingResistanceModel,
    SlipParameterization,
)
from .units import Kind, to_si, vector_to_si

__all__ = ["TireParameters", "IgnoredParameterWarning"]

# A dependency: every (field, values) pair must hold for the block to use a parameter.
_Condition = tuple[tuple[str, tuple[Any, ...]], ...]

_FIXED: _Condition = (("friction_model", (FrictionModel.FIXED,)),)
_TABLE: _Condition = (("friction_model", (FrictionModel.TABLE,)),)
_FIXED_OR_TABLE: _Condition = (("friction_model", (FrictionModel.FIXED, FrictionModel.TABLE)),)
_COMPLIANCE: _Condition = (("enable_compliance", (True,)),)
_INERTIA: _Condition = (("enable_inertia", (True,)),)
_RESISTANCE: _Condition = (("enable_resistance", (True,)),)
_RESISTANCE_MODEL = "rolling_resistance_parameterization"
_CONSTANT: _Condition = _RESISTANCE + ((_RESISTANCE_MODEL, (RollingResistanceModel.CONSTANT,)),)
_SAE: _Condition = _RESISTANCE + ((_RESISTANCE_MODEL, (RollingResistanceModel.SAE_J2452,)),)


def _quantity(
    default: float | None,
    kind: Kind | None,
    *,
    positive: bool = False,
    used_when: _Condition = (),
) -> Any:
    """A physical value; ``kind`` None means the kind depends on the options."""
    return field(default=default, metadata={"kind": kind, "positive": positive, "used_when": used_when})


def _vector(default: tuple[float, ...], kind: Kind | None, *, positive: bool = False) -> Any:
    """A list of physical values, used only by the table lookup."""
    return field(
        default=default,
        metadata={"kind": kind, "vector": True, "positive": positive, "used_when": _TABLE},
    )


def _option(default: Any, *, used_when: _Condition = ()) -> Any:
    """An option of the block: a member of an enum of tiremodel.options."""
    return field(default=default, metadata={"option": type(default), "used_when": used_when})


def _flag(*, used_when: _Condition = ()) -> Any:
    """A check box of the block, off by default."""
    return field(default=False, metadata={"flag": True, "used_when": used_when})


def _spell(value: Any) -> str:
    """A value as a user writes it: ``true``, ``"Table lookup ..."``."""
    if isinstance(value, bool):
        return "true" if value else "false"
    return f'"{value.value}"'


def _reason(condition: _Condition) -> str:
    """``only used when enable_compliance is true``."""
    parts = (f"{name} is {' or '.join(map(_spell, values))}" for name, values in condition)
    return "only used when " + " and ".join(parts)


class IgnoredParameterWarning(UserWarning):
    """A parameter was set that the chosen options do not use.

    Parameters
    ----------
    name : str
        Program usage name of the parameter.
    reason : str
        When the block uses it (``"only used when enable_compliance is true"``).
    """

    def __init__(self, name: str, reason: str) -> None:
        super().__init__(name, reason)  # the args rebuild it, so it pickles
        self.name = name
        self.reason = reason

    def __str__(self) -> str:
        return f"{self.name} is ignored: {self.reason}"


@dataclass(frozen=True, slots=True)
class TireParameters:
    """Parameters of the Tire (Friction Parameterized) block, in SI units.

    Every field holds a float in SI (or a tuple of them, an option enum or a
    bool) once built. The constructor accepts the same values that
    :meth:`from_mapping` does: a number (taken as SI), a string with a unit
    (``"13 in"``), an option string or member; it converts and validates them,
    raising :class:`~tiremodel.errors.ParameterError` on the first rule broken.

    Parameters
    ----------
    tire_radius : float
        Rolling radius r [m], > 0. Default 0.3 m.
    slip_friction_parameterization : SlipParameterization
        Slip S as Relative [-] or Absolute [rad/s]. Default Relative.
    friction_model : FrictionModel
        Fixed, table lookup or physical signal (port M). Default fixed.
    static_friction_coefficient : float
        mu_s [-]; > kinetic_friction_coefficient (fixed model) or > the
        largest element of kinetic_friction_coefficient_vector (table model).
        Default 0.9. Not used with the physical-signal model.
    kinetic_friction_coefficient : float
        mu_k [-], > 0. Default 0.7. Fixed model only.
    slip_vector : tuple of float
        Table breakpoints of S: [rad/s] when Absolute, [-] when Relative;
        strictly increasing, >= 2 points, as many as the coefficients. Default
        (0, 0.02, 0.06, 0.15, 0.6, 1.0). Table model only.
    kinetic_friction_coefficient_vector : tuple of float
        mu_k [-] at each breakpoint, every element > 0. Default
        (0.89, 0.88, 0.8, 0.75, 0.7, 0.7). Table model only.
    friction_interpolation_type : Interpolation
        Linear or Smooth (modified Akima). Default Linear. Table model only.
    friction_extrapolation_type : Extrapolation
        Linear, Nearest or Error. Default Linear. Table model only.
    enable_compliance : bool
        Carcass spring-damper between axle and tread. Default False.
    enable_inertia : bool
        Tread-ring inertia; requires enable_compliance. Default False.
    k_longitudinal : float
        Carcass stiffness k [N/m], > 0. Default 1e6 N/m. With compliance only.
    C_longitudinal : float
        Carcass damping c [N*s/m], > 0. Default 1000 N*s/m. With compliance only.
    I_tire : float
        Tread-ring inertia [kg*m^2], > 0. Default 1 kg*m^2. With inertia only.
    w_start : float or None
        Omega_t(0) [rad/s]. Default None: not set, the tread ring starts at
        Omega(0) (tire-model.md, section 3). With inertia only.
    enable_resistance : bool
        Rolling resistance at the hub. Default False.
    rolling_resistance_parameterization : RollingResistanceModel
        Constant coefficient or SAE J2452. Default constant. With resistance only.
    const_rolling_resistance_coefficient : float
        C_rr [-], > 0. Default 0.015. Constant model only.
    v_threshold : float
        Rolling-resistance velocity threshold [m/s], > 0. Default 0.001 m/s.
        With resistance only.
    p_tire : float
        Inflation pressure p [Pa], > 0. Default 250000 Pa. SAE J2452 only.
    alpha : float
        Pressure exponent [-]. Default -0.003. SAE J2452 only.
    beta : float
        Normal-force exponent [-]. Default 0.97. SAE J2452 only.
    coefficient_a : float
        A [-], > 0. Default 0.0084. SAE J2452 only.
    coefficient_b : float
        B [s/m], > 0. Default 0.00062 s/m. SAE J2452 only.
    coefficient_c : float
        C [(s/m)^2], > 0. Default 0.00016 (s/m)^2. SAE J2452 only.
    v_traction_threshold : float
        Traction velocity tolerance [m/s], > 0. Default 0.01 m/s.
    F_vertical_threshold : float
        Engagement threshold of the normal force [N], > 0. Default 10 N.
    initial_traction_state : InitialTractionState
        Mode at t = 0. Default slipping.

    Raises
    ------
    ParameterError
        A value of the wrong type or unit, or a broken rule; the message names
        the parameter, the value as given and the rule.

    Examples
    --------
    >>> p = TireParameters(tire_radius="13 in", p_tire="32 psi")
    >>> p.tire_radius, round(p.p_tire)
    (0.3302, 220632)
    >>> TireParameters(tire_radius=-1)
    Traceback (most recent call last):
    ...
    tiremodel.errors.ParameterError: tire_radius = -1: must be > 0
    """

    tire_radius: float = _quantity(0.3, Kind.LENGTH, positive=True)
    slip_friction_parameterization: SlipParameterization = _option(SlipParameterization.RELATIVE)
    friction_model: FrictionModel = _option(FrictionModel.FIXED)
    static_friction_coefficient: float = _quantity(0.9, Kind.DIMENSIONLESS, used_when=_FIXED_OR_TABLE)
    kinetic_friction_coefficient: float = _quantity(0.7, Kind.DIMENSIONLESS, positive=True, used_when=_FIXED)
    slip_vector: tuple[float, ...] = _vector((0.0, 0.02, 0.06, 0.15, 0.6, 1.0), None)
    kinetic_friction_coefficient_vector: tuple[float, ...] = _vector(
        (0.89, 0.88, 0.8, 0.75, 0.7, 0.7), Kind.DIMENSIONLESS, positive=True
    )
    friction_interpolation_type: Interpolation = _option(Interpolation.LINEAR, used_when=_TABLE)
    friction_extrapolation_type: Extrapolation = _option(Extrapolation.LINEAR, used_when=_TABLE)
    enable_compliance: bool = _flag()
    enable_inertia: bool = _flag(used_when=_COMPLIANCE)
    k_longitudinal: float = _quantity(1e6, Kind.STIFFNESS, positive=True, used_when=_COMPLIANCE)
    C_longitudinal: float = _quantity(1000.0, Kind.DAMPING, positive=True, used_when=_COMPLIANCE)
    I_tire: float = _quantity(1.0, Kind.INERTIA, positive=True, used_when=_INERTIA)
    w_start: float | None = _quantity(None, Kind.ANGULAR_VELOCITY, used_when=_INERTIA)
    enable_resistance: bool = _flag()
    rolling_resistance_parameterization: RollingResistanceModel = _option(
        RollingResistanceModel.CONSTANT, used_when=_RESISTANCE
    )
    const_rolling_resistance_coefficient: float = _quantity(
        0.015, Kind.DIMENSIONLESS, positive=True, used_when=_CONSTANT
    )
    v_threshold: float = _quantity(0.001, Kind.VELOCITY, positive=True, used_when=_RESISTANCE)
    p_tire: float = _quantity(250000.0, Kind.PRESSURE, positive=True, used_when=_SAE)
    alpha: float = _quantity(-0.003, Kind.DIMENSIONLESS, used_when=_SAE)
    beta: float = _quantity(0.97, Kind.DIMENSIONLESS, used_when=_SAE)
    coefficient_a: float = _quantity(0.0084, Kind.DIMENSIONLESS, positive=True, used_when=_SAE)
    coefficient_b: float = _quantity(0.00062, Kind.INVERSE_VELOCITY, positive=True, used_when=_SAE)
    coefficient_c: float = _quantity(0.00016, Kind.INVERSE_VELOCITY_SQUARED, positive=True, used_when=_SAE)
    v_traction_threshold: float = _quantity(0.01, Kind.VELOCITY, positive=True)
    F_vertical_threshold: float = _quantity(10.0, Kind.FORCE, positive=True)
    initial_traction_state: InitialTractionState = _option(InitialTractionState.SLIPPING)

    def __post_init__(self) -> None:
        given = {f.name: getattr(self, f.name) for f in fields(self)}
        # Fields convert in declaration order: slip_friction_parameterization,
        # which sets the kind of slip_vector, comes before it.
        for f in fields(self):
            object.__setattr__(self, f.name, self._convert(f, given[f.name]))
        self._check(given)

    def _convert(self, f: dataclasses.Field[Any], value: Any) -> Any:
        """One field's value as given, converted to its stored type."""
        meta = f.metadata
        if "option" in meta:
            return meta["option"].parse(value, f.name)
        if "flag" in meta:
            if not isinstance(value, bool):
                raise ParameterError(f.name, value, "must be a boolean (true or false)")
            return value
        kind = meta["kind"] or self.slip_kind
        if meta.get("vector"):
            return vector_to_si(value, kind, f.name)
        if value is None and f.default is None:
            return None
        return to_si(value, kind, f.name)

    @property
    def slip_kind(self) -> Kind:
        """The kind of the slip S: an angular velocity when Absolute, a pure number when Relative (a bound on |S|
        is in it too)."""
        if self.slip_friction_parameterization is SlipParameterization.ABSOLUTE:
            return Kind.ANGULAR_VELOCITY
        return Kind.DIMENSIONLESS

    def _check(self, given: Mapping[str, Any]) -> None:
        """Raise ParameterError on the first rule of tire-model.md, section 1, that is broken."""

        def fail(name: str, rule: str) -> NoReturn:
            raise ParameterError(name, given[name], rule)

        for f in fields(self):
            if not f.metadata.get("positive"):
                continue
            value = getattr(self, f.name)
            if not f.metadata.get("vector"):
                if not value > 0:
                    fail(f.name, "must be > 0")
                continue
            for index, element in enumerate(value):
                if not element > 0:
                    fail(f.name, f"every element must be > 0 (element {index} is {element:g})")

        if self.uses_table:
            self._check_table(fail)
        # The static limit must exceed the kinetic coefficient the model uses;
        # with the physical-signal model both come from port M.
        if self.friction_model is FrictionModel.FIXED and not (
                self.static_friction_coefficient > self.kinetic_friction_coefficient):
            fail("static_friction_coefficient", f"must be > kinetic_friction_coefficient "
                                                f"({self.kinetic_friction_coefficient:g})")

        if self.enable_inertia and not self.enable_compliance:
            fail(
                "enable_inertia",
                "requires enable_compliance = true (the tread ring sits behind the carcass spring)",
            )

    def _check_table(self, fail: Callable[[str, str], NoReturn]) -> None:
        """The table's rules, checked only when the table is used: a table beside another friction model is
        reported as ignored, and its vectors are not held against each other."""
        slips, coefficients = self.slip_vector, self.kinetic_friction_coefficient_vector
        if len(slips) < 2:
            fail("slip_vector", f"must have at least 2 points, has {len(slips)}")
        for index in range(1, len(slips)):
            if not slips[index] > slips[index - 1]:
                fail(
                    "slip_vector",
                    f"must be strictly increasing (element {index} = {slips[index]:.10g} "
                    f"is not above element {index - 1} = {slips[index - 1]:.10g})",
                )
        if len(coefficients) != len(slips):
            fail(
                "kinetic_friction_coefficient_vector",
                f"must have as many elements as slip_vector ({len(slips)}), has {len(coefficients)}",
            )

        if not self.static_friction_coefficient > max(coefficients):
            fail("static_friction_coefficient", f"must be > the largest element of "
                                                f"kinetic_friction_coefficient_vector ({max(coefficients):g})")

    @classmethod
    def from_mapping(cls, mapping: Mapping[str, Any], *, warn: bool = True) -> TireParameters:
        """Build the parameters from a table as read from TOML.

        Parameters
        ----------
        mapping : Mapping
            Program usage names to values: numbers (SI), strings with units
            (``"32 psi"``), option strings (case-insensitive, with the aliases
            of tiremodel.options), booleans, lists (or a string
            ``"[0, 0.02] rad/s"``). ``slip_vector`` is an angular velocity when
            ``slip_friction_parameterization`` is Absolute, a pure number when
            Relative. A name left out keeps its default.
        warn : bool, optional
            Warn with :class:`IgnoredParameterWarning` for each parameter set
            that the chosen options do not use. Default True.

        Returns
        -------
        TireParameters

        Raises
        ------
        ParameterError
            An unknown name (with the closest known name, if any), a value of
            the wrong type or unit, or a broken rule.

        Examples
        --------
        >>> p = TireParameters.from_mapping({"friction_model": "table", "slip_vector": "[0, 0.5, 1]",
        ...                                  "kinetic_friction_coefficient_vector": [0.8, 0.7, 0.6]})
        >>> p.slip_range
        (0.0, 1.0)
        """
        if not isinstance(mapping, Mapping):
            raise ParameterError("tire", mapping, "must be a table of parameters by program usage name")
        names = {f.name.lower(): f.name for f in fields(cls)}  # suggest regardless of case
        for key, value in mapping.items():
            if key not in names.values():
                close = difflib.get_close_matches(str(key).lower(), names, n=1)
                hint = f'; did you mean "{names[close[0]]}"?' if close else " (see tire-model.md, section 1)"
                raise ParameterError(str(key), value, "is not a parameter of the tire" + hint)
        params = cls(**mapping)
        if warn:
            for name, reason in params.ignored_parameters(mapping):
                warnings.warn(IgnoredParameterWarning(name, reason), stacklevel=2)
        return params

    def ignored_parameters(self, given_names: Iterable[str]) -> list[tuple[str, str]]:
        """The parameters among ``given_names`` that the chosen options do not use.

        Parameters
        ----------
        given_names : iterable of str
            Names the user set; names of no parameter are skipped.

        Returns
        -------
        list of (str, str)
            ``(name, reason)`` in the order given, for instance
            ``("k_longitudinal", "only used when enable_compliance is true")``.
        """
        conditions = {f.name: f.metadata["used_when"] for f in fields(self)}
        ignored = []
        for name in dict.fromkeys(given_names):
            condition = conditions.get(name, ())
            if not all(getattr(self, other) in values for other, values in condition):
                ignored.append((name, _reason(condition)))
        return ignored

    @property
    def uses_table(self) -> bool:
        """True when the kinetic coefficient comes from the table lookup."""
        return self.friction_model is FrictionModel.TABLE

    @property
    def uses_signal(self) -> bool:
        """True when mu_s and mu_k come from port M (physical signal)."""
        return self.friction_model is FrictionModel.SIGNAL

    @property
    def table_is_symmetric(self) -> bool:
        """True when every slip breakpoint is >= 0: the table is evaluated at |S|."""
        return all(s >= 0 for s in self.slip_vector)

    @property
    def slip_range(self) -> tuple[float, float]:
        """First and last slip breakpoint, in the unit of S ([-] or [rad/s])."""
        return self.slip_vector[0], self.slip_vector[-1]
