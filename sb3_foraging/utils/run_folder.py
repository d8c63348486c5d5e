"""Run folders: where a run is written, the latest-run lookup, and its manifest ``population.yml``.

Layout, zoo style: ``<log_folder>/<algo>/<env_id>_<n>/`` with ``n = 1, 2, ...``; a new run takes
the next free ``n`` (:func:`claim_run_folder` creates it, so two runs started at once never share
one), ``exp_id = 0`` names the latest one that holds a population (:func:`find_run_folder`), as
rl-baselines3-zoo's ``get_latest_run_id``. A run that fails before it has trained anything gives
its folder back (:func:`release_run_folder`).

``population.yml`` (:class:`PopulationManifest`) is written atomically after the agent zips by
every save, so that a folder can be resumed (``train.py -i``) and analysed without the command
line that made it: population size, regime, network name and edges, seeds, env id and kwargs,
rollout geometry, steps per agent, turn count, the library versions and the machine (wall
times are only comparable on the same kind of CPU, and bf16 runs as fp32 where it is not native).
"""

from __future__ import annotations

import contextlib
import os
import platform
import re
import time
import zipfile
from dataclasses import asdict, dataclass, field
from typing import Any, Optional

import yaml

from sb3_foraging.utils.io import atomic_write_yaml, load_yaml
from sb3_foraging.utils.machine import machine_description

__all__ = [
    "BEST_FOLDER",
    "CHECKPOINTS_FOLDER",
    "MANIFEST_NAME",
    "PopulationManifest",
    "agent_filename",
    "check_agent_zip",
    "claim_run_folder",
    "find_run_folder",
    "list_checkpoints",
    "population_folder",
    "get_latest_run_id",
    "library_versions",
    "next_run_folder",
    "release_run_folder",
]

MANIFEST_NAME = "population.yml"
FORMAT_VERSION = 1
#: a run's sub-folder holding the best population by Cross-SR so far (train.py with --eval-freq)
BEST_FOLDER = "best"
#: a run's sub-folder of population checkpoints (--save-freq): ``population_<steps>_steps/``
CHECKPOINTS_FOLDER = "checkpoints"
CHECKPOINT_PREFIX = "population"


def agent_filename(index: int) -> str:
    """``agent_<i>.zip``."""
    return f"agent_{int(index)}.zip"


def check_agent_zip(folder: str, name: str) -> str:
    """The path of ``<folder>/<name>`` if it is a whole SB3 zip, else a one-line ``ValueError``.

    A zip cut short (a full disk, a copy that stopped, a kill during a non-atomic copy) would
    otherwise end deep inside SB3's loader (``AssertionError: No data found``). The check reads
    the archive's directory and CRCs only, no pickles.
    """
    path = os.path.join(folder, name)
    if not os.path.isfile(path):
        raise ValueError(f"{name} in {folder} does not exist (listed in {MANIFEST_NAME})")
    try:
        with zipfile.ZipFile(path) as archive:
            corrupt, names = archive.testzip(), archive.namelist()
        reason = (f"entry {corrupt!r} is corrupt" if corrupt is not None
                  else None if "data" in names else "it has no 'data' entry")
    except (zipfile.BadZipFile, OSError, EOFError, ValueError) as exc:
        reason = f"{type(exc).__name__}: {exc}"
    if reason is not None:
        raise ValueError(f"{name} in {folder} is not a readable SB3 zip (truncated?): {reason}; "
                         "use a checkpoint (checkpoints/, best/) or retrain")
    return path


def library_versions() -> dict[str, str]:
    """Versions of the libraries a population depends on, and the machine it ran on."""
    import gymnasium
    import numpy
    import sb3_contrib
    import stable_baselines3
    import torch

    import sb3_foraging

    return {
        "sb3_foraging": sb3_foraging.__version__,
        "stable_baselines3": stable_baselines3.__version__,
        "sb3_contrib": sb3_contrib.__version__,
        "torch": torch.__version__,
        "gymnasium": gymnasium.__version__,
        "numpy": numpy.__version__,
        "python": platform.python_version(),
        "machine": machine_description(),
    }


@dataclass
class PopulationManifest:
    """Contents of ``population.yml`` (see module docstring)."""

    n_agents: int
    regime: str
    network: str
    network_edges: list
    env_id: str
    seed: Optional[int] = None
    network_seed: Optional[int] = None
    env_kwargs: dict = field(default_factory=dict)
    algo: str = "rppo"
    n_envs: Optional[int] = None
    n_steps: Optional[int] = None
    turn_timesteps: Optional[int] = None
    total_timesteps_per_agent: Optional[int] = None
    steps_per_agent: list = field(default_factory=list)
    turns: int = 0
    wall_time_s: float = 0.0
    agent_files: list = field(default_factory=list)
    versions: dict = field(default_factory=dict)
    #: game knob -> steps per agent where its schedule's success trigger fired
    triggers: dict = field(default_factory=dict)
    updated: str = ""
    format_version: int = FORMAT_VERSION

    def __post_init__(self) -> None:
        if isinstance(self.n_agents, bool) or not isinstance(self.n_agents, int) or self.n_agents < 1:
            raise ValueError(f"n_agents={self.n_agents!r} must be an integer >= 1")
        self.network_edges = [[int(i), int(j)] for i, j in sorted(tuple(e) for e in self.network_edges)]
        if not self.agent_files:
            self.agent_files = [agent_filename(i) for i in range(self.n_agents)]
        if not self.steps_per_agent:
            self.steps_per_agent = [0] * self.n_agents
        if len(self.agent_files) != self.n_agents or len(self.steps_per_agent) != self.n_agents:
            raise ValueError(
                f"manifest lists {len(self.agent_files)} agent files and {len(self.steps_per_agent)} step counts "
                f"for n_agents={self.n_agents}"
            )

    @property
    def edges(self) -> frozenset:
        """The network edges as a frozenset of ``(i, j)`` tuples."""
        return frozenset((int(i), int(j)) for i, j in self.network_edges)

    def to_dict(self) -> dict[str, Any]:
        return asdict(self)

    def save(self, folder: str) -> str:
        """Write ``<folder>/population.yml`` atomically (stamps versions and time)."""
        self.versions = library_versions()
        self.updated = time.strftime("%Y-%m-%dT%H:%M:%S")
        return atomic_write_yaml(os.path.join(folder, MANIFEST_NAME), self.to_dict())

    @classmethod
    def load(cls, folder: str) -> "PopulationManifest":
        """Read ``<folder>/population.yml`` (``folder`` may also be the file itself)."""
        path = folder if folder.endswith((".yml", ".yaml")) else os.path.join(folder, MANIFEST_NAME)
        if not os.path.isfile(path):
            raise ValueError(f"{folder!r} is not a population folder: {path!r} does not exist")
        with open(path, encoding="utf-8") as handle:
            try:
                data = load_yaml(handle)
            except yaml.YAMLError as exc:
                raise ValueError(f"{path!r} is not valid YAML: {exc}") from None
        if not isinstance(data, dict):
            raise ValueError(f"{path!r} must hold a mapping, got {type(data).__name__}")
        known = set(cls.__dataclass_fields__)
        missing = [k for k in ("n_agents", "regime", "network", "network_edges", "env_id") if k not in data]
        if missing:
            raise ValueError(f"{path!r} lacks required keys {missing}")
        version = data.get("format_version", FORMAT_VERSION)
        if version > FORMAT_VERSION:
            raise ValueError(f"{path!r} has format_version={version}, newer than this library's {FORMAT_VERSION}")
        return cls(**{k: v for k, v in data.items() if k in known})


def _run_ids(log_folder: str, algo: str, env_id: str) -> list[int]:
    base = os.path.join(log_folder, algo)
    if not os.path.isdir(base):
        return []
    pattern = re.compile(rf"^{re.escape(env_id)}_(\d+)$")
    return [int(m.group(1)) for m in (pattern.match(name) for name in os.listdir(base)) if m]


def get_latest_run_id(log_folder: str, algo: str, env_id: str) -> int:
    """The highest ``n`` of the ``<log_folder>/<algo>/<env_id>_<n>`` folders, 0 when there is none."""
    return max(_run_ids(log_folder, algo, env_id), default=0)


def next_run_folder(log_folder: str, algo: str, env_id: str) -> str:
    """``<log_folder>/<algo>/<env_id>_<n>`` with the next free ``n``."""
    return os.path.join(log_folder, algo, f"{env_id}_{get_latest_run_id(log_folder, algo, env_id) + 1}")


def claim_run_folder(log_folder: str, algo: str, env_id: str) -> str:
    """Create ``<log_folder>/<algo>/<env_id>_<n>`` with the next free ``n`` and return it.

    ``os.mkdir`` fails on a folder that exists, so of two runs started at the same moment the
    second takes ``n + 1`` instead of writing into the first one's folder.
    """
    base = os.path.join(log_folder, algo)
    os.makedirs(base, exist_ok=True)
    n = get_latest_run_id(log_folder, algo, env_id) + 1
    while True:
        folder = os.path.join(base, f"{env_id}_{n}")
        try:
            os.mkdir(folder)
            return folder
        except FileExistsError:
            n += 1
        except FileNotFoundError:  # another run gave back the last folder and removed ``base`` meanwhile
            os.makedirs(base, exist_ok=True)


#: What a run writes before its first training step: a folder holding only these (and CSV logs
#: without a data row) has nothing to lose.
SETUP_FILES = ("args.yml", "config.yml")


def _holds_rows(path: str) -> bool:
    """Whether a CSV log has a data row (beyond comment lines and its header)."""
    with open(path, encoding="utf-8", errors="replace") as handle:
        lines = [line for line in handle if line.strip() and not line.startswith("#")]
    return len(lines) > 1


def release_run_folder(folder: str) -> bool:
    """Remove a claimed run folder that holds nothing a run has produced: only :data:`SETUP_FILES`
    and CSV logs without a data row (no population, no checkpoint, no logged rollout); True if
    removed. A run that failed after logging keeps its folder, for the failure's record."""
    try:
        names = os.listdir(folder)
    except FileNotFoundError:
        return False
    for name in names:
        path = os.path.join(folder, name)
        if not os.path.isfile(path):
            return False
        if name not in SETUP_FILES and not (name.endswith(".csv") and not _holds_rows(path)):
            return False
    for name in names:
        os.remove(os.path.join(folder, name))
    os.rmdir(folder)
    with contextlib.suppress(OSError):  # the <log_folder>/<algo> that claim_run_folder made, if now empty
        os.rmdir(os.path.dirname(folder))
    return True


def _holds_population(folder: str) -> bool:
    return os.path.isfile(os.path.join(folder, MANIFEST_NAME)) or bool(list_checkpoints(folder))


def find_run_folder(log_folder: str, algo: str, env_id: str, exp_id: int = 0) -> str:
    """``<log_folder>/<algo>/<env_id>_<exp_id>`` of an existing run; ``exp_id == 0``: the latest run
    that holds a population (a saved one or a checkpoint; else the latest folder, for its error).
    A ``log_folder`` that holds a population itself (``population.yml``: a shipped pretrained
    population, a suite run's ``population/``) is that run."""
    if os.path.isfile(os.path.join(log_folder, MANIFEST_NAME)):
        return log_folder
    if exp_id < 0:
        raise ValueError(f"--exp-id must be >= 0, got {exp_id}")
    if exp_id == 0:
        ids = sorted(_run_ids(log_folder, algo, env_id), reverse=True)
        exp_id = next((n for n in ids if _holds_population(os.path.join(log_folder, algo, f"{env_id}_{n}"))),
                      ids[0] if ids else 0)
        if exp_id == 0:
            raise ValueError(f"no run of {env_id} under {os.path.join(log_folder, algo)!r}")
    folder = os.path.join(log_folder, algo, f"{env_id}_{exp_id}")
    if not os.path.isdir(folder):
        raise ValueError(f"run folder {folder!r} does not exist")
    return folder


def list_checkpoints(run_folder: str) -> dict[int, str]:
    """``{steps per agent: folder}`` of the run's population checkpoints (``checkpoints/``)."""
    base = os.path.join(run_folder, CHECKPOINTS_FOLDER)
    if not os.path.isdir(base):
        return {}
    pattern = re.compile(rf"^{re.escape(CHECKPOINT_PREFIX)}_(\d+)_steps$")
    found = {}
    for name in os.listdir(base):
        match = pattern.match(name)
        if match and os.path.isfile(os.path.join(base, name, MANIFEST_NAME)):
            found[int(match.group(1))] = os.path.join(base, name)
    return dict(sorted(found.items()))


def population_folder(run_folder: str, best: bool = False, checkpoint: Optional[int] = None,
                      last_checkpoint: bool = False) -> str:
    """The folder of the population to load from a run, as rl-zoo's ``--load-best``,
    ``--load-checkpoint K`` and ``--load-last-checkpoint`` pick a model: the run's final
    population by default, ``best/``, or the checkpoint at ``K`` steps per agent (or the last)."""
    if sum((bool(best), checkpoint is not None, bool(last_checkpoint))) > 1:
        raise ValueError("--load-best, --load-checkpoint and --load-last-checkpoint exclude each other")
    if best:
        folder = os.path.join(run_folder, BEST_FOLDER)
        if not os.path.isfile(os.path.join(folder, MANIFEST_NAME)):
            raise ValueError(f"{run_folder} has no best population ({BEST_FOLDER}/ is written by train.py "
                             "evaluations, --eval-freq)")
        return folder
    if checkpoint is not None or last_checkpoint:
        saved = list_checkpoints(run_folder)
        if not saved:
            raise ValueError(f"{run_folder} has no checkpoints ({CHECKPOINTS_FOLDER}/ is written with --save-freq)")
        if last_checkpoint:
            return saved[max(saved)]
        if int(checkpoint) not in saved:
            raise ValueError(f"{run_folder} has no checkpoint at {checkpoint} steps per agent; "
                             f"its checkpoints: {list(saved)}")
        return saved[int(checkpoint)]
    return run_folder
