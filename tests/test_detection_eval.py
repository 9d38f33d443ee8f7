"""Detection labels, submissions and the devkit's DetectionEval on the smoke world.

Facts of the devkit these tests rely on (nuscenes-devkit 1.2): mAP and NDS average over all ten
detection classes, and a class with no ground truth has AP 0; a prediction matches a ground-truth
box when their centre distance is strictly below the threshold (``min_dist < dist_th`` in
``accumulate``), thresholds 0.5, 1, 2 and 4 m, TP errors at 2 m; ground-truth boxes without
LiDAR/radar points are dropped, predictions are not; predictions and ground truth are each range
filtered (50 m vehicles, 40 m pedestrians and two-wheelers).
"""
from __future__ import annotations

import json
import shutil

import numpy as np
import pytest
from pyquaternion import Quaternion

from dualcross.detection.evaluate import evaluate_submission, split_scenes
from dualcross.detection.labels import DETECTION_CLASSES, detection_name, sample_labels
from dualcross.detection.submission import (DEFAULT_ATTRIBUTE, EgoBox, boxes_of_labels, make_submission,
                                            to_global)
from dualcross.geometry import quaternion_yaw, transform_matrix, yaw_quaternion

THRESHOLDS = (0.5, 1.0, 2.0, 4.0)


@pytest.fixture(scope="module")
def det(smoke_world):
    from dualcross.data.sources import open_datasets
    data = open_datasets(smoke_world.world)["nuscenes"]
    scenes = [s["name"] for s in data.db.scene]
    tokens = [t for s in data.db.scene for t in data.sample_tokens(s["token"])]
    labels = {t: sample_labels(data, t) for t in tokens}
    poses = {t: data.global_T_ego(t) for t in tokens}
    return data, scenes, labels, poses


def _gt_submission(labels, poses):
    """The ground truth the devkit scores (boxes with points) as detections of score 1."""
    return make_submission({t: boxes_of_labels(l.take(l.evaluable)) for t, l in labels.items()}, poses)


def _wide_range_config():
    """The CVPR 2019 configuration with every class range beyond the world's annotation range
    (75 m): the range filter applies to predictions and ground truth separately, so a shifted box
    near the range edge would enter or leave the evaluation on its own; here only the distance
    thresholds decide."""
    from nuscenes.eval.common.config import config_factory
    from nuscenes.eval.detection.data_classes import DetectionConfig
    raw = config_factory("detection_cvpr_2019").serialize()
    raw["class_range"] = {k: 80 for k in raw["class_range"]}
    return DetectionConfig.deserialize(raw)


def _other_gt_distance(sub, labels, data):
    """Per predicted box (made from the evaluable labels, in order), the centre distance (xy, as
    the devkit's center_distance) to the nearest other ground-truth box of its class in its sample."""
    out = []
    for tok, preds in sub["results"].items():
        lab = labels[tok].take(labels[tok].evaluable)
        anns = [data.db.get("sample_annotation", a) for a in lab.annotation_tokens]
        for i, p in enumerate(preds):
            d = [np.linalg.norm(np.array(p["translation"][:2]) - np.array(a["translation"][:2]))
                 for j, a in enumerate(anns) if j != i and lab.names[j] == p["detection_name"]]
            out.append(min(d, default=np.inf))
    return np.array(out)


# ---------------------------------------------------------------------------------------------
# Frames
# ---------------------------------------------------------------------------------------------

def test_ego_to_global_with_a_hand_made_pose():
    # Ego at (100, 200, 0) in the global frame, facing north (yaw 90 deg).
    pose = transform_matrix((100.0, 200.0, 0.0), yaw_quaternion(np.pi / 2))
    box = EgoBox(centre=(10.0, 2.0, 0.8), size=(1.9, 4.5, 1.6), yaw=np.pi / 2, velocity=(5.0, 0.0),
                 name="car", score=0.7)
    rec = to_global(box, "tok", pose)
    # 10 m ahead is 10 m north, 2 m to the left is 2 m west.
    assert rec["translation"] == pytest.approx([98.0, 210.0, 0.8], abs=1e-12)
    assert quaternion_yaw(Quaternion(rec["rotation"])) == pytest.approx(np.pi, abs=1e-12)
    assert rec["velocity"] == pytest.approx([0.0, 5.0], abs=1e-12)
    assert rec["size"] == [1.9, 4.5, 1.6] and rec["detection_score"] == 0.7
    assert type(rec["detection_score"]) is float
    assert rec["attribute_name"] == DEFAULT_ATTRIBUTE["car"] == "vehicle.parked"
    # NaN velocity (the devkit could not estimate one) is written as 0, explicit attributes kept.
    rec = to_global(EgoBox((0, 0, 0), (1, 1, 1), 0.0, (np.nan, np.nan), "pedestrian", 1.0, "pedestrian.standing"),
                    "tok", pose)
    assert rec["velocity"] == [0.0, 0.0] and rec["attribute_name"] == "pedestrian.standing"
    with pytest.raises(ValueError, match="not a nuScenes detection class"):
        to_global(EgoBox((0, 0, 0), (1, 1, 1), 0.0, (0, 0), "vehicle", 1.0), "tok", pose)


def test_labels_of_a_sample_are_its_detection_annotations(det):
    data, _, labels, poses = det
    tok = max(labels, key=lambda t: len(labels[t]))
    anns = [data.db.get("sample_annotation", a) for a in data.db.get("sample", tok)["anns"]]
    mapped = [a for a in anns if detection_name("nuscenes", a["category_name"]) is not None]
    lab = labels[tok]
    assert len(lab) == len(mapped) > 0
    assert set(lab.names) <= set(DETECTION_CLASSES)
    assert lab.num_pts.tolist() == [a["num_lidar_pts"] + a["num_radar_pts"] for a in mapped]
    # The world's categories: the vehicle mix and adults, all with a detection class.
    assert all(detection_name("nuscenes", a["category_name"]) for a in data.db.sample_annotation)
    # Ego frame: the devkit's ego distance is the xy norm of the label centre (flat ego pose).
    ego_xy = poses[tok][:2, 3]
    for i, a in enumerate(mapped):
        assert np.linalg.norm(lab.centre[i, :2]) == pytest.approx(np.linalg.norm(np.array(a["translation"][:2]) - ego_xy))
    # Round trip: ego-frame labels back to the global frame are the annotation records.
    for box, a in zip(boxes_of_labels(lab), mapped):
        rec = to_global(box, tok, poses[tok])
        assert rec["translation"] == pytest.approx(a["translation"], abs=1e-9)
        assert rec["size"] == pytest.approx(a["size"])
        assert Quaternion.absolute_distance(Quaternion(rec["rotation"]), Quaternion(a["rotation"])) < 1e-9
        assert rec["attribute_name"] == data.db.get("attribute", a["attribute_tokens"][0])["name"]


# ---------------------------------------------------------------------------------------------
# The devkit's scores
# ---------------------------------------------------------------------------------------------

def test_ground_truth_as_submission(det, tmp_path):
    data, scenes, labels, poses = det
    res = evaluate_submission(data.db, _gt_submission(labels, poses), scenes, tmp_path / "gt")
    with_gt = res.classes_with_gt
    g = len(with_gt)
    assert g >= 5 and "car" in with_gt and not {"traffic_cone", "barrier"} & set(with_gt)
    for name in DETECTION_CLASSES:
        assert res.class_ap[name] == pytest.approx(1.0 if name in with_gt else 0.0, abs=1e-9)
    # mAP averages the ten classes: the world has no cones or barriers (nor, here, evaluable
    # construction vehicles), so a perfect submission scores (classes with GT) / 10.
    assert res.mean_ap == pytest.approx(g / 10, abs=1e-9)
    for name in with_gt:
        for err in ("trans_err", "scale_err", "orient_err", "vel_err", "attr_err"):
            assert res.class_tp_errors[name][err] == pytest.approx(0.0, abs=1e-6), (name, err)
    # Classes without GT have TP errors 1 (NaN for cone orientation/velocity/attribute and
    # barrier velocity/attribute), so: mATE = mASE = (10-g)/10, mAOE = (9-g)/9, mAVE = mAAE = (8-g)/8.
    tp = {"mATE": (10 - g) / 10, "mASE": (10 - g) / 10, "mAOE": (9 - g) / 9, "mAVE": (8 - g) / 8, "mAAE": (8 - g) / 8}
    assert res.tp_errors == pytest.approx(tp, abs=1e-6)
    assert res.nd_score == pytest.approx((5 * g / 10 + sum(1 - e for e in tp.values())) / 10, abs=1e-6)
    summary = json.loads((tmp_path / "gt" / "metrics_summary.json").read_text())
    assert summary["mean_ap"] == res.mean_ap and summary["nd_score"] == res.nd_score
    assert (tmp_path / "gt" / "detection_submission.json").is_file()
    # Boxes without points are not ground truth for the devkit: submitting them too adds false positives.
    everything = make_submission({t: boxes_of_labels(l) for t, l in labels.items()}, poses)
    assert evaluate_submission(data.db, everything, scenes, tmp_path / "all").mean_ap < res.mean_ap - 0.05


def _shifted(det, metres):
    """The ground truth moved ``metres`` along the ego x axis (through submission.py), and the
    scenes where no prediction lands within ``metres`` of another box of its class (so that
    every prediction's nearest box is its own and no other box matches at any threshold).

    After the ego -> global transform the devkit's distance to the own box is ``metres`` up to
    ~1e-14 m; at the 2 m threshold that rounding would decide the match (the devkit wants strictly
    below), so a box a hair short is pushed out to exactly not below ``metres`` (< 1e-12 m)."""
    data, scenes, labels, poses = det
    boxes = {}
    for tok, lab in labels.items():
        keep = lab.take(lab.evaluable)
        keep.centre[:, 0] += metres
        boxes[tok] = boxes_of_labels(keep)
    sub = make_submission(boxes, poses)
    for tok, preds in sub["results"].items():
        lab = labels[tok].take(labels[tok].evaluable)
        for p, ann_tok in zip(preds, lab.annotation_tokens):
            own = np.array(data.db.get("sample_annotation", ann_tok)["translation"])
            off = np.array(p["translation"]) - own
            assert abs(np.linalg.norm(off[:2]) - metres) < 1e-9            # the transform moved it by `metres`
            while np.linalg.norm((own + off)[:2] - own[:2]) < metres:
                off *= 1 + 2.0 ** -50
            p["translation"] = [float(v) for v in own + off]
            assert metres <= np.linalg.norm(np.array(p["translation"][:2]) - own[:2]) < metres + 1e-12
    clean = []
    for scene in data.db.scene:
        toks = data.sample_tokens(scene["token"])
        part = {"results": {t: sub["results"][t] for t in toks}}
        if (_other_gt_distance(part, labels, data) > metres).all():
            clean.append(scene["name"])
    return sub, clean


def test_boxes_shifted_by_2m_match_only_at_4m(det, tmp_path):
    data, scenes, labels, poses = det
    sub, clean = _shifted(det, 2.0)
    assert len(clean) >= 3, clean
    res = evaluate_submission(data.db, sub, clean, tmp_path / "shift2", config=_wide_range_config())
    g = len(res.classes_with_gt)
    assert g >= 4
    # 2 m is not below the 2 m threshold: the boxes match at 4 m only.
    for name in res.classes_with_gt:
        aps = res.class_ap_by_threshold[name]
        assert [aps[th] for th in THRESHOLDS] == pytest.approx([0.0, 0.0, 0.0, 1.0], abs=1e-9), name
    assert res.mean_ap == pytest.approx(0.25 * g / 10, abs=1e-9)
    # TP errors are taken at 2 m, where nothing matches: all 1, NDS = 5 mAP / 10.
    assert res.tp_errors == pytest.approx({k: 1.0 for k in res.tp_errors})
    assert res.nd_score == pytest.approx(res.mean_ap / 2, abs=1e-9)


def test_boxes_shifted_by_1_5m_match_at_2m_and_4m(det, tmp_path):
    data, scenes, labels, poses = det
    sub, clean = _shifted(det, 1.5)
    assert len(clean) >= 3, clean
    res = evaluate_submission(data.db, sub, clean, tmp_path / "shift15", config=_wide_range_config())
    g = len(res.classes_with_gt)
    assert g >= 4
    for name in res.classes_with_gt:
        aps = res.class_ap_by_threshold[name]
        assert [aps[th] for th in THRESHOLDS] == pytest.approx([0.0, 0.0, 1.0, 1.0], abs=1e-9), name
        assert res.class_tp_errors[name]["trans_err"] == pytest.approx(1.5, abs=1e-6)
        assert res.class_tp_errors[name]["scale_err"] == pytest.approx(0.0, abs=1e-6)
        assert res.class_tp_errors[name]["orient_err"] == pytest.approx(0.0, abs=1e-6)
    assert res.mean_ap == pytest.approx(0.5 * g / 10, abs=1e-9)


def test_adapter_equals_the_devkits_custom_split(det, smoke_world, tmp_path):
    """SceneListEval on a split's scenes gives what the unmodified DetectionEval gives when the
    split is a custom split in <dataroot>/<version>/splits.json (on a copy of the tables)."""
    from nuscenes import NuScenes
    from nuscenes.eval.common.config import config_factory
    from nuscenes.eval.detection.evaluate import DetectionEval
    data, _, labels, poses = det
    name = "dualcross_boston2singapore_target_val"
    scenes = split_scenes(smoke_world.splits / "splits.json", name)
    assert scenes
    boxes = {}
    for tok, lab in labels.items():
        keep = lab.take(lab.evaluable)
        keep.centre[:, 1] += np.where(np.arange(len(keep)) % 3 == 0, 0.7, 0.2)   # some error, some misses
        boxes[tok] = boxes_of_labels(keep, attributes=False)
    sub = make_submission(boxes, poses)
    ours = evaluate_submission(data.db, sub, scenes, tmp_path / "ours")
    assert 0.0 < ours.mean_ap < 0.8
    root = tmp_path / "root"
    shutil.copytree(data.root / data.version, root / data.version)
    (root / "maps").symlink_to(data.root / "maps")            # the devkit opens the map masks
    (root / data.version / "splits.json").write_text((smoke_world.splits / "splits.json").read_text())
    nusc = NuScenes(version=data.version, dataroot=str(root), verbose=False)
    ev = DetectionEval(nusc, config_factory("detection_cvpr_2019"), str(tmp_path / "ours" / "detection_submission.json"),
                       name, str(tmp_path / "devkit"), verbose=False)
    theirs = ev.main(plot_examples=0, render_curves=False)
    for key in ("mean_ap", "nd_score", "tp_errors", "label_aps", "label_tp_errors", "mean_dist_aps"):
        assert json.dumps(theirs[key], sort_keys=True) == json.dumps(ours.summary[key], sort_keys=True), key


def test_a_submission_must_cover_every_sample(det, tmp_path):
    data, scenes, labels, poses = det
    sub = _gt_submission(labels, poses)
    sub["results"].pop(next(iter(sub["results"])))
    with pytest.raises(ValueError, match="lacks 1 of the"):
        evaluate_submission(data.db, sub, scenes, tmp_path / "x")
    with pytest.raises(ValueError, match="scenes not in"):
        evaluate_submission(data.db, _gt_submission(labels, poses), ["no-such-scene"], tmp_path / "y")
