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
"""

from __future__ import annotations

import signal
import threading

__all__ = ["Terminated", "install_sigint_handler", "install_stop_handlers", "stop_exit_status"]


class Terminated(KeyboardInterrupt):
    """Raised in the main thread when the process receives SIGTERM (a ``KeyboardInterrupt``, so
    the code that saves on Ctrl-C saves on SIGTERM too)."""

    signum = signal.SIGTERM


def _raise_terminated(signum, frame):  # noqa: ARG001  (signal handler signature)
    raise Terminated(f"received signal {signal.Signals(signum).name}")


def install_sigint_handler() -> bool:
    """Make SIGINT raise ``KeyboardInterrupt`` in this process; returns whether it was installed.

    Only the main thread may set signal handlers: called from another thread it does nothing.
    """
    if threading.current_thread() is not threading.main_thread():
        return False
    signal.signal(signal.SIGINT, signal.default_int_handler)
    return True


def install_stop_handlers() -> bool:
    """SIGINT raises ``KeyboardInterrupt`` and SIGTERM raises :class:`Terminated`; returns whether
    they were installed (only the main thread may set handlers)."""
    if not install_sigint_handler():
        return False
    signal.signal(signal.SIGTERM, _raise_terminated)
    return True


def stop_exit_status(exc: BaseException) -> int:
    """The shell's status for a process stopped by ``exc``: 143 for SIGTERM, 130 for SIGINT."""
    signum = getattr(exc, "signum", signal.SIGINT)
    return 128 + int(signum)
