"""Failures of the hybrid simulation are reported with the time, never turned into silence."""

from __future__ import annotations

import signal

import pytest

from quarter_car import N, TRACTION, VEHICLE
from tiremodel import HybridSimulator, InitialState, Profile, QuarterCar, SolverError, Tire, TireParameters
from tiremodel.errors import RunInterrupted
from tiremodel.hybrid import MAX_RETRY_DEPTH
from tiremodel.modes import Transition

STEP_AT_0_05 = {"T": Profile((0.0, 0.05), (0.0, 100.0)), "N": Profile.constant(N)}
"""The inputs of the tests below: the torque steps from 0 to 100 N*m at 0.05 s."""


def _sim() -> HybridSimulator:
    tp = TireParameters(initial_traction_state=TRACTION)
    return HybridSimulator(QuarterCar(Tire(tp), VEHICLE).build(), tp)


def _stepper_with(sim: HybridSimulator, before):
    """``sim.stepper`` with ``before(p)`` called ahead of every IDAS call (p: segment time, step, the inputs' U:
    ``p[2] == 100.0`` in the segment after the step)."""
    real = sim.stepper

    def stepper(n: int, *start):
        F = real(n, *start)

        def call(x0, z0, p):
            before(p)
            return F(x0, z0, p)
        return call
    return stepper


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

    def fail(p):
        if p[2] == 100.0:
            raise RuntimeError("IDASolve returned IDA_CONV_FAIL")

    monkeypatch.setattr(sim, "stepper", _stepper_with(sim, fail))
    with pytest.raises(SolverError, match=r"^t = 0\.05 s: IDAS failed: IDASolve returned IDA_CONV_FAIL$") as err:
        sim.run(InitialState(speed=10.0), STEP_AT_0_05, t_end=0.1, dt_out=0.01)
    partial = err.value.partial_result
    assert partial is not None and partial.t[-1] == pytest.approx(0.05)  # every row computed: up to the failing segment
    assert partial.success is False and "IDA_CONV_FAIL" in partial.message
    # each attempt without and with IDACalcIC; the stretch retried step by step, then the step in halves,
    # each failure counted
    assert partial.stats["failed_calls"] == 2 * (1 + MAX_RETRY_DEPTH)


# -- Ctrl-C ends a run with the rows so far ----------------------------------------------------------
def test_ctrl_c_inside_an_idas_call_ends_the_run_with_the_rows_so_far(monkeypatch, default_sigint):
    """CasADi runs Python's signal handler from inside its evaluations. With the default handler the
    KeyboardInterrupt became the IDAS call's failure (IDA_RES_FAIL), which the retries took for a hard
    step, and the run went on (issue 9, found by the acceptance check). The stepper here does what CasADi
    does at that check, in the segment after the torque's step at 0.05 s."""
    sim = _sim()
    checked = []

    def casadi_signal_check(p):
        if p[2] == 100.0 and not checked:
            checked.append(True)
            try:
                signal.getsignal(signal.SIGINT)(signal.SIGINT, None)
            except KeyboardInterrupt:
                raise RuntimeError('IDASolve returned "IDA_RES_FAIL"') from None

    monkeypatch.setattr(sim, "stepper", _stepper_with(sim, casadi_signal_check))
    with pytest.raises(RunInterrupted, match=r"^interrupted at t = 0\.1 s$") as err:
        sim.run(InitialState(speed=10.0), STEP_AT_0_05, t_end=0.1, dt_out=0.01)
    partial = err.value.partial_result
    assert checked and partial.success is False and partial.t[-1] == pytest.approx(0.1)
    assert partial.stats["failed_calls"] == 0  # the call was not failed and retried
    assert signal.getsignal(signal.SIGINT) is signal.default_int_handler  # the run's own handler is gone


def test_a_ctrl_c_swallowed_before_the_run_still_stops_it_under_the_latching_handler(monkeypatch):
    """A worker of `tiremodel run` or `sweep` runs its task under tiremodel.interrupts.raise_and_latch. A Ctrl-C
    landing inside a CasADi evaluation while the scenario is set up becomes that evaluation's failure, which the
    set-up may take in its stride (the likeliest reading of a CI run whose worker ran on after a Ctrl-C); the
    latch keeps it, and the run that follows stops at its first check, before any row."""
    from tiremodel import interrupts

    monkeypatch.setattr(interrupts, "_latched", False)
    sim = _sim()
    saved = signal.signal(signal.SIGINT, interrupts.raise_and_latch)
    try:
        try:
            signal.getsignal(signal.SIGINT)(signal.SIGINT, None)  # what CasADi's signal check runs
        except KeyboardInterrupt:
            pass  # swallowed, as the evaluation's failure would be
        with pytest.raises(RunInterrupted, match=r"^interrupted at t = 0 s$") as err:
            sim.run(InitialState(speed=10.0), STEP_AT_0_05, t_end=0.1, dt_out=0.01)
        assert signal.getsignal(signal.SIGINT) is interrupts.raise_and_latch  # the run's own handler is gone
    finally:
        signal.signal(signal.SIGINT, saved)
    assert err.value.partial_result.t.size == 0


def test_a_real_ctrl_c_during_a_closed_loop_stops_at_once_with_the_rows_so_far(default_sigint):
    """SIGINT raised by the controller at its sample at 0.05 s (in the run, as a user's Ctrl-C lands)."""
    sim = _sim()

    def controller(t: float, measurement: dict) -> float:
        if t >= 0.05 - 1e-12:
            signal.raise_signal(signal.SIGINT)
        return 100.0

    with pytest.raises(RunInterrupted, match=r"^interrupted at t = 0\.05 s$") as err:
        sim.run(InitialState(speed=10.0), {"N": Profile.constant(N)}, t_end=1.0, dt_out=0.01,
                controller=controller, sample_time=0.01)
    assert err.value.partial_result.t[-1] == pytest.approx(0.05)  # the sample's row, then the stop
    assert signal.getsignal(signal.SIGINT) is signal.default_int_handler
