"""ForagingGame: the batched two-agent grid core shared by every Foraging Game.

``B = num_envs`` copies are stepped together with NumPy array operations only (loops run over
the two seats or the few items, never over copies). Positions are padded flat cell indices
(:mod:`sb3_foraging.games.geometry`); two per-copy padded grids are kept up to date: ``_block``
(wall or any uncollected item, also one not yet spawned) for move resolution and ``_occ`` (the
scaled occupancy codes of walls and visible items) from which observation crops are gathered.

Conventions (binding for every game, see the spec "Common to all games"):

- ``t`` counts the steps taken in the episode; the observation returned by ``reset`` is the
  one the agents act on at step 1, the one returned by step ``k`` is for step ``k + 1``.
- Moves are resolved against the cells at the start of the step: a move is blocked by the
  wall, by any item, by the partner's current cell (a *bump*, whether or not the partner is
  visible), and both moves are blocked (a bump for each) when both agents enter the same free
  cell. A pick-up never moves its agent, and is tested against the start-of-step cells.
- The token sent at step ``t`` is read at ``t + 1``. The value ``vocab_size`` means *nothing
  received*: at reset, with ``talk=False``, from the non-sender in one-way talk, or out of
  ``comm_range``. Ablations ``zero``/``noise`` replace only tokens actually delivered (a token
  still arrives, so its arrival still tells that the partner is in range); ``silence`` delivers
  nothing at all, which takes away the arrival too. As trained against ``zero``: what the tokens'
  content is worth; ``zero`` against ``silence``: what their arrival alone is worth.
- Occupancy codes, scaled by 1/4: empty 0, item 0.25, wall/outside 0.5, self 0.75, partner 1.0
  (partner only when ``partner_visible``; otherwise its cell reads as empty).
- Stepping a finished copy is a documented no-op: its state is unchanged, its reward is 0,
  ``terminated`` is False and ``outcome`` is ``OUTCOME_NONE``. Call ``reset(mask)``. Stepping
  before a copy's first ``reset`` (or ``set_state``) raises ``RuntimeError``, as the Gymnasium
  and PettingZoo views do: there is no episode to step yet.

Randomness: three counter-based per-copy streams (:mod:`sb3_foraging.games.rng`): layouts
(a fixed number of draws per reset, so episode ``e`` of copy ``b`` has the same initial state
whatever the agents did, which makes paired evaluations use the same initial states), in-episode
events (random choices between qualifying items / seats) and ablation noise. Copy ``b`` of a
batch behaves exactly like a ``B=1`` game built with ``seed=seed, copy_offset=b``.

Returned observation arrays are fresh copies; a private copy of the last observation lets
``reset(mask)`` recompute only the rows of the copies it resets.
"""

from __future__ import annotations

import numpy as np
from gymnasium import spaces

from sb3_foraging.games.geometry import Geometry
from sb3_foraging.games.rng import CounterRNG
from sb3_foraging.games.state import StateMixin
from sb3_foraging.games.validation import (
    ABLATIONS,
    DIRECTIONS,
    check_bool,
    check_choice,
    check_int,
    check_view_size,
)

OUTCOME_NONE, OUTCOME_SUCCESS, OUTCOME_WRONG_ITEM, OUTCOME_WRONG_ORDER, OUTCOME_TIMEOUT = range(5)
OUTCOMES = ("none", "success", "wrong_item", "wrong_order", "timeout")

UP, DOWN, LEFT, RIGHT, PICK_UP = range(5)
ACTION_NAMES = ("up", "down", "left", "right", "pick_up")
NAV_ACTIONS = 5

EMPTY_VAL, ITEM_VAL, WALL_VAL, SELF_VAL, PARTNER_VAL = 0.0, 0.25, 0.5, 0.75, 1.0

class ForagingGame(StateMixin):
    """Batched two-agent Foraging Game; subclasses add placement and rules.

    Parameters: ``num_envs`` copies, ``seed`` (None: fresh entropy), ``copy_offset`` (copy
    ``b`` draws like copy ``copy_offset + b`` of a larger batch), game keyword arguments
    (``DEFAULTS`` of the subclass; unknown or invalid ones raise ValueError naming them).
    """

    name = "ForagingGame"
    n_agents = 2
    n_actions = NAV_ACTIONS
    n_items = 2
    #: the observation has a score channel (ScoreG, ScoreRG, IndividualG where it stays zero)
    score_channel = True
    #: per-seat rewards (IndividualG) instead of one shared reward
    cooperative = True
    #: the score channel shows scores (ScoreG, ScoreRG)
    _score_obs = False
    #: items appear later than reset (TemporalG)
    _has_spawn = False
    #: reward of a timeout (failure in the cooperative games)
    timeout_reward = -1.0
    #: keyword arguments changeable between episodes with :meth:`configure`
    CONFIGURABLE = ("message_ablation", "partner_visible", "talk")
    #: shares of a training mixture (not the game itself): a test-time condition sets them to 0
    TRAINING_SHARES: tuple = ()
    DEFAULTS: dict = {
        "grid_size": 5,
        "view_size": 3,
        "vocab_size": 4,
        "max_steps": 10,
        "partner_visible": False,
        "talk": True,
        "direction": "both",
        "message_ablation": None,
        "own_message": False,
        "critic_scores": False,
    }

    # ------------------------------------------------------------------ construction
    def __init__(self, num_envs: int = 1, seed: int | None = None, copy_offset: int = 0, **kwargs):
        self.num_envs = check_int("num_envs", num_envs, 1)
        copy_offset = check_int("copy_offset", copy_offset, 0)
        unknown = sorted(set(kwargs) - set(self.DEFAULTS))
        if unknown:
            raise ValueError(
                f"unknown keyword argument {unknown[0]!r} for {self.name}; "
                f"valid: {sorted(self.DEFAULTS)}"
            )
        kw = dict(self.DEFAULTS)
        kw.update(kwargs)
        self.kwargs = self._validate(kw)
        for key, value in self.kwargs.items():
            setattr(self, key, value)
        self.geom = Geometry(self.grid_size, self.view_size)
        # three independent per-copy streams: episode layouts (a fixed number of draws per
        # reset, so episode e of copy b is the same whatever the agents did), in-episode events
        # (random tie-breaks) and ablation noise (so an ablation changes only delivered tokens)
        self.rng = CounterRNG(seed, self.num_envs, copy_offset, stream=0)
        self.event_rng = CounterRNG(self.rng.seed, self.num_envs, copy_offset, stream=1)
        self.noise_rng = CounterRNG(self.rng.seed, self.num_envs, copy_offset, stream=2)
        self.copy_offset = copy_offset
        self.n_channels = 2 if self.score_channel else 1
        self._build_spaces()
        self._allocate()

    def _validate(self, kw: dict) -> dict:
        """Check and resolve the common keyword arguments; subclasses extend."""
        kw["grid_size"] = check_int("grid_size", kw["grid_size"], 3)
        kw["view_size"] = check_view_size(kw["view_size"])
        kw["vocab_size"] = check_int("vocab_size", kw["vocab_size"], 1)
        kw["max_steps"] = check_int("max_steps", kw["max_steps"], 1)
        kw["partner_visible"] = check_bool("partner_visible", kw["partner_visible"])
        kw["talk"] = check_bool("talk", kw["talk"])
        kw["direction"] = check_choice("direction", kw["direction"], DIRECTIONS)
        kw["message_ablation"] = check_choice(
            "message_ablation", kw["message_ablation"], ABLATIONS
        )
        kw["own_message"] = check_bool("own_message", kw["own_message"])
        kw["critic_scores"] = check_bool("critic_scores", kw["critic_scores"])
        if kw["critic_scores"] and not self._score_obs:
            raise ValueError(f"critic_scores=True needs a game whose seats see item scores; {self.name} has none")
        return kw

    def _build_spaces(self) -> None:
        K, C = self.view_size, self.n_channels
        self.observation_space = spaces.Dict(
            {
                "grid": spaces.Box(0.0, 1.0, (C, K, K), np.float32),
                "position": spaces.Box(0.0, 1.0, (2,), np.float32),
                "message": spaces.Discrete(self.vocab_size + 1),
                # not in the paper (opt-in): the token this seat sent at the previous step
                **({"own_message": spaces.Discrete(self.vocab_size + 1)} if self.own_message else {}),
                # not in the paper (opt-in, training-time privileged input for a centralised critic):
                # [the score this seat sees, the score the other seat sees] / 255
                **({"critic_scores": spaces.Box(0.0, 1.0, (2,), np.float32)} if self.critic_scores else {}),
            }
        )
        self.action_space = spaces.MultiDiscrete([self.n_actions, self.vocab_size])
        self._action_high = np.array([self.n_actions, self.vocab_size], dtype=np.int64)

    def _allocate(self) -> None:
        B, N, g = self.num_envs, self.n_items, self.geom
        PP, K, C = g.PP, g.K, self.n_channels
        self.apos = np.full((B, 2), g.inner_cells[0], dtype=np.intp)
        self.apos[:, 1] = g.inner_cells[1]
        self.start = self.apos.copy()
        self.ipos = np.tile(g.inner_cells[2 : 2 + N], (B, 1)) if N else np.zeros((B, 0), np.intp)
        self.alive = np.zeros((B, N), dtype=bool)
        self.visible = np.zeros((B, N), dtype=bool)
        self.scores = np.zeros((B, N), dtype=np.int64)
        self.spawn = np.zeros((B, N), dtype=np.int64)
        self.collected_by = np.full((B, N), -1, dtype=np.int64)
        self.seen = np.full((B, 2), -1, dtype=np.int64)
        self.goal = np.full(B, -1, dtype=np.int64)
        self.sender = np.full(B, -1, dtype=np.int64)
        self.t = np.zeros(B, dtype=np.int64)
        self.done = np.ones(B, dtype=bool)  # nothing to step before the first reset
        #: copies with no episode yet (never reset): step() raises until every copy has one
        self._never_reset = np.ones(B, dtype=bool)
        self._all_started = False
        self.delivered = np.full((B, 2), self.vocab_size, dtype=np.int64)
        self.sent = np.full((B, 2), -1, dtype=np.int64)
        self.listen = np.zeros((B, 2), dtype=bool)
        self._seen_cell = self.apos.copy()
        self._seen_val = np.zeros((B, 2), dtype=np.float32)
        self._occ_template = np.where(g.wall, WALL_VAL, EMPTY_VAL).astype(np.float32)
        # occupancy of all copies, flat, plus two constant cells: 0 (score channel before the
        # scatter) and SELF_VAL (crop centre), so that one gather fills the whole grid
        self._occ_flat = np.empty(B * PP + 2, dtype=np.float32)
        self._occ_flat[B * PP :] = (EMPTY_VAL, SELF_VAL)
        self._occ = self._occ_flat[: B * PP].reshape(B, PP)
        self._occ[:] = self._occ_template
        self._block = np.tile(g.wall, (B, 1))
        self._block_flat = self._block.reshape(-1)
        b = np.arange(B, dtype=np.intp)
        self._row_base = (b * PP)[:, None]
        KK = K * K
        i, j = np.divmod(np.arange(KK, dtype=np.intp), K)
        crop = (i - g.h) * g.P + (j - g.h)
        # gather index of element (b, s, c, k) = apos[b, s] * mult + add (static mult, add)
        mult = np.zeros((B, 2, C, KK), dtype=np.intp)
        add = np.full((B, 2, C, KK), B * PP, dtype=np.intp)  # the constant 0 cell
        mult[:, :, 0] = 1
        add[:, :, 0] = (b * PP)[:, None, None] + crop
        centre = g.h * K + g.h
        mult[:, :, 0, centre] = 0
        add[:, :, 0, centre] = B * PP + 1  # the constant SELF_VAL cell
        self._gather_mult = mult.reshape(-1)
        self._gather_add = add.reshape(-1)
        self._obs_base = (b[:, None] * 2 + np.arange(2)[None, :]) * (C * KK)
        # ``position`` is gathered as one int64 per seat viewing two float32
        self._pos64 = np.ascontiguousarray(g.pos_obs).view(np.int64).reshape(-1)
        self._seat = np.arange(2)
        #: private copy of the last observation of all copies (None: stale)
        self._obs_cache = None

    # ------------------------------------------------------------------ seeding / config
    def seed(self, seed: int | None = None, copy_ids=None) -> int:
        """Re-key every copy's generators (copy ``b`` depends only on seed, b, its draws).

        ``copy_ids (B,)``: copy ``m`` is keyed as copy ``copy_ids[m]`` (it then behaves like a
        ``B=1`` game with ``copy_offset=copy_ids[m]``), e.g. to key evaluation episodes by id.
        Returns the resolved integer seed. Takes effect at the next reset.
        """
        self.rng.reseed(seed, copy_ids)
        self.event_rng.reseed(self.rng.seed, copy_ids)
        self.noise_rng.reseed(self.rng.seed, copy_ids)
        return self.rng.seed

    @property
    def base_seed(self) -> int:
        """The resolved integer seed (also when built with ``seed=None``)."""
        return self.rng.seed

    #: accepted by :meth:`configure` in every game besides ``CONFIGURABLE``: ``max_steps`` (the
    #: T_max curriculum of :mod:`sb3_foraging.population.curriculum`)
    TRAINING_CONFIGURABLE = ("max_steps",)

    def configure(self, **kwargs) -> None:
        """Change test-time knobs (``CONFIGURABLE``) between episodes, with validation.

        ``max_steps`` may be changed too (training curricula); it takes effect at once, also in
        the episodes in progress: one already at or past the new T_max ends at its next step as a
        timeout, and the time bonus of a success uses the new T_max.
        """
        allowed = (*self.CONFIGURABLE, *self.TRAINING_CONFIGURABLE)
        for key in kwargs:
            if key not in allowed:
                raise ValueError(
                    f"{key!r} cannot be changed with configure(); "
                    f"configurable: {list(allowed)}"
                )
        kw = dict(self.kwargs)
        kw.update(kwargs)
        kw = self._validate(kw)
        for key in kwargs:
            self.kwargs[key] = kw[key]
            setattr(self, key, kw[key])
        self._update_listen(np.arange(self.num_envs))
        self._obs_cache = None

    # ------------------------------------------------------------------ hooks
    #: uniforms per copy that :meth:`_place` consumes
    _n_draws = 0

    def _place(self, idx: np.ndarray, u: np.ndarray) -> None:
        """Set the initial apos, ipos, scores, seen, goal and spawn of copies ``idx`` from the
        uniforms ``u (len(idx), _n_draws)``."""
        raise NotImplementedError

    def _rules(self, a, act, rewards, outcome, picked) -> None:
        """Apply the game's pick-up rules in place (after the moves)."""
        raise NotImplementedError

    def _can_act(self, act: np.ndarray) -> np.ndarray:
        """(B,) copies whose moves and pick-ups count this step (TemporalG freezes some)."""
        return act

    # ------------------------------------------------------------------ reset
    def reset(self, mask: np.ndarray | None = None) -> dict:
        """Start new episodes in all copies, or where ``mask`` (B,) is True; obs of all copies."""
        if mask is None:
            idx = np.arange(self.num_envs)
        else:
            mask = np.asarray(mask)
            if mask.shape != (self.num_envs,) or mask.dtype != bool:
                raise ValueError(f"mask must be a bool array of shape ({self.num_envs},)")
            idx = np.flatnonzero(mask)
        if len(idx):
            self._reset_idx(idx)
        cache = self._obs_cache
        if cache is None or 4 * len(idx) > self.num_envs:
            return self.observe()
        if len(idx):  # patch only the rows of the reset copies
            for key, value in self._observe(idx).items():
                cache[key][idx] = value
        return {key: value.copy() for key, value in cache.items()}

    def _reset_idx(self, idx: np.ndarray) -> None:
        # one block of layout draws per reset: a fixed count per copy, whatever happened before
        u = self.rng.random(idx, 1 + self._n_draws)
        self._place(idx, u[:, 1:])
        # the sender is drawn also when unused, so that both directions share layouts
        self.sender[idx] = (u[:, 0] < 0.5) if self.direction == "one_way" else -1
        self.start[idx] = self.apos[idx]
        self._never_reset[idx] = False
        self.alive[idx] = True
        self.collected_by[idx] = -1
        self.t[idx] = 0
        self.done[idx] = False
        self.delivered[idx] = self.vocab_size
        self.sent[idx] = -1
        self.visible[idx] = self.spawn[idx] <= 1
        self._rebuild_grids(idx)
        self._update_listen(idx)
        self._refresh_seen(idx)

    def _rebuild_grids(self, idx: np.ndarray) -> None:
        self._occ[idx] = self._occ_template
        self._block[idx] = self.geom.wall
        flat = self._row_base[idx] + self.ipos[idx]
        self._block_flat[flat[self.alive[idx]]] = True
        self._occ_flat[flat[self.visible[idx]]] = ITEM_VAL

    def _update_listen(self, idx: np.ndarray) -> None:
        """Which seat can receive anything this episode (talk and one-way direction)."""
        if not self.talk:
            self.listen[idx] = False
        elif self.direction == "one_way":
            # seat s listens iff its partner (1 - s) is the sender
            self.listen[idx] = self.sender[idx, None] == (1 - self._seat)[None, :]
        else:
            self.listen[idx] = True

    # ------------------------------------------------------------------ observation
    def observe(self) -> dict:
        """Observations of all copies for the current state (what reset/step return)."""
        self._obs_cache = self._observe(None)
        return {key: value.copy() for key, value in self._obs_cache.items()}

    def _observe(self, idx: np.ndarray | None) -> dict:
        """Observations of copies ``idx`` (None: all), freshly allocated."""
        K, C = self.view_size, self.n_channels
        per_copy = 2 * C * K * K
        if idx is None:
            n_rows, apos, delivered = self.num_envs, self.apos, self.delivered
            add, seen_cell, seen_val = self._gather_add, self._seen_cell, self._seen_val
        else:
            n_rows, apos, delivered = len(idx), self.apos[idx], self.delivered[idx]
            add = self._gather_add.reshape(self.num_envs, per_copy)[idx].reshape(-1)
            seen_cell, seen_val = self._seen_cell[idx], self._seen_val[idx]
        n = n_rows * per_copy
        # one spare element at the end takes the writes of masked-out scatters
        buf = np.empty(n + 1, dtype=np.float32)
        index = np.repeat(apos.reshape(-1), per_copy // 2)
        index *= self._gather_mult[:n]
        index += add
        np.take(self._occ_flat, index, out=buf[:n], mode="clip")
        obs_base = self._obs_base[:n_rows]
        if self._score_obs:
            rel = self.geom.rel(apos, seen_cell)
            buf[np.where(rel >= 0, obs_base + K * K + rel, n)] = seen_val
        if self.partner_visible:
            rel = self.geom.rel(apos, apos[:, ::-1])
            buf[np.where(rel >= 0, obs_base + rel, n)] = PARTNER_VAL
        obs = {
            "grid": buf[:n].reshape(n_rows, 2, C, K, K),
            "position": self._pos64[apos].view(np.float32).reshape(n_rows, 2, 2),
            "message": delivered.copy(),
        }
        if self.own_message:
            sent = self.sent if idx is None else self.sent[idx]
            obs["own_message"] = np.where(sent < 0, self.vocab_size, sent)
        if self.critic_scores:
            obs["critic_scores"] = np.stack([seen_val, seen_val[:, ::-1]], axis=2).astype(np.float32)
        return obs

    def _refresh_seen(self, idx: np.ndarray) -> None:
        """Cache the cell and score/255 of the item each seat sees (0 when none or hidden)."""
        seen = self.seen[idx]
        flat = idx[:, None] * self.n_items + np.maximum(seen, 0)
        self._seen_cell[idx] = self.ipos.reshape(-1)[flat]
        shown = (seen >= 0) & self.visible.reshape(-1)[flat]
        self._seen_val[idx] = np.where(shown, self.scores.reshape(-1)[flat] / 255.0, 0.0)

    # ------------------------------------------------------------------ step
    def _check_actions(self, actions) -> np.ndarray:
        actions = np.asarray(actions)
        if actions.shape != (self.num_envs, 2, 2):
            raise ValueError(
                f"actions must have shape ({self.num_envs}, 2, 2), got {actions.shape}"
            )
        if actions.dtype.kind not in "iub":
            raise ValueError(f"actions must be integers, got dtype {actions.dtype}")
        actions = actions.astype(np.intp, copy=False)
        if ((actions < 0) | (actions >= self._action_high)).any():
            raise ValueError(
                f"actions out of range: env action in [0, {self.n_actions}), "
                f"token in [0, {self.vocab_size})"
            )
        return actions

    def step(self, actions) -> tuple:
        """Step all copies with ``actions (B, 2, 2)``; returns (obs, rewards, terminated, info)."""
        if not self._all_started:
            self._check_started()
        actions = self._check_actions(actions)
        # (2, B, 2) copy: contiguous env actions and tokens make every later op cheaper
        a, tok = actions.transpose(2, 0, 1).copy()
        B = self.num_envs
        act = ~self.done
        self.t += act
        rewards = np.zeros((B, 2), dtype=np.float32)
        outcome = np.zeros(B, dtype=np.int8)
        picked = np.full((B, 2), -1, dtype=np.int64)
        bumps = self._move(a, act)
        self._rules(a, act, rewards, outcome, picked)
        timeout = act & (outcome == OUTCOME_NONE) & (self.t >= self.max_steps)
        if timeout.any():
            outcome[timeout] = OUTCOME_TIMEOUT
            rewards[timeout] += self.timeout_reward
        terminated = outcome != OUTCOME_NONE
        self.done |= terminated
        self._deliver(tok, act)
        if self._has_spawn:
            self._spawn_items()
        info = {
            "success": outcome == OUTCOME_SUCCESS,
            "outcome": outcome,
            "bumps": bumps.astype(np.int64),
            "t": self.t.copy(),
            "delivered": self.delivered.copy(),
            "picked": picked,
        }
        return self.observe(), rewards, terminated, info

    def _check_started(self) -> None:
        never = np.flatnonzero(self._never_reset)
        if len(never):
            which = "any copy" if len(never) == self.num_envs else f"copies {never[:8].tolist()}"
            raise RuntimeError(f"step() called before the first reset() of {which}: call reset() first")
        self._all_started = True

    def _move(self, a: np.ndarray, act: np.ndarray) -> np.ndarray:
        """Simultaneous moves (module docstring); returns the (B, 2) bool bumps."""
        mv = (a < PICK_UP) & self._can_act(act)[:, None]
        target = self.apos + self.geom.delta[a] * mv
        blocked = self._block_flat[self._row_base + target]
        hit = mv & (target == self.apos[:, ::-1])
        same = mv[:, 0] & mv[:, 1] & (target[:, 0] == target[:, 1]) & ~blocked[:, 0]
        bump = hit | same[:, None]
        np.copyto(self.apos, target, where=mv & ~blocked & ~bump)
        return bump

    def _in_range(self) -> np.ndarray | None:
        """(B,) bool: copies whose agents can hear each other after this step's move (None: all)."""
        comm_range = getattr(self, "comm_range", None)
        if comm_range is None:
            return None
        return self.geom.cheb(self.apos[:, 0], self.apos[:, 1]) <= comm_range

    def _deliver(self, tok: np.ndarray, act: np.ndarray) -> None:
        """Deliver the tokens sent this step (read at the next step)."""
        ok = self.listen & act[:, None]
        in_range = self._in_range()
        if in_range is not None:
            ok &= in_range[:, None]
        if self.message_ablation == "silence":
            ok = np.zeros_like(ok)
        if self.message_ablation == "zero":
            recv = np.zeros_like(tok)
        elif self.message_ablation == "noise":
            recv = np.zeros_like(tok)
            idx = np.flatnonzero(act)
            recv[idx] = self.noise_rng.integers(idx, self.vocab_size, 2)
        else:
            recv = tok[:, ::-1]
        new = np.where(ok, recv, self.vocab_size)
        if act.all():
            self.delivered[...] = new
            self.sent[...] = tok
        else:
            np.copyto(self.delivered, new, where=act[:, None])
            np.copyto(self.sent, tok, where=act[:, None])

    def _spawn_items(self) -> None:
        """Make items visible from the observation of step ``spawn_time`` on."""
        new = self.alive & ~self.visible & (self.spawn <= self.t[:, None] + 1)
        if new.any():
            self.visible |= new
            self._occ_flat[(self._row_base + self.ipos)[new]] = ITEM_VAL
            if self._score_obs:
                self._refresh_seen(np.flatnonzero(new.any(1)))

    # ------------------------------------------------------------------ rule helpers
    def _success_reward(self, t: np.ndarray) -> np.ndarray:
        if self.time_bonus:
            return 1.0 + (self.max_steps - t) / self.max_steps
        return np.ones(len(t))

    def _choose(self, idx: np.ndarray, q: np.ndarray) -> np.ndarray:
        """Per row of ``q`` (n, N) bool: the single True column, a uniformly random one of
        several (drawing only for those copies), or -1 when none."""
        count = q.sum(1)
        res = np.where(count > 0, np.argmax(q, 1), -1)
        multi = np.flatnonzero(count > 1)
        if len(multi):
            k = self.event_rng.integers(idx[multi], count[multi, None], 1)[:, 0]
            res[multi] = np.argmax(np.cumsum(q[multi], 1) > k[:, None], 1)
        return res

    def _joint_pick(self, a: np.ndarray, act: np.ndarray):
        """Cooperative pick-up test: both seats pick_up on the same step and both are within
        Chebyshev 1 of the same alive visible item. Returns (idx, item) of the copies that
        collect one (an item chosen at random when several qualify)."""
        both = (a[:, 0] == PICK_UP) & (a[:, 1] == PICK_UP) & self._can_act(act)
        idx = np.flatnonzero(both)
        if not len(idx):
            return idx, idx
        near = self.geom.cheb(self.apos[idx][:, :, None], self.ipos[idx][:, None, :]) <= 1
        q = near[:, 0] & near[:, 1] & self.visible[idx]
        item = self._choose(idx, q)
        hit = item >= 0
        return idx[hit], item[hit]

    def _collect(self, idx: np.ndarray, item: np.ndarray, by) -> None:
        """Remove item ``item[i]`` of copy ``idx[i]`` (collected by seat ``by``, 2 = both)."""
        self.alive[idx, item] = False
        self.visible[idx, item] = False
        self.collected_by[idx, item] = by
        flat = idx * self.geom.PP + self.ipos[idx, item]
        self._block_flat[flat] = False
        self._occ_flat[flat] = EMPTY_VAL
        if self._score_obs:
            self._refresh_seen(idx)

    def _end(self, idx, good, t_idx, rewards, outcome, bad_code) -> None:
        """Shared success/failure bookkeeping for the cooperative games."""
        outcome[idx] = np.where(good, OUTCOME_SUCCESS, bad_code)
        rewards[idx] += np.where(good, self._success_reward(t_idx), -1.0)[:, None]

    # ------------------------------------------------------------------ rendering
    def render(self, mode: str = "ansi", index: int = 0):
        """``"ansi"`` -> str, ``"rgb_array"`` -> (H, W, 3) uint8 image of copy ``index``."""
        from sb3_foraging.games.render import render_ansi, render_rgb

        if mode == "ansi":
            return render_ansi(self, index)
        if mode == "rgb_array":
            return render_rgb(self, index)
        raise ValueError(f"mode must be 'ansi' or 'rgb_array', got {mode!r}")

    def __repr__(self) -> str:
        args = ", ".join(f"{k}={v!r}" for k, v in self.kwargs.items())
        return f"{type(self).__name__}(num_envs={self.num_envs}, {args})"
