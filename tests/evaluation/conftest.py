"""Shared fixtures of the evaluation tests: tiny population folders."""

from __future__ import annotations

import pytest
import torch

from eval_helpers import make_run_folder


@pytest.fixture(scope="session")
def score_run(tmp_path_factory):
    """A 3-agent ScoreG population folder of untrained agents (built once per session)."""
    previous = torch.get_num_threads()
    torch.set_num_threads(1)
    try:
        return make_run_folder(tmp_path_factory.mktemp("logs"), n=3)
    finally:
        torch.set_num_threads(previous)
