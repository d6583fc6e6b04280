"""The simulator's hot CasADi functions evaluated over a batch of points, compiled to C when a compiler is there.

A :class:`Kernel` evaluates one CasADi function at ``n`` points in one call:
each argument is either given per point (a column per point, column-major) or
shared by all points (a flat array). :func:`build_kernels` makes a set of them:

- **compiled:** every numeric constant of each function's algorithm is lifted
  into one extra input (:func:`lift_constants`), so the generated C depends on
  the plant's *structure* (its options and which terms it has), not on its
  parameter values; the functions and a small loop over the points
  (:func:`batch_driver`) are compiled into one library by
  :func:`tiremodel.compiler.compile_library`, which caches it on disk by a hash
  of the code. Every scenario of the same structure shares that library; a
  scenario's own values are passed in at each call. The loop is called through
  ``ctypes`` (a few microseconds a call, some 40 to 60 ns a point for the
  guards with their rates and for the outputs). A structure is compiled only
  once it has been asked for :data:`BUILD_AFTER` times on the machine.
- **CasADi's VM:** without a C compiler (or with ``compiled=False``, or
  before a structure is due), the same interface evaluates ``Function.map``
  over blocks of points through :class:`~tiremodel.fastcall.BufferedFunction`
  (0.4 to 0.8 us a point).

Both give the same numbers to rounding (the tests compare them).
"""

from __future__ import annotations

import ctypes
import hashlib
import os
from collections import Counter
from collections.abc import Hashable, Iterable, Mapping, Sequence
from pathlib import Path
from typing import TypeVar

import casadi as ca
import numpy as np

from .compiler import CompilerError, compile_library, count_request
from .fastcall import BufferedFunction

ArrayLike = np.ndarray | float | Sequence[float]
K = TypeVar("K", bound=Hashable)

__all__ = ["Kernel", "CompiledKernel", "VMKernel", "build_kernels", "call_size", "lift_constants", "batch_driver"]

_BLOCK = 1024
"""Points per call of a mapped function on CasADi's VM."""

_IN_PLACE = 64
"""From this many points on, a compiled kernel reads its arguments and writes its results in place (no copies)."""


def lift_constants(f: ca.Function) -> tuple[ca.Function, np.ndarray]:
    """``f`` rebuilt with every use of a numeric constant in its algorithm as an element of a last input ``c``.

    Returns ``(g, c)`` with ``g(*args, c) == f(*args)``: ``g``'s code names no
    parameter value, so functions that differ only in their constants generate
    the same C. Each *use* of a constant gets its own element: CasADi shares a
    constant node between the expressions that happen to hold the same value
    (an integer mass and an integer torque, say), and lifting per node would
    make the code depend on such coincidences.

    Raises
    ------
    ValueError
        ``f`` is not an SX function, or calls another function (not lifted).
    """
    if not f.is_a("SXFunction"):
        raise ValueError(f"{f.name()}: only SX functions have their constants lifted")
    if not all(f.sparsity_in(i).is_dense() for i in range(f.n_in())):
        raise ValueError(f"{f.name()}: the batch loop reads dense inputs only")
    ins = [ca.SX.sym(f.name_in(i), f.sparsity_in(i)) for i in range(f.n_in())]
    outs: list[list[ca.SX]] = [[ca.SX(0.0)] * f.nnz_out(j) for j in range(f.n_out())]
    work: dict[int, ca.SX] = {}
    constant: dict[int, float] = {}  # work slots that hold a constant, and its value
    consts: list[float] = []
    syms: list[ca.SX] = []

    def read(slot: int) -> ca.SX:
        if slot in constant:
            sym = ca.SX.sym(f"c{len(consts)}")
            consts.append(constant[slot])
            syms.append(sym)
            return sym
        return work[slot]

    op_const, op_input, op_output = ca.OP_CONST, ca.OP_INPUT, ca.OP_OUTPUT
    for k in range(f.n_instructions()):
        op = f.instruction_id(k)
        i, o = f.instruction_input(k), f.instruction_output(k)
        if op == op_const:
            constant[o[0]] = f.instruction_constant(k)
            continue
        if op == op_output:
            outs[o[0]][o[1]] = read(i[0])
            continue
        if op == op_input:
            value = ins[i[0]].nz[i[1]]
        elif op in (ca.OP_PARAMETER, ca.OP_CALL):
            raise ValueError(f"{f.name()}: instruction {op} (a free parameter or a call) cannot be lifted")
        elif len(i) == 1:
            value = ca.SX.unary(op, read(i[0]))
        else:
            value = ca.SX.binary(op, read(i[0]), read(i[1]))
        constant.pop(o[0], None)
        work[o[0]] = value
    c_in = ca.vertcat(*syms) if syms else ca.SX(0, 1)
    # dense outputs: the batch loop writes every element of each (a structural zero as 0)
    res = [ca.densify(ca.SX(f.sparsity_out(j), ca.vertcat(*outs[j])) if outs[j] else ca.SX(f.sparsity_out(j)))
           for j in range(f.n_out())]
    g = ca.Function(f.name(), [*ins, c_in], res, [*f.name_in(), "c"], f.name_out())
    return g, np.array(consts, dtype=float)


def batch_driver(name: str) -> str:
    """C source of ``<name>_batch``: CasADi's generated ``name`` evaluated at ``n`` points.

    ``int name_batch(long n, const double** in, const long* in_stride, double** out, const long* out_stride)``:
    point k reads input i at ``in[i] + k * in_stride[i]`` (stride 0: shared) and
    writes output j at ``out[j] + k * out_stride[j]``; nonzero if the function
    failed at a point.
    """
    return f"""
typedef long long int casadi_int;
extern int {name}(const double** arg, double** res, casadi_int* iw, double* w, int mem);
extern int {name}_work(casadi_int* sz_arg, casadi_int* sz_res, casadi_int* sz_iw, casadi_int* sz_w);
extern casadi_int {name}_n_in(void);
extern casadi_int {name}_n_out(void);
int {name}_batch(long n, const double** in, const long* in_stride, double** out, const long* out_stride) {{
  casadi_int sz_arg, sz_res, sz_iw, sz_w, i, n_in = {name}_n_in(), n_out = {name}_n_out();
  long k;
  {name}_work(&sz_arg, &sz_res, &sz_iw, &sz_w);
  const double* arg[sz_arg + 1];
  double* res[sz_res + 1];
  casadi_int iw[sz_iw + 1];
  double w[sz_w + 1];
  for (k = 0; k < n; ++k) {{
    for (i = 0; i < n_in; ++i) arg[i] = in[i] + k * in_stride[i];
    for (i = 0; i < n_out; ++i) res[i] = out[i] + k * out_stride[i];
    if ({name}(arg, res, iw, w, 0)) return 1;
  }}
  return 0;
}}
"""


class Kernel:
    """One CasADi function at ``n`` points per call (see the module docstring).

    Call with ``n`` and the function's arguments in order: an argument with
    ``n`` times the input's values (shape ``(numel, n)``, column-major, or
    ``(n,)`` for a scalar input) is per point, one with the input's values is
    shared by all points. Returns each output as a new array ``(numel, n)``.
    """

    compiled = False

    def __init__(self, f: ca.Function) -> None:
        self.function = f
        self.numel_in = [f.sparsity_in(i).numel() for i in range(f.n_in())]
        self.numel_out = [f.sparsity_out(j).numel() for j in range(f.n_out())]

    def __call__(self, n: int, *args: ArrayLike) -> list[np.ndarray]:  # pragma: no cover - abstract
        raise NotImplementedError


class CompiledKernel(Kernel):
    """A kernel whose loop over the points runs in the compiled library.

    The arguments are copied into buffers owned by the kernel (their addresses
    are handed to the library once, when the buffers grow), which is what
    keeps a call of one point at a few microseconds.
    """

    compiled = True
    library: Path
    """The shared library the kernel's code is in."""

    def __init__(self, f: ca.Function, library: Path, cdll: ctypes.CDLL, constants: np.ndarray) -> None:
        super().__init__(f)
        self.library = library
        self._cdll = cdll
        self._fn = getattr(cdll, f"{f.name()}_batch")
        self._fn.restype = ctypes.c_int
        self._fn.argtypes = [ctypes.c_long, ctypes.c_void_p, ctypes.c_void_p, ctypes.c_void_p, ctypes.c_void_p]
        n_in = f.n_in() + 1
        self._in = (ctypes.c_void_p * n_in)()
        self._in_stride = (ctypes.c_long * n_in)()
        self._out = (ctypes.c_void_p * f.n_out())()
        self._out_stride = (ctypes.c_long * f.n_out())(*self.numel_out)
        self._c = np.array(constants if len(constants) else [0.0], dtype=float)
        self._in[n_in - 1] = self._c.ctypes.data
        # the pointer arrays of an in-place call (the arguments' own addresses written in at each call)
        self._ip_in = (ctypes.c_void_p * n_in)()
        self._ip_in[n_in - 1] = self._c.ctypes.data
        self._ip_stride = (ctypes.c_long * n_in)()
        self._ip_out = (ctypes.c_void_p * f.n_out())()
        self._ip_ptrs = [ctypes.c_void_p(ctypes.addressof(a)) for a in (self._ip_in, self._ip_stride, self._ip_out,
                                                                        self._out_stride)]
        self._cap = 0
        self._bufs_in: list[np.ndarray] = []
        self._bufs_out: list[np.ndarray] = []
        self._grow(1)

    def _grow(self, n: int) -> None:
        self._cap = n
        self._bufs_in = [np.zeros(numel * n) for numel in self.numel_in]
        self._bufs_out = [np.zeros(numel * n) for numel in self.numel_out]
        for i, b in enumerate(self._bufs_in):
            self._in[i] = b.ctypes.data
        for j, b in enumerate(self._bufs_out):
            self._out[j] = b.ctypes.data
        # the pointer arrays as c_void_p once: ctypes converts these at a call without looking at the arrays
        self._ptrs = [ctypes.c_void_p(ctypes.addressof(a)) for a in (self._in, self._in_stride, self._out,
                                                                     self._out_stride)]

    def __call__(self, n: int, *args: ArrayLike) -> list[np.ndarray]:
        if n >= _IN_PLACE:
            return self._in_place(n, args)
        if n > self._cap:
            self._grow(max(n, 2 * self._cap))
        strides, bufs, numels = self._in_stride, self._bufs_in, self.numel_in
        for i, a in enumerate(args):
            numel = numels[i]
            if type(a) is float and numel == 1:  # a scalar shared by the points
                bufs[i][0] = a
                strides[i] = 0
                continue
            a = a if type(a) is np.ndarray else np.asarray(a, dtype=float)
            k = a.size
            if k == numel:
                strides[i] = 0
            elif k == numel * n:
                strides[i] = numel
            else:
                _per_point(a, numel, n, self.function.name(), i)  # raises
            bufs[i][:k] = a.ravel(order="F") if a.ndim > 1 else a
        if self._fn(n, *self._ptrs):
            raise RuntimeError(f"{self.function.name()} failed")
        return [b[: numel * n].copy().reshape(numel, n, order="F") for b, numel in zip(self._bufs_out, self.numel_out)]

    def _in_place(self, n: int, args: tuple[ArrayLike, ...]) -> list[np.ndarray]:
        """A call of many points: the library reads the arguments and writes the results where they are."""
        name = self.function.name()
        ptrs, strides = self._ip_in, self._ip_stride
        flats = []
        for i, (a, numel) in enumerate(zip(args, self.numel_in)):
            f = a if type(a) is np.ndarray and a.flags.f_contiguous and a.dtype == np.float64 else \
                np.asfortranarray(a, dtype=float)
            strides[i] = numel if _per_point(f, numel, n, name, i) else 0
            ptrs[i] = f.ctypes.data
            flats.append(f)  # (alive until the call returns)
        outs = [np.empty((numel, n), order="F") for numel in self.numel_out]
        for j, o in enumerate(outs):
            self._ip_out[j] = o.ctypes.data
        if self._fn(n, *self._ip_ptrs):
            raise RuntimeError(f"{name} failed")
        return outs


class VMKernel(Kernel):
    """A kernel on CasADi's VM: ``Function.map`` over blocks of points, through buffers."""

    def __init__(self, f: ca.Function) -> None:
        super().__init__(f)
        self._maps: dict[int, BufferedFunction] = {}

    def _mapped(self, size: int) -> BufferedFunction:
        g = self._maps.get(size)
        if g is None:
            g = self._maps[size] = BufferedFunction(self.function.map(size, "serial") if size > 1 else self.function)
        return g

    def __call__(self, n: int, *args: ArrayLike) -> list[np.ndarray]:
        arrays = [np.asfortranarray(a, dtype=float) for a in args]
        per_point = [_per_point(a, numel, n, self.function.name(), i)
                     for i, (a, numel) in enumerate(zip(arrays, self.numel_in))]
        outs = [np.empty((numel, n), order="F") for numel in self.numel_out]
        for a in range(0, n, _BLOCK):
            b = min(n, a + _BLOCK)
            size = call_size(b - a, up=True)
            g = self._mapped(size)
            for i, (arr, pp, numel) in enumerate(zip(arrays, per_point, self.numel_in)):
                view = g.arg(i).reshape(numel, size, order="F")
                if pp:
                    cols = arr.reshape(numel, n, order="F")
                    view[:, : b - a] = cols[:, a:b]
                    view[:, b - a:] = cols[:, b - 1:b]  # a short block repeats its last point
                else:
                    view[:, :] = arr.reshape(numel, 1, order="F")
            for o, res in zip(outs, g.evaluate()):
                o[:, a:b] = res.reshape(o.shape[0], size, order="F")[:, : b - a]
        return outs


def _per_point(a: np.ndarray, numel: int, n: int, name: str, i: int) -> bool:
    """Whether argument ``a`` holds a value per point (else it is shared); a ValueError if it is neither."""
    if n > 1 and a.size == numel * n:
        return True
    if a.size == numel:
        return False
    raise ValueError(f"{name}: argument {i} has {a.size} values, expected {numel} or {numel} per point at {n} points")


def call_size(n: int, up: bool = False) -> int:
    """``n`` rounded to one of few sizes, down or ``up``: 1..16, then 8 sizes an octave (16, 18, 20, .. 30, 32, 36, ..).

    Mapped functions (and the simulator's integrators) are built once per
    size; a size up is at most an eighth larger.
    """
    if n <= 16:
        return n
    q = 1 << (n.bit_length() - 4)  # n has 4 significant bits in steps of q
    return -(-n // q) * q if up else n // q * q


BUILD_AFTER = int(os.environ.get("TIREMODEL_BUILD_AFTER", "3"))
"""A plant structure is compiled the third time a simulator of it is built on this machine (the first two
run on CasADi's VM): a compile costs about a second, which a one-off scenario never earns back, while a
sweep or a scenario run again compiles its structure once. (In five of this project's test files, 40 % of the
structures are built once and 60 % twice or less.) ``$TIREMODEL_BUILD_AFTER`` sets another count (1: at once)."""


def build_kernels(name: str, functions: Mapping[K, ca.Function], compiled: bool = True,
                  build_after: int | None = None) -> dict[K, Kernel]:
    """Kernels of ``functions`` (keyed as given), compiled into one cached library when possible.

    Parameters
    ----------
    name : str
        Base name of the library (a C identifier).
    functions : mapping to casadi.Function
        SX functions with dense inputs and outputs; each function's name must be unique.
    compiled : bool
        False: always CasADi's VM.
    build_after : int, optional
        Compile from the ``build_after``-th time functions of this structure
        are asked for on this machine on (counted by
        :func:`tiremodel.compiler.count_request` under a fingerprint of their
        sizes, which costs nothing to take: before that, nothing is lifted or
        generated); 1: at once; default :data:`BUILD_AFTER`.

    Without a C compiler, when compilation fails or is deferred, the kernels run on CasADi's VM.
    """
    after = BUILD_AFTER if build_after is None else build_after
    if compiled and (after <= 1 or count_request(name, _fingerprint(functions.values())) >= after):
        try:
            lifted = {key: lift_constants(f) for key, f in functions.items()}
            names = [g.name() for g, _ in lifted.values()]
            lib = compile_library(name, [g for g, _ in lifted.values()],
                                  extra_sources=["".join(batch_driver(n) for n in names)])
            cdll = ctypes.CDLL(str(lib.path))
            return {key: CompiledKernel(functions[key], lib.path, cdll, c) for key, (g, c) in lifted.items()}
        except (CompilerError, ValueError, OSError):
            pass
    return {key: VMKernel(f) for key, f in functions.items()}


def _fingerprint(functions: Iterable[ca.Function]) -> str:
    """A digest of the functions' names, sizes and how many operations of each kind they do (constants aside).

    Functions of one plant structure have the same fingerprint whatever the
    parameters' values (CasADi shares a constant node between equal values,
    so the constants are not counted); two structures that share one only
    share the count of requests that decides when to compile (the library
    itself is found by a hash of its code).
    """
    parts = [ca.CasadiMeta.version()]
    for f in functions:
        ops = Counter(f.instruction_id(k) for k in range(f.n_instructions()))
        ops.pop(ca.OP_CONST, None)
        parts.append(f"{f.name()}:{','.join(str(f.nnz_in(i)) for i in range(f.n_in()))}:{sorted(ops.items())}")
    return hashlib.sha256("\n".join(parts).encode()).hexdigest()[:20]
