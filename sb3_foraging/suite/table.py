"""``runs.csv``: one row per run of the suite, rebuilt from the run folders as runs finish.

The run folders are the source of truth (``result.json`` of a finished run, ``status.json`` and
the checkpoint's ``population.yml`` of one that is under way, stopped or failed); the table is
regenerated from them, so it can never disagree with what is on disk.
"""

from __future__ import annotations

import csv
import io
import os
import socket
from typing import Iterable

from sb3_foraging.suite.runner import (CURVE_FILE, _resume_point, load_result, read_csv, read_curve, read_status,
                                       run_is_held)
from sb3_foraging.suite.settings import RunSpec
from sb3_foraging.utils.io import atomic_write_text

__all__ = ["BELOW_BUDGET", "RUN_COLUMNS", "collect_row", "collect_rows", "read_runs", "write_runs"]

#: the status of a finished run trained to less than its setting's budget now (the budget was
#: raised since): listed, never averaged into the setting's numbers
BELOW_BUDGET = "done-below-budget"

#: the leading columns, in this order; condition metrics (``cross_sr@split-hard``), decoding
#: accuracies and the rest follow in the order they first appear
RUN_COLUMNS = ["setting", "seed", "status", "env_steps", "wall_s", "cross_sr", "self_sr", "ic", "ls", "topsim",
               "node", "game", "n_agents", "network", "regime", "variant", "budget_per_agent", "steps_to_solve",
               "best_curve_cross_sr", "overhead_share", "mean_length_success", "legs", "machine", "code", "git", "finished",
               "error", "folder"]


def _gone(folder: str, status: dict) -> bool:
    """Whether the process of a run that reads ``running`` is gone: it ran on this machine (a lock
    taken on another node may not show here: some shared file systems keep flocks node-local)
    and nobody holds its lock, with its status read again, as a run may have just finished."""
    if status.get("host") != socket.gethostname():
        return False
    try:
        if run_is_held(folder):
            return False
    except OSError:  # a file system without flock: nothing to tell
        return False
    again = read_status(folder) or {}
    return load_result(folder) is None and again.get("status") in ("running", "evaluating")


def collect_row(spec: RunSpec, out: str) -> dict:
    """The row of one run as its folder stands (status ``missing`` when it never started)."""
    folder = spec.folder(out)
    rel = os.path.relpath(folder, out)
    result = load_result(folder)
    if result is not None:
        row = {**result, "folder": rel}
        per_agent = (row.get("env_steps") or 0) / max(int(row.get("n_agents") or spec.setting.n_agents), 1)
        if row.get("status") == "done" and per_agent < spec.setting.budget:
            # trained to a budget below the one the suite asks now: not a result of this setting
            row["status"] = BELOW_BUDGET
        return row
    status = read_status(folder)
    row = {"setting": spec.setting.name, "seed": spec.seed, "game": spec.setting.game,
           "n_agents": spec.setting.n_agents, "network": spec.setting.network, "regime": spec.setting.regime,
           "variant": spec.setting.variant or "", "budget_per_agent": spec.setting.budget, "folder": rel}
    if status is None:
        return {**row, "status": "missing"}
    row.update(status=status.get("status"), node=status.get("node"), legs=status.get("legs"),
               error=status.get("error"))
    if row["status"] in ("running", "evaluating") and _gone(folder, status):
        # its process is gone without a word (killed): it goes on from its checkpoint
        row.update(status="stopped", error=f"no process holds it (it read {row['status']}); the same command goes on")
    try:  # the checkpoint the run would resume from; another process may be swapping it in right now
        resume = _resume_point(folder)
        if resume is not None:
            from sb3_foraging.utils.run_folder import PopulationManifest

            manifest = PopulationManifest.load(resume)
            row.update(env_steps=int(sum(manifest.steps_per_agent)), wall_s=round(float(manifest.wall_time_s), 1))
    except (OSError, ValueError):
        pass  # read as it stands next time; the row keeps what the status says
    try:
        curve = read_curve(os.path.join(folder, CURVE_FILE))
        if curve:
            row["best_curve_cross_sr"] = max(float(r["cross_sr"]) for r in curve)
    except (OSError, ValueError, TypeError):
        pass
    return row


def collect_rows(specs: Iterable[RunSpec], out: str) -> list[dict]:
    return [collect_row(spec, out) for spec in specs]


def write_runs(path: str, rows: list[dict]) -> str:
    """Write ``rows`` as ``runs.csv`` atomically (missing values empty, never zero)."""
    fields = list(RUN_COLUMNS)
    for row in rows:
        fields.extend(k for k in row if k not in fields)
    buffer = io.StringIO()
    writer = csv.DictWriter(buffer, fieldnames=fields, extrasaction="ignore")
    writer.writeheader()
    for row in rows:
        writer.writerow({k: ("" if row.get(k) is None else row.get(k)) for k in fields})
    return atomic_write_text(path, buffer.getvalue())


def read_runs(path: str) -> list[dict]:
    """``runs.csv`` as dicts; empty cells become ``None``, numbers floats (``seed`` an int)."""
    return read_csv(path, ints=("seed",), texts=("setting", "status", "node", "game", "network", "regime",
                                                  "variant", "machine", "finished", "error", "folder"))
