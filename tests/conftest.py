import os

import pytest

# Keep torch and procgen to the machine's 2 cores and quiet.
os.environ.setdefault("OMP_NUM_THREADS", "2")
os.environ.setdefault("HYDRA_FULL_ERROR", "1")


@pytest.fixture(autouse=True)
def _torch_threads():
    import torch

    torch.set_num_threads(2)
    yield
