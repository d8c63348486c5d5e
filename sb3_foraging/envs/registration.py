"""Gymnasium registration of the Foraging Games ids (done on ``import sb3_foraging``)."""

import gymnasium as gym

#: Gymnasium id -> game name understood by :func:`sb3_foraging.games.make_game`.
ENV_IDS = {
    "ScoreG-v0": "ScoreG",
    "TemporalG-v0": "TemporalG",
    "IndividualG-v0": "IndividualG",
    "ScoreRG-v0": "ScoreRG",
}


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
