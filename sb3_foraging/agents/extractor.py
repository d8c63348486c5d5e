"""Features extractor of the paper's agent (Table "Neural architecture").

The observation is a Dict ``grid`` Box(C, K, K), ``position`` Box(2,), ``message``
Discrete(vocab + 1).  SB3 one-hot encodes the Discrete message before the extractor sees it
(shape ``(B, vocab + 1)`` during collection, ``(B, 1, vocab + 1)`` from the rollout buffer), so the
message embedding is the one-hot times the ``nn.Embedding`` weight table: exactly an embedding
lookup, and the table stays an ``nn.Embedding`` (analysis reads ``message_embedding.weight``).

Position encoder: the paper lists ``Linear(2, 4)`` without an activation and the authors' code
uses a bare ``nn.Linear``; the default follows them (``position_activation=None``).

``encoder="none"`` is a no-encoder control (docs/plateau.md): the LSTM reads the concatenation of the
flattened grid, the position and the one-hot message directly.
"""

from __future__ import annotations

from collections.abc import Sequence

import torch as th
from gymnasium import spaces
from stable_baselines3.common.torch_layers import BaseFeaturesExtractor
from torch import nn

_ACTIVATIONS = {"relu": nn.ReLU, "tanh": nn.Tanh}
_KEYS = ("grid", "position", "message")


def _check_space(observation_space: spaces.Space) -> tuple[int, int]:
    """Return (flattened grid size, message cardinality) or raise ``ValueError``."""
    keys = set(getattr(observation_space, "spaces", {})) - {"critic_scores"}  # the critic's, not the actor's
    if not isinstance(observation_space, spaces.Dict) or keys not in (set(_KEYS), set(_KEYS) | {"own_message"}):
        raise ValueError(
            f"observation_space must be a Dict with keys {_KEYS} (and optionally 'own_message'), "
            f"got {observation_space!r}"
        )
    grid, position, message = (observation_space[k] for k in _KEYS)
    if not isinstance(grid, spaces.Box) or len(grid.shape) != 3:
        raise ValueError(f"observation_space['grid'] must be a Box of shape (C, K, K), got {grid!r}")
    if not isinstance(position, spaces.Box) or position.shape != (2,):
        raise ValueError(f"observation_space['position'] must be a Box of shape (2,), got {position!r}")
    if not isinstance(message, spaces.Discrete):
        raise ValueError(f"observation_space['message'] must be Discrete(vocab + 1), got {message!r}")
    return int(grid.shape[0] * grid.shape[1] * grid.shape[2]), int(message.n)


class ForagingExtractor(BaseFeaturesExtractor):
    """Grid MLP + position Linear + message Embedding/Linear, concatenated (36 features).

    :param observation_space: the per-seat Dict space of a Foraging game.
    :param encoder: ``"paper"`` (default) or ``"none"`` (plain flatten of all inputs).
    :param grid_layers: widths of the grid MLP, ReLU after each (paper: 256-256-128-16).
    :param position_dim: output width of the position Linear (paper: 4).
    :param position_activation: ``None`` (paper and authors' code), ``"relu"`` or ``"tanh"``.
    :param embed_dim: message embedding width (paper: 16).
    :param message_dim: output width of the message Linear + ReLU (paper: 16).
    """

    def __init__(
        self,
        observation_space: spaces.Dict,
        encoder: str = "paper",
        grid_layers: Sequence[int] = (256, 256, 128, 16),
        position_dim: int = 4,
        position_activation: str | None = None,
        embed_dim: int = 16,
        message_dim: int = 16,
    ) -> None:
        grid_in, n_messages = _check_space(observation_space)
        if encoder not in ("paper", "none"):
            raise ValueError(f"encoder must be 'paper' or 'none', got {encoder!r}")
        grid_layers = tuple(int(w) for w in grid_layers)
        if encoder == "paper":
            if len(grid_layers) == 0 or min(grid_layers) <= 0:
                raise ValueError(f"grid_layers must be a non-empty list of positive widths, got {grid_layers}")
            for name, value in (("position_dim", position_dim), ("embed_dim", embed_dim), ("message_dim", message_dim)):
                if int(value) <= 0:
                    raise ValueError(f"{name} must be positive, got {value}")
            if position_activation is not None and position_activation not in _ACTIVATIONS:
                raise ValueError(
                    f"position_activation must be None or one of {sorted(_ACTIVATIONS)}, got {position_activation!r}"
                )
            features_dim = grid_layers[-1] + int(position_dim) + int(message_dim)
        else:
            features_dim = grid_in + 2 + n_messages
        #: the game's opt-in ``own_message`` input: the seat's own previous token, embedded like a
        #: received one with its own table (not in the paper)
        self_input = "own_message" in observation_space.spaces
        if self_input:
            features_dim += int(message_dim) if encoder == "paper" else n_messages
        super().__init__(observation_space, features_dim)
        self.own_message = self_input
        self.encoder = encoder
        self.n_messages = n_messages
        self.grid_in = grid_in
        self.embed_dim = int(embed_dim) if encoder == "paper" else n_messages
        if encoder == "none":
            return
        layers: list[nn.Module] = []
        width = grid_in
        for out in grid_layers:
            layers += [nn.Linear(width, out), nn.ReLU()]
            width = out
        self.grid_net = nn.Sequential(*layers)
        position_layers: list[nn.Module] = [nn.Linear(2, int(position_dim))]
        if position_activation is not None:
            position_layers.append(_ACTIVATIONS[position_activation]())
        self.position_net = nn.Sequential(*position_layers)
        self.message_embedding = nn.Embedding(n_messages, int(embed_dim))
        self.message_net = nn.Sequential(nn.Linear(int(embed_dim), int(message_dim)), nn.ReLU())
        if self.own_message:
            self.own_message_embedding = nn.Embedding(n_messages, int(embed_dim))
            self.own_message_net = nn.Sequential(nn.Linear(int(embed_dim), int(message_dim)), nn.ReLU())

    def _message_onehot(self, message: th.Tensor) -> th.Tensor:
        """Accept the one-hot ``(B, n)`` / ``(B, 1, n)`` or integer ids ``(B,)`` / ``(B, 1)``."""
        if message.is_floating_point() and message.shape[-1] == self.n_messages and message.dim() >= 2:
            return message.reshape(-1, self.n_messages)
        return nn.functional.one_hot(message.reshape(-1).long(), self.n_messages).float()

    def message_embedding_of(self, message: th.Tensor) -> th.Tensor:
        """Received-message embedding ``(B, embed_dim)`` (the lookup-table row; analysis decodes it).

        With ``encoder="none"`` there is no table: the one-hot itself is returned.
        """
        if self.encoder == "paper" and not message.is_floating_point():
            return self.message_embedding(message.reshape(-1))  # ids: the lookup itself (bank path)
        onehot = self._message_onehot(message)
        if self.encoder == "none":
            return onehot
        return onehot @ self.message_embedding.weight

    def forward_with_embedding(self, observations: dict[str, th.Tensor]) -> tuple[th.Tensor, th.Tensor]:
        """Features ``(B, features_dim)`` and the received-message embedding ``(B, embed_dim)``."""
        if self.own_message and "own_message" not in observations:
            raise ValueError("this agent was trained with own_message=True (its input holds its own previous token), "
                             "and the observation has no 'own_message': make its env with own_message=True, e.g. "
                             "gym.make('ScoreG-v0', own_message=True)")
        grid = observations["grid"].reshape(observations["grid"].shape[0], -1)
        position = observations["position"].reshape(-1, 2)
        embedding = self.message_embedding_of(observations["message"])
        if self.encoder == "none":
            parts = [grid, position, embedding]
            if self.own_message:
                parts.append(self._message_onehot(observations["own_message"]))
            return th.cat(parts, dim=1), embedding
        parts = [self.grid_net(grid), self.position_net(position), self.message_net(embedding)]
        if self.own_message:
            own = observations["own_message"]
            own = (self.own_message_embedding(own.reshape(-1).long()) if not own.is_floating_point()
                   else self._message_onehot(own) @ self.own_message_embedding.weight)
            parts.append(self.own_message_net(own))
        return th.cat(parts, dim=1), embedding

    def forward(self, observations: dict[str, th.Tensor]) -> th.Tensor:
        return self.forward_with_embedding(observations)[0]
