"""Ctrl-C for the command-line entry points, whatever SIGINT disposition they inherited.

Python turns SIGINT into ``KeyboardInterrupt`` only if the signal was not ignored when the
interpreter started. A process started as a background job of a non-interactive shell
(``python scripts/train.py ... &`` in a script, as in ``docs/optuna.md``) inherits SIGINT as
*ignored*, so Ctrl-C or ``kill -INT`` would do nothing and the population would never be saved.
:func:`install_sigint_handler` installs Python's own handler explicitly.
"""

from __future__ import annotations

import signal
import threading

__all__ = ["install_sigint_handler"]


def install_sigint_handler() -> bool:
    """Make SIGINT raise ``KeyboardInterrupt`` in this process; returns whether it was installed.

    Only the main thread may set signal handlers: called from another thread it does nothing.
    """
    if threading.current_thread() is not threading.main_thread():
        return False
    signal.signal(signal.SIGINT, signal.default_int_handler)
    return True
