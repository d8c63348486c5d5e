"""Keyword-argument checks: every failure is a ValueError naming the argument and value."""

from __future__ import annotations

import numpy as np

DIRECTIONS = ("both", "one_way")
ABLATIONS = (None, "zero", "noise", "silence")


def check_int(name: str, value, low: int | None = None, high: int | None = None) -> int:
    """Return ``value`` as int, or raise ValueError naming ``name``."""
    if isinstance(value, (bool, np.bool_)) or not isinstance(value, (int, np.integer)):
        raise ValueError(f"{name} must be an int, got {value!r}")
    value = int(value)
    if low is not None and value < low:
        raise ValueError(f"{name} must be >= {low}, got {value}")
    if high is not None and value > high:
        raise ValueError(f"{name} must be <= {high}, got {value}")
    return value


def check_bool(name: str, value) -> bool:
    if not isinstance(value, (bool, np.bool_)):
        raise ValueError(f"{name} must be a bool, got {value!r}")
    return bool(value)


def check_choice(name: str, value, choices) -> object:
    if value not in choices:
        raise ValueError(f"{name} must be one of {list(choices)}, got {value!r}")
    return value


def check_float(name: str, value) -> float:
    if isinstance(value, (bool, np.bool_)) or not isinstance(value, (int, float, np.number)):
        raise ValueError(f"{name} must be a number, got {value!r}")
    value = float(value)
    if not np.isfinite(value):
        raise ValueError(f"{name} must be finite, got {value}")
    return value


def check_share(name: str, value) -> float:
    """Return ``value`` as a float in [0, 1] (a share of episodes), or raise ValueError naming ``name``."""
    if isinstance(value, (bool, np.bool_)) or not isinstance(value, (int, float, np.number)) \
            or not 0.0 <= float(value) <= 1.0:
        raise ValueError(f"{name} must be a share in [0, 1], got {value!r}")
    return float(value)


def check_view_size(value) -> int:
    value = check_int("view_size", value, 3)
    if value % 2 == 0:
        raise ValueError(f"view_size must be odd (the crop is centred on the agent), got {value}")
    return value
