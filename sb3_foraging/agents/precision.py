"""``precision="bf16"``: bfloat16 autocast for the forward passes, everything else float32.

Why: this CPU's AMX units run bf16 matrix products about twice as fast as fp32 on one core
(``benchmarks/bench_train.py --precision``). Under :func:`autocast` the linear layers and the
LSTM compute in bf16; master weights, Adam state, advantages, returns, log-probability
differences, ratios and losses stay float32, and the policy casts its head logits and values to
float32 before the softmax (``ForagingLstmPolicy._get_action_dist_from_latent``). Saved zips are
ordinary float32 ``RecurrentPPO`` zips. A machine without bf16 support falls back to fp32 with
one warning.
"""

from __future__ import annotations

import contextlib
import functools
import warnings

import torch as th

#: accepted values of ``precision``
PRECISIONS = ("fp32", "bf16")


@functools.cache
def bf16_supported() -> bool:
    """True when this CPU runs bf16 matrix products natively (AVX512-BF16 or AMX, per oneDNN)."""
    mkldnn = getattr(th.backends, "mkldnn", None)
    check = getattr(getattr(th.ops, "mkldnn", None), "_is_mkldnn_bf16_supported", None)
    if check is not None:
        try:
            return bool(check())
        except RuntimeError:  # pragma: no cover - build without oneDNN
            return False
    return bool(mkldnn is not None and mkldnn.is_available())  # pragma: no cover - older torch


def resolve_precision(precision: str) -> str:
    """The precision to use for ``precision``: ``"bf16"`` only where the CPU supports it."""
    if precision not in PRECISIONS:
        raise ValueError(f"precision must be one of {PRECISIONS}, got {precision!r}")
    if precision == "bf16" and not bf16_supported():
        warnings.warn("precision='bf16' asked for, but this CPU has no native bf16 support: using fp32", stacklevel=3)
        return "fp32"
    return precision


def autocast(precision: str, device: th.device | str = "cpu") -> contextlib.AbstractContextManager:
    """``torch.autocast`` to bf16 for ``precision="bf16"`` on ``device``; a no-op context for fp32."""
    if precision == "fp32":
        return contextlib.nullcontext()
    device_type = th.device(device).type
    return th.autocast(device_type=device_type, dtype=th.bfloat16)
