"""Which code a long run ran: one version, from its first step to its last evaluation.

Python imports a module when it is first needed. A run of hours that imports the analysis only for
its final evaluation would, after the package's source was edited meanwhile, mix two versions in
one process: the old training code beside the new evaluation code, which may call the old one with
arguments it lacks. :func:`load_package` imports every module of the floors a run uses (all but the
command-line scripts and the tuning) at the start of a run instead, so the whole run uses the source
as it was then, and records that source's digest;
:func:`source_changed` tells the run, before it evaluates, that the files on disk moved on since.
"""

from __future__ import annotations

import functools
import hashlib
import importlib
import os
import pkgutil
import subprocess
from typing import Optional

import sb3_foraging

__all__ = ["RUN_FLOORS", "load_package", "source_changed", "source_digest"]

PACKAGE_DIR = os.path.dirname(os.path.abspath(sb3_foraging.__file__))
#: the floors a run trains, checkpoints and evaluates with (docs/architecture.md)
RUN_FLOORS = ("utils", "games", "envs", "agents", "analysis", "population", "distributed", "suite")


def source_digest(package_dir: str = PACKAGE_DIR) -> str:
    """The first 12 hex digits of SHA-256 over the package's ``.py`` and ``.yml`` files (paths
    and contents, in sorted order): equal digests, equal code."""
    digest = hashlib.sha256()
    for root, dirs, files in os.walk(package_dir):
        dirs[:] = sorted(d for d in dirs if d != "__pycache__")
        for name in sorted(files):
            if name.endswith((".py", ".yml")):
                path = os.path.join(root, name)
                digest.update(os.path.relpath(path, package_dir).encode())
                with open(path, "rb") as handle:
                    digest.update(handle.read())
    return digest.hexdigest()[:12]


def _git_commit(package_dir: str) -> Optional[str]:
    """The checkout's commit (with ``+dirty`` for uncommitted edits), or None outside a git checkout."""
    try:
        run = functools.partial(subprocess.run, cwd=package_dir, capture_output=True, text=True, timeout=10)
        commit = run(["git", "rev-parse", "--short=12", "HEAD"])
        if commit.returncode != 0:
            return None
        dirty = run(["git", "status", "--porcelain", "--", package_dir]).stdout.strip()
        return commit.stdout.strip() + ("+dirty" if dirty else "")
    except (OSError, subprocess.SubprocessError):
        return None


@functools.cache
def load_package() -> dict:
    """Import every module of :data:`RUN_FLOORS` (once per process) and return the code they came
    from: ``{"source": <digest>, "git": <commit or None>}``. Call it when a run starts."""
    code = {"source": source_digest(), "git": _git_commit(PACKAGE_DIR)}
    for floor in RUN_FLOORS:
        package = importlib.import_module(f"sb3_foraging.{floor}")
        for module in pkgutil.walk_packages(package.__path__, prefix=f"sb3_foraging.{floor}."):
            importlib.import_module(module.name)
    return code


def source_changed() -> bool:
    """True when the package's files on disk differ from those this process loaded."""
    return source_digest() != load_package()["source"]
