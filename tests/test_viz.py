"""Pictures with keys: legend strip, the ego car, per-sample IoU, panel titles and the class set
of the dataset shown (Lyft: vehicles only), on hand-made labels; and determinism."""
from __future__ import annotations

from types import SimpleNamespace

import cv2
import numpy as np
import pytest
import torch

from dualcross.viz import (BAR_RGB, CLASS_RGB, EGO_RGB, bev_picture, class_set_note, contact_sheet, iou_text,
                           legend_strip, prediction_notes, prediction_sheet, sample_iou)

CLASSES = ["vehicle", "road", "lane"]
ALL = np.array([True, True, True])
LYFT = np.array([True, False, False])          # what the cache's valid holds for a Lyft sample


def count(img: np.ndarray, rgb) -> int:
    return int((img.reshape(-1, 3) == np.asarray(rgb, np.uint8)).all(1).sum())


def labels(x: int = 20, y: int = 20) -> np.ndarray:
    """Road on the left half, a lane line, a vehicle ahead-left: (K, X, Y) [ix, iy] = [ego x, ego y]."""
    out = np.zeros((3, x, y), np.float32)
    out[1, :, y // 2:] = 1                     # road where ego y > 0 (left)
    out[2, :, y - 3] = 1                       # a lane line far left
    out[0, x - 4:x - 1, y - 6:y - 4] = 1       # a vehicle ahead (large x), left
    return out


def cameras(n: int = 6) -> list[np.ndarray]:
    return [np.zeros((32, 96, 3), np.uint8) for _ in range(n)]


def sheet(valid=ALL, dataset="nuscenes", pred=None) -> np.ndarray:
    gt = labels()
    return prediction_sheet(cameras(), [f"CAM{i}" for i in range(6)], gt if pred is None else pred, gt,
                            CLASSES, "header", valid=valid, dataset=dataset, cell_m=0.5)


# ------------------------------------------------------------------------------------------
# Per-sample IoU
# ------------------------------------------------------------------------------------------

def test_sample_iou_on_a_hand_made_case():
    pred = np.zeros((3, 4, 4), np.float32)
    gt = np.zeros((3, 4, 4), np.float32)
    pred[0, 0, 0:2] = 1                        # vehicle: pred 2 cells, gt 3 cells, 1 shared -> 1 / 4
    gt[0, 0, 1:4] = 1
    pred[1, 2:4] = gt[1, 2:4] = 1              # road: identical -> 1
    iou = sample_iou(pred, gt, CLASSES)        # lane: in neither -> None, not 1 nor 0 / 0
    assert iou == {"vehicle": pytest.approx(0.25), "road": pytest.approx(1.0), "lane": None}
    assert sample_iou(pred, gt, CLASSES, LYFT) == {"vehicle": pytest.approx(0.25), "road": None, "lane": None}
    assert sample_iou(np.full((1, 2, 2), 0.6), np.zeros((1, 2, 2)), ["road"]) == {"road": 0.0}   # p > 0.5


def test_iou_text_in_percent_with_n_a():
    text = iou_text({"vehicle": 0.123, "road": 0.65, "lane": None}, ["x"])
    assert "vehicle 12.3 \u00b7 road 65.0 \u00b7 lane n/a" in text
    assert "n/a: the class is in neither" in text and "x: not labelled, not scored" in text
    assert "n/a" not in iou_text({"vehicle": 1.0}) and "vehicle 100.0" in iou_text({"vehicle": 1.0})


# ------------------------------------------------------------------------------------------
# BEV picture: orientation and the ego car
# ------------------------------------------------------------------------------------------

def test_bev_picture_forward_up_left_left_and_the_ego_red_with_a_forward_arrow():
    lab = np.zeros((3, 20, 20), np.float32)
    lab[0, 19, 19] = 1                         # the cell farthest ahead (+x) and left (+y)
    img = bev_picture(lab, CLASSES, cell_m=0.5, size=200)
    assert tuple(img[2, 2]) == CLASS_RGB["vehicle"]                     # top left
    assert tuple(img[-3, -3]) == (255, 255, 255)
    assert EGO_RGB[0] > 150 > max(EGO_RGB[1:])                          # red: no class's colour, not black
    ego = (img == np.asarray(EGO_RGB, np.uint8)).all(-1)
    rows, cols = np.nonzero(ego)
    assert rows.min() < 100 < rows.max() and cols.min() < 100 < cols.max()  # at the centre
    box = img[rows.min():rows.max() + 1, cols.min():cols.max() + 1]
    white = (box == 255).all(-1)
    half = box.shape[0] // 2
    assert white[:half].sum() > 5 and white[half:].sum() == 0            # the arrow is in the front half
    assert white[:half].sum(1).nonzero()[0][0] < white[:half].sum(1).argmax()   # narrow tip on top: points up


def test_bev_picture_draws_only_the_shown_classes():
    img = bev_picture(labels(), CLASSES, shown=["vehicle"], size=100)
    assert count(img, CLASS_RGB["vehicle"]) > 0
    assert count(img, CLASS_RGB["road"]) == 0 and count(img, CLASS_RGB["lane"]) == 0


# ------------------------------------------------------------------------------------------
# Prediction sheet: legend strip, class set, titles
# ------------------------------------------------------------------------------------------

def test_prediction_sheet_ends_in_a_legend_strip_with_every_class_swatch_and_the_ego():
    img = sheet()
    legend = legend_strip(img.shape[1], CLASSES, prediction_notes("nuscenes", CLASSES, ALL, (3, 20, 20), 0.5))
    assert np.array_equal(img[-legend.shape[0]:], legend)                # the strip, under the panels
    for name in CLASSES:
        assert count(legend, CLASS_RGB[name]) >= 100, name               # a 10x10 swatch interior at least
    assert count(legend, EGO_RGB) > 0
    assert class_set_note("nuscenes", CLASSES, ALL) == "nuScenes classes: vehicle, road, lane"


def test_the_legend_is_not_over_the_map():
    img = sheet()
    legend_h = legend_strip(img.shape[1], CLASSES, prediction_notes("nuscenes", CLASSES, ALL, (3, 20, 20), 0.5)).shape[0]
    side = 2 * 120                             # two camera rows of 120 px: the map panels' side
    gt_panel = img[-legend_h - side:-legend_h, -side:]
    assert np.array_equal(gt_panel, bev_picture(labels(), CLASSES, cell_m=0.5, size=side))


def test_lyft_vehicles_only_legend_omits_road_and_lane():
    pred = labels()                            # the network predicts road and lane on Lyft too
    img = sheet(LYFT, "lyft", pred=pred)
    notes = prediction_notes("lyft", CLASSES, LYFT, (3, 20, 20), 0.5)
    legend = legend_strip(img.shape[1], ["vehicle"], notes)
    assert np.array_equal(img[-legend.shape[0]:], legend)
    assert count(legend, CLASS_RGB["vehicle"]) >= 100
    assert count(legend, CLASS_RGB["road"]) == 0 and count(legend, CLASS_RGB["lane"]) == 0
    panels = img[-legend.shape[0] - 240:-legend.shape[0], -(2 * 240 + 2):]
    assert count(panels, CLASS_RGB["road"]) == 0 and count(panels, CLASS_RGB["lane"]) == 0   # nor drawn
    assert class_set_note("lyft", CLASSES, LYFT).startswith("Lyft: vehicles only (no map layers)")
    assert any("Lyft: vehicles only (no map layers)" in n for n in notes)
    assert legend.shape == legend_strip(img.shape[1], ["vehicle"], notes).shape


def test_panels_have_titles_in_a_row_above_them():
    img = sheet()
    legend_h = legend_strip(img.shape[1], CLASSES, prediction_notes("nuscenes", CLASSES, ALL, (3, 20, 20), 0.5)).shape[0]
    title = img[-legend_h - 240 - 20:-legend_h - 240]                    # the 20 px row over the maps
    for panel in (slice(-240, None), slice(-482, -242)):                 # ground truth, prediction
        part = title[:, panel]
        assert count(part, BAR_RGB) > 0.5 * part.shape[0] * part.shape[1]
        assert (part.min(-1) > 150).sum() > 40                           # its title text, light on dark


def test_pictures_are_deterministic():
    a, b = sheet(), sheet()
    assert cv2.imencode(".png", a)[1].tobytes() == cv2.imencode(".png", b)[1].tobytes()
    c = contact_sheet(cameras(), ["A"] * 6, labels(), CLASSES, "h", valid=LYFT, dataset="lyft")
    d = contact_sheet(cameras(), ["A"] * 6, labels(), CLASSES, "h", valid=LYFT, dataset="lyft")
    assert cv2.imencode(".png", c)[1].tobytes() == cv2.imencode(".png", d)[1].tobytes()


# ------------------------------------------------------------------------------------------
# Contact sheet
# ------------------------------------------------------------------------------------------

@pytest.mark.parametrize("valid, dataset, shown", [(ALL, "nuscenes", CLASSES), (LYFT, "lyft", ["vehicle"])])
def test_contact_sheet_legend_holds_the_labelled_classes(valid, dataset, shown):
    img = contact_sheet(cameras(), ["CAM_FRONT"] * 6, labels(), CLASSES, "header", cell_m=0.5, valid=valid,
                        dataset=dataset)
    from dualcross.viz import LIDAR_MAX_DEPTH, extent_note
    legend = legend_strip(img.shape[1], shown, [class_set_note(dataset, CLASSES, valid),
                                                extent_note((3, 20, 20), 0.5)], depth_m=LIDAR_MAX_DEPTH)
    assert np.array_equal(img[-legend.shape[0]:], legend)
    for name in CLASSES:
        assert (count(legend, CLASS_RGB[name]) >= 100) == (name in shown), name
    bev = img[-legend.shape[0] - 360:-legend.shape[0], -360:]
    assert np.array_equal(bev, bev_picture(labels(), CLASSES, cell_m=0.5, shown=shown, size=360))


# ------------------------------------------------------------------------------------------
# evaluate.prediction_pictures passes the sample's labelled classes and the dataset through
# ------------------------------------------------------------------------------------------

class RoadEverywhere(torch.nn.Module):
    """Predicts the ground truth's vehicles and road everywhere."""

    def __init__(self):
        super().__init__()
        self.w = torch.nn.Parameter(torch.zeros(()))

    def forward(self, batch):
        logits = batch.bev * 6 - 3
        logits[:, 1] = 3.0
        return SimpleNamespace(logits=logits + self.w)


class FakeDataset:
    def __init__(self, dataset: str, valid: np.ndarray):
        self.valid, self.ids = valid, [0]
        self.cache = SimpleNamespace(index={"dataset": dataset}, samples=[
            {"scene": "scene-1", "cameras": [{"channel": f"CAM_{i}"} for i in range(6)]}])
        self.grid = SimpleNamespace(xbound=(-5.0, 5.0, 0.5))

    def __len__(self):
        return 1

    def __getitem__(self, index):
        n, h, w = 6, 32, 96
        return {"images": np.zeros((n, 3, h, w), np.float32), "intrinsics": np.tile(np.eye(3, dtype=np.float32), (n, 1, 1)),
                "ego_T_cam": np.tile(np.eye(4, dtype=np.float32), (n, 1, 1)),
                "post_rot": np.tile(np.eye(3, dtype=np.float32), (n, 1, 1)), "post_tran": np.zeros((n, 3), np.float32),
                "depth_gt": np.zeros((n, 2, 4, 12), np.float32), "depth_valid": np.zeros((n, 4, 12), bool),
                "bev": labels(), "bev_valid": self.valid.copy(), "domain": 1, "token": "abcdef0123456789"}


@pytest.mark.parametrize("dataset, valid, shown", [("lyft", LYFT, ["vehicle"]), ("nuscenes", ALL, CLASSES)])
def test_prediction_pictures_draw_the_labelled_classes_of_the_dataset(tmp_path, dataset, valid, shown):
    from dualcross.evaluate import prediction_pictures
    [path] = prediction_pictures(RoadEverywhere(), FakeDataset(dataset, valid), 1, CLASSES, tmp_path, "hdr")
    img = cv2.imread(str(path))[..., ::-1]
    legend = legend_strip(img.shape[1], shown, prediction_notes(dataset, CLASSES, valid, (3, 20, 20), 0.5))
    assert np.array_equal(img[-legend.shape[0]:], legend)
