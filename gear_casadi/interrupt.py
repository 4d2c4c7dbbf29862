"""Ctrl-C that stays an interruption inside CasADi.

A SIGINT that arrives while CVODES or a rootfinder runs reaches Python inside CasADi's
callback, which turns the KeyboardInterrupt into a failed right-hand side ("rhs failed:
KeyboardInterrupt") and raises a RuntimeError that looks like any numerical failure.  Code
that catches numerical failures would then carry on.  :class:`guard` records that a SIGINT
arrived while it was active and, whatever CasADi made of it, leaves the block with
KeyboardInterrupt; every place that calls CasADi's integrators or rootfinders and catches
their failures does so inside a guard.

The guard only replaces Python's default SIGINT handler, only in the main thread, and
restores it on exit; a program with its own handler keeps it.
"""

from __future__ import annotations

import signal
import threading

__all__ = ["guard", "interrupted"]

_state = threading.local()
_hit = False


def interrupted() -> bool:
    """Whether a SIGINT arrived inside the outermost active guard."""
    return _hit


def _handler(signum, frame):
    global _hit
    _hit = True
    raise KeyboardInterrupt


class guard:
    """Context manager: a SIGINT inside the block ends it with KeyboardInterrupt.

    ``with guard(): result = integrator(...)`` — if CasADi swallowed the interrupt (a
    RuntimeError) or the block finished anyway, KeyboardInterrupt is raised on exit,
    chained to what CasADi raised.  Nested guards share one record.
    """

    def __enter__(self):
        global _hit
        self._installed = False
        if threading.current_thread() is not threading.main_thread():
            return self
        depth = getattr(_state, "depth", 0)
        if depth == 0:
            previous = signal.getsignal(signal.SIGINT)
            if previous is signal.default_int_handler:
                _hit = False
                signal.signal(signal.SIGINT, _handler)
                self._previous = previous
                self._installed = True
        _state.depth = depth + 1
        return self

    def __exit__(self, exc_type, exc, tb):
        if threading.current_thread() is not threading.main_thread():
            return False
        _state.depth -= 1
        if self._installed:
            signal.signal(signal.SIGINT, self._previous)
        if _hit and exc_type is not KeyboardInterrupt:
            raise KeyboardInterrupt from exc
        return False


class deferred:
    """Context manager: a SIGINT inside the block is held until the block is done.

    For writes that belong together (a branch file and the manifest that lists it): the
    interruption then lands after both, never between them.  Only in the main thread, only
    over Python's default handler (or the guard's); elsewhere it does nothing.
    """

    def __enter__(self):
        self._pending = False
        self._installed = False
        if threading.current_thread() is not threading.main_thread():
            return self
        previous = signal.getsignal(signal.SIGINT)
        if previous is signal.default_int_handler or previous is _handler:
            def hold(signum, frame):
                self._pending = True

            self._previous = previous
            signal.signal(signal.SIGINT, hold)
            self._installed = True
        return self

    def __exit__(self, exc_type, exc, tb):
        global _hit
        if self._installed:
            signal.signal(signal.SIGINT, self._previous)
            if self._pending and exc_type is None:
                if self._previous is _handler:
                    _hit = True
                raise KeyboardInterrupt
        return False
