"""Partner draws follow the regime and the network (chi-square goodness of fit on the counts)."""

import numpy as np
import pytest
from scipy.stats import chisquare

from sb3_foraging.population.networks import make_network
from sb3_foraging.population.sampling import PartnerSampler


def check_uniform_over(sampler, learner, expected_support, draws=20000):
    ids = sampler.draw(learner, draws)
    counts = np.bincount(ids, minlength=sampler.n_agents)
    support = np.flatnonzero(counts)
    assert set(support.tolist()) == set(expected_support)  # never outside the allowed set
    observed = counts[sorted(expected_support)]
    assert chisquare(observed).pvalue > 1e-3  # uniform over the allowed set


@pytest.mark.parametrize("network", ["fc", "ring", "clq", "ws", "lrc"])
@pytest.mark.parametrize("n", [3, 15])
def test_xp_is_uniform_over_network_neighbours(network, n):
    edges = make_network(network, n, seed=1)
    sampler = PartnerSampler(n, edges, "xp", seed=0)
    for learner in (0, n // 2, n - 1):
        nbrs = {j for e in edges for j in e if learner in e and j != learner}
        check_uniform_over(sampler, learner, nbrs)


@pytest.mark.parametrize("network", ["ring", "clq", "lrc"])
def test_xpsp_adds_the_learner_itself(network):
    edges = make_network(network, 15)
    sampler = PartnerSampler(15, edges, "xpsp", seed=0)
    for learner in (0, 2, 7):
        nbrs = {j for e in edges for j in e if learner in e and j != learner}
        check_uniform_over(sampler, learner, nbrs | {learner})
        assert sampler.probabilities(learner)[learner] == pytest.approx(1 / (len(nbrs) + 1))


def test_xpsp_fc_is_uniform_over_all_agents_like_the_reference():
    sampler = PartnerSampler(4, make_network("fc", 4), "xpsp", seed=5)
    ids = sampler.draw(1, 40000)
    assert abs(np.mean(ids == 1) - 0.25) < 0.01  # P(self) = 1/N
    check_uniform_over(sampler, 1, {0, 1, 2, 3})


def test_n2_xp_always_the_other_agent():
    sampler = PartnerSampler(2, make_network("fc", 2), "xp", seed=0)
    assert (sampler.draw(0, 100) == 1).all() and (sampler.draw(1, 100) == 0).all()


def test_seeded_and_reseedable():
    edges = make_network("fc", 5)
    a, b = PartnerSampler(5, edges, seed=3), PartnerSampler(5, edges, seed=3)
    assert (a.draw(0, 50) == b.draw(0, 50)).all()
    a.seed(9)
    b.seed(9)
    assert (a.draw(2, 50) == b.draw(2, 50)).all()


def test_bad_arguments():
    edges = make_network("ring", 4)
    with pytest.raises(ValueError, match="regime='sp'"):
        PartnerSampler(4, edges, "sp")
    with pytest.raises(ValueError, match="learner_id=4"):
        PartnerSampler(4, edges).draw(4, 1)
    with pytest.raises(ValueError, match="agent 3 has no neighbour"):
        PartnerSampler(4, {(0, 1), (1, 2)}, "xp")
    PartnerSampler(4, {(0, 1), (1, 2)}, "xpsp")  # an isolated agent can still self-play
    with pytest.raises(ValueError, match="size"):
        PartnerSampler(4, edges).draw(0, -1)
