"""Learning curves: what each source of a run folder gives, what is drawn, and the errors."""

import csv
import math
import os
import warnings

import numpy as np
import pytest
import yaml
from stable_baselines3.common.logger import configure

from sb3_foraging.analysis import curves
from sb3_foraging.analysis.diagnostics import SENSITIVITY_KEYS

ROOT = os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__))))
TTS_N3 = os.path.join(ROOT, "benchmarks", "results", "time_to_solve_ScoreG-v0_N3_xp_defaults_lr5e-4_seed0.csv")
FLAT = ["turn", "steps_per_agent", "total_env_steps", "wall_s", "cross_sr", "self_sr", "ic", "mean_return",
        "share_success", "share_wrong_item", "share_wrong_order", "share_timeout"]
PNG_MAGIC = b"\x89PNG\r\n\x1a\n"


def _write_flat(path, rows, columns=FLAT):
    with open(path, "w", newline="", encoding="utf-8") as handle:
        writer = csv.writer(handle)
        writer.writerow(columns)
        writer.writerows(rows)
    return str(path)


def _flat_row(steps, cross, n=3, ic="nan"):
    return [steps // 64, steps, n * steps, 1.0, cross, cross - 0.01, ic, 0.0, cross, 1 - cross, 0.0, 0.0]


def _sb3_rows(folder, name, rows):
    """Rows written by SB3's own CSV logger (keys may change between dumps, as in training)."""
    logger = configure(str(folder / name), ["csv"])
    for step, row in enumerate(rows):
        for key, value in row.items():
            logger.record(key, value)
        logger.dump(step=step)
    logger.close()
    os.replace(folder / name / "progress.csv", folder / f"{name}.progress.csv")
    os.rmdir(folder / name)


@pytest.fixture
def run_folder(tmp_path):
    """A 2-agent TemporalG run folder: evaluations.csv, population and agent progress CSVs."""
    folder = tmp_path / "TemporalG-v0_3"
    folder.mkdir()
    yaml.safe_dump({"n_agents": 2, "env_id": "TemporalG-v0"}, open(folder / "population.yml", "w"))
    _write_flat(folder / "evaluations.csv", [_flat_row(64, 0.1, n=2), _flat_row(128, 0.4, n=2)])
    diag = lambda steps, mi: {"diag/steps_per_agent": steps, "diag/mi_bin": mi, "diag/mi_bin_chance": 0.01,  # noqa: E731
                              **{f"diag/{k}": 0.1 for k in SENSITIVITY_KEYS}, "diag/share_success": 0.2}
    _sb3_rows(folder, "population", [diag(64, 0.05),
                                     {"eval/steps_per_agent": 64, "eval/cross_sr": 0.9},  # differs from evaluations.csv
                                     diag(128, 0.10)])
    for i in range(2):
        _sb3_rows(folder, f"agent_{i}", [
            {"time/total_timesteps": 32, "diag/mi_bin": 0.01 * (i + 1), "train/loss": 1.0},
            {"time/total_timesteps": 64, "train/loss": 0.5},  # no diagnostics this rollout
            {"time/total_timesteps": 96, "diag/mi_bin": 0.03 * (i + 1), "diag/mi_bin_first": float("nan")},
        ])
    return folder


def test_flat_curve_columns_steps_and_missing_values(tmp_path):
    path = _write_flat(tmp_path / "tts.csv", [_flat_row(0, 0.0), _flat_row(100, 0.5, ic=""), _flat_row(200, 0.9, ic=1.0)])
    run = curves.load_curves(path)
    assert run.name == "tts" and run.n_agents == 3  # N from total_env_steps / steps_per_agent
    cross = run.population["eval/cross_sr"]
    np.testing.assert_array_equal(cross.steps, [0, 100, 200])
    np.testing.assert_array_equal(cross.total, [0, 300, 600])
    np.testing.assert_allclose(cross.values, [0.0, 0.5, 0.9])
    ic = run.population["eval/ic"]  # "nan" and "" cells give no point, not a zero
    np.testing.assert_array_equal(ic.steps, [200])
    assert not any(key.startswith("diag/") for key in run.keys)  # no diagnostics columns, no diagnostics


def test_plateau_curve_columns_map_to_diagnostics(tmp_path):
    path = _write_flat(tmp_path / "baseline_seed0.csv", [["baseline", 0, 3000, 1000, 5.0, 0.3, 0.3, 0.1, 0.6, 0.02, 0.01, 0.2]],
                       columns=["setting", "seed", "env_steps", "steps_per_agent", "wall_s", "cross_sr", "self_sr",
                                "share_wrong_item", "share_timeout", "mi_bin", "sens_action_tv_token",
                                "train_share_success"])
    run = curves.load_curves(path)
    assert run.n_agents == 3
    assert run.population["diag/share_success"].values.tolist() == [0.2]
    assert run.population["diag/sens_action_tv_token"].total.tolist() == [3000]
    assert "eval/share_success" not in run.population


def test_committed_time_to_solve_curve_reaches_the_target():
    run = curves.load_curves(TTS_N3)
    cross = run.population["eval/cross_sr"]
    first = int(np.argmax(cross.values >= 0.95))
    assert cross.values[first] >= 0.95 and run.n_agents == 3 and run.game == "ScoreG"
    assert abs(cross.total[first] - 1.65e7) < 0.01e7  # what the README figure says


def test_run_folder_sources(run_folder):
    run = curves.load_curves(str(run_folder))
    assert run.name == "TemporalG-v0_3" and run.n_agents == 2 and run.game == "TemporalG"
    # evaluations.csv wins over the logger's eval/* rows
    np.testing.assert_allclose(run.population["eval/cross_sr"].values, [0.1, 0.4])
    mi = run.population["diag/mi_bin"]
    np.testing.assert_array_equal(mi.steps, [64, 128])
    np.testing.assert_array_equal(mi.total, [128, 256])  # N x steps per agent
    assert len(run.agents) == 2
    agent = run.agents[1]["diag/mi_bin"]
    np.testing.assert_array_equal(agent.steps, [32, 96])  # the rollout without diagnostics gives no point
    np.testing.assert_allclose(agent.values, [0.02, 0.06])
    assert "diag/mi_bin_first" not in run.agents[0]  # only NaN: no series
    assert all(not key.startswith("train/") for key in run.keys)


def test_logger_eval_rows_when_there_is_no_evaluations_csv(run_folder):
    os.remove(run_folder / "evaluations.csv")
    run = curves.load_curves(str(run_folder))
    np.testing.assert_allclose(run.population["eval/cross_sr"].values, [0.9])


def test_panels_draw_only_recorded_series(run_folder, tmp_path):
    run = curves.load_curves(str(run_folder))
    panels = {p.title: p for p in curves.panel_lines([run])}
    assert set(panels) == {"Evaluation (held-out test scores)", "Outcome shares (evaluation)",
                           "Outcome shares in training (sampled)", "Speaker: MI(token; spawn time)",
                           "Listener: action change (TV)"}
    outcome_keys = {ln.key for ln in panels["Outcome shares (evaluation)"].lines}
    # wrong order and timeout are 0 throughout: left out; success stays even where it is 0
    assert outcome_keys == {"eval/share_success", "eval/share_wrong_item"}
    mi = panels["Speaker: MI(token; spawn time)"].lines
    assert {(ln.key, ln.role) for ln in mi} == {("diag/mi_bin", "population"), ("diag/mi_bin", "agent"),
                                               ("diag/mi_bin_chance", "chance")}
    assert sum(ln.role == "agent" for ln in mi) == 2
    # several runs: no per-agent lines unless asked for
    overlay = curves.panel_lines([run, curves.load_curves(TTS_N3)], x="total")
    assert not any(ln.role == "agent" for p in overlay for ln in p.lines)
    assert {ln.run for ln in overlay[0].lines} == {0, 1}
    out = curves.plot_curves([run], tmp_path / "sub" / "c.png", title="t")
    assert open(out, "rb").read(8) == PNG_MAGIC


def test_eval_only_curve_gives_only_evaluation_panels():
    panels = curves.panel_lines([curves.load_curves(TTS_N3)])
    assert [p.title for p in panels] == ["Evaluation (held-out test scores)", "Outcome shares (evaluation)"]
    assert {ln.key for ln in panels[1].lines} == {"eval/share_success", "eval/share_wrong_item", "eval/share_timeout"}


def test_total_axis_needs_the_population_size(tmp_path):
    path = _write_flat(tmp_path / "c.csv", [[100, 0.5]], columns=["steps_per_agent", "cross_sr"])
    run = curves.load_curves(path)
    assert run.n_agents is None and math.isnan(run.population["eval/cross_sr"].total[0])
    assert curves.panel_lines([run], x="agent")
    with pytest.raises(ValueError, match="nothing to plot on x='total'"):
        curves.panel_lines([run], x="total")


def test_errors_name_the_bad_value(tmp_path, run_folder):
    with pytest.raises(ValueError, match="nope' is neither a run folder"):
        curves.load_curves(str(tmp_path / "nope"))
    empty = tmp_path / "empty"
    empty.mkdir()
    with pytest.raises(ValueError, match="holds no learning curve"):
        curves.load_curves(str(empty))
    bad = _write_flat(tmp_path / "probe.csv", [[1, 0.5]], columns=["env_steps", "sr"])
    with pytest.raises(ValueError, match="no 'steps_per_agent' column"):
        curves.load_curves(bad)
    with pytest.raises(ValueError, match="pass the run folder"):
        curves.load_curves(str(run_folder / "agent_0.progress.csv"))
    with pytest.raises(ValueError, match="'log'"):
        curves.panel_lines([curves.load_curves(str(run_folder))], x="log")
    with pytest.raises(ValueError, match="at least one run"):
        curves.panel_lines([])


def test_write_run_curves_never_fails_an_evaluation(tmp_path, run_folder):
    empty = tmp_path / "agents_only"
    empty.mkdir()
    assert curves.write_run_curves(str(empty)) is None  # nothing recorded: nothing written, no warning
    out = curves.write_run_curves(str(run_folder), str(tmp_path / "out"))
    assert out == str(tmp_path / "out" / curves.CURVES_PNG) and open(out, "rb").read(8) == PNG_MAGIC
    _write_flat(run_folder / "evaluations.csv", [[1, 2]], columns=["turn", "wall_s"])  # broken file
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        assert curves.write_run_curves(str(run_folder)) is None
    assert len(caught) == 1 and "steps_per_agent" in str(caught[0].message)


def test_first_crossings_and_their_table_on_a_hand_made_curve(tmp_path):
    path = _write_flat(tmp_path / "curve.csv", [_flat_row(0, 0.1), _flat_row(100, 0.56), _flat_row(200, 0.5),
                                                _flat_row(300, 0.96)])
    run = curves.load_curves(path, name="hand")
    hits = curves.first_crossings(run, [0.55, 0.95, 0.99])
    assert hits == {0.55: (100.0, 300.0), 0.95: (300.0, 900.0), 0.99: None}  # the first point at or above
    table = curves.crossings_table([run], [0.55, 0.99]).splitlines()
    assert table[0] == "| run | cross_sr 0.55 | cross_sr 0.99 |"
    assert table[2] == "| hand | 100 (300) | not reached (best 0.960 at 300) |"
    assert "no curve" in curves.crossings_table([run], [0.5], key="eval/nothing")
    twice = curves.crossings_table([run], [0.55, 0.55]).splitlines()  # a repeated value: one column
    assert twice[0] == "| run | cross_sr 0.55 |" and twice[2] == "| hand | 100 (300) |"
    run.population["eval/cross_sr"].total[:] = np.nan  # no population count known: per agent only
    assert curves.crossings_table([run], [0.55]).splitlines()[2] == "| hand | 100 |"


def test_a_suite_runs_curve_csv_is_named_by_its_setting_and_seed(tmp_path):
    folder = tmp_path / "runs" / "TemporalG-P3-FC-XP" / "seed1"
    folder.mkdir(parents=True)
    run = curves.load_curves(_write_flat(folder / "curve.csv", [_flat_row(0, 0.1), _flat_row(100, 0.5)]))
    assert run.name == "TemporalG-P3-FC-XP/seed1" and run.game == "TemporalG"
    assert curves.load_curves(str(folder / "curve.csv"), name="mine").name == "mine"
    assert curves.load_curves(str(folder)).name == "TemporalG-P3-FC-XP/seed1"  # the folder reads the same
    other = tmp_path / "tts"
    other.mkdir()
    assert curves.load_curves(_write_flat(other / "curve.csv", [_flat_row(0, 0.1)])).name == "tts"
