"""Single-agent Gymnasium view of one seat of a two-agent Foraging Game.

The learner plays one seat of a ``B = 1`` game; the other seat is played by a pluggable partner
(a callable, an SB3 model, or a seeded uniformly random policy). The learner's seat is drawn at
random every episode, so that a policy trained on this view sees both roles. This is the
convenience / single-copy view (checkers, debugging, ``enjoy``); training runs on the batched
``PartnerVecEnv`` instead.
"""

from __future__ import annotations

from typing import Any, Callable, Optional, Union

import gymnasium as gym
import numpy as np

__all__ = ["ForagingSeatEnv", "RENDER_MODES", "as_action", "copy_semantics", "make_core", "seat_observation"]

#: Render modes every view supports (drawn by the game core's ``render(mode, index)``).
RENDER_MODES = ["ansi", "rgb_array"]

#: A partner is ``partner(obs) -> action``, an object with SB3's ``predict``, or ``None`` (random).
Partner = Union[None, Callable[[dict], Any], Any]


def make_core(game: str, **game_kwargs):
    """Build a ``B = 1`` game, with a ``ValueError`` listing the valid names for an unknown one.

    The games package is imported here, not at module level, so that ``import sb3_foraging``
    (which registers the ids) stays light and independent of the core.
    """
    from sb3_foraging.games import GAMES, make_game

    if not isinstance(game, str) or game not in GAMES:
        raise ValueError(f"unknown game={game!r}; valid games: {sorted(GAMES)}")
    if "num_envs" in game_kwargs:
        raise ValueError(
            f"num_envs={game_kwargs['num_envs']!r} is not accepted: this view steps one copy "
            "(use the batched game core or PartnerVecEnv for more)"
        )
    return make_game(game, num_envs=1, seed=game_kwargs.pop("seed", None), **game_kwargs)


#: observation keys that are one Discrete token (the others are float32 Boxes)
TOKEN_KEYS = ("message", "own_message")


def seat_observation(batch_obs: dict, seat: int, index: int = 0) -> dict:
    """One seat's observation of copy ``index`` as fresh arrays (the core may reuse buffers).

    Every key of the core's observation is kept, so the optional inputs (``own_message``,
    ``critic_scores``) reach single-seat and PettingZoo users as they reach the trainer.
    """
    return {key: np.int64(value[index, seat]) if key in TOKEN_KEYS else np.array(value[index, seat], dtype=np.float32)
            for key, value in batch_obs.items()}


def copy_semantics(semantics: dict, index: int = 0) -> dict:
    """Copy ``index`` of the batched semantics: 0-d entries as Python scalars, others as arrays."""
    out = {}
    for key, value in semantics.items():
        row = np.asarray(value)[index]
        out[key] = row.item() if row.ndim == 0 else np.array(row)
    return out


def as_action(action: Any, nvec: np.ndarray, what: str) -> np.ndarray:
    """``action`` as an int64 ``(2,)`` array inside ``MultiDiscrete(nvec)``, else ``ValueError``."""
    arr = np.asarray(action)
    integral = np.issubdtype(arr.dtype, np.integer) or (
        np.issubdtype(arr.dtype, np.floating) and np.all(np.isfinite(arr)) and np.all(arr == np.round(arr))
    )
    if arr.size != 2 or not integral:
        raise ValueError(f"{what}={action!r} must be 2 integers (env action, token)")
    arr = arr.reshape(2).astype(np.int64)
    if np.any(arr < 0) or np.any(arr >= nvec):
        raise ValueError(f"{what}={action!r} is outside MultiDiscrete({np.asarray(nvec).tolist()})")
    return arr


def outcome_name(code: int) -> str:
    """Name of an outcome code, from the core's ``OUTCOMES`` tuple."""
    from sb3_foraging.games import OUTCOMES

    return OUTCOMES[code]


class ForagingSeatEnv(gym.Env):
    """One seat of a Foraging Game; the other seat is played by ``partner``.

    :param game: ``"ScoreG"``, ``"TemporalG"``, ``"IndividualG"`` or ``"ScoreRG"``.
    :param partner: ``partner(obs) -> action`` (obs: the partner seat's observation dict), an
        object with SB3's ``predict(obs, state, episode_start, deterministic)`` (recurrent state is
        kept per episode and reset at episode start), or ``None`` for a uniformly random partner
        drawn from the env's seeded ``np_random``.
    :param render_mode: ``None``, ``"ansi"`` or ``"rgb_array"``.
    :param partner_deterministic: ``deterministic`` flag passed to a ``predict`` partner.
    :param game_kwargs: passed to the game core (``vocab_size``, ``partner_visible``, ...);
        ``seed`` seeds the core at construction.

    ``reset(options={"seat": s})`` pins the learner seat for one episode (evaluation of both
    seats on the same initial states); the seat draw is still made, so the random streams do not
    shift. ``step`` info: ``seat``, ``t``, ``success``, ``outcome`` (name), ``outcome_code``,
    ``bumps`` (this step, both seats, in seat order), ``partner_action``, ``partner_reward`` and
    ``semantics`` (this copy's :meth:`ForagingGame.semantics`); ``reset`` info: ``seat``, ``t``,
    ``semantics``. Stepping a finished episode raises ``RuntimeError`` (no auto-reset).
    """

    metadata = {"render_modes": list(RENDER_MODES), "render_fps": 4}

    def __init__(
        self,
        game: str = "ScoreG",
        partner: Partner = None,
        render_mode: Optional[str] = None,
        partner_deterministic: bool = False,
        **game_kwargs: Any,
    ) -> None:
        super().__init__()
        if render_mode is not None and render_mode not in RENDER_MODES:
            raise ValueError(f"render_mode={render_mode!r} is not one of {RENDER_MODES} or None")
        self.game_name = game
        self.game = make_core(game, **game_kwargs)
        self.render_mode = render_mode
        self.observation_space = self.game.observation_space
        self.action_space = self.game.action_space
        self._nvec = np.asarray(self.action_space.nvec, dtype=np.int64)
        self.seat = 0
        self._batch_obs: Optional[dict] = None
        self._needs_reset = True
        self._partner_state = None
        self._partner_episode_start = np.ones((1,), dtype=bool)
        self.set_partner(partner, deterministic=partner_deterministic)

    # ----------------------------------------------------------------------------- partner
    def set_partner(self, partner: Partner, deterministic: Optional[bool] = None) -> None:
        """Swap the partner (takes effect at the next step; recurrent state restarts)."""
        if partner is not None and not (hasattr(partner, "predict") or callable(partner)):
            raise ValueError(
                f"partner={partner!r} is neither callable nor has a predict() method nor is None"
            )
        saved = getattr(partner, "observation_space", None), getattr(partner, "action_space", None)
        if saved[0] is not None and saved[1] is not None:  # an SB3 model: trained on this game's spaces?
            from sb3_foraging.envs.compat import space_mismatch

            reason = space_mismatch(saved[0], saved[1], self.observation_space, self.action_space)
            if reason is not None:
                raise ValueError(f"partner: {reason}")
        self.partner = partner
        if deterministic is not None:
            self.partner_deterministic = bool(deterministic)
        self._partner_state = None
        self._partner_episode_start = np.ones((1,), dtype=bool)

    def _partner_act(self, obs: dict) -> np.ndarray:
        """The partner's action ``(2,)`` for its observation ``obs``."""
        if self.partner is None:
            action = self.np_random.integers(self._nvec)
        elif hasattr(self.partner, "predict"):
            action, self._partner_state = self.partner.predict(
                obs,
                state=self._partner_state,
                episode_start=self._partner_episode_start,
                deterministic=self.partner_deterministic,
            )
            self._partner_episode_start = np.zeros((1,), dtype=bool)
        else:
            action = self.partner(obs)
        return as_action(action, self._nvec, "partner action")

    # ----------------------------------------------------------------------------- API
    def reset(self, *, seed: Optional[int] = None, options: Optional[dict] = None):
        """Start an episode: re-seed the core if ``seed`` is given, draw the learner seat."""
        super().reset(seed=seed)
        if seed is not None:
            self.game.seed(seed)
        drawn = int(self.np_random.integers(2))
        seat = (options or {}).get("seat")
        if seat is None:
            seat = drawn
        elif seat not in (0, 1):
            raise ValueError(f"options['seat']={seat!r} must be 0, 1 or None")
        self.seat = int(seat)
        self._batch_obs = self.game.reset()
        self._needs_reset = False
        self._partner_state = None
        self._partner_episode_start = np.ones((1,), dtype=bool)
        info = {"seat": self.seat, "t": 0, "semantics": copy_semantics(self.game.semantics())}
        return seat_observation(self._batch_obs, self.seat), info

    def step(self, action):
        """Both seats act at once; returns the learner seat's transition (never truncated)."""
        if self._needs_reset:
            raise RuntimeError("step() called on a finished or never-reset episode: call reset()")
        learner = as_action(action, self._nvec, "action")
        partner_seat = 1 - self.seat
        partner = self._partner_act(seat_observation(self._batch_obs, partner_seat))
        actions = np.empty((1, 2, 2), dtype=np.int64)
        actions[0, self.seat] = learner
        actions[0, partner_seat] = partner
        self._batch_obs, rewards, terminated, info = self.game.step(actions)
        done = bool(terminated[0])
        self._needs_reset = done
        code = int(info["outcome"][0])
        step_info = {
            "seat": self.seat,
            "t": int(info["t"][0]),
            "success": bool(info["success"][0]),
            "outcome": outcome_name(code),
            "outcome_code": code,
            "bumps": np.array(info["bumps"][0], dtype=np.int64),
            "partner_action": partner,
            "partner_reward": float(rewards[0, partner_seat]),
            "semantics": copy_semantics(self.game.semantics()),
        }
        obs = seat_observation(self._batch_obs, self.seat)
        return obs, float(rewards[0, self.seat]), done, False, step_info

    def render(self):
        """The game's rendering of the copy (``None`` without a render mode)."""
        if self.render_mode is None:
            gym.logger.warn("render() called without a render_mode: pass render_mode='ansi' or 'rgb_array'")
            return None
        frame = self.game.render(self.render_mode, 0)
        if self.render_mode == "ansi":
            from sb3_foraging.games.render import SEAT_NAMES

            return f"learner: seat {self.seat} ({SEAT_NAMES[self.seat]})\n{frame}"
        return frame

    def close(self) -> None:
        """Nothing to release (idempotent)."""
        self._batch_obs = None
