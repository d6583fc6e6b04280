"""The compiled control step (mpc.compiled) against the Python reference, its C export, and the QP cap.

Each compiled configuration costs a few seconds of C compilation, once: the
library cache lives in a directory of this test session.
"""

from __future__ import annotations

import dataclasses
import shutil
import subprocess
from pathlib import Path

import numpy as np
import pytest

from mpc.closed_loop import belief_columns, build_controller, build_step, simulate_closed_loop
from mpc.compiled import CompiledLoop, build
from mpc.traction import MPCConfig, TractionMPC
from scenarios.cli import main
from scenarios.expect import check_expectations
from scenarios.format import load_scenario
from scenarios.library import library_path
from scenarios.reading import read_toml
from tiremodel import Tire
from tiremodel.runner import build_simulator

from scenario_data import dump_toml

pytestmark = pytest.mark.skipif(shutil.which("cc") is None, reason="needs a C compiler")

CASES = {
    "traction-estimated": "traction/launch_snow_mpc_high.toml",
    "abs-known": "braking/abs_wet_mpc_known.toml",
    "abs-estimated-noise": "braking/abs_dry_mpc_high_noise.toml",
}


@pytest.fixture(scope="module", autouse=True)
def cache(tmp_path_factory):
    mp = pytest.MonkeyPatch()
    mp.setenv("TIREMODEL_CACHE_DIR", str(tmp_path_factory.mktemp("compiled")))
    yield
    mp.undo()


def _scenario(name: str, **controller):
    scn = load_scenario(library_path(CASES[name]))
    return dataclasses.replace(scn, controller={**scn.controller, **controller})


@pytest.fixture(scope="module")
def runs():
    """Each case run by both implementations, in closed loop against the hybrid IDAS plant."""
    out = {}
    for name in CASES:
        out[name] = (simulate_closed_loop(_scenario(name, implementation="python")),
                     simulate_closed_loop(_scenario(name, implementation="compiled")))
    return out


@pytest.mark.parametrize("name", list(CASES))
def test_compiled_step_gives_the_python_torque_over_a_closed_loop_run(runs, name):
    (ref, s_ref), (fast, s_fast) = runs[name]
    assert len(ref) == len(fast)
    np.testing.assert_allclose(fast.signals["T"], ref.signals["T"], rtol=0, atol=1e-9)
    np.testing.assert_allclose(fast.signals["V_x"], ref.signals["V_x"], rtol=0, atol=1e-9)
    for col in ("mu_s_est", "mu_k_est"):
        if col in ref.signals:
            np.testing.assert_allclose(fast.signals[col], ref.signals[col], rtol=0, atol=1e-9)
    assert s_fast["steps"] == s_ref["steps"] > 100
    assert (s_fast["failures"], s_fast["capped"]) == (s_ref["failures"], s_ref["capped"])
    assert s_fast["qp_iterations"] == s_ref["qp_iterations"]
    assert s_fast.get("belief") == pytest.approx(s_ref.get("belief"))
    assert s_fast["design"].endswith("compiled") and s_ref["design"].endswith("python")


@pytest.mark.parametrize("name", list(CASES))
def test_compiled_step_meets_the_scenario_expectations(runs, name):
    scn = _scenario(name)
    ok, lines = check_expectations(runs[name][1][0], scn.expect, scn.file)
    assert ok, lines


def test_a_second_build_of_the_same_configuration_does_not_compile(runs):
    step, _ = build_step(_scenario("abs-known"))
    first = build(step)
    again = build(build_step(_scenario("abs-known"))[0])
    assert again.path == first.path and not again.compiled
    other = build(build_step(_scenario("abs-known", horizon=12))[0])
    assert other.path != first.path


@pytest.mark.parametrize("solver", [{"qp_solver": "ipm"}, {"qp_retry": "qrqp"}], ids=["ipm-only", "qrqp-retry"])
def test_every_qp_solver_choice_gives_the_same_torques_in_both_implementations(solver):
    (ref, s_ref), (fast, s_fast) = (simulate_closed_loop(_scenario("abs-estimated-noise", implementation=i, **solver))
                                    for i in ("python", "compiled"))
    np.testing.assert_allclose(fast.signals["T"], ref.signals["T"], rtol=0, atol=1e-9)
    assert (s_fast["failures"], s_fast["capped"], s_fast["qp_iterations"]) == \
        (s_ref["failures"], s_ref["capped"], s_ref["qp_iterations"])


def test_the_interior_point_retry_solves_what_the_warm_start_cannot(runs):
    # on noisy sensors some warm starts stall; the interior point answers every one of them
    _, summary = runs["abs-estimated-noise"][0]
    assert summary["capped"] > 0  # warm starts cut at max_warm_iterations
    assert summary["failures"] == 0
    assert summary["qp_iterations"]["max"] <= MPCConfig().max_warm_iterations + 20


# -- the QP cap ------------------------------------------------------------------------------
def test_a_qp_cut_at_its_cap_applies_the_shifted_plan_and_is_counted():
    scn = _scenario("traction-estimated")
    tire = Tire(scn.tire)
    normal = TractionMPC(tire, scn.vehicle, MPCConfig(horizon=10))
    capped = TractionMPC(tire, scn.vehicle, MPCConfig(horizon=10, max_qp_iterations=1))
    N = scn.vehicle.mass * 9.80665
    V, M = 3.0, (0.3, 0.2)
    W = V / scn.tire.tire_radius
    normal(0.0, V_x=V, Omega=W, demand=300.0, N=N, M=M)  # a plan that tracks a demand the road carries
    assert normal.records[-1].success
    plan = normal._w[20:30]  # the torques of the stored plan
    capped.memory = normal.memory.copy()  # the same plan, and a solver allowed one iteration
    # the driver asks for more than the road carries: the torque bound becomes active, a QP of several iterations
    T = capped(0.01, V_x=V, Omega=W, demand=1460.0, N=N, M=M)
    normal(0.01, V_x=V, Omega=W, demand=1460.0, N=N, M=M)
    assert normal.records[-1].success and normal.records[-1].iterations > 1
    rec = capped.records[-1]
    assert rec.capped and not rec.success and rec.status == "Maximum number of iterations reached"
    assert rec.iterations == 1  # the sample's whole budget: no cold retry is left
    lo, hi = capped.torque_bounds(V, 1460.0, N, M)
    assert hi < 1460.0
    assert T == pytest.approx(min(max(plan[1], lo), hi), abs=1e-12)
    assert capped.failures[-1][0] == 0.01


@pytest.mark.parametrize("implementation", ["python", "compiled"])
def test_a_stalling_qp_is_cut_at_its_cap_in_closed_loop(implementation):
    scn = _scenario("abs-known", max_qp_iterations=3, implementation=implementation)
    _, summary = simulate_closed_loop(scn)
    assert summary["capped"] > 0
    assert summary["failures"] >= 1
    assert summary["qp_iterations"]["max"] <= 3  # the sample's budget, warm start and cold retry together


def test_the_cap_gives_the_same_fallbacks_in_both_implementations():
    (ref, s_ref), (fast, s_fast) = (simulate_closed_loop(_scenario("abs-known", max_qp_iterations=3,
                                                                   implementation=i)) for i in ("python", "compiled"))
    assert s_ref["capped"] == s_fast["capped"] > 0 and s_ref["failures"] == s_fast["failures"]
    np.testing.assert_allclose(fast.signals["T"], ref.signals["T"], rtol=0, atol=1e-9)


# -- the C export ----------------------------------------------------------------------------
@pytest.fixture(scope="module")
def exported(tmp_path_factory):
    out = tmp_path_factory.mktemp("codegen")
    src = library_path(CASES["traction-estimated"])
    assert main(["codegen", str(src), "--out", str(out), "--name", "tc_mpc"]) == 0
    return out


def test_codegen_writes_a_self_contained_library(exported):
    names = sorted(p.name for p in exported.iterdir())
    assert names == ["Makefile", "README.md", "tc_mpc.c", "tc_mpc.h"]
    code = (exported / "tc_mpc.c").read_text()
    includes = {line.split()[1] for line in code.splitlines() if line.startswith("#include")}
    standard_c = {"<math.h>", "<string.h>", "<stdlib.h>", "<stdio.h>", "<float.h>", "<stdarg.h>", "<stddef.h>",
                  "<limits.h>", "<stdint.h>"}
    assert includes <= standard_c | {'"tc_mpc.h"'}, includes  # the C library only: no CasADi, no Python
    header = (exported / "tc_mpc.h").read_text()
    assert "int tc_mpc_step(tc_mpc_context *ctx" in header and "void tc_mpc_init(tc_mpc_context *ctx)" in header


def test_codegen_output_compiles_warning_free_and_reproduces_the_python_torques(exported, runs):
    done = subprocess.run(["make", "CC=cc", "CFLAGS=-O2 -Wall -Werror -ffp-contract=off"], cwd=exported,
                          capture_output=True, text=True)
    assert done.returncode == 0, done.stderr
    assert "warning" not in done.stderr.lower()
    lib = exported / "libtc_mpc.so"
    scn = _scenario("traction-estimated")
    step, _ = build_step(scn, "tc_mpc")
    loop, _, sample_time, _ = build_controller(scn)  # the reference's sensors, freshly seeded
    c_loop = CompiledLoop(step, loop.sensors, library=lib)
    sim = build_simulator(scn)
    result = sim.run(scn.initial, scn.inputs, scn.stop_time, scn.output_step, controller=c_loop,
                     sample_time=sample_time)
    ref = runs["traction-estimated"][0][0]
    np.testing.assert_allclose(result.signals["T"], ref.signals["T"], rtol=0, atol=1e-9)
    result.signals.update(belief_columns(c_loop.beliefs, result.t))  # (as simulate_closed_loop adds them)
    np.testing.assert_allclose(result.signals["mu_s_est"], ref.signals["mu_s_est"], rtol=0, atol=1e-12)
    ok, lines = check_expectations(result, scn.expect, scn.file)
    assert ok, lines


def test_the_exported_library_runs_from_a_c_harness(exported, tmp_path):
    harness = tmp_path / "harness.c"
    harness.write_text("""
#include <stdio.h>
#include "tc_mpc.h"
int main(void) {
  static tc_mpc_context ctx;
  double in[TC_MPC_N_IN] = {0.0, 0.0, 0.0, 0.0, 1460.0, 0.0, 0.0, 0.0}, out[TC_MPC_N_OUT];
  int k, status = 0;
  tc_mpc_init(&ctx);
  for (k = 0; k < 5; ++k) { in[0] = 0.01 * k; status = tc_mpc_step(&ctx, in, out); }
  printf("%d %.17g %.17g\\n", status, out[0], out[1]);
  return 0;
}
""")
    exe = tmp_path / "harness"
    done = subprocess.run(["cc", "-O2", "-Wall", "-Werror", "-ffp-contract=off", f"-I{exported}", str(harness),
                           str(exported / "tc_mpc.c"), "-lm", "-o", str(exe)], capture_output=True, text=True)
    assert done.returncode == 0, done.stderr
    status, torque, mu_s = subprocess.run([str(exe)], capture_output=True, text=True, check=True).stdout.split()
    assert int(status) in (0, 1) and 0.0 < float(torque) <= 1460.0 and float(mu_s) > 0


# -- bad input -------------------------------------------------------------------------------
@pytest.mark.parametrize("controller, words", [
    ({"implementation": "fortran"}, ["controller.implementation", "fortran"]),
    ({"implementation": "compiled", "qp_solver": "osqp"}, ["controller.qp_solver", "qrqp", "ipm"]),
    ({"qp_retry": "osqp"}, ["controller.qp_retry", "ipm"]),
    ({"max_warm_iterations": 0}, ["controller.max_warm_iterations", "whole number"]),
    ({"implementation": "compiled", "max_solve_time": "1 ms"}, ["controller.max_solve_time"]),
    ({"max_qp_iterations": 0}, ["controller.max_qp_iterations", "whole number"]),
    ({"max_qp_iterations": 2.5}, ["controller.max_qp_iterations"]),
], ids=["unknown-implementation", "compiled-osqp", "unknown-retry", "warm-zero", "compiled-wall-clock-budget",
        "cap-zero", "cap-fraction"])
def test_bad_compiled_settings_are_one_line_naming_the_key(tmp_path, capsys, controller, words):
    path = tmp_path / "bad.toml"
    path.write_text(_scenario_toml(**controller))
    code = main(["simulate", str(path), "--out", str(tmp_path / "r.csv")])
    err = capsys.readouterr().err.strip()
    assert code == 2 and len(err.splitlines()) == 1, err
    for w in words:
        assert w in err, err
    assert not (tmp_path / "r.csv").exists()


def test_codegen_refuses_what_it_cannot_export(tmp_path, capsys):
    pi = library_path("traction/launch_snow_pi.toml")
    assert main(["codegen", str(pi), "--out", str(tmp_path / "c")]) == 2
    assert "controller.type" in capsys.readouterr().err
    src = library_path(CASES["traction-estimated"])
    assert main(["codegen", str(src), "--out", str(tmp_path / "c"), "--name", "1st"]) == 2
    assert "--name" in capsys.readouterr().err


def test_no_compiler_is_one_clear_error(tmp_path, capsys, monkeypatch):
    monkeypatch.setenv("CC", "no-such-cc")
    monkeypatch.setenv("TIREMODEL_CACHE_DIR", str(tmp_path / "empty-cache"))
    data = _scenario_toml(implementation="compiled")
    path = tmp_path / "s.toml"
    path.write_text(data)
    assert main(["simulate", str(path), "--out", str(tmp_path / "r.csv")]) == 2
    err = capsys.readouterr().err.strip()
    assert "no-such-cc" in err and "controller.implementation" in err and len(err.splitlines()) == 1


def _scenario_toml(**controller) -> str:
    data = read_toml(library_path(CASES["traction-estimated"]))
    data["controller"].update(controller)
    return dump_toml(data)


def test_the_exported_readme_and_makefile_name_the_scenario(exported):
    readme = (exported / "README.md").read_text()
    assert "launch_snow_mpc_high.toml" in readme and "tc_mpc_step" in readme
    assert "lib tc_mpc" not in readme and Path(exported / "Makefile").read_text().startswith("# tc_mpc")
