"""The suite's report: ``<out>/README.md`` with PNG figures, our numbers beside the paper's.

Rebuilt from the run folders (through :func:`~sb3_foraging.suite.table.collect_rows`) whenever a
run finishes, and by ``reproduce.py --report``. Every number is a mean +- std over the seeds
that finished (``n/k`` says how many of the planned seeds); a run that has not finished shows
as missing, never as zero, and figures simply leave its point out. The paper's numbers come
from each setting's ``paper`` entry of the suite file, cited by the table or figure they are in.
"""

from __future__ import annotations

import io
import json
import os
from collections import defaultdict
from typing import Optional, Sequence

import numpy as np

from sb3_foraging.suite.runner import CURVE_FILE, read_curve
from sb3_foraging.suite.settings import RunSpec, Suite
from sb3_foraging.suite.table import BELOW_BUDGET, collect_rows, write_runs
from sb3_foraging.utils.io import atomic_write_bytes, atomic_write_text

__all__ = ["build_report", "curve_band", "mean_std", "format_cell", "report_specs"]

MISSING = "missing"


def mean_std(values) -> Optional[tuple[float, float, int]]:
    """``(mean, std, n)`` of the values that are numbers, or ``None`` when there is none. NaN is
    left out (nothing measured); infinity is kept (an IC of inf: every cross pair failed while a
    self pair succeeded), so the mean is inf and its spread NaN."""
    vals = [float(v) for v in values if v is not None and not np.isnan(float(v))]
    if not vals:
        return None
    if not np.all(np.isfinite(vals)):
        return float(np.mean(vals)), float("nan"), len(vals)
    return float(np.mean(vals)), float(np.std(vals)), len(vals)


def format_cell(stats: Optional[tuple], planned: Optional[int] = None) -> str:
    """``0.953 +- 0.004 (2/3)``; ``missing`` when no seed finished."""
    if stats is None:
        return MISSING
    mean, std, n = stats
    text = f"{mean:.3f}" if n == 1 or not np.isfinite(std) else f"{mean:.3f} +- {std:.3f}"
    return text + (f" ({n}/{planned})" if planned else "")


def _paper_cell(value) -> str:
    if value is None:
        return "—"
    if isinstance(value, (list, tuple)):
        return f"{value[0]:.3f} +- {value[1]:.3f}" if len(value) > 1 else f"{value[0]:.3f}"
    return f"{float(value):.3f}" if isinstance(value, float) else str(value)


def _save_figure(fig, path: str) -> None:
    """The PNG written whole (another suite may rebuild the report at the same time)."""
    buffer = io.BytesIO()
    fig.savefig(buffer, format="png", dpi=90)
    atomic_write_bytes(path, buffer.getvalue())


def _done(rows: list[dict]) -> list[dict]:
    return [r for r in rows if r.get("status") == "done"]


# --------------------------------------------------------------------------- tables
def _comparison_table(suite: Suite, names: list[str], by_setting: dict, metrics: list[str]) -> list[str]:
    head = "| setting | " + " | ".join(f"{m} (ours) | {m} (paper)" for m in metrics) + " | paper source |"
    lines = [head, "|" + "---|" * (2 * len(metrics) + 2)]
    for name in names:
        setting = suite.settings[name]
        done = _done(by_setting.get(name, []))
        cells = []
        for m in metrics:
            cells.append(format_cell(mean_std(r.get(m) for r in done), len(by_setting.get(name, [])) or len(setting.seeds)))
            cells.append(_paper_cell(setting.paper.get(m)))
        lines.append(f"| `{name}` | " + " | ".join(cells) + f" | {setting.paper.get('source', '—')} |")
    return lines


#: the metrics of the Table 1 comparison (the others of a Table 1 setting go to the table below it)
TABLE1_METRICS = ["ls", "cross_sr", "self_sr"]


def _beside_paper(suite: Suite, names: list[str], by_setting: dict, shown: Sequence[str] = ()) -> list[str]:
    """One row per paper number of ``names`` (except those of ``shown`` settings already in Table 1)."""
    lines = ["| setting | metric | ours | paper | paper source |", "|---|---|---|---|---|"]
    for name in names:
        setting = suite.settings[name]
        done = _done(by_setting.get(name, []))
        for metric, value in setting.paper.items():
            if metric == "source" or (name in shown and metric in TABLE1_METRICS):
                continue
            ours = format_cell(mean_std(r.get(metric) for r in done), len(by_setting.get(name, [])) or len(setting.seeds))
            lines.append(f"| `{name}` | {metric} | {ours} | {_paper_cell(value)} | {setting.paper.get('source', '—')} |")
    return lines


def _ablations_table(suite: Suite, by_setting: dict) -> list[str]:
    """Cross-SR as trained and under each test-time message ablation, for the settings that ask for
    one: the drop under ``zero`` / ``noise`` is what the tokens' content is worth, the further drop
    under ``silence`` what their arrival alone is worth. Empty when no setting has an ablation."""
    from sb3_foraging.analysis.report import condition_tag
    from sb3_foraging.games.validation import ABLATIONS

    def pure(setting):  # the ablations evaluated alone, on the default test scores
        return {c["message_ablation"] for c in setting.conditions if set(c) == {"message_ablation"}}

    names = [n for n, s in suite.settings.items() if pure(s)]
    kinds = [k for k in ABLATIONS if k and any(k in pure(suite.settings[n]) for n in names)]
    if not names:
        return []
    lines = ["| setting | as trained | " + " | ".join(kinds) + " |", "|---|---|" + "---|" * len(kinds)]
    for name in names:
        setting = suite.settings[name]
        asked = pure(setting)
        done = _done(by_setting.get(name, []))
        cells = [format_cell(mean_std(r.get("cross_sr") for r in done), len(by_setting.get(name, [])) or len(setting.seeds))]
        cells += [format_cell(mean_std(r.get("cross_sr@" + condition_tag(ablation=k).lstrip("_")) for r in done),
                              len(by_setting.get(name, [])) or len(setting.seeds)) if k in asked else "—" for k in kinds]
        lines.append(f"| `{name}` | " + " | ".join(cells) + " |")
    return lines


def _runs_table(rows: list[dict]) -> list[str]:
    lines = ["| setting | seed | status | env steps | wall s | Cross-SR | Self-SR | IC | LS | topsim | "
             "best Cross-SR during training | node |",
             "|---|---|---|---|---|---|---|---|---|---|---|---|"]

    def f(v, fmt="{:.3f}"):
        return "" if v is None else (fmt.format(v) if isinstance(v, (int, float)) else str(v))

    for r in rows:
        if r.get("status") == "missing":
            continue
        lines.append(f"| `{r['setting']}` | {r['seed']} | {r.get('status')} | {f(r.get('env_steps'), '{:.3g}')} | "
                     f"{f(r.get('wall_s'), '{:.0f}')} | {f(r.get('cross_sr'))} | {f(r.get('self_sr'))} | "
                     f"{f(r.get('ic'))} | {f(r.get('ls'))} | {f(r.get('topsim'))} | {f(r.get('best_curve_cross_sr'))} | "
                     f"{r.get('node') or ''} |")
    return lines


# --------------------------------------------------------------------------- figures
def _plt():
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def _popsize_figure(suite: Suite, by_setting: dict, path: str) -> Optional[str]:
    names = suite.groups.get("popsize", ())
    points = defaultdict(lambda: defaultdict(dict))  # metric -> regime -> n -> stats
    for name in names:
        s = suite.settings[name]
        done = _done(by_setting.get(name, []))
        for metric in ("topsim", "ic", "ls"):
            # an IC of inf has no place on an axis: the figure leaves such seeds out, the tables show them
            stats = mean_std(v for v in (r.get(metric) for r in done) if v is None or np.isfinite(float(v)))
            if stats is not None:
                points[metric][s.regime][s.n_agents] = stats
    if not any(points[m] for m in points):
        return None
    plt = _plt()
    fig, axes = plt.subplots(1, 3, figsize=(11, 3.2))
    for ax, metric in zip(axes, ("topsim", "ic", "ls")):
        for regime, label in (("xp", "XP"), ("xpsp", "XP+SP")):
            data = points[metric].get(regime, {})
            if data:
                ns = sorted(data)
                ax.errorbar(ns, [data[n][0] for n in ns], yerr=[data[n][1] for n in ns], marker="o", capsize=3,
                            label=label)
        ax.set_xlabel("population size N")
        ax.set_title({"topsim": "topsim", "ic": "IC", "ls": "LS"}[metric])
        ax.grid(alpha=0.3)
    axes[0].legend()
    fig.tight_layout()
    _save_figure(fig, path)
    plt.close(fig)
    return path


def _distance_stats(rows: list[dict], out: str, key: str) -> dict:
    """Per distance: the mean over seeds of each report's per-distance mean (``social[key]``)."""
    per_distance = defaultdict(list)
    for r in rows:
        report = _read_report(out, r)
        stats = ((report or {}).get("social") or {}).get(key) or {}
        for d, v in stats.items():
            per_distance[int(d)].append(v["mean"])
    return {d: mean_std(v) for d, v in sorted(per_distance.items())}


def _read_report(out: str, row: dict, tag: str = "") -> Optional[dict]:
    path = os.path.join(out, row.get("folder") or "", f"report{tag}.json")
    try:
        with open(path, encoding="utf-8") as handle:
            return json.load(handle)
    except (OSError, json.JSONDecodeError):
        return None


def _networks_figure(suite: Suite, by_setting: dict, out: str, path: str) -> Optional[str]:
    names = suite.groups.get("networks", ())
    series = []
    for name in names:
        done = _done(by_setting.get(name, []))
        if done:
            series.append((name, _distance_stats(done, out, "ls_by_distance"), _distance_stats(done, out, "sr_by_distance")))
    if not series:
        return None
    plt = _plt()
    fig, axes = plt.subplots(1, 2, figsize=(10, 3.6))
    for name, ls, sr in series:
        label = name.replace("ScoreG-P15-", "")
        for ax, stats in ((axes[0], ls), (axes[1], sr)):
            ds = [d for d in stats if stats[d] is not None]
            if ds:
                ax.errorbar(ds, [stats[d][0] for d in ds], yerr=[stats[d][1] for d in ds], marker="o", capsize=2,
                            label=label)
    for ax, title in zip(axes, ("LS", "SR")):
        ax.set_xlabel("shortest-path distance")
        ax.set_title(f"{title} against social distance (N=15)")
        ax.grid(alpha=0.3)
    axes[1].legend(fontsize=7)
    fig.tight_layout()
    _save_figure(fig, path)
    plt.close(fig)
    return path


def _decoding_figure(suite: Suite, by_setting: dict, path: str) -> Optional[str]:
    bars = []  # (setting, attribute, accuracy stats, chance stats)
    for name in suite.settings:
        done = _done(by_setting.get(name, []))
        attrs = sorted({k[len("decode_"):] for r in done for k in r
                        if k.startswith("decode_") and not k.endswith("_chance") and r.get(k) is not None})
        for attr in attrs:
            acc = mean_std(r.get(f"decode_{attr}") for r in done)
            chance = mean_std(r.get(f"decode_{attr}_chance") for r in done)
            if acc is not None:
                bars.append((name, attr, acc, chance))
    if not bars:
        return None
    plt = _plt()
    fig, ax = plt.subplots(figsize=(max(5, 0.55 * len(bars) + 2), 3.6))
    x = np.arange(len(bars))
    ax.bar(x, [b[2][0] for b in bars], yerr=[b[2][1] for b in bars], capsize=2, label="decoded from messages")
    chance_x = [i for i, b in enumerate(bars) if b[3] is not None]
    ax.scatter(chance_x, [bars[i][3][0] for i in chance_x], marker="_", s=400, color="k", label="chance (majority)",
               zorder=3)
    ax.set_xticks(x)
    ax.set_xticklabels([f"{b[0]}\n{b[1]}" for b in bars], rotation=60, ha="right", fontsize=6)
    ax.set_ylabel("accuracy (integer message chains)")
    ax.set_ylim(0, 1)
    ax.legend(fontsize=7)
    fig.tight_layout()
    _save_figure(fig, path)
    plt.close(fig)
    return path


def curve_band(curves: list, points: int = 200) -> tuple:
    """``(grid, mean, low, high)`` of seeds' curves ``[(env_steps, cross_sr), ...]`` on a common
    grid up to the longest one. Each seed counts up to its own last point, so a seed still running
    cuts nobody short; ``low`` / ``high`` (the band, lowest to highest seed) are NaN where fewer
    than two seeds reached the step."""
    grid = np.linspace(0.0, max(float(x[-1]) for x, _ in curves), points)
    ys = np.full((len(curves), grid.size), np.nan)
    for i, (x, y) in enumerate(curves):
        reached = grid <= x[-1]
        ys[i, reached] = np.interp(grid[reached], x, y)
    several = np.sum(~np.isnan(ys), axis=0) > 1
    with np.errstate(invalid="ignore"):
        low = np.where(several, np.nanmin(ys, axis=0), np.nan)
        high = np.where(several, np.nanmax(ys, axis=0), np.nan)
    return grid, np.nanmean(ys, axis=0), low, high


def _curves_figure(suite: Suite, by_setting: dict, out: str, path: str) -> Optional[str]:
    series = []
    for name in suite.settings:
        curves = []
        for r in by_setting.get(name, []):
            if r.get("status") in (None, "missing"):
                continue
            rows = read_curve(os.path.join(out, r["folder"], CURVE_FILE))
            if len(rows) >= 2:
                curves.append((np.array([c["total_env_steps"] for c in rows], float),
                               np.array([c["cross_sr"] for c in rows], float)))
        if curves:
            series.append((name, curves))
    if not series:
        return None
    plt = _plt()
    fig, ax = plt.subplots(figsize=(7, 4))
    for name, curves in series:
        grid, mean, low, high = curve_band(curves)
        line, = ax.plot(grid, mean, label=f"{name} ({len(curves)} seeds)")
        if np.isfinite(low).any():
            ax.fill_between(grid, low, high, color=line.get_color(), alpha=0.2)
    ax.set_xlabel("env steps (population)")
    ax.set_ylabel("Cross-SR (held-out test scores)")
    ax.set_ylim(0, 1)
    ax.grid(alpha=0.3)
    ax.legend(fontsize=7)
    fig.tight_layout()
    _save_figure(fig, path)
    plt.close(fig)
    return path


# --------------------------------------------------------------------------- the page
def report_specs(suite: Suite, out: str) -> list[RunSpec]:
    """Every planned run of the suite file, and the other seeds that have a folder under
    ``<out>/runs/``: what is on disk, not what a command line chose, so every writer of the
    report (two suites side by side, ``--report``) writes the same one."""
    specs = suite.select()
    planned = {spec.key for spec in specs}
    for name, setting in suite.settings.items():
        folder = os.path.join(out, "runs", name)
        found = sorted(int(d[4:]) for d in (os.listdir(folder) if os.path.isdir(folder) else ())
                       if d.startswith("seed") and d[4:].isdigit())
        specs += [RunSpec(setting, seed) for seed in found if RunSpec(setting, seed).key not in planned]
    return specs


def build_report(suite: Suite, out: str, specs: Optional[list[RunSpec]] = None) -> str:
    """Write ``<out>/runs.csv``, the figures and ``<out>/README.md``; returns the README's path.

    ``specs``: the runs to list (default :func:`report_specs`: the planned runs, so that the
    missing ones show, and any other seed on disk).
    """
    specs = specs if specs is not None else report_specs(suite, out)
    os.makedirs(out, exist_ok=True)
    rows = collect_rows(specs, out)
    write_runs(os.path.join(out, "runs.csv"), rows)
    by_setting = defaultdict(list)
    for r in rows:
        by_setting[r["setting"]].append(r)
    figures = os.path.join(out, "figures")
    os.makedirs(figures, exist_ok=True)
    made = {
        "popsize": _popsize_figure(suite, by_setting, os.path.join(figures, "popsize.png")),
        "networks": _networks_figure(suite, by_setting, out, os.path.join(figures, "networks.png")),
        "decoding": _decoding_figure(suite, by_setting, os.path.join(figures, "decoding.png")),
        "curves": _curves_figure(suite, by_setting, out, os.path.join(figures, "curves.png")),
    }
    counts = defaultdict(int)
    for r in rows:
        counts[r.get("status") or MISSING] += 1
    lines = [
        "# Reproducing the paper: our runs beside its numbers",
        "",
        "Generated by `python scripts/reproduce.py --report` from the run folders under `runs/` "
        f"(suite file `{os.path.basename(suite.path)}`). Each cell: mean +- std over the seeds that finished, "
        "with (finished/planned); `missing`: no seed finished. Cross-SR, Self-SR, IC, LS and topsim are "
        "measured after training on held-out test scores with deterministic policies, on the episodes per "
        "ordered pair that each setting's `evaluation` asks for (the paper's suite: 1,000, as the paper).",
        "",
        "Runs: " + ", ".join(f"{n} {status}" for status, n in sorted(counts.items())) + f" (of {len(rows)} listed).",
        "",
        "Each +- is the standard deviation over seeds (NumPy's, ddof 0) of each seed's population-level number; "
        "the paper's +- is over agent pairs within its populations, so only the means compare.",
        "",
    ]
    short = [r for r in rows if r.get("status") == BELOW_BUDGET]
    if short:
        lines += [f"Finished below the budget their setting asks for now, so left out of every number "
                  f"below (the same command goes on with those that still have their population; move the "
                  f"others away to train them again): "
                  + ", ".join(f"`{r['setting']}` seed {r['seed']} ({(r.get('env_steps') or 0) / max(int(r.get('n_agents') or 1), 1):.3g} "
                              f"env steps per agent)" for r in short) + ".", ""]
    machines = sorted({r.get("machine") for r in rows if r.get("machine")})
    if machines:
        lines += ["Machines: " + "; ".join(machines) + ".", ""]
    table1 = [n for n in suite.groups.get("table1", ()) if n in suite.settings]
    if table1:
        lines += ["## Table 1: training regimes (paper: Table 1)", "",
                  "At N=2 the reference partners of LS are the two compared agents themselves, so one side of "
                  "each comparison is a self-play episode: where self-play fails (XP), that episode runs to "
                  "T_max, about twice a cross-play one, which caps LS near 0.5 whatever the tokens.", ""]
        lines += _comparison_table(suite, table1, by_setting, TABLE1_METRICS) + [""]
    others = [n for n in suite.settings if suite.settings[n].paper
              and (n not in table1 or set(suite.settings[n].paper) - {"source", *TABLE1_METRICS})]
    if others:
        lines += ["## Other numbers of the paper", ""]
        lines += _beside_paper(suite, others, by_setting, shown=table1) + [""]
    ablations = _ablations_table(suite, by_setting)
    if ablations:
        lines += ["## Message ablations", "",
                  "Cross-SR with the received tokens replaced at test time: `zero` (every token that arrives is "
                  "token 0) and `noise` (a uniform token) keep *that* a token arrives and take away what it says; "
                  "`silence` delivers none, which in TemporalG also hides that the partner is in range (paper: "
                  "Fig. ablation_all for zero and noise; silence is ours).", ""] + ablations + [""]
    captions = {
        "popsize": ("Population size", "topsim, IC and LS against population size (paper: Fig. comparison, "
                    "panels topsim_vs_pop, ic_vs_pop, ls_vs_pop; the paper gives these as figures only). A seed "
                    "whose IC is inf (every cross pair failed) is left out of the figure; the tables show it."),
        "networks": ("Social networks (N=15)", "LS and SR against shortest-path distance in the network "
                     "(paper: Fig. ring_ls_sr and ls_vs_dis / sr_vs_dis)."),
        "decoding": ("Decoding", "Accuracy of one-vs-rest logistic regression decoding item attributes from the "
                     "integer message chains, against the majority-class chance level (paper: Fig. decoding)."),
        "curves": ("Learning curves", "Cross-SR on held-out test scores during training: the mean over seeds, "
                   "the band from the lowest to the highest seed; each seed counts up to its own last point."),
    }
    for key, (title, caption) in captions.items():
        lines += [f"## {title}", "", caption, ""]
        lines += [f"![{key}](figures/{key}.png)" if made[key] else "No finished run yet: missing.", ""]
    lines += ["## All runs", "", "Also in `runs.csv`.", ""] + _runs_table(rows) + [""]
    failed = [r for r in rows if r.get("status") == "failed"]
    if failed:
        lines += ["### Failed runs", ""] + [f"- `{r['setting']}` seed {r['seed']}: {r.get('error')}" for r in failed] + [""]
    path = os.path.join(out, "README.md")
    atomic_write_text(path, "\n".join(lines))
    return path
