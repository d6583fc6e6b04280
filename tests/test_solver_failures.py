"""Failures of the hybrid simulation are reported with the time, never turned into silence."""

from __future__ import annotations

import pytest

from quarter_car import N, TRACTION, VEHICLE
from tiremodel import HybridSimulator, InitialState, Profile, QuarterCar, SolverError, Tire, TireParameters
from tiremodel.hybrid import MAX_RETRY_DEPTH
from tiremodel.modes import Transition

def _sim() -> HybridSimulator:
    tp = TireParameters(initial_traction_state=TRACTION)
    return HybridSimulator(QuarterCar(Tire(tp), VEHICLE).build(), tp)


def test_a_mode_machine_that_cannot_settle_is_a_solver_error(monkeypatch):
    # 5000 N*m at t = 0 needs far more than mu_s*N: the breakaway guard is violated at t0.
    # With transitions that change nothing, the machine can never settle: that must be
    # reported with the time, not looped over or ignored.
    sim = _sim()
    monkeypatch.setattr(sim.machine, "_handlers", {k: (lambda log, t, X, U, spec: X) for k in Transition})
    with pytest.raises(SolverError, match=r"t = 0 s: the mode machine did not settle .*breakaway") as err:
        sim.run(InitialState(speed=10.0), {"T": Profile.constant(5000.0), "N": Profile.constant(N)},
                t_end=0.1, dt_out=0.01)
    assert err.value.partial_result.success is False


def test_an_idas_failure_names_the_time_and_keeps_the_rows_before(monkeypatch):
    sim = _sim()
    inputs = {"T": Profile((0.0, 0.05), (0.0, 100.0)), "N": Profile.constant(N)}
    real = sim.stepper

    def failing(n: int, *start):
        F = real(n, *start)

        def call(x0, z0, p):
            if p[2] == 100.0:  # the segment after the torque's step at 0.05 s (p: segment time, step, U)
                raise RuntimeError("IDASolve returned IDA_CONV_FAIL")
            return F(x0, z0, p)
        return call

    monkeypatch.setattr(sim, "stepper", failing)
    with pytest.raises(SolverError, match=r"^t = 0\.05 s: IDAS failed: IDASolve returned IDA_CONV_FAIL$") as err:
        sim.run(InitialState(speed=10.0), inputs, t_end=0.1, dt_out=0.01)
    partial = err.value.partial_result
    assert partial is not None and partial.t[-1] == pytest.approx(0.05)  # every row computed: up to the failing segment
    assert partial.success is False and "IDA_CONV_FAIL" in partial.message
    # each attempt without and with IDACalcIC; the stretch retried step by step, then the step in halves,
    # each failure counted
    assert partial.stats["failed_calls"] == 2 * (1 + MAX_RETRY_DEPTH)
