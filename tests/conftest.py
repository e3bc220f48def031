import os

import pytest

os.environ.setdefault("HYDRA_FULL_ERROR", "1")


@pytest.fixture(autouse=True)
def _torch_threads():
    # One intra-op thread: the tests' models and batches are tiny, and on a shared 2-core machine two
    # OpenMP threads slow down 10-20x whenever another process runs.
    import torch

    torch.set_num_threads(1)
    yield
