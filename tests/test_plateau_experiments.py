"""benchmarks/plateau_experiments.py runs its settings through the suite's recorded run: a curve
with the language diagnostics of each evaluation's time, resumable, and summarised."""

import importlib.util
import os

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))


def _module():
    spec = importlib.util.spec_from_file_location("_plateau", os.path.join(ROOT, "benchmarks", "plateau_experiments.py"))
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def test_a_setting_becomes_overrides_of_its_yaml_entry():
    plateau = _module()
    spec = plateau.build_spec("msg_ent_0", 1, 30_000, 4096, 10, 0.95).setting
    assert spec.conf_entry == "ScoreG-v0-paper" and spec.budget == 10_000 and spec.stop_cross_sr == 0.95
    assert spec.hyperparams["clip_per_head"] is False
    assert spec.hyperparams["policy_kwargs"]["message_ent_coef"] == 0.0
    assert spec.hyperparams["policy_kwargs"]["action_ent_coef"] == 0.01  # the entry's other keys kept
    assert plateau.build_spec("defaults", 0, 30_000, 4096, 10, None).setting.conf_entry is None


def test_run_records_diagnostics_and_goes_on_and_summarises(tmp_path):
    plateau = _module()
    out, logs = str(tmp_path / "results"), str(tmp_path / "logs")
    rows = plateau.run_setting("lr_5e-4", 0, 3 * 4096, 4096, 4, None, out, log_folder=logs)
    assert [r["total_env_steps"] for r in rows] == [0, 3 * 4096]
    assert {"mi_bin", "mi_goal", "sens_action_tv_nothing", "train_share_success", "max_steps"} <= set(rows[-1])
    assert 0.0 <= rows[-1]["mi_bin"] and rows[-1]["max_steps"] == 10
    more = plateau.run_setting("lr_5e-4", 0, 6 * 4096, 4096, 4, None, out, log_folder=logs)  # goes on
    assert [r["total_env_steps"] for r in more] == [0, 3 * 4096, 6 * 4096]
    text = plateau.summarise(out, str(tmp_path / "plateau.md"))
    assert "`lr_5e-4` | 1 | 2.46e+04 |" in text
