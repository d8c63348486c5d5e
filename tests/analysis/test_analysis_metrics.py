"""Known-answer tests of SR summaries, IC, outcome shares and social-network distances."""

import numpy as np
import pytest

from sb3_foraging.analysis import (
    OUTCOMES,
    UNREACHABLE,
    by_distance,
    by_distance_stats,
    cross_sr,
    episode_stats,
    ic,
    outcome_shares,
    self_sr,
    shortest_path_lengths,
    sr_matrix_from_episodes,
    sr_summary,
)

SR = np.array([
    [0.9, 0.5, 0.4],
    [0.6, 0.8, 0.5],
    [0.3, 0.7, 1.0],
])


def test_ic_formula_on_hand_matrix():
    # diag sum 2.7, off-diagonal sum 3.0: IC = (3 - 1) * 2.7 / 3.0 = 1.8 = Self-SR / Cross-SR
    assert self_sr(SR) == pytest.approx(0.9)
    assert cross_sr(SR) == pytest.approx(0.5)
    assert ic(SR) == pytest.approx(1.8)
    summary = sr_summary(SR)
    assert summary["ic"] == pytest.approx(summary["self_sr"] / summary["cross_sr"])
    assert summary["n_agents"] == 3
    assert summary["mean_sr"] == pytest.approx(5.7 / 9)


def test_ic_edge_cases():
    assert ic(np.ones((4, 4))) == pytest.approx(1.0)  # a perfectly interchangeable population
    assert ic(np.eye(2)) == float("inf")
    assert np.isnan(ic(np.zeros((2, 2))))
    with pytest.raises(ValueError, match="N >= 2"):
        ic([[1.0]])
    with pytest.raises(ValueError, match="square"):
        ic(np.ones((2, 3)))
    single = sr_summary([[0.7]])
    assert single["self_sr"] == pytest.approx(0.7) and np.isnan(single["ic"])


def test_two_agent_population_that_only_understands_its_partner():
    # the paper's 2-XP failure: high Cross-SR, collapsed Self-SR -> IC well below 1
    sr = np.array([[0.1, 0.98], [0.97, 0.05]])
    assert ic(sr) == pytest.approx(0.15 / 1.95)


def test_sr_matrix_from_episodes_counts_every_ordered_pair():
    agent_i = [0, 0, 0, 1, 1, 0, 1]
    agent_j = [0, 1, 1, 0, 1, 0, 1]
    success = [1, 1, 0, 1, 0, 0, 0]
    np.testing.assert_allclose(sr_matrix_from_episodes(agent_i, agent_j, success, 2),
                               [[0.5, 0.5], [1.0, 0.0]])
    with pytest.raises(ValueError, match="without episodes"):
        sr_matrix_from_episodes([0], [0], [1], 2)
    with pytest.raises(ValueError, match="agent_j"):
        sr_matrix_from_episodes([0], [2], [1], 2)


def test_outcome_shares_and_three_way_split():
    codes = [1, 1, 1, 2, 3, 4, 4, 1]
    shares = outcome_shares(codes)
    assert shares["success"] == pytest.approx(0.5)
    assert shares["wrong_item"] == pytest.approx(0.125)
    assert shares["wrong_order"] == pytest.approx(0.125)
    assert shares["timeout"] == pytest.approx(0.25)
    assert shares["correct"] + shares["wrong"] + shares["no_pickup"] == pytest.approx(1.0)
    assert shares["wrong"] == pytest.approx(0.25)
    assert OUTCOMES[0] == "none" and "none" not in shares
    with pytest.raises(ValueError, match="unfinished"):
        outcome_shares([1, 0])


def test_episode_stats_split_by_success():
    stats = episode_stats(success=[True, False, True, False], length=[4, 10, 6, 10],
                          bumps=[0, 3, 1, 5])
    assert stats["sr"] == pytest.approx(0.5)
    assert stats["mean_length_success"] == pytest.approx(5.0)
    assert stats["bumps_success"] == pytest.approx(0.5)
    assert stats["bumps_failure"] == pytest.approx(4.0)
    assert np.isnan(episode_stats([False], [10])["mean_length_success"])


def test_shortest_paths_on_a_ring():
    n = 7
    ring = [(i, (i + 1) % n) for i in range(n)]
    dist = shortest_path_lengths(n, ring)
    i, j = np.meshgrid(np.arange(n), np.arange(n), indexing="ij")
    expected = np.minimum(np.abs(i - j), n - np.abs(i - j))
    np.testing.assert_array_equal(dist, expected)
    assert dist.max() == 3


def test_shortest_paths_ring_with_chord_and_disconnected_parts():
    # an 8-ring with chord (0, 4), a self-loop (ignored), plus an isolated agent 8
    edges = [(k, (k + 1) % 8) for k in range(8)] + [(0, 4), (2, 2)]
    dist = shortest_path_lengths(9, edges)
    assert dist[0, 4] == 1 and dist[1, 5] == 3 and dist[2, 6] == 4 and dist[2, 2] == 0
    assert (dist[8, :8] == UNREACHABLE).all() and dist[8, 8] == 0
    np.testing.assert_array_equal(dist, dist.T)
    with pytest.raises(ValueError, match="edges"):
        shortest_path_lengths(3, [(0, 3)])


def test_by_distance_excludes_diagonal_and_unreachable():
    n = 4
    path = [(0, 1), (1, 2), (2, 3)]
    dist = shortest_path_lengths(n, path)
    matrix = np.full((n, n), 9.0)  # diagonal 9 must not leak in
    matrix[dist == 1] = 1.0
    matrix[dist == 2] = 0.5
    matrix[dist == 3] = 0.25
    assert by_distance(matrix, dist) == {1: 1.0, 2: 0.5, 3: 0.25}
    stats = by_distance_stats(matrix, dist)
    assert stats[1]["count"] == 6 and stats[3]["count"] == 2
    dist_cut = dist.copy()
    dist_cut[0, 3] = dist_cut[3, 0] = UNREACHABLE
    assert 3 not in by_distance_stats(matrix, dist_cut)
    with pytest.raises(ValueError, match="shapes"):
        by_distance(matrix, dist[:3, :3])


def test_outcome_shares_of_counts_is_the_one_definition():
    from sb3_foraging.analysis.metrics import outcome_shares_of_counts

    codes = [1, 1, 1, 2, 3, 4, 4, 1]
    assert outcome_shares_of_counts(np.bincount(codes, minlength=5)) == outcome_shares(codes)
    assert outcome_shares_of_counts([0, 3, 1, 0, 4], split=False) == {
        "success": 0.375, "wrong_item": 0.125, "wrong_order": 0.0, "timeout": 0.5}
    empty = outcome_shares_of_counts([0, 0, 0, 0, 0])
    assert set(empty) == set(outcome_shares(codes)) and all(np.isnan(v) for v in empty.values())
    with pytest.raises(ValueError, match="counts"):
        outcome_shares_of_counts([1, 2])


def test_outcomes_by_group_on_a_hand_made_case():
    from sb3_foraging.analysis.metrics import outcomes_by_group

    # codes: 1 success, 3 wrong order, 4 timeout; gaps 1 (3 episodes), 3 (1), 2 (2)
    gaps = [1, 1, 3, 2, 1, 2]
    codes = [1, 3, 1, 4, 4, 1]
    out = outcomes_by_group(gaps, codes)
    assert list(out) == [1, 2, 3]
    assert out[1]["episodes"] == 3 and out[1]["correct"] == pytest.approx(1 / 3)
    assert out[1]["wrong"] == pytest.approx(1 / 3) and out[1]["no_pickup"] == pytest.approx(1 / 3)
    assert out[2] == {**outcome_shares([4, 1]), "episodes": 2}
    assert out[3]["correct"] == 1.0
    with pytest.raises(ValueError, match="groups"):
        outcomes_by_group([1, 2], codes)
    with pytest.raises(ValueError, match="integer"):
        outcomes_by_group([0.5, 1.5, 1, 1, 1, 1], codes)
    assert outcomes_by_group(np.array(gaps, dtype=float), codes) == out
