"""The whole control step of the MPC as plain C: generated, compiled once, called once per sample.

One sample of the closed loop (:class:`mpc.closed_loop.ClosedLoop` with a
:class:`~mpc.traction.TractionMPC`) is the slip observer, the friction
estimator (``road = "estimated"``), the choice of the normal force and the
friction the controller plans with, and the MPC's prepare / QP / finish. Here
the same CasADi functions those classes evaluate are fused into

- ``<name>_prepare(memory, input) -> (action, lo, hi, w, p0, lbx, ubx, lbg, ubg, sample, belief, memory')``:
  observer, estimator and :attr:`TractionMPC.prepare`;
- ``<name>_qp_data`` and the QP solvers: :attr:`TractionMPC.qp_data`, qrqp
  for the warm start (CasADi generates it to C; its iteration limit is the
  sample's budget left, ``max_qp_iterations`` for all its solves) and the
  interior point of :mod:`mpc.ipm` (``<name>_step_ipm_setup``, ``_iteration``,
  ``_finish``, looped by the step) for the retry;
- ``<name>_finish``: :attr:`TractionMPC.finish`;
- ``<name>_start() -> memory``: the memory of a new run;

generated to one C file with a step function (:data:`STEP_C`) that runs the
real-time iterations between them exactly as :meth:`TractionMPC.__call__` does
(the warm start, the retry, the shifted plan on failure). The file needs
neither Python nor CasADi: ``tiremodel codegen`` exports it with a header, a
Makefile and a README (:func:`export`); :class:`CompiledLoop` compiles it with
the system C compiler (cached on disk by the hash of the code,
:mod:`tiremodel.compiler`) and calls it through ctypes.

The C interface (``<name>.h``)::

    void <name>_init(<name>_context *ctx);
    int  <name>_step(<name>_context *ctx, const double in[8], double out[11]);

``in``: t [s], Omega [rad/s], V_x [m/s], a_x [m/s^2], demand [N*m], and, read
only by a ``road = "known"`` controller, N [N], mu_s, mu_k. ``out``: torque
[N*m], mu_s_est, mu_k_est, ask, mu_s_lower, mu_s_upper, V_x_hat [m/s],
slipping (0/1), qp_iterations, breakaways, capped (0/1: a QP of the sample
was cut at its cap). The return value is a :class:`Status`.
"""

from __future__ import annotations

import ctypes
import enum
import tempfile
import time
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import casadi as ca
import numpy as np

from tiremodel.compiler import CompiledLibrary, compile_source, generate_c
from tiremodel.errors import TireModelError

from .estimator import Belief, FrictionEstimator, SlipObserver
from .measurement import Sensors
from .traction import IPM, QP_FEASIBILITY, SolveRecord, TractionMPC, qrqp

__all__ = ["Status", "ControlStep", "CompiledLoop", "export", "INPUTS", "OUTPUTS"]

INPUTS = ("t", "Omega", "V_x", "a_x", "demand", "N", "mu_s", "mu_k")
"""The step's inputs, in order (module docstring)."""
OUTPUTS = ("torque", "mu_s_est", "mu_k_est", "ask", "mu_s_lower", "mu_s_upper", "V_x_hat", "slipping",
           "qp_iterations", "breakaways", "capped")
"""The step's outputs, in order."""


class Status(enum.IntEnum):
    """What the C step returns."""

    OK = 0
    """The QP's plan."""
    RECOVERY = 1
    """The recovery move of a slipping tire."""
    FALLBACK = 2
    """The QP failed: the shifted previous plan (or zero torque)."""
    CAPPED = 3
    """The QP was cut at ``max_qp_iterations``: the shifted previous plan."""
    INVALID = 4
    """A non-finite input: the fallback."""
    ERROR = -1
    """A generated function failed (never seen; the torque is not set)."""


class ControlStep:
    """The fused CasADi functions of one sample (module docstring), for a loop's observer, estimator and MPC.

    Parameters
    ----------
    observer : SlipObserver
    estimator : FrictionEstimator or None
        None for ``road = "known"``: the controller plans with the true N, mu_s, mu_k.
    mpc : TractionMPC
    headroom : float
        The MPC's traction margin: the estimator's ``ask`` is handed on as ``ask / headroom``.
    name : str
        Prefix of every C symbol.
    """

    def __init__(self, observer: SlipObserver, estimator: FrictionEstimator | None, mpc: TractionMPC,
                 headroom: float, name: str = "tiremodel_mpc") -> None:
        if mpc.config.qp_solver not in ("qrqp", IPM):
            raise TireModelError(f"controller.qp_solver: the compiled controller needs \"qrqp\" or \"ipm\" (the QP "
                                 f"solvers that generate to C), not {mpc.config.qp_solver!r}")
        if mpc.config.max_solve_time is not None:
            raise TireModelError("controller.max_solve_time: the compiled controller's budget is max_qp_iterations "
                                 "(a wall-clock budget is the Python implementation's)")
        self.name = name
        self.mpc = mpc
        self.known_road = estimator is None
        n_obs = len(SlipObserver.STATE)
        n_est = 0 if estimator is None else len(FrictionEstimator.STATE)
        self.slices: dict[str, Any] = {"observer": slice(0, n_obs), "estimator": slice(n_obs, n_obs + n_est),
                       "torque": n_obs + n_est, "mpc": slice(n_obs + n_est + 1, n_obs + n_est + 1 + mpc.n_memory)}
        self.n_memory = n_obs + n_est + 1 + mpc.n_memory
        mem = ca.MX.sym("memory", self.n_memory)
        inp = ca.MX.sym("input", len(INPUTS))
        t, Omega, V_x, a_x, demand = (inp[i] for i in range(5))
        torque_prev = mem[self.slices["torque"]]
        obs_next, observed = observer.function(mem[self.slices["observer"]], ca.vertcat(V_x, Omega, a_x), torque_prev)
        if estimator is None:
            est_next = ca.MX(0, 1)
            N, mu_s, mu_k = inp[5], inp[6], inp[7]
            belief = ca.vertcat(mu_s, mu_k, mu_s, mu_s, mu_s)
            breakaways = ca.MX(0.0)
        else:
            est_next, belief = estimator.function(mem[self.slices["estimator"]], t, observed, torque_prev)
            N, mu_s, mu_k = ca.MX(observer.N0), belief[2] / headroom, belief[1]
            breakaways = est_next[FrictionEstimator.STATE.index("breakaways")]
        sample = ca.vertcat(t, observed[0], observed[1], demand, N, mu_s, mu_k, observed[4])
        mpc_mem = mem[self.slices["mpc"]]
        prepared = mpc.prepare(mpc_mem, sample)
        partial = ca.vertcat(obs_next, est_next, torque_prev, mpc_mem)
        report = ca.vertcat(belief, observed[0], observed[4], breakaways)
        self.prepare = ca.Function(f"{name}_step_prepare", [mem, inp], [*prepared, sample, report, partial],
                                   ["memory", "input"], [*mpc.prepare.name_out(), "sample", "report", "partial"])
        m2 = ca.MX.sym("partial", self.n_memory)
        rest = [ca.MX.sym(n, mpc.finish.sparsity_in(i)) for i, n in enumerate(mpc.finish.name_in()) if i > 0]
        torque, mpc_next = mpc.finish(m2[self.slices["mpc"]], *rest)
        head = self.slices["torque"]
        self.finish = ca.Function(f"{name}_step_finish", [m2, *rest], [torque, ca.vertcat(m2[:head], torque, mpc_next)],
                                  ["partial", *mpc.finish.name_in()[1:]], ["torque", "memory"])
        start = np.zeros(self.n_memory)
        if estimator is not None:
            start[self.slices["estimator"]] = estimator.initial_state()
        self.start = ca.Function(f"{name}_step_start", [], [ca.DM(start)], [], ["memory"])
        self.qp_data = _wrap(mpc.qp_data, f"{name}_step_qpdata")
        self.check = _wrap(mpc.qp_violation, f"{name}_step_qpcheck")
        self.qp = None if mpc.conic is None else qrqp(f"{name}_step_qpsolve", mpc.conic, mpc.config.max_qp_iterations)
        self.ipm = None if mpc.ipm is None else [_wrap(f, f"{name}_step_ipm_{part}") for f, part in
                                                  ((mpc.ipm.setup, "setup"), (mpc.ipm.iteration, "iteration"),
                                                   (mpc.ipm.finish, "finish"))]

    def c_source(self) -> str:
        """The whole controller as one C file: the generated functions and the step (module docstring)."""
        with tempfile.TemporaryDirectory(prefix="tiremodel-step-") as tmp:
            code = generate_c(self.functions, self.name, Path(tmp)).read_text()
        if self.qp is not None:
            # qrqp's iteration count is a local of the generated solver: hand it to the step
            marker = "d_qp.iter_count = d.iter;"
            if code.count(marker) != 1:
                raise TireModelError("the generated QP solver has no single iteration count to report (CasADi changed?)")
            code = code.replace(marker, marker + f" {self.name}_qp_iterations = d.iter;")
            # and its iteration limit is the sample's budget left, set by the step before each solve
            limit = f"p.max_iter = {self.mpc.config.max_qp_iterations};"
            if code.count(limit) != 1:
                raise TireModelError("the generated QP solver has no single iteration limit to set (CasADi changed?)")
            code = code.replace(limit, f"p.max_iter = {self.name}_qp_budget;")
            first = code.index("\n#include")
            code = code[:first] + f"\nstatic long long {self.name}_qp_iterations, {self.name}_qp_budget;" + code[first:]
        if self.mpc.ipm is not None:
            code = _optimise_lightly(code, self.mpc.ipm.iteration.name())
        return code + self._step_source() + CONTEXT_SIZE_C.format(name=self.name)

    @property
    def functions(self) -> list[ca.Function]:
        """The generated functions."""
        return [self.prepare, self.qp_data, *([self.qp] if self.qp is not None else []), *(self.ipm or []),
                self.check, self.finish, self.start]

    def header(self) -> str:
        """``<name>.h``: the context, the status codes and the two calls."""
        return HEADER_H.format(**self._sizes())

    def _sizes(self) -> dict[str, Any]:
        mpc = self.mpc
        cfg = mpc.config
        funcs = self.functions
        sizes = dict(
            name=self.name, NAME=self.name.upper(), n_mem=self.n_memory, n_w=mpc.n_w, n_g=mpc.n_g, n_p0=mpc.n_p0,
            n_in=len(INPUTS), n_out=len(OUTPUTS), n_sample=TractionMPC.N_SAMPLE,
            nnz_h=mpc.qp_data.sparsity_out(0).nnz(), nnz_a=mpc.qp_data.sparsity_out(2).nnz(),
            sz_arg=max(f.sz_arg() for f in funcs), sz_res=max(f.sz_res() for f in funcs),
            sz_iw=max(f.sz_iw() for f in funcs), sz_w=max(f.sz_w() for f in funcs),
            iterations=cfg.iterations, feasibility=repr(QP_FEASIBILITY),
            max_warm=cfg.max_warm_iterations, max_qp=cfg.max_qp_iterations,
            has_lam=self.slices["mpc"].start + 1, warm_first=int(self.qp is not None),
            n_ipm_state=mpc.ipm.layout.n_state if mpc.ipm else 1, n_ipm_data=mpc.ipm.layout.n_data if mpc.ipm else 1,
            ipm_tolerance=repr(mpc.ipm.options.tolerance) if mpc.ipm else "0.0",
            inputs=", ".join(INPUTS), outputs=", ".join(OUTPUTS),
        )
        if self.qp is not None:
            conic = self.qp
            sizes.update(n_qp_in=conic.n_in(), **{f"qin_{n}": conic.index_in(n) for n in conic.name_in()},
                         **{f"qout_{n}": conic.index_out(n) for n in conic.name_out()})
        return sizes

    def _step_source(self) -> str:
        sizes = self._sizes()
        sizes["qrqp_solve"] = QRQP_SOLVE_C.format(**sizes) if self.qp is not None else ""
        sizes["ipm_solve"] = IPM_SOLVE_C.format(**sizes) if self.ipm is not None else ""
        sizes["cold_solve"] = (f"flag = {self.name}_ipm_solve(c, &iterations, &capped);" if self.ipm is not None
                               else f"flag = {self.name}_qrqp_solve(c, 0, &iterations, &capped);")
        sizes["warm_solve"] = (f"flag = {self.name}_qrqp_solve(c, 1, &iterations, &capped);" if self.qp is not None
                               else "flag = 1;")
        return STEP_C.format(**sizes)


LIGHT_OPTIMISATION = ("#if defined(__GNUC__) && !defined(__clang__)\n#pragma GCC push_options\n"
                      "#pragma GCC optimize (\"Og\", \"fp-contract=off\")\n#endif\n")
LIGHT_OPTIMISATION_END = "#if defined(__GNUC__) && !defined(__clang__)\n#pragma GCC pop_options\n#endif\n"


def _optimise_lightly(code: str, function: str) -> str:
    """``code`` with the generated C function of CasADi function ``function`` compiled at GCC's ``-Og``.

    The interior point's iteration is some 24 000 lines of straight-line
    code: GCC takes 10 to 20 s over it at ``-O2``, 3 s at ``-Og``, for
    a step 20 % slower (13 against 11 us); the rest of the file keeps the
    caller's flags. Other compilers ignore it.
    """
    marker = f"/* {function}:("
    if code.count(marker) != 1:
        raise TireModelError(f"the generated code has no single definition of {function} (CasADi changed?)")
    start = code.index(marker)
    end = code.index("\n}\n", start) + 3
    return code[:start] + LIGHT_OPTIMISATION + code[start:end] + LIGHT_OPTIMISATION_END + code[end:]


def _wrap(f: ca.Function, name: str) -> ca.Function:
    """``f`` under another name (its C symbol)."""
    args = [ca.MX.sym(n, f.sparsity_in(i)) for i, n in enumerate(f.name_in())]
    return ca.Function(name, args, f.call(args), f.name_in(), f.name_out())


HEADER_H = """\
/* {name}: the traction-control / ABS MPC's whole control step, generated by tiremodel.
 *
 * Plain C, no dependence on Python or on the CasADi runtime, no allocation. One context per wheel;
 * call the step of every context from one thread (the generated qrqp solver's iteration count and limit
 * are file-level statics).
 */
#ifndef {NAME}_H
#define {NAME}_H

#define {NAME}_N_IN {n_in}    /* {inputs} */
#define {NAME}_N_OUT {n_out}   /* {outputs} */
#define {NAME}_MAX_QP_ITERATIONS {max_qp}   /* QP iterations per sample, every solve together */

enum {{ {NAME}_OK = 0, {NAME}_RECOVERY = 1, {NAME}_FALLBACK = 2, {NAME}_CAPPED = 3, {NAME}_INVALID = 4,
       {NAME}_ERROR = -1 }};

typedef struct {{
  double memory[{n_mem}];   /* observer, estimator, last torque, the plan and its multipliers */
  double partial[{n_mem}];
  double w[{n_w}], w_new[{n_w}], lam_x[{n_w}], lam_a[{n_g}], lam_x_new[{n_w}], lam_a_new[{n_g}];
  double p[{n_p0} + {n_w}], lbx[{n_w}], ubx[{n_w}], lbg[{n_g}], ubg[{n_g}];
  double h[{nnz_h}], g[{n_w}], a[{nnz_a}], lba[{n_g}], uba[{n_g}];
  double sample[{n_sample}], report[8];
  double ipm_state[{n_ipm_state}], ipm_next[{n_ipm_state}], ipm_data[{n_ipm_data}];
  const double *arg[{sz_arg}];
  double *res[{sz_res}];
  long long iw[{sz_iw} + 1];
  double work[{sz_w} + 1];
}} {name}_context;

/* Start a run: the prior belief, no plan. */
void {name}_init({name}_context *ctx);

/* One sample: in = {{{inputs}}} (SI units; N, mu_s, mu_k are read only by a road = "known" controller),
 * out = {{{outputs}}}. Returns a status above. */
int {name}_step({name}_context *ctx, const double in[{NAME}_N_IN], double out[{NAME}_N_OUT]);

#endif
"""

STEP_C = """

/* ---- the control step (tiremodel.mpc.compiled) ---- */
#include "{name}.h"

static int {name}_all_finite(const double *v, int n) {{
  int i;
  for (i = 0; i < n; ++i) if (!(v[i] - v[i] == 0.0)) return 0;
  return 1;
}}

{qrqp_solve}{ipm_solve}
void {name}_init({name}_context *c) {{
  c->res[0] = c->memory;
  {name}_step_start(c->arg, c->res, c->iw, c->work, 0);
}}

int {name}_step({name}_context *c, const double in[{n_in}], double out[{n_out}]) {{
  double action, lo, hi, ok = 1.0, torque, violation;
  int k, warm, attempt, flag = 0, capped = 0, status;
  long long iterations = 0;
  c->arg[0] = c->memory; c->arg[1] = in;
  c->res[0] = &action; c->res[1] = &lo; c->res[2] = &hi; c->res[3] = c->w; c->res[4] = c->p;
  c->res[5] = c->lbx; c->res[6] = c->ubx; c->res[7] = c->lbg; c->res[8] = c->ubg;
  c->res[9] = c->lam_x; c->res[10] = c->lam_a;
  c->res[11] = c->sample; c->res[12] = c->report; c->res[13] = c->partial;
  if ({name}_step_prepare(c->arg, c->res, c->iw, c->work, 0)) return {NAME}_ERROR;
  if (action == 0.0) {{
    warm = c->partial[{has_lam}] != 0.0 && {warm_first};
    for (k = 0; k < {iterations} && ok != 0.0; ++k) {{
      int i;
      for (i = 0; i < {n_w}; ++i) c->p[{n_p0} + i] = c->w[i];
      c->arg[0] = c->p; c->arg[1] = c->lbg; c->arg[2] = c->ubg;
      c->res[0] = c->h; c->res[1] = c->g; c->res[2] = c->a; c->res[3] = c->lba; c->res[4] = c->uba;
      if ({name}_step_qpdata(c->arg, c->res, c->iw, c->work, 0)) return {NAME}_ERROR;
      ok = 0.0;
      for (attempt = warm ? 0 : 1; attempt < 2; ++attempt) {{  /* the warm start, then the retry */
        if (iterations >= {max_qp}) {{ capped = 1; break; }}  /* the sample's budget is spent */
        if (attempt == 0) {{ {warm_solve} }} else {{ {cold_solve} }}
        if (flag < 0) return {NAME}_ERROR;
        if (flag == 0 && {name}_all_finite(c->w_new, {n_w})) {{
          /* an answer that breaks the QP's own constraints is no answer (qrqp may say success) */
          c->arg[0] = c->p; c->arg[1] = c->lbg; c->arg[2] = c->ubg; c->arg[3] = c->lbx; c->arg[4] = c->ubx;
          c->arg[5] = c->w_new; c->res[0] = &violation;
          if ({name}_step_qpcheck(c->arg, c->res, c->iw, c->work, 0)) return {NAME}_ERROR;
          if (violation <= {feasibility}) {{ ok = 1.0; break; }}
        }}
      }}
      if (ok == 0.0) break;
      for (i = 0; i < {n_w}; ++i) {{ c->w[i] = c->w_new[i]; c->lam_x[i] = c->lam_x_new[i]; }}
      for (i = 0; i < {n_g}; ++i) c->lam_a[i] = c->lam_a_new[i];
      warm = {warm_first};
    }}
  }}
  c->arg[0] = c->partial; c->arg[1] = c->sample; c->arg[2] = &action; c->arg[3] = &lo; c->arg[4] = &hi;
  c->arg[5] = &ok; c->arg[6] = c->w; c->arg[7] = c->lam_x; c->arg[8] = c->lam_a;
  c->res[0] = &torque; c->res[1] = c->memory;
  if ({name}_step_finish(c->arg, c->res, c->iw, c->work, 0)) return {NAME}_ERROR;
  out[0] = torque;
  for (k = 0; k < 7; ++k) out[1 + k] = c->report[k];
  out[8] = (double)iterations;
  out[9] = c->report[7];
  out[10] = (double)capped;
  if (action == 2.0) status = {NAME}_INVALID;
  else if (action == 1.0) status = {NAME}_RECOVERY;
  else if (ok != 0.0) status = {NAME}_OK;
  else status = capped ? {NAME}_CAPPED : {NAME}_FALLBACK;
  return status;
}}
"""

QRQP_SOLVE_C = """
/* qrqp on the QP in the context, from its warm start (warm) or cold, within the sample's budget left:
 * 0 solved, 1 not, -1 an internal failure */
static int {name}_qrqp_solve({name}_context *c, int warm, long long *iterations, int *capped) {{
  int i, flag;
  for (i = 0; i < {n_qp_in}; ++i) c->arg[i] = 0;
  c->arg[{qin_h}] = c->h; c->arg[{qin_g}] = c->g; c->arg[{qin_a}] = c->a;
  c->arg[{qin_lba}] = c->lba; c->arg[{qin_uba}] = c->uba; c->arg[{qin_lbx}] = c->lbx; c->arg[{qin_ubx}] = c->ubx;
  c->arg[{qin_x0}] = c->w;
  if (warm) {{ c->arg[{qin_lam_x0}] = c->lam_x; c->arg[{qin_lam_a0}] = c->lam_a; }}
  c->res[{qout_x}] = c->w_new; c->res[{qout_cost}] = 0;
  c->res[{qout_lam_a}] = c->lam_a_new; c->res[{qout_lam_x}] = c->lam_x_new;
  {name}_qp_iterations = 0;
  {name}_qp_budget = {max_qp} - *iterations;
  if (warm && {name}_qp_budget > {max_warm}) {name}_qp_budget = {max_warm};  /* leave the retry the rest */
  flag = {name}_step_qpsolve(c->arg, c->res, c->iw, c->work, 0);
  *iterations += {name}_qp_iterations;
  if ({name}_qp_iterations >= {name}_qp_budget && flag != 0) *capped = 1;
  return flag != 0;
}}
"""

IPM_SOLVE_C = """
/* the interior point (tiremodel.mpc.ipm) on the QP in the context, within the sample's budget left:
 * 0 converged, 1 not, -1 an internal failure */
static int {name}_ipm_solve({name}_context *c, long long *iterations, int *capped) {{
  double residual;
  long long budget = {max_qp} - *iterations, done = 0;
  int i;
  c->arg[0] = c->h; c->arg[1] = c->g; c->arg[2] = c->a; c->arg[3] = c->lba; c->arg[4] = c->uba;
  c->arg[5] = c->lbx; c->arg[6] = c->ubx; c->arg[7] = c->w;
  c->res[0] = c->ipm_state; c->res[1] = c->ipm_data;
  if ({name}_step_ipm_setup(c->arg, c->res, c->iw, c->work, 0)) return -1;
  for (;;) {{
    c->arg[0] = c->ipm_state; c->arg[1] = c->ipm_data; c->res[0] = c->ipm_next; c->res[1] = &residual;
    if ({name}_step_ipm_iteration(c->arg, c->res, c->iw, c->work, 0)) return -1;
    if (residual <= {ipm_tolerance} || done >= budget) break;
    for (i = 0; i < {n_ipm_state}; ++i) c->ipm_state[i] = c->ipm_next[i];
    ++done;
  }}
  *iterations += done;
  c->arg[0] = c->ipm_state; c->arg[1] = c->ipm_data;
  c->res[0] = c->w_new; c->res[1] = c->lam_x_new; c->res[2] = c->lam_a_new;
  if ({name}_step_ipm_finish(c->arg, c->res, c->iw, c->work, 0)) return -1;
  if (residual <= {ipm_tolerance}) return 0;
  *capped = 1;
  return 1;
}}
"""

CONTEXT_SIZE_C = """
unsigned long {name}_context_size(void) {{ return (unsigned long)sizeof({name}_context); }}
"""

MAKEFILE = """\
# {name}: the controller of {scenario}, generated by `tiremodel codegen`.
CC ?= cc
CFLAGS ?= -O2 -Wall -Werror -ffp-contract=off

all: lib{name}.a lib{name}.so

{name}.o: {name}.c {name}.h
\t$(CC) $(CFLAGS) -fPIC -c {name}.c -o $@

lib{name}.a: {name}.o
\t$(AR) rcs $@ $^

lib{name}.so: {name}.o
\t$(CC) -shared $^ -o $@ -lm

clean:
\trm -f {name}.o lib{name}.a lib{name}.so

.PHONY: all clean
"""

README = """\
# {name}: a traction-control / ABS MPC in plain C

Generated by `tiremodel codegen {scenario}` (tiremodel, CasADi {casadi}) for that scenario's tire,
vehicle and `[controller]`: {design}.

The whole control step of one sample: the slip observer, {estimator}the MPC's
bounds, rollout and real-time iteration (a sparse QP {solver}, {iterations} iteration(s) per sample, at most
{max_qp} QP iterations per sample in all), and the fallback to the shifted previous plan. C99, no Python, no CasADi runtime,
no allocation: the context holds everything.

```c
#include "{name}.h"
{name}_context ctx;          /* one per wheel, {ctx_bytes} bytes */
{name}_init(&ctx);           /* at the start of a run */
/* every {sample_ms:g} ms: */
double in[{NAME}_N_IN] = {{t, Omega, V_x, a_x, demand, N, mu_s, mu_k}};
double out[{NAME}_N_OUT];
int status = {name}_step(&ctx, in, out);   /* out[0]: the axle torque [N*m] to hold until the next sample */
```

Inputs (SI): t [s], Omega [rad/s] the wheel speed, V_x [m/s] the hub speed, a_x [m/s^2] the hub
acceleration, demand [N*m] the driver's torque (negative brakes); {known}.
Outputs: torque [N*m], mu_s_est, mu_k_est, ask (the static coefficient planned with), mu_s_lower,
mu_s_upper, V_x_hat [m/s], slipping (0/1), qp_iterations, breakaways, capped (0/1: a QP of the
sample was cut at its iteration cap; the retry may still have solved it).
Status: 0 the QP's plan, 1 the recovery move of a slipping tire, 2 the QP failed and the shifted
previous plan is applied, 3 the QP was cut at its iteration cap (the shifted plan), 4 a non-finite
input (the fallback), -1 an internal failure (the torque is not set).

Build: `make` (libraries `lib{name}.a`, `lib{name}.so`; `CFLAGS` defaults to `-O2 -Wall -Werror
-ffp-contract=off`: without fused multiply-add the results round as tiremodel's own do).
"""


def build(step: ControlStep) -> CompiledLibrary:
    """The step compiled into a shared library, from the cache when it was built before (module docstring)."""
    code = step.c_source().replace(f'#include "{step.name}.h"', step.header())
    return compile_source(step.name, code)


def export(step: ControlStep, directory: str | Path, *, scenario: str = "", design: str = "") -> list[Path]:
    """Write the controller as a C library: ``<name>.c``, ``<name>.h``, ``Makefile``, ``README.md``; the paths."""
    out = Path(directory)
    out.mkdir(parents=True, exist_ok=True)
    sizes = step._sizes()
    ctx_bytes = 8 * (2 * sizes["n_mem"] + 6 * sizes["n_w"] + 4 * sizes["n_g"] + sizes["n_p0"] + sizes["nnz_h"]
                     + sizes["nnz_a"] + sizes["n_sample"] + 8 + sizes["sz_arg"] + sizes["sz_res"]
                     + sizes["sz_iw"] + sizes["sz_w"] + 2 + 2 * sizes["n_g"]
                     + 2 * sizes["n_ipm_state"] + sizes["n_ipm_data"])
    cfg = step.mpc.config
    retry = "an interior-point method (tiremodel's mpc/ipm.py)" if cfg.cold_solver == IPM else "a cold qrqp solve"
    solver = ("solved by an interior-point method (tiremodel's mpc/ipm.py), no warm start" if cfg.qp_solver == IPM
              else f"solved by qrqp from the previous plan's warm start (at most {cfg.max_warm_iterations} "
                   f"iterations) and, when that fails, by {retry}")
    known = ("N [N], mu_s, mu_k: the true road (this is the oracle, road = \"known\")" if step.known_road
             else "N, mu_s, mu_k are not read (road = \"estimated\": the grip is estimated)")
    files = {
        f"{step.name}.c": step.c_source(),
        f"{step.name}.h": step.header(),
        "Makefile": MAKEFILE.format(name=step.name, scenario=scenario or "a scenario"),
        "README.md": README.format(
            name=step.name, NAME=step.name.upper(), scenario=scenario or "SCENARIO", casadi=ca.CasadiMeta.version(),
            design=design or "MPC", max_qp=sizes["max_qp"], iterations=sizes["iterations"], solver=solver,
            estimator="" if step.known_road else "the friction estimator, ", known=known,
            sample_ms=step.mpc.config.sample_time * 1e3, ctx_bytes=f"about {ctx_bytes}"),
    }
    paths = []
    for fname, text in files.items():
        path = out / fname
        path.write_text(text)
        paths.append(path)
    return paths


class CompiledLoop:
    """The closed loop's controller hook with the whole step compiled: sensors -> one C call -> torque.

    It stands where :class:`mpc.closed_loop.ClosedLoop` does (``loop(t,
    plant) -> torque``) and keeps the same records as a
    :class:`~mpc.traction.TractionMPC` (``records``, ``failures``,
    ``config``) and the beliefs, so the summary and the result columns are
    the same.

    Parameters
    ----------
    step : ControlStep
    sensors : Sensors
    library : str or Path, optional
        A shared library of ``step`` (e.g. one built from :func:`export`'s
        files); by default :func:`build`'s.
    """

    def __init__(self, step: ControlStep, sensors: Sensors, library: str | Path | None = None) -> None:
        self.step = step
        self.sensors = sensors
        self.config = step.mpc.config
        self.known_road = step.known_road
        path = Path(library) if library is not None else build(step).path
        self._lib = ctypes.CDLL(str(path))
        name = step.name
        size_fn = getattr(self._lib, f"{name}_context_size")
        size_fn.restype = ctypes.c_ulong
        self._ctx = ctypes.create_string_buffer(int(size_fn()) + 64)
        self._init = getattr(self._lib, f"{name}_init")
        self._init.argtypes = [ctypes.c_void_p]
        self._init.restype = None
        self._step = getattr(self._lib, f"{name}_step")
        self._step.argtypes = [ctypes.c_void_p, ctypes.c_void_p, ctypes.c_void_p]
        self._step.restype = ctypes.c_int
        self._in = np.zeros(len(INPUTS))
        self._out = np.zeros(len(OUTPUTS))
        self._args = (ctypes.addressof(self._ctx), self._in.ctypes.data, self._out.ctypes.data)
        self.reset()

    def reset(self) -> None:
        """A new run: the prior belief, no plan, no records."""
        self._init(self._args[0])
        self.records: list[SolveRecord] = []
        self.failures: list[tuple[float, str, tuple[float, float]]] = []
        self.beliefs: list[tuple[float, Belief]] = []
        self.step_times: list[float] = []
        self.step_cpu_times: list[float] = []
        self.breakaways = 0

    def __call__(self, t: float, plant: Mapping[str, float]) -> float:
        meas = self.sensors.measure(t, plant)
        nan = float("nan")
        self._in[:] = (t, meas.Omega, meas.V_x, meas.a_x, meas.demand,
                       nan if meas.N is None else meas.N, nan if meas.mu_s is None else meas.mu_s,
                       nan if meas.mu_k is None else meas.mu_k)
        start, cpu = time.perf_counter(), time.thread_time()
        code = self._step(*self._args)
        elapsed = (time.perf_counter() - start) * 1e3
        self.step_cpu_times.append((time.thread_time() - cpu) * 1e3)
        self.step_times.append(elapsed)
        if code == Status.ERROR:
            raise TireModelError(f"t = {t:.6g} s: the compiled controller's step failed inside a generated function")
        status = Status(code)
        out = self._out
        torque = float(out[0])
        text = _STATUS_TEXT[status]
        success = status in (Status.OK, Status.RECOVERY)
        if not success:
            self.failures.append((t, text, (float(out[6]), meas.Omega)))
        self.records.append(SolveRecord(t, elapsed, int(out[8]), text, success, torque, bool(out[10])))
        if not self.known_road:
            self.beliefs.append((t, Belief(*(float(v) for v in out[1:6]))))
            self.breakaways = int(out[9])
        return torque


_STATUS_TEXT = {Status.OK: "success", Status.RECOVERY: "recovery", Status.FALLBACK: "QP failed: the shifted plan",
                Status.CAPPED: "Maximum number of iterations reached", Status.INVALID: "non-finite measurement"}
