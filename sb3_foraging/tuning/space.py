"""Optuna search space for RecurrentPPO populations (rl-zoo ``sample_*_params`` convention).

``sample_rppo_params(trial, base_hyperparams)`` returns a *YAML-level* hyperparameter dict: the
same shape as one entry of ``hyperparams/rppo.yml`` (``lin_<x>`` learning-rate strings, a
``policy_kwargs`` string in the zoo's ``dict(...)`` form or a dict), so the training CLI
preprocesses a sampled trial exactly like a hand-written YAML entry and the best trial can be
pasted back into the YAML file.

Design choices (why):
- ``batch_size`` is sampled as a number of minibatches per rollout (``n_envs * n_steps //
  n_minibatches``), so it is always valid for whatever ``n_steps`` was drawn and the sampler
  never sees a dynamic categorical range.
- The turn length is sampled as a number of rollouts per turn (``turn_timesteps = k * n_envs *
  n_steps``), the driver's natural unit (default one rollout).
- ``policy_kwargs`` is merged, never replaced: keys the YAML set (``value_grad_to_lstm``,
  ``optimizer_kwargs``, ``net_arch``, ``activation_fn=nn.ReLU``...) survive. A string is merged
  at the syntax level (``ast``), so expressions such as ``nn.ReLU`` are kept verbatim and never
  evaluated here.
- Rounded values (4 significant digits) are what is trained *and* what is written to the
  best-hyperparameters block, so a pasted block replays the trial exactly.
"""

from __future__ import annotations

import ast
import copy
from dataclasses import dataclass, field, fields, replace
from typing import Any, Mapping, Sequence

import optuna

__all__ = [
    "RppoSearchSpace",
    "DEFAULT_RPPO_SPACE",
    "SPEAKER_SPACE",
    "LANGUAGE_SPACE",
    "SEARCH_SPACES",
    "search_space",
    "SAMPLED_POLICY_KWARGS",
    "TURN_KEY",
    "sample_rppo_params",
    "sampled_keys",
    "space_for_run",
    "space_holding",
    "space_from_json",
    "space_to_json",
    "merge_policy_kwargs",
    "parse_policy_kwargs",
    "format_policy_kwargs",
]

#: Top-level hyperparameter key holding the turn length (env steps per agent turn).
TURN_KEY = "turn_timesteps"
#: ``policy_kwargs`` keys this space sets; every other key of the YAML is kept.
SAMPLED_POLICY_KWARGS = ("lstm_hidden_size", "action_ent_coef", "message_ent_coef")


@dataclass(frozen=True)
class RppoSearchSpace:
    """Ranges and choices of the RecurrentPPO population search space.

    Continuous ranges are ``(low, high)`` sampled log-uniformly; the others are categorical
    choices. A one-element tuple holds that hyperparameter fixed.
    """

    learning_rate: tuple[float, float] = (1e-5, 3e-3)
    lr_schedule: tuple[str, ...] = ("constant", "linear")
    n_steps: tuple[int, ...] = (8, 16, 32, 64, 128)
    n_minibatches: tuple[int, ...] = (1, 2, 4, 8)
    n_epochs: tuple[int, ...] = (1, 2, 4, 8, 10)
    clip_range: tuple[float, ...] = (0.05, 0.1, 0.2, 0.3)
    gamma: tuple[float, ...] = (0.9, 0.95, 0.98, 0.99, 0.995, 0.999)
    gae_lambda: tuple[float, ...] = (0.8, 0.9, 0.92, 0.95, 0.98, 1.0)
    action_ent_coef: tuple[float, float] = (1e-4, 1e-1)
    message_ent_coef: tuple[float, float] = (1e-5, 5e-2)
    lstm_hidden_size: tuple[int, ...] = (64, 128, 256)
    #: rollouts per turn (the turn length is ``k * n_steps * n_envs``); empty: not sampled, the
    #: run's own turn length is kept (parallel rounds, or a turn length given on the command line)
    turn_rollouts: tuple[int, ...] = (1, 2, 4, 8)
    #: token-exploration anneal lengths (env steps; 0 turns the exploration off); empty: the
    #: YAML's ``message_explore`` / ``message_explore_steps`` are kept, nothing is sampled.
    message_explore_steps: tuple[int, ...] = ()
    #: ``n_envs`` assumed when the YAML entry has none (the zoo's default).
    default_n_envs: int = 1
    extra: Mapping[str, Any] = field(default_factory=dict)

    def __post_init__(self) -> None:
        for name in ("learning_rate", "action_ent_coef", "message_ent_coef"):
            low, high = getattr(self, name)
            if not 0 < low <= high:
                raise ValueError(f"search space {name} must be 0 < low <= high, got {(low, high)}")
        for name in ("lr_schedule", "n_steps", "n_minibatches", "n_epochs", "clip_range",
                     "gamma", "gae_lambda", "lstm_hidden_size"):
            if len(getattr(self, name)) == 0:
                raise ValueError(f"search space {name} has no choices")
        if any(isinstance(v, bool) or not isinstance(v, int) or v < 0 for v in self.message_explore_steps):
            raise ValueError(f"search space message_explore_steps must be ints >= 0, got {self.message_explore_steps}")
        bad = set(self.lr_schedule) - {"constant", "linear"}
        if bad:
            raise ValueError(f"lr_schedule choices must be 'constant'/'linear', got {sorted(bad)}")


DEFAULT_RPPO_SPACE = RppoSearchSpace()

#: What sets the speaker's learning speed: the update (learning rate, epochs, minibatches, clip),
#: the token exploration's anneal and the message entropy bonus. The rest holds the ScoreG-v0
#: defaults (n_steps 32 over 128 envs, gamma 0.99, lambda 0.95, LSTM 128, action entropy 0.01).
SPEAKER_SPACE = RppoSearchSpace(
    learning_rate=(2e-4, 2e-3),
    lr_schedule=("constant",),
    n_steps=(32,),
    n_minibatches=(2, 4, 8),
    n_epochs=(2, 4, 8),
    clip_range=(0.1, 0.2, 0.3),
    gamma=(0.99,),
    gae_lambda=(0.95,),
    action_ent_coef=(0.01, 0.01),
    message_ent_coef=(1e-4, 1e-2),
    lstm_hidden_size=(128,),
    turn_rollouts=(1,),
    message_explore_steps=(0, 250_000, 500_000, 1_000_000),
)


#: What moved the full game's time to language (docs/plateau.md): the speaker's knobs, the action
#: entropy too, and the token-exploration anneal over the lengths the full game was run with (a
#: quarter, half and all of the defaults' 3e6). For population sweeps (``--search-space language``).
LANGUAGE_SPACE = replace(SPEAKER_SPACE, action_ent_coef=(3e-3, 3e-2),
                         message_explore_steps=(750_000, 1_500_000, 3_000_000))

#: The spaces ``train.py -optimize --search-space NAME`` offers.
SEARCH_SPACES = {"default": DEFAULT_RPPO_SPACE, "speaker": SPEAKER_SPACE, "language": LANGUAGE_SPACE}


def search_space(name: str) -> RppoSearchSpace:
    """The named space of :data:`SEARCH_SPACES`; an unknown name is a ``ValueError`` naming it."""
    try:
        return SEARCH_SPACES[name]
    except KeyError:
        raise ValueError(f"--search-space {name!r} is not one of {sorted(SEARCH_SPACES)}") from None


def sampled_keys(space: RppoSearchSpace) -> tuple[str, ...]:
    """The top-level hyperparameter keys :func:`sample_rppo_params` sets in every trial
    (``policy_kwargs`` is merged, so it is not one of them)."""
    keys = ["learning_rate", "n_steps", "batch_size", "n_epochs", "clip_range", "gamma", "gae_lambda"]
    if space.turn_rollouts:
        keys.append(TURN_KEY)
    if space.message_explore_steps:
        keys += ["message_explore", "message_explore_steps"]
    return tuple(dict.fromkeys(keys + list(space.extra)))


def space_to_json(space: RppoSearchSpace) -> dict:
    """The space as JSON-safe values (a study stores it, so that a replay samples the same space)."""
    return {f.name: (dict(getattr(space, f.name)) if f.name == "extra" else
                     list(v) if isinstance(v := getattr(space, f.name), tuple) else v) for f in fields(space)}


def space_from_json(data: Mapping[str, Any]) -> RppoSearchSpace:
    """The inverse of :func:`space_to_json`."""
    known = {f.name for f in fields(RppoSearchSpace)}
    return RppoSearchSpace(**{k: (dict(v) if k == "extra" else tuple(v) if isinstance(v, list) else v)
                              for k, v in data.items() if k in known})


def space_for_run(space: RppoSearchSpace, rounds: str = "sequential",
                  turn_timesteps: int | None = None) -> RppoSearchSpace:
    """``space`` without the turn length when the run fixes it: parallel rounds are one rollout,
    and a turn length given for the run would override every sampled one."""
    if rounds == "parallel" or turn_timesteps is not None:
        return replace(space, turn_rollouts=())
    return space


def space_holding(space: RppoSearchSpace, given: Mapping[str, Any], n_envs: int) -> RppoSearchSpace:
    """``space`` with the hyperparameters of ``given`` (``-params`` of a sweep) held at their values.

    Without this the sampler would overwrite them in every trial, and the value asked for would
    never run. ``batch_size`` is held through the number of minibatches, so it needs ``n_steps``
    held too; a ``learning_rate`` of ``lin_<x>`` holds the linear schedule from ``x``.
    """
    hold: dict[str, Any] = {}
    for name in ("n_steps", "n_epochs", "clip_range", "gamma", "gae_lambda"):
        if name in given:
            if isinstance(given[name], bool) or not isinstance(given[name], (int, float)):
                raise ValueError(f"-params {name}={given[name]!r}: a sweep holds a number here (it samples "
                                 f"{name} from {getattr(space, name)})")
            hold[name] = (given[name],)
    policy_kwargs = given.get("policy_kwargs")
    if isinstance(policy_kwargs, str):
        policy_kwargs = {k: ast.literal_eval(v) for k, v in parse_policy_kwargs(policy_kwargs).items()
                         if k in SAMPLED_POLICY_KWARGS}
    for name in SAMPLED_POLICY_KWARGS:
        if isinstance(policy_kwargs, Mapping) and name in policy_kwargs:
            value = policy_kwargs[name]
            hold[name] = (int(value),) if name == "lstm_hidden_size" else (float(value), float(value))
    if "learning_rate" in given:
        value = given["learning_rate"]
        linear = isinstance(value, str) and value.startswith("lin_")
        try:
            rate = float(value[4:] if linear else value)
        except (TypeError, ValueError):
            raise ValueError(f"-params learning_rate={value!r}: a number or lin_<number>") from None
        hold.update(learning_rate=(rate, rate), lr_schedule=("linear" if linear else "constant",))
    if "batch_size" in given:
        if "n_steps" not in given:
            raise ValueError(f"-params batch_size={given['batch_size']!r}: a sweep samples the minibatches per "
                             "rollout, so holding the batch size needs n_steps held too (-params n_steps:...)")
        rollout = int(n_envs) * int(given["n_steps"])
        if int(given["batch_size"]) < 1 or rollout % int(given["batch_size"]):
            raise ValueError(f"-params batch_size={given['batch_size']!r} does not divide the rollout "
                             f"n_envs * n_steps = {rollout}")
        hold["n_minibatches"] = (rollout // int(given["batch_size"]),)
    if TURN_KEY in given:
        hold["turn_rollouts"] = ()  # the run's own turn length
    if "message_explore_steps" in given or "message_explore" in given:
        hold["message_explore_steps"] = ()
    return replace(space, **hold) if hold else space


def _r(x: float) -> float:
    """Round to 4 significant digits: what is trained is what the YAML block shows."""
    return float(f"{x:.4g}")


def _log_float(trial: optuna.Trial, name: str, bounds: tuple[float, float]) -> float:
    """A sampled value, rounded (:func:`_r`); a range of one value is held exactly as given."""
    low, high = bounds
    if low == high:
        return float(low)
    return _r(trial.suggest_float(name, low, high, log=True))


def _categorical(trial: optuna.Trial, name: str, choices: Sequence[Any]) -> Any:
    return trial.suggest_categorical(name, list(choices))


def sample_rppo_params(
    trial: optuna.Trial,
    base_hyperparams: Mapping[str, Any] | None = None,
    space: RppoSearchSpace = DEFAULT_RPPO_SPACE,
) -> dict[str, Any]:
    """Sample RecurrentPPO-population hyperparameters and merge them over ``base_hyperparams``.

    ``base_hyperparams`` is one YAML entry as loaded (not preprocessed): its keys are kept unless
    this space sets them; ``policy_kwargs`` is merged key by key (see :func:`merge_policy_kwargs`).
    Returns a new dict; the input is not modified. Works with ``optuna.trial.FixedTrial`` to
    replay stored parameters.
    """
    base = dict(copy.deepcopy(dict(base_hyperparams or {})))
    n_envs = base.get("n_envs", space.default_n_envs)
    if not isinstance(n_envs, int) or isinstance(n_envs, bool) or n_envs < 1:
        raise ValueError(f"n_envs must be a positive int, got {n_envs!r}")

    lr = _log_float(trial, "learning_rate", space.learning_rate)
    schedule = _categorical(trial, "lr_schedule", space.lr_schedule)
    n_steps = int(_categorical(trial, "n_steps", space.n_steps))
    n_minibatches = int(_categorical(trial, "n_minibatches", space.n_minibatches))
    n_epochs = int(_categorical(trial, "n_epochs", space.n_epochs))
    clip_range = float(_categorical(trial, "clip_range", space.clip_range))
    gamma = float(_categorical(trial, "gamma", space.gamma))
    gae_lambda = float(_categorical(trial, "gae_lambda", space.gae_lambda))
    action_ent = _log_float(trial, "action_ent_coef", space.action_ent_coef)
    message_ent = _log_float(trial, "message_ent_coef", space.message_ent_coef)
    lstm_hidden = int(_categorical(trial, "lstm_hidden_size", space.lstm_hidden_size))

    rollout = n_envs * n_steps
    # Never exceed the rollout; floor division keeps every minibatch full when it divides.
    batch_size = max(1, rollout // max(1, n_minibatches))

    sampled: dict[str, Any] = {
        "learning_rate": f"lin_{lr}" if schedule == "linear" else lr,
        "n_steps": n_steps,
        "batch_size": batch_size,
        "n_epochs": n_epochs,
        "clip_range": clip_range,
        "gamma": gamma,
        "gae_lambda": gae_lambda,
    }
    if space.turn_rollouts:
        sampled[TURN_KEY] = int(_categorical(trial, "turn_rollouts", space.turn_rollouts)) * rollout
    if space.message_explore_steps:
        explore = int(_categorical(trial, "message_explore_steps", space.message_explore_steps))
        sampled.update({"message_explore": 1.0, "message_explore_steps": explore} if explore else
                       {"message_explore": 0.0, "message_explore_steps": None})
    sampled.update(dict(space.extra))
    base.update(sampled)
    base["policy_kwargs"] = merge_policy_kwargs(
        base.get("policy_kwargs"),
        {"lstm_hidden_size": lstm_hidden, "action_ent_coef": action_ent,
         "message_ent_coef": message_ent},
    )
    return base


# --------------------------------------------------------------------------- policy_kwargs


def parse_policy_kwargs(text: str) -> dict[str, str]:
    """Split a zoo ``policy_kwargs`` string into ``{key: source of its value}`` without eval.

    Accepts ``dict(a=1, b=nn.ReLU)`` and ``{"a": 1}``; the values stay source text so that
    names such as ``nn.ReLU`` or ``th.optim.Adam`` are preserved for the CLI's own evaluation.
    """
    try:
        node = ast.parse(text.strip(), mode="eval").body
    except SyntaxError as exc:
        raise ValueError(f"policy_kwargs {text!r} is not a valid Python expression: {exc.msg}") from None
    src = text.strip()
    out: dict[str, str] = {}
    if isinstance(node, ast.Call) and isinstance(node.func, ast.Name) and node.func.id == "dict":
        if node.args:
            raise ValueError(f"policy_kwargs {text!r}: dict(...) must use keyword arguments only")
        for kw in node.keywords:
            if kw.arg is None:
                raise ValueError(f"policy_kwargs {text!r}: '**' unpacking is not supported")
            out[kw.arg] = ast.get_source_segment(src, kw.value)
        return out
    if isinstance(node, ast.Dict):
        for key, value in zip(node.keys, node.values):
            if not (isinstance(key, ast.Constant) and isinstance(key.value, str)):
                raise ValueError(f"policy_kwargs {text!r}: dict keys must be string literals")
            out[key.value] = ast.get_source_segment(src, value)
        return out
    raise ValueError(f"policy_kwargs {text!r} must be a 'dict(...)' call or a '{{...}}' literal")


def _value_source(value: Any) -> str:
    """Source text for one policy_kwargs value (plain literals, dicts/lists, classes)."""
    if callable(value):  # classes (nn.ReLU, th.optim.Adam) and functions
        module = getattr(value, "__module__", "") or ""
        name = getattr(value, "__qualname__", None) or getattr(value, "__name__", repr(value))
        if module.startswith("torch.nn"):
            return f"nn.{name}"
        if module.startswith("torch.optim"):
            return f"th.optim.{name}"
        return f"{module}.{name}" if module else name
    if isinstance(value, dict):
        return format_policy_kwargs(value)
    if isinstance(value, (list, tuple)):
        inner = ", ".join(_value_source(v) for v in value)
        return f"[{inner}]" if isinstance(value, list) else f"({inner}{',' if len(value) == 1 else ''})"
    return repr(value)


def format_policy_kwargs(kwargs: Mapping[str, Any], sources: Mapping[str, str] | None = None) -> str:
    """Write ``dict(k=v, ...)``: keys in ``sources`` keep their source text, others use repr."""
    sources = sources or {}
    parts = []
    for key, value in kwargs.items():
        parts.append(f"{key}={sources[key] if key in sources else _value_source(value)}")
    return "dict(" + ", ".join(parts) + ")"


def merge_policy_kwargs(base: str | Mapping[str, Any] | None, updates: Mapping[str, Any]) -> str | dict:
    """Merge ``updates`` into YAML ``policy_kwargs`` keeping every other key.

    A string (or no policy_kwargs) gives a zoo-style string; a dict gives a new dict.
    """
    if base is None or (isinstance(base, str) and not base.strip()):
        return format_policy_kwargs(dict(updates))
    if isinstance(base, str):
        sources = parse_policy_kwargs(base)
        merged: dict[str, Any] = {k: None for k in sources}
        merged.update(updates)
        keep = {k: v for k, v in sources.items() if k not in updates}
        return format_policy_kwargs(merged, keep)
    if isinstance(base, Mapping):
        merged_dict = dict(copy.deepcopy(dict(base)))
        merged_dict.update(updates)
        return merged_dict
    raise ValueError(f"policy_kwargs must be a string, a dict or None, got {type(base).__name__}")
