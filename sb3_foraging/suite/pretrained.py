"""Ship a finished population as policy weights only: small zips that ``RecurrentPPO.load`` reads.

A checkpoint zip carries Adam's moment estimates (twice the weights again); a population to
watch or evaluate needs the weights only. :func:`export_population` re-saves every agent with
a fresh optimizer (its state empty), next to the run's ``population.yml`` and ``report.json``,
so ``scripts/evaluate.py`` and ``scripts/enjoy.py`` read the folder as any run folder.
"""

from __future__ import annotations

import os
import shutil
from typing import Optional

from sb3_foraging.utils.io import atomic_save_model
from sb3_foraging.utils.run_folder import PopulationManifest, agent_filename

__all__ = ["best_finished_run", "export_population"]


def export_population(population: str, target: str, report: Optional[str] = None) -> list[str]:
    """Write ``population``'s agents (weights only) and manifest to ``target``; returns the zips."""
    from sb3_contrib import RecurrentPPO

    import sb3_foraging  # noqa: F401  (registers the policy)

    manifest = PopulationManifest.load(population)
    os.makedirs(target, exist_ok=True)
    written = []
    for i in range(manifest.n_agents):
        model = RecurrentPPO.load(os.path.join(population, agent_filename(i)), device="cpu")
        policy = model.policy
        lr = policy.optimizer.param_groups[0]["lr"]
        policy.optimizer = policy.optimizer_class(policy.parameters(), lr=lr, **policy.optimizer_kwargs)
        written.append(atomic_save_model(model, os.path.join(target, agent_filename(i))))
    manifest.save(target)
    if report and os.path.isfile(report):
        shutil.copyfile(report, os.path.join(target, "report.json"))
    return written


def best_finished_run(rows: list[dict]) -> Optional[dict]:
    """The finished run with the highest Cross-SR among ``rows`` (one setting's), or ``None``."""
    done = [r for r in rows if r.get("status") == "done" and r.get("cross_sr") is not None]
    return max(done, key=lambda r: float(r["cross_sr"])) if done else None
