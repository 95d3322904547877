"""Data-parallel training over torch.distributed: which share of each mini-batch a process computes.

Every rank holds the whole windows artifact and the same random generator, seeded from `--seed`, and draws
the *global* mini-batch (window indices, noise, candidate latents) exactly as a single process would; it then
computes only its contiguous slice of the batch (`Shard.take`). The gradients are averaged over the ranks once
per optimizer step, so with the same global batch a run on N ranks follows the 1-rank run up to float rounding,
and its saved state (weights, optimizer, generator) does not depend on N: a run resumes on any world size.
Rank 0 alone writes logs and checkpoints.

The gradients go through one flattened all-reduce per optimizer step rather than DistributedDataParallel's
wrapper: gradient accumulation and the objectives' direct calls into the model (latent selection, sampling)
stay as they are, and at these network sizes DDP's overlap of communication with backward buys little.
"""

from __future__ import annotations

import logging
import os
import uuid
from dataclasses import dataclass

import torch
import torch.distributed as dist

from imlectl.errors import ConfigError


@dataclass(frozen=True)
class Shard:
    """This process's place in the training job: rank `rank` of `world_size` (1: no process group)."""

    rank: int = 0
    world_size: int = 1

    @property
    def is_main(self) -> bool:
        """Whether this process writes logs and checkpoints."""
        return self.rank == 0

    def take(self, *tensors: torch.Tensor) -> tuple[torch.Tensor, ...]:
        """This rank's contiguous slice (along dim 0) of each global-batch tensor."""
        if self.world_size == 1:
            return tensors
        size = len(tensors[0])
        if size % self.world_size:
            raise ConfigError(f"a mini-batch of {size} does not split evenly over {self.world_size} processes")
        per_rank = size // self.world_size
        part = slice(self.rank * per_rank, (self.rank + 1) * per_rank)
        return tuple(tensor[part] for tensor in tensors)

    def gather(self, tensor: torch.Tensor) -> torch.Tensor:
        """The ranks' slices (dim 0), concatenated in rank order: the inverse of `take`."""
        if self.world_size == 1:
            return tensor
        parts = [torch.empty_like(tensor) for _ in range(self.world_size)]
        dist.all_gather(parts, tensor.contiguous())
        return torch.cat(parts)

    def average_gradients(self, params: list[torch.Tensor]) -> None:
        """Replace every parameter's gradient by its mean over the ranks (one all-reduce)."""
        if self.world_size == 1:
            return
        grads = [p.grad for p in params if p.grad is not None]
        flat = torch.cat([grad.flatten() for grad in grads])
        dist.all_reduce(flat)
        flat /= self.world_size
        for grad, averaged in zip(grads, flat.split([grad.numel() for grad in grads]), strict=True):
            grad.copy_(averaged.view_as(grad))

    def mean(self, value: float) -> float:
        """The mean of a per-rank number over the ranks."""
        if self.world_size == 1:
            return value
        total = torch.tensor([value], dtype=torch.float64)
        dist.all_reduce(total)
        return float(total) / self.world_size

    def any(self, flag: bool) -> bool:
        """Whether any rank's `flag` is true (every rank gets the same answer)."""
        if self.world_size == 1:
            return flag
        raised = torch.tensor([int(flag)])
        dist.all_reduce(raised, op=dist.ReduceOp.MAX)
        return bool(raised)


SINGLE_PROCESS = Shard()  # rank 0 of 1: the default everywhere


def join_process_group() -> Shard:
    """This process's Shard: under `torchrun` (WORLD_SIZE > 1 in the environment) it joins the gloo process
    group the launcher set up; otherwise rank 0 of 1."""
    world_size = int(os.environ.get("WORLD_SIZE", "1"))
    if world_size == 1:
        return SINGLE_PROCESS
    if not dist.is_initialized():
        dist.init_process_group("gloo")  # training runs on the CPU (imlectl/training/loop.py)
    return Shard(dist.get_rank(), dist.get_world_size())


def leave_process_group() -> None:
    """Tear down the process group, if this process joined one."""
    if dist.is_initialized():
        dist.destroy_process_group()


def launch_local(nproc: int, threads: int, imlectl_args: list[str]) -> int:
    """Run `python -m imlectl IMLECTL_ARGS` on `nproc` processes of this machine through torchrun's launcher
    (torch.distributed.elastic, a standalone rendezvous), each with `threads` threads (0: the cores shared out);
    returns the exit code: 0, the first failed rank's, or 128 + a signal's that stopped the launcher (the ranks
    get SIGTERM, save at their next resumable step and exit)."""
    from torch.distributed import run as torchrun
    from torch.distributed.elastic.multiprocessing.api import SignalException
    from torch.distributed.elastic.multiprocessing.errors import ChildFailedError
    from torch.distributed.launcher.api import elastic_launch

    os.environ["OMP_NUM_THREADS"] = str(threads or max(1, (os.cpu_count() or 1) // nproc))
    args = torchrun.parse_args([f"--nproc-per-node={nproc}", "--module", "imlectl", *imlectl_args])
    args.rdzv_backend, args.rdzv_endpoint, args.rdzv_id = "c10d", "localhost:0", str(uuid.uuid4())  # --standalone
    config, entrypoint, entrypoint_args = torchrun.config_from_args(args)
    for name in list(logging.root.manager.loggerDict):  # the ranks report for themselves
        if name.startswith("torch.distributed.elastic"):
            logging.getLogger(name).setLevel(logging.CRITICAL)
    try:
        elastic_launch(config, entrypoint)(*entrypoint_args)
    except SignalException as stop:
        return 128 + int(stop.sigval)
    except ChildFailedError as failed:
        return failed.get_first_failure()[1].exitcode
    return 0
