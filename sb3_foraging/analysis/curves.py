"""Learning curves of training runs: load what a run recorded, plot it against env steps.

Why: a run folder records its progress in three kinds of rows, each with its own step column,
and a reader wants one picture (is the population solving the game, and is a language forming
before it does?). Sources, all optional:

- ``evaluations.csv`` (``PopulationEvalCallback``): ``steps_per_agent``, ``total_env_steps``,
  ``cross_sr``, ``self_sr``, ``ic``, ``mean_return``, ``share_<outcome>`` on held-out test
  scores (deterministic policies). The time-to-solve curves in ``benchmarks/results/``, a
  run's ``curve.csv`` and the plateau-experiment curves have the same flat columns; there MI and
  listener columns (``mi_bin``, ``sens_action_tv_token``, ...) and ``train_share_success`` are
  the training diagnostics.
- ``population.progress.csv`` (the population's SB3 logger): ``eval/*`` rows (used when there
  is no ``evaluations.csv``) and ``diag/*`` rows, the mean over agents of each agent's last turn.
- ``agent_<i>.progress.csv`` (each agent's SB3 logger, one row per rollout): ``diag/*`` against
  ``time/total_timesteps``.

Series are keyed ``eval/<name>`` (evaluation) and ``diag/<name>`` (training diagnostics, sampled
tokens and actions). A column a source lacks, or a cell that is empty or NaN, gives no point:
nothing is drawn as zero; a failure share that is 0 throughout (wrong order in ScoreG) is left
out of its panel. The x axis is env steps per agent (what ``-n`` counts, exact in every
source) or the population's env steps (``total_env_steps`` where recorded, else N times the
steps per agent, which is what it is at every turn end where all agents have trained equally).
Figures draw on their own Agg canvas (no pyplot) and are written atomically.
"""

from __future__ import annotations

import csv
import glob
import io
import math
import os
import re
import warnings
from dataclasses import dataclass, field
from typing import Optional, Sequence

import numpy as np

__all__ = [
    "Series",
    "RunCurves",
    "PANELS",
    "Line",
    "Panel",
    "panel_lines",
    "CURVES_PNG",
    "read_csv_columns",
    "load_curves",
    "plot_curves",
    "write_run_curves",
    "first_crossings",
    "crossings_table",
]

#: file name of the learning-curve figure in a run folder
CURVES_PNG = "learning_curves.png"

#: flat curve files a run folder may hold, in order of preference
_FLAT_FILES = ("evaluations.csv", "curve.csv")
_OUTCOMES = ("success", "wrong_item", "wrong_order", "timeout")
_EVAL_COLUMNS = ("cross_sr", "self_sr", "ic", "mean_return") + tuple(f"share_{o}" for o in _OUTCOMES)
_DIAG_PREFIXES = ("mi_", "h_", "sens_")
#: failure shares left out of a panel where they are 0 throughout (success 0 is a result: kept)
_NEVER_SKIPPED = tuple(f"share_{o}" for o in _OUTCOMES if o != "success")


@dataclass
class Series:
    """One curve: ``steps`` (env steps per agent), ``values`` and ``total`` (population env steps)."""

    steps: np.ndarray
    values: np.ndarray
    total: np.ndarray

    def x(self, axis: str) -> np.ndarray:
        return self.steps if axis == "agent" else self.total


@dataclass
class RunCurves:
    """The curves of one run: ``population`` and per-agent series by key, plus what is known of it."""

    name: str
    source: str
    n_agents: Optional[int] = None
    game: Optional[str] = None
    population: dict = field(default_factory=dict)
    agents: list = field(default_factory=list)

    @property
    def keys(self) -> set:
        out = set(self.population)
        for agent in self.agents:
            out.update(agent)
        return out


#: (title, y label, [(key, legend label)], [(chance key, label)], y limits or None)
PANELS = (
    ("Evaluation (held-out test scores)", "success rate",
     [("eval/cross_sr", "Cross-SR"), ("eval/self_sr", "Self-SR")], [], (0.0, 1.0)),
    ("Outcome shares (evaluation)", "share of episodes",
     [(f"eval/share_{o}", o.replace("_", " ")) for o in _OUTCOMES], [], (0.0, 1.0)),
    ("Outcome shares in training (sampled)", "share of episodes",
     [(f"diag/share_{o}", o.replace("_", " ")) for o in _OUTCOMES], [], (0.0, 1.0)),
    ("Speaker: MI(token; {attribute})", "bits",
     [("diag/mi_bin_first", "first token"), ("diag/mi_bin", "all tokens")],
     [("diag/mi_bin_first_chance", "chance (first)"), ("diag/mi_bin_chance", "chance (all)")], None),
    ("Listener: action change (TV)", "total variation",
     [("diag/sens_action_tv_token", "received token -> other"),
      ("diag/sens_action_tv_nothing", "received token -> none")], [], None),
)


# --------------------------------------------------------------------------- reading
def _number(text) -> float:
    if text is None:
        return math.nan
    try:
        return float(text)
    except ValueError:
        return math.nan


def read_csv_columns(path: str) -> dict:
    """``{column: float array}`` of a CSV file; empty or non-numeric cells are NaN."""
    path = os.fspath(path)
    with open(path, newline="", encoding="utf-8") as handle:
        reader = csv.reader(handle)
        header = next(reader, None)
        if header is None:
            return {}
        rows = [row for row in reader if row]
    columns = {}
    for k, name in enumerate(header):
        columns[name] = np.array([_number(row[k]) if k < len(row) else math.nan for row in rows], dtype=np.float64)
    return columns


def _series(steps: np.ndarray, values: np.ndarray, total: Optional[np.ndarray], n_agents: Optional[int]) -> Optional[Series]:
    if total is None:
        total = steps * n_agents if n_agents else np.full_like(steps, math.nan)
    keep = np.isfinite(steps) & np.isfinite(values)
    if not keep.any():
        return None
    order = np.argsort(steps[keep], kind="stable")
    return Series(steps[keep][order], values[keep][order], total[keep][order])


def _flat_key(column: str) -> Optional[str]:
    """The series key of a flat curve column (``None``: not a curve column)."""
    if column in _EVAL_COLUMNS:
        return f"eval/{column}"
    if column.startswith("train_share_"):
        return "diag/" + column[len("train_"):]
    if column.startswith(_DIAG_PREFIXES):
        return f"diag/{column}"
    return None


def _infer_n_agents(steps: np.ndarray, total: np.ndarray) -> Optional[int]:
    ok = np.isfinite(steps) & np.isfinite(total) & (steps > 0)
    if not ok.any():
        return None
    ratio = float(np.median(total[ok] / steps[ok]))
    return int(round(ratio)) if ratio >= 1 and abs(ratio - round(ratio)) < 0.05 else None


def _load_flat(path: str, curves: RunCurves) -> None:
    """Series of a flat curve CSV (``evaluations.csv``, ``curve.csv``, time-to-solve curves)."""
    cols = read_csv_columns(path)
    if "steps_per_agent" not in cols:
        raise ValueError(f"curve file {path!r} has no 'steps_per_agent' column (columns: {', '.join(cols) or 'none'})")
    steps = cols["steps_per_agent"]
    total = cols.get("total_env_steps", cols.get("env_steps"))
    if curves.n_agents is None and total is not None:
        curves.n_agents = _infer_n_agents(steps, total)
    for column, values in cols.items():
        key = _flat_key(column)
        if key is not None and key not in curves.population:
            s = _series(steps, values, total, curves.n_agents)
            if s is not None:
                curves.population[key] = s


def _load_logger(path: str, step_column: str, prefixes: Sequence[str], n_agents: Optional[int]) -> dict:
    """``diag/*`` or ``eval/*`` series of an SB3 logger CSV, against ``step_column``."""
    cols = read_csv_columns(path)
    out = {}
    for column, values in cols.items():
        prefix = column.split("/", 1)[0]
        if prefix not in prefixes or column.endswith("/steps_per_agent"):
            continue
        steps = cols.get(step_column if "{}" not in step_column else step_column.format(prefix))
        if steps is None:
            continue
        s = _series(steps, values, None, n_agents)
        if s is not None:
            out[column] = s
    return out


def _manifest(folder: str) -> tuple[Optional[int], Optional[str]]:
    path = os.path.join(folder, "population.yml")
    if not os.path.isfile(path):
        return None, None
    from sb3_foraging.utils.io import load_yaml

    with open(path, encoding="utf-8") as handle:
        data = load_yaml(handle) or {}
    n = data.get("n_agents")
    return (int(n) if isinstance(n, int) else None), _game_of(str(data.get("env_id", "")))


def _game_of(text: str) -> Optional[str]:
    match = re.search(r"(ScoreRG|ScoreG|TemporalG|IndividualG)", text)
    return match.group(1) if match else None


def _agent_index(path: str) -> int:
    return int(re.search(r"agent_(\d+)\.progress\.csv$", path).group(1))


def _folder_name(folder: str) -> str:
    """A run folder's label: its name, with its setting in front for a suite run (``.../seed<k>``)."""
    folder = os.path.abspath(folder)
    base = os.path.basename(folder)
    return f"{os.path.basename(os.path.dirname(folder))}/{base}" if re.fullmatch(r"seed\d+", base) else base


def load_curves(path: str, name: Optional[str] = None) -> RunCurves:
    """The learning curves of a run folder or of one flat curve CSV (see the module docstring).

    :param name: legend label (default: the folder's name, or the CSV's file name without ``.csv``;
        a ``curve.csv`` by the folder that holds it, and a suite run's folder ``<setting>/seed<k>``
        by both, e.g. ``ScoreG-P2-FC-XP/seed0``).
    """
    path = os.fspath(path)
    if os.path.isfile(path):
        base = os.path.basename(path)
        default = base[: -len(".csv")] if base.endswith(".csv") else base
        if base == "curve.csv":  # a run folder's own curve: the file name says nothing, its folder does
            default = _folder_name(os.path.dirname(os.path.abspath(path)))
        curves = RunCurves(name or default, source=path, game=_game_of(default if base == "curve.csv" else base))
        if base.endswith("progress.csv"):
            raise ValueError(f"curve file {path!r}: pass the run folder that holds it, not the SB3 progress file")
        _load_flat(path, curves)
    elif os.path.isdir(path):
        folder = path.rstrip(os.sep) or path
        n_agents, game = _manifest(folder)
        agent_files = sorted(glob.glob(os.path.join(folder, "agent_*.progress.csv")), key=_agent_index)
        if n_agents is None and agent_files:
            n_agents = len(agent_files)
        curves = RunCurves(name or _folder_name(folder), source=folder, n_agents=n_agents, game=game)
        for flat in _FLAT_FILES:
            if os.path.isfile(os.path.join(folder, flat)):
                _load_flat(os.path.join(folder, flat), curves)
                break
        progress = os.path.join(folder, "population.progress.csv")
        if os.path.isfile(progress):
            for key, s in _load_logger(progress, "{}/steps_per_agent", ("eval", "diag"), curves.n_agents).items():
                curves.population.setdefault(key, s)
        for agent_file in agent_files:
            curves.agents.append(_load_logger(agent_file, "time/total_timesteps", ("diag",), curves.n_agents))
    else:
        raise ValueError(f"run: {path!r} is neither a run folder nor a curve CSV file")
    if not curves.keys:
        raise ValueError(
            f"run: {path!r} holds no learning curve (expected evaluations.csv, curve.csv, population.progress.csv "
            f"or agent_<i>.progress.csv in a run folder, or a curve CSV with steps_per_agent and cross_sr columns)")
    return curves


# --------------------------------------------------------------------------- plotting
_STYLES = ("-", "--", "-.", ":")


@dataclass
class Line:
    """One drawn line: ``run`` index, series ``key`` and ``label``, ``role`` and its points."""

    run: int
    key: str
    label: str
    role: str  # "population", "agent" (one per agent) or "chance"
    x: np.ndarray
    y: np.ndarray
    style: int = 0  # index of the series in its panel


@dataclass
class Panel:
    title: str
    ylabel: str
    ylim: Optional[tuple]
    lines: list


def _attribute(runs: Sequence[RunCurves]) -> str:
    games = {r.game for r in runs if r.game}
    if games == {"TemporalG"}:
        return "spawn time"
    if games and games <= {"ScoreG", "ScoreRG"}:
        return "score bin"
    return "private attribute"


def _never(run: RunCurves, key: str) -> bool:
    """True when every recorded value of ``key`` (population and agents) is exactly 0."""
    parts = [run.population.get(key)] + [agent.get(key) for agent in run.agents]
    values = [s.values for s in parts if s is not None]
    return bool(values) and all(not np.any(v) for v in values)


def panel_lines(runs: Sequence[RunCurves], x: str = "agent", per_agent: Optional[bool] = None) -> list:
    """The :class:`Panel` s of :data:`PANELS` that any run has data for, with the lines to draw.

    A series a run lacks gives no line; on ``x="total"`` a series without population env steps
    (N unknown) gives none either. ``per_agent`` (default: only for a single run) adds each
    agent's line of the series the agents recorded.
    """
    runs = list(runs)
    if not runs:
        raise ValueError("runs: expected at least one run")
    if x not in ("agent", "total"):
        raise ValueError(f"x: expected 'agent' or 'total', got {x!r}")
    per_agent = len(runs) == 1 if per_agent is None else bool(per_agent)
    attribute = _attribute(runs)

    def line(r_index, key, label, role, series, style):
        xs = series.x(x)
        keep = np.isfinite(xs)
        return Line(r_index, key, label, role, xs[keep], series.values[keep], style) if keep.any() else None

    panels = []
    for title, ylabel, keys, chance, ylim in PANELS:
        lines = []
        for r_index, run in enumerate(runs):
            for s_index, (key, label) in enumerate(keys):
                if key.split("/", 1)[1] in _NEVER_SKIPPED and _never(run, key):
                    continue  # a failure that never happened (wrong order in ScoreG) is left out
                candidates = [(run.population.get(key), "population")]
                if per_agent:
                    candidates += [(agent.get(key), "agent") for agent in run.agents]
                for series, role in candidates:
                    if series is not None:
                        lines.append(line(r_index, key, label, role, series, s_index))
            for c_index, (key, label) in enumerate(chance):
                if run.population.get(key) is not None:
                    lines.append(line(r_index, key, label, "chance", run.population[key], c_index))
        lines = [ln for ln in lines if ln is not None]
        if any(ln.role != "chance" for ln in lines):
            panels.append(Panel(title.format(attribute=attribute), ylabel, ylim, lines))
    if not panels:
        raise ValueError(f"runs: nothing to plot on x={x!r} in {', '.join(r.name for r in runs)}")
    return panels


def plot_curves(runs: Sequence[RunCurves], path: str, x: str = "agent", per_agent: Optional[bool] = None,
                title: Optional[str] = None, dpi: int = 100) -> str:
    """Draw :func:`panel_lines` and write a PNG to ``path``; returns ``path``.

    One run: one colour per series, the population thick, each agent thin in the same colour.
    Several runs: one colour per run (legend below: the run names), one line style per series.
    :param x: ``"agent"`` (env steps per agent) or ``"total"`` (the population's env steps).
    """
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure
    from matplotlib.lines import Line2D

    runs = list(runs)
    panels = panel_lines(runs, x=x, per_agent=per_agent)
    overlay = len(runs) > 1
    ncols = 2 if len(panels) in (2, 4) else min(len(panels), 3)
    nrows = math.ceil(len(panels) / ncols)
    fig = Figure(figsize=(4.4 * ncols, 3.1 * nrows + (0.35 if overlay else 0.0)), dpi=dpi)
    FigureCanvasAgg(fig)
    xlabel = "env steps per agent" if x == "agent" else "env steps (population)"
    for p_index, panel in enumerate(panels):
        ax = fig.add_subplot(nrows, ncols, p_index + 1)
        handles: dict = {}
        for ln in panel.lines:
            colour = f"C{ln.run % 10}" if overlay else f"C{ln.style % 10}"
            style = _STYLES[ln.style % len(_STYLES)] if overlay else "-"
            if ln.role == "chance":
                ax.plot(ln.x, ln.y, color=f"C{ln.run % 10}" if overlay else "0.55", linestyle=":", lw=1.0)
                handles.setdefault(ln.label, Line2D([], [], color="0.55", linestyle=":", label=ln.label))
                continue
            thin = ln.role == "agent"
            ax.plot(ln.x, ln.y, color=colour, linestyle=style, lw=0.6 if thin else 1.8, alpha=0.35 if thin else 1.0,
                    marker="o" if ln.x.size == 1 else None, markersize=2 if thin else 4)  # one point: a dot
            handles.setdefault(ln.label, Line2D([], [], color="0.3" if overlay else colour, linestyle=style,
                                                label=ln.label))
        if any(ln.role == "agent" for ln in panel.lines):
            handles["thin: each agent"] = Line2D([], [], color="0.5", lw=0.6, alpha=0.6, label="thin: each agent")
        ax.set_title(panel.title, fontsize=10)
        ax.set_xlabel(xlabel, fontsize=9)
        ax.set_ylabel(panel.ylabel, fontsize=9)
        ax.tick_params(labelsize=8)
        ax.ticklabel_format(axis="x", style="sci", scilimits=(0, 0))
        if panel.ylim is not None:
            ax.set_ylim(panel.ylim[0] - 0.02, panel.ylim[1] + 0.02)
        ax.grid(alpha=0.3)
        ax.legend(handles=list(handles.values()), fontsize=7, loc="best")
    if overlay:
        run_handles = [Line2D([], [], color=f"C{i % 10}", lw=1.8, label=run.name) for i, run in enumerate(runs)]
        fig.legend(handles=run_handles, loc="lower center", ncol=min(len(runs), 3), fontsize=8, frameon=False)
    if title:
        fig.suptitle(title, fontsize=11)
    fig.tight_layout(rect=(0, 0.06 if overlay else 0, 1, 1))
    buffer = io.BytesIO()
    fig.savefig(buffer, format="png")
    from sb3_foraging.utils.io import atomic_write_bytes

    return atomic_write_bytes(path, buffer.getvalue())


def write_run_curves(folder: str, out_dir: Optional[str] = None) -> Optional[str]:
    """Write ``learning_curves.png`` of a run folder into ``out_dir`` (default: the folder).

    Returns its path, or ``None`` when the folder recorded no curve (e.g. agents copied
    without their CSVs) or a curve file is unreadable (one warning line): an evaluation does
    not need them, so it never fails for their sake.
    """
    try:
        curves = load_curves(folder)
    except (ValueError, OSError, csv.Error) as exc:
        if "holds no learning curve" not in str(exc):
            warnings.warn(f"learning curves not plotted: {exc}", stacklevel=2)
        return None
    title = f"{curves.name}" + (f" (N={curves.n_agents})" if curves.n_agents else "")
    return plot_curves([curves], os.path.join(os.fspath(out_dir or folder), CURVES_PNG), title=title)


def first_crossings(run: RunCurves, thresholds: Sequence[float], key: str = "eval/cross_sr") -> dict:
    """``{threshold: (steps per agent, population env steps) or None}``: the first point of the
    population's ``key`` curve at or above each threshold (``None``: never reached).

    Why: how long a plateau lasts and when the language pays off are read off such crossings
    (Cross-SR 0.55: the population has left the no-information level; 0.95: solved), and a
    table of them compares runs of different lengths without reading curves by eye.
    """
    series = run.population.get(key)
    out = {}
    for threshold in dict.fromkeys(float(t) for t in thresholds):  # each value once, in order
        hit = None if series is None else np.flatnonzero(np.asarray(series.values) >= float(threshold))
        out[float(threshold)] = None if hit is None or hit.size == 0 else (
            float(series.steps[hit[0]]), float(series.total[hit[0]]))
    return out


def crossings_table(runs: Sequence[RunCurves], thresholds: Sequence[float], key: str = "eval/cross_sr") -> str:
    """A markdown table of :func:`first_crossings`: one row per run, ``per agent (population)``
    env steps in each cell, ``not reached (best b at s)`` where the curve never got there."""
    label = key.split("/", 1)[-1]
    thresholds = list(dict.fromkeys(float(t) for t in thresholds))
    head = "| run | " + " | ".join(f"{label} {t:g}" for t in thresholds) + " |"
    lines = [head, "|---|" + "---|" * len(thresholds)]
    for run in runs:
        cells = []
        series = run.population.get(key)
        for threshold, hit in first_crossings(run, thresholds, key).items():
            if hit is not None:
                cells.append(f"{hit[0]:.3g}" + (f" ({hit[1]:.3g})" if np.isfinite(hit[1]) else ""))
            elif series is None or len(series.values) == 0:
                cells.append("no curve")
            else:
                best = int(np.argmax(series.values))
                cells.append(f"not reached (best {series.values[best]:.3f} at {series.steps[best]:.3g})")
        lines.append(f"| {run.name} | " + " | ".join(cells) + " |")
    return "\n".join(lines)
