"""Child processes of tests never outlive them: every one is killed in a ``finally``.

Use the ``start_process`` fixture (``tests/conftest.py``), or :class:`Processes` as a context
manager, instead of a bare ``subprocess.Popen``: a test that fails or times out while its child
runs (e.g. a training started with ``-n 10000000``) then kills the child instead of leaving it
running after pytest has finished. ``tests/test_process_hygiene.py`` checks the tests for it.
"""

from __future__ import annotations

import subprocess


class Processes:
    """Starts processes and kills (then reaps) every one still running at :meth:`close`."""

    def __init__(self) -> None:
        self.procs: list[subprocess.Popen] = []

    def start(self, *args, **kwargs) -> subprocess.Popen:
        proc = subprocess.Popen(*args, **kwargs)
        self.procs.append(proc)
        return proc

    __call__ = start

    def close(self) -> None:
        for proc in self.procs:
            try:
                if proc.poll() is None:
                    proc.kill()
                proc.wait(timeout=30)  # reap it
            except (subprocess.TimeoutExpired, OSError):  # pragma: no cover - a stuck kernel
                pass
            finally:
                for pipe in (proc.stdin, proc.stdout, proc.stderr):
                    if pipe is not None:
                        pipe.close()

    def __enter__(self) -> "Processes":
        return self

    def __exit__(self, *exc) -> None:
        self.close()
