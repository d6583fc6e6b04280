"""The typed scenario: what to simulate, control or optimise, in SI units.

A :class:`Scenario` is what the layers share: the tire's parameters, the plant,
the initial state, the inputs over time or distance and the run's settings,
typed and checked, plus the raw sections that the layers above read themselves
(``[controller]`` and ``[measurement]`` by :mod:`mpc.closed_loop`, ``[optimal_control]`` by
:mod:`mpc.braking`, ``[expect]`` by the scenario tests), each with
:func:`read_section`. Reading one from a TOML file (the scenario file format of
scenario-format.md) is the application layer's job: :mod:`scenarios.format`.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any

from .errors import ParameterError, ScenarioError, suggest
from .profiles import Basis, Profile
from .units import Kind, to_si

if TYPE_CHECKING:  # the engine's modules load CasADi: a scenario is read and checked without them
    from .hybrid import InitialState
    from .parameters import TireParameters
    from .plants import VehicleParameters

__all__ = ["Scenario", "read_section", "suggest"]


@dataclass(frozen=True)
class Scenario:
    """A scenario, typed, in SI units.

    Attributes
    ----------
    file : str
        Where it was read from (for messages).
    name : str
    tire : TireParameters
    vehicle : VehicleParameters or None
        The quarter car; None on the test rig.
    initial : InitialState
    inputs : dict of str to Profile
        ``"T"`` torque demand [N*m], ``"N"`` normal force [N], and ``"mu_s"``,
        ``"mu_k"`` (physical-signal friction), over time or distance; on the
        rig also ``"V_x"`` [m/s] and ``"Omega"`` [rad/s].
    stop_time, output_step : float
        [s].
    stop_when_stopped : bool
        ``stop_when = "stopped"``.
    reltol : float
        Relative tolerance of IDAS.
    controller : dict
        The raw ``[controller]`` section (empty: open loop).
    measurement : dict
        The raw ``[measurement]`` section (control.md; read by the controller's sensors, mpc.measurement).
    optimal_control : dict
        The raw ``[optimal_control]`` section (empty when absent).
    expect : dict
        The raw ``[expect]`` section.
    data : dict
        The whole file as read (for overrides by sweeps).
    """

    file: str
    name: str
    tire: TireParameters
    vehicle: VehicleParameters | None
    initial: InitialState
    inputs: dict[str, Profile]
    stop_time: float
    output_step: float
    stop_when_stopped: bool = False
    reltol: float = 1e-9
    controller: dict[str, Any] = field(default_factory=dict)
    measurement: dict[str, Any] = field(default_factory=dict)
    optimal_control: dict[str, Any] = field(default_factory=dict)
    expect: dict[str, Any] = field(default_factory=dict)
    data: dict[str, Any] = field(default_factory=dict)
    warnings: tuple[str, ...] = ()

    @property
    def is_rig(self) -> bool:
        """True for a test-rig scenario (V_x and Omega prescribed)."""
        return self.vehicle is None

    @property
    def controller_type(self) -> str:
        """``"none"``, ``"pi"`` or ``"mpc"``."""
        return str(self.controller.get("type", "none")).lower()

    @property
    def distance_profiles(self) -> dict[str, Profile]:
        """The inputs given over distance travelled (they enter the plant's equations)."""
        return {k: p for k, p in self.inputs.items() if p.basis is Basis.DISTANCE}


def read_section(section: Mapping[str, Any], name: str, kinds: Mapping[str, Kind | type], file: str,
                 qualifier: str = "") -> dict[str, Any]:
    """Check a section whose keys each have a kind: a unit kind (converted to SI), ``str`` or ``int``.

    Used by the sections that their readers define (``[controller]``, ``[optimal_control]``).

    Raises
    ------
    ScenarioError
        Naming ``name.KEY``: an unknown key (``qualifier`` says for what), a
        value of the wrong type or unit.
    """
    out: dict[str, Any] = {}
    for key, raw in section.items():
        dotted = f"{name}.{key}"
        kind = kinds.get(key)
        if kind is None:
            raise ScenarioError(f"{dotted}: unknown key{qualifier}" + suggest(key, kinds), file, dotted)
        if kind is str or kind is int:
            if isinstance(raw, bool) or not isinstance(raw, kind):
                noun = "a string" if kind is str else "a whole number"
                raise ScenarioError(f"{dotted}: {raw!r} must be {noun}", file, dotted)
            out[key] = raw
        else:
            try:
                out[key] = to_si(raw, kind, dotted)  # type: ignore[arg-type]
            except ParameterError as exc:
                raise ScenarioError(f"{dotted}: {raw!r} {exc.rule}", file, dotted) from None
    return out
