"""rl-baselines3-zoo style hyperparameters: YAML keyed by env id, ``key:value`` overrides.

A YAML file maps an entry name (the env id, or a named variant such as ``ScoreG-v0-paper``) to a
dict of hyperparameters. As in the zoo:

- ``n_timesteps`` (here: **per agent**), ``n_envs``, ``policy`` and ``env_kwargs`` are not algorithm
  arguments and are taken out; ``turn_timesteps`` (the population driver's turn length) too;
- ``policy_kwargs`` may be a string such as ``"dict(net_arch=[64], activation_fn=nn.ReLU)"``. The
  zoo ``eval``s it; here it goes through :func:`safe_eval`, a small AST interpreter that accepts
  only literals, ``dict(...)``, containers and a whitelist of torch names, so a config file
  cannot run code;
- ``lin_<x>`` for ``learning_rate`` / ``clip_range`` / ``clip_range_vf`` is a linear schedule from
  ``x`` to 0 over the training budget;
- every other key must be a constructor argument of the algorithm class, and a few common ones
  are range-checked, with ``ValueError``s naming the key, value and where it came from.
"""

from __future__ import annotations

import ast
import copy
import inspect
import os
from dataclasses import dataclass, field
from typing import Any, Iterable, Mapping, Optional

import yaml

from sb3_foraging.utils.io import load_yaml

__all__ = [
    "ALGOS",
    "safe_eval",
    "parse_key_values",
    "load_hyperparams_file",
    "select_entry",
    "resolve_hyperparams",
    "ResolvedHyperparams",
    "algo_arguments",
    "changed_algo_kwargs",
    "shown_value",
    "SCHEDULE_KEYS",
    "SPECIAL_KEYS",
]

#: ``--algo`` names -> the agent class of :mod:`sb3_foraging.agents`; ``ppo_lstm`` is rl-zoo's name for
#: RecurrentPPO. Kept here, away from torch, so that building the command line stays fast.
ALGOS = {"rppo": "ForagingRPPO", "ppo_lstm": "ForagingRPPO"}

#: Keys that may hold a ``lin_<x>`` schedule string.
SCHEDULE_KEYS = ("learning_rate", "clip_range", "clip_range_vf", "action_ent_coef", "message_ent_coef")
#: Keys that are not algorithm constructor arguments.
SPECIAL_KEYS = ("n_timesteps", "n_envs", "policy", "env_kwargs", "turn_timesteps")


# --------------------------------------------------------------------------- safe evaluation
def _allowed_names() -> dict[str, Any]:
    """Dotted names a ``policy_kwargs`` string may use (torch activations and optimizers)."""
    import torch as th
    from torch import nn, optim

    names: dict[str, Any] = {"True": True, "False": False, "None": None}
    for attr in dir(nn):
        obj = getattr(nn, attr)
        if isinstance(obj, type) and issubclass(obj, nn.Module):
            for prefix in ("nn", "th.nn", "torch.nn"):
                names[f"{prefix}.{attr}"] = obj
    for attr in dir(optim):
        obj = getattr(optim, attr)
        if isinstance(obj, type) and issubclass(obj, optim.Optimizer):
            for prefix in ("optim", "th.optim", "torch.optim"):
                names[f"{prefix}.{attr}"] = obj
    del th
    return names


_NAMES: Optional[dict[str, Any]] = None


def _dotted(node: ast.AST) -> Optional[str]:
    if isinstance(node, ast.Name):
        return node.id
    if isinstance(node, ast.Attribute):
        base = _dotted(node.value)
        return None if base is None else f"{base}.{node.attr}"
    return None


def safe_eval(expr: str) -> Any:
    """Evaluate a literal-like Python expression without running arbitrary code.

    Accepts numbers, strings, ``True/False/None``, lists, tuples, sets, dicts, unary minus, simple
    arithmetic (``1e-3 * 2``), ``dict(key=value, ...)`` and whitelisted names such as ``nn.ReLU``,
    ``th.nn.Tanh`` or ``th.optim.Adam``. Anything else raises ``ValueError`` naming it.
    """
    global _NAMES
    if not isinstance(expr, str):
        raise ValueError(f"expression={expr!r} must be a string")
    try:
        tree = ast.parse(expr.strip(), mode="eval")
    except SyntaxError as exc:
        raise ValueError(f"cannot parse {expr!r}: {exc.msg}") from None

    def ev(node: ast.AST) -> Any:
        global _NAMES
        if isinstance(node, ast.Expression):
            return ev(node.body)
        if isinstance(node, ast.Constant):
            return node.value
        if isinstance(node, (ast.List, ast.Tuple, ast.Set)):
            items = [ev(e) for e in node.elts]
            return {ast.List: list, ast.Tuple: tuple, ast.Set: set}[type(node)](items)
        if isinstance(node, ast.Dict):
            if any(k is None for k in node.keys):
                raise ValueError(f"'**' unpacking is not allowed in {expr!r}")
            return {ev(k): ev(v) for k, v in zip(node.keys, node.values)}
        if isinstance(node, ast.UnaryOp) and isinstance(node.op, (ast.USub, ast.UAdd)):
            value = ev(node.operand)
            return -value if isinstance(node.op, ast.USub) else +value
        if isinstance(node, ast.BinOp) and isinstance(node.op, (ast.Add, ast.Sub, ast.Mult, ast.Div, ast.Pow)):
            left, right = ev(node.left), ev(node.right)
            if not all(isinstance(v, (int, float)) and not isinstance(v, bool) for v in (left, right)):
                raise ValueError(f"arithmetic on non-numbers in {expr!r}")
            ops = {ast.Add: lambda a, b: a + b, ast.Sub: lambda a, b: a - b, ast.Mult: lambda a, b: a * b,
                   ast.Div: lambda a, b: a / b, ast.Pow: lambda a, b: a**b}
            return ops[type(node.op)](left, right)
        if isinstance(node, ast.Call):
            if _dotted(node.func) != "dict" or node.args:
                raise ValueError(f"only dict(key=value, ...) calls are allowed, got {ast.unparse(node)!r}")
            if any(kw.arg is None for kw in node.keywords):
                raise ValueError(f"'**' unpacking is not allowed in {expr!r}")
            return {kw.arg: ev(kw.value) for kw in node.keywords}
        if isinstance(node, (ast.Name, ast.Attribute)):
            name = _dotted(node)
            if _NAMES is None:
                _NAMES = _allowed_names()
            if name in _NAMES:
                return _NAMES[name]
            raise ValueError(f"name {name!r} is not allowed in {expr!r} (allowed: literals, dict(), nn.<Module>, "
                             "th.optim.<Optimizer>)")
        raise ValueError(f"{type(node).__name__} is not allowed in {expr!r}")

    return ev(tree)


def parse_key_values(items: Optional[Iterable[str]], what: str = "--hyperparams") -> dict[str, Any]:
    """Parse zoo-style ``key:value`` strings; values through :func:`safe_eval`, else kept as text.

    ``["n_steps:64", "learning_rate:lin_1e-3", "policy_kwargs:dict(lstm_hidden_size=64)"]`` ->
    ``{"n_steps": 64, "learning_rate": "lin_1e-3", "policy_kwargs": {"lstm_hidden_size": 64}}``.
    """
    out: dict[str, Any] = {}
    for item in items or ():
        if not isinstance(item, str) or ":" not in item:
            raise ValueError(f"{what} entry {item!r} must be key:value")
        key, value = item.split(":", 1)
        key = key.strip()
        if not key.isidentifier():
            raise ValueError(f"{what} entry {item!r}: key {key!r} is not a valid name")
        try:
            out[key] = safe_eval(value)
        except ValueError:
            out[key] = value  # a plain string such as lin_1e-3 or a policy name
    return out


# --------------------------------------------------------------------------- files
def load_hyperparams_file(path: str | os.PathLike) -> dict[str, dict[str, Any]]:
    """Load a zoo-style YAML file (entry name -> hyperparameter dict), with clear errors."""
    path = os.fspath(path)
    if not os.path.isfile(path):
        raise ValueError(f"hyperparameter file {path!r} does not exist")
    try:
        with open(path, encoding="utf-8") as handle:
            data = load_yaml(handle)
    except yaml.YAMLError as exc:
        raise ValueError(f"hyperparameter file {path!r} is not valid YAML: {exc}") from None
    if not isinstance(data, dict):
        raise ValueError(f"hyperparameter file {path!r} must map entry names to dicts, got {type(data).__name__}")
    for name, entry in data.items():
        if not isinstance(entry, dict):
            raise ValueError(f"entry {name!r} of {path!r} must be a dict of hyperparameters, got {entry!r}")
    return data


def select_entry(data: Mapping[str, Mapping[str, Any]], entry: str, where: str = "hyperparameters") -> dict[str, Any]:
    """A deep copy of ``data[entry]``, or a ``ValueError`` listing the entries there are."""
    if entry not in data:
        raise ValueError(f"no entry {entry!r} in {where}; entries: {sorted(data)}")
    return copy.deepcopy(dict(data[entry]))


# --------------------------------------------------------------------------- resolution
def algo_arguments(algo_class: type) -> set[str]:
    """Constructor argument names of ``algo_class`` (following ``**kwargs`` up the MRO)."""
    names: set[str] = set()
    for klass in algo_class.__mro__:
        if "__init__" not in vars(klass):
            continue
        params = inspect.signature(vars(klass)["__init__"]).parameters.values()
        names.update(p.name for p in params if p.kind not in (p.VAR_KEYWORD, p.VAR_POSITIONAL))
        if not any(p.kind == p.VAR_KEYWORD for p in params):
            break
    names -= {"self", "policy", "env", "_init_setup_model"}
    return names


def _linear(key: str, value: str, where: str):
    from stable_baselines3.common.utils import LinearSchedule

    try:
        start = float(value[len("lin_"):])
    except ValueError:
        raise ValueError(f"hyperparameter {key}={value!r} in {where}: lin_<x> needs a number x") from None
    if not start > 0:
        raise ValueError(f"hyperparameter {key}={value!r} in {where}: the schedule must start above 0")
    return LinearSchedule(start=start, end=0.0, end_fraction=1.0)


def _check_int(key: str, value: Any, where: str, minimum: int = 1) -> int:
    if isinstance(value, float) and value.is_integer():
        value = int(value)
    if isinstance(value, bool) or not isinstance(value, int) or value < minimum:
        raise ValueError(f"hyperparameter {key}={value!r} in {where}: must be an integer >= {minimum}")
    return value


def _check_float(key: str, value: Any, where: str, low: float, high: float, low_open: bool = True) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        raise ValueError(f"hyperparameter {key}={value!r} in {where}: must be a number")
    ok = (value > low if low_open else value >= low) and value <= high
    if not ok:
        bracket = "(" if low_open else "["
        raise ValueError(f"hyperparameter {key}={value!r} in {where}: must lie in {bracket}{low}, {high}]")
    return float(value)


#: Constructor arguments that the commands set from their own flags: in the hyperparameters they
#: would clash with the flag (seed, device, verbose) or be overwritten by it (tensorboard_log).
FLAG_KEYS = {"seed": "--seed", "device": "--device", "verbose": "--verbose",
             "tensorboard_log": "-tb / --tensorboard-log"}


def _check_known_keys(params: Mapping[str, Any], algo_class: type, where: str) -> None:
    """Every key is a constructor argument of ``algo_class`` or one of :data:`SPECIAL_KEYS`, and
    none is one of :data:`FLAG_KEYS`."""
    for key, flag in FLAG_KEYS.items():
        if key in params:
            raise ValueError(f"hyperparameter {key}={params[key]!r} in {where}: {key} is set by the "
                             f"command's {flag} flag, not by the hyperparameters")
    allowed = algo_arguments(algo_class)
    unknown = sorted(k for k in params if k not in allowed and k not in SPECIAL_KEYS)
    if unknown:
        raise ValueError(
            f"unknown hyperparameter {unknown[0]!r} in {where} (unknown: {unknown}); "
            f"allowed: {sorted(allowed | set(SPECIAL_KEYS))}"
        )


def _optional_int(params: dict[str, Any], key: str, where: str) -> Optional[int]:
    """``params.pop(key)`` checked to be an integer >= 1, or ``None`` when absent."""
    value = params.pop(key, None)
    return None if value is None else _check_int(key, value, where)


def _policy_name(params: dict[str, Any], where: str) -> str:
    policy = params.pop("policy", "ForagingLstmPolicy")
    if not isinstance(policy, str) or not policy:
        raise ValueError(f"hyperparameter policy={policy!r} in {where}: must be a policy name")
    return policy


def _dict_value(value: Any, key: str, where: str) -> dict[str, Any]:
    """A dict, or a ``dict(...)`` string through :func:`safe_eval`."""
    if isinstance(value, str):
        value = safe_eval(value)
    if not isinstance(value, dict):
        raise ValueError(f"hyperparameter {key}={value!r} in {where}: must be a dict")
    return value


def _policy_kwargs(value: Any, where: str) -> dict[str, Any]:
    """``policy_kwargs`` as a dict (a string through :func:`safe_eval`, ``None`` as ``{}``)."""
    if isinstance(value, str):
        try:
            value = safe_eval(value)
        except ValueError as exc:
            raise ValueError(f"hyperparameter policy_kwargs in {where}: {exc}") from None
    if value is None:
        value = {}
    if not isinstance(value, dict):
        raise ValueError(f"hyperparameter policy_kwargs={value!r} in {where}: must be a dict")
    return value


def _build_schedules(params: dict[str, Any], where: str) -> None:
    """``lin_<x>`` strings of :data:`SCHEDULE_KEYS` become linear schedules, numbers are checked >= 0."""
    for key in SCHEDULE_KEYS:
        value = params.get(key)
        if value is None or callable(value):
            continue
        if isinstance(value, str):
            if not value.startswith("lin_"):
                raise ValueError(f"hyperparameter {key}={value!r} in {where}: use a number or lin_<x>")
            params[key] = _linear(key, value, where)
        else:
            params[key] = _check_float(key, value, where, 0.0, float("inf"))


#: range checks of common PPO keys: (low, high, low end open)
_RANGES = {"gamma": (0.0, 1.0, True), "gae_lambda": (0.0, 1.0, False), "vf_coef": (0.0, float("inf"), False),
           "ent_coef": (0.0, float("inf"), False), "max_grad_norm": (0.0, float("inf"), True)}


def _check_ranges(params: dict[str, Any], n_envs: int, where: str) -> None:
    """Integer rollout sizes, the ranges of :data:`_RANGES`, and a minibatch no larger than one rollout."""
    for key in ("n_steps", "batch_size", "n_epochs"):
        if key in params:
            params[key] = _check_int(key, params[key], where)
    for key, (low, high, low_open) in _RANGES.items():
        if key in params:
            params[key] = _check_float(key, params[key], where, low, high, low_open)
    if params.get("target_kl") is not None:  # <= 0 would stop every update before its first step
        params["target_kl"] = _check_float("target_kl", params["target_kl"], where, 0.0, float("inf"))
    if "batch_size" in params and "n_steps" in params and params["batch_size"] > params["n_steps"] * n_envs:
        raise ValueError(
            f"hyperparameter batch_size={params['batch_size']} in {where}: larger than one rollout "
            f"(n_steps * n_envs = {params['n_steps'] * n_envs})"
        )


@dataclass
class ResolvedHyperparams:
    """Hyperparameters split into what goes where.

    ``algo_kwargs``: constructor arguments (schedules built, ``policy_kwargs`` evaluated);
    ``saved``: the same entry with strings kept (``lin_2.5e-4``), written as ``config.yml``.
    """

    algo_kwargs: dict[str, Any]
    policy: str
    n_envs: int
    n_timesteps: Optional[int]
    env_kwargs: dict[str, Any] = field(default_factory=dict)
    turn_timesteps: Optional[int] = None
    saved: dict[str, Any] = field(default_factory=dict)


def resolve_hyperparams(
    entry: Mapping[str, Any],
    algo_class: type,
    where: str = "hyperparameters",
    overrides: Optional[Mapping[str, Any]] = None,
) -> ResolvedHyperparams:
    """Validate ``entry`` (updated with ``overrides``) and turn it into constructor arguments.

    :param entry: one YAML entry, e.g. ``select_entry(data, "ScoreG-v0")``.
    :param algo_class: the algorithm class whose constructor arguments are allowed keys.
    :param where: the source, for error messages (file and entry name).
    :param overrides: zoo ``--hyperparams`` values; they win over the entry.
    """
    saved: dict[str, Any] = copy.deepcopy(dict(entry))
    for key, value in (overrides or {}).items():
        saved[key] = copy.deepcopy(value)
    _check_known_keys(saved, algo_class, where)
    params = copy.deepcopy(saved)
    n_envs = _check_int("n_envs", params.pop("n_envs", 1), where)
    n_timesteps = _optional_int(params, "n_timesteps", where)
    turn_timesteps = _optional_int(params, "turn_timesteps", where)
    policy = _policy_name(params, where)
    env_kwargs = _dict_value(params.pop("env_kwargs", None) or {}, "env_kwargs", where)
    if "policy_kwargs" in params:
        params["policy_kwargs"] = _policy_kwargs(params["policy_kwargs"], where)
    _build_schedules(params, where)
    _check_ranges(params, n_envs, where)
    return ResolvedHyperparams(
        algo_kwargs=params,
        policy=policy,
        n_envs=n_envs,
        n_timesteps=n_timesteps,
        env_kwargs=dict(env_kwargs),
        turn_timesteps=turn_timesteps,
        saved=saved,
    )


# --------------------------------------------------------------------------- continued runs
#: progress points (SB3's ``progress_remaining``) at which two schedules must agree to be the same
_SCHEDULE_POINTS = (1.0, 0.5, 0.0)


def _at(value: Any, progress_remaining: float) -> float:
    """A number, or a schedule's value at ``progress_remaining``."""
    return float(value(progress_remaining)) if callable(value) else float(value)


def _same_value(saved: Any, asked: Any) -> bool:
    """Whether a loaded model's attribute already holds ``asked``. SB3 turns some numbers into
    schedules when it builds a model (``clip_range`` 0.2 becomes a constant schedule), so a
    number and a schedule are the same when they agree at the start, middle and end."""
    if callable(saved) or callable(asked):
        try:
            return all(_at(saved, p) == _at(asked, p) for p in _SCHEDULE_POINTS)
        except (TypeError, ValueError):
            return False
    return bool(saved == asked)


def shown_value(value: Any) -> str:
    """A hyperparameter as a person reads it: a schedule by its start and end values."""
    if callable(value):
        try:
            return f"{_at(value, 1.0):g}->{_at(value, 0.0):g}"
        except (TypeError, ValueError):
            return repr(value)
    return repr(value)


def changed_algo_kwargs(model: Any, algo_kwargs: Mapping[str, Any]) -> dict[str, Any]:
    """The model attributes whose value differs from what ``algo_kwargs`` asks, by attribute name.

    A continued run passes these to ``load`` (as rl-zoo passes its hyperparameters), so that
    ``-params`` and YAML values take effect on a continued agent instead of being dropped. An
    algorithm that keeps an argument under another attribute names it in
    ``HYPERPARAMETER_ATTRIBUTES`` (ForagingRPPO: ``precision`` -> ``precision_requested``).
    ``policy_kwargs`` are left out: they build the network, and SB3's ``load`` refuses others.
    """
    aliases = getattr(type(model), "HYPERPARAMETER_ATTRIBUTES", {})
    changed = {}
    for key, value in algo_kwargs.items():
        attribute = aliases.get(key, key)
        if key != "policy_kwargs" and hasattr(model, attribute) and not _same_value(getattr(model, attribute), value):
            changed[attribute] = value
    return changed
