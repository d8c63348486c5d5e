"""Fixtures shared by every test folder."""

import pytest
import torch

from process_helpers import Processes


@pytest.fixture(autouse=True)
def _one_torch_thread():
    """One intra-op thread per test: results do not depend on the core count, and parallel
    test processes on the 2-core machine do not oversubscribe it."""
    previous = torch.get_num_threads()
    torch.set_num_threads(1)
    yield
    torch.set_num_threads(previous)


@pytest.fixture
def start_process():
    """``start_process(cmd, **popen_kwargs) -> Popen``; any child still running when the test
    ends (passed, failed or timed out) is killed in a ``finally``."""
    procs = Processes()
    try:
        yield procs.start
    finally:
        procs.close()
