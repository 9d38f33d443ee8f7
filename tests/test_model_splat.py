"""Voxel pooling against a plain loop, the cumsum trick, the floor fix and a known BEV cell."""
from __future__ import annotations

import math

import numpy as np
import pytest
import torch

from dualcross.geometry import BevGrid, apply, camera_rotation, invert, project, transform_matrix
from dualcross.model.lift import frustum_to_ego
from dualcross.model.splat import VoxelPooling, cumsum_pool_reference

TINY = BevGrid(xbound=(-2.0, 2.0, 1.0), ybound=(-1.5, 1.5, 0.5), zbound=(-1.0, 1.0, 1.0))
PAPER = BevGrid(xbound=(-50.0, 50.0, 0.5), ybound=(-50.0, 50.0, 0.5), zbound=(-10.0, 10.0, 20.0))


def loop_pool(features: torch.Tensor, points: torch.Tensor, grid: BevGrid, mode: str) -> torch.Tensor:
    """Point by point: out[b, c * nz + iz, ix, iy] += feature; mean divides by the cell's count."""
    nx, ny, nz = grid.shape
    batch, channels = features.shape[0], features.shape[-1]
    out = torch.zeros(batch, channels * nz, nx, ny, dtype=features.dtype)
    counts = torch.zeros(batch, 1, nz, nx, ny, dtype=features.dtype)
    lower, step = grid.lower, grid.step
    channel_ids = torch.arange(channels) * nz
    for b, n, d, h, w in np.ndindex(*features.shape[:5]):
        x, y, z = points[b, n, d, h, w].tolist()
        ix, iy, iz = (math.floor((v - lo) / s) for v, lo, s in zip((x, y, z), lower, step))
        if not (0 <= ix < nx and 0 <= iy < ny and 0 <= iz < nz):
            continue
        out[b, channel_ids + iz, ix, iy] = out[b, channel_ids + iz, ix, iy] + features[b, n, d, h, w]
        counts[b, 0, iz, ix, iy] += 1
    if mode == "mean":
        per_channel = counts.clamp(min=1).expand(batch, channels, nz, nx, ny)
        out = out / per_channel.reshape(batch, channels * nz, nx, ny)
    return out


def tiny_case(seed: int = 0) -> tuple[torch.Tensor, torch.Tensor]:
    generator = torch.Generator().manual_seed(seed)
    shape = (2, 2, 3, 2, 3)                                                  # (B, N, D, fH, fW)
    # Uniform over a box larger than TINY so that some points fall outside on every axis.
    points = (torch.rand(*shape, 3, generator=generator, dtype=torch.float64) * 2 - 1)
    points = points * torch.tensor([2.8, 2.2, 1.4], dtype=torch.float64)    # (B, N, D, fH, fW, 3)
    features = torch.randn(*shape, 5, generator=generator, dtype=torch.float64)
    return features, points


@pytest.mark.parametrize("mode", ["sum", "mean"])
def test_index_pooling_matches_loop_forward_and_backward(mode: str):
    features, points = tiny_case()
    pool = VoxelPooling(TINY, mode)
    index = pool.indices(points)
    inside = (index.cell < index.num_cells).sum().item()
    assert 0 < inside < index.cell.numel()        # the case exercises both kept and dropped points
    grad_out = torch.randn(2, 5 * 2, 4, 6, dtype=torch.float64, generator=torch.Generator().manual_seed(1))

    ours = features.clone().requires_grad_(True)
    out = pool(ours, index)
    assert out.shape == (2, 5 * 2, 4, 6)
    (out * grad_out).sum().backward()

    theirs = features.clone().requires_grad_(True)
    expected = loop_pool(theirs, points, TINY, mode)
    (expected * grad_out).sum().backward()

    torch.testing.assert_close(out, expected)
    torch.testing.assert_close(ours.grad, theirs.grad)
    assert out.abs().sum() > 0 and ours.grad.abs().sum() > 0


def test_cached_index_is_reused_for_new_features():
    features, points = tiny_case()
    pool = VoxelPooling(TINY, "mean")
    index = pool.indices(points)
    for scale in (1.0, -3.0):
        torch.testing.assert_close(pool(features * scale, index),
                                   loop_pool(features * scale, points, TINY, "mean"))


def test_cumsum_reference_matches_index_pooling():
    features, points = tiny_case(seed=3)
    pool = VoxelPooling(TINY, "sum")
    grad_out = torch.randn(2, 10, 4, 6, dtype=torch.float64, generator=torch.Generator().manual_seed(4))

    ours = features.clone().requires_grad_(True)
    (pool(ours, pool.indices(points)) * grad_out).sum().backward()
    reference = features.clone().requires_grad_(True)
    out = cumsum_pool_reference(reference, points, TINY)
    (out * grad_out).sum().backward()

    torch.testing.assert_close(out, pool(features, pool.indices(points)))
    torch.testing.assert_close(reference.grad, ours.grad)
    # The custom backward must also agree with finite differences.
    small = features[:1, :1].clone().requires_grad_(True)
    assert torch.autograd.gradcheck(lambda f: cumsum_pool_reference(f, points[:1, :1], TINY), (small,))


def test_point_just_below_lower_bound_is_dropped_not_put_in_cell_0():
    pool = VoxelPooling(PAPER, "sum")
    dx = PAPER.xbound[2]
    points = torch.tensor([[-50.0 - 0.25 * dx, 0.1, 0.0],      # truncation would give ix = 0
                           [-50.0 + 0.25 * dx, 0.1, 0.0],      # really in ix = 0
                           [0.1, -50.0 - 0.25 * dx, 0.0],      # same on y
                           [0.1, 0.1, -10.0 - 0.25 * 20.0]])   # and on z
    points = points.view(1, 1, 4, 1, 1, 3)                                   # (B, N, D, fH, fW, 3)
    index = pool.indices(points)
    assert index.cell.tolist()[0] == index.num_cells
    assert index.cell.tolist()[2:] == [index.num_cells] * 2
    # The truncating index that LSS used would have kept the first point, in cell 0.
    assert int(((points[0, 0, 0, 0, 0] - pool.lower) / pool.step).long()[0]) == 0
    features = torch.tensor([1.0, 10.0, 100.0, 1000.0]).view(1, 1, 4, 1, 1, 1)
    out = pool(features, index)
    assert out[0, 0, 0, 100] == 10.0 and out.sum() == 10.0
    assert cumsum_pool_reference(features, points, PAPER).sum() == 10.0


def test_known_ego_point_lands_in_known_cell():
    pool = VoxelPooling(PAPER, "mean")
    # ix = floor((10.3 + 50) / 0.5) = 120, iy = floor((-4.7 + 50) / 0.5) = 90.
    points = torch.tensor([10.3, -4.7, 0.5]).view(1, 1, 1, 1, 1, 3).repeat(2, 1, 1, 1, 1, 1)
    features = torch.tensor([[2.0, 3.0], [5.0, 7.0]]).view(2, 1, 1, 1, 1, 2)
    out = pool(features, pool.indices(points))
    assert out.shape == (2, 2, 200, 200) and out.is_contiguous()
    nonzero = out.nonzero().tolist()
    assert nonzero == [[0, 0, 120, 90], [0, 1, 120, 90], [1, 0, 120, 90], [1, 1, 120, 90]]
    assert out[1, :, 120, 90].tolist() == [5.0, 7.0]
    assert PAPER.cell_of(np.array([[10.3, -4.7, 0.5]])).tolist() == [[120, 90, 0]]


def test_pixel_and_depth_of_a_known_point_pool_into_its_cell():
    # A point 1 m left of the rear camera's axis, 20 m behind it: lifted from its own pixel and depth.
    ego_T_cam = transform_matrix((-1.0, 0.0, 1.5), camera_rotation(np.pi))
    k = np.array([[800.0, 0.0, 640.0], [0.0, 800.0, 360.0], [0.0, 0.0, 1.0]])
    ego_point = np.array([[-21.1, -1.1, 0.2]])
    uvd = project(k, apply(invert(ego_T_cam), ego_point))
    frustum = torch.tensor(uvd, dtype=torch.float64).view(1, 1, 1, 3)
    as_batch = [torch.tensor(a, dtype=torch.float64)[None, None]
                for a in (k, ego_T_cam, np.eye(3), np.zeros(3))]
    points = frustum_to_ego(frustum, *as_batch)                             # (1, 1, 1, 1, 1, 3)
    pool = VoxelPooling(PAPER, "sum")
    out = pool(torch.ones(1, 1, 1, 1, 1, 1, dtype=torch.float64), pool.indices(points))
    # ix = floor((-21.1 + 50) / 0.5) = 57, iy = floor((-1.1 + 50) / 0.5) = 97.
    assert out.nonzero().tolist() == [[0, 0, 57, 97]]


def test_z_slices_are_channel_major():
    grid = BevGrid(xbound=(0.0, 1.0, 1.0), ybound=(0.0, 1.0, 1.0), zbound=(0.0, 2.0, 1.0))
    points = torch.tensor([[0.5, 0.5, 0.5], [0.5, 0.5, 1.5]]).view(1, 1, 2, 1, 1, 3)
    features = torch.tensor([[1.0, 2.0], [10.0, 20.0]]).view(1, 1, 2, 1, 1, 2)  # (c0, c1) per point
    pool = VoxelPooling(grid, "sum")
    out = pool(features, pool.indices(points))
    # Channel c * nz + iz: (c0, z0), (c0, z1), (c1, z0), (c1, z1).
    assert out.view(-1).tolist() == [1.0, 10.0, 2.0, 20.0]


def test_half_precision_features_are_summed_in_float32():
    # 301 ones in one cell: bf16 has a spacing of 2 between 256 and 512, so neither a bf16 running
    # sum (stuck at 256) nor a bf16 output can hold 301.
    points = torch.full((1, 1, 301, 1, 1, 3), 0.25)
    pool = VoxelPooling(TINY, "sum")
    out = pool(torch.ones(1, 1, 301, 1, 1, 2, dtype=torch.bfloat16), pool.indices(points))
    assert out.dtype == torch.float32 and out.max().item() == 301.0


def test_unknown_mode_is_rejected():
    with pytest.raises(ValueError, match="mode"):
        VoxelPooling(TINY, "max")
