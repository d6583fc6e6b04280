"""Ctrl-C noted instead of raised while a piece of work finishes or reaches a point where it can stop.

CasADi looks for Python's pending signals inside its evaluations: with Python's
default SIGINT handler a Ctrl-C that lands inside an IDAS call raises there and
becomes that call's failure (IDA_RES_FAIL, "res failed: KeyboardInterrupt"),
which a caller that retries failed calls takes for a hard step. And a Ctrl-C
while a long run's rows are being written would lose rows already computed.
:class:`InterruptNote` installs a handler that only notes the signal; the work
looks at the note where it can stop (the simulator at every stretch and
segment), or finishes first (the command line's writes).

Outside a note a Ctrl-C raises KeyboardInterrupt, and CasADi turns one raised
inside its evaluations into that evaluation's failure, which a caller may take
in its stride (a controller built while the Ctrl-C lands). Where that must not
lose the Ctrl-C (a worker process of ``tiremodel run`` or ``sweep``),
:func:`raise_and_latch` raises as Python's own handler does and latches the
press too; a note entered after it starts pressed.
"""

from __future__ import annotations

import signal
import threading
from collections.abc import Callable
from typing import Any

__all__ = ["InterruptNote", "clear_ctrl_c_latch", "ctrl_c_latched", "latch_ctrl_c", "raise_and_latch"]

_latched = False


def ctrl_c_latched() -> bool:
    """Whether a Ctrl-C reached a latching handler (or a note) of this process."""
    return _latched


def clear_ctrl_c_latch() -> None:
    """Forget a latched Ctrl-C (a new worker process: a forked one inherits its parent's latch)."""
    global _latched
    _latched = False


def latch_ctrl_c(signum: int, frame: Any) -> None:
    """A SIGINT handler that only latches the press (:func:`ctrl_c_latched`)."""
    global _latched
    _latched = True


def raise_and_latch(signum: int, frame: Any) -> None:
    """A SIGINT handler that raises KeyboardInterrupt, as Python's own does, and latches the press.

    An :class:`InterruptNote` may replace it as it replaces Python's own, and
    starts pressed if the latch is set: a KeyboardInterrupt swallowed before
    the note (inside a CasADi evaluation) still stops the work.
    """
    latch_ctrl_c(signum, frame)
    raise KeyboardInterrupt


class InterruptNote:
    """A ``with`` block during which Ctrl-C sets :attr:`pressed` instead of raising KeyboardInterrupt.

    Parameters
    ----------
    once : bool
        After the first Ctrl-C the handler the note replaced is back, so that
        a second one raises KeyboardInterrupt at once (to abandon what is finishing).
    on_press : callable, optional
        Called (from the signal handler) at the first Ctrl-C.

    Notes
    -----
    Only in the main thread (where Python runs signal handlers) and only over
    Python's default handler or :func:`raise_and_latch` (then pressed from the
    start if its latch is set); elsewhere the block runs as it would without
    (:attr:`pressed` stays False). A note made inside another's block shares
    the outer note (a simulation run inside a controller of another run).
    """

    def __init__(self, once: bool = False, on_press: Callable[[], None] | None = None) -> None:
        self.once = once
        self.on_press = on_press
        self._pressed = False
        self._saved: Any = None
        self._outer: InterruptNote | None = None

    @property
    def pressed(self) -> bool:
        """Whether Ctrl-C was pressed during the block (or the outer note's)."""
        return self._pressed or (self._outer is not None and self._outer.pressed)

    def __enter__(self) -> InterruptNote:
        if threading.current_thread() is threading.main_thread():
            current = signal.getsignal(signal.SIGINT)
            if current is signal.default_int_handler or current is raise_and_latch:
                self._pressed = current is raise_and_latch and _latched
                self._saved = signal.signal(signal.SIGINT, self._note)
            elif isinstance(getattr(current, "__self__", None), InterruptNote):
                self._outer = current.__self__  # type: ignore[union-attr]
        return self

    def _note(self, signum: int, frame: Any) -> None:
        first = not self._pressed
        self._pressed = True
        latch_ctrl_c(signum, frame)
        if self.once:
            signal.signal(signal.SIGINT, self._saved)
        if first and self.on_press is not None:
            self.on_press()

    def __exit__(self, *exc: object) -> None:
        if self._saved is not None:
            signal.signal(signal.SIGINT, self._saved)
            self._saved = None

    def check(self) -> None:
        """Raise KeyboardInterrupt if Ctrl-C was pressed during the block."""
        if self.pressed:
            raise KeyboardInterrupt
