"""The paper's recurrent actor-critic as an sb3-contrib ``RecurrentActorCriticPolicy``.

Design (see docs/architecture.md, "Agents"):

* one LSTM (128 units) shared by actor and critic, ``net_arch=[]`` so the action/message head
  (one ``Linear`` producing the ``MultiDiscrete([n_actions, vocab])`` logits) and the value head
  are linear on the LSTM output;
* init: orthogonal sqrt(2) for the extractor, 0.01 for the heads, 1.0 for the value head (SB3's
  ``ortho_init``), LSTM weights orthogonal gain 1 and zero biases (paper / authors' code);
* **separate entropy coefficients**: ``evaluate_actions`` returns the *weighted* entropy
  ``action_ent_coef * H_a + message_ent_coef * H_m``; the algorithm runs with ``ent_coef=1.0`` so
  stock ``RecurrentPPO.train`` applies exactly the paper's entropy term (a zip reloaded with plain
  ``RecurrentPPO.load`` therefore also keeps training correctly);
* ``value_grad_to_lstm=True`` (default, the paper and the authors' code: the value loss
  back-propagates into the shared LSTM and the encoders); ``False`` is SB3's ``shared_lstm=True``
  behaviour (critic reads a detached LSTM output, only the actor's loss shapes the LSTM);
* fast LSTM path: one ``lstm`` call per minibatch when episode starts only sit at sequence heads.

The default for ``value_grad_to_lstm`` is ``True`` because it is what the paper and its code
train (the representation is shaped by the value loss too; with the detach the LSTM of a
freshly initialised agent learns only from the small-advantage policy gradient, and the critic
is a linear probe on it), and because the authors' code trains this way (docs/plateau.md);
``False`` stays available for the controlled experiment.
"""

from __future__ import annotations

import math
from typing import Any, NamedTuple

import numpy as np
import torch as th
from gymnasium import spaces
from sb3_contrib.common.recurrent.policies import RecurrentActorCriticPolicy
from sb3_contrib.common.recurrent.type_aliases import RNNStates
from stable_baselines3.common.distributions import Distribution
from stable_baselines3.common.type_aliases import Schedule
from torch import nn

from sb3_foraging.agents.autoregressive import TokenThenActionDistribution
from sb3_foraging.agents.biases import BiasConfig, bias_loss
from sb3_foraging.agents.extractor import ForagingExtractor


class HeadEvaluation(NamedTuple):
    """What one minibatch forward gives the update: per row, per head (column 0 action, 1 message)."""

    values: th.Tensor  # (rows,)
    log_probs: th.Tensor  # (rows, 2) log-probability of the taken action / token
    entropies: th.Tensor  # (rows, 2) raw entropies (nats)
    distribution: Distribution


class PolicyStep(NamedTuple):
    """One inference step for a batch of rows: what a partner needs to act (:meth:`ForagingLstmPolicy.step`)."""

    logits: th.Tensor  # (rows, n_actions + vocab) float32, the message mixture included
    state: tuple[th.Tensor, th.Tensor]  # new LSTM state, each (n_layers, rows, hidden)
    embedding: th.Tensor  # (rows, embed_dim) the received-message embedding
    value: th.Tensor | None  # (rows,) float32 value estimate, when asked for


def lstm_step(lstm: nn.LSTM, x: th.Tensor, h: th.Tensor, c: th.Tensor) -> tuple[th.Tensor, tuple[th.Tensor, th.Tensor]]:
    """One time step of ``lstm`` with ``torch.lstm_cell`` per layer.

    Same maths as ``lstm(x[None], (h, c))``; for one step over ~50-130 rows the fused cell is
    ~1.4x faster here than the oneDNN sequence kernel (float rounding differs, ~1e-7).
    """
    hs, cs = [], []
    for layer in range(lstm.num_layers):
        weights = [getattr(lstm, f"{name}_l{layer}") for name in ("weight_ih", "weight_hh")]
        biases = [getattr(lstm, f"{name}_l{layer}", None) for name in ("bias_ih", "bias_hh")] if lstm.bias else [None, None]
        h_l, c_l = th.lstm_cell(x, (h[layer], c[layer]), *weights, *biases)
        hs.append(h_l)
        cs.append(c_l)
        x = h_l
    return x, (th.stack(hs), th.stack(cs))


def _default_message_mix(state_dict: dict, prefix: str, *args: Any) -> None:
    """Zips saved before ``message_mix`` existed load with no mixture."""
    state_dict.setdefault(prefix + "message_mix", th.zeros(()))


def _check_arguments(action_space: spaces.Space, shared_lstm: bool, enable_critic_lstm: bool,
                     action_ent_coef: float, message_ent_coef: float) -> None:
    """The heads the games need, the one shared LSTM, finite entropy weights."""
    if not isinstance(action_space, spaces.MultiDiscrete) or len(action_space.nvec) != 2:
        raise ValueError(
            f"action_space must be MultiDiscrete([n_actions, vocab_size]), got {action_space!r}"
        )
    if not shared_lstm or enable_critic_lstm:
        raise ValueError(
            "ForagingLstmPolicy always uses one LSTM shared by actor and critic "
            f"(got shared_lstm={shared_lstm!r}, enable_critic_lstm={enable_critic_lstm!r}); "
            "use value_grad_to_lstm to choose whether the value loss reaches it"
        )
    for name, value in (("action_ent_coef", action_ent_coef), ("message_ent_coef", message_ent_coef)):
        if not np.isfinite(value) or value < 0:
            raise ValueError(f"{name} must be a finite number >= 0, got {value!r}")


def _paper_adam_kwargs(given: dict[str, Any] | None) -> dict[str, Any]:
    """Adam eps 1e-5 (the paper; SB3's default when ``optimizer_kwargs`` is None; a dict given here
    replaces it, as in SB3, so write eps=1e-5 in it too). The fused kernel, unless asked otherwise
    (``fused=False``): ~3 % of an fp32 train() here, no measurable change under bf16."""
    kwargs = {"eps": 1e-5} if given is None else dict(given)
    if "fused" not in kwargs and "foreach" not in kwargs:
        kwargs["fused"] = True
    return kwargs


class ForagingLstmPolicy(RecurrentActorCriticPolicy):
    """Paper agent: ForagingExtractor -> LSTM(128) -> linear action/message/value heads.

    :param action_ent_coef: weight of the environment-action entropy (paper 0.01).
    :param message_ent_coef: weight of the message entropy (paper 0.002).
    :param value_grad_to_lstm: back-propagate the value loss into the shared LSTM (paper).
    :param fast_lstm: one LSTM call per minibatch when possible (falls back to the stock loop).
    :param lstm_init: ``True`` = orthogonal gain 1 weights and zero biases for the LSTM.
    :param positive_signalling_coef, positive_listening_coef, positive_signalling_target_entropy,
        positive_signalling_target_coef: opt-in communication biases of Eccles et al. 2019
        (departures from reward-only learning, off by default; see :mod:`sb3_foraging.agents.biases`).
    Other keyword arguments are those of ``RecurrentActorCriticPolicy``; ``shared_lstm`` and
    ``enable_critic_lstm`` are fixed (one LSTM for both) and may only be passed with those values.
    """

    def __init__(
        self,
        observation_space: spaces.Space,
        action_space: spaces.Space,
        lr_schedule: Schedule,
        net_arch: list[int] | dict[str, list[int]] | None = None,
        activation_fn: type[nn.Module] = nn.ReLU,
        ortho_init: bool = True,
        features_extractor_class: type = ForagingExtractor,
        features_extractor_kwargs: dict[str, Any] | None = None,
        lstm_hidden_size: int = 128,
        n_lstm_layers: int = 1,
        action_ent_coef: float = 0.01,
        message_ent_coef: float = 0.002,
        value_grad_to_lstm: bool = True,
        autoregressive: bool = False,
        fast_lstm: bool = True,
        lstm_init: bool = True,
        positive_signalling_coef: float = 0.0,
        positive_listening_coef: float = 0.0,
        positive_signalling_target_entropy: float | None = None,
        positive_signalling_target_coef: float = 3.0,
        shared_lstm: bool = True,
        enable_critic_lstm: bool = False,
        **kwargs: Any,
    ) -> None:
        _check_arguments(action_space, shared_lstm, enable_critic_lstm, action_ent_coef, message_ent_coef)
        self.action_ent_coef = float(action_ent_coef)
        self.message_ent_coef = float(message_ent_coef)
        self.value_grad_to_lstm = bool(value_grad_to_lstm)
        self.autoregressive = bool(autoregressive)
        self.fast_lstm = bool(fast_lstm)
        self.lstm_init = bool(lstm_init)
        self.biases = BiasConfig(positive_signalling_coef, positive_listening_coef,
                                 positive_signalling_target_entropy, positive_signalling_target_coef)
        if kwargs.get("optimizer_class", th.optim.Adam) is th.optim.Adam:
            kwargs["optimizer_kwargs"] = _paper_adam_kwargs(kwargs.get("optimizer_kwargs"))
        super().__init__(
            observation_space,
            action_space,
            lr_schedule,
            net_arch=[] if net_arch is None else net_arch,
            activation_fn=activation_fn,
            ortho_init=ortho_init,
            features_extractor_class=features_extractor_class,
            features_extractor_kwargs=features_extractor_kwargs,
            lstm_hidden_size=lstm_hidden_size,
            n_lstm_layers=n_lstm_layers,
            shared_lstm=True,
            enable_critic_lstm=False,
            **kwargs,
        )
        self._add_message_mix()
        if self.lstm_init:
            self._init_lstm()
        if self.autoregressive:
            self._add_token_then_action_head()
        #: opt-in centralised critic: the value head also reads the game's ``critic_scores`` (both
        #: seats' scores, a training-time privileged input the actor never sees: centralised
        #: training, decentralised execution, as MAPPO-style critics; still reward-only)
        self.central_critic = isinstance(observation_space, spaces.Dict) and "critic_scores" in observation_space.spaces
        if self.central_critic:
            self._add_central_critic()
        if self.autoregressive or self.central_critic:  # new parameters: the optimizer must see them
            self.optimizer = self.optimizer_class(self.parameters(), lr=lr_schedule(1), **self.optimizer_kwargs)

    # ------------------------------------------------------- construction steps
    def _add_message_mix(self) -> None:
        """The weight of the uniform distribution mixed into the message head (0: the paper's policy);
        a buffer, so it travels with the weights into PolicyBank snapshots and zips."""
        self.register_buffer("message_mix", th.zeros(()))
        self._register_load_state_dict_pre_hook(_default_message_mix)

    def _init_lstm(self) -> None:
        """The paper's LSTM init: orthogonal gain 1 weights, zero biases."""
        for name, param in self.lstm_actor.named_parameters():
            if name.startswith("weight"):
                nn.init.orthogonal_(param, gain=1.0)
            else:
                nn.init.zeros_(param)

    def _add_token_then_action_head(self) -> None:
        """Token first, then the action shifted by a per-token table (zero at init: exactly the
        factorised paper head)."""
        n_actions, vocab = self.head_sizes
        self.action_dist = TokenThenActionDistribution(n_actions, vocab)
        self.token_to_action = nn.Embedding(vocab, n_actions)
        nn.init.zeros_(self.token_to_action.weight)

    def _add_central_critic(self) -> None:
        """A value head on the critic latent plus the encoded ``critic_scores``."""
        self.critic_net = nn.Sequential(nn.Linear(2, 16), nn.ReLU())
        self.value_net = nn.Linear(self.mlp_extractor.latent_dim_vf + 16, 1)
        nn.init.orthogonal_(self.value_net.weight, gain=1.0)
        nn.init.zeros_(self.value_net.bias)

    @property
    def head_sizes(self) -> tuple[int, int]:
        """(n_actions, vocab_size) of the MultiDiscrete head."""
        return int(self.action_space.nvec[0]), int(self.action_space.nvec[1])

    def _get_constructor_parameters(self) -> dict[str, Any]:
        data = super()._get_constructor_parameters()
        data.update(
            dict(
                lstm_hidden_size=self.lstm_output_dim,
                n_lstm_layers=self.lstm_actor.num_layers,
                lstm_kwargs=self.lstm_kwargs,
                action_ent_coef=self.action_ent_coef,
                message_ent_coef=self.message_ent_coef,
                value_grad_to_lstm=self.value_grad_to_lstm,
                autoregressive=self.autoregressive,
                fast_lstm=self.fast_lstm,
                lstm_init=self.lstm_init,
                **self.biases.kwargs(),
            )
        )
        return data

    # ------------------------------------------------------------------ LSTM
    def _process_sequence(  # type: ignore[override]
        self,
        features: th.Tensor,
        lstm_states: tuple[th.Tensor, th.Tensor],
        episode_starts: th.Tensor,
        lstm: nn.LSTM,
    ) -> tuple[th.Tensor, tuple[th.Tensor, th.Tensor]]:
        """One ``lstm`` call for the whole ``(n_seq, max_len)`` batch when it is exact.

        The recurrent buffer cuts sequences at episode starts, so during training every start sits
        at position 0 of its sequence: zeroing those sequences' initial states and running the
        LSTM once equals the stock step-by-step loop. A start anywhere else (or ``fast_lstm=False``)
        uses the stock loop.
        """
        layout = getattr(episode_starts, "sequence_layout", None)
        if layout is not None:
            return self._process_compact(features, lstm_states, episode_starts, lstm, layout)
        n_seq = lstm_states[0].shape[1]
        starts = episode_starts.reshape((n_seq, -1))
        if not self.fast_lstm or (starts.shape[1] > 1 and bool(th.any(starts[:, 1:] != 0.0))):
            return RecurrentActorCriticPolicy._process_sequence(features, lstm_states, episode_starts, lstm)
        keep = (1.0 - starts[:, 0]).view(1, n_seq, 1)
        initial = (keep * lstm_states[0], keep * lstm_states[1])
        sequence = features.reshape((n_seq, -1, lstm.input_size)).swapaxes(0, 1)
        output, new_states = lstm(sequence, initial)
        return th.flatten(output.transpose(0, 1), start_dim=0, end_dim=1), new_states

    @staticmethod
    def _process_compact(
        features: th.Tensor,
        lstm_states: tuple[th.Tensor, th.Tensor],
        episode_starts: th.Tensor,
        lstm: nn.LSTM,
        layout: Any,
    ) -> tuple[th.Tensor, tuple[th.Tensor, th.Tensor]]:
        """LSTM over a compact minibatch (real rows only, see ``FastRecurrentDictRolloutBuffer``).

        Rows are scattered into the padded ``(n_seq, max_len)`` layout for one ``lstm`` call and
        gathered back, so the extractor and heads never see padding rows. Padding sits after each
        sequence's real rows, so it cannot change their outputs.
        """
        dest, heads, n_seq, max_len = layout
        keep = (1.0 - episode_starts.index_select(0, heads)).view(1, n_seq, 1)
        initial = (keep * lstm_states[0], keep * lstm_states[1])
        padded = features.new_zeros((n_seq * max_len, features.shape[1])).index_copy(0, dest, features)
        output, new_states = lstm(padded.view(n_seq, max_len, -1).transpose(0, 1), initial)
        flat = output.transpose(0, 1).reshape(n_seq * max_len, -1)
        return flat.index_select(0, dest), new_states

    def _latents(
        self, obs: th.Tensor | dict[str, th.Tensor], lstm_states: tuple[th.Tensor, th.Tensor], episode_starts: th.Tensor
    ) -> tuple[th.Tensor, th.Tensor, tuple[th.Tensor, th.Tensor]]:
        """Shared trunk: (actor latent, critic latent, new LSTM states)."""
        features = self.extract_features(obs)
        latent, new_states = self._process_sequence(features, lstm_states, episode_starts, self.lstm_actor)
        latent_vf = latent if self.value_grad_to_lstm else latent.detach()
        return self.mlp_extractor.forward_actor(latent), self.critic_latent(latent_vf, obs), new_states

    def head_probs(
        self, obs: dict[str, th.Tensor], lstm_states: tuple[th.Tensor, th.Tensor], episode_starts: th.Tensor
    ) -> tuple[th.Tensor, th.Tensor]:
        """(action probs, message probs) per row, the message mixture included: what analysis
        reads (e.g. how much a received token moves the heads) without building a distribution."""
        latent_pi, _, _ = self._latents(obs, lstm_states, episode_starts)
        logits = self.actor_logits(latent_pi)
        n_actions, _ = self.head_sizes
        return th.softmax(logits[:, :n_actions], dim=1), th.softmax(logits[:, n_actions:], dim=1)

    def critic_latent(self, latent: th.Tensor, obs: dict[str, th.Tensor]) -> th.Tensor:
        """What the value head reads: the critic latent, plus the encoded ``critic_scores`` when present."""
        latent_vf = self.mlp_extractor.forward_critic(latent)
        if not self.central_critic:
            return latent_vf
        scores = obs["critic_scores"].reshape(-1, 2).to(latent_vf.dtype)
        return th.cat((latent_vf, self.critic_net(scores).to(latent_vf.dtype)), dim=1)

    # ------------------------------------------------------------- overrides
    def forward(
        self, obs: th.Tensor, lstm_states: RNNStates, episode_starts: th.Tensor, deterministic: bool = False
    ) -> tuple[th.Tensor, th.Tensor, th.Tensor, RNNStates]:
        latent_pi, latent_vf, states = self._latents(obs, lstm_states.pi, episode_starts)
        values = self.value_net(latent_vf)
        distribution = self._get_action_dist_from_latent(latent_pi)
        actions = distribution.get_actions(deterministic=deterministic)
        log_prob = distribution.log_prob(actions)
        actions = actions.reshape((-1, *self.action_space.shape))
        return actions, values, log_prob, RNNStates(states, (states[0].detach(), states[1].detach()))

    def step(self, obs: dict[str, th.Tensor], state: tuple[th.Tensor, th.Tensor], with_value: bool = False) -> PolicyStep:
        """:meth:`forward` for one time step of prepared rows, up to the logits (partner inference).

        The same trunk and heads: extractor, the shared LSTM (one fused cell step, :func:`lstm_step`),
        :meth:`actor_logits` and, with ``with_value``, the value head on :meth:`critic_latent`.
        ``obs`` holds tensors as the extractor reads them (message ids, or one-hots for
        ``encoder="none"``; no SB3 preprocessing); the caller resets the state at episode starts and
        samples from the logits (:class:`~sb3_foraging.agents.bank.PolicyBank` does both for many
        policies at once).
        """
        features, embedding = self.features_extractor.forward_with_embedding(obs)
        latent, state = lstm_step(self.lstm_actor, features, *state)
        logits = self.actor_logits(self.mlp_extractor.forward_actor(latent))
        value = self.value_net(self.critic_latent(latent, obs)).float().reshape(-1) if with_value else None
        return PolicyStep(logits, state, embedding, value)

    def token_shift(self, tokens: th.Tensor) -> th.Tensor:
        """Float32 rows ``E[token]`` of the token-to-action table: what the autoregressive head adds
        to the action logits once the token is drawn."""
        return self.token_to_action.weight[tokens].float()

    def predict_values(
        self, obs: th.Tensor, lstm_states: tuple[th.Tensor, th.Tensor], episode_starts: th.Tensor
    ) -> th.Tensor:
        _, latent_vf, _ = self._latents(obs, lstm_states, episode_starts)
        return self.value_net(latent_vf)

    def head_entropies(self, distribution: Distribution) -> th.Tensor:
        """Raw per-head entropies ``(rows, 2)``: column 0 action, column 1 message."""
        return th.stack([d.entropy() for d in distribution.distribution], dim=1)

    def weighted_entropy(self, entropies: th.Tensor) -> th.Tensor:
        """``action_ent_coef * H_a + message_ent_coef * H_m`` per row."""
        return self.action_ent_coef * entropies[:, 0] + self.message_ent_coef * entropies[:, 1]

    def actor_logits(self, latent_pi: th.Tensor) -> th.Tensor:
        """Float32 logits ``(rows, n_actions + vocab)`` of the action and message distributions.

        With ``message_mix = w > 0`` the message part is ``log((1 - w) softmax(l) + w / vocab)``:
        the policy's message distribution mixed with the uniform one (sampling, log-probs and
        entropies all use the mixture, so PPO stays on-policy).
        """
        logits = self.action_net(latent_pi).float()
        mix = float(self.message_mix)
        if mix <= 0.0:
            return logits
        n_actions, vocab = self.head_sizes
        message = th.log_softmax(logits[:, n_actions:], dim=1)
        if mix >= 1.0:
            message = th.full_like(message, -math.log(vocab))
        else:
            message = th.logaddexp(message + math.log1p(-mix), th.full_like(message, math.log(mix / vocab)))
        return th.cat((logits[:, :n_actions], message), dim=1)

    def _get_action_dist_from_latent(self, latent_pi: th.Tensor) -> Distribution:
        """Stock head on :meth:`actor_logits` (float32: under a bf16 autocast the softmax stays fp32);
        with ``autoregressive`` the token-then-action head."""
        if self.autoregressive:
            return self.action_dist.proba_distribution(self.actor_logits(latent_pi), self.token_to_action.weight.float())
        return self.action_dist.proba_distribution(action_logits=self.actor_logits(latent_pi))

    def evaluate_heads(
        self, obs: th.Tensor | dict[str, th.Tensor], actions: th.Tensor, lstm_states: RNNStates, episode_starts: th.Tensor
    ) -> HeadEvaluation:
        """Values, per-head log-probs and raw per-head entropies of a minibatch (``ForagingRPPO.train``)."""
        latent_pi, latent_vf, _ = self._latents(obs, lstm_states.pi, episode_starts)
        distribution = self._get_action_dist_from_latent(latent_pi)
        if self.autoregressive:
            distribution.condition(actions[:, 1])
        heads = th.unbind(actions.long(), dim=1)
        log_probs = th.stack([d.log_prob(a) for d, a in zip(distribution.distribution, heads, strict=True)], dim=1)
        values = self.value_net(latent_vf).float().flatten()
        return HeadEvaluation(values, log_probs, self.head_entropies(distribution), distribution)

    def evaluate_actions(
        self, obs: th.Tensor, actions: th.Tensor, lstm_states: RNNStates, episode_starts: th.Tensor
    ) -> tuple[th.Tensor, th.Tensor, th.Tensor]:
        """Stock protocol: values, joint log-prob and the **weighted** entropy (``ent_coef=1.0``).

        ``ForagingRPPO.train`` uses :meth:`evaluate_heads`; this method keeps a zip loaded with plain
        ``RecurrentPPO`` training the paper's loss with the stock update. With a communication
        bias active the entropy output also carries ``-bias_loss`` per sample
        (:func:`~sb3_foraging.agents.biases.bias_loss`).
        """
        values, head_log_probs, entropies, distribution = self.evaluate_heads(obs, actions, lstm_states, episode_starts)
        log_prob = head_log_probs.sum(dim=1)
        weighted = self.weighted_entropy(entropies)
        if self.biases.active:
            weighted = weighted - bias_loss(self, obs, distribution, entropies, lstm_states, episode_starts)
        return values.unsqueeze(1), log_prob, weighted

    # --------------------------------------------------------------- helpers
    def initial_state(self, n: int) -> tuple[th.Tensor, th.Tensor]:
        """Zero LSTM state ``(n_layers, n, hidden)`` for ``n`` environments."""
        shape = (self.lstm_actor.num_layers, int(n), self.lstm_actor.hidden_size)
        return th.zeros(shape, device=self.device), th.zeros(shape, device=self.device)
