"""Run a scenario: build the tire, the plant and the simulator, and simulate."""

from __future__ import annotations

import contextlib
import os
from collections.abc import Iterator

from .hybrid import Controller, HybridSimulator, SolverOptions
from .plants import QuarterCar, TestRig
from .results import SimulationResult
from .scenario import Scenario
from .tire import Tire

__all__ = ["build_simulator", "simulate", "quiet_casadi"]


@contextlib.contextmanager
def quiet_casadi() -> Iterator[None]:
    """Silence file descriptor 2 (CasADi and its solvers print there): for benchmarks that replay IPOPT."""
    try:
        fd = os.dup(2)
    except OSError:  # pragma: no cover - no stderr
        yield
        return
    try:
        with open(os.devnull, "w") as null:
            os.dup2(null.fileno(), 2)
            yield
    finally:
        os.dup2(fd, 2)
        os.close(fd)


def build_simulator(scn: Scenario) -> HybridSimulator:
    """The hybrid simulator of a scenario's tire in its plant."""
    tire = Tire(scn.tire)
    plant: QuarterCar | TestRig
    if scn.is_rig:
        plant = TestRig(tire, distance_profiles=scn.distance_profiles)
    else:
        if scn.vehicle is None:  # pragma: no cover - parse_scenario guarantees one of the two
            raise ValueError("a scenario needs a [vehicle] or a [rig]")
        plant = QuarterCar(tire, scn.vehicle, distance_profiles=scn.distance_profiles,
                           stop_when_stopped=scn.stop_when_stopped)
    return HybridSimulator(plant.build(), scn.tire, SolverOptions(reltol=scn.reltol))


def simulate(scn: Scenario, *, controller: Controller | None = None,
             sample_time: float | None = None) -> SimulationResult:
    """Simulate a scenario open loop, or with a sampled ``controller``.

    Raises
    ------
    ExtrapolationError, InconsistentStateError, SolverError
        With the partial result attached as ``partial_result`` where there is one.
    """
    sim = build_simulator(scn)
    return sim.run(scn.initial, scn.inputs, scn.stop_time, scn.output_step,
                   controller=controller, sample_time=sample_time)
