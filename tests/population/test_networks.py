"""Social networks: edge counts and structure against the spec's definitions."""

import numpy as np
import pytest

from sb3_foraging.analysis.social import shortest_path_lengths

from sb3_foraging.population.networks import (
    NETWORKS,
    _ws,
    edges_to_list,
    is_connected,
    make_network,
    neighbours,
)


def degrees(edges, n):
    return np.array([len(x) for x in neighbours(edges, n)])


@pytest.mark.parametrize("name", NETWORKS)
@pytest.mark.parametrize("n", [2, 3, 4, 5, 8, 15, 16])
def test_every_network_is_a_connected_simple_graph(name, n):
    edges = make_network(name, n, seed=0)
    assert isinstance(edges, frozenset)
    assert all(0 <= i < j < n for i, j in edges)
    assert is_connected(edges, n)
    if n == 2:
        assert edges == {(0, 1)}


def test_fc_has_every_pair():
    assert len(make_network("fc", 15)) == 105
    assert make_network("fc", 4) == {(0, 1), (0, 2), (0, 3), (1, 2), (1, 3), (2, 3)}


def test_ring():
    edges = make_network("ring", 15)
    assert len(edges) == 15 and (0, 14) in edges
    assert (degrees(edges, 15) == 2).all()
    assert shortest_path_lengths(15, edges).max() == 7


def test_clq_paper_triangles_for_15_and_generalisation():
    edges = make_network("clq", 15)
    triangles = {(0, 2), (3, 5), (6, 8), (9, 11), (12, 14)}
    assert triangles <= edges and len(edges) == 20
    assert edges - triangles == make_network("ring", 15)
    assert make_network("clq", 7) == make_network("ring", 7) | {(0, 2), (3, 5)}
    assert make_network("clq", 3) == make_network("fc", 3)  # (0, 2) is already the ring's wrap edge


def test_lrc_fifteen_chords_of_length_seven_for_15():
    edges = make_network("lrc", 15)
    chords = edges - make_network("ring", 15)
    assert chords == {tuple(sorted((i, (i + 7) % 15))) for i in range(15)}
    assert (degrees(edges, 15) == 4).all()


def test_lrc_generalises_to_n_chords_farthest_first():
    edges = make_network("lrc", 16)
    chords = edges - make_network("ring", 16)
    assert len(chords) == 16
    diameters = {(i, i + 8) for i in range(8)}
    assert diameters <= chords  # the 8 circular-distance-8 chords come first
    assert chords - diameters == {(i, i + 7) for i in range(8)}  # then distance 7 by start node
    assert make_network("lrc", 4) == make_network("fc", 4)  # only 2 non-ring pairs exist


def test_ws_edge_count_seeded_and_connected():
    a, b = make_network("ws", 15, seed=3), make_network("ws", 15, seed=3)
    assert a == b and len(a) == 30 and is_connected(a, 15)
    assert len({make_network("ws", 15, seed=s) for s in range(10)}) > 1
    small = make_network("ws", 4, seed=0)  # k capped to 2: a rewired ring lattice
    assert len(small) == 4 and is_connected(small, 4)


def test_ws_without_rewiring_is_the_k4_lattice():
    lattice = {tuple(sorted((i, (i + d) % 15))) for i in range(15) for d in (1, 2)}
    assert _ws(15, seed=0, beta=0.0) == lattice


def test_ws_rewires_about_beta_of_the_lattice_edges():
    lattice = {tuple(sorted((i, (i + d) % 15))) for i in range(15) for d in (1, 2)}
    kept = [len(make_network("ws", 15, seed=s) & lattice) / 30 for s in range(200)]
    assert 0.75 < np.mean(kept) < 0.85  # beta = 0.2


@pytest.mark.parametrize("bad", ["full", "", None, "small-world"])
def test_unknown_network_name(bad):
    with pytest.raises(ValueError, match=repr(bad) if bad is not None else "None"):
        make_network(bad, 5)


@pytest.mark.parametrize("n", [1, 0, -3, 2.5, True])
def test_bad_population_size(n):
    with pytest.raises(ValueError, match="n="):
        make_network("ring", n)


def test_neighbours_and_edge_validation():
    nbrs = neighbours({(0, 1), (1, 2)}, 4)
    assert [x.tolist() for x in nbrs] == [[1], [0, 2], [1], []]
    assert not is_connected({(0, 1), (1, 2)}, 4)
    with pytest.raises(ValueError, match="edge"):
        neighbours({(0, 5)}, 4)
    assert edges_to_list({(2, 1), (0, 1)}) == [[0, 1], [1, 2]]
