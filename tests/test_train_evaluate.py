"""Evaluation metrics on hand-made tensors: dataset-level IoU, unlabelled classes, near/mid/far
masks, depth CEE; checkpoint atomicity and RNG round trip."""
from __future__ import annotations

import random

import numpy as np
import pytest
import torch

import dualcross.train.checkpoint as checkpoint_module
from dualcross.config import GridConfig
from dualcross.evaluate import IouTotals, depth_ce_totals, picture_indices, region_masks
from dualcross.model.network import NetOutput
from dualcross.train.checkpoint import load_checkpoint, restore, save_checkpoint

PAPER_GRID = GridConfig((-50.0, 50.0, 0.5), (-50.0, 50.0, 0.5), (-10.0, 10.0, 20.0), (4.0, 45.0, 1.0), 8)
SMALL_GRID = GridConfig((-2.0, 2.0, 1.0), (-2.0, 2.0, 1.0), (-10.0, 10.0, 20.0), (4.0, 45.0, 1.0), 8)


def logits_of(pred: np.ndarray) -> torch.Tensor:
    return torch.tensor(np.where(pred, 3.0, -3.0), dtype=torch.float32)


def test_iou_is_sum_of_intersections_over_sum_of_unions_not_a_mean_of_samples():
    # Sample 0: pred = gt = 1 cell -> IoU 1. Sample 1: pred 1 cell, gt 3 other cells -> IoU 0.
    pred = np.zeros((2, 1, 4, 4), bool)
    gt = np.zeros((2, 1, 4, 4), bool)
    pred[0, 0, 0, 0] = gt[0, 0, 0, 0] = True
    pred[1, 0, 3, 3] = True
    gt[1, 0, 1, 1:4] = True
    totals = IouTotals(["vehicle"], region_masks(SMALL_GRID, (1.0, 2.0)))
    totals.update(logits_of(pred), torch.tensor(gt, dtype=torch.float32), torch.ones(2, 1, dtype=torch.bool))
    iou = totals.iou()["iou"]["vehicle"]
    assert iou == pytest.approx(1 / (1 + 4))            # Sigma I / Sigma U = 1 / 5
    assert iou != pytest.approx((1.0 + 0.0) / 2)        # the mean of per-sample IoUs would be 0.5


def test_threshold_is_probability_one_half():
    totals = IouTotals(["road"], region_masks(SMALL_GRID, (1.0, 2.0)))
    logits = torch.tensor([[[[0.01, -0.01, 0.0, 5.0]] * 4]])                # (1, 1, 4, 4)
    gt = torch.ones(1, 1, 4, 4)
    totals.update(logits, gt, torch.ones(1, 1, dtype=torch.bool))
    assert totals.iou()["iou"]["road"] == pytest.approx(8 / 16)           # p > 0.5 strictly


def test_unlabelled_samples_are_left_out_of_their_class():
    pred = np.ones((2, 2, 4, 4), bool)
    gt = np.ones((2, 2, 4, 4), bool)
    gt[1, 1] = False                                                       # e.g. Lyft road: no label
    valid = torch.tensor([[True, True], [True, False]])
    totals = IouTotals(["vehicle", "road"], region_masks(SMALL_GRID, (1.0, 2.0)))
    totals.update(logits_of(pred), torch.tensor(gt, dtype=torch.float32), valid)
    assert totals.iou()["iou"] == {"vehicle": 1.0, "road": 1.0}
    none = IouTotals(["road"], region_masks(SMALL_GRID, (1.0, 2.0)))
    none.update(logits_of(pred[:, 1:]), torch.tensor(gt[:, 1:], dtype=torch.float32),
                torch.zeros(2, 1, dtype=torch.bool))
    assert none.iou()["iou"]["road"] is None and none.iou()["iou_mean"] is None


def test_near_mid_far_are_the_official_square_masks_on_the_paper_grid():
    near, mid, far = region_masks(PAPER_GRID, (15.0, 30.0))
    assert near.sum() == 60 * 60 and mid.sum() == 120 * 120 - 60 * 60 and far.sum() == 200 * 200 - 120 * 120
    assert near[70:130, 70:130].all() and not near[69, 100] and mid[69, 100]
    assert mid[40:160, 40].all() and far[39, 100] and not (near & mid).any()


def test_region_iou_counts_only_cells_of_the_region():
    pred = np.zeros((1, 1, 4, 4), bool)
    gt = np.zeros((1, 1, 4, 4), bool)
    gt[0, 0, 1:3, 1:3] = True          # the 4 centre cells (|x|, |y| < 1 m): near
    pred[0, 0, 1:3, 1:3] = True
    pred[0, 0, 0, 0] = True            # a false positive in the corner: not near
    totals = IouTotals(["vehicle"], region_masks(SMALL_GRID, (1.0, 2.0)))
    totals.update(logits_of(pred), torch.tensor(gt, dtype=torch.float32), torch.ones(1, 1, dtype=torch.bool))
    out = totals.iou()
    assert out["iou_near"]["vehicle"] == 1.0 and out["iou_mid"]["vehicle"] == 0.0
    assert out["iou"]["vehicle"] == pytest.approx(4 / 5) and out["iou_far"]["vehicle"] is None


def test_depth_cee_is_the_mean_cross_entropy_over_lidar_cells():
    d = 4
    logits = torch.zeros(1, 1, d, 1, 2)                                    # uniform prediction
    gt = torch.zeros(1, 1, d, 1, 2)
    gt[0, 0, 1, 0, 0] = 1.0                                                # one LiDAR cell, one-hot
    output = NetOutput(torch.zeros(1, 1, 2, 2), torch.zeros(1, 1, 1, 1), logits, torch.zeros(1, 1, 1, 1))
    batch = type("B", (), {"depth_gt": gt, "depth_valid": torch.tensor([[[[True, False]]]])})()
    total, cells = depth_ce_totals(output, batch)
    assert cells == 1 and total == pytest.approx(np.log(d))


def test_picture_indices_spread_over_the_split():
    assert picture_indices(10, 3) == [0, 4, 9]
    assert picture_indices(2, 5) == [0, 1] and picture_indices(0, 3) == []


# --------------------------------------------------------------------------------------------
# Checkpoints
# --------------------------------------------------------------------------------------------

def test_checkpoint_round_trip_restores_model_optimizer_step_and_rng(tmp_path):
    model = torch.nn.Linear(3, 2)
    optimizer = torch.optim.Adam(model.parameters())
    model(torch.randn(4, 3)).sum().backward()
    optimizer.step()
    torch.manual_seed(5), np.random.seed(6), random.seed(7)
    save_checkpoint(tmp_path / "c.pt", model, optimizer, 11, {"seed": 0}, "abc", {"window": {}})
    expected = (torch.rand(2), np.random.rand(2), random.random())
    fresh, fresh_opt = torch.nn.Linear(3, 2), None
    fresh_opt = torch.optim.Adam(fresh.parameters())
    state = load_checkpoint(tmp_path / "c.pt")
    assert restore(state, fresh, fresh_opt) == 11 and state["fingerprint"] == "abc"
    assert all(torch.equal(a, b) for a, b in zip(model.state_dict().values(), fresh.state_dict().values()))
    assert fresh_opt.state_dict()["state"][0]["step"] == 1
    got = (torch.rand(2), np.random.rand(2), random.random())
    assert torch.equal(got[0], expected[0]) and np.array_equal(got[1], expected[1]) and got[2] == expected[2]


def test_a_crash_while_writing_leaves_the_previous_checkpoint(tmp_path, monkeypatch):
    model = torch.nn.Linear(2, 1)
    optimizer = torch.optim.Adam(model.parameters())
    path = tmp_path / "c.pt"
    save_checkpoint(path, model, optimizer, 1, {}, "fp")

    def dying_save(obj, f):
        open(f, "wb").write(b"half a checkpoint")
        raise KeyboardInterrupt                              # killed mid-write
    monkeypatch.setattr(checkpoint_module.torch, "save", dying_save)
    with pytest.raises(KeyboardInterrupt):
        save_checkpoint(path, model, optimizer, 2, {}, "fp")
    monkeypatch.undo()
    assert load_checkpoint(path)["step"] == 1


def test_stored_params_of_an_older_schema_still_load():
    import dataclasses

    from dualcross.config import ConfigError, load
    from dualcross.train.run import stored_params
    from tests.conftest import REPO
    current = load(REPO / "params.yaml")
    raw = dataclasses.asdict(current)
    raw["train"]["retired_knob"] = 3                                  # a key the schema lost
    del raw["eval"]["pictures"]                                      # a key the schema gained
    raw["lambda_T"] = 0.25                                           # what the run was trained with
    params = stored_params(raw, current, "checkpoint")
    assert params.lambda_T == 0.25 and params.eval.pictures == current.eval.pictures
    with pytest.raises(ConfigError, match="retired_knob"):
        stored_params(raw, None, "checkpoint")
