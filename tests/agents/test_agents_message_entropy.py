"""``train/message_entropy_head``: the message head's own entropy, next to the sampled mixture's."""

import math

import numpy as np
import pytest
import torch as th
from foraging_dummy import CueEnv
from stable_baselines3.common.env_util import make_vec_env

from sb3_foraging.agents import ForagingRPPO


def _model(**kwargs):
    env = make_vec_env(CueEnv, n_envs=2, seed=0)
    return ForagingRPPO("ForagingLstmPolicy", env, n_steps=16, batch_size=16, n_epochs=2, seed=0, **kwargs)


def _head_entropy(model, mix):
    """Mean message entropy over the rollout buffer's rows with the mixture weight set to ``mix``."""
    policy, saved = model.policy, float(model.policy.message_mix)
    policy.message_mix.fill_(mix)
    entropies = []
    with th.no_grad():
        for batch in model.rollout_buffer.get(None, shuffle=False):
            _, message = policy.head_probs(batch.observations, batch.lstm_states.pi, batch.episode_starts)
            entropies.append(-(message * th.log(message)).sum(dim=1))
    policy.message_mix.fill_(saved)
    return float(th.cat(entropies).mean())


@pytest.mark.parametrize("mix", [1.0, 0.5, 0.0])
def test_head_entropy_is_the_unmixed_heads(mix):
    # frozen weights (lr 0) so the logged means are over one policy; a peaked message head
    model = _model(learning_rate=0.0, message_explore=mix)
    with th.no_grad():
        model.policy.action_net.bias[model.policy.head_sizes[0]:] = th.tensor([4.0, 0.0, -1.0, 0.5])
    model.learn(32)
    logged = model.logger.name_to_value
    vocab = model.policy.head_sizes[1]
    head = _head_entropy(model, 0.0)
    assert head < math.log(vocab) - 0.5  # the peaked head is far from uniform
    assert logged["train/message_entropy_head"] == pytest.approx(head, abs=1e-4)
    assert logged["train/message_entropy"] == pytest.approx(_head_entropy(model, mix), abs=1e-4)
    if mix == 1.0:  # the mixture at weight 1 reads log V whatever the head does
        assert logged["train/message_entropy"] == pytest.approx(math.log(vocab), abs=1e-5)
    if mix == 0.0:
        assert logged["train/message_entropy_head"] == pytest.approx(logged["train/message_entropy"], abs=1e-6)
    # the hook that read the raw logits is gone after the update
    assert not model.policy.action_net._forward_hooks and getattr(model, "_action_net_outputs", None) is None
    assert np.isfinite(logged["train/action_entropy"])
