import pytest
import torch


@pytest.fixture(autouse=True)
def _one_torch_thread():
    """Tests share 2 cores with other helpers: one intra-op thread each."""
    previous = torch.get_num_threads()
    torch.set_num_threads(1)
    yield
    torch.set_num_threads(previous)
