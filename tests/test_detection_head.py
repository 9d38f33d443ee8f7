"""The centre-heatmap detection head: a known box to its known cell, targets decoded back to the
boxes, the focal loss against a plain loop, a few training steps, and the whole chain labels ->
targets -> decoded boxes -> submission -> the devkit's DetectionEval scoring as the ground truth."""
from __future__ import annotations

import math

import numpy as np
import pytest
import torch

from dualcross.detection.centerhead import (BOX_DIM, CenterHead, decode, encode, focal_loss, gaussian_radius,
                                            loss)
from dualcross.geometry import BevGrid

GRID = BevGrid((-25.0, 25.0, 0.5), (-25.0, 25.0, 0.5), (-10.0, 10.0, 20.0))
CLASSES = ["car", "pedestrian"]


def sample(centres, sizes, yaws, velocities, names) -> dict:
    return {"centre": np.asarray(centres, float), "size": np.asarray(sizes, float), "yaw": np.asarray(yaws, float),
            "velocity": np.asarray(velocities, float), "names": list(names)}


def perfect_output(targets, num_classes: int) -> dict[str, torch.Tensor]:
    """The head output that decodes to the targets: heat logits of the target heat, the box
    targets written at their centre cells."""
    heat = targets.heatmap
    logits = torch.where(heat >= 1, torch.full_like(heat, 20.0),
                         torch.where(heat <= 0, torch.full_like(heat, -20.0),
                                     torch.log(heat.clamp(1e-6, 1 - 1e-6) / (1 - heat.clamp(1e-6, 1 - 1e-6)))))
    b, _, nx, ny = heat.shape
    box = torch.zeros(b, BOX_DIM, nx * ny)
    for i in range(b):
        for m in torch.nonzero(targets.mask[i]).flatten():
            box[i, :, targets.index[i, m]] = targets.box[i, m]
    return {"heatmap": logits, "box": box.reshape(b, BOX_DIM, nx, ny)}


def test_a_box_lands_in_its_known_cell_with_its_offset_and_peak():
    # x = 3.2 m -> (3.2 + 25) / 0.5 = 56.4 -> cell 56, offset 0.4; y = -7.9 -> 34.2 -> 34, offset 0.2
    s = sample([[3.2, -7.9, 0.8]], [[1.9, 4.5, 1.6]], [0.3], [[2.0, -1.0]], ["car"])
    t = encode([s], CLASSES, GRID)
    assert t.mask[0].sum() == 1 and int(t.index[0, 0]) == 56 * 100 + 34
    assert t.heatmap[0, 0, 56, 34] == 1.0 and t.heatmap[0, 0].max() == 1.0 and t.heatmap[0, 1].max() == 0.0
    sigma = (2 * 2 + 1) / 6                                   # radius 2 cells
    assert float(t.heatmap[0, 0, 57, 34]) == pytest.approx(math.exp(-1 / (2 * sigma ** 2)), rel=1e-6)
    assert float(t.heatmap[0, 0, 58, 35]) == pytest.approx(math.exp(-5 / (2 * sigma ** 2)), rel=1e-6)
    assert t.heatmap[0, 0, 59, 34] == 0.0                     # beyond the radius
    np.testing.assert_allclose(t.box[0, 0].numpy(), [0.4, 0.2, 0.8, math.log(1.9), math.log(4.5), math.log(1.6),
                                                     math.sin(0.3), math.cos(0.3), 2.0, -1.0], rtol=1e-5, atol=1e-5)
    # the radius: at least 2 cells, CenterNet's formula for a car at 0.5 m cells
    assert max(2, int(gaussian_radius(4.5 / 0.5, 1.9 / 0.5))) == 2


def test_boxes_off_the_grid_or_of_other_classes_get_no_target():
    s = sample([[30.0, 0.0, 0.0], [0.0, 0.0, 0.0]], [[2, 4, 1.5]] * 2, [0, 0], [[0, 0]] * 2, ["car", "truck"])
    t = encode([s], CLASSES, GRID)
    assert not t.mask.any() and t.heatmap.max() == 0


def test_the_targets_decode_back_to_the_boxes():
    s = sample([[3.2, -7.9, 0.8], [-12.3, 18.05, 0.2], [10.0, 10.0, -0.5]],
               [[1.9, 4.5, 1.6], [0.7, 0.6, 1.8], [2.1, 5.0, 1.7]], [0.3, -2.8, 3.0],
               [[2.0, -1.0], [float("nan"), float("nan")], [0.0, 4.0]], ["car", "pedestrian", "car"])
    t = encode([s, sample([], np.zeros((0, 3)), [], np.zeros((0, 2)), [])], CLASSES, GRID)
    dets = decode(perfect_output(t, len(CLASSES)), CLASSES, GRID)
    assert len(dets[1].names) == 0
    d = dets[0]
    order = [int(np.argmin(np.linalg.norm(d.centre - c, axis=1))) for c in s["centre"]]
    assert len(d.names) == 3 and [d.names[i] for i in order] == s["names"]
    np.testing.assert_allclose(d.centre[order], s["centre"], atol=1e-5)
    np.testing.assert_allclose(d.size[order], s["size"], rtol=1e-5)
    np.testing.assert_allclose(np.cos(d.yaw[order] - s["yaw"]), 1.0, atol=1e-9)
    np.testing.assert_allclose(d.velocity[order], np.nan_to_num(s["velocity"]), atol=1e-6)
    assert (d.score > 0.999).all()


def test_focal_loss_equals_a_plain_loop():
    torch.manual_seed(0)
    logits = torch.randn(2, 2, 5, 4) * 2
    target = torch.rand(2, 2, 5, 4) * 0.9
    target[0, 1, 2, 3] = target[1, 0, 0, 0] = 1.0
    total, centres = 0.0, 0
    for value, t in zip(logits.flatten().tolist(), target.flatten().tolist()):
        p = min(max(1 / (1 + math.exp(-value)), 1e-4), 1 - 1e-4)
        if t == 1.0:
            total += -math.log(p) * (1 - p) ** 2
            centres += 1
        else:
            total += -math.log(1 - p) * p ** 2 * (1 - t) ** 4
    assert float(focal_loss(logits, target)) == pytest.approx(total / centres, rel=1e-5)


def test_the_head_learns_a_fixed_batch():
    torch.manual_seed(0)
    s = sample([[3.2, -7.9, 0.8], [-12.3, 18.05, 0.2]], [[1.9, 4.5, 1.6], [0.7, 0.6, 1.8]], [0.3, -2.8],
               [[2.0, -1.0], [0.0, 0.0]], ["car", "pedestrian"])
    t = encode([s], CLASSES, GRID)
    bev = torch.randn(1, 8, 100, 100)
    head = CenterHead(8, len(CLASSES), hidden=16)
    opt = torch.optim.Adam(head.parameters(), lr=3e-3)
    first = None
    for _ in range(40):
        parts = loss(head(bev), t)
        first = first if first is not None else {k: v.item() for k, v in parts.items()}
        opt.zero_grad()
        parts["loss"].backward()
        opt.step()
    assert parts["heatmap"].item() < 0.5 * first["heatmap"] and parts["box"].item() < 0.5 * first["box"]
    out = head(bev)
    assert out["heatmap"].shape == (1, 2, 100, 100) and out["box"].shape == (1, BOX_DIM, 100, 100)


def test_decoded_ground_truth_scores_as_the_ground_truth_in_the_devkit(smoke_world, tmp_path):
    """Labels of the smoke world -> targets -> the output that decodes to them -> boxes ->
    submission -> DetectionEval: the ground truth's mAP and zero position, size, orientation and
    velocity errors. (The head predicts no attribute: boxes get their class's default.)"""
    from dualcross.data.sources import open_datasets
    from dualcross.detection.evaluate import evaluate_submission
    from dualcross.detection.labels import DETECTION_CLASSES, sample_labels
    from dualcross.detection.submission import EgoBox, boxes_of_labels, make_submission
    data = open_datasets(smoke_world.world)["nuscenes"]
    scenes = [s["name"] for s in data.db.scene]
    tokens = [t for s in data.db.scene for t in data.sample_tokens(s["token"])]
    grid = BevGrid((-80.0, 80.0, 0.5), (-80.0, 80.0, 0.5), (-10.0, 10.0, 20.0))   # every annotation inside
    classes = list(DETECTION_CLASSES)
    labels = {t: sample_labels(data, t).take(sample_labels(data, t).evaluable) for t in tokens}
    poses = {t: data.global_T_ego(t) for t in tokens}
    boxes = {}
    for tok in tokens:
        lab = labels[tok]
        s = {"centre": lab.centre, "size": lab.size, "yaw": lab.yaw, "velocity": lab.velocity, "names": lab.names}
        targets = encode([s], classes, grid, max_objects=256)
        d = decode(perfect_output(targets, len(classes)), classes, grid, max_boxes=500)[0]
        boxes[tok] = [EgoBox(tuple(d.centre[i]), tuple(d.size[i]), float(d.yaw[i]), tuple(d.velocity[i]),
                             d.names[i], float(d.score[i])) for i in range(len(d.names))]
    decoded = evaluate_submission(data.db, make_submission(boxes, poses), scenes, tmp_path / "decoded")
    gt = evaluate_submission(data.db, make_submission({t: boxes_of_labels(l, attributes=False)
                                                       for t, l in labels.items()}, poses), scenes, tmp_path / "gt")
    assert decoded.mean_ap == pytest.approx(gt.mean_ap, abs=1e-6) and gt.mean_ap > 0.5
    for name in gt.classes_with_gt:          # the boxes themselves come back: position, size, yaw, velocity
        for err in ("trans_err", "scale_err", "orient_err", "vel_err"):
            assert decoded.class_tp_errors[name][err] == pytest.approx(0.0, abs=1e-5), (name, err)
