"""The compiled kernels (tiremodel.kernels): the same numbers as CasADi's VM, one library per plant structure,
and a run that still works without a C compiler."""

from __future__ import annotations

import shutil
from pathlib import Path

import casadi as ca
import numpy as np
import pytest

from quarter_car import TRACTION, VEHICLE
from tiremodel import Profile, QuarterCar, Tire, TireParameters, VehicleParameters
from tiremodel.hybrid import HybridSimulator, InitialState, SolverOptions
from tiremodel import kernels
from tiremodel.kernels import CompiledKernel, VMKernel, build_kernels, lift_constants
from tiremodel.modes import BrakeState, TireMode

HAVE_CC = shutil.which("cc") is not None
needs_cc = pytest.mark.skipif(not HAVE_CC, reason="no C compiler")


def _plant(mu_s: float = 0.9, mu_k: float = 0.7, mass: float = 400.0) -> tuple[QuarterCar, TireParameters]:
    params = TireParameters(static_friction_coefficient=mu_s, kinetic_friction_coefficient=mu_k,
                            initial_traction_state=TRACTION, enable_resistance=True)
    return QuarterCar(Tire(params), VehicleParameters(mass=mass, wheel_inertia=1.2, drag_area=0.5)), params


def _points(n: int, nx: int, mode: int, brake: int, i_mode: int, i_brake: int) -> np.ndarray:
    rng = np.random.default_rng(7)
    X = np.asfortranarray(rng.uniform(-30.0, 30.0, (nx, n)))
    X[i_mode], X[i_brake] = mode, brake
    return X


def test_lifted_function_equals_the_original_and_names_no_parameter_value() -> None:
    x = ca.SX.sym("x", 2)
    f = ca.Function("f", [x], [ca.if_else(x[0] > 0.3, 2.5 * ca.sin(x[1]) + 1e3, ca.fmax(x[0], -1.25)), x[0] * 3.5])
    g, c = lift_constants(f)
    assert sorted(c.tolist()) == sorted([0.3, 2.5, 1e3, -1.25, 3.5])
    for point in ([1.0, 2.0], [-3.0, 0.5], [0.3, -1.0]):
        assert [float(v) for v in g(point, c)] == [float(v) for v in f(point)]
    h, _ = lift_constants(ca.Function("f", [x], [ca.if_else(x[0] > 0.7, 1.5 * ca.sin(x[1]) + 9.0,
                                                            ca.fmax(x[0], -2.0)), x[0] * 0.5]))
    code = ca.CodeGenerator("a.c")
    code.add(g)
    other = ca.CodeGenerator("a.c")
    other.add(h)
    assert code.dump() == other.dump()  # only the values differ: the same C


@needs_cc
@pytest.mark.parametrize("mode", [int(m) for m in TireMode])
@pytest.mark.parametrize("brake", [int(b) for b in BrakeState])
@pytest.mark.parametrize("n", [37, 200])  # through the kernel's buffers, and in place
def test_compiled_guards_equal_the_vm(mode: int, brake: int, n: int) -> None:
    plant, params = _plant()
    sim = HybridSimulator(plant.build(), params)
    f = sim.machine.guard_min(mode, brake)
    compiled = build_kernels("test_guards", {"g": f}, build_after=1)["g"]
    vm = build_kernels("test_guards", {"g": f}, compiled=False)["g"]
    assert isinstance(compiled, CompiledKernel) and isinstance(vm, VMKernel)
    X = _points(n, sim.nx, mode, brake, sim.machine.i_mode, sim.machine.i_brake)
    t = np.linspace(0.0, 1.0, n)
    U = np.array([300.0, 50.0, 3900.0, 0.0, 0.0, 0.0, 0.0, 0.0, 1e30, -1e30])
    offsets = np.zeros(len(sim.machine.specs))
    for a, b in zip(compiled(n, t, X, U, offsets), vm(n, t, X, U, offsets)):
        np.testing.assert_allclose(a, b, rtol=1e-13, atol=1e-13)
    # one point at a time gives the same as the batch
    one = compiled(1, t[5], X[:, 5], U, offsets)
    np.testing.assert_allclose(one[0][0, 0], compiled(n, t, X, U, offsets)[0][0, 5], rtol=1e-15)


@needs_cc
def test_a_structure_is_compiled_when_used_again_and_values_share_its_library(
        monkeypatch: pytest.MonkeyPatch, tmp_path: Path) -> None:
    monkeypatch.setenv("TIREMODEL_CACHE_DIR", str(tmp_path))
    monkeypatch.setattr(kernels, "BUILD_AFTER", 2)
    kinds, libraries = [], set()
    for mu_s, mu_k, mass in ((0.9, 0.7, 400.0), (0.3, 0.2, 1234.5), (1.1, 1.05, 80.0), (0.5, 0.45, 1000.0)):
        plant, params = _plant(mu_s, mu_k, mass)
        kernel = HybridSimulator(plant.build(), params)._kernels["outputs"]
        kinds.append(type(kernel))
        if isinstance(kernel, CompiledKernel):
            libraries.add(kernel.library)
    # the first plant of the structure runs on the VM, the second compiles it, the others load it
    assert kinds == [VMKernel, CompiledKernel, CompiledKernel, CompiledKernel]
    assert len(libraries) == 1 and len(list(tmp_path.glob("*/*.so"))) == 1


def test_kernel_refuses_an_argument_of_the_wrong_size() -> None:
    x = ca.SX.sym("x", 2)
    k = build_kernels("test_size", {"f": ca.Function("f_size", [x], [x * 2.0])}, build_after=1)["f"]
    with pytest.raises(ValueError, match="argument 0 has 3 values"):
        k(2, np.zeros(3))


def _run(sim: HybridSimulator):
    torque = Profile((0.0, 0.5, 1.0, 1.2), (0.0, 2500.0, 2500.0, -3000.0))
    return sim.run(InitialState(15.0), {"T": torque, "N": Profile.constant(VEHICLE.mass * 9.80665)},
                   t_end=2.0, dt_out=1e-3)


@pytest.mark.parametrize("how", ["no compiler on PATH", "compiled=False"])
def test_a_run_without_a_compiler_is_the_compiled_run(how: str, monkeypatch: pytest.MonkeyPatch,
                                                       tmp_path: Path) -> None:
    plant, params = _plant()
    model = plant.build()
    with monkeypatch.context() as m:
        m.setattr(kernels, "BUILD_AFTER", 1)
        compiled = HybridSimulator(model, params)
    if HAVE_CC:
        assert all(isinstance(k, CompiledKernel) for k in compiled._kernels.values())
    reference = _run(compiled)
    if how == "no compiler on PATH":
        monkeypatch.setenv("CC", str(tmp_path / "no-such-cc"))
        monkeypatch.setenv("TIREMODEL_CACHE_DIR", str(tmp_path / "empty-cache"))
        sim = HybridSimulator(model, params)
    else:
        sim = HybridSimulator(model, params, SolverOptions(compiled=False))
    assert all(isinstance(k, VMKernel) for k in sim._kernels.values())
    res = _run(sim)
    assert len(res.mode_changes) == len(reference.mode_changes) >= 2  # breakaway and a slip reversal
    np.testing.assert_array_equal(res.t, reference.t)
    np.testing.assert_array_equal(res.mode, reference.mode)
    for name in ("V_x", "Omega", "F_x", "E_stored"):
        np.testing.assert_allclose(getattr(res, name), getattr(reference, name), rtol=1e-12, atol=1e-9)


@needs_cc
def test_a_structurally_sparse_output_comes_out_dense() -> None:
    x = ca.SX.sym("x", 2)
    out = ca.SX(3, 1)
    out[0], out[2] = x[0] * 1.5, ca.sin(x[1])
    f = ca.Function("f_sparse_out", [x], [out])
    assert f.sparsity_out(0).nnz() == 2
    k = build_kernels("test_sparse", {"f": f}, build_after=1)["f"]
    assert isinstance(k, CompiledKernel)
    points = np.array([[1.0, 2.0], [-3.0, 0.5]]).T  # two points as columns
    np.testing.assert_array_equal(k(2, points)[0], np.array([[1.5, -4.5], [0.0, 0.0], [np.sin(2.0), np.sin(0.5)]]))
