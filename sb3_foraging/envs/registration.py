"""The Foraging Games env ids: the one lookup from an id to its game, and their Gymnasium registration."""

import gymnasium as gym

#: Gymnasium id -> game name understood by :func:`sb3_foraging.games.make_game`.
ENV_IDS = {
    "ScoreG-v0": "ScoreG",
    "TemporalG-v0": "TemporalG",
    "IndividualG-v0": "IndividualG",
    "ScoreRG-v0": "ScoreRG",
}

__all__ = ["ENV_IDS", "game_name", "register_envs"]


def game_name(env_id: str, *, game_names: bool = False) -> str:
    """The game of a Foraging env id (``"ScoreG-v0"`` -> ``"ScoreG"``), else a ``ValueError`` listing the ids.

    :param game_names: also accept a game name itself (``"ScoreG"`` -> ``"ScoreG"``).
    """
    if env_id in ENV_IDS:
        return ENV_IDS[env_id]
    if game_names and env_id in ENV_IDS.values():
        return env_id
    raise ValueError(f"unknown env id {env_id!r}; valid env ids: {sorted(ENV_IDS)}")


def register_envs() -> None:
    """Register every id once; the game ends episodes itself at T_max (no TimeLimit wrapper)."""
    for env_id, game in ENV_IDS.items():
        if env_id in gym.registry:
            continue
        gym.register(
            id=env_id,
            entry_point="sb3_foraging.envs.seat_env:ForagingSeatEnv",
            kwargs={"game": game},
        )
