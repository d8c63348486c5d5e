"""Decoding at chance on random messages, near 1 on messages that spell the attribute; t-SNE."""

import numpy as np
import pytest

from sb3_foraging.analysis import (
    DecodingResult,
    decode_attribute,
    effective_perplexity,
    embedding_features,
    score_bins,
    token_features,
    tsne_embed,
)


def test_token_features_one_hot_with_none_slot_for_padding():
    feats = token_features([[0, 2], [1]], vocab_size=3)
    # 2 positions x (3 tokens + "none")
    expected = np.array([
        [1, 0, 0, 0, 0, 0, 1, 0],
        [0, 1, 0, 0, 0, 0, 0, 1],
    ], dtype=np.float32)
    np.testing.assert_array_equal(feats, expected)
    # the game's "nothing received" value vocab_size is the same slot as padding
    np.testing.assert_array_equal(token_features([[1, 3]], 3), feats[1:])
    assert token_features([[0, 1, 2]], 3, max_len=2).shape == (1, 8)
    with pytest.raises(ValueError, match="vocab_size"):
        token_features([[5]], 3)


def test_embedding_features_zero_pad_after_chain_end():
    chains = np.ones((2, 3, 2))
    feats = embedding_features(chains, lengths=[3, 1])
    np.testing.assert_array_equal(feats, [[1, 1, 1, 1, 1, 1], [1, 1, 0, 0, 0, 0]])
    as_list = embedding_features([np.ones((3, 2)), np.ones((1, 2))])
    np.testing.assert_array_equal(as_list, feats)


def test_decoding_random_messages_is_at_chance():
    rng = np.random.default_rng(0)
    tokens = rng.integers(0, 4, (1200, 6))
    labels = rng.integers(0, 5, 1200)
    res = decode_attribute(token_features(tokens, 4), labels, n_train=800, n_test=400)
    assert isinstance(res, DecodingResult)
    assert res.chance_uniform == pytest.approx(0.2)
    assert res.n_classes == 5
    assert abs(res.accuracy_mean - res.chance_uniform) < 0.07
    assert res.accuracy_mean < res.chance_majority + 0.05
    assert len(res.accuracies) == 3


def test_decoding_spelled_attribute_is_near_one():
    rng = np.random.default_rng(1)
    labels = rng.integers(0, 10, 1200)  # ScoreG: 10 score bins
    tokens = rng.integers(0, 4, (1200, 6))
    tokens[:, 0], tokens[:, 3] = labels // 4, labels % 4  # score bin spelled in two tokens
    res = decode_attribute(token_features(tokens, 4), labels, n_train=800, n_test=400)
    assert res.accuracy_mean > 0.97
    assert res.cv_accuracy_mean > 0.95
    assert res.chance_majority < 0.2


def test_decoding_from_receiver_embeddings():
    # the receiver embeds each token with a fixed table: linear decoding recovers the column
    rng = np.random.default_rng(2)
    table = rng.normal(size=(5, 16))
    labels = rng.integers(0, 5, 900)  # ScoreG: 5 columns
    tokens = rng.integers(0, 4, (900, 4))
    tokens[:, 1] = labels
    chains = table[tokens]  # (n, T, 16)
    res = decode_attribute(embedding_features(chains), labels, n_train=600, n_test=300,
                           Cs=(0.1, 1.0))
    assert res.accuracy_mean > 0.97
    assert set(res.best_c) <= {0.1, 1.0}
    assert res.to_dict()["n_train"] == 600


def test_decoding_one_class_and_argument_errors():
    feats = np.random.default_rng(3).normal(size=(60, 3))
    res = decode_attribute(feats, np.zeros(60, dtype=int), n_train=40, n_test=20)
    assert res.accuracy_mean == 1.0 and res.chance_majority == 1.0
    with pytest.raises(ValueError, match="exceeds"):
        decode_attribute(feats, np.zeros(60), n_train=50, n_test=20)
    with pytest.raises(ValueError, match="labels"):
        decode_attribute(feats, np.zeros(59), n_train=40, n_test=10)
    res = decode_attribute(feats, np.arange(60) % 2, n_train=None, n_test=None)
    assert res.n_train == 42 and res.n_test == 18


def test_tsne_separates_two_languages_and_guards_perplexity():
    rng = np.random.default_rng(4)
    a = rng.normal(0.0, 0.1, size=(30, 3, 4))
    b = rng.normal(3.0, 0.1, size=(30, 3, 4))
    pts = tsne_embed(np.concatenate([a, b]), seed=0, max_iter=300)
    assert pts.shape == (60, 2)
    centre_a, centre_b = pts[:30].mean(0), pts[30:].mean(0)
    spread = max(pts[:30].std(0).max(), pts[30:].std(0).max())
    assert np.linalg.norm(centre_a - centre_b) > 3 * spread
    np.testing.assert_allclose(tsne_embed(np.concatenate([a, b]), seed=0, max_iter=300), pts)
    assert effective_perplexity(10) == pytest.approx(3.0)
    assert effective_perplexity(1000) == 30.0
    assert tsne_embed(rng.normal(size=(4, 5)), seed=1, max_iter=250).shape == (4, 2)
    assert tsne_embed(rng.normal(size=(1, 5))).shape == (1, 2)


def test_score_bins_ten_bins_of_25():
    np.testing.assert_array_equal(score_bins([2, 5, 25, 26, 50, 51, 226, 248, 250]),
                                  [0, 0, 0, 1, 1, 2, 9, 9, 9])
