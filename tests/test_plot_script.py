"""scripts/plot.py and the evaluation's learning-curve figure on a real (tiny) training run."""

import os
import subprocess
import sys

import pytest

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
TRAIN = os.path.join(ROOT, "scripts", "train.py")
PLOT = os.path.join(ROOT, "scripts", "plot.py")
TTS_N3 = os.path.join(ROOT, "benchmarks", "results", "time_to_solve_ScoreG-v0_N3_xp_defaults_lr5e-4_seed0.csv")
PNG_MAGIC = b"\x89PNG\r\n\x1a\n"
ENV = {**os.environ, "OMP_NUM_THREADS": "1"}


def _run(script, args, cwd):
    return subprocess.run([sys.executable, script, *args], cwd=cwd, capture_output=True, text=True, timeout=300,
                          env=ENV)


@pytest.fixture(scope="module")
def run(tmp_path_factory):
    """A real 2-agent run folder (evaluations.csv, population and agent progress CSVs)."""
    cwd = tmp_path_factory.mktemp("plot")
    proc = _run(TRAIN, ["--algo", "rppo", "--env", "ScoreG-v0", "--population-size", "2", "-n", "128", "--seed", "5",
                        "-f", "logs", "--eval-freq", "64", "--eval-episodes", "4", "--num-threads", "1",
                        "--verbose", "0", "-params", "n_envs:8", "n_steps:8", "batch_size:32", "n_epochs:1"], cwd)
    assert proc.returncode == 0, proc.stderr
    return cwd, os.path.join(cwd, "logs", "rppo", "ScoreG-v0_1")


def _png(path):
    with open(path, "rb") as handle:
        return handle.read(8) == PNG_MAGIC


def test_one_run_writes_into_its_folder(run):
    cwd, folder = run
    proc = _run(PLOT, [folder], cwd)
    assert proc.returncode == 0, proc.stderr
    assert _png(os.path.join(folder, "learning_curves.png"))
    assert "ScoreG-v0_1" in proc.stdout


def test_real_run_has_every_panel(run):
    from sb3_foraging.analysis.curves import load_curves, panel_lines

    _, folder = run
    curves = load_curves(folder)
    assert curves.n_agents == 2 and len(curves.agents) == 2
    titles = [p.title for p in panel_lines([curves])]
    assert titles == ["Evaluation (held-out test scores)", "Outcome shares (evaluation)",
                      "Outcome shares in training (sampled)", "Speaker: MI(token; score bin)",
                      "Listener: action change (TV)"]


def test_overlay_and_errors(run, tmp_path, capsys):
    import importlib.util

    spec = importlib.util.spec_from_file_location("plot_script", PLOT)
    plot = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(plot)
    _, folder = run
    out = tmp_path / "both.png"
    assert plot.main([folder, TTS_N3, "--out", str(out), "--x", "total"]) == 0
    assert _png(out)
    assert "(ScoreG-v0_1, time_to_solve_ScoreG-v0_N3_xp_defaults_lr5e-4_seed0)" in capsys.readouterr().out
    assert plot.main([folder, TTS_N3, "--out", str(out), "--labels", "tiny", "N3"]) == 0
    assert "(tiny, N3)" in capsys.readouterr().out
    assert plot.main([TTS_N3, "--out", str(out), "--crossings", "0.55", "0.95"]) == 0
    table = capsys.readouterr().out.splitlines()
    assert table[1] == "| run | cross_sr 0.55 | cross_sr 0.95 |"
    # the committed N=3 curve: Cross-SR 0.55 first at 4.1e6 per agent, 0.95 at 5.5e6 (docs/plateau.md)
    assert table[3] == "| time_to_solve_ScoreG-v0_N3_xp_defaults_lr5e-4_seed0 | 4.1e+06 (1.23e+07) | 5.5e+06 (1.65e+07) |"
    assert plot.main([str(tmp_path / "missing")]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "missing' is neither a run folder" in err[0]
    with pytest.raises(SystemExit) as exc:
        plot.main([folder, "--labels", "a", "b"])
    assert exc.value.code == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert err == ["plot.py: error: --labels: 2 names for 1 runs (--help for the options)"]


def test_evaluation_writes_the_learning_curves(run, tmp_path):
    from sb3_foraging.analysis.report import evaluate_run

    _, folder = run
    report = evaluate_run(folder, n_episodes=4, language=False, decoding=False, tsne=False, progress=False,
                          output=str(tmp_path))
    assert "learning_curves.png" in report["plots"]
    assert _png(tmp_path / "learning_curves.png")
