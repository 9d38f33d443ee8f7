"""Training and evaluation on several processes (torchrun, DistributedDataParallel).

A stage started by ``torchrun --nproc-per-node N`` (or by ``stages.launch``, which dvc.yaml's
training and evaluation commands go through) runs one process per device. What each piece does:

* **Process group.** :func:`setup` reads torchrun's environment (``RANK``, ``WORLD_SIZE``,
  ``LOCAL_RANK``), checks that the world size equals what params ask for (``train.devices`` x
  ``train.nodes``, or ``eval.devices``) and joins the group: NCCL on CUDA, gloo on the CPU.
* **Batches.** Every rank draws the same global batch of the step (dualcross.train.data: a pure
  function of seed, domain and step) and takes its own contiguous block of it, so the global batch
  is the params' batch size and each sample gets the augmentation it gets in one process. The
  batch size must divide by the world size.
* **One DDP call a step.** :class:`StepModule` puts a step's whole forward (source, target,
  discriminators, the frozen teacher) in one module call, so DDP sees every trained parameter in
  one forward and one backward and needs no ``find_unused_parameters`` (only ``train.alternate``,
  whose target step leaves the segmentation head out, turns it on). The teacher is held outside
  the module's parameters and buffers: frozen, on every rank, never synchronised.
* **BatchNorm.** With ``train.sync_batchnorm`` the statistics of a forward are those of the global
  batch: torch's SyncBatchNorm on CUDA, :class:`CpuSyncBatchNorm` on gloo (torch's supports only
  GPUs). Without it each rank normalises with its own block, as DDP does by default.
* **Loss normalisation.** Every term is a mean over its rank's block, and DDP averages the
  gradients, so a term with the same number of elements per sample on every rank (L_GT over BEV
  cells, L_T, the domain BCEs) is the global batch's mean. L_dp is a mean over the LiDAR-covered
  cells, whose number differs from block to block: on several processes it is the mean of the
  blocks' means, weighing cells slightly differently from one process (about 1e-4 relative on the
  smoke world).
* **Logging and files.** Logged loss parts are means over the ranks (the global batch's), so
  every rank takes the same divergence decision; rank 0 alone writes checkpoints, curves,
  run.json, metrics and MLflow.
* **Evaluation** is sharded by contiguous blocks of samples and reduced as sums (intersections,
  unions, depth cross-entropy sums, sample counts), never as means of means.

World size 1 is the plain path, bit for bit (tests/test_ddp.py).
"""
from __future__ import annotations

import os
from dataclasses import dataclass

import torch
from torch import nn


@dataclass(frozen=True)
class Dist:
    """This process's place in the group (world_size 1: a plain single process)."""

    rank: int = 0
    world_size: int = 1
    local_rank: int = 0

    @property
    def active(self) -> bool:
        return self.world_size > 1

    @property
    def is_main(self) -> bool:
        return self.rank == 0

    def block(self, size: int, key: str) -> tuple[int, int]:
        """[lo, hi) of this rank's contiguous block of a global batch of ``size`` (``key`` names the
        param in the error when it does not divide)."""
        if size % self.world_size:
            raise ValueError(f"{key} = {size} does not split over {self.world_size} processes "
                             f"(train.devices x train.nodes): use a multiple of {self.world_size}")
        per = size // self.world_size
        return self.rank * per, (self.rank + 1) * per

    def shard(self, count: int) -> range:
        """This rank's contiguous block of ``count`` evaluation samples (sizes differ by at most 1)."""
        lo = self.rank * count // self.world_size
        return range(lo, (self.rank + 1) * count // self.world_size)


SINGLE = Dist()


def from_env() -> Dist:
    """The Dist torchrun's environment describes (SINGLE outside torchrun)."""
    world = int(os.environ.get("WORLD_SIZE", "1"))
    return Dist(int(os.environ.get("RANK", "0")), world, int(os.environ.get("LOCAL_RANK", "0")))


def setup(expected: int, device: str, keys: str = "train.devices x train.nodes") -> Dist:
    """Join the process group torchrun started, after checking its size is ``expected`` (what
    params ask for, ``keys`` naming them); ``device`` is the params' device (auto | cpu | cuda)."""
    dist = from_env()
    if dist.world_size != expected:
        if dist.world_size == 1:
            raise SystemExit(f"{keys} = {expected} processes, but this one was not started by torchrun: "
                             f"run the stage through `python -m stages.launch` (dvc.yaml does) or torchrun")
        raise SystemExit(f"torchrun started {dist.world_size} processes, but {keys} = {expected}: "
                         f"set the params to the world size or start torchrun with {expected}")
    if not dist.active:
        return dist
    import torch.distributed as td
    cuda = device == "cuda" or (device == "auto" and torch.cuda.is_available())
    if cuda:
        torch.cuda.set_device(dist.local_rank)
    if not td.is_initialized():
        td.init_process_group("nccl" if cuda else "gloo")
    return dist


def teardown(dist: Dist) -> None:
    if dist.active:
        import torch.distributed as td
        if td.is_initialized():
            td.destroy_process_group()


def all_sum(tensor: torch.Tensor, dist: Dist) -> torch.Tensor:
    """The sum of ``tensor`` over the ranks (itself on one process)."""
    if not dist.active:
        return tensor
    import torch.distributed as td
    device = torch.device("cuda", dist.local_rank) if td.get_backend() == "nccl" else torch.device("cpu")
    out = tensor.detach().clone().to(device)
    td.all_reduce(out)
    return out.to(tensor.device)


def mean_values(values: dict[str, float], dist: Dist) -> dict[str, float]:
    """{key: mean over the ranks} of per-rank floats (one all-reduce; unchanged on one process)."""
    if not dist.active:
        return values
    keys = sorted(values)
    total = all_sum(torch.tensor([values[k] for k in keys], dtype=torch.float64), dist)
    return {k: float(v) / dist.world_size for k, v in zip(keys, total.tolist())}


def barrier(dist: Dist) -> None:
    if dist.active:
        import torch.distributed as td
        td.barrier()


class CpuSyncBatchNorm(nn.BatchNorm2d):
    """BatchNorm2d whose training statistics are those of the batch over every rank, for gloo.

    Two autograd-aware all-reduces per forward (torch.distributed.nn): the sum (mean) and the sum
    of squared deviations (variance), each with the element count; the backward all-reduces their
    gradients, so every rank's gradient is that of the global batch, as torch's SyncBatchNorm.
    Running statistics: momentum update with the unbiased global variance. Same parameters,
    buffers and state-dict keys as BatchNorm2d, so checkpoints load into the plain network."""

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        import torch.distributed as td
        if not (self.training and td.is_available() and td.is_initialized() and td.get_world_size() > 1):
            return super().forward(x)
        from torch.distributed.nn.functional import all_reduce
        xf = x.float()
        c = xf.shape[1]
        count = torch.full((1,), xf.numel() // c, dtype=torch.float32)
        first = all_reduce(torch.cat([xf.sum(dim=(0, 2, 3)), count]))
        n = first[c]
        mean = first[:c] / n
        centred = xf - mean[None, :, None, None]
        var = all_reduce((centred * centred).sum(dim=(0, 2, 3))) / n
        if self.track_running_stats:
            with torch.no_grad():
                self.num_batches_tracked += 1
                m = (1.0 / float(self.num_batches_tracked)) if self.momentum is None else self.momentum
                self.running_mean.mul_(1 - m).add_(mean.detach(), alpha=m)
                self.running_var.mul_(1 - m).add_(var.detach() * (n / (n - 1)).clamp(min=0), alpha=m)
        out = centred * torch.rsqrt(var + self.eps)[None, :, None, None]
        if self.affine:
            out = out * self.weight[None, :, None, None] + self.bias[None, :, None, None]
        return out.to(x.dtype)


def convert_sync_batchnorm(module: nn.Module, cuda: bool) -> nn.Module:
    """Every BatchNorm2d of ``module`` synchronised over the ranks (torch's SyncBatchNorm on CUDA,
    CpuSyncBatchNorm on gloo). The parameters stay the same objects."""
    if cuda:
        return nn.SyncBatchNorm.convert_sync_batchnorm(module)
    for name, child in module.named_children():
        if type(child) is nn.BatchNorm2d:
            sync = CpuSyncBatchNorm(child.num_features, child.eps, child.momentum, child.affine,
                                    child.track_running_stats)
            if child.affine:
                sync.weight, sync.bias = child.weight, child.bias
            if child.track_running_stats:
                sync.running_mean, sync.running_var = child.running_mean, child.running_var
                sync.num_batches_tracked = child.num_batches_tracked
            sync.train(child.training)
            setattr(module, name, sync)
        else:
            convert_sync_batchnorm(child, cuda)
    return module


def wrap(module: nn.Module, dist: Dist, find_unused: bool = False) -> nn.Module:
    """``module`` in DistributedDataParallel (itself on one process). Inputs are already on the
    device (the batch streams move them), so no device_ids: DDP moves nothing."""
    if not dist.active:
        return module
    from torch.nn.parallel import DistributedDataParallel
    return DistributedDataParallel(module, find_unused_parameters=find_unused)
