"""Splat: pool the lifted frustum features into the BEV grid ("voxel pooling").

Output layout, used by every pooling here: (B, C * nz, nx, ny), indexed [b, c * nz + iz, ix, iy]
with ix along ego x (forward) and iy along ego y (left). With nz > 1 the z slices of a channel are
neighbours (channel-major, then z). LSS concatenates z slices the other way round (z-major); with
the paper's single z bin the two are the same.

Cells are found by floor (``dualcross.geometry.BevGrid``). LSS and the official DualCross code
truncate with ``.long()``, which puts points up to one cell *below* the lower bound into cell 0.
"""
from __future__ import annotations

from dataclasses import dataclass
from typing import Literal

import torch
from torch import nn

from dualcross.geometry import BevGrid


@dataclass(frozen=True)
class PoolIndex:
    """Where every frustum point goes; depends only on the geometry, so it can be cached.

    cell:      (P,) int64, P = B*N*D*fH*fW in the flattened (B, N, D, fH, fW) order: the flat cell
               ``((b * nx + ix) * ny + iy) * nz + iz``, or ``num_cells`` (a discard row) for a
               point outside the grid
    counts:    (num_cells,) float32 number of points per cell for mean pooling, None for sum
    num_cells: B * nx * ny * nz
    points_shape: (B, N, D, fH, fW) of the points it was computed from
    """

    cell: torch.Tensor
    counts: torch.Tensor | None
    num_cells: int
    points_shape: tuple[int, int, int, int, int]

    def to(self, device: torch.device | str) -> "PoolIndex":
        counts = None if self.counts is None else self.counts.to(device)
        return PoolIndex(self.cell.to(device), counts, self.num_cells, self.points_shape)


class VoxelPooling(nn.Module):
    """Sum or mean of the frustum features falling into each BEV cell.

    ``mode="mean"`` is what the paper describes; ``mode="sum"`` is what LSS and the official code do
    (the cumsum trick never divides by the counts). Empty cells are zero in both.
    """

    def __init__(self, grid: BevGrid, mode: Literal["mean", "sum"]):
        super().__init__()
        if mode not in ("mean", "sum"):
            raise ValueError(f"VoxelPooling mode must be 'mean' or 'sum', got {mode!r}")
        self.grid = grid
        self.mode = mode
        self.nx, self.ny, self.nz = grid.shape
        self.register_buffer("lower", torch.tensor(grid.lower, dtype=torch.float32), persistent=False)
        self.register_buffer("step", torch.tensor(grid.step, dtype=torch.float32), persistent=False)

    @torch.no_grad()
    def indices(self, points: torch.Tensor) -> PoolIndex:
        """The PoolIndex of ego-frame frustum points (B, N, D, fH, fW, 3), metres."""
        assert points.dim() == 6 and points.shape[-1] == 3, f"points {tuple(points.shape)}"
        batch = points.shape[0]
        lower = self.lower.to(points.dtype)
        step = self.step.to(points.dtype)
        cells = torch.floor((points - lower) / step).long()                 # (B, N, D, fH, fW, 3)
        ix, iy, iz = cells.unbind(-1)                                          # each (B, N, D, fH, fW)
        inside = ((ix >= 0) & (ix < self.nx) & (iy >= 0) & (iy < self.ny)
                  & (iz >= 0) & (iz < self.nz))
        b = torch.arange(batch, device=points.device).view(batch, 1, 1, 1, 1)
        num_cells = batch * self.nx * self.ny * self.nz
        flat = ((b * self.nx + ix) * self.ny + iy) * self.nz + iz
        flat = torch.where(inside, flat, torch.full_like(flat, num_cells)).reshape(-1)   # (P,)
        counts = None
        if self.mode == "mean":
            counts = torch.bincount(flat, minlength=num_cells + 1)[:num_cells].float()
        return PoolIndex(flat, counts, num_cells, tuple(points.shape[:5]))

    def forward(self, features: torch.Tensor, index: PoolIndex) -> torch.Tensor:
        """Pool features (B, N, D, fH, fW, C) into (B, C * nz, nx, ny) (layout: module docstring),
        float32 for half-precision features, else their dtype."""
        assert tuple(features.shape[:5]) == index.points_shape, \
            f"features {tuple(features.shape)} vs index of points {index.points_shape}"
        batch, channels = features.shape[0], features.shape[-1]
        # Sums of hundreds of points lose whole units in bf16/fp16: accumulate in >= float32.
        accumulate = torch.promote_types(features.dtype, torch.float32)
        flat = features.reshape(-1, channels).to(accumulate)                         # (P, C)
        # Out-of-grid points are summed into one extra discard row, cut off below: cheaper than
        # gathering the kept points first, since nearly all frustum points are inside the grid.
        pooled = flat.new_zeros(index.num_cells + 1, channels)
        pooled = pooled.index_add(0, index.cell, flat)[:-1]                   # (B*nx*ny*nz, C)
        if self.mode == "mean":
            pooled = pooled / index.counts.to(pooled.dtype).clamp(min=1.0).unsqueeze(1)
        return _to_bev_layout(pooled, batch, self.nx, self.ny, self.nz)


def _to_bev_layout(pooled: torch.Tensor, batch: int, nx: int, ny: int, nz: int) -> torch.Tensor:
    """Cell rows (B*nx*ny*nz, C) in flat-cell order -> (B, C * nz, nx, ny)."""
    channels = pooled.shape[1]
    pooled = pooled.view(batch, nx, ny, nz, channels)                        # (B, nx, ny, nz, C)
    pooled = pooled.permute(0, 4, 3, 1, 2)                                   # (B, C, nz, nx, ny)
    # contiguous(): the permuted view would be channels-last in memory, which silently switches
    # the decoder's convolutions to channels-last kernels.
    return pooled.reshape(batch, channels * nz, nx, ny).contiguous()         # (B, C*nz, nx, ny)


class _CumsumTrick(torch.autograd.Function):
    """LSS's "cumsum trick": per-run sums of rank-sorted rows without a scatter.

    forward(rows (P, C) sorted by rank, ranks (P,) sorted) -> (sums (R, C), run ranks (R,)), one row
    per run of equal ranks. Backward hands every point its run's output gradient.
    """

    @staticmethod
    def forward(ctx, rows: torch.Tensor, ranks: torch.Tensor):
        cumulative = rows.cumsum(0)                                                  # (P, C)
        last = torch.ones_like(ranks, dtype=torch.bool)                              # (P,)
        last[:-1] = ranks[1:] != ranks[:-1]
        cumulative, run_ranks = cumulative[last], ranks[last]                   # (R, C), (R,)
        sums = torch.cat([cumulative[:1], cumulative[1:] - cumulative[:-1]])         # (R, C)
        ctx.save_for_backward(last)
        ctx.mark_non_differentiable(run_ranks)
        return sums, run_ranks

    @staticmethod
    def backward(ctx, grad_sums: torch.Tensor, grad_ranks: torch.Tensor | None):
        (last,) = ctx.saved_tensors
        # Run k's members see k run ends strictly before them; its last member counts its own.
        run_of_point = torch.cumsum(last, 0) - last.long()                           # (P,)
        return grad_sums[run_of_point], None


def cumsum_pool_reference(features: torch.Tensor, points: torch.Tensor, grid: BevGrid) -> torch.Tensor:
    """Sum pooling by LSS's sort + cumsum trick, written from the LSS paper's description.

    features (B, N, D, fH, fW, C), ego-frame points (B, N, D, fH, fW, 3) -> (B, C * nz, nx, ny),
    the same as ``VoxelPooling(grid, "sum")`` (floor cells, same layout). It recomputes the cells and
    the sort on every call, as LSS does; it is the reference for the tests and the benchmark.
    """
    batch, channels = features.shape[0], features.shape[-1]
    nx, ny, nz = grid.shape
    lower = torch.tensor(grid.lower, dtype=points.dtype, device=points.device)
    step = torch.tensor(grid.step, dtype=points.dtype, device=points.device)
    cells = torch.floor((points - lower) / step).long().reshape(-1, 3)               # (P, 3)
    b = torch.arange(batch, device=points.device).repeat_interleave(points[0, ..., 0].numel())
    inside = ((cells >= 0) & (cells < torch.tensor([nx, ny, nz], device=points.device))).all(1)
    rows = features.reshape(-1, channels)[inside]                                    # (P', C)
    cells, b = cells[inside], b[inside]
    ranks = ((b * nx + cells[:, 0]) * ny + cells[:, 1]) * nz + cells[:, 2]           # (P',)
    order = ranks.argsort()
    sums, run_ranks = _CumsumTrick.apply(rows[order], ranks[order])                  # (R, C), (R,)
    pooled = sums.new_zeros(batch * nx * ny * nz, channels)
    pooled = pooled.index_put((run_ranks,), sums)                              # (B*nx*ny*nz, C)
    return _to_bev_layout(pooled, batch, nx, ny, nz)
