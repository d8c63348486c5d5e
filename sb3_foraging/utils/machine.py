"""What a run was measured on: wall times are comparable only on the same kind of CPU, and bf16
runs as fp32 where the CPU has no native bf16 (:mod:`sb3_foraging.agents.precision`)."""

from __future__ import annotations

import functools
import os
import platform

import torch as th

__all__ = ["bf16_supported", "machine_description"]


@functools.cache
def bf16_supported() -> bool:
    """True when this CPU runs bf16 matrix products natively (AVX512-BF16 or AMX, as oneDNN reports)."""
    try:
        return bool(th.ops.mkldnn._is_mkldnn_bf16_supported())
    except (AttributeError, RuntimeError):  # pragma: no cover - a torch build without oneDNN
        return False


def machine_description() -> str:
    """``"<CPU model>, <n> cores, bf16 native | no native bf16 (fp32 fallback)"``."""
    model = platform.processor() or platform.machine()
    try:
        with open("/proc/cpuinfo", encoding="utf-8") as handle:
            model = next((line.split(":", 1)[1].strip() for line in handle if line.startswith("model name")), model)
    except OSError:
        pass
    return f"{model}, {os.cpu_count()} cores, {'bf16 native' if bf16_supported() else 'no native bf16 (fp32 fallback)'}"
