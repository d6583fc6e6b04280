"""Linearisation of the smooth quarter car and the PI slip controller designed on it.

:func:`linearize` builds a :class:`control.StateSpace` from CasADi Jacobians
of the same smooth model the MPC predicts with. :func:`design_pi` tunes a
discrete PI slip controller on it with python-control and reports the loop's
margins (a linear analysis of the slip loop; the closed-loop baseline is
:mod:`mpc.baseline`).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import casadi as ca
import control
import numpy as np

from tiremodel.errors import ParameterError

from .smooth import SmoothQuarterCar

__all__ = ["OperatingPoint", "linearize", "PIDesign", "design_pi"]


@dataclass(frozen=True)
class OperatingPoint:
    """Where to linearise: hub speed [m/s], slip velocity [m/s], normal force [N], M = [mu_s, mu_k]."""

    V_x: float
    v_s: float
    N: float
    M: tuple[float, float] = (0.0, 0.0)


def linearize(model: SmoothQuarterCar, op: OperatingPoint) -> control.StateSpace:
    """The smooth quarter car linearised at ``op``, from axle torque to slip velocity.

    The torque of the operating point is the one that holds the slip velocity
    steady (d v_s/dt = 0). States ``[V_x, Omega]``, input ``T`` [N*m],
    outputs ``[v_s, V_x]``.

    Returns
    -------
    control.StateSpace
        Continuous-time, with named states, input and outputs.
    """
    r = model.tire.params.tire_radius
    X = ca.SX.sym("X", 2)
    T = ca.SX.sym("T")
    f = model.ode(X, T, op.N, list(op.M))
    x_op = [op.V_x, (op.V_x + op.v_s) / r]
    # the torque that keeps v_s steady, from the model itself: d v_s/dt is affine in T
    dv_dX = ca.jacobian(model.slip_velocity(X), X)  # v_s = r*Omega - V_x, from the tire's own slip
    C = np.asarray(ca.Function("slip_row", [X], [dv_dX])(x_op))
    slip_rate = ca.Function("slip_rate", [X, T], [ca.mtimes(dv_dX, f)])
    at0, at1 = (float(slip_rate(x_op, torque)) for torque in (0.0, 1.0))
    T_op = -at0 / (at1 - at0)
    jac = ca.Function("smooth_jacobians", [X, T], [ca.jacobian(f, X), ca.jacobian(f, T)])
    A, B = (np.asarray(v) for v in jac(x_op, T_op))
    C = np.vstack([C, [1.0, 0.0]])
    D = np.zeros((2, 1))
    return control.ss(A, B, C, D, states=["V_x", "Omega"], inputs=["T"], outputs=["v_s", "V_x"],
                      name="smooth_quarter_car")


@dataclass(frozen=True)
class PIDesign:
    """A discrete PI slip controller and its loop's margins.

    Attributes
    ----------
    kp : float
        [N*m per m/s].
    ki : float
        [N*m per m].
    sample_time : float
        [s].
    gain_margin, phase_margin_deg, crossover_hz : float
        Of the loop, from :func:`control.margin`.
    """

    kp: float
    ki: float
    sample_time: float
    gain_margin: float
    phase_margin_deg: float
    crossover_hz: float

    def summary(self) -> str:
        """One line for the command line."""
        gm = "inf" if not math.isfinite(self.gain_margin) else f"{20 * math.log10(self.gain_margin):.1f} dB"
        return (f"PI design: kp {self.kp:.4g} N*m/(m/s), ki {self.ki:.4g} N*m/m; gain margin {gm}, "
                f"phase margin {self.phase_margin_deg:.1f} deg at {self.crossover_hz:.2f} Hz")


def design_pi(plant: control.StateSpace, sample_time: float, crossover_hz: float = 5.0,
              zero_ratio: float = 0.3) -> PIDesign:
    """Tune a discrete PI on the slip-velocity channel of ``plant``.

    The plant is sampled with a zero-order hold; the PI
    ``C(z) = kp + ki * dt * z / (z - 1)`` has its zero at ``zero_ratio`` times
    the crossover, and its gain puts the loop's crossover at ``crossover_hz``.

    Raises
    ------
    ParameterError
        If the crossover is not below the Nyquist frequency.
    """
    nyquist = 0.5 / sample_time
    if not (0 < crossover_hz < nyquist):
        raise ParameterError("crossover_hz", crossover_hz, f"must be in (0, {nyquist:g}) Hz (Nyquist)")
    G = control.sample_system(plant[0, 0], sample_time, method="zoh")
    z = control.tf([1.0, 0.0], [1.0], sample_time)
    wc = 2 * math.pi * crossover_hz
    wz = zero_ratio * wc
    shape = 1 + wz * sample_time * z / (z - 1)  # kp * shape = kp + ki*dt*z/(z-1), ki = kp*wz
    L1 = shape * G
    mag = float(np.abs(control.evalfr(L1, np.exp(1j * wc * sample_time))))
    kp = 1.0 / mag
    L = kp * L1
    gms, pms, _, wpcs, wcps, _ = control.stability_margins(L, returnall=True)
    # the gain crossover the design placed, and the gain margin at the phase crossovers above it
    pm = float(pms[int(np.argmin(np.abs(np.asarray(wcps) - wc)))]) if len(wcps) else float("inf")
    above = [g for g, w in zip(np.atleast_1d(gms), np.atleast_1d(wpcs)) if w > wc]
    gm = float(min(above)) if above else float("inf")
    return PIDesign(kp, kp * wz, sample_time, gm, pm, crossover_hz)
