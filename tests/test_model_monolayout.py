"""MonoLayout: an ego cell straight ahead of a camera samples the middle of its layout's column
axis at the known row; cells behind or outside the field of view take nothing from it; a hot
layout cell lands in the known ego cell; the adversarial layout prior's gradient reversal; shapes
and a training step with L_adv."""
from __future__ import annotations

import numpy as np
import torch

from dualcross.model.monolayout import LAYOUT_CELLS, MonoLayoutNet
from tests.test_model_network import CFG, FINAL_DIM, GRID, make_batch
from tests.test_train_loop import Recorder


def net() -> MonoLayoutNet:
    torch.manual_seed(0)
    return MonoLayoutNet(CFG, GRID, FINAL_DIM, 2)


def cell(x: float, y: float) -> tuple[int, int]:
    return int((x - GRID.xbound[0]) / GRID.xbound[2]), int((y - GRID.ybound[0]) / GRID.ybound[2])


def test_a_cell_ahead_of_the_front_camera_samples_its_known_layout_position():
    batch = make_batch(cams=1)                            # front camera at (1, 0, 1.5), yaw 0
    model = net()
    grid, covered = model.sampling_grid(batch)
    ix, iy = cell(11.2, 0.2)                              # centre (11.5, 0.5): 10.5 m ahead, 0.5 m left
    gx, gy = grid[0, ix, iy].tolist()
    r = model.range                                       # 25 m
    assert abs(gy - (2 * 10.5 / r - 1)) < 1e-5 and abs(gx - (-0.5 / (r / 2))) < 1e-5
    assert covered[0, 0, ix, iy]
    assert not covered[0, 0, cell(-5.0, 0.0)[0], cell(-5.0, 0.0)[1]]              # behind
    assert not covered[0, 0, cell(3.0, 10.0)[0], cell(3.0, 10.0)[1]]              # 2 m ahead, 10 m left: outside the FOV


def test_a_hot_layout_cell_lands_in_its_ego_cell_through_the_extrinsics():
    batch = make_batch(cams=2)                            # front and front-left (yaw 55 deg)
    model = net()
    layouts = torch.zeros(2, 1, LAYOUT_CELLS, LAYOUT_CELLS)
    # left camera's layout cell: row = forward bin, column = lateral bin; the layout's centre column
    row, col = 12, LAYOUT_CELLS // 2
    layouts[1, 0, row, col] = 1.0
    bev = model.compose(layouts, batch)[0, 0]             # (X, Y)
    forward = (row + 0.5) / LAYOUT_CELLS * model.range
    lateral = -((col + 0.5) / LAYOUT_CELLS * model.range - model.range / 2)      # columns run left -> right
    yaw = np.deg2rad(55.0)
    x = 1.0 + forward * np.cos(yaw) - lateral * np.sin(yaw)
    y = 0.0 + forward * np.sin(yaw) + lateral * np.cos(yaw)
    peak = np.unravel_index(int(bev.argmax()), bev.shape)
    assert abs(peak[0] - cell(x, y)[0]) <= 1 and abs(peak[1] - cell(x, y)[1]) <= 1
    assert bev.sum() > 0 and bev[:, :25].sum() == 0       # nothing on the right-hand side (y < 0)


def test_the_layout_prior_trains_the_discriminator_and_reverses_into_the_network():
    from dualcross.train.objective import LossWeights, TrainedModel, build_heads, layout_term
    model = net()
    weights = LossWeights(T=0, dp=0, D1=0, D2=0, adv=0.01)
    heads = build_heads(model, CFG, weights)
    assert list(heads.discriminators) == ["adv"]
    trained = TrainedModel(model, heads)
    batch = make_batch(cams=2)
    batch.bev[:, 0, 30:35, 20:30] = 1.0
    out = model(batch)
    loss = layout_term(heads, out, batch)
    loss.backward()
    d = heads.discriminators["adv"].net[0].weight.grad
    g = model.decoder.head.weight.grad if hasattr(model.decoder, "head") else next(
        p.grad for p in model.decoder.parameters() if p.grad is not None)
    assert d is not None and d.abs().sum() > 0 and g is not None and g.abs().sum() > 0
    # the reversal: the network's gradient is the negative of the discriminator loss's gradient on the fake side
    model.zero_grad()
    heads.zero_grad()
    heads.set_coefficient(0.0)
    out = model(batch)
    layout_term(heads, out, batch).backward()
    assert all(p.grad is None or p.grad.abs().sum() == 0 for p in model.decoder.parameters())
    assert isinstance(trained, torch.nn.Module)


def test_monolayout_shapes_and_a_training_step_on_the_smoke_world(smoke_world, tmp_path):
    from dualcross.config import load
    from dualcross.train.loop import train
    from dualcross.train.run import prepare
    batch = make_batch(batch=2, cams=3)
    out = net()(batch)
    assert out.logits.shape == (2, 2, 50, 50) and out.depth_logits is None and out.image_feature.shape[0] == 6
    params = load(smoke_world.params)
    setup, info = prepare(params, "monolayout", "day2night", smoke_world.splits, smoke_world.cache,
                          tmp_path / "run", seed=0)
    assert info["network"] == "monolayout" and setup.weights.adv == params.lambda_adv

    log = Recorder()
    assert train(setup, log, stop_after=2).steps == 2 and {"L_GT", "L_adv"} <= set(log.rows[-1][1])
    assert np.isfinite(log.rows[-1][1]["L_adv"])
