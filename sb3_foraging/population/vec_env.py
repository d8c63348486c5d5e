"""``PartnerVecEnv``: an SB3 ``VecEnv`` of one learner seat against frozen population partners.

One batched game core steps all ``num_envs`` copies at once. In each copy the learner holds one
seat (drawn uniformly per episode) and a frozen partner holds the other; which population member
the partner is comes from ``partner_ids`` (set by :class:`PopulationSamplingCallback` at every
episode start). Per step:

1. one :meth:`PolicyBank.act` call over the partner seats of all copies: one forward per distinct
   partner id, never one call per copy; partner LSTM states live here, one per copy, and restart
   at every episode start (and when a copy's partner is reassigned);
2. learner and partner actions are scattered into the joint ``(B, 2, 2)`` array with NumPy;
3. ``game.step``; the learner seat's observations and rewards are returned, so the learner's
   rollout buffer only ever holds its own seat's transitions;
4. with :meth:`record_partner_experience` on, the partner seat's transitions go to a
   :class:`~sb3_foraging.population.experience.PartnerExperienceRecorder` (see there: they are
   on-policy data for the partner's owner), with the partner's next observations and LSTM state
   (a fragment cut when its owner gathers it bootstraps from them);
5. finished copies get ``terminal_observation`` (learner seat), ``TimeLimit.truncated=False`` (T_max
   is a rule of the game: a terminal failure, nothing to bootstrap), ``is_success`` (SB3's success
   rate), ``success``, ``outcome``, ``bumps`` (episode total, both seats), ``episode_steps``,
   ``partner_id`` and ``seat``; then ``game.reset(mask)`` and a new seat.

``get_attr`` / ``set_attr`` / ``env_method`` act on one lightweight view object per copy
(:class:`CopyView`), so the list-returning VecEnv contract holds.
"""

from __future__ import annotations

import time
import warnings
from typing import Any, Iterable, Optional, Sequence

import gymnasium as gym
import numpy as np
from stable_baselines3.common.vec_env.base_vec_env import VecEnv, VecEnvIndices, tile_images

from sb3_foraging.envs.registration import game_name
from sb3_foraging.games import OUTCOMES

__all__ = ["PartnerVecEnv", "CopyView", "MONITOR_KEYWORDS"]

#: Per-episode info keys worth writing to ``VecMonitor`` CSVs (``info_keywords``).
MONITOR_KEYWORDS = ("is_success", "outcome", "bumps", "partner_id", "seat")



def _outcome_names(game: Any) -> tuple:
    return tuple(getattr(game, "OUTCOMES", OUTCOMES))


class CopyView:
    """What ``get_attr`` / ``set_attr`` / ``env_method`` see as environment ``index``.

    ``seat`` and ``partner_id`` are that copy's entries of the vector env's arrays;
    ``render()`` and ``semantics()`` address that copy of the game; other attributes are looked
    up on the vector env, then the game (``vocab_size``, ``max_steps``, ``kwargs``, ...). Values
    set with ``set_attr`` on other names are stored on the view itself.
    """

    def __init__(self, vec_env: "PartnerVecEnv", index: int) -> None:
        object.__setattr__(self, "_vec", vec_env)
        object.__setattr__(self, "_index", int(index))

    @property
    def seat(self) -> int:
        return int(self._vec.seats[self._index])

    @property
    def partner_id(self) -> int:
        return int(self._vec.partner_ids[self._index])

    @partner_id.setter
    def partner_id(self, value: int) -> None:
        self._vec.assign_partners([self._index], [value])

    @property
    def render_mode(self) -> Optional[str]:
        return self._vec.render_mode

    def render(self) -> Any:
        """This copy's frame in the vector env's render mode (``ansi`` when none is set)."""
        return self._vec.game.render(self._vec.render_mode or "ansi", self._index)

    def semantics(self) -> dict:
        """This copy's row of ``game.semantics()``."""
        return {key: np.array(np.asarray(value)[self._index]) for key, value in self._vec.game.semantics().items()}

    def __setattr__(self, name: str, value: Any) -> None:
        if name in ("seat", "render_mode"):
            raise AttributeError(f"{name!r} is managed by the vector env and cannot be set per copy")
        object.__setattr__(self, name, value)

    def __getattr__(self, name: str) -> Any:
        if name.startswith("_"):
            raise AttributeError(name)
        for owner in (self._vec, self._vec.game):
            if hasattr(owner, name):
                return getattr(owner, name)
        raise AttributeError(f"environment copy {self._index} has no attribute {name!r}")


class PartnerVecEnv(VecEnv):
    """Learner seat vs frozen partners over one batched Foraging game (see module docstring).

    :param game: a game name (``"ScoreG"``), an env id (``"ScoreG-v0"``) or a built game core.
    :param num_envs: number of copies (must match a built core; default 1 for a name).
    :param bank: the :class:`~sb3_foraging.agents.PolicyBank` partners act through; may be set
        later with :meth:`set_bank` (models are built on the env before the bank exists).
    :param seed: seeds the game core and the seat generator (``None``: fresh entropy).
    :param render_mode: ``None``, ``"ansi"`` or ``"rgb_array"``.
    :param learner_id: the population id of the learner (only recorded, e.g. in infos/views).
    :param partner_deterministic: partners take their argmax actions instead of sampling.
    :param game_kwargs: keyword arguments of the game core (with a name).
    """

    def __init__(
        self,
        game: Any = "ScoreG",
        num_envs: Optional[int] = None,
        bank: Any = None,
        seed: Optional[int] = None,
        render_mode: Optional[str] = None,
        learner_id: Optional[int] = None,
        partner_deterministic: bool = False,
        **game_kwargs: Any,
    ) -> None:
        if isinstance(game, str):
            from sb3_foraging.games import make_game

            self.game_name = game_name(game, game_names=True)
            n = 1 if num_envs is None else num_envs
            if isinstance(n, bool) or not isinstance(n, (int, np.integer)) or n < 1:
                raise ValueError(f"num_envs={num_envs!r} must be an integer >= 1")
            self.game = make_game(self.game_name, num_envs=int(n), seed=seed, **game_kwargs)
        else:
            if game_kwargs:
                raise ValueError(f"game kwargs {sorted(game_kwargs)} given with an already built game core")
            if num_envs is not None and num_envs != game.num_envs:
                raise ValueError(f"num_envs={num_envs!r} does not match the game core's num_envs={game.num_envs}")
            self.game = game
            self.game_name = getattr(game, "name", type(game).__name__)
            if seed is not None:
                self.game.seed(seed)
        if render_mode not in (None, "ansi", "rgb_array"):
            raise ValueError(f"render_mode={render_mode!r} is not one of None, 'ansi', 'rgb_array'")
        n = int(self.game.num_envs)
        self.render_mode = render_mode
        self.learner_id = learner_id
        self.partner_deterministic = bool(partner_deterministic)
        self.outcome_names = _outcome_names(self.game)
        self.seats = np.zeros(n, dtype=np.int64)
        self.partner_ids = np.full(n, -1, dtype=np.int64)
        self._arange = np.arange(n)
        self._partner_starts = np.ones(n, dtype=bool)
        self._episode_bumps = np.zeros(n, dtype=np.int64)
        self._obs: Optional[dict] = None
        #: the partner seat's observations of ``_obs`` when recording (computed once per step)
        self._partner_obs: Optional[dict] = None
        self._actions: Optional[np.ndarray] = None
        self._seat_rng = np.random.default_rng(self._seat_seed(seed))
        self._views = [CopyView(self, i) for i in range(n)]
        self.bank = None
        self._partner_state = None
        #: records the partner seat's transitions when set (see record_partner_experience)
        self.partner_recorder = None
        #: cumulative seconds in partner inference (``bank.act``) and in ``game.step``/``reset``
        self.partner_time = 0.0
        self.game_time = 0.0
        self.partner_calls = 0
        from sb3_foraging.envs.registration import ENV_IDS

        env_id = next((i for i, name in ENV_IDS.items() if name == self.game_name), None)
        self.spec = gym.spec(env_id) if env_id is not None and env_id in gym.registry else None
        super().__init__(n, self.game.observation_space, self.game.action_space)
        if bank is not None:
            self.set_bank(bank)

    # ------------------------------------------------------------------ partners
    @staticmethod
    def _seat_seed(seed: Optional[int]) -> Optional[np.random.SeedSequence]:
        return None if seed is None else np.random.SeedSequence([int(seed) & 0xFFFFFFFF, 0x5EA7])

    def set_bank(self, bank: Any) -> None:
        """Use ``bank`` for partner inference (partner LSTM states restart)."""
        self.bank = bank
        self._partner_state = bank.initial_state(self.num_envs)
        self._partner_starts[:] = True

    def record_partner_experience(self) -> Any:
        """Start recording the partner seat's transitions; returns the recorder.

        Only sampled partner actions are on-policy for their owners, so deterministic partners
        cannot be recorded.
        """
        from sb3_foraging.population.experience import PartnerExperienceRecorder

        if self.partner_deterministic:
            raise ValueError("partner experience needs sampled partner actions: this env has partner_deterministic=True")
        if self.partner_recorder is None:
            self.partner_recorder = PartnerExperienceRecorder(self.num_envs)
        return self.partner_recorder

    def assign_partners(self, env_indices: Iterable[int], ids: Iterable[int]) -> None:
        """Set the partner of copies ``env_indices`` to population ids ``ids``.

        Meant for episode starts (the callback does that); a partner reassigned mid-episode starts
        from a fresh LSTM state.
        """
        idx = np.asarray(env_indices, dtype=np.int64).reshape(-1)
        ids = np.asarray(ids, dtype=np.int64).reshape(-1)
        if idx.shape != ids.shape:
            raise ValueError(f"env_indices has {idx.size} entries but ids has {ids.size}")
        if idx.size and (idx.min() < 0 or idx.max() >= self.num_envs):
            raise ValueError(f"env_indices must lie in [0, {self.num_envs}), got {idx.tolist()}")
        n_policies = getattr(self.bank, "n_policies", None)
        if ids.size and (ids.min() < 0 or (n_policies is not None and ids.max() >= n_policies)):
            raise ValueError(f"partner ids must lie in [0, {n_policies}), got {ids.tolist()}")
        changed = idx[self.partner_ids[idx] != ids]
        self.partner_ids[idx] = ids
        self._partner_starts[changed] = True

    # ------------------------------------------------------------------ VecEnv API
    def _learner_obs(self, obs: dict) -> dict:
        seats = self.seats
        return {key: value[self._arange, seats] for key, value in obs.items()}

    def reset(self):
        """Reset every copy, draw every seat; ``reset_infos`` hold each copy's seat and partner."""
        start = time.perf_counter()
        self._obs = self.game.reset()
        self._partner_obs = None
        self.game_time += time.perf_counter() - start
        self.seats[:] = self._seat_rng.integers(2, size=self.num_envs)
        self._partner_starts[:] = True
        self._episode_bumps[:] = 0
        self.reset_infos = [{"seat": int(s), "partner_id": int(p)} for s, p in zip(self.seats, self.partner_ids)]
        self._reset_seeds()
        self._reset_options()
        return self._learner_obs(self._obs)

    def step_async(self, actions: np.ndarray) -> None:
        self._actions = actions

    def step_wait(self):
        if self._obs is None:
            raise RuntimeError("step() before reset(): call reset() first")
        if self.bank is None:
            raise RuntimeError("PartnerVecEnv has no PolicyBank: call set_bank(bank) before stepping")
        if (self.partner_ids < 0).any():
            missing = np.flatnonzero(self.partner_ids < 0)
            raise RuntimeError(
                f"no partner assigned to envs {missing[:10].tolist()}...: train with a "
                "PopulationSamplingCallback or call assign_partners()"
            )
        ar, seats = self._arange, self.seats
        partner_seats = 1 - seats
        learner_actions = np.asarray(self._actions).reshape(self.num_envs, 2).astype(np.int64, copy=False)

        start = time.perf_counter()
        recorder = self.partner_recorder
        partner_obs = self._partner_obs
        if partner_obs is None or recorder is None:
            partner_obs = {key: value[ar, partner_seats] for key, value in self._obs.items()}
        if recorder is not None:
            state_in, starts_in, ids_in = self._partner_state, self._partner_starts.copy(), self.partner_ids.copy()
            versions = self.bank.versions.copy()
            partner_actions, self._partner_state, log_probs, values = self.bank.act(
                partner_obs, self.partner_ids, self._partner_state, self._partner_starts, return_extras=True,
            )
        else:
            partner_actions, self._partner_state = self.bank.act(
                partner_obs, self.partner_ids, self._partner_state, self._partner_starts,
                deterministic=self.partner_deterministic,
            )
        self.partner_calls += 1
        self._partner_starts[:] = False
        mid = time.perf_counter()
        self.partner_time += mid - start

        joint = np.empty((self.num_envs, 2, 2), dtype=np.int64)
        joint[ar, seats] = learner_actions
        joint[ar, partner_seats] = partner_actions
        obs, rewards, terminated, info = self.game.step(joint)
        self._episode_bumps += np.asarray(info["bumps"]).sum(axis=1)
        learner_obs = self._learner_obs(obs)
        learner_rewards = np.asarray(rewards)[ar, seats].astype(np.float32)
        dones = np.asarray(terminated, dtype=bool).copy()
        partner_rewards = np.asarray(rewards)[ar, partner_seats]
        infos: list[dict] = [{} for _ in range(self.num_envs)]
        if dones.any():
            done_idx = np.flatnonzero(dones)
            success = np.asarray(info["success"])
            outcome = np.asarray(info["outcome"])
            steps = np.asarray(info["t"])
            for b in done_idx:
                infos[b] = {
                    "terminal_observation": {key: value[b] for key, value in learner_obs.items()},
                    "TimeLimit.truncated": False,
                    "is_success": bool(success[b]),
                    "success": bool(success[b]),
                    "outcome": self.outcome_names[int(outcome[b])],
                    "bumps": int(self._episode_bumps[b]),
                    "episode_steps": int(steps[b]),
                    "partner_id": int(self.partner_ids[b]),
                    "seat": int(seats[b]),
                }
            obs = self.game.reset(dones)
            self.seats[done_idx] = self._seat_rng.integers(2, size=done_idx.size)
            self._partner_starts[done_idx] = True
            self._episode_bumps[done_idx] = 0
            learner_obs = self._learner_obs(obs)
        self._obs = obs
        if recorder is not None:
            # the next step's partner observations (after resets and new seats), also the cut's
            self._partner_obs = {key: value[ar, 1 - self.seats] for key, value in obs.items()}
            recorder.record(partner_obs, partner_actions, log_probs, values, state_in, starts_in, ids_in, versions,
                            partner_rewards, dones, next_obs=self._partner_obs, next_state=self._partner_state)
        self.game_time += time.perf_counter() - mid
        return learner_obs, learner_rewards, dones, infos

    def seed(self, seed: Optional[int] = None) -> Sequence[Optional[int]]:
        """Re-key the game core (copy ``b`` draws from ``(seed, b)``) and the seat generator."""
        if seed is None:
            seed = int(np.random.randint(0, np.iinfo(np.uint32).max, dtype=np.uint32))
        self.game.seed(int(seed))
        self._seat_rng = np.random.default_rng(self._seat_seed(seed))
        return [int(seed)] * self.num_envs

    def close(self) -> None:
        """Nothing to release (idempotent)."""
        self._obs = None
        self._partner_obs = None

    def get_images(self) -> Sequence[Optional[np.ndarray]]:
        return [self.game.render("rgb_array", i) for i in range(self.num_envs)]

    def render(self, mode: Optional[str] = None) -> Any:
        """``rgb_array``: all copies tiled; ``ansi``: copy 0 as text, with the learner's seat."""
        mode = mode or self.render_mode
        if mode is None:
            warnings.warn("render() called without a render mode: pass render_mode='ansi' or 'rgb_array'")
            return None
        if mode == "rgb_array":
            return tile_images(self.get_images())
        if mode == "ansi":
            return f"learner: seat {int(self.seats[0])}, partner {int(self.partner_ids[0])}\n" + str(
                self.game.render("ansi", 0)
            )
        raise ValueError(f"render mode={mode!r} is not 'ansi' or 'rgb_array'")

    def get_attr(self, attr_name: str, indices: VecEnvIndices = None) -> list[Any]:
        return [getattr(self._views[i], attr_name) for i in self._get_indices(indices)]

    def set_attr(self, attr_name: str, value: Any, indices: VecEnvIndices = None) -> None:
        for i in self._get_indices(indices):
            setattr(self._views[i], attr_name, value)

    def env_method(self, method_name: str, *method_args, indices: VecEnvIndices = None, **method_kwargs) -> list[Any]:
        return [getattr(self._views[i], method_name)(*method_args, **method_kwargs) for i in self._get_indices(indices)]

    def env_is_wrapped(self, wrapper_class: type, indices: VecEnvIndices = None) -> list[bool]:
        """No gym wrappers exist around the copies."""
        return [False for _ in self._get_indices(indices)]

    def __repr__(self) -> str:
        return f"PartnerVecEnv(game={self.game_name!r}, num_envs={self.num_envs}, learner_id={self.learner_id})"
