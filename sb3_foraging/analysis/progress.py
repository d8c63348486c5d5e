"""What an evaluation says while it runs: an estimate up front, then every phase as it goes.

Why: an evaluation at N=15 runs for half an hour, most of it fitting decoders after the last
episode was played; a bar that reaches 100 % and then nothing for 30 minutes reads as a hang.
:func:`estimate_seconds` gives the expected time per phase from rates measured on a 2-core
fp32 machine (the estimate is refined with the measured episode rate once the pair matrix is
done); :class:`Phases` prints one line when a phase starts and one when it ends, with a tqdm bar
for the phases that count something (episodes, speakers).
"""

from __future__ import annotations

import sys
import time
from typing import Optional, TextIO

__all__ = ["EPISODES_PER_S", "FIT_S_PER_EPISODE", "FIT_S_PER_SPLIT", "TSNE_S_PER_POINT", "Phases", "estimate_seconds",
           "format_seconds"]

#: evaluation episodes per second (all pairs batched; untrained agents play to T_max), one core
EPISODES_PER_S = 1500.0
#: decoder fitting seconds per random split of a speaker: a fixed part and a part per episode of
#: its dataset (~2 min per speaker with the defaults: 5000 episodes, 3 splits)
FIT_S_PER_SPLIT = 1.5
FIT_S_PER_EPISODE = 0.008
#: t-SNE seconds per embedded chain
TSNE_S_PER_POINT = 0.01


def format_seconds(seconds: float) -> str:
    """``42 s``, ``3.5 min`` or ``1.2 h``."""
    if seconds < 90:
        return f"{seconds:.0f} s"
    if seconds < 5400:
        return f"{seconds / 60:.1f} min"
    return f"{seconds / 3600:.1f} h"


def estimate_seconds(n_agents: int, n_episodes: int, language: bool, decoding: bool, n_speakers: int,
                     n_train: int, n_test: int, n_seeds: int, n_jobs: int, tsne_points: int, plots: bool,
                     episodes_per_s: float = EPISODES_PER_S) -> dict[str, float]:
    """Expected seconds of every phase (``{phase: seconds}``, phases that will not run left out)."""
    out = {"pair matrix": n_agents * n_agents * n_episodes / episodes_per_s}
    if language:
        out["language (LS, topsim)"] = 0.5 + 0.1 * n_agents * n_agents
    if decoding:
        per_speaker = (n_train + n_test)
        out["decoding episodes"] = n_speakers * per_speaker / episodes_per_s
        parallel = max(1, min(int(n_jobs), n_speakers))
        per_split = FIT_S_PER_SPLIT + per_speaker * FIT_S_PER_EPISODE
        out["decoding fits"] = n_speakers * max(1, n_seeds) * per_split / parallel
        if tsne_points:
            out["t-SNE"] = tsne_points * TSNE_S_PER_POINT
    if plots:
        out["plots"] = 3.0
    return out


class Phases:
    """Prints ``evaluate: <phase> ...`` when a phase starts and ``... done in <time>`` when it ends.

    ``bar(total, unit)`` gives a tqdm bar for the running phase (``update(k)``; only on a
    terminal, a log file gets the phase lines); with ``enabled=False`` nothing prints.
    """

    def __init__(self, enabled: bool = True, out: Optional[TextIO] = None, prefix: str = "evaluate") -> None:
        self.enabled = enabled
        self.out = out if out is not None else sys.stderr
        self.prefix = prefix
        self._name: Optional[str] = None
        self._start = 0.0
        self._bar = None

    def say(self, line: str) -> None:
        if self.enabled:
            from tqdm.auto import tqdm

            tqdm.write(f"{self.prefix}: {line}", file=self.out)
            self.out.flush()

    def start(self, name: str, detail: str = "", expected: Optional[float] = None) -> None:
        self.end()
        self._name, self._start = name, time.perf_counter()
        about = f" (about {format_seconds(expected)})" if expected is not None else ""
        self.say(f"{name}{' ' + detail if detail else ''}{about} ...")

    def bar(self, total: int, unit: str):
        """A tqdm bar for the running phase (closed by :meth:`end`); ``update`` is its callback."""
        from tqdm.auto import tqdm

        self._bar = tqdm(total=int(total), unit=unit, desc=f"{self.prefix}: {self._name}", file=self.out,
                         disable=None if self.enabled else True, dynamic_ncols=True, leave=False)
        return self._bar.update

    def end(self) -> Optional[float]:
        """End the running phase (if any); returns its seconds."""
        if self._name is None:
            return None
        if self._bar is not None:
            self._bar.close()
            self._bar = None
        seconds = time.perf_counter() - self._start
        self.say(f"{self._name} done in {format_seconds(seconds)}")
        self._name = None
        return seconds
