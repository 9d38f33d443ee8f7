"""OFT: a known ego point to its known pixel and feature cell (and back through the lift's
un-projection), voxel features against a plain loop over voxels and cameras (forward and
backward), which voxels
a camera sees, the voxel feature of a hot image cell, shapes, and a training step."""
from __future__ import annotations

import numpy as np
import pytest
import torch

from dualcross.geometry import BevGrid
from dualcross.model.lift import frustum_to_ego
from dualcross.model.oft import OftNet, project
from tests.test_model_network import CFG, FINAL_DIM, GRID, make_batch
from tests.test_train_loop import Recorder

STRIDE = 8


def test_a_known_ego_point_lands_on_its_known_pixel_and_feature_cell():
    batch = make_batch(cams=1)
    # front camera at (1, 0, 1.5) looking along +x: the point (21, 2, 1.5) is 20 m ahead, 2 m left
    point = torch.tensor([[21.0, 2.0, 1.5]], dtype=torch.float64)
    f, depth = project(point, batch.intrinsics.double(), batch.ego_T_cam.double(), batch.post_rot.double(),
                       batch.post_tran.double(), STRIDE)
    u, v = 1266.0 * (-2.0 / 20.0) + 816.0, 491.0                               # native pixel: 689.4, 491
    scale = FINAL_DIM[1] / 1600.0
    aug_u = scale * u + 0.5 * scale - 0.5
    aug_v = scale * v + 0.5 * scale - 0.5 - (900 * scale - FINAL_DIM[0])
    assert float(depth[0, 0, 0]) == pytest.approx(20.0)
    np.testing.assert_allclose(f[0, 0, 0].numpy(), [(aug_u + 0.5) / STRIDE, (aug_v + 0.5) / STRIDE], atol=1e-9)
    # feature cell (row 4, col 8): the lift puts its centre at 20 m back onto the same ray
    col, row = int(f[0, 0, 0, 0]), int(f[0, 0, 0, 1])
    centre = torch.tensor([[[[(col + 0.5) * STRIDE - 0.5, (row + 0.5) * STRIDE - 0.5, 20.0]]]], dtype=torch.float64)
    ego = frustum_to_ego(centre, batch.intrinsics.double(), batch.ego_T_cam.double(), batch.post_rot.double(),
                         batch.post_tran.double())[0, 0, 0, 0, 0]
    back, _ = project(ego[None], batch.intrinsics.double(), batch.ego_T_cam.double(), batch.post_rot.double(),
                      batch.post_tran.double(), STRIDE)
    np.testing.assert_allclose(back[0, 0, 0].numpy(), [col + 0.5, row + 0.5], atol=1e-9)


def test_voxel_features_equal_a_plain_loop_over_voxels_and_cameras_forward_and_backward():
    from dualcross.config import GridConfig
    grid = GridConfig(xbound=(-10.0, 10.0, 2.0), ybound=(-10.0, 10.0, 2.0), zbound=(-10.0, 10.0, 20.0),
                      dbound=(4.0, 24.0, 2.0), stride=8)
    torch.manual_seed(0)
    model = OftNet(CFG, grid, FINAL_DIM, 2)
    batch = make_batch(batch=2, cams=2)
    fh, fw = FINAL_DIM[0] // STRIDE, FINAL_DIM[1] // STRIDE
    context = torch.randn(4, 3, fh, fw, dtype=torch.float64, requires_grad=True)
    got = model.voxel_features(context, batch)                                 # (B, C*Z, X, Y)
    boxes, seen = model.voxel_boxes(batch)
    nx, ny, nz = 10, 10, 4
    want = torch.zeros(2, 3, nz, nx, ny, dtype=torch.float64)
    for b in range(2):
        for v in range(nx * ny * nz):
            ix, rest = divmod(v, ny * nz)
            iy, iz = divmod(rest, nz)
            reads = [context[b * 2 + c, :, boxes[b, c, v, 1]:boxes[b, c, v, 3], boxes[b, c, v, 0]:boxes[b, c, v, 2]]
                     .mean(dim=(-1, -2)) for c in range(2) if seen[b, c, v]]
            if reads:
                want[b, :, iz, ix, iy] = torch.stack(reads).mean(0)
    want = want.flatten(1, 2)
    assert seen.any() and not seen.all()
    close = dict(rtol=1e-4, atol=1e-5)                                         # the op sums in float32
    torch.testing.assert_close(got, want, **close)
    weights = torch.randn(got.shape, dtype=torch.float64)
    g1, = torch.autograd.grad((got * weights).sum(), context)
    g2, = torch.autograd.grad((want * weights).sum(), context)
    torch.testing.assert_close(g1, g2, **close)


def net() -> OftNet:
    torch.manual_seed(0)
    return OftNet(CFG, GRID, FINAL_DIM, 2)


def test_the_front_camera_sees_the_voxels_ahead_not_behind():
    batch = make_batch(cams=1)
    boxes, seen = net().voxel_boxes(batch)
    grid = BevGrid(GRID.xbound, GRID.ybound, GRID.zbound)
    nx, ny, _ = grid.shape
    seen = seen.reshape(nx, ny, -1)
    ix, iy = int((20.0 + 25.0) / 1.0), int((0.0 + 25.0) / 1.0)               # 20 m ahead, on the axis
    assert seen[ix, iy].all() and not seen[int((-10.0 + 25.0) / 1.0), iy].any()   # behind: never
    b = boxes.reshape(nx, ny, -1, 4)[ix, iy]
    assert ((b[:, 2] > b[:, 0]) & (b[:, 3] > b[:, 1])).all()
    assert (b[:, :2] >= 0).all() and (b[:, 2] <= FINAL_DIM[1] // STRIDE).all() and (b[:, 3] <= FINAL_DIM[0] // STRIDE).all()


def test_a_hot_image_cell_reaches_the_voxels_that_project_onto_it():
    batch = make_batch(cams=1)
    model = net()
    fh, fw = FINAL_DIM[0] // STRIDE, FINAL_DIM[1] // STRIDE
    context = torch.zeros(1, CFG.context_channels, fh, fw)
    point = torch.tensor([[21.0, 2.0, 0.5]])
    f, _ = project(point.double(), batch.intrinsics.double(), batch.ego_T_cam.double(), batch.post_rot.double(),
                   batch.post_tran.double(), STRIDE)
    col, row = int(f[0, 0, 0, 0]), int(f[0, 0, 0, 1])
    context[0, 0, row, col] = 1.0
    bev = model.voxel_features(context, batch)                                 # (1, C*Z, X, Y), channel-major
    nz = bev.shape[1] // CFG.context_channels
    voxels = bev.reshape(1, CFG.context_channels, nz, *bev.shape[-2:])[0]     # (C, Z, X, Y)
    channel0 = voxels[0]
    ix, iy, iz = int(21.0 + 25.0), int(2.0 + 25.0), int((0.5 + 1.0) / 1.0)
    assert channel0[iz, ix, iy] > 0
    assert channel0[:, :25].abs().sum() == 0                                   # nothing behind the camera
    assert voxels[1:].abs().sum() == 0


def test_oft_shapes_gradients_and_the_discriminator_sizes():
    batch = make_batch(batch=2, cams=3)
    model = net()
    out = model(batch)
    assert out.logits.shape == (2, 2, 50, 50) and out.depth_logits is None
    assert out.bev_feature.shape[1] == model.bev_feature_channels
    assert out.image_feature.shape[:2] == (6, model.image_feature_channels)
    out.logits.sum().backward()
    assert all(p.grad is not None for p in model.encoder.parameters() if p.requires_grad)


def test_oft_trains_a_step_on_the_smoke_world(smoke_world, tmp_path):
    from dualcross.config import load
    from dualcross.train.loop import train
    from dualcross.train.run import prepare
    params = load(smoke_world.params)
    setup, info = prepare(params, "oft", "day2night", smoke_world.splits, smoke_world.cache, tmp_path / "run", seed=0)
    assert info["network"] == "oft"

    log = Recorder()
    assert train(setup, log, stop_after=2).steps == 2 and np.isfinite(log.rows[-1][1]["L_GT"])
