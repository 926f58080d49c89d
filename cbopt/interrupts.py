"""Ctrl-C (and SIGTERM, SIGHUP) through native code that swallows it.

Python runs a signal's handler between bytecodes of the main thread, and a handler that
raises (``KeyboardInterrupt`` for SIGINT; :mod:`cbopt.cli` raises for SIGTERM and SIGHUP)
raises wherever the main thread then is. Inside CasADi that is either a Python callback
(a :class:`casadi.Callback` of Pinocchio's dynamics, an ``iteration_callback``) or CasADi's
own interrupt check: CasADi turns the exception into an error of its own (``RuntimeError:
… Hessian generation failed``) or into a warning (``KeyboardInterruptException``) and
carries on — measured: IPOPT then ran its solve to the end (13 s on the uBot arm), and a
build interrupted that way came back as a failed optimisation, the Ctrl-C lost.

:func:`kept_interrupts` wraps such a block: while it runs, those handlers note the
exception they raise, and on leaving the block, normally or by another exception, a noted
one is raised again (the handler called once more; a second signal still ends the process
as the handler arranges). :func:`pending` tells a callback that one is waiting, so that it
stops the solver at once (an ``iteration_callback`` returning 1 stops IPOPT). Outside the
main thread, where Python runs no handler, the block runs as it is.
"""

from __future__ import annotations

import signal
import threading
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from types import FrameType
from typing import Any

_SIGNALS = tuple(getattr(signal, name) for name in ("SIGINT", "SIGTERM", "SIGHUP")
                 if hasattr(signal, name))  # fmt: skip
_Handler = Callable[[int, FrameType | None], Any]
_noted: list[tuple[_Handler, int, BaseException]] = []  # of the blocks now running
_depth = 0


def pending() -> bool:
    """Whether a signal's exception was raised inside a running :func:`kept_interrupts`
    block (and may have been swallowed there)."""
    return bool(_noted)


def _noting(handler: _Handler) -> _Handler:
    def note(signum: int, frame: FrameType | None) -> None:
        try:
            handler(signum, frame)
        except BaseException as exc:
            _noted.append((handler, signum, exc))
            raise

    return note


@contextmanager
def kept_interrupts() -> Iterator[None]:
    """Within the block, an exception that a signal's Python handler raises is noted; one
    that the block swallowed is raised again when it ends (module docstring)."""
    global _depth
    if threading.current_thread() is not threading.main_thread():
        yield
        return
    previous = {s: h for s in _SIGNALS if callable(h := signal.getsignal(s))}
    for s, handler in previous.items():
        signal.signal(s, _noting(handler))
    _depth += 1
    try:
        yield
    except BaseException as exc:
        if any(noted is exc for _, _, noted in _noted):  # it came through: let it go on
            raise
        _raise_noted()
        raise
    else:
        _raise_noted()
    finally:
        _depth -= 1
        for s, handler in previous.items():
            signal.signal(s, handler)
        if not _depth:
            _noted.clear()


def _raise_noted() -> None:
    """Call the first noted signal's handler again (it raises, as it did inside)."""
    if _noted:
        handler, signum, _ = _noted[0]
        _noted.clear()
        handler(signum, None)
