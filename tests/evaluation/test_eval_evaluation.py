"""Pair matrix, LS via reference partners, topsim, decoding datasets and test-time conditions."""

from __future__ import annotations

import numpy as np
import pytest

from sb3_foraging.analysis import evaluation as ev
from sb3_foraging.analysis.metrics import ic
from sb3_foraging.analysis.rollouts import run_episodes
from sb3_foraging.analysis.scripted import ACTION_UP, RandomAgents, ScriptedAgents, SignallingAgents

from eval_helpers import ReplayAgents, random_table

DIALECTS = [0, 0, 1, 2]


@pytest.fixture(scope="module")
def dialect_matrix():
    """Four scripted agents, two of them sharing a dialect, T_max = 20 (perfect within a dialect)."""
    bank = SignallingAgents(4, dialects=DIALECTS)
    return ev.pair_matrix(bank, 4, "ScoreG", {"max_steps": 20}, n_episodes=200, seed=3)


def test_pair_layout_same_states_both_seats():
    lay = ev.pair_layout([(0, 1), (1, 0), (2, 2)], 6, episode_offset=10)
    assert lay["episode_ids"].tolist() == list(range(10, 16)) * 3
    assert lay["seat_i"].tolist() == [0, 1] * 9
    first = slice(0, 6)
    assert (lay["seat0"][first] == [0, 1, 0, 1, 0, 1]).all() and (lay["seat1"][first] == [1, 0, 1, 0, 1, 0]).all()
    # the reversed pair plays the same states with the seats swapped
    assert (lay["seat0"][6:12] == lay["seat1"][first]).all()
    with pytest.raises(ValueError, match="n_episodes"):
        ev.pair_layout([(0, 1)], 0)


def test_pair_matrix_known_structure(dialect_matrix):
    r = dialect_matrix
    same = np.equal.outer(DIALECTS, DIALECTS)
    assert np.all(r.sr[same] == 1.0)
    assert np.all(r.sr[~same] < 0.7)
    assert r.summary["self_sr"] == 1.0
    assert r.summary["cross_sr"] == pytest.approx(r.sr[~np.eye(4, dtype=bool)].mean())
    assert r.summary["ic"] == pytest.approx(ic(r.sr))
    assert np.allclose(r.sr_symmetric, r.sr_symmetric.T)
    assert r.outcome_counts.sum(axis=2).tolist() == [[200] * 4] * 4
    assert r.stats["self"]["outcomes"]["correct"] == 1.0
    assert r.stats["self"]["bumps"] == 0.0
    assert np.all(np.isfinite(r.mean_length_success[same]))
    d = r.to_dict()
    assert d["sr_matrix"][0][1] == 1.0 and d["n_episodes_per_pair"] == 200


def test_all_pairs_see_the_same_initial_states(dialect_matrix):
    r = dialect_matrix
    sem = r.log.semantics
    base = r.pair_rows(0, 0)
    for i in range(4):
        for j in range(4):
            rows = r.pair_rows(i, j)
            for key in ("scores", "item_cells", "start_cells", "seen_item"):
                assert np.array_equal(sem[key][rows], sem[key][base]), (i, j, key)
            # agent i sits in seat e % 2
            assert np.array_equal(r.log.seat_ids[rows, r.seat_i[rows]], np.full(200, i))


def test_pair_matrix_equals_pairs_run_alone():
    bank = SignallingAgents(3, dialects=[0, 1, 1])
    r = ev.pair_matrix(bank, 3, "ScoreG", None, n_episodes=50, seed=8, max_batch=97)
    kw = ev.condition_kwargs("ScoreG", None)
    for i in range(3):
        for j in range(3):
            e = np.arange(50)
            s0 = np.where(e % 2 == 0, i, j)
            s1 = np.where(e % 2 == 0, j, i)
            alone = run_episodes(bank, "ScoreG", kw, s0, s1, e, seed=8)
            assert r.sr[i, j] == alone.success.mean()


def test_ls_via_reference_partners(dialect_matrix):
    out = ev.ls_report(dialect_matrix)
    ls = out["ls"]
    assert ls[0, 1] == 1.0  # same dialect, same states, same seat, same partner: same messages
    assert np.allclose(ls, ls.T) and np.all(np.diag(ls) == 1.0)
    assert np.all(ls[np.ix_([0, 1], [2, 3])] < 0.5)
    assert out["population_ls"] == pytest.approx(ls[~np.eye(4, dtype=bool)].mean())
    # LS(i, j) averages the references other than i and j
    per = out["ls_per_reference"]
    assert ls[2, 3] == pytest.approx(per[[0, 1], 2, 3].mean())
    # with one reference, it is that reference's matrix
    only = ev.ls_report(dialect_matrix, references=[2])
    assert np.allclose(only["ls"][0, 1], per[2, 0, 1])


def test_ls_by_hand_on_disjoint_tokens():
    """Two agents whose token streams never share a symbol: LS = 1 - d/max(len) with d = max(len)."""
    m = 4
    table = random_table(m, seed=0)
    table[:, :, :, 0] = 0  # always "up": nobody ever picks up, every episode lasts T_max = 10
    table[:, 0, :, 1] = 1
    table[:, 1, :, 1] = 2
    log = run_episodes(ReplayAgents(table), "ScoreG", {}, np.zeros(m, int), np.zeros(m, int), np.arange(m))
    from sb3_foraging.analysis.language import language_similarity

    assert language_similarity(log.sent[:, 0], log.sent[:, 1]) == 0.0
    assert language_similarity(log.sent[:, 0], log.sent[:, 0]) == 1.0


def hand_result(chains: dict, n_agents: int, n_episodes: int, t_max: int = 4) -> ev.PairMatrixResult:
    """A TemporalG pair matrix built by hand: ``chains[(i, j)][e]`` is agent ``i``'s windowed chain
    in episode ``e`` of the ordered pair ``(i, j)`` (``[]``: never in range); missing pairs say
    nothing. Item ``s`` of every episode lies at ``(s, e)`` and spawns at step ``e + 1``."""
    from sb3_foraging.analysis.rollouts import EpisodeLog

    ii, jj = np.meshgrid(np.arange(n_agents), np.arange(n_agents), indexing="ij")
    pairs = np.stack([ii.reshape(-1), jj.reshape(-1)], axis=1)
    lay = ev.pair_layout(pairs, n_episodes)
    m = lay["pair"].size
    sent = np.zeros((m, 2, t_max), dtype=np.int8)
    talk = np.full(m, -1, dtype=np.int64)
    for row in range(m):
        chain = chains.get((int(lay["agent_i"][row]), int(lay["agent_j"][row])), [[]] * n_episodes)[lay["episode"][row]]
        if chain:
            talk[row] = t_max - len(chain)
            sent[row, lay["seat_i"][row], talk[row]:] = chain
    e = lay["episode_ids"]
    semantics = {"seen_item": np.tile([0, 1], (m, 1)),
                 "item_cells": np.stack([np.stack([np.zeros(m, int), e], 1), np.stack([np.ones(m, int), e], 1)], 1),
                 "spawn_times": np.stack([e + 1, e + 1], 1)}
    log = EpisodeLog(seat_ids=np.stack([lay["seat0"], lay["seat1"]], 1), episode_ids=e, success=np.zeros(m, bool),
                     outcome=np.zeros(m, np.int8), length=np.full(m, t_max), returns=np.zeros((m, 2)),
                     bumps=np.zeros((m, 2), int), rendezvous_step=np.full(m, -1), rendezvous_cells=np.full((m, 2, 2), -1),
                     semantics=semantics, sent=sent, talk_start=talk, vocab_size=4, max_steps=t_max, grid_size=5)
    pair_index = np.arange(n_agents * n_agents).reshape(n_agents, n_agents)
    nan = np.full((n_agents, n_agents), np.nan)
    return ev.PairMatrixResult(n_agents=n_agents, n_episodes=n_episodes, game="TemporalG", game_kwargs={}, pairs=pairs,
                               sr=nan, summary={}, mean_length_success=nan, bumps=nan, outcome_counts=None, stats={},
                               log=log, agent_i=lay["agent_i"], agent_j=lay["agent_j"], seat_i=lay["seat_i"],
                               episode=lay["episode"], pair_index=pair_index)


def test_ls_report_leaves_out_episodes_where_nothing_was_said():
    """N = 3 by hand. With reference 2, agents 0 and 1 never come in range in episode 0 and say
    [0, 1, 2] / [0, 1, 3] in episode 1: LS 2/3 (counting the silent episode as identical would give
    5/6). With reference 1, agents 0 and 2 say [1, 1] / [1, 1], then [2] / nothing: LS 1/2. With
    reference 0, agents 1 and 2 never say anything: NaN (not 1). Population LS = the mean of the
    finite pairs, (2/3 + 1/2) / 2 = 7/12."""
    chains = {(0, 2): [[], [0, 1, 2]], (1, 2): [[], [0, 1, 3]],
              (0, 1): [[1, 1], [2]], (2, 1): [[1, 1], []]}
    out = ev.ls_report(hand_result(chains, 3, 2))
    ls = out["ls"]
    assert ls[0, 1] == pytest.approx(2 / 3) and ls[1, 0] == pytest.approx(2 / 3)
    assert ls[0, 2] == pytest.approx(0.5) and np.isnan(ls[1, 2]) and np.isnan(ls[2, 1])
    assert np.all(np.diag(ls) == 1.0)
    assert out["population_ls"] == pytest.approx(7 / 12)
    assert out["silent_share"] == pytest.approx(0.5)  # 1/2 of the episodes with ref 2, none with 1, all with 0
    # N = 2: the references are both agents; a reference with nothing said is left out of the mean
    two = ev.ls_report(hand_result({(0, 1): [[3], [0, 0]], (1, 1): [[3], [0, 1]]}, 2, 2))
    assert np.isnan(two["ls_per_reference"][0, 0, 1]) and two["ls_per_reference"][1, 0, 1] == pytest.approx(0.75)
    assert two["ls"][0, 1] == pytest.approx(0.75) and two["population_ls"] == pytest.approx(0.75)
    silent = ev.ls_report(hand_result({}, 2, 2))
    assert np.isnan(silent["ls"][0, 1]) and np.isnan(silent["population_ls"]) and silent["silent_share"] == 1.0


def test_topsim_report_leaves_out_empty_chains():
    """Speaker 0 talks in 4 of 6 episodes (partners 1, 1, 2, 2, 1, 1: the partner changes every
    second episode, so it does not go with the seat, e % 2): only those 4 enter topsim, PosDis and
    BosDis, so its values are those of the 4 messages alone."""
    from sb3_foraging.analysis import language

    said = [[0, 1], [], [1, 1], [2, 3], [], [3, 0]]
    partner = [1, 1, 2, 2, 1, 1]
    chains = {(0, 1): [said[e] if partner[e] == 1 else [] for e in range(6)],
              (0, 2): [said[e] if partner[e] == 2 else [] for e in range(6)]}
    rep = ev.topsim_report(hand_result(chains, 3, 6), n_topsim=6)
    entry = rep["per_agent"][0]
    assert entry["n"] == 4 and entry["n_episodes"] == 6
    kept = [0, 2, 3, 5]
    meanings = np.array([[e + 1, 0, e] for e in kept])  # spawn time, row, col of item 0 (seat 0) / 1 (seat 1)
    meanings[:, 1] = np.array(kept) % 2
    messages = [said[e] for e in kept]
    assert entry["topsim"] == pytest.approx(language.topsim(meanings, messages))
    assert entry["posdis"] == pytest.approx(language.posdis(meanings, messages, vocab_size=4))
    assert entry["bosdis"] == pytest.approx(language.bosdis(meanings, messages, vocab_size=4))
    for k in (1, 2):  # silent speakers: nothing to measure
        assert rep["per_agent"][k]["n"] == 0
        assert all(np.isnan(rep["per_agent"][k][name]) for name in ("topsim", "posdis", "bosdis"))


def test_topsim_report_of_the_scripted_language(dialect_matrix):
    rep = ev.topsim_report(dialect_matrix, n_topsim=150)
    assert rep["attributes"] == ["score_bin", "row", "col"]
    for i in range(4):
        entry = rep["per_agent"][i]
        assert entry["n"] == 150
        assert 0.1 < entry["topsim"] < 1.0  # the score digits and the column are spelled
        assert np.isfinite(entry["posdis"]) and np.isfinite(entry["bosdis"])


def test_item_attributes():
    sem = {"seen_item": np.array([[0, 1], [1, 0]]), "item_cells": np.array([[[0, 2], [4, 1]], [[0, 3], [4, 0]]]),
           "scores": np.array([[249, 24], [50, 100]]), "spawn_times": np.array([[1, 4], [2, 3]])}
    a = ev.item_attributes(sem, 0, "ScoreG")  # bins 1-25, ..., 76-100, ..., 226-250
    assert a["score_bin"].tolist() == [9, 3] and a["row"].tolist() == [0, 4] and a["col"].tolist() == [2, 0]
    b = ev.item_attributes(sem, np.array([1, 1]), "TemporalG")
    assert list(b) == ["spawn_time", "row", "col"] and b["spawn_time"].tolist() == [4, 2]
    with pytest.raises(ValueError, match="game"):
        ev.item_attributes(sem, 0, "IndividualG")


def test_decoding_pipeline_spelled_vs_random():
    """Scripted tokens spell the score: decodable far above chance; random tokens: at chance."""
    spelled = ev.decoding_datasets(SignallingAgents(2), 2, "ScoreG", ev.condition_kwargs("ScoreG"), n_episodes=600,
                                   seed=1)
    assert set(spelled) == {0, 1}
    d = spelled[0]
    assert d["tokens"].shape == (600, 10) and d["embeddings"].shape == (600, 10, 16)
    assert (d["partner"] == 1).all() and d["seat"].tolist()[:4] == [0, 1, 0, 1]
    rep = ev.decoding_report({0: d}, n_train=400, n_test=200, seeds=(0,))
    score = rep["per_agent"][0]["score_bin"]
    assert score["integer"]["accuracy_mean"] > 0.8 > 2 * score["integer"]["chance_majority"]
    assert score["embedding"]["accuracy_mean"] > 0.8
    noise = ev.decoding_datasets(RandomAgents(1, seed=0), 1, "ScoreG", ev.condition_kwargs("ScoreG"),
                                 n_episodes=600, seed=1)
    rep = ev.decoding_report(noise, n_train=400, n_test=200, seeds=(0,))
    r = rep["mean"]["score_bin"]["integer"]
    assert abs(r["accuracy_mean"] - r["chance_majority"]) < 0.1
    chains, lengths, ids = ev.tsne_inputs(spelled, per_agent=30)
    assert chains.shape == (60, 10, 16) and sorted(set(ids.tolist())) == [0, 1]
    # parallel decoding over speakers gives the same numbers
    small = {s: {**d, "tokens": d["tokens"][:150], "lengths": d["lengths"][:150],
                 "embeddings": d["embeddings"][:150],
                 "attributes": {"col": d["attributes"]["col"][:150]}} for s, d in spelled.items()}
    one = ev.decoding_report(small, n_train=100, n_test=50, seeds=(0,))
    two = ev.decoding_report(small, n_train=100, n_test=50, seeds=(0,), n_jobs=2)
    assert one == two and one["speakers"] == [0, 1]


class LastWordAgents(ScriptedAgents):
    """ScoreG: token 0 at every step but the last (``T_max - 1``), where the agent says whether its
    item lies on the bottom row (1) or the top one (0); it only ever moves up, so no item is lifted
    and every episode runs to ``T_max``. All it tells sits in its last token."""

    state_width = 2

    def __init__(self, n_agents: int, max_steps: int = 10) -> None:
        super().__init__(n_agents)
        self.max_steps = max_steps
        self._eyes = SignallingAgents(1)

    def _policy(self, obs, ids, state, starts, deterministic):
        st = state.copy()
        if starts.any():
            r0 = np.flatnonzero(starts)
            st[r0, 0] = 0
            st[r0, 1] = self._eyes._perceive(obs, r0)[1][:, 0] > 0
        token = np.where(st[:, 0] == self.max_steps - 1, st[:, 1], 0)
        st[:, 0] += 1
        return np.stack([np.full(st.shape[0], ACTION_UP), token], axis=1).astype(np.int64), st


def test_both_decoding_sources_hold_the_same_tokens():
    """A speaker whose information sits only in its last token decodes equally from the integer
    chain and from the embedding chain: the embedding chain is the receiver's table applied to
    the very tokens of the integer chain (not what the receiver read, one step behind)."""
    bank = LastWordAgents(2)
    data = ev.decoding_datasets(bank, 2, "ScoreG", ev.condition_kwargs("ScoreG"), n_episodes=300, seed=1)
    for s, d in data.items():
        assert (d["lengths"] == 10).all()
        assert np.array_equal(d["tokens"][:, 9], (d["attributes"]["row"] > 0).astype(np.int64))
        assert not d["tokens"][:, :9].any()
        assert np.array_equal(d["embeddings"], np.eye(16, dtype=np.float32)[d["tokens"]])
        assert np.array_equal(d["embeddings"].reshape(-1, 16), bank.embed_messages(d["tokens"].reshape(-1),
                                                                                  d["partner"].repeat(10)))
    rep = ev.decoding_report(data, n_train=200, n_test=100, seeds=(0,))
    row = rep["mean"]["row"]
    assert row["integer"]["accuracy_mean"] == row["embedding"]["accuracy_mean"] == 1.0
    col = rep["mean"]["col"]
    assert col["integer"]["accuracy_mean"] == col["embedding"]["accuracy_mean"]  # the same tokens, no column
    with pytest.raises(ValueError, match="embed_messages"):
        ev.decoding_datasets(ReplayAgents(random_table(4)), 1, "ScoreG", {}, n_episodes=4)


@pytest.mark.parametrize("env_id", ["ScoreG-v0", "TemporalG-v0"])
def test_embedding_chains_are_the_receivers_table_at_the_speakers_tokens(env_id):
    """Fresh networks: position by position, ``embeddings[e, t] = table_of(partner[e])[tokens[e, t]]``
    within the chain's length (TemporalG: the window), zeros after."""
    from sb3_foraging.agents import PolicyBank

    from eval_helpers import make_models

    models = make_models(3, env_id)
    bank = PolicyBank(models, seed=0)
    game = env_id.split("-")[0]
    tables = np.stack([m.policy.features_extractor.message_embedding.weight.detach().numpy() for m in models])
    data = ev.decoding_datasets(bank, 3, game, ev.condition_kwargs(game), n_episodes=24, seed=0,
                                deterministic=False)
    for s, d in data.items():
        tokens, lengths, emb = d["tokens"], d["lengths"], d["embeddings"]
        valid = np.arange(tokens.shape[1])[None, :] < lengths[:, None]
        assert valid.any() and set(d["partner"].tolist()) == {0, 1, 2} - {s}
        receiver = np.broadcast_to(d["partner"][:, None], tokens.shape)
        assert np.allclose(emb[valid], tables[receiver[valid], tokens[valid]], atol=1e-6)
        assert not emb[~valid].any()
        assert not np.allclose(emb[valid], tables[s, tokens[valid]])  # the receiver's table, not the speaker's


def test_condition_kwargs():
    kw = ev.condition_kwargs("ScoreG", {"max_steps": 20, "close_scores": 0.4}, "hard", "zero", True)
    # a score split also draws its pairs uniformly (no training share of close scores)
    assert kw == {"max_steps": 20, "score_split": "hard", "close_scores": 0.0, "message_ablation": "zero",
                  "partner_visible": True}
    assert ev.condition_kwargs("ScoreG", {"max_steps": 20}, "test") == {"max_steps": 20, "score_split": "test"}
    assert "score_split" not in ev.condition_kwargs("TemporalG", None, "test")
    with pytest.raises(ValueError, match="score_split.*'easy'"):  # a typo fails on a game without scores too
        ev.condition_kwargs("TemporalG", None, "easy")
    with pytest.raises(ValueError, match="score_split"):
        ev.condition_kwargs("ScoreG", None, "easy")
    assert ev.condition_kwargs("TemporalG", None, "test", "silence") == {"message_ablation": "silence"}
    with pytest.raises(ValueError, match="message_ablation.*'loud'"):
        ev.condition_kwargs("ScoreG", None, "test", "loud")
    with pytest.raises(ValueError, match="game"):
        ev.condition_kwargs("ChessG", None)


def test_ablations_change_only_what_is_delivered():
    """Open loop (replayed actions): every outcome is identical, only the received tokens change:
    ``zero`` delivers token 0 wherever a token arrives, ``noise`` uniform tokens, ``silence`` none."""
    m = 400
    table = random_table(m, seed=4)
    base = run_episodes(ReplayAgents(table), "ScoreG", {}, np.zeros(m, int), np.zeros(m, int), np.arange(m),
                        seed=6, record=("messages", "actions"))
    for ablation in ("zero", "noise", "silence"):
        abl = run_episodes(ReplayAgents(table), "ScoreG", {"message_ablation": ablation}, np.zeros(m, int),
                           np.zeros(m, int), np.arange(m), seed=6, record=("messages", "actions"))
        for key in base.semantics:
            assert np.array_equal(base.semantics[key], abl.semantics[key]), key
        for name in ("success", "outcome", "length", "returns", "bumps", "rendezvous_step", "sent", "actions"):
            assert np.array_equal(getattr(base, name), getattr(abl, name)), (ablation, name)
        got = (base.received >= 0) & (base.received < 4)  # a token arrived (PAD = after the end)
        if ablation == "silence":  # nothing arrives, where a token did and where none did
            assert got.any() and (abl.received[base.received >= 0] == 4).all()
            continue
        assert np.array_equal((abl.received >= 0) & (abl.received < 4), got)
        if ablation == "zero":
            assert (abl.received[got] == 0).all()
        else:
            vals = abl.received[got]
            assert np.array_equal(np.unique(vals), np.arange(4))
            assert 0.65 < np.mean(vals != base.received[got]) < 0.85  # 3/4 differ by chance


def test_ablation_closed_loop_same_actions_given_same_received():
    """Closed loop: the scripted pair acts identically up to the first step where what it received
    differs, and its success drops once its messages are replaced."""
    m = 300
    kw = {"max_steps": 20}
    runs = {a: run_episodes(SignallingAgents(2), "ScoreG", {**kw, "message_ablation": a}, np.zeros(m, int),
                            np.ones(m, int), np.arange(m), seed=2, record=("messages", "actions"))
            for a in (None, "zero", "noise", "silence")}
    base = runs[None]
    for a in ("zero", "noise", "silence"):
        run = runs[a]
        differ = (run.received != base.received).any(axis=1)  # (m, T)
        first = np.where(differ.any(axis=1), differ.argmax(axis=1), 20)
        for e in range(m):
            t = first[e]
            assert np.array_equal(run.actions[e, :, :t], base.actions[e, :, :t])
            assert np.array_equal(run.sent[e, :, :t], base.sent[e, :, :t])
        assert run.success.mean() < base.success.mean() == 1.0


def test_decoding_from_the_speakers_memory_beside_its_tokens():
    """``memory_at`` adds the speaker's own LSTM state as a third source. Here (TemporalG,
    untrained agents) the tokens say nothing, and a memory that holds the spawn time decodes it
    while the tokens stay at chance: what a speaker knows, apart from what it says."""
    from eval_helpers import make_models
    from sb3_foraging.agents import PolicyBank

    bank = PolicyBank(make_models(2, env_id="TemporalG-v0"), seed=0)
    data = ev.decoding_datasets(bank, 2, "TemporalG", ev.condition_kwargs("TemporalG"), n_episodes=60, seed=1,
                                memory_at="rendezvous")
    hidden = bank.initial_state(1)[0].shape[-1]
    assert data[0]["memory"].shape == (60, hidden) and data[1]["memory"].dtype == np.float32
    noise = ev.decoding_datasets(RandomAgents(1, seed=0), 1, "TemporalG", ev.condition_kwargs("TemporalG"),
                                 n_episodes=600, seed=1)[0]
    spawn = noise["attributes"]["spawn_time"]
    rng = np.random.default_rng(0)
    noise["memory"] = np.eye(7)[spawn] + 0.1 * rng.standard_normal((600, 7))
    rep = ev.decoding_report({0: noise}, n_train=400, n_test=200, seeds=(0,))
    by_src = rep["per_agent"][0]["spawn_time"]
    assert set(by_src) == {"integer", "embedding", "memory"}
    assert by_src["memory"]["accuracy_mean"] > 0.95
    assert abs(by_src["integer"]["accuracy_mean"] - by_src["integer"]["chance_majority"]) < 0.1
    with pytest.raises(ValueError, match="bank of networks"):
        ev.decoding_datasets(RandomAgents(1), 1, "TemporalG", ev.condition_kwargs("TemporalG"), n_episodes=4,
                             memory_at=6)


def test_temporal_chains_start_at_the_first_heard_token_for_ls_topsim_and_decoding():
    """TemporalG's tokens sent out of range never arrive: the paper collects its messages from the
    agents' first adjacency on, and so do LS, topsim and decoding here, from the first token the
    partner received (``talk_start``: with range 1, the token of the move into the first adjacency;
    ScoreG: whole episodes)."""
    bank = RandomAgents(3, seed=1)
    pm = ev.pair_matrix(bank, 3, "TemporalG", {}, n_episodes=60, seed=2, record=("messages",))
    tokens, lengths = ev.messages_with_reference(pm, 0)
    rows = pm.pair_rows(1, 0)
    talk = pm.log.talk_start[rows]
    start = np.where(talk >= 0, talk, pm.log.length[rows])
    assert lengths[1].tolist() == (pm.log.length[rows] - start).tolist()
    met = pm.log.rendezvous_step[rows] >= 0
    assert met.any() and (~met).any()  # random walkers meet in some episodes only
    assert np.array_equal(talk[met], pm.log.rendezvous_step[rows][met] - 1) and (talk[~met] == -1).all()
    assert (lengths[1][met] <= pm.log.length[rows][met] - 6).all()  # frozen on opposite rows for 6 steps
    first = rows[lengths[1] > 0][0]
    k, seat = pm.log.talk_start[first], pm.seat_i[first]
    assert tokens[1, np.flatnonzero(rows == first)[0], 0] == pm.log.sent[first, seat, k]
    if k + 1 < pm.log.length[first]:
        assert pm.log.received[first, 1 - seat, k + 1] == pm.log.sent[first, seat, k]
    assert 0.0 <= ev.ls_report(pm)["population_ls"] <= 1.0
    data = ev.decoding_datasets(bank, 3, "TemporalG", ev.condition_kwargs("TemporalG"), n_episodes=40, seed=1,
                                speakers=[0])[0]
    assert (data["lengths"] < 20).all() and (data["lengths"] >= 0).all()
    score = ev.pair_matrix(RandomAgents(2, seed=1), 2, "ScoreG", {}, n_episodes=20, seed=2, record=("messages",))
    _, score_lengths = ev.messages_with_reference(score, 0)
    assert score_lengths[1].tolist() == score.log.length[score.pair_rows(1, 0)].tolist()
