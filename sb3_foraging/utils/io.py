"""Atomic file writes (a crash or Ctrl-C never leaves a half-written checkpoint or manifest), and
the one YAML reader of the package.

Every writer here writes to a temporary file in the destination's own folder (so the final
``os.replace`` is a same-filesystem rename, which POSIX makes atomic) and renames it over the
destination only once the bytes are flushed to disk. A reader therefore sees either the old file
or the new one, never a truncated mix. The file gets the mode ``open()`` would give it
(``0o666`` less the process umask), not the temporary file's private ``0o600``: on a shared
cluster colleagues must be able to read the agents and manifests.
"""

from __future__ import annotations

import io
import os
import re
import tempfile
from typing import Any

import yaml

__all__ = ["to_plain", "file_mode", "atomic_write_bytes", "atomic_write_text", "atomic_write_yaml", "atomic_save_model",
           "YamlLoader", "load_yaml"]


class YamlLoader(yaml.SafeLoader):
    """``yaml.SafeLoader`` that also reads ``5e-4`` and ``1e6`` as floats.

    PyYAML follows YAML 1.1, where a float needs a dot (``5.0e-4``); YAML 1.2 and every other
    reader a researcher uses (Python, JSON) take ``5e-4`` as a number. Without this, a learning
    rate written ``5e-4`` arrived as the string ``"5e-4"``. ``!!float 5e-4`` (rl-zoo's spelling)
    still works.
    """


YamlLoader.add_implicit_resolver(
    "tag:yaml.org,2002:float",
    re.compile(r"^[-+]?[0-9][0-9_]*[eE][-+]?[0-9]+$"),
    list("-+0123456789"),
)


def load_yaml(stream: Any) -> Any:
    """Parse YAML text or an open file safely, with :class:`YamlLoader`'s number rule."""
    return yaml.load(stream, Loader=YamlLoader)  # noqa: S506 - YamlLoader is a SafeLoader


def file_mode() -> int:
    """The mode ``open(path, "w")`` gives a new file: ``0o666`` less the process umask.

    Linux shows the umask in ``/proc/self/status``; elsewhere it is read by setting it and back
    (``os.umask`` has no read-only form).
    """
    try:
        with open("/proc/self/status", encoding="ascii") as handle:
            for line in handle:
                if line.startswith("Umask:"):
                    return 0o666 & ~int(line.split()[1], 8)
    except (OSError, ValueError):
        pass
    umask = os.umask(0o022)
    os.umask(umask)
    return 0o666 & ~umask


def atomic_write_bytes(path: str | os.PathLike, data: bytes) -> str:
    """Write ``data`` to ``path`` atomically (temp file in the same folder, then ``os.replace``)."""
    path = os.fspath(path)
    folder = os.path.dirname(os.path.abspath(path))
    os.makedirs(folder, exist_ok=True)
    fd, tmp = tempfile.mkstemp(prefix="." + os.path.basename(path) + ".", suffix=".tmp", dir=folder)
    try:
        with os.fdopen(fd, "wb") as handle:
            os.fchmod(handle.fileno(), file_mode())  # mkstemp's file is 0o600
            handle.write(data)
            handle.flush()
            os.fsync(handle.fileno())
        os.replace(tmp, path)
    except BaseException:  # also on KeyboardInterrupt: never leave the temp file behind
        try:
            os.unlink(tmp)
        except FileNotFoundError:
            pass
        raise
    return path


def atomic_write_text(path: str | os.PathLike, text: str, encoding: str = "utf-8") -> str:
    """Write ``text`` to ``path`` atomically."""
    return atomic_write_bytes(path, text.encode(encoding))


def to_plain(value: Any) -> Any:
    """``value`` with NumPy scalars/arrays, tuples, sets and ``str``/``int`` subclasses made plain
    Python, so that ``yaml.safe_dump`` can write it (anything else becomes its ``repr``)."""
    if value is None or type(value) in (bool, int, float, str):
        return value
    if isinstance(value, dict):
        return {to_plain(k): to_plain(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [to_plain(v) for v in value]
    if isinstance(value, (set, frozenset)):
        return [to_plain(v) for v in sorted(value)]
    if hasattr(value, "tolist") and hasattr(value, "dtype"):  # NumPy arrays and scalars
        return to_plain(value.tolist())
    if isinstance(value, bool):
        return bool(value)
    if isinstance(value, str):
        return str(value)
    if isinstance(value, int):
        return int(value)
    if isinstance(value, float):
        return float(value)
    return repr(value)


def atomic_write_yaml(path: str | os.PathLike, data: Any) -> str:
    """Dump ``data`` (made plain with :func:`to_plain`) as YAML to ``path`` atomically."""
    text = yaml.safe_dump(to_plain(data), sort_keys=False, default_flow_style=False)
    return atomic_write_text(path, text)


def atomic_save_model(model: Any, path: str | os.PathLike) -> str:
    """``model.save`` into memory, then write the zip to ``path`` atomically.

    SB3's ``save`` accepts a file object; going through memory keeps the rename the only step
    that touches the destination. ``path`` is used as given (add ``.zip`` yourself). A stop signal
    arriving meanwhile is delivered once the file is written (see
    :func:`~sb3_foraging.utils.signals.deferred_stop`).
    """
    from sb3_foraging.utils.signals import deferred_stop

    with deferred_stop():
        buffer = io.BytesIO()
        model.save(buffer)
        return atomic_write_bytes(path, buffer.getvalue())
