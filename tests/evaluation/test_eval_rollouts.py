"""The batched episode runner: same initial states, one act call per step, runs to completion."""

from __future__ import annotations

import numpy as np
import pytest

from sb3_foraging.analysis.rollouts import PAD, EpisodeLog, run_episodes, start_episodes
from sb3_foraging.analysis.scripted import RandomAgents, SignallingAgents
from sb3_foraging.games import OUTCOME_NONE, make_game

from eval_helpers import ReplayAgents, make_models, random_table


class CountingBank:
    """Wraps a bank and records (rows, distinct ids) of every act call."""

    def __init__(self, bank):
        self.bank, self.calls = bank, []

    def initial_state(self, n):
        return self.bank.initial_state(n)

    def act(self, obs, policy_ids, state, episode_starts, **kw):
        self.calls.append((len(policy_ids), np.unique(policy_ids).size, np.asarray(episode_starts).copy()))
        return self.bank.act(obs, policy_ids, state, episode_starts, **kw)


def test_same_episode_id_same_initial_state_anywhere_in_the_batch():
    ids = np.array([5, 0, 5, 9, 0, 5, 3])
    log = run_episodes(SignallingAgents(2), "ScoreG", {}, np.zeros(7, int), np.ones(7, int), ids, seed=4,
                       max_batch=3)
    ref = make_game("ScoreG", num_envs=10, seed=4)
    ref.reset()
    sem = ref.semantics()
    for key in ("scores", "item_cells", "seen_item", "start_cells", "goal_item"):
        assert np.array_equal(log.semantics[key], sem[key][ids]), key
    # a B = 1 game with copy_offset = id starts the same way
    single = make_game("ScoreG", num_envs=1, seed=4, copy_offset=9)
    single.reset()
    assert np.array_equal(single.semantics()["item_cells"][0], log.semantics["item_cells"][3])


def test_start_episodes_validates_ids():
    game = make_game("ScoreG", num_envs=2, seed=0)
    with pytest.raises(ValueError, match="episode_ids"):
        start_episodes(game, 0, np.array([1, 2, 3]))
    with pytest.raises(ValueError, match="non-negative"):
        start_episodes(game, 0, np.array([-1, 2]))


def test_every_episode_runs_to_completion_with_one_act_call_per_step():
    m = 300
    bank = ReplayAgents(random_table(m, seed=1))
    log = run_episodes(bank, "ScoreG", {}, np.zeros(m, int), np.zeros(m, int), np.arange(m), seed=2)
    assert (log.outcome != OUTCOME_NONE).all()
    assert ((log.length >= 1) & (log.length <= 10)).all()
    # one call per step, over both seats of the unfinished copies only
    assert len(bank.calls) == log.length.max()
    alive = [(log.length > t).sum() for t in range(log.length.max())]
    assert [rows for rows, _ in bank.calls] == [2 * a for a in alive]
    # tokens are padded after the end
    t = np.arange(10)[None, None, :]
    assert ((log.sent >= 0) == (t < log.length[:, None, None])).all()


def test_open_loop_replay_matches_stepping_the_game_by_hand():
    """Rewards, bumps, outcomes, lengths and rendezvous equal a plain loop over one B = M game."""
    m = 64
    table = random_table(m, seed=3)
    log = run_episodes(ReplayAgents(table), "ScoreG", {"max_steps": 10}, np.zeros(m, int), np.zeros(m, int),
                       np.arange(m), seed=9, record=("messages", "actions"))
    game = make_game("ScoreG", num_envs=m, seed=9)
    game.reset()
    cells0 = game.semantics()["agent_cells"]
    ret = np.zeros((m, 2))
    bumps = np.zeros((m, 2), int)
    length = np.zeros(m, int)
    done = np.zeros(m, bool)
    rdv = np.where(np.abs(cells0[:, 0] - cells0[:, 1]).max(axis=1) <= 1, 0, -1)
    for t in range(10):
        _, rewards, terminated, info = game.step(table[:, :, t])
        live = ~done
        ret[live] += rewards[live]
        bumps[live] += info["bumps"][live]
        cells = game.semantics()["agent_cells"]
        meet = (np.abs(cells[:, 0] - cells[:, 1]).max(axis=1) <= 1) & (rdv < 0) & live
        rdv[meet] = t + 1
        length[terminated] = info["t"][terminated]
        done |= terminated
    assert np.allclose(log.returns, ret)
    assert np.array_equal(log.bumps, bumps)
    assert np.array_equal(log.length, length)
    assert np.array_equal(log.rendezvous_step, rdv)
    steps = np.arange(10)[None, :] < length[:, None]
    assert np.array_equal(log.actions[:, 0][steps], table[:, 0, :, 0][steps])


def test_messages_sent_are_received_next_step():
    log = run_episodes(RandomAgents(1, seed=0), "ScoreG", {}, np.zeros(200, int), np.zeros(200, int),
                       np.arange(200), seed=1)
    assert (log.received[:, :, 0] == 4).all()  # nothing received at the first step
    for t in range(1, 10):
        live = log.length > t
        assert np.array_equal(log.received[live, :, t], log.sent[live][:, ::-1, t - 1])


def test_batched_equals_one_pair_at_a_time():
    """No early-finisher bias: the batched run equals running each pair, and each episode, alone."""
    bank = SignallingAgents(3, dialects=[0, 1, 1])
    pairs = [(0, 1), (1, 2), (2, 0), (1, 1)]
    n = 60
    seat0 = np.concatenate([np.full(n, a) for a, _ in pairs])
    seat1 = np.concatenate([np.full(n, b) for _, b in pairs])
    ids = np.tile(np.arange(n), len(pairs))
    batched = run_episodes(bank, "ScoreG", {}, seat0, seat1, ids, seed=5)
    alone = EpisodeLog.concatenate([
        run_episodes(bank, "ScoreG", {}, np.full(n, a), np.full(n, b), np.arange(n), seed=5) for a, b in pairs])
    for name in ("success", "outcome", "length", "returns", "bumps", "sent", "received"):
        assert np.array_equal(getattr(batched, name), getattr(alone, name)), name
    one = [run_episodes(bank, "ScoreG", {}, [seat0[k]], [seat1[k]], [ids[k]], seed=5) for k in range(0, 240, 37)]
    assert [o.success[0] for o in one] == list(batched.success[::37])
    assert 0 < batched.success.mean() < 1


def test_network_bank_batched_equals_alone_and_one_forward_per_agent():
    from sb3_foraging.agents import PolicyBank

    bank = CountingBank(PolicyBank(make_models(3), seed=0))
    n = 40
    seat0 = np.repeat([0, 1, 2, 2], n)
    seat1 = np.repeat([1, 2, 0, 2], n)
    ids = np.tile(np.arange(n), 4)
    log = run_episodes(bank, "ScoreG", {"max_steps": 6}, seat0, seat1, ids, seed=1,
                       record=("messages", "embeddings", "actions"))
    assert all(distinct == 3 for _, distinct, _ in bank.calls)
    assert bank.calls[0][2].all() and not any(s.any() for _, _, s in bank.calls[1:])
    assert log.embeddings.shape == (4 * n, 2, 6, 16)
    # the receiver's embedding table row of what it read (step 0: "nothing" = vocab_size)
    tables = np.stack([p.features_extractor.message_embedding.weight.detach().numpy() for p in bank.bank.policies])
    seats = np.stack([seat0, seat1], axis=1)
    for t in range(6):
        assert np.allclose(log.embeddings[:, :, t], tables[seats, log.received[:, :, t]], atol=1e-6)
    alone = run_episodes(bank.bank, "ScoreG", {"max_steps": 6}, seat0[n:2 * n], seat1[n:2 * n], np.arange(n),
                         seed=1, record=("messages", "actions"))
    assert np.array_equal(alone.sent, log.sent[n:2 * n])
    assert np.array_equal(alone.actions, log.actions[n:2 * n])


class HalfScriptedBank:
    """Network bank whose listed copies are driven by the scripted pair (so they end early).

    The network still runs on every row, so the LSTM states of all rows evolve; the state is the
    tuple ``(h, c, scripted state, original row index)`` that the runner compacts row-wise.
    """

    def __init__(self, bank, scripted_copies):
        self.bank, self.scripted = bank, SignallingAgents(bank.n_policies)
        self.copies = set(int(c) for c in scripted_copies)

    def initial_state(self, n):
        h, c = self.bank.initial_state(n)
        return h, c, self.scripted.initial_state(n), np.arange(n)

    def act(self, obs, policy_ids, state, episode_starts, deterministic=False, return_embeddings=False):
        h, c, s_state, rows = state
        a_net, (h, c) = self.bank.act(obs, policy_ids, (h, c), episode_starts, deterministic=deterministic)
        a_scr, s_state = self.scripted.act(obs, policy_ids, s_state, episode_starts)
        use = np.isin(rows // 2, list(self.copies))
        return np.where(use[:, None], a_scr, a_net), (h, c, s_state, rows)


def test_state_compaction_keeps_each_row_its_own_memory():
    """Copies that finish early are dropped from the act batch; the others keep their LSTM state,
    so the network-driven copies play exactly as in a batch where nobody finishes early."""
    from sb3_foraging.agents import PolicyBank

    bank = PolicyBank(make_models(2, seed=3), seed=0)
    m = 30
    early = np.arange(0, m, 2)
    mixed = run_episodes(HalfScriptedBank(bank, early), "ScoreG", {"max_steps": 10}, np.zeros(m, int),
                         np.ones(m, int), np.arange(m), seed=2, record=("messages", "actions"))
    assert (mixed.length[early] < 10).all()  # the scripted copies finished early: rows were compacted
    late = np.arange(1, m, 2)
    alone = run_episodes(bank, "ScoreG", {"max_steps": 10}, np.zeros(late.size, int), np.ones(late.size, int),
                         late, seed=2, record=("messages", "actions"))
    assert np.array_equal(alone.actions, mixed.actions[late])
    assert np.array_equal(alone.sent, mixed.sent[late])


def test_run_episodes_argument_errors():
    bank = RandomAgents(1)
    with pytest.raises(ValueError, match="record"):
        run_episodes(bank, "ScoreG", {}, [0], [0], [0], record=("video",))
    with pytest.raises(ValueError, match="seat1_ids"):
        run_episodes(bank, "ScoreG", {}, [0, 0], [0], [0, 1])
    with pytest.raises(ValueError, match="episode_ids"):
        run_episodes(bank, "ScoreG", {}, [], [], [])
    with pytest.raises(ValueError, match="max_batch"):
        run_episodes(bank, "ScoreG", {}, [0], [0], [0], max_batch=0)
    with pytest.raises(ValueError, match="game"):
        run_episodes(bank, "NoSuchG", {}, [0], [0], [0])


def test_temporal_rendezvous_is_recorded():
    m = 400
    log = run_episodes(RandomAgents(1, seed=2), "TemporalG", {}, np.zeros(m, int), np.zeros(m, int),
                       np.arange(m), seed=0)
    met = log.rendezvous_step >= 0
    assert met.any()
    # agents start on opposite edge rows and are frozen for the first steps
    assert (log.rendezvous_step[met] > 6).all()
    cells = log.rendezvous_cells[met]
    assert (np.abs(cells[:, 0] - cells[:, 1]).max(axis=1) <= 1).all()
    assert (log.rendezvous_cells[~met] == -1).all()


def test_memory_is_each_seats_lstm_state_after_each_step():
    """``record=("memory",)`` keeps the last LSTM layer's h of every seat at every step: at step 0
    the bank's state after the reset observation, zeros after the end, and with early finishers
    compacted out each remaining copy keeps its own rows."""
    from sb3_foraging.agents import PolicyBank

    bank = PolicyBank(make_models(2, seed=3), seed=0)
    m = 30
    log = run_episodes(HalfScriptedBank(bank, np.arange(0, m, 2)), "ScoreG", {"max_steps": 10}, np.zeros(m, int),
                       np.ones(m, int), np.arange(m), seed=2, record=("memory",))
    hidden = bank.initial_state(1)[0].shape[-1]
    assert log.memory.shape == (m, 2, 10, hidden)
    game = make_game("ScoreG", num_envs=m, seed=2, max_steps=10)
    obs = start_episodes(game, 2, np.arange(m))
    rows = {k: v.reshape((2 * m,) + v.shape[2:]) for k, v in obs.items()}
    _, (h, _) = bank.act(rows, np.tile([0, 1], m), bank.initial_state(2 * m), np.ones(2 * m, bool),
                         deterministic=True)
    assert np.allclose(log.memory[:, :, 0], h[-1].numpy().reshape(m, 2, -1), atol=1e-6)
    for e in range(m):
        assert log.memory[e, :, log.length[e] - 1].any()  # the last step is recorded
        assert not log.memory[e, :, log.length[e]:].any()  # nothing after the end
    late = np.arange(1, m, 2)
    alone = run_episodes(bank, "ScoreG", {"max_steps": 10}, np.zeros(late.size, int), np.ones(late.size, int),
                         late, seed=2, record=("memory",))
    assert np.allclose(alone.memory, log.memory[late], atol=1e-6)
    with pytest.raises(ValueError, match="memory.*bank of networks"):
        run_episodes(RandomAgents(1), "ScoreG", {}, [0], [0], [0], record=("memory",))


def test_memory_of_reads_the_asked_step_or_the_rendezvous():
    e, t, hdim = 3, 5, 2
    memory = np.arange(e * 2 * t * hdim, dtype=np.float32).reshape(e, 2, t, hdim)
    log = EpisodeLog(seat_ids=np.zeros((e, 2), int), episode_ids=np.arange(e), success=np.zeros(e, bool),
                     outcome=np.zeros(e, np.int8), length=np.array([5, 3, 4]), returns=np.zeros((e, 2)),
                     bumps=np.zeros((e, 2), int), rendezvous_step=np.array([2, -1, 9]),
                     rendezvous_cells=np.zeros((e, 2, 2), int), memory=memory)
    seat = np.array([0, 1, 0])
    assert np.array_equal(log.memory_of(seat, 1), memory[np.arange(e), seat, [1, 1, 1]])
    assert np.array_equal(log.memory_of(seat, 4), memory[np.arange(e), seat, [4, 2, 3]])  # past the end: last step
    # met at step 2; never met: last step; met after the last step: the last step
    assert np.array_equal(log.memory_of(seat, "rendezvous"), memory[np.arange(e), seat, [2, 2, 3]])
    for bad in ("later", -1, 1.5):
        with pytest.raises(ValueError, match="at: expected"):
            log.memory_of(0, bad)
    with pytest.raises(ValueError, match="no memory"):
        log.select([0]).__class__(**{**log.__dict__, "memory": None}).memory_of(0, 0)


def test_windowed_chains_start_at_talk_start_not_at_the_rendezvous():
    e, t = 4, 6
    sent = np.array([[[0, 1, 2, 3, 0, 1], [3, 3, 3, 3, 3, 3]],
                     [[1, 1, 1, PAD, PAD, PAD], [2, 2, 2, PAD, PAD, PAD]],
                     [[2, 3, 0, 1, 2, PAD], [0, 0, 0, 0, 0, PAD]],
                     [[3, 2, 1, 0, PAD, PAD], [1, 1, 1, 1, PAD, PAD]]], dtype=np.int8)
    emb = np.arange(e * 2 * t * 2, dtype=np.float32).reshape(e, 2, t, 2)
    base = dict(seat_ids=np.zeros((e, 2), int), episode_ids=np.arange(e), success=np.zeros(e, bool),
                outcome=np.zeros(e, np.int8), length=np.array([6, 3, 5, 4]), returns=np.zeros((e, 2)),
                bumps=np.zeros((e, 2), int), rendezvous_step=np.array([2, -1, 5, -1]),
                rendezvous_cells=np.zeros((e, 2, 2), int), sent=sent, embeddings=emb)
    # in range from step 1's move on; never; at the last step's move; from step 0 (no range)
    log = EpisodeLog(**base, talk_start=np.array([1, -1, 4, 0]))
    tokens, lengths = log.tokens_sent_by(0, window=True)
    assert lengths.tolist() == [5, 0, 1, 4]
    assert tokens.tolist() == [[1, 2, 3, 0, 1, PAD], [PAD] * 6, [2, PAD, PAD, PAD, PAD, PAD],
                               [3, 2, 1, 0, PAD, PAD]]
    assert np.array_equal(log.tokens_sent_by(0, from_rendezvous=True)[0], tokens)  # the older name
    whole, whole_lengths = log.tokens_sent_by(0)
    assert whole_lengths.tolist() == [6, 3, 5, 4] and whole[0].tolist() == [0, 1, 2, 3, 0, 1]
    assert np.array_equal(log.embeddings_of(np.array([1, 1, 0, 0])), emb[np.arange(e), [1, 1, 0, 0]])
    without = EpisodeLog(**base)
    assert without.tokens_sent_by(0)[1].tolist() == [6, 3, 5, 4]  # whole chains need no window
    with pytest.raises(ValueError, match="talk_start"):
        without.tokens_sent_by(0, window=True)


def test_the_window_starts_at_the_first_token_the_partner_received():
    """Real TemporalG episodes: ``talk_start`` is the step of the first delivered token (the
    partner reads it one step later), nothing arrives before it, and the windowed chain starts with
    it. The rendezvous stays the first state within Chebyshev 1."""
    m = 400
    log = run_episodes(RandomAgents(1, seed=3), "TemporalG", {}, np.zeros(m, int), np.zeros(m, int),
                       np.arange(m), seed=1, record=("messages",))
    vocab = log.vocab_size
    talk = log.talk_start
    assert (talk >= 0).any() and (talk < 0).any()
    met = log.rendezvous_step >= 0
    assert np.array_equal(talk >= 0, met) and np.array_equal(talk[met], log.rendezvous_step[met] - 1)
    e = np.arange(m)
    for s in (0, 1):
        heard = talk >= 0
        read = heard & (talk + 1 < log.length)
        assert read.any()
        assert np.array_equal(log.received[e[read], 1 - s, talk[read] + 1], log.sent[e[read], s, talk[read]])
        steps = np.arange(log.max_steps)[None, :]
        before = (steps <= np.where(heard, talk, log.length)[:, None]) & (steps < log.length[:, None])
        assert (log.received[:, 1 - s][before] == vocab).all()  # nothing delivered before it
        tokens, lengths = log.tokens_sent_by(s, window=True)
        assert np.array_equal(tokens[heard, 0], log.sent[e[heard], s, talk[heard]])
        assert np.array_equal(lengths, np.where(heard, log.length - talk, 0))
    # geometry only: a silenced channel keeps the window (random agents ignore what they read)
    quiet = run_episodes(RandomAgents(1, seed=3), "TemporalG", {"message_ablation": "silence"}, np.zeros(m, int),
                         np.zeros(m, int), np.arange(m), seed=1, record=("messages",))
    assert (quiet.received == np.where(quiet.received == PAD, PAD, vocab)).all()
    assert np.array_equal(quiet.talk_start, talk)


@pytest.mark.parametrize("comm_range", [4, None])
def test_a_wide_range_windows_the_whole_episode(comm_range):
    """On the 5x5 grid the agents are never more than 4 apart: with range 4 (or none) every token
    from step 0 on arrives, and the window is the whole episode, also where they never meet."""
    m = 200
    log = run_episodes(RandomAgents(1, seed=4), "TemporalG", {"comm_range": comm_range}, np.zeros(m, int),
                       np.zeros(m, int), np.arange(m), seed=2, record=("messages",))
    assert (log.talk_start == 0).all() and (log.rendezvous_step < 0).any()
    ok = log.length > 1
    assert np.array_equal(log.received[ok, 1, 1], log.sent[ok, 0, 0])
    for s in (0, 1):
        assert all(np.array_equal(a, b) for a, b in zip(log.tokens_sent_by(s, window=True), log.tokens_sent_by(s)))
    score = run_episodes(RandomAgents(1, seed=4), "ScoreG", {}, np.zeros(20, int), np.zeros(20, int), np.arange(20))
    assert (score.talk_start == 0).all()


def test_a_range_of_two_windows_from_the_first_step_within_two():
    m = 300
    log = run_episodes(RandomAgents(1, seed=5), "TemporalG", {"comm_range": 2}, np.zeros(m, int),
                       np.zeros(m, int), np.arange(m), seed=3, record=("messages",))
    talk, e = log.talk_start, np.arange(m)
    read = (talk >= 0) & (talk + 1 < log.length)
    assert read.any() and (log.rendezvous_step[read] > talk[read] + 1).any()  # heard before they meet
    assert np.array_equal(log.received[e[read], 0, talk[read] + 1], log.sent[e[read], 1, talk[read]])
    late = read & (talk >= 1)
    assert (log.received[e[late], 0, talk[late]] == log.vocab_size).all()  # the step before: out of range
