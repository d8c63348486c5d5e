"""Search space: valid RecurrentPPO values, zoo formats, policy_kwargs merged without loss."""

import itertools
import json
import types

import optuna
import pytest
import yaml

from sb3_foraging.tuning.space import (
    DEFAULT_RPPO_SPACE,
    RppoSearchSpace,
    merge_policy_kwargs,
    parse_policy_kwargs,
    sample_rppo_params,
    sampled_keys,
    space_for_run,
    space_from_json,
    space_holding,
    space_to_json,
)

optuna.logging.set_verbosity(optuna.logging.WARNING)

BASE = {
    "n_timesteps": 3e7,
    "policy": "ForagingLstmPolicy",
    "n_envs": 128,
    "learning_rate": "lin_2.5e-4",
    "vf_coef": 0.5,
    "max_grad_norm": 0.5,
    "policy_kwargs": "dict(lstm_hidden_size=128, value_grad_to_lstm=True, "
                     "optimizer_kwargs=dict(eps=1e-5), activation_fn=nn.ReLU, action_ent_coef=0.01)",
}

PARAMS = dict(learning_rate=3e-4, lr_schedule="linear", n_steps=32, n_minibatches=4, n_epochs=4,
              clip_range=0.1, gamma=0.99, gae_lambda=0.95, action_ent_coef=0.02,
              message_ent_coef=0.002, lstm_hidden_size=64, turn_rollouts=2)


def fixed(**overrides):
    return optuna.trial.FixedTrial({**PARAMS, **overrides})


def test_known_values_and_zoo_formats():
    hp = sample_rppo_params(fixed(), BASE)
    assert hp["learning_rate"] == "lin_0.0003"
    assert hp["n_steps"] == 32 and hp["n_epochs"] == 4
    assert hp["batch_size"] == 128 * 32 // 4 == 1024          # the paper's 4 minibatches
    assert hp["turn_timesteps"] == 2 * 128 * 32               # two rollouts per turn
    assert (hp["clip_range"], hp["gamma"], hp["gae_lambda"]) == (0.1, 0.99, 0.95)
    # keys this space does not touch survive unchanged; the input is not modified
    for key in ("n_timesteps", "policy", "n_envs", "vf_coef", "max_grad_norm"):
        assert hp[key] == BASE[key]
    assert BASE["learning_rate"] == "lin_2.5e-4"
    constant = sample_rppo_params(fixed(lr_schedule="constant", learning_rate=1.23456e-4), BASE)
    assert constant["learning_rate"] == pytest.approx(1.235e-4) and isinstance(constant["learning_rate"], float)


def test_policy_kwargs_string_merge_keeps_yaml_keys():
    hp = sample_rppo_params(fixed(), BASE)
    assert isinstance(hp["policy_kwargs"], str)
    kw = parse_policy_kwargs(hp["policy_kwargs"])
    # YAML keys kept verbatim (expressions are not evaluated), sampled ones set/overridden
    assert kw["value_grad_to_lstm"] == "True"
    assert kw["optimizer_kwargs"] == "dict(eps=1e-5)"
    assert kw["activation_fn"] == "nn.ReLU"
    assert kw["lstm_hidden_size"] == "64"
    assert float(kw["action_ent_coef"]) == 0.02 and float(kw["message_ent_coef"]) == 0.002
    # and the string still evaluates the way the zoo does it (``nn`` in scope)
    relu = object()
    value = eval(hp["policy_kwargs"], {"nn": types.SimpleNamespace(ReLU=relu)})
    assert value["optimizer_kwargs"] == {"eps": 1e-5} and value["activation_fn"] is relu
    assert value["value_grad_to_lstm"] is True and value["lstm_hidden_size"] == 64


def test_policy_kwargs_dict_and_literal_and_missing():
    base = dict(BASE, policy_kwargs={"value_grad_to_lstm": False, "optimizer_kwargs": {"eps": 1e-5}})
    hp = sample_rppo_params(fixed(), base)
    assert hp["policy_kwargs"] == {"value_grad_to_lstm": False, "optimizer_kwargs": {"eps": 1e-5},
                                   "lstm_hidden_size": 64, "action_ent_coef": 0.02,
                                   "message_ent_coef": 0.002}
    assert base["policy_kwargs"] == {"value_grad_to_lstm": False, "optimizer_kwargs": {"eps": 1e-5}}
    literal = merge_policy_kwargs("{'net_arch': [64, 64], 'value_grad_to_lstm': True}", {"lstm_hidden_size": 32})
    assert eval(literal) == {"net_arch": [64, 64], "value_grad_to_lstm": True, "lstm_hidden_size": 32}
    no_kwargs = sample_rppo_params(fixed(), {"n_envs": 4})
    assert eval(no_kwargs["policy_kwargs"]) == {"lstm_hidden_size": 64, "action_ent_coef": 0.02,
                                                "message_ent_coef": 0.002}
    # a YAML round trip keeps the merged string intact
    assert yaml.safe_load(yaml.safe_dump(hp))["policy_kwargs"] == hp["policy_kwargs"]


@pytest.mark.parametrize("bad", ["dict(1, a=2)", "[1, 2]", "dict(a=", "{1: 2}", "dict(**x)"])
def test_bad_policy_kwargs_strings(bad):
    with pytest.raises(ValueError, match="policy_kwargs"):
        merge_policy_kwargs(bad, {"lstm_hidden_size": 8})


def test_batch_size_valid_for_every_geometry():
    """Every (n_envs, n_steps, n_minibatches) gives 1 <= batch_size <= rollout."""
    for n_envs, n_steps, n_mb in itertools.product((1, 3, 8, 128), DEFAULT_RPPO_SPACE.n_steps,
                                                   DEFAULT_RPPO_SPACE.n_minibatches):
        hp = sample_rppo_params(fixed(n_steps=n_steps, n_minibatches=n_mb), {"n_envs": n_envs})
        rollout = n_envs * n_steps
        assert 1 <= hp["batch_size"] <= rollout
        if rollout % n_mb == 0:
            assert rollout % hp["batch_size"] == 0
        assert hp["turn_timesteps"] % rollout == 0


def test_real_trials_sample_inside_the_space():
    study = optuna.create_study(sampler=optuna.samplers.RandomSampler(seed=3))
    for _ in range(20):
        hp = sample_rppo_params(study.ask(), BASE)
        lr = float(hp["learning_rate"][4:]) if isinstance(hp["learning_rate"], str) else hp["learning_rate"]
        assert 1e-5 * 0.999 <= lr <= 3e-3 * 1.001
        kw = parse_policy_kwargs(hp["policy_kwargs"])
        assert 1e-4 * 0.999 <= float(kw["action_ent_coef"]) <= 0.1 * 1.001
        assert int(kw["lstm_hidden_size"]) in DEFAULT_RPPO_SPACE.lstm_hidden_size


def test_fixed_single_choice_and_validation():
    space = RppoSearchSpace(lstm_hidden_size=(128,), learning_rate=(1e-3, 1e-3))
    study = optuna.create_study()
    trial = study.ask()
    hp = sample_rppo_params(trial, BASE, space)
    assert "learning_rate" not in trial.params and parse_policy_kwargs(hp["policy_kwargs"])["lstm_hidden_size"] == "128"
    with pytest.raises(ValueError, match="learning_rate"):
        RppoSearchSpace(learning_rate=(0.0, 1e-3))
    with pytest.raises(ValueError, match="lr_schedule"):
        RppoSearchSpace(lr_schedule=("cosine",))
    with pytest.raises(ValueError, match="n_envs"):
        sample_rppo_params(fixed(), {"n_envs": 0})


def test_token_exploration_anneal_is_sampled_only_when_the_space_has_it():
    base = {**BASE, "message_explore": 1.0, "message_explore_steps": 3_000_000}
    assert sample_rppo_params(fixed(), base)["message_explore_steps"] == 3_000_000  # the default space keeps it
    space = RppoSearchSpace(message_explore_steps=(0, 500_000))
    on = sample_rppo_params(fixed(message_explore_steps=500_000), base, space)
    assert (on["message_explore"], on["message_explore_steps"]) == (1.0, 500_000)
    off = sample_rppo_params(fixed(message_explore_steps=0), base, space)
    assert (off["message_explore"], off["message_explore_steps"]) == (0.0, None)
    with pytest.raises(ValueError, match="message_explore_steps"):
        RppoSearchSpace(message_explore_steps=(-1,))


def test_speaker_space_holds_the_defaults_it_does_not_sweep():
    from sb3_foraging.tuning.space import SPEAKER_SPACE

    study = optuna.create_study(sampler=optuna.samplers.RandomSampler(seed=1))
    for _ in range(10):
        trial = study.ask()
        hp = sample_rppo_params(trial, BASE, SPEAKER_SPACE)
        assert set(trial.params) == {"learning_rate", "lr_schedule", "n_steps", "n_minibatches", "n_epochs",
                                     "clip_range", "gamma", "gae_lambda", "message_ent_coef",
                                     "lstm_hidden_size", "turn_rollouts", "message_explore_steps"}
        assert isinstance(hp["learning_rate"], float) and 2e-4 * 0.999 <= hp["learning_rate"] <= 2e-3 * 1.001
        assert (hp["n_steps"], hp["gamma"], hp["gae_lambda"]) == (32, 0.99, 0.95)
        assert hp["batch_size"] in (128 * 32 // 2, 128 * 32 // 4, 128 * 32 // 8)
        assert parse_policy_kwargs(hp["policy_kwargs"])["action_ent_coef"] == "0.01"


def test_the_language_space_sweeps_the_anneal_and_holds_the_rollout_and_network():
    from sb3_foraging.tuning.space import LANGUAGE_SPACE, SEARCH_SPACES, SPEAKER_SPACE, search_space

    base = {**BASE, "message_explore": 1.0, "message_explore_steps": 3_000_000}
    study = optuna.create_study(sampler=optuna.samplers.RandomSampler(seed=2))
    anneals = set()
    for _ in range(20):
        hp = sample_rppo_params(study.ask(), base, LANGUAGE_SPACE)
        assert (hp["n_steps"], hp["gamma"], hp["gae_lambda"], hp["turn_timesteps"]) == (32, 0.99, 0.95, 128 * 32)
        assert isinstance(hp["learning_rate"], float) and 2e-4 * 0.999 <= hp["learning_rate"] <= 2e-3 * 1.001
        kwargs = parse_policy_kwargs(hp["policy_kwargs"])
        assert kwargs["lstm_hidden_size"] == "128" and 3e-3 * 0.999 <= float(kwargs["action_ent_coef"]) <= 3e-2 * 1.001
        assert hp["message_explore"] == 1.0
        anneals.add(hp["message_explore_steps"])
    assert anneals == {750_000, 1_500_000, 3_000_000}  # every anneal the full game ran with, never 0
    assert (search_space("language"), search_space("speaker"), search_space("default")) == (
        LANGUAGE_SPACE, SPEAKER_SPACE, DEFAULT_RPPO_SPACE)
    with pytest.raises(ValueError, match=r"--search-space 'langauge' is not one of \['default', 'language', 'speaker'\]"):
        search_space("langauge")
    assert set(SEARCH_SPACES) == {"default", "language", "speaker"}


def test_a_run_that_fixes_its_turn_length_is_swept_without_it():
    assert "turn_timesteps" in sample_rppo_params(fixed(), BASE)  # sequential turns: k rollouts
    for rounds, turn in (("parallel", None), ("sequential", 8192)):
        space = space_for_run(DEFAULT_RPPO_SPACE, rounds, turn)
        assert space.turn_rollouts == () and "turn_timesteps" not in sampled_keys(space)
        params = {k: v for k, v in PARAMS.items() if k != "turn_rollouts"}
        hp = sample_rppo_params(optuna.trial.FixedTrial(params), BASE, space)
        assert "turn_timesteps" not in hp  # the run's own turn length (one rollout in parallel rounds)
    assert space_for_run(DEFAULT_RPPO_SPACE) is DEFAULT_RPPO_SPACE
    explore = RppoSearchSpace(message_explore_steps=(0, 500_000), extra={"vf_coef": 0.5})
    assert set(sampled_keys(explore)) == {"learning_rate", "n_steps", "batch_size", "n_epochs", "clip_range", "gamma",
                                          "gae_lambda", "turn_timesteps", "message_explore",
                                          "message_explore_steps", "vf_coef"}


def test_the_values_a_sweep_is_given_are_held_in_every_trial():
    given = {"n_steps": 8, "batch_size": 32, "n_epochs": 1, "learning_rate": "lin_0.000123456", "gamma": 0.9,
             "turn_timesteps": 256, "policy_kwargs": {"action_ent_coef": 0.0123456, "lstm_hidden_size": 64}}
    space = space_holding(DEFAULT_RPPO_SPACE, given, n_envs=8)
    for seed in range(3):
        trial = optuna.create_study(sampler=optuna.samplers.RandomSampler(seed)).ask()
        hp = sample_rppo_params(trial, {**BASE, "n_envs": 8, "turn_timesteps": 256}, space)
        assert {k: hp[k] for k in given if k != "policy_kwargs"} == {
            **{k: v for k, v in given.items() if k != "policy_kwargs"}, "learning_rate": "lin_0.000123456"}
        kwargs = parse_policy_kwargs(hp["policy_kwargs"])
        assert (kwargs["action_ent_coef"], kwargs["lstm_hidden_size"]) == ("0.0123456", "64")  # exactly, not rounded
        assert hp["clip_range"] in DEFAULT_RPPO_SPACE.clip_range  # what is not given is still searched
        assert "learning_rate" not in trial.params and "clip_range" in trial.params
    assert space_holding(DEFAULT_RPPO_SPACE, {"n_envs": 8}, 8) is DEFAULT_RPPO_SPACE
    with pytest.raises(ValueError, match="learning_rate='fast'"):
        space_holding(DEFAULT_RPPO_SPACE, {"learning_rate": "fast"}, 8)
    with pytest.raises(ValueError, match="clip_range='lin_0.2': a sweep holds a number"):
        space_holding(DEFAULT_RPPO_SPACE, {"clip_range": "lin_0.2"}, 8)


def test_a_space_survives_the_round_trip_through_a_study():
    space = space_holding(space_for_run(DEFAULT_RPPO_SPACE, "parallel"), {"learning_rate": 1e-3}, 8)
    assert space_from_json(json.loads(json.dumps(space_to_json(space)))) == space
