"""Small shared utilities: zoo-style hyperparameter loading and atomic file writes."""

from sb3_foraging.utils.hyperparams import (
    ResolvedHyperparams,
    load_hyperparams_file,
    parse_key_values,
    resolve_hyperparams,
    safe_eval,
    select_entry,
)
from sb3_foraging.utils.io import atomic_save_model, atomic_write_bytes, atomic_write_text, atomic_write_yaml

__all__ = [
    "ResolvedHyperparams",
    "load_hyperparams_file",
    "parse_key_values",
    "resolve_hyperparams",
    "safe_eval",
    "select_entry",
    "atomic_save_model",
    "atomic_write_bytes",
    "atomic_write_text",
    "atomic_write_yaml",
]
