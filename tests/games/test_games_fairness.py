"""No seat favoured by placement on small grids; exact failure rewards; no step before reset.

The placement tables of ScoreG and TemporalG are exact distributions, so the seat-symmetry tests
compare exact probabilities (and, once, a sampled reset as in the audit that found the bias).
The default-size tables must stay the sequential definition, bit for bit, so that seeded runs
do not change: that is checked against a copy of the sequential construction.
"""

import numpy as np
import pytest

from games_helpers import PICK, acts, built
from sb3_foraging.games import DOWN, GAMES, OUTCOME_NONE, OUTCOME_WRONG_ORDER, make_game
from sb3_foraging.games.layouts import scoreg_table, temporalg_table


def _rc(flat, G, h):
    P = G + 2 * h
    return np.stack([flat // P - h, flat % P - h], -1)


# --------------------------------------------------------------------------- ScoreG
def _scoreg_vertical_start_probs(G, h=1):
    """P(seat s starts directly above/below the item it sees), exactly, for s = 0, 1."""
    table = scoreg_table(G, h)
    rows, p = table.rows, table.probs
    items = np.stack([_rc(rows[:, 0], G, h), _rc(rows[:, 1], G, h)], 1)  # (M, 2 items, 2)
    seen = np.stack([rows[:, 2], 1 - rows[:, 2]], 1)                       # (M, 2 seats)
    agents = np.stack([_rc(rows[:, 3], G, h), _rc(rows[:, 4], G, h)], 1)   # (M, 2 seats, 2)
    own = items[np.arange(len(rows))[:, None], seen]
    vertical = agents[..., 1] == own[..., 1]
    return [float(p[vertical[:, s]].sum()) for s in range(2)]


@pytest.mark.parametrize("G", [3, 4, 5, 6])
def test_scoreg_seats_start_next_to_their_item_alike(G):
    p0, p1 = _scoreg_vertical_start_probs(G)
    assert p0 == pytest.approx(p1, abs=1e-12)


def test_scoreg_3x3_sampled_start_statistics_match_between_seats():
    n = 40000
    g = make_game("ScoreG", num_envs=n, seed=7, grid_size=3)
    g.reset()
    sem = g.semantics()
    own = sem["item_cells"][np.arange(n)[:, None], sem["seen_item"]]
    starts = sem["start_cells"]
    assert (np.abs(starts - own).sum(-1) == 1).all()
    assert (starts[:, 0] != starts[:, 1]).any(-1).all()
    vertical = (starts[..., 1] == own[..., 1]).mean(0)  # audit: 0.220 vs 0.188 before the fix
    se = np.sqrt(2 * 0.2 * 0.8 / n)
    assert abs(vertical[0] - vertical[1]) < 4 * se, vertical


# --------------------------------------------------------------------------- TemporalG
def _temporalg_offset_probs(G, h=1):
    """Exact distribution of item s's cell relative to seat s's start (rows pointing inwards)."""
    table = temporalg_table(G, h)
    rows, p = table.rows, table.probs
    out = []
    for s in range(2):
        agent, item = _rc(rows[:, s], G, h), _rc(rows[:, 2 + s], G, h)
        d = item - agent
        d[:, 0] *= np.where(agent[:, 0] == 0, 1, -1)  # +1: one row towards the centre
        dist = {}
        for key, prob in zip(map(tuple, d), p):
            dist[key] = dist.get(key, 0.0) + prob
        out.append(dist)
    return out


@pytest.mark.parametrize("G", [4, 5, 6])
def test_temporalg_items_lie_around_their_seat_alike(G):
    d0, d1 = _temporalg_offset_probs(G)
    assert set(d0) == set(d1)
    for key in d0:
        assert d0[key] == pytest.approx(d1[key], abs=1e-12), key


def test_temporalg_4x4_sampled_item_statistics_match_between_seats():
    n = 40000
    g = make_game("TemporalG", num_envs=n, seed=7, grid_size=4)
    g.reset()
    sem = g.semantics()
    ag, items = sem["start_cells"], sem["item_cells"]
    assert (np.abs(items[:, 0] - items[:, 1]).sum(1) >= 2).all()
    inward = (items[..., 0] - ag[..., 0]) * np.where(ag[..., 0] == 0, 1, -1)
    share = (inward == 1).mean(0)  # item one row towards the centre, per seat
    se = np.sqrt(2 * 0.5 * 0.5 / n)
    assert abs(share[0] - share[1]) < 4 * se, share


# --------------------------------------------------------------------------- seeded runs unchanged
def _sequential_scoreg(G, h):
    """The former construction: seat 0's start first, seat 1's avoiding it."""
    P = G + 2 * h
    rows, probs = [], []
    for c0 in range(G):
        for c1 in range(G):
            items = [(0, c0), (G - 1, c1)]
            for seen0 in (0, 1):
                def nbrs(item, taken):
                    r, c = item
                    cells = [(r + dr, c + dc) for dr, dc in ((-1, 0), (1, 0), (0, -1), (0, 1))]
                    return [x for x in cells if 0 <= x[0] < G and 0 <= x[1] < G and x not in items
                            and x not in taken]
                cand0 = nbrs(items[seen0], [])
                for a0 in cand0:
                    cand1 = nbrs(items[1 - seen0], [a0])
                    for a1 in cand1:
                        flat = [(r + h) * P + c + h for r, c in (items[0], items[1], a0, a1)]
                        rows.append((flat[0], flat[1], seen0, flat[2], flat[3]))
                        probs.append(1.0 / (G * G * 2 * len(cand0) * len(cand1)))
    return np.array(rows), np.array(probs)


def _sequential_temporalg(G, h):
    """The former construction: item 0 first, item 1 at Manhattan >= 2 from it."""
    P = G + 2 * h
    ring = [(dr, dc) for dr in (-1, 0, 1) for dc in (-1, 0, 1) if (dr, dc) != (0, 0)]
    rows, probs = [], []
    for top in (0, 1):
        for c0 in range(1, G - 1):
            for c1 in range(1, G - 1):
                r0, r1 = (0, G - 1) if top else (G - 1, 0)
                agents = [(r0, c0), (r1, c1)]

                def free(agent, ok):
                    cells = [(agent[0] + dr, agent[1] + dc) for dr, dc in ring]
                    return [x for x in cells if 0 <= x[0] < G and 0 <= x[1] < G and x not in agents and ok(x)]
                cand0 = free(agents[0], lambda x: True)
                for i0 in cand0:
                    cand1 = free(agents[1], lambda x: abs(x[0] - i0[0]) + abs(x[1] - i0[1]) >= 2)
                    for i1 in cand1:
                        flat = [(r + h) * P + c + h for r, c in (*agents, i0, i1)]
                        rows.append(tuple(flat))
                        probs.append(1.0 / (2 * (G - 2) ** 2 * len(cand0) * len(cand1)))
    return np.array(rows), np.array(probs)


@pytest.mark.parametrize("G,h", [(4, 1), (5, 1), (5, 2), (8, 1)])
def test_scoreg_table_is_bit_identical_from_4x4_on(G, h):
    rows, probs = _sequential_scoreg(G, h)
    table = scoreg_table(G, h)
    np.testing.assert_array_equal(table.rows, rows)
    assert table.probs.tobytes() == (probs / probs.sum()).tobytes()


@pytest.mark.parametrize("G,h", [(5, 1), (5, 2), (8, 1)])
def test_temporalg_table_is_bit_identical_from_5x5_on(G, h):
    rows, probs = _sequential_temporalg(G, h)
    table = temporalg_table(G, h)
    np.testing.assert_array_equal(table.rows, rows)
    assert table.probs.tobytes() == (probs / probs.sum()).tobytes()


# --------------------------------------------------------------------------- TemporalG failure
@pytest.mark.parametrize("lift", [0.05, 0.3])
def test_temporalg_wrong_order_pays_exactly_minus_one(lift):
    g = built("TemporalG", agent_cells=[[2, 1], [2, 3]], item_cells=[[1, 2], [3, 2]], spawn_times=[2, 5],
              goal_item=0, seen_item=[0, 1], t=6, lift_reward=lift)
    g.step(acts([[DOWN, DOWN]]))  # next to item 1, which spawned last
    _, r, term, info = g.step(acts([[PICK, PICK]]))
    assert term[0] and info["outcome"][0] == OUTCOME_WRONG_ORDER
    assert r[0].tolist() == [-1.0, -1.0]


def test_temporalg_in_order_lift_still_pays_the_lift_reward():
    g = built("TemporalG", agent_cells=[[4, 1], [4, 3]], item_cells=[[0, 2], [3, 2]], spawn_times=[4, 1],
              goal_item=1, seen_item=[0, 1], t=6, lift_reward=0.3)
    _, r, term, info = g.step(acts([[PICK, PICK]]))
    assert not term[0] and info["outcome"][0] == OUTCOME_NONE
    assert r[0] == pytest.approx([0.3, 0.3])


# --------------------------------------------------------------------------- step before reset
@pytest.mark.parametrize("name", sorted(GAMES))
def test_step_before_the_first_reset_raises(name):
    g = make_game(name, num_envs=3, seed=0)
    zero = np.zeros((3, 2, 2), dtype=np.int64)
    with pytest.raises(RuntimeError, match="before the first reset"):
        g.step(zero)
    g.reset(np.array([True, False, True]))
    with pytest.raises(RuntimeError, match=r"copies \[1\]"):
        g.step(zero)
    g.reset()
    g.step(zero)  # every copy has an episode now
