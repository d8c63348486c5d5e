"""Known-answer tests of the language metrics: edit distance, LS, topsim, PosDis, BosDis, MI."""

import itertools

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy.spatial.distance import pdist
from scipy.stats import spearmanr

from sb3_foraging.analysis import (
    PAD,
    batch_edit_distance,
    bosdis,
    edit_distance,
    entropy,
    language_similarity,
    ls_matrix,
    mutual_information,
    normalised_edit_distance,
    pad_sequences,
    pairwise_edit_distance,
    population_ls,
    posdis,
    symbol_histogram,
    topsim,
)


def reference_levenshtein(a, b):
    """Plain Wagner-Fischer, the textbook recursion, for cross-checks."""
    row = list(range(len(b) + 1))
    for i, x in enumerate(a, 1):
        prev, row[0] = row[:], i
        for j, y in enumerate(b, 1):
            row[j] = min(prev[j] + 1, row[j - 1] + 1, prev[j - 1] + (x != y))
    return row[-1]


# ----------------------------------------------------------------------------- edit distance


@pytest.mark.parametrize(
    "a, b, expected",
    [
        ([], [], 0),
        ([], [1, 2, 3], 3),  # three insertions
        ([1, 2, 3], [], 3),  # three deletions
        ([0, 1, 2], [0, 1, 2], 0),
        ([0, 1, 2], [0, 3, 2], 1),  # one substitution
        ([0, 1, 2], [0, 1, 9, 2], 1),  # one insertion
        ([0, 1, 9, 2], [0, 1, 2], 1),  # one deletion
        ([0, 1, 2], [3, 3], 3),  # two substitutions + one deletion
        ([1, 2, 3, 4], [2, 3, 4, 1], 2),  # rotation: delete front, insert back
        (list(b"kitten"), list(b"sitting"), 3),
        (list(b"flaw"), list(b"lawn"), 2),
    ],
)
def test_edit_distance_hand_cases(a, b, expected):
    assert edit_distance(a, b) == expected
    assert edit_distance(b, a) == expected


@pytest.mark.parametrize(
    "a, b, expected",
    [
        ([], [], 0.0),  # documented: two empty sequences are identical
        ([], [1], 1.0),
        ([0, 1, 2], [3, 3], 1.0),  # 3 / max(3, 2)
        ([0, 1, 2, 3], [0, 1, 3, 3], 0.25),  # 1 / 4
        ([0, 1, 2], [0, 1, 9, 2], 0.25),  # one insertion / 4
        ([5, 5], [5, 5, 5, 5], 0.5),  # two insertions / 4
    ],
)
def test_normalised_edit_distance_hand_cases(a, b, expected):
    assert normalised_edit_distance(a, b) == pytest.approx(expected)


@settings(max_examples=60, deadline=None)
@given(st.lists(st.tuples(st.lists(st.integers(0, 3), max_size=9),
                          st.lists(st.integers(0, 3), max_size=9)), min_size=1, max_size=30))
def test_batch_edit_distance_matches_reference(pairs):
    a = [p[0] for p in pairs]
    b = [p[1] for p in pairs]
    expected = [reference_levenshtein(x, y) for x, y in pairs]
    np.testing.assert_array_equal(batch_edit_distance(a, b), expected)


def test_padded_arrays_and_lengths_agree_with_lists():
    rng = np.random.default_rng(3)
    tokens = rng.integers(0, 4, (50, 8))
    lengths = rng.integers(0, 9, 50)
    padded, lens = pad_sequences(tokens, lengths)
    assert (padded[np.arange(8)[None, :] >= lengths[:, None]] == PAD).all()
    lists = [tokens[k, : lengths[k]].tolist() for k in range(50)]
    # a padded array without lengths infers them from the trailing pads
    np.testing.assert_array_equal(pad_sequences(padded)[1], lengths)
    d_arr = batch_edit_distance(padded[:25], padded[25:])
    d_list = batch_edit_distance(lists[:25], lists[25:])
    np.testing.assert_array_equal(d_arr, d_list)


def test_pad_sequences_rejects_inner_pads_and_negative_tokens():
    with pytest.raises(ValueError, match="trailing"):
        pad_sequences(np.array([[0, -1, 2]]))
    with pytest.raises(ValueError, match="non-negative"):
        pad_sequences([[0, -3]])


# ----------------------------------------------------------------------------- LS


def test_language_similarity_hand_cases():
    assert language_similarity([[0, 1, 2]], [[0, 1, 2]]) == 1.0
    assert language_similarity([[0, 1, 2]], [[3, 3]]) == pytest.approx(0.0)  # 1 - 3/3
    assert language_similarity([[0, 1, 2, 3]], [[0, 1, 3, 3]]) == pytest.approx(0.75)
    # mean over the episodes where something was said: (0 + 0.75) / 2; both empty is left out
    ls = language_similarity([[0, 1, 2], [0, 1, 2, 3], []], [[3, 3], [0, 1, 3, 3], []])
    assert ls == pytest.approx(0.75 / 2)
    # one empty chain against a spoken one is kept: distance 1, LS 0
    assert language_similarity([[], [0, 1]], [[2], [0, 1]]) == pytest.approx(0.5)
    assert np.isnan(language_similarity([[], []], [[], []]))  # nothing said at all


def test_ls_matrix_leaves_out_episodes_where_both_chains_are_empty():
    # agents x episodes; episode 2: agents 0 and 1 never talk, agent 2 does
    msgs = [
        [[0, 1], [2, 2], []],
        [[0, 1], [2, 3], []],
        [[0, 1], [], [1, 1]],
    ]
    ls = ls_matrix(msgs)
    # (0, 1): episodes 0 and 1 only: (1 + 1/2) / 2; (0, 2) and (1, 2): (1 + 0 + 0) / 3
    expected = np.array([[1.0, 0.75, 1 / 3], [0.75, 1.0, 1 / 3], [1 / 3, 1 / 3, 1.0]])
    np.testing.assert_allclose(ls, expected)
    assert population_ls(ls) == pytest.approx((0.75 + 2 / 3) * 2 / 6)
    silent = ls_matrix([[[], [0]], [[], [1]], [[2], []]])
    assert silent[0, 1] == 0.0 and silent[0, 2] == 0.0  # a lone chain against an empty one: LS 0
    never = ls_matrix([[[], []], [[], []], [[0], [1]]])
    assert np.isnan(never[0, 1]) and never[0, 2] == 0.0 and never[0, 0] == 1.0
    # population LS: the mean of the finite pairs; NaN when no pair said anything
    assert population_ls(never) == pytest.approx(0.0)
    assert np.isnan(population_ls(ls_matrix([[[], []], [[], []]])))


def test_ls_matrix_hand_example_and_population_ls():
    # agents x episodes; agent 2 speaks a different language
    msgs = [
        [[0, 1], [2, 2, 2]],
        [[0, 1], [2, 2, 3]],
        [[3, 3], [1, 1, 1]],
    ]
    ls = ls_matrix(msgs)
    expected = np.array([
        [1.0, (1 + 2 / 3) / 2, 0.0],
        [(1 + 2 / 3) / 2, 1.0, 0.0],
        [0.0, 0.0, 1.0],
    ])
    np.testing.assert_allclose(ls, expected)
    assert population_ls(ls) == pytest.approx((2 * 5 / 6) / 6)


def test_ls_matrix_matches_pairwise_language_similarity_on_padded_input():
    rng = np.random.default_rng(0)
    tokens = rng.integers(0, 4, (4, 30, 6))
    lengths = rng.integers(1, 7, (4, 30))
    ls = ls_matrix(tokens, lengths)
    for i, j in itertools.combinations(range(4), 2):
        a = [tokens[i, e, : lengths[i, e]] for e in range(30)]
        b = [tokens[j, e, : lengths[j, e]] for e in range(30)]
        assert ls[i, j] == pytest.approx(language_similarity(a, b))
        assert ls[j, i] == ls[i, j]
    np.testing.assert_array_equal(np.diag(ls), 1.0)


def test_ls_matrix_rejects_unequal_episode_counts():
    with pytest.raises(ValueError, match="same number of episodes"):
        ls_matrix([[[0]], [[0], [1]]])


def test_ls_matrix_at_population_scale():
    # 15 agents x 1000 episodes (speed is measured in benchmarks/, not asserted here)
    rng = np.random.default_rng(1)
    tokens = rng.integers(0, 4, (15, 1000, 10))
    lengths = rng.integers(1, 11, (15, 1000))
    ls = ls_matrix(tokens, lengths)
    assert ls.shape == (15, 15)
    np.testing.assert_array_equal(np.diag(ls), 1.0)
    # independent uniform languages are far from identical
    assert ls[~np.eye(15, dtype=bool)].max() < 0.6


# ----------------------------------------------------------------------------- topsim


def test_topsim_hand_example():
    # 4 meanings (2 binary attributes) and 4 messages of different lengths.
    # Pairs (AB, AC, AD, BC, BD, CD):
    #   Hamming fraction:        .5  .5   1    1   .5  .5   -> ranks 2.5 2.5 5.5 5.5 2.5 2.5
    #   Levenshtein:              1   1   2    2    2   1
    #   EGG "edit" (/mean len): 2/3   1  4/3  4/3   1  2/3  -> ranks 1.5 3.5 5.5 5.5 3.5 1.5
    # rank deviations (-1,-1,2,2,-1,-1) and (-2,0,2,2,0,-2): rho = 12 / sqrt(12 * 16) = sqrt(3)/2
    # with max-length normalisation (1/2 1 1 1 1 1/2): rho = 6 / sqrt(12 * 12) = 1/2
    meanings = [[0, 0], [0, 1], [1, 0], [1, 1]]
    messages = [[0], [0, 1], [2], [1, 2]]
    assert topsim(meanings, messages) == pytest.approx(np.sqrt(3) / 2)
    assert topsim(meanings, messages, message_distance="edit_max") == pytest.approx(0.5)
    d = pairwise_edit_distance(messages, normalise="mean")
    np.testing.assert_allclose(d, [2 / 3, 1, 4 / 3, 4 / 3, 1, 2 / 3])


def test_topsim_matches_egg_style_reference_on_random_variable_length_messages():
    rng = np.random.default_rng(5)
    meanings = rng.integers(0, 3, (40, 3))
    messages = [rng.integers(0, 3, rng.integers(0, 6)).tolist() for _ in range(40)]
    i, j = np.triu_indices(40, 1)

    def egg_edit(x, y):
        total = len(x) + len(y)
        return 0.0 if total == 0 else reference_levenshtein(x, y) / (total / 2)

    msg_d = [egg_edit(messages[a], messages[b]) for a, b in zip(i, j)]
    expected = spearmanr(pdist(meanings, "hamming"), msg_d).statistic
    assert topsim(meanings, messages) == pytest.approx(expected)
    # a callable message distance takes the slow path and must agree
    assert topsim(meanings, messages, message_distance=egg_edit) == pytest.approx(expected)


def test_topsim_of_compositional_language_is_one():
    # ScoreG meanings: score bin (10), row (2), column (5); each attribute spelled at its own
    # position with its own symbols, so edit distance == number of differing attributes.
    meanings = np.array(list(itertools.product(range(10), range(2), range(5))))
    messages = np.stack([meanings[:, 0], 10 + meanings[:, 1], 12 + meanings[:, 2]], axis=1)
    assert topsim(meanings, messages) == pytest.approx(1.0)


def test_topsim_of_random_language_is_near_zero():
    rng = np.random.default_rng(7)
    meanings = rng.integers(0, 5, (400, 3))
    messages = rng.integers(0, 4, (400, 10))
    assert abs(topsim(meanings, messages)) < 0.05


def test_topsim_constant_language_is_nan_and_bad_args_raise():
    assert np.isnan(topsim([[0], [1], [2]], [[1], [1], [1]]))
    with pytest.raises(ValueError, match="message_distance"):
        topsim([[0], [1], [2]], [[0], [1], [2]], message_distance="bogus")
    with pytest.raises(ValueError, match="messages"):
        topsim([[0], [1], [2]], [[0], [1]])


def test_topsim_1000_messages_compositional():
    # ~5e5 pairs through the batched edit distance; a spelled language stays near 1
    rng = np.random.default_rng(0)
    meanings = rng.integers(0, 5, (1000, 3))
    messages = meanings + 5 * np.arange(3)  # own symbols per position
    assert topsim(meanings, messages) == pytest.approx(1.0)


# ----------------------------------------------------------------------------- PosDis / BosDis


def test_posdis_egg_doctest_value():
    # EGG's Disent doctest: two uniform attributes in 0..9 (torch seed 0), messages = attributes.
    torch = pytest.importorskip("torch")
    torch.set_num_threads(1)
    torch.manual_seed(0)
    a1 = torch.randint(low=0, high=10, size=(1000, 1))
    a2 = torch.randint(low=0, high=10, size=(1000, 1))
    attributes = torch.cat([a1, a2], dim=1).numpy()
    assert round(posdis(attributes, attributes), 6) == 0.978656
    # appending constant positions does not change it (constant positions are skipped)
    padded = np.concatenate([attributes, np.zeros_like(attributes)], axis=1)
    assert round(posdis(attributes, padded), 6) == 0.978656


def test_posdis_and_bosdis_of_disentangled_language_are_one():
    attributes = np.array(list(itertools.product(range(5), range(4))))  # every combination once
    messages = np.stack([attributes[:, 0], 5 + attributes[:, 1]], axis=1)
    assert posdis(attributes, messages, vocab_size=9) == pytest.approx(1.0)
    assert bosdis(attributes, messages, vocab_size=9) == pytest.approx(1.0)


def test_bosdis_egg_doctest_example():
    # Chaabouni et al. 2020, appendix 8.2 (EGG doctest): counts of symbols 1 and 2 (symbol 0 is
    # EGG's EOS) each identify one value of the first attribute.
    attributes = np.array(list(itertools.product(range(4), range(4))))
    messages = np.array([
        [0, 0, 4], [0, 0, 5], [0, 0, 6], [0, 0, 7],
        [1, 4, 1], [1, 5, 1], [1, 6, 1], [1, 7, 1],
        [2, 4, 2], [2, 5, 2], [2, 6, 2], [2, 7, 2],
        [3, 4, 3], [3, 3, 5], [3, 3, 6], [3, 3, 7],
    ])
    assert bosdis(attributes, messages, vocab_size=3, eos_symbol=0) == pytest.approx(1.0)


def test_posdis_and_bosdis_of_random_language_are_near_zero():
    rng = np.random.default_rng(11)
    attributes = rng.integers(0, 5, (3000, 3))
    messages = rng.integers(0, 4, (3000, 6))
    assert abs(posdis(attributes, messages, vocab_size=4)) < 0.05
    assert abs(bosdis(attributes, messages, vocab_size=4)) < 0.05


def test_posdis_variable_length_and_errors():
    attributes = np.array(list(itertools.product(range(3), range(3))))
    # attribute 0 spelled at position 0; position 1 exists only when attribute 1 > 0
    messages = [[a] + ([3 + b] if b else []) for a, b in attributes]
    assert posdis(attributes, messages, vocab_size=6) == pytest.approx(1.0)
    with pytest.raises(ValueError, match=">= 2 attributes"):
        posdis(attributes[:, :1], messages)
    with pytest.raises(ValueError, match="vocab_size"):
        posdis(attributes, messages, vocab_size=4)
    assert np.isnan(posdis(attributes, [[0]] * 9))  # constant language: undefined (EGG: 0/0)


def test_symbol_histogram_ignores_pads():
    hist = symbol_histogram([[0, 0, 2], [1], []], vocab_size=3)
    np.testing.assert_array_equal(hist, [[2, 0, 1], [0, 1, 0], [0, 0, 0]])


# ----------------------------------------------------------------------------- MI


def test_mutual_information_known_values():
    x = np.repeat(np.arange(4), 4)
    y = np.tile(np.arange(4), 4)  # the full product grid: exactly independent
    assert mutual_information(x, y) == pytest.approx(0.0, abs=1e-12)
    assert entropy(x) == pytest.approx(2.0)  # bits
    assert mutual_information(x, x) == pytest.approx(entropy(x))
    assert mutual_information(x, x, base=np.e) == pytest.approx(np.log(4))  # nats
    # y a deterministic function of x: I = H(y)
    assert mutual_information(x, x % 2) == pytest.approx(1.0)


def test_mutual_information_of_sampled_independent_variables_is_small():
    rng = np.random.default_rng(2)
    x = rng.integers(0, 10, 20000)
    y = rng.integers(0, 4, 20000)
    assert 0.0 <= mutual_information(x, y) < 0.01
    with pytest.raises(ValueError, match="samples"):
        mutual_information(x, y[:-1])
