"""Process-group plumbing for DDP training under ``torchrun`` (gloo on CPU, nccl on CUDA).

``torchrun --nproc_per_node=N -m sphpose_cli train ...`` sets ``RANK``, ``WORLD_SIZE`` and
``LOCAL_RANK``; :func:`init_distributed` reads them. Without them everything is a no-op with
``world_size == 1``. Only rank 0 writes files (:attr:`DistInfo.is_main`).
"""

from __future__ import annotations

import os
from dataclasses import dataclass

import torch
import torch.distributed as dist


@dataclass(frozen=True)
class DistInfo:
    """rank, world_size, local_rank of this process; ``is_main`` is rank 0."""

    rank: int = 0
    world_size: int = 1
    local_rank: int = 0

    @property
    def is_main(self) -> bool:
        return self.rank == 0

    @property
    def enabled(self) -> bool:
        return self.world_size > 1


def env_world_size() -> int:
    """``WORLD_SIZE`` from the environment (1 when not launched by torchrun)."""
    return int(os.environ.get("WORLD_SIZE", "1"))


def init_distributed(device: str) -> DistInfo:
    """Join the process group when launched with ``WORLD_SIZE > 1``.

    Args:
        device: "cpu" (gloo backend) or "cuda" (nccl; this process uses GPU ``LOCAL_RANK``).
    Returns:
        this process's :class:`DistInfo`.
    """
    world = env_world_size()
    if world <= 1:
        return DistInfo()
    rank, local = int(os.environ["RANK"]), int(os.environ.get("LOCAL_RANK", "0"))
    if not dist.is_initialized():
        backend = "nccl" if device.startswith("cuda") else "gloo"
        if backend == "nccl":
            torch.cuda.set_device(local)
        dist.init_process_group(backend=backend, rank=rank, world_size=world)
    return DistInfo(rank, world, local)


def shutdown(info: DistInfo, clean: bool = True) -> None:
    """Leave the process group (if this module joined one).

    Args:
        clean: every rank reached this point normally; they then meet at a barrier first, so no
            rank tears its gloo sockets down while a peer is still writing or communicating (a
            rank whose peer vanished mid-teardown can abort with "terminate called without an
            active exception"). After an error on one rank the barrier is skipped: it could not
            be met.
    """
    if not (info.enabled and dist.is_initialized()):
        return
    try:
        if clean:
            dist.barrier()
    finally:
        dist.destroy_process_group()


def barrier(info: DistInfo) -> None:
    if info.enabled:
        dist.barrier()


def mean_over_ranks(values: dict[str, float], info: DistInfo) -> dict[str, float]:
    """Average scalar metrics over ranks (identity for one process); keys must match on all ranks."""
    if not info.enabled or not values:
        return values
    keys = sorted(values)
    t = torch.tensor([float(values[k]) for k in keys], dtype=torch.float64)
    dist.all_reduce(t)
    return {k: float(v) / info.world_size for k, v in zip(keys, t.tolist())}


def gather_objects(obj, info: DistInfo) -> list:
    """``[obj of rank 0, obj of rank 1, ...]`` on every rank (``[obj]`` for one process)."""
    if not info.enabled:
        return [obj]
    out = [None] * info.world_size
    dist.all_gather_object(out, obj)
    return out


def broadcast_object(obj, info: DistInfo):
    """Rank 0's ``obj`` on every rank."""
    if not info.enabled:
        return obj
    box = [obj]
    dist.broadcast_object_list(box, src=0)
    return box[0]


def device_for(device: str, info: DistInfo) -> torch.device:
    """The torch device of this process: ``cuda:LOCAL_RANK`` under DDP on CUDA, else ``device``."""
    if device.startswith("cuda") and info.enabled:
        return torch.device("cuda", info.local_rank)
    return torch.device(device)


def check_device(device: str) -> None:
    """Refuse a ``--device`` that this machine cannot run on, before anything is loaded or written.

    Accepted: ``cpu``, ``cuda`` and ``cuda:N`` (with that GPU present).
    Raises:
        SphposeError: any other name, or CUDA asked for where there is none.
    """
    from sphpose_cli.config import check_device as check_device_name
    from sphpose_cli.errors import SphposeError

    dev = torch.device(check_device_name(device))
    if dev.type == "cuda":
        if not torch.cuda.is_available():
            raise SphposeError(f"--device {device}: no CUDA GPU is available here (use --device cpu)")
        if dev.index is not None and dev.index >= torch.cuda.device_count():
            raise SphposeError(f"--device {device}: this machine has {torch.cuda.device_count()} CUDA GPU(s)")
