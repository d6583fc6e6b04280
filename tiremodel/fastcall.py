"""CasADi Functions called on numpy buffers, for the simulator's hot paths.

A call of a CasADi Function from Python converts every argument to a DM and
every result back (some 20 to 40 us, and about 50 ns per element).
``Function.buffer()`` evaluates on caller-owned contiguous arrays instead
(about 1.5 us). :class:`BufferedFunction` owns one array per input and output,
bound once; a call copies the arguments in and returns views of the results.
"""

from __future__ import annotations

from typing import Any

import casadi as ca
import numpy as np

__all__ = ["BufferedFunction"]


class BufferedFunction:
    """A casadi.Function evaluated through its buffer.

    Parameters
    ----------
    function : casadi.Function
        Dense inputs and outputs.

    Notes
    -----
    The returned arrays are views of the buffers: they are overwritten by the
    next call (copy what must be kept). Each result has the shape of the
    output (rows, columns). When the evaluation fails (a nonzero return code,
    e.g. an IDAS failure inside an integrator), the Function is called again
    the ordinary way, so that CasADi raises its error with the solver's message.
    """

    def __init__(self, function: ca.Function) -> None:
        self.function = function
        self._buffer, self._evaluate = function.buffer()
        self._in = [np.zeros(function.sparsity_in(i).numel()) for i in range(function.n_in())]
        self._out = [np.zeros(function.sparsity_out(i).numel()) for i in range(function.n_out())]
        self._shape_out = [function.sparsity_out(i).shape for i in range(function.n_out())]
        # CasADi's stubs name a size argument that its Python binding does not take (it reads the buffer's)
        for i, a in enumerate(self._in):
            if a.size:
                self._buffer.set_arg(i, memoryview(a))  # type: ignore[call-arg, arg-type]
        for i, a in enumerate(self._out):
            if a.size:
                self._buffer.set_res(i, memoryview(a))  # type: ignore[call-arg, arg-type]
        # the results as the outputs' shapes: views of the buffers, made once
        self._views = [a.reshape(shape, order="F") for a, shape in zip(self._out, self._shape_out)]

    def arg(self, i: int) -> np.ndarray:
        """Input ``i``'s buffer, shaped as the input (column-major): fill it, then :meth:`evaluate`."""
        sp = self.function.sparsity_in(i)
        return self._in[i].reshape(sp.shape, order="F")

    def evaluate(self) -> list[np.ndarray]:
        """Evaluate on the buffers as they are; the results as views (see the class notes)."""
        self._evaluate()
        if self._buffer.ret() != 0:
            args = [a.reshape(self.function.sparsity_in(i).shape, order="F") for i, a in enumerate(self._in)]
            self.function(*args)  # raises CasADi's own error (with the solver's message)
            raise RuntimeError(f"{self.function.name()} returned {self._buffer.ret()}")
        return list(self._views)

    def __call__(self, *args: Any) -> list[np.ndarray]:
        """Evaluate on ``args`` (array-likes in the inputs' order; column-major for matrices)."""
        for buf, a in zip(self._in, args):
            buf[:] = a.ravel(order="F") if type(a) is np.ndarray and a.ndim > 1 else a
        return self.evaluate()
