"""What every command-line entry point shares: one-line argument errors and the torch thread count.

:class:`ArgumentParser` is argparse's with one change: an argument error prints one line naming
the bad value and a pointer to ``--help``, not the usage block first (as git, cargo or GNU tools
do); the exit status stays 2. :func:`set_num_threads` is the one place a command sets torch's
thread count: one thread per population by default, because torch's default of one OpenMP
thread per core spin-waits and crushes every other job on a shared machine (two runs on two
cores: minutes instead of seconds), while several seeds side by side are the common case.
"""

from __future__ import annotations

import argparse
import math
import sys
from typing import NoReturn, Optional

__all__ = ["ArgumentParser", "DEFAULT_NUM_THREADS", "add_num_threads_arg", "device_arg", "int_at_least", "positive_float", "step_count",
           "print_error", "set_num_threads"]

#: torch threads per population unless ``--num-threads`` asks for more
DEFAULT_NUM_THREADS = 1


class ArgumentParser(argparse.ArgumentParser):
    """``argparse.ArgumentParser`` whose errors are one line plus a pointer to ``--help``."""

    def error(self, message: str) -> NoReturn:
        first = " ".join(str(message).split())  # one line, whatever the message holds
        self.exit(2, f"{self.prog}: error: {first}\nTry '{self.prog} --help' for more information.\n")


def add_num_threads_arg(parser: argparse.ArgumentParser, *aliases: str) -> None:
    """``--num-threads N`` (default :data:`DEFAULT_NUM_THREADS`), plus any older spellings."""
    parser.add_argument("--num-threads", *aliases, dest="num_threads", type=int, default=DEFAULT_NUM_THREADS,
                        help=f"torch threads (default {DEFAULT_NUM_THREADS}: one per population, so that "
                             "several runs share a machine; more only on an otherwise idle machine)")


def set_num_threads(n: Optional[int], parser: Optional[argparse.ArgumentParser] = None) -> int:
    """``torch.set_num_threads(n)`` (``None``: the default); a bad ``n`` is an argument error."""
    n = DEFAULT_NUM_THREADS if n is None else n
    if isinstance(n, bool) or not isinstance(n, int) or n < 1:
        message = f"--num-threads must be an integer >= 1, got {n!r}"
        if parser is not None:
            parser.error(message)
        raise ValueError(message)
    import torch

    if torch.get_num_threads() != n:
        torch.set_num_threads(n)
    return n


def device_arg(value: str) -> str:
    """argparse type of ``--device``: a torch device, resolved as SB3's ``get_device`` resolves it
    (``cuda`` without CUDA: the CPU), so that every command treats a device alike and a typo is an
    argument error, not a traceback from deep inside torch. ``auto`` stays ``auto`` (SB3 resolves it
    where the model is built), so that code downstream can tell a device that was asked for from
    the default."""
    from stable_baselines3.common.utils import get_device

    if value == "auto":
        return value
    try:
        return str(get_device(value))
    except (RuntimeError, ValueError):
        raise argparse.ArgumentTypeError(f"{value!r} is not a torch device (cpu, cuda, cuda:0, auto, ...)") from None


def positive_float(value: str) -> float:
    """argparse type: a number > 0."""
    try:
        number = float(value)
    except ValueError:
        raise argparse.ArgumentTypeError(f"{value!r} is not a number") from None
    if not number > 0:
        raise argparse.ArgumentTypeError(f"must be > 0, got {value}")
    return number


def step_count(value: str) -> int:
    """argparse type of an env-step count: a whole number, also written as ``2e5`` as the docs do."""
    try:
        number = float(value)
    except ValueError:
        raise argparse.ArgumentTypeError(f"{value!r} is not a number of env steps") from None
    if not math.isfinite(number) or number != int(number):
        raise argparse.ArgumentTypeError(f"{value!r} is not a whole number of env steps")
    return int(number)


def int_at_least(least: int):
    """argparse type: a whole number ``>= least`` (``int_at_least(1)`` for a count of CPUs)."""

    def parse(value: str) -> int:
        try:
            number = int(value)
        except ValueError:
            raise argparse.ArgumentTypeError(f"{value!r} is not a whole number") from None
        if number < least:
            raise argparse.ArgumentTypeError(f"must be >= {least}, got {value}")
        return number

    parse.__name__ = f"int >= {least}"  # argparse names the type in its messages
    return parse


def print_error(prog: str, message: object) -> int:
    """Print ``prog: error: message`` on one line to stderr; returns the exit status 2."""
    first = " ".join(str(message).split())
    print(f"{prog}: error: {first}", file=sys.stderr)
    return 2
