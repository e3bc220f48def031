"""Batches from the host to an accelerator: the GPU path of the data pipeline.

Samplers gather uint8 frames on the CPU (one vectorized gather per batch, no per-sample Python); frames travel
as uint8 (4x fewer bytes than float32) through pinned host memory with a non-blocking copy, so the CPU goes
on (the next gather, kernel launches) while the copy runs, and become float on the device, in the
algorithm's `preprocess`.
"""

from __future__ import annotations

from typing import Any

import torch


def move_batch(batch: Any, device: torch.device) -> Any:
    """`batch` (a tensor, or a dict / list / tuple of them) on `device`; on the CPU it is returned as is."""
    device = torch.device(device)
    if device.type != "cuda":
        return batch
    if isinstance(batch, dict):
        return {k: move_batch(v, device) for k, v in batch.items()}
    if isinstance(batch, list | tuple):
        return type(batch)(move_batch(v, device) for v in batch)
    if isinstance(batch, torch.Tensor):
        return batch.pin_memory().to(device, non_blocking=True)
    return batch
