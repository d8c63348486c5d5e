"""ForagingExtractor: shapes, message path == embedding lookup, no-encoder option, bad args."""

import numpy as np
import pytest
import torch as th
from gymnasium import spaces
from stable_baselines3.common.preprocessing import preprocess_obs

from sb3_foraging.agents import ForagingExtractor


def obs_space(channels=2, view=3, vocab=4):
    return spaces.Dict(
        {
            "grid": spaces.Box(0.0, 1.0, (channels, view, view), np.float32),
            "position": spaces.Box(0.0, 1.0, (2,), np.float32),
            "message": spaces.Discrete(vocab + 1),
        }
    )


def batch(space, n=7, seed=0):
    rng = np.random.default_rng(seed)
    return {
        "grid": th.as_tensor(rng.random((n, *space["grid"].shape), dtype=np.float32)),
        "position": th.as_tensor(rng.random((n, 2), dtype=np.float32)),
        "message": th.as_tensor(rng.integers(0, space["message"].n, n)),
    }


@pytest.mark.parametrize("channels,view", [(1, 3), (2, 3), (1, 5), (2, 5)])
def test_shapes_and_layers(channels, view):
    space = obs_space(channels, view)
    ext = ForagingExtractor(space)
    assert ext.features_dim == 36
    widths = [m.out_features for m in ext.grid_net if isinstance(m, th.nn.Linear)]
    assert widths == [256, 256, 128, 16]
    assert ext.grid_net[0].in_features == channels * view * view
    assert sum(isinstance(m, th.nn.ReLU) for m in ext.grid_net) == 4
    assert ext.message_embedding.weight.shape == (5, 16)
    out = ext(preprocess_obs(batch(space), space))
    assert out.shape == (7, 36)


def test_message_path_equals_embedding_lookup():
    space = obs_space()
    ext = ForagingExtractor(space)
    raw = batch(space, n=11)
    pre = preprocess_obs(raw, space)  # SB3 one-hot (collection layout (B, n))
    lookup = ext.message_embedding(raw["message"].long())
    th.testing.assert_close(ext.message_embedding_of(pre["message"]), lookup, rtol=0, atol=1e-6)
    # rollout-buffer layout: Discrete stored as (B, 1) float -> one-hot (B, 1, n)
    buffered = preprocess_obs({**raw, "message": raw["message"].float().reshape(-1, 1)}, space)
    assert buffered["message"].shape == (11, 1, 5)
    th.testing.assert_close(ext.message_embedding_of(buffered["message"]), lookup, rtol=0, atol=1e-6)
    # integer ids too
    th.testing.assert_close(ext.message_embedding_of(raw["message"]), lookup, rtol=0, atol=1e-6)
    # the message features are Linear+ReLU of the lookup, in columns 20:36
    features = ext(pre)
    th.testing.assert_close(features[:, 20:], th.relu(ext.message_net[0](lookup)), rtol=0, atol=1e-6)
    th.testing.assert_close(features[:, 16:20], ext.position_net(raw["position"]), rtol=0, atol=1e-6)


def test_resizing_and_position_activation():
    space = obs_space(1, 5)
    ext = ForagingExtractor(space, grid_layers=(64, 8), position_dim=3, position_activation="relu", embed_dim=5, message_dim=6)
    assert ext.features_dim == 8 + 3 + 6
    assert ext.message_embedding.weight.shape == (5, 5)
    assert isinstance(ext.position_net[-1], th.nn.ReLU)
    assert ext(preprocess_obs(batch(space), space)).shape == (7, 17)


def test_no_encoder_is_plain_flatten():
    space = obs_space(2, 3, vocab=4)
    ext = ForagingExtractor(space, encoder="none")
    assert ext.features_dim == 18 + 2 + 5
    assert len(list(ext.parameters())) == 0
    raw = batch(space)
    pre = preprocess_obs(raw, space)
    expected = th.cat([raw["grid"].reshape(7, -1), raw["position"], th.nn.functional.one_hot(raw["message"], 5).float()], 1)
    th.testing.assert_close(ext(pre), expected)


@pytest.mark.parametrize(
    "kwargs,word",
    [
        ({"encoder": "cnn"}, "encoder"),
        ({"grid_layers": ()}, "grid_layers"),
        ({"embed_dim": 0}, "embed_dim"),
        ({"position_activation": "gelu"}, "position_activation"),
    ],
)
def test_bad_arguments(kwargs, word):
    with pytest.raises(ValueError, match=word):
        ForagingExtractor(obs_space(), **kwargs)


def test_bad_space():
    with pytest.raises(ValueError, match="observation_space"):
        ForagingExtractor(spaces.Dict({"grid": spaces.Box(0, 1, (9,))}))
