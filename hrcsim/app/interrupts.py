"""Ctrl-C and SIGTERM: raised in the main thread wherever they land, and remembered.

A command stops on either signal with the same clean-up (temp files removed, finished cells
kept). Some code between the signal and the command's end may swallow the KeyboardInterrupt
(a finalizer, a weakref callback) or turn it into another error (a library's error path); the
signal is recorded when it arrives, so that the command still reports itself interrupted
(``received``) and a sweep records the cells it did not finish as interrupted, not failed.
"""

from __future__ import annotations

import signal
import sys

# A Ctrl-C dropped in a finalizer is raised again this long after (the callback has returned by then).
REDELIVER_AFTER_S = 0.05
SIGINT_NAME = "interrupted"
SIGTERM_NAME = "terminated (SIGTERM)"

_RECEIVED: list[str] = []


class Terminated(KeyboardInterrupt):
    """SIGTERM (a scheduler's kill, ``kill PID``), raised in the main thread as a Ctrl-C is."""


def _on_sigint(signum, frame):
    _RECEIVED.append(SIGINT_NAME)
    raise KeyboardInterrupt()


def _on_sigterm(signum, frame):
    _RECEIVED.append(SIGTERM_NAME)
    raise Terminated()


def received() -> str | None:
    """How the command was stopped, if a signal arrived (the latest one), else None."""
    return _RECEIVED[-1] if _RECEIVED else None


def caused_by_signal(exc: BaseException | None) -> bool:
    """Whether ``exc`` ends a command stopped by a signal: one arrived (``received``), or a
    KeyboardInterrupt is in the exception's chain (raised while handling one, e.g. by a library
    whose own signal handler took the Ctrl-C)."""
    if received():
        return True
    seen = set()
    while exc is not None and id(exc) not in seen:
        if isinstance(exc, KeyboardInterrupt):
            return True
        seen.add(id(exc))
        exc = exc.__cause__ or exc.__context__
    return False


def install() -> None:
    """Record SIGINT (unless it is ignored, as in a background job) and SIGTERM, and raise them as
    KeyboardInterrupt; redeliver a Ctrl-C that a finalizer drops."""
    _RECEIVED.clear()
    if signal.getsignal(signal.SIGINT) is signal.default_int_handler:
        signal.signal(signal.SIGINT, _on_sigint)
    signal.signal(signal.SIGTERM, _on_sigterm)
    redeliver_lost_interrupts()


def redeliver_lost_interrupts() -> None:
    """Make a Ctrl-C stop the command wherever it lands.

    Python prints and drops a KeyboardInterrupt raised inside a finalizer or a weakref callback
    (it goes to ``sys.unraisablehook``), and the command would run on as if never interrupted.
    This hook delivers it to the main thread again, from a thread of its own started without
    waiting (the hook must not block: the interrupt would land in it), REDELIVER_AFTER_S later, so
    that it is raised once that callback has returned, like an interrupt anywhere else. Other
    unraisable errors go to the previous hook."""
    import _thread
    import time

    previous = sys.unraisablehook

    def later():
        time.sleep(REDELIVER_AFTER_S)
        _thread.interrupt_main()

    def hook(unraisable):
        if unraisable.exc_type is not None and issubclass(unraisable.exc_type, KeyboardInterrupt):
            _thread.start_new_thread(later, ())
            return
        previous(unraisable)

    sys.unraisablehook = hook
