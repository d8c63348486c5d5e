"""Ship a finished population as policy weights only: small zips that ``RecurrentPPO.load`` reads.

A checkpoint zip carries Adam's moment estimates (twice the weights again); a population to
watch or evaluate needs the weights only. :func:`export_population` re-saves every agent with
a fresh optimizer (its state empty), next to the run's ``population.yml`` and ``report.json``,
so ``scripts/evaluate.py`` and ``scripts/enjoy.py`` read the folder as any run folder.
"""

from __future__ import annotations

import json
import os
import shutil
from typing import Optional

from sb3_foraging.utils.io import atomic_save_model, atomic_write_text
from sb3_foraging.utils.run_folder import PopulationManifest, agent_filename

__all__ = ["best_finished_run", "export_population", "exported_seed"]


def export_population(population: str, target: str, report: Optional[str] = None) -> list[str]:
    """Write ``population``'s agents (weights only) and manifest to ``target``; returns the zips.

    The folder is written beside ``target`` and renamed into place, so that ``target`` holds
    either what it held before or the whole new population, never a mix of the two.
    """
    from sb3_contrib import RecurrentPPO

    import sb3_foraging  # noqa: F401  (registers the policy)

    manifest = PopulationManifest.load(population)
    staging = f"{target.rstrip(os.sep)}.incoming-{os.getpid()}"
    shutil.rmtree(staging, ignore_errors=True)
    os.makedirs(staging)
    try:
        for i in range(manifest.n_agents):
            model = RecurrentPPO.load(os.path.join(population, agent_filename(i)), device="cpu")
            policy = model.policy
            lr = policy.optimizer.param_groups[0]["lr"]
            policy.optimizer = policy.optimizer_class(policy.parameters(), lr=lr, **policy.optimizer_kwargs)
            atomic_save_model(model, os.path.join(staging, agent_filename(i)))
        manifest.save(staging)
        if report and os.path.isfile(report):  # its "run" names the shipped folder, not the exporting machine's
            with open(report, encoding="utf-8") as handle:
                data = json.load(handle)
            data["run"] = os.path.basename(os.path.normpath(target))
            atomic_write_text(os.path.join(staging, "report.json"), json.dumps(data, indent=1))
        if os.path.exists(target):
            old = f"{target.rstrip(os.sep)}.replaced-{os.getpid()}"
            os.rename(target, old)
            try:
                os.rename(staging, target)
            except BaseException:
                os.rename(old, target)  # put the earlier export back
                raise
            shutil.rmtree(old)
        else:
            os.rename(staging, target)
    finally:
        shutil.rmtree(staging, ignore_errors=True)
    return [os.path.join(target, agent_filename(i)) for i in range(manifest.n_agents)]


def exported_seed(target: str) -> Optional[int]:
    """The seed of the population exported to ``target`` (``None``: nothing there); ValueError
    when ``target`` holds files but no population."""
    if not os.path.exists(target):
        return None
    try:
        return PopulationManifest.load(target).seed
    except (OSError, ValueError) as exc:
        raise ValueError(f"{target!r} exists and is not an exported population ({exc})") from None


def best_finished_run(rows: list[dict]) -> Optional[dict]:
    """The finished run with the highest Cross-SR among ``rows`` (one setting's), or ``None``."""
    done = [r for r in rows if r.get("status") == "done" and r.get("cross_sr") is not None]
    return max(done, key=lambda r: float(r["cross_sr"])) if done else None
