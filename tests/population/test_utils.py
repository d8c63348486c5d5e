"""Zoo-style hyperparameter loading / validation and atomic writes."""

import os

import pytest
import torch as th
import yaml
from stable_baselines3.common.utils import LinearSchedule

from sb3_foraging.agents import ForagingRPPO
from sb3_foraging.population.experiment import default_hyperparams_file
from sb3_foraging.utils.hyperparams import (
    load_hyperparams_file,
    parse_key_values,
    resolve_hyperparams,
    safe_eval,
    select_entry,
)
from sb3_foraging.utils.io import atomic_save_model, atomic_write_bytes, atomic_write_yaml, load_yaml


def test_safe_eval_accepts_zoo_policy_kwargs():
    value = safe_eval("dict(net_arch=[64, 64], activation_fn=nn.Tanh, optimizer_kwargs=dict(eps=1e-5), x=-2 * 3)")
    assert value == {"net_arch": [64, 64], "activation_fn": th.nn.Tanh, "optimizer_kwargs": {"eps": 1e-5}, "x": -6}
    assert safe_eval("th.optim.RMSprop") is th.optim.RMSprop
    assert safe_eval("{'a': (1, 2), 'b': None}") == {"a": (1, 2), "b": None}


@pytest.mark.parametrize("expr", ["__import__('os').system('true')", "open('x')", "os.getcwd", "[x for x in ()]",
                                  "dict(**{'a': 1})", "lambda: 1"])
def test_safe_eval_refuses_code(expr):
    with pytest.raises(ValueError):
        safe_eval(expr)


def test_parse_key_values_zoo_syntax():
    parsed = parse_key_values(["n_steps:64", "learning_rate:lin_1e-3", "policy_kwargs:dict(lstm_hidden_size=64)",
                               "normalize_advantage:False", "policy:ForagingLstmPolicy"])
    assert parsed == {"n_steps": 64, "learning_rate": "lin_1e-3", "policy_kwargs": {"lstm_hidden_size": 64},
                      "normalize_advantage": False, "policy": "ForagingLstmPolicy"}
    with pytest.raises(ValueError, match="'n_steps=64' must be key:value"):
        parse_key_values(["n_steps=64"])
    with pytest.raises(ValueError, match="key '1x'"):
        parse_key_values(["1x:3"])


def test_repository_yaml_has_every_game_and_the_paper_values():
    data = load_hyperparams_file(default_hyperparams_file())
    for env_id in ("ScoreG-v0", "TemporalG-v0", "IndividualG-v0", "ScoreRG-v0"):
        for name in (env_id, f"{env_id}-paper"):
            entry = dict(select_entry(data, name))
            # TemporalG-v0 talks across the grid before the paper's range 1 (a population's game
            # curriculum, applied at turn boundaries: not a ForagingRPPO hyperparameter)
            assert entry.pop("comm_range_schedule", None) == ("4->1@0.37" if name == "TemporalG-v0" else None)
            resolved = resolve_hyperparams(entry, ForagingRPPO, where=name)
            kw = resolved.algo_kwargs
            # ScoreG-v0 holds the best trial of the full-game study: 8 epochs of 2 minibatches, clip 0.2,
            # more action and less message entropy; every other entry the paper's PPO values
            tuned = name == "ScoreG-v0"
            assert resolved.n_envs == 128 and kw["n_steps"] == 32
            assert (kw["batch_size"], kw["n_epochs"]) == ((2048, 8) if tuned else (1024, 4))
            # TemporalG-v0 trains undiscounted: under 0.99 a timeout cost less than a wrong-order lift
            gamma = 1.0 if name == "TemporalG-v0" else 0.99
            clip = 0.2 if tuned else 0.1
            assert (kw["gamma"], kw["gae_lambda"], kw["clip_range"], kw["clip_range_vf"]) == (gamma, 0.95, clip, 0.1)
            assert kw["normalize_advantage"] is True and kw["vf_coef"] == 0.5 and kw["max_grad_norm"] == 0.5
            if name in ("ScoreG-v0", "TemporalG-v0"):  # the fastest setting found: constant lr, the own token
                assert kw["learning_rate"] == (5.125e-4 if tuned else 5e-4)
                assert resolved.env_kwargs == {"own_message": True}
                assert kw["message_explore"] == 1.0
                assert kw["message_explore_steps"] == (1_500_000 if tuned else 3_000_000)
            else:  # the paper's: linear to 0 over the run, the paper's observation
                assert isinstance(kw["learning_rate"], LinearSchedule) and kw["learning_rate"](1.0) == 2.5e-4
                assert kw["learning_rate"](0.5) == pytest.approx(1.25e-4)
                assert resolved.saved["learning_rate"] == "lin_2.5e-4"  # config.yml keeps the zoo string
                assert resolved.env_kwargs == {}
            pk = kw["policy_kwargs"]
            assert pk["optimizer_kwargs"] == {"eps": 1e-5}
            assert (pk["action_ent_coef"], pk["message_ent_coef"]) == ((0.01372, 0.0003506) if tuned else (0.01, 0.002))
            assert resolved.policy == "ForagingLstmPolicy" and resolved.n_timesteps > 0


def test_overrides_win_and_bad_values_name_the_key():
    entry = {"n_envs": 4, "n_steps": 8, "batch_size": 16, "learning_rate": 1e-3}
    resolved = resolve_hyperparams(entry, ForagingRPPO, overrides={"n_steps": 16, "turn_timesteps": 128})
    assert resolved.algo_kwargs["n_steps"] == 16 and resolved.turn_timesteps == 128
    assert resolved.saved["n_steps"] == 16
    assert resolve_hyperparams(entry, ForagingRPPO, overrides={"target_kl": 0.05}).algo_kwargs["target_kl"] == 0.05
    bad = [
        ({"n_stepz": 8}, "unknown hyperparameter 'n_stepz'"),
        ({"n_steps": 0}, "n_steps=0"),
        ({"n_steps": 2.5}, "n_steps=2.5"),
        ({"gamma": 1.5}, "gamma=1.5"),
        ({"learning_rate": "cos_1e-3"}, "learning_rate='cos_1e-3'"),
        ({"learning_rate": "lin_abc"}, "learning_rate='lin_abc'"),
        ({"policy_kwargs": "dict(a=os.system)"}, "policy_kwargs"),
        ({"policy_kwargs": "[1, 2]"}, "policy_kwargs"),
        ({"batch_size": 1000}, "batch_size=1000"),
        ({"n_envs": -1}, "n_envs=-1"),
        ({"env_kwargs": [1]}, "env_kwargs"),
        ({"target_kl": -1}, "target_kl=-1"),  # would stop every update before its first step
        ({"target_kl": 0}, "target_kl=0"),
        ({"seed": 5}, "seed is set by the command's --seed flag"),
        ({"device": "cuda"}, "device is set by the command's --device flag"),
        ({"verbose": 1}, "verbose is set by the command's --verbose flag"),
        ({"tensorboard_log": "tb"}, "tensorboard_log is set by the command's -tb / --tensorboard-log flag"),
    ]
    for override, message in bad:
        with pytest.raises(ValueError, match=message.replace("(", r"\(").replace("[", r"\[")):
            resolve_hyperparams(entry, ForagingRPPO, where="test.yml [X]", overrides=override)


def test_bad_yaml_files(tmp_path):
    path = tmp_path / "bad.yml"
    path.write_text("ScoreG-v0: [unclosed\n")
    with pytest.raises(ValueError, match="not valid YAML"):
        load_hyperparams_file(str(path))
    path.write_text("- 1\n- 2\n")
    with pytest.raises(ValueError, match="must map entry names"):
        load_hyperparams_file(str(path))
    path.write_text("ScoreG-v0: 3\n")
    with pytest.raises(ValueError, match="entry 'ScoreG-v0'"):
        load_hyperparams_file(str(path))
    with pytest.raises(ValueError, match="does not exist"):
        load_hyperparams_file(str(tmp_path / "missing.yml"))
    with pytest.raises(ValueError, match="no entry 'X'"):
        select_entry({"A": {}}, "X")


def test_exponent_numbers_without_a_dot_are_floats_in_every_yaml_file(tmp_path):
    """PyYAML reads ``5e-4`` as a string; a hyperparameter file written that way must train at 5e-4."""
    text = ("ScoreG-v0:\n  learning_rate: 5e-4\n  learning_rate_after: 1E-4\n  n_timesteps: 2e5\n"
            "  message_explore_steps: +1e6\n  gamma: 0.99\n  clip_range: lin_1e-1\n  note: \"5e-4\"\n"
            "  tagged: !!float 3e-4\n  policy: MultiInputLstmPolicy\n")
    assert yaml.safe_load(text)["ScoreG-v0"]["learning_rate"] == "5e-4"  # the YAML 1.1 rule this fixes
    path = tmp_path / "hp.yml"
    path.write_text(text)
    entry = load_hyperparams_file(str(path))["ScoreG-v0"]
    assert entry["learning_rate"] == 5e-4 and type(entry["learning_rate"]) is float
    assert entry["learning_rate_after"] == 1e-4
    assert entry["n_timesteps"] == 2e5 and entry["message_explore_steps"] == 1e6
    assert entry["gamma"] == 0.99 and entry["tagged"] == 3e-4
    # strings stay strings: schedules, quoted numbers, names
    assert entry["clip_range"] == "lin_1e-1" and entry["note"] == "5e-4" and entry["policy"] == "MultiInputLstmPolicy"
    kept = {k: entry[k] for k in ("learning_rate", "n_timesteps", "gamma", "clip_range", "policy")}
    resolved = resolve_hyperparams(kept | {"n_steps": 8, "batch_size": 8}, ForagingRPPO, where="hp.yml [ScoreG-v0]")
    assert resolved.algo_kwargs["learning_rate"] == 5e-4
    assert resolved.n_timesteps == 200_000 and type(resolved.n_timesteps) is int
    # the same rule in the other YAML files the package reads (manifests, suites, saved settings)
    assert load_yaml("a: 5e-4\nb: 1e6\nc: 12\nd: e5\ne: 1e\nf: .inf\n") == {
        "a": 5e-4, "b": 1e6, "c": 12, "d": "e5", "e": "1e", "f": float("inf")}
    assert yaml.safe_load("a: 5e-4") == {"a": "5e-4"}, "the loader must not change PyYAML's own SafeLoader"


def test_atomic_writes_replace_and_leave_no_temp_files(tmp_path):
    target = tmp_path / "sub" / "f.bin"
    atomic_write_bytes(target, b"one")
    atomic_write_bytes(target, b"two")
    assert target.read_bytes() == b"two"
    atomic_write_yaml(tmp_path / "m.yml", {"a": [1, 2], "v": th.__version__})
    assert yaml.safe_load(open(tmp_path / "m.yml")) == {"a": [1, 2], "v": str(th.__version__)}

    class Broken:
        def save(self, handle):
            handle.write(b"partial")
            raise KeyboardInterrupt

    atomic_write_bytes(tmp_path / "agent.zip", b"old")
    with pytest.raises(KeyboardInterrupt):
        atomic_save_model(Broken(), tmp_path / "agent.zip")
    assert (tmp_path / "agent.zip").read_bytes() == b"old"  # the previous checkpoint survives
    assert sorted(os.listdir(tmp_path)) == ["agent.zip", "m.yml", "sub"]
    assert os.listdir(tmp_path / "sub") == ["f.bin"]


def test_run_folders_follow_the_zoo_numbering(tmp_path):
    from sb3_foraging.utils.run_folder import find_run_folder, get_latest_run_id, next_run_folder

    logs = str(tmp_path)
    assert get_latest_run_id(logs, "rppo", "ScoreG-v0") == 0
    assert next_run_folder(logs, "rppo", "ScoreG-v0") == os.path.join(logs, "rppo", "ScoreG-v0_1")
    for name in ("ScoreG-v0_1", "ScoreG-v0_3", "ScoreG-v0_x", "ScoreG-v0_optuna_s", "TemporalG-v0_7"):
        os.makedirs(os.path.join(logs, "rppo", name))
    assert get_latest_run_id(logs, "rppo", "ScoreG-v0") == 3
    assert next_run_folder(logs, "rppo", "ScoreG-v0").endswith("ScoreG-v0_4")
    assert find_run_folder(logs, "rppo", "ScoreG-v0", 0).endswith("ScoreG-v0_3")
    assert find_run_folder(logs, "rppo", "ScoreG-v0", 1).endswith("ScoreG-v0_1")
    for exp_id, match in ((2, "does not exist"), (-1, "must be >= 0")):
        with pytest.raises(ValueError, match=match):
            find_run_folder(logs, "rppo", "ScoreG-v0", exp_id)


def test_two_runs_started_at_once_claim_two_folders_and_an_untrained_one_is_given_back(tmp_path):
    from sb3_foraging.utils.run_folder import (
        MANIFEST_NAME,
        claim_run_folder,
        find_run_folder,
        next_run_folder,
        release_run_folder,
    )

    logs = str(tmp_path / "logs")
    first, second = (claim_run_folder(logs, "rppo", "ScoreG-v0") for _ in range(2))
    assert (os.path.basename(first), os.path.basename(second)) == ("ScoreG-v0_1", "ScoreG-v0_2")
    assert next_run_folder(logs, "rppo", "ScoreG-v0").endswith("ScoreG-v0_3")  # the claims count
    with open(os.path.join(first, MANIFEST_NAME), "w") as f:
        f.write("n_agents: 2\n")
    # "latest" skips a folder with nothing saved in it (a run still starting, or one that crashed)
    assert find_run_folder(logs, "rppo", "ScoreG-v0", 0) == first
    with open(os.path.join(second, "args.yml"), "w") as f:
        f.write("seed: 1\n")
    assert release_run_folder(second) and not os.path.exists(second)
    assert not release_run_folder(first) and os.path.isfile(os.path.join(first, MANIFEST_NAME))
    kept = claim_run_folder(logs, "rppo", "ScoreG-v0")
    with open(os.path.join(kept, "agent_0.progress.csv"), "w") as f:
        f.write("time/total_timesteps\n")  # a logger made, nothing logged yet
    crashed = claim_run_folder(logs, "rppo", "ScoreG-v0")
    assert release_run_folder(kept) and not os.path.exists(kept)
    with open(os.path.join(crashed, "agent_0.progress.csv"), "w") as f:
        f.write("time/total_timesteps\n128\n")
    assert not release_run_folder(crashed) and os.path.isdir(crashed)  # it trained: its logs stay
    only = claim_run_folder(str(tmp_path / "fresh"), "rppo", "ScoreG-v0")
    assert release_run_folder(only) and not os.listdir(tmp_path / "fresh")
    with pytest.raises(ValueError, match="no run of IndividualG-v0"):
        find_run_folder(logs, "rppo", "IndividualG-v0", 0)
    shipped = os.path.join(logs, "pretrained", "ScoreG-P3-FC-XP")  # -f naming a population folder itself
    os.makedirs(shipped)
    open(os.path.join(shipped, "population.yml"), "w").close()
    assert find_run_folder(shipped, "rppo", "ScoreG-v0", 0) == shipped
