"""Lazy package attributes (PEP 562), so that importing a package's light submodule, or the
package itself, does not import its heavy ones (torch, SB3, Optuna) before they are used."""

from __future__ import annotations

import importlib
from typing import Any, Callable, Mapping


def lazy_attributes(package: str, names: Mapping[str, str]) -> tuple[Callable[[str], Any], Callable[[], list]]:
    """``__getattr__`` and ``__dir__`` for ``package`` whose ``names`` map to the modules defining them."""
    def __getattr__(name: str) -> Any:
        if name in names:
            return getattr(importlib.import_module(names[name]), name)
        raise AttributeError(f"module {package!r} has no attribute {name!r}")

    def __dir__() -> list:
        return sorted(set(vars(importlib.import_module(package))) | set(names))

    return __getattr__, __dir__
