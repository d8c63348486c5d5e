"""Counter-based per-copy generator: determinism and copy independence."""

import numpy as np
import pytest

from sb3_foraging.games.rng import CounterRNG, resolve_seed


def test_same_seed_same_stream_and_range():
    a, b = CounterRNG(7, 5), CounterRNG(7, 5)
    x, y = a.random(None, 100), b.random(None, 100)
    np.testing.assert_array_equal(x, y)
    assert x.min() >= 0.0 and x.max() < 1.0
    assert not np.allclose(x[0], x[1])  # copies differ
    assert not np.array_equal(CounterRNG(8, 5).random(None, 3), CounterRNG(7, 5).random(None, 3))


def test_copy_offset_matches_batched_copy():
    batch = CounterRNG(3, 6)
    vals = batch.random(None, 4)
    for b in range(6):
        single = CounterRNG(3, 1, copy_offset=b)
        np.testing.assert_array_equal(single.random(None, 4)[0], vals[b])


def test_subset_draws_advance_only_selected_copies():
    g = CounterRNG(11, 4)
    g.random(np.array([1, 3]), 2)
    np.testing.assert_array_equal(g.counters, [0, 2, 0, 2])
    ref = CounterRNG(11, 4)
    ref.random(None, 2)
    # copy 1 drew 2 values in both generators -> same next value
    np.testing.assert_array_equal(g.random(np.array([1]), 1), ref.random(np.array([1]), 1))


def test_streams_independent_and_integers_in_range():
    s0, s1 = CounterRNG(5, 3, stream=0), CounterRNG(5, 3, stream=1)
    assert not np.array_equal(s0.random(None, 4), s1.random(None, 4))
    ints = CounterRNG(1, 1000).integers(None, np.arange(1, 1001)[:, None], 3)
    assert (ints >= 0).all() and (ints < np.arange(1, 1001)[:, None]).all()
    counts = np.bincount(CounterRNG(2, 1).integers(None, 4, 8000)[0], minlength=4)
    assert counts.min() > 1800  # roughly uniform


def test_seed_resolution():
    assert isinstance(resolve_seed(None), int)
    assert resolve_seed(5) == 5
    big = 2**100 + 3
    assert CounterRNG(big, 1).seed == big
    with pytest.raises(ValueError, match="seed"):
        resolve_seed(-1)
    with pytest.raises(ValueError, match="seed"):
        resolve_seed("x")
