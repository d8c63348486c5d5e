"""``precision="bf16"``: bfloat16 autocast for the forward passes, everything else float32.

Why: a CPU with native bf16 (AMX; :func:`sb3_foraging.utils.machine.bf16_supported`) runs bf16
matrix products faster than fp32 (measured on such a machine with
``benchmarks/bench_train.py --precision``: ``train()`` 1.3-1.6x faster on one core, 1.20-1.30x
env steps/s overall, no gain at 2 threads with partner experience; README speed table). Rollouts
and partners stay fp32 (one step over ~100 rows is not faster in bf16 here). Under
:func:`autocast` the linear layers and the LSTM compute in bf16; master weights, Adam state, advantages, returns, log-probability
differences, ratios and losses stay float32, and the policy casts its head logits and values to
float32 before the softmax (``ForagingLstmPolicy._get_action_dist_from_latent``). Saved zips are
ordinary float32 ``RecurrentPPO`` zips. A machine without bf16 support falls back to fp32 and
says so in one plain line on stderr, once per process (every agent of every population asks).
"""

from __future__ import annotations

import contextlib
import sys

import torch as th

from sb3_foraging.utils.machine import bf16_supported

#: accepted values of ``precision``
PRECISIONS = ("fp32", "bf16")

#: whether this process has said that bf16 falls back to fp32
_fallback_reported = False


def resolve_precision(precision: str) -> str:
    """The precision to use for ``precision``: ``"bf16"`` only where the CPU supports it."""
    if precision not in PRECISIONS:
        raise ValueError(f"precision must be one of {PRECISIONS}, got {precision!r}")
    global _fallback_reported
    if precision == "bf16" and not bf16_supported():
        if not _fallback_reported:
            _fallback_reported = True
            print("note: precision='bf16' asked for, but this CPU has no native bf16: training in fp32",
                  file=sys.stderr, flush=True)
        return "fp32"
    return precision


def autocast(precision: str, device: th.device | str = "cpu") -> contextlib.AbstractContextManager:
    """``torch.autocast`` to bf16 for ``precision="bf16"`` on ``device``; a no-op context for fp32."""
    if precision == "fp32":
        return contextlib.nullcontext()
    device_type = th.device(device).type
    return th.autocast(device_type=device_type, dtype=th.bfloat16)
