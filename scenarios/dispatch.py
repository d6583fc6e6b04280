"""The one dispatch of a scenario: open-loop simulation, closed loop, or optimal control played on the truth.

Every command (``simulate``, ``optimize``, ``run``, ``sweep``, ``study``) and
the pytest plugin run a scenario through :func:`run_scenario`; nothing else
chooses between the simulator, the controllers and the optimiser.

- ``[optimal_control]`` (unless ``simulate`` asks for the ``[input]`` torque):
  :class:`mpc.braking.BrakingProblem` solves the plan on the smooth model, and
  the plan is played open loop on the hybrid IDAS plant
  (:meth:`~mpc.braking.BrakingProblem.replay`). The outcome's ``result`` is
  that hybrid replay (``[expect]`` is judged on it), ``plan`` the optimal
  trajectory, and the summary has the plan's figures and a ``"hybrid"`` block
  with the replay's.
- ``[controller] type = "mpc"`` or ``"pi"``: :func:`mpc.closed_loop.simulate_closed_loop`,
  the sampled controller against the hybrid plant, with its summary.
- otherwise: :func:`tiremodel.runner.simulate`, open loop.

The layers below are imported when a scenario needs them, so that the command
line starts fast.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass
from enum import Enum
from typing import TYPE_CHECKING, Any

from tiremodel.errors import ScenarioError
from tiremodel.scenario import Scenario, read_section

from .expect import measure, parse_expectations

if TYPE_CHECKING:
    from tiremodel.results import SimulationResult

__all__ = ["OPEN_LOOP_KEYS", "ORACLE_LABEL", "RunKind", "Outcome", "controller_keys", "kind_of", "run_scenario",
           "validate"]

ORACLE_LABEL = "oracle bound: the road handed to the controller"
"""What every line, table, figure and row of a run with ``[controller] road = "known"`` is labelled with
(control.md: the upper bound a design can reach, for comparison only; every headline figure is an estimated one)."""

QP_SOLVERS = ("qrqp", "osqp", "qpoases", "highs", "proxqp", "daqp", "clarabel", "hpipm", "superscs")
"""CasADi's freely available QP plugins: those of them this CasADi has are offered when ``qp_solver`` names an
unknown one (asking for the commercial ones makes CasADi print its loader's complaints)."""

OPEN_LOOP_KEYS: dict[str, type] = {"type": str}
"""The keys of ``[controller]`` under ``type = "none"`` (the controllers' own: ``mpc.closed_loop.CONTROLLER_KEYS``)."""


class RunKind(Enum):
    """What a scenario runs as."""

    OPEN_LOOP = "open_loop"
    CLOSED_LOOP = "closed_loop"
    OPTIMAL_CONTROL = "optimal_control"


@dataclass
class Outcome:
    """What running a scenario produced.

    Attributes
    ----------
    scenario : Scenario
    kind : RunKind
    result : SimulationResult
        The run on the hybrid plant, what ``[expect]`` is judged on (for an
        optimal-control scenario, the plan's hybrid replay).
    summary : dict or None
        The controller summary (closed loop), the optimal-control summary
        (with its ``"hybrid"`` block), or None (open loop).
    plan : SimulationResult or None
        The optimal trajectory on the smooth model (optimal control only).
    solution : Any
        The :class:`mpc.braking.BrakingSolution` (optimal control only), to
        warm-start a neighbouring case.
    notes : list of str
        Warnings for the user (ignored parameters, model simplifications).
    """

    scenario: Scenario
    kind: RunKind
    result: SimulationResult
    summary: dict[str, Any] | None = None
    plan: SimulationResult | None = None
    solution: Any = None
    notes: tuple[str, ...] = ()

    @property
    def oracle(self) -> bool:
        """Whether the controller was handed the road (``road = "known"``): its figures are an oracle's bound."""
        return bool(self.summary and self.summary.get("oracle_bound"))

    @property
    def title(self) -> str:
        """The scenario's name as every output shows it: with :data:`ORACLE_LABEL` for an oracle's run."""
        return f"{self.scenario.name} [{ORACLE_LABEL}]" if self.oracle else self.scenario.name


def kind_of(scn: Scenario, *, optimize: bool = True) -> RunKind:
    """How :func:`run_scenario` runs ``scn``; ``optimize=False`` plays ``[input]`` even with ``[optimal_control]``."""
    if optimize and scn.optimal_control:
        return RunKind.OPTIMAL_CONTROL
    return RunKind.OPEN_LOOP if scn.controller_type == "none" else RunKind.CLOSED_LOOP


def controller_keys(ctype: str) -> Mapping[str, Any]:
    """The keys ``[controller]`` takes under ``type = ctype``, with the kinds of their values."""
    if ctype == "none":
        return OPEN_LOOP_KEYS
    from mpc.sections import CONTROLLER_KEYS

    return CONTROLLER_KEYS[ctype]


def validate_sections(controller: Mapping[str, Any], measurement: Mapping[str, Any],
                      optimal_control: Mapping[str, Any], file: str) -> None:
    """Check ``[controller]``, ``[measurement]`` and the keys and units of ``[optimal_control]``.

    Every key known for the controller's type (``"none"`` included), its unit,
    the road and the prior belief, the sensors' noise. Loads neither the
    engine nor the controllers (only :mod:`mpc.sections`), so a wrong unit
    there is reported as fast as anywhere else.

    Raises
    ------
    ScenarioError
        Naming the file and the key.
    """
    ctype = str(controller.get("type", "none")).lower()
    cfg = read_section(controller, "controller", controller_keys(ctype), file, f" for type = \"{ctype}\"")
    if "sample_time" in cfg and not cfg["sample_time"] > 0:
        raise ScenarioError(f"controller.sample_time: {controller['sample_time']!r} must be > 0", file,
                            "controller.sample_time")
    from mpc.sections import parse_measurement, parse_road

    if ctype != "none":  # [controller].road and its belief (control.md)
        parse_road(cfg, file)
    if measurement:  # checked even when no controller reads it (then ignored, with a warning): bad input is bad
        parse_measurement(measurement, file)
    if optimal_control:
        from mpc.sections import OPTIMAL_CONTROL_KEYS

        read_section(optimal_control, "optimal_control", OPTIMAL_CONTROL_KEYS, file)


def validate(scn: Scenario) -> None:
    """Check the sections the layers above the simulator read, before any work starts.

    ``[expect]`` (keys, units, bounds that contradict each other), ``[controller]``
    (every key known for its type, under every type, ``"none"`` included),
    ``[measurement]`` and ``[optimal_control]`` (its keys and rules), whatever
    the command will run.

    Raises
    ------
    ScenarioError
        Naming the file and the key.
    """
    parse_expectations(scn.expect, scn.file, slip_kind=scn.tire.slip_kind)
    validate_sections(scn.controller, scn.measurement, scn.optimal_control, scn.file)
    qp_solver = scn.controller.get("qp_solver")
    if qp_solver is not None:
        import casadi

        if not (isinstance(qp_solver, str) and (qp_solver == "ipm" or casadi.has_conic(qp_solver))):
            known = ["ipm", *(name for name in QP_SOLVERS if casadi.has_conic(name))]
            raise ScenarioError(f"controller.qp_solver: {qp_solver!r} is not a QP solver of this CasADi; "
                                f"use one of {', '.join(known)}", scn.file, "controller.qp_solver")
    if scn.optimal_control:  # its rules (the keys and units are checked)
        from mpc.braking import BrakingConfig

        BrakingConfig.from_scenario(scn)


def hybrid_figures(result: SimulationResult) -> dict[str, float | None]:
    """The ``"hybrid"`` block of TRAJ.summary.json: the plan's replay on the hybrid plant."""
    fig = measure(result)

    def finite(v: float) -> float | None:
        return v if v == v and abs(v) != float("inf") else None

    return {"stopping_distance_m": finite(fig["stopping_distance"]), "stopping_time_s": finite(fig["stopping_time"]),
            "traction_fraction": fig["traction_fraction"], "distance_m": fig["distance"],
            "final_speed_m_s": fig["final_speed"]}


def design_limits(scn: Scenario, summary: Mapping[str, Any] | None) -> list[str]:
    """Warnings where a controller meets what it is not designed for (README, "What a controller sees").

    The slip observer is the oracle's too, so these hold whatever the road setting.
    """
    if not summary:
        return []
    notes = []
    if scn.vehicle is not None and scn.vehicle.grade:
        mpc = "; its MPC's prediction has none" if scn.controller_type == "mpc" else ""
        notes.append(f"{scn.file}: vehicle.grade: the controller is not told the grade; its slip observer takes the "
                     f"slope's force from its first sample{mpc} (README, \"What a controller sees\")")
    if scn.tire.enable_compliance:
        notes.append(f"{scn.file}: tire.enable_compliance: the controller's slip observer assumes a rigid tire and "
                     "reads the carcass's wind-up as slip (README, \"What a controller sees\")")
    return notes


def failure_notes(scn: Scenario, summary: Mapping[str, Any] | None) -> list[str]:
    """A warning when the controller's solver failed at some samples (the run goes on, on its fallback torque)."""
    n = int((summary or {}).get("failures") or 0)
    if not n:
        return []
    assert summary is not None
    first = (summary.get("failure_log") or [{}])[0]
    return [f"{scn.file}: the controller's solver failed at {n} of {summary.get('steps')} samples (the first at t = "
            f"{first.get('t', float('nan')):.6g} s: {first.get('status', 'no status')}); at each the controller "
            f"applied its fallback torque"]


def run_scenario(scn: Scenario, *, optimize: bool = True, warm_start: Any = None) -> Outcome:
    """Run a scenario as its sections say (the module's docstring); the one place that chooses how.

    Parameters
    ----------
    scn : Scenario
    optimize : bool
        Solve ``[optimal_control]`` when there is one (``run``, ``sweep``,
        ``optimize``); False plays the ``[input]`` torque (``simulate``).
    warm_start : BrakingSolution, optional
        For an optimal-control case: a neighbouring case's solution.

    Raises
    ------
    ScenarioError
        A bad ``[expect]``, ``[controller]`` or ``[optimal_control]`` key.
    SolverError, ExtrapolationError, InconsistentStateError
        From the solver or the simulator; a simulation's partial result is
        attached as ``partial_result``.
    """
    validate(scn)
    notes = list(scn.warnings)
    kind = kind_of(scn, optimize=optimize)
    if kind is RunKind.OPTIMAL_CONTROL:
        from mpc.braking import BrakingProblem

        problem = BrakingProblem(scn)
        notes.extend(problem.notes)
        solution = problem.solve(warm_start)
        replay = problem.replay(solution)
        summary = dict(solution.summary, type="optimal_control", hybrid=hybrid_figures(replay))
        return Outcome(scn, kind, replay, summary, plan=solution.result(), solution=solution, notes=tuple(notes))
    if kind is RunKind.CLOSED_LOOP:
        from mpc.closed_loop import simulate_closed_loop

        result, loop_summary = simulate_closed_loop(scn)
        notes.extend(design_limits(scn, loop_summary))
        notes.extend(failure_notes(scn, loop_summary))
        return Outcome(scn, kind, result, loop_summary, notes=tuple(notes))
    from tiremodel.runner import simulate

    return Outcome(scn, kind, simulate(scn), None, notes=tuple(notes))
