"""Ctrl-C and SIGTERM for the command-line entry points: save, then exit with the usual status.

Python turns SIGINT into ``KeyboardInterrupt`` only if the signal was not ignored when the
interpreter started. A process started as a background job of a non-interactive shell
(``python scripts/train.py ... &`` in a script, as in ``docs/optuna.md``) inherits SIGINT as
*ignored*, so Ctrl-C or ``kill -INT`` would do nothing and the population would never be saved.
SIGTERM (what ``timeout``, SLURM and most schedulers send) kills Python outright by default.

:func:`install_stop_handlers` makes both raise :class:`KeyboardInterrupt` in the main thread
(SIGTERM as its subclass :class:`Terminated`), so every ``except KeyboardInterrupt`` that saves a
population also saves it on SIGTERM; :func:`stop_exit_status` gives the conventional exit status
(128 + the signal number: 130 for SIGINT, 143 for SIGTERM).

Only the main thread receives the exception. Work that runs in other threads (Optuna trials with
``--n-jobs`` above 1) polls :func:`raise_if_stop_requested` at its own safe points, so that it
saves and stops too instead of running to its end while the main thread waits for it.

:func:`deferred_stop` holds a stop back while a checkpoint is written: ``torch.save`` turns an
exception raised inside its writer into a ``RuntimeError`` ("unexpected pos ..."), so a Ctrl-C,
SIGTERM or Ray cancel landing mid-write would otherwise fail the run instead of stopping it.
"""

from __future__ import annotations

import contextlib
import signal
import threading
from typing import Iterator, Optional

__all__ = ["Terminated", "deferred_stop", "install_sigint_handler", "install_stop_handlers", "raise_if_stop_requested",
           "request_stop", "stop_exit_status", "stop_requested"]

#: the signal number of the stop received since the handlers were installed (None: none)
_requested: Optional[int] = None


class Terminated(KeyboardInterrupt):
    """Raised in the main thread when the process receives SIGTERM (a ``KeyboardInterrupt``, so
    the code that saves on Ctrl-C saves on SIGTERM too)."""

    signum = signal.SIGTERM


def _stop_exception(signum: int) -> KeyboardInterrupt:
    if signum == signal.SIGTERM:
        return Terminated(f"received signal {signal.Signals(signum).name}")
    return KeyboardInterrupt()


def _raise_stop(signum, frame):  # noqa: ARG001  (signal handler signature)
    global _requested
    _requested = int(signum)
    raise _stop_exception(signum)


def stop_requested() -> Optional[int]:
    """The number of the stop signal received since :func:`install_stop_handlers` (else None)."""
    return _requested


def request_stop(signum: Optional[int] = signal.SIGTERM) -> None:
    """Record a stop as if ``signum`` had arrived, without raising: the work polls
    :func:`raise_if_stop_requested` at its next safe point (a Ray task told by its driver to
    stop). ``None`` clears the request (a reused worker process starting its next task)."""
    global _requested
    _requested = None if signum is None else int(signum)


def raise_if_stop_requested() -> None:
    """Raise the stop's exception (:class:`Terminated` or ``KeyboardInterrupt``) in this thread if
    a stop signal has been received: the poll of work running outside the main thread."""
    if _requested is not None:
        raise _stop_exception(_requested)


def install_sigint_handler() -> bool:
    """Make SIGINT raise ``KeyboardInterrupt`` in this process; returns whether it was installed.

    Only the main thread may set signal handlers: called from another thread it does nothing.
    """
    if threading.current_thread() is not threading.main_thread():
        return False
    signal.signal(signal.SIGINT, _raise_stop)
    return True


def install_stop_handlers() -> bool:
    """SIGINT raises ``KeyboardInterrupt`` and SIGTERM raises :class:`Terminated`; returns whether
    they were installed (only the main thread may set handlers). Clears an earlier stop request."""
    global _requested
    if not install_sigint_handler():
        return False
    signal.signal(signal.SIGTERM, _raise_stop)
    _requested = None
    return True


def stop_exit_status(exc: BaseException) -> int:
    """The shell's status for a process stopped by ``exc``: 143 for SIGTERM, 130 for SIGINT.

    A library that catches the stop and raises a plain ``KeyboardInterrupt`` of its own (Ray's
    ``ray.wait`` does) loses the exception's signal; the recorded request still has it."""
    signum = getattr(exc, "signum", None) or _requested or signal.SIGINT
    return 128 + int(signum)


@contextlib.contextmanager
def deferred_stop() -> Iterator[None]:
    """Hold SIGINT and SIGTERM (and Ray's cancel, which simulates SIGINT) until the block ends,
    then deliver them to whatever handlers were in place before: the write inside finishes whole,
    and the stop happens right after it. Nests; outside the main thread it holds nothing."""
    if threading.current_thread() is not threading.main_thread():
        yield
        return
    held: list[int] = []

    def hold(signum, frame):  # noqa: ARG001  (signal handler signature)
        held.append(int(signum))

    previous = {signum: signal.getsignal(signum) for signum in (signal.SIGINT, signal.SIGTERM)}
    for signum in previous:
        signal.signal(signum, hold)
    try:
        yield
    finally:
        for signum, handler in previous.items():
            signal.signal(signum, handler if handler is not None else signal.SIG_DFL)
        for signum in dict.fromkeys(held):
            signal.raise_signal(signum)
