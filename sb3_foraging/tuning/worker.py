"""Bare sweep worker: ``python -m sb3_foraging.tuning.worker --train-fn module:function ...``.

Runs trials of a study for any ``TrainFn`` with the same flags as ``train.py -optimize``
(``--storage``, ``--study-name``, ``--n-trials``, ``--max-total-trials``, ...). Start several
on one storage to share a study; the multi-process tests use it with a fake train function.
Real sweeps run ``scripts/train.py -optimize`` on each worker instead. Ctrl-C and SIGTERM stop
the running trials (marked FAIL), write the report and exit with 130 / 143; torch runs one thread
unless ``--num-threads`` asks for more.
"""

from __future__ import annotations

import importlib
import importlib.util
import os
import sys
from typing import Optional

import yaml

from sb3_foraging.tuning.cli import add_optimize_args, optimize_from_args, replay_from_args
from sb3_foraging.tuning.objective import TrainFn
from sb3_foraging.utils.cli import ArgumentParser, add_num_threads_arg, set_num_threads
from sb3_foraging.utils.io import load_yaml
from sb3_foraging.utils.signals import install_stop_handlers

__all__ = ["main", "load_callable"]


def load_callable(spec: str) -> TrainFn:
    """``package.module:function`` or ``path/to/file.py:function``."""
    target, sep, attr = spec.rpartition(":")
    if not sep or not target or not attr:
        raise ValueError(f"--train-fn {spec!r} must look like 'module:function' or 'file.py:function'")
    if target.endswith(".py"):
        if not os.path.isfile(target):
            raise ValueError(f"--train-fn file {target!r} does not exist")
        module_spec = importlib.util.spec_from_file_location(f"_sb3f_train_fn_{abs(hash(target))}", target)
        module = importlib.util.module_from_spec(module_spec)
        module_spec.loader.exec_module(module)  # type: ignore[union-attr]
    else:
        module = importlib.import_module(target)
    fn = getattr(module, attr, None)
    if not callable(fn):
        raise ValueError(f"--train-fn {spec!r}: {attr!r} is not a callable of {target!r}")
    return fn


def main(argv: Optional[list[str]] = None) -> int:
    """Parse the flags, then replay (``--trial-id``) or run trials; returns the exit status."""
    install_stop_handlers()  # Ctrl-C / SIGTERM write the report, also when started as a background job
    parser = ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--train-fn", default=None,
                        help="module:function or file.py:function (not needed with --trial-id)")
    parser.add_argument("--algo", default="rppo")
    parser.add_argument("--env", default="ScoreG-v0")
    parser.add_argument("-params", "--hyperparams-file", dest="hyperparams_file", default=None,
                        help="YAML file keyed by env id (zoo format) holding the base entry")
    parser.add_argument("-f", "--log-folder", dest="log_folder", default="logs")
    parser.add_argument("--seed", type=int, default=None, help="Sampler seed (vary it per worker)")
    parser.add_argument("--log-dir", default=None, help="Report folder (default under -f)")
    add_num_threads_arg(parser)
    add_optimize_args(parser)
    args = parser.parse_args(argv)
    set_num_threads(args.num_threads, parser)
    base: dict = {}
    try:
        if args.hyperparams_file:
            with open(args.hyperparams_file, encoding="utf-8") as handle:
                table = load_yaml(handle) or {}
            if args.env not in table:
                raise ValueError(f"env {args.env!r} not in {args.hyperparams_file!r} (keys: {sorted(table)})")
            base = table[args.env]
        if args.trial_id is not None:
            print(yaml.safe_dump({args.env: replay_from_args(args, base)}, sort_keys=False), end="")
            return 0
        if not args.train_fn:
            raise ValueError("--train-fn is required to run trials")
        train_fn = load_callable(args.train_fn)
        return optimize_from_args(args, train_fn, base, log_dir=args.log_dir).exit_status
    except (OSError, ValueError) as exc:
        parser.error(str(exc))


if __name__ == "__main__":
    sys.exit(main())
