"""Detection training and evaluation on the smoke world: the stages det_labels, train_det and
evaluate_det end to end, the detection network's shapes and targets, MonoDistill's terms, and the
detection tables' run lists."""
from __future__ import annotations

import json
import os

import numpy as np
import pytest
import torch

from dualcross.config import load
from dualcross.data.splits import SHIFTS


@pytest.fixture(scope="module")
def det_world(smoke_world, tmp_path_factory):
    """The smoke world's detection labels, a LiDAR teacher detector and two camera detectors of
    singapore2boston (MonoDistill, DualCross), trained without MLflow."""
    from stages import det_labels, train_det
    tmp = tmp_path_factory.mktemp("det")
    labels = tmp / "det_labels"
    assert det_labels.main(["--params", str(smoke_world.params), "--world", str(smoke_world.world),
                            "--splits", str(smoke_world.splits), "--out", str(labels)]) == 0
    before = os.environ.get("DUALCROSS_TRACKING")
    os.environ["DUALCROSS_TRACKING"] = "off"
    runs = {}
    try:
        for method, teacher in (("lidar_teacher", ""), ("monodistill", "lidar_teacher"), ("dualcross", "lidar_teacher")):
            out = tmp / "train" / f"singapore2boston-{method}-0"
            args = ["--params", str(smoke_world.params), "--splits", str(smoke_world.splits),
                    "--cache", str(smoke_world.cache), "--det-labels", str(labels), "--shift", "singapore2boston",
                    "--method", method, "--seed", "0", "--encoder", "profile", "--out", str(out)]
            if teacher:
                args += ["--teacher", str(runs[teacher])]
            assert train_det.main(args) == 0
            runs[method] = out
    finally:
        if before is None:
            os.environ.pop("DUALCROSS_TRACKING")
        else:
            os.environ["DUALCROSS_TRACKING"] = before
    return smoke_world, labels, runs, tmp


def test_shifts_of_the_detection_tables(smoke_world):
    """singapore2boston is Boston->Singapore reversed; nuscenes_trainval has no target and is
    evaluated on nuScenes val; both manifests are written and clean."""
    s2b = json.loads((smoke_world.splits / "singapore2boston.json").read_text())
    b2s = json.loads((smoke_world.splits / "boston2singapore.json").read_text())
    assert s2b["source"] == "singapore" and s2b["target"] == "boston"
    assert sorted(s2b["target_val"]) == sorted(b2s["source_val"])
    same = json.loads((smoke_world.splits / "nuscenes_trainval.json").read_text())
    assert same["target_train"] == [] and same["target_val"] == [] and same["source_val"]
    assert SHIFTS["nuscenes_trainval"].same_domain and not SHIFTS["singapore2boston"].same_domain


def test_detection_shift_is_refused_for_segmentation(tmp_path):
    from conftest import smoke_params
    from dualcross.config import ConfigError
    with pytest.raises(ConfigError, match="nuscenes_trainval.*no domain shift"):
        load(smoke_params(tmp_path, shifts=["day2night", "nuscenes_trainval"]))


def test_labels_and_targets(det_world):
    """The det_labels file holds every sample of the manifests' nuScenes scenes; a box's target
    centre cell is its cell on the half-resolution grid, and the heat is 1 there."""
    from dualcross.detection.model import BoxTable, detection_grid
    world, labels, _, _ = det_world
    params = load(world.params)
    raw = json.loads((labels / "nuscenes.json").read_text())
    assert raw["samples"] and sum(raw["boxes_per_class"].values()) > 0
    grid = detection_grid(params.grid)
    assert grid.shape[:2] == tuple(n // 2 for n in (48, 48))          # the smoke grid: 48 x 48 cells of 1 m
    table = BoxTable.load(labels, "nuscenes", list(params.detection.classes), grid, 2, 128)
    token = next(t for t, b in raw["samples"].items() if any(abs(c[0]) < 20 and abs(c[1]) < 20 for c in b["centre"]))
    sample = table.sample(token)
    targets = table.targets([token])
    j = next(i for i, c in enumerate(sample["centre"]) if abs(c[0]) < 20 and abs(c[1]) < 20)
    cell = np.floor((sample["centre"][j][:2] - grid.lower[:2]) / grid.step[:2]).astype(int)
    k = list(params.detection.classes).index(sample["names"][j])
    assert targets.heatmap[0, k, cell[0], cell[1]] == 1.0
    assert (targets.index[0][targets.mask[0]] == cell[0] * grid.shape[1] + cell[1]).any()


def test_detection_network_shapes(det_world):
    """The head sits on the BEV feature: K class heat maps and 10 box channels at half the grid."""
    from dualcross.train.run import load_network
    world, _, runs, _ = det_world
    params = load(world.params)
    net, _, info = load_network(runs["dualcross"], current=params)
    assert info["task"] == "detection" and info["method"] == "dualcross"
    from dualcross.data.dataset import collate
    from dualcross.train.data import load_manifest, make_dataset
    m = load_manifest(world.splits, "singapore2boston")
    ds = make_dataset(world.cache, "boston", m["target_val"], params, train=False, label=1, seed=0)
    out = net.eval()(collate([ds[0], ds[1]]))
    assert out.det["heatmap"].shape == (2, 10, 24, 24) and out.det["box"].shape == (2, 10, 24, 24)
    assert out.bev_feature.shape[-2:] == (24, 24)


def test_training_records_terms(det_world):
    """The teacher logs L_GT only; MonoDistill logs its three distillation terms, DualCross L_T,
    L_dp, L_D1, L_D2, all finite; run.json says the task."""
    _, _, runs, _ = det_world
    import csv
    heads = {}
    for method, folder in runs.items():
        rows = list(csv.DictReader((folder / "losses.csv").open()))
        heads[method] = set(rows[0]) & {"L_GT", "L_T", "L_dp", "L_D1", "L_D2", "L_sf", "L_of", "L_or"}
        assert all(np.isfinite(float(r["loss"])) for r in rows)
        assert json.loads((folder / "run.json").read_text())["task"] == "detection"
    assert heads["lidar_teacher"] == {"L_GT"}
    assert heads["monodistill"] == {"L_GT", "L_sf", "L_of", "L_or"}
    assert heads["dualcross"] == {"L_GT", "L_T", "L_dp", "L_D1", "L_D2"}


def test_segmentation_student_refuses_detection_teacher(det_world):
    from dualcross.train.run import prepare
    world, _, runs, tmp = det_world
    with pytest.raises(ValueError, match="segmentation run distils from a segmentation teacher"):
        prepare(load(world.params), "dualcross", "singapore2boston", world.splits, world.cache, tmp / "x",
                runs["lidar_teacher"], seed=0)


def test_monodistill_is_detection_only(det_world):
    from dualcross.train.run import prepare
    world, _, runs, tmp = det_world
    with pytest.raises(ValueError, match="detection baseline"):
        prepare(load(world.params), "monodistill", "singapore2boston", world.splits, world.cache, tmp / "y",
                runs["lidar_teacher"], seed=0)


def test_evaluate_det_scores_with_the_devkit(det_world):
    """evaluate_det writes the submission, the devkit's summary without its run time, pictures and
    a metrics file with mAP and NDS in [0, 1] over the target-val samples; a second evaluation
    writes the same bytes."""
    from stages import evaluate_det
    world, labels, runs, tmp = det_world
    os.environ["DUALCROSS_TRACKING"] = "off"
    try:
        outs = []
        for k in range(2):
            out, metrics = tmp / f"eval{k}", tmp / f"metrics{k}.json"
            assert evaluate_det.main(["--params", str(world.params), "--splits", str(world.splits), "--cache",
                                      str(world.cache), "--world", str(world.world), "--det-labels", str(labels),
                                      "--model", str(runs["dualcross"]), "--out", str(out),
                                      "--metrics", str(metrics)]) == 0
            outs.append((out, metrics))
    finally:
        os.environ.pop("DUALCROSS_TRACKING")
    out, metrics = outs[0]
    m = json.loads(metrics.read_text())
    assert 0.0 <= m["mAP"] <= 1.0 and 0.0 <= m["NDS"] <= 1.0 and m["split"] == "target_val"
    manifest = json.loads((world.splits / "singapore2boston.json").read_text())
    assert m["scenes"] == len(manifest["target_val"]) and m["samples"] > 0
    summary = json.loads((out / "devkit" / "metrics_summary.json").read_text())
    assert "eval_time" not in summary and summary["mean_ap"] == pytest.approx(m["mAP"])
    assert list((out / "pictures").glob("*.png"))
    assert metrics.read_bytes() == outs[1][1].read_bytes()
    assert (out / "devkit" / "metrics_summary.json").read_bytes() == \
        (outs[1][0] / "devkit" / "metrics_summary.json").read_bytes()


def test_monodistill_terms():
    """L_sf is 0 for equal features and invariant to a feature scale; L_of and L_or are 0 outside
    the object regions and positive inside."""
    from dualcross.detection import distill
    torch.manual_seed(0)
    f = torch.randn(2, 8, 12, 12)
    assert distill.scene_term(f, f.clone()) == 0
    assert distill.scene_term(f, 3 * f) < 1e-6
    assert distill.scene_term(f, torch.randn(2, 8, 12, 12)) > 0.05
    mask = torch.zeros(2, 1, 12, 12)
    mask[0, 0, 3:5, 3:5] = 1
    g = f.clone()
    g[:, :, 8:, 8:] += 5                                      # differs only outside the objects
    assert distill.object_feature_term(f, g, mask) == 0
    g[0, :, 3, 3] += 1
    assert distill.object_feature_term(f, g, mask) == pytest.approx(8 / (4 * 8))
    heads = {"heatmap": torch.zeros(2, 3, 12, 12), "box": torch.zeros(2, 10, 12, 12)}
    other = {"heatmap": torch.zeros(2, 3, 12, 12), "box": torch.zeros(2, 10, 12, 12)}
    other["box"][:, :, 9, 9] = 1
    assert distill.object_response_term(heads, other, mask) == 0
    other["box"][0, :, 4, 4] = 2
    assert distill.object_response_term(heads, other, mask) == pytest.approx(2 * 10 / (4 * 10))


def test_detection_tables_runs():
    """Each detection table trains its teachers once per seed and its rows; a row on another
    trunk has the encoder in its key; nothing is shared with the segmentation stages."""
    from dualcross.tables import TablesError, runs
    r = runs(["detection_msds", "detection_ms"], ["day2night"], ["lss"], [0, 1])
    assert set(r["evaluate_det"]) == {f"{k}-{s}" for s in (0, 1) for k in (
        "singapore2boston-lss", "singapore2boston-monodistill", "singapore2boston-depth_supv_da",
        "singapore2boston-dualcross", "nuscenes_trainval-monodistill-efficientnet_b0",
        "nuscenes_trainval-dualcross_no_da-efficientnet_b0", "nuscenes_trainval-dualcross_no_da-resnet50")}
    teachers = {k for k, v in r["train_det"].items() if v["method"] == "lidar_teacher"}
    assert teachers == {f"{sh}-lidar_teacher-{s}" for sh in ("singapore2boston", "nuscenes_trainval") for s in (0, 1)}
    assert r["train_det"]["singapore2boston-dualcross-1"]["teacher"] == "data/det/train/singapore2boston-lidar_teacher-1"
    assert r["train_det"]["singapore2boston-lss-0"]["teacher"] == "data/splits/singapore2boston.json"
    assert r["det_labels"] == {"nuscenes": {"out": "data/det_labels"}}
    assert r["student"] == {} and r["teacher"] == {}
    none = runs(["main"], ["day2night"], ["lss"], [0])
    assert none["train_det"] == {} and none["det_labels"] == {}
    with pytest.raises(TablesError, match="segmentation student"):
        runs(["main"], ["day2night"], ["monodistill"], [0])


def test_report_renders_the_detection_tables():
    """The detection tables of the report: mean ± ci95 of mAP and NDS over the seeds from the
    evaluate_det metrics, the paper's numbers beside them, Set2Set not run with its reason, a
    not-chosen table naming the command, a missing seed naming its stage."""
    from dualcross.report.results import aggregate, build_tables, records_from_det_metrics, render_markdown

    def metrics(mAP, NDS, seed, shift="singapore2boston"):
        return {"shift": shift, "split": "target_val" if shift == "singapore2boston" else "source_val",
                "seed": seed, "profile": "default", "dataset": "synthetic", "mAP": mAP, "NDS": NDS,
                "tp_errors": {"mATE": 0.5, "mASE": 0.3, "mAOE": 1.0, "mAVE": float("nan"), "mAAE": 0.2}}
    per_seed = []
    for seed, (a, b) in enumerate([(0.10, 0.20), (0.12, 0.22), (0.14, 0.24)]):
        per_seed += records_from_det_metrics(metrics(a, b, seed), "det:dualcross")
    per_seed += records_from_det_metrics(metrics(0.05, 0.1, 0), "det:lss")
    assert {r["metric"] for r in per_seed} == {"mAP", "NDS", "mATE", "mASE", "mAOE", "mAAE"}   # NaN left out
    context = {"shifts": ["day2night"], "methods": ["lss"], "seeds": [0, 1, 2], "tables": ["detection_msds"],
               "det_tables": ["detection_msds"]}
    doc = build_tables(per_seed + aggregate(per_seed), context)
    msds = next(s for s in doc.sections if s.id == "table-detection_msds")
    rows = {r[0].text: r for r in msds.blocks[1].rows}
    # mAP 10, 12, 14 -> 12.0 ± 4.303 * 2 / sqrt(3) = 5.0
    assert rows["DualCross"][2].text == "12.0 ± 5.0" and rows["DualCross"][3].text == "22.5"
    assert rows["DualCross"][4].text == "22.0 ± 5.0" and rows["DualCross"][5].text == "26.1"
    assert rows["LSS"][2].text.startswith("5.0; n = 1 of 3") and "evaluate_det@singapore2boston-lss-1" in rows["LSS"][2].text
    assert rows["MonoDistill"][2].kind == "not_run"
    ms = next(s for s in doc.sections if s.id == "table-detection_ms")
    ms_rows = {r[0].text: r for r in ms.blocks[1].rows}
    assert ms_rows["Set2Set"][2].text.startswith("not run: Set2Set")
    assert ms_rows["DualCross-ResNet50"][1].text == "`dualcross_no_da`, resnet50 trunk"
    assert ms_rows["DualCross-ResNet50"][2].text == "not chosen: table `detection_ms`"
    errors = {r[0].text: r for r in msds.blocks[3].rows}
    assert errors["DualCross"][1].text == "0.50 ± 0.00" and errors["DualCross"][4].text == "—"   # mAVE: NaN
    assert "3D detection under modality + domain shift" in render_markdown(doc)


def test_perfect_head_outputs_decode_to_the_ground_truth(det_world):
    """Head outputs made from the training targets themselves (heat logits of the target heat map,
    box channels at the centre cells) decode, go to the global frame and score with the devkit like
    the ground truth itself: encode, decode, the head's grid and the submission agree."""
    from dualcross.detection.centerhead import decode
    from dualcross.detection.evaluate import evaluate_submission
    from dualcross.detection.labels import sample_labels
    from dualcross.detection.model import BoxTable, detection_grid
    from dualcross.detection.run_eval import boxes_of
    from dualcross.detection.submission import boxes_of_labels, make_submission
    from dualcross.data.sources import open_datasets
    world, labels, _, tmp = det_world
    params = load(world.params)
    classes, grid = list(params.detection.classes), detection_grid(params.grid)
    table = BoxTable.load(labels, "nuscenes", classes, grid, 2, 128)
    data = open_datasets(world.world)["nuscenes"]
    scenes = json.loads((world.splits / "singapore2boston.json").read_text())["target_val"]
    tokens = [t for s in data.db.scene if s["name"] in scenes for t in data.sample_tokens(s["token"])]
    targets = table.targets(tokens)
    heat = targets.heatmap.clamp(1e-4, 1 - 1e-4)
    b, k, nx, ny = heat.shape
    box = torch.zeros(b, 10, nx * ny)
    for i in range(b):
        m = targets.mask[i]
        box[i][:, targets.index[i][m]] = targets.box[i][m].T
    output = {"heatmap": torch.log(heat / (1 - heat)), "box": box.reshape(b, 10, nx, ny)}
    poses = {t: data.global_T_ego(t) for t in tokens}
    decoded = decode(output, classes, grid, max_boxes=200, score_threshold=0.5)
    ours = evaluate_submission(data.db, make_submission({t: boxes_of(d) for t, d in zip(tokens, decoded)}, poses),
                               scenes, tmp / "perfect")
    # the ground truth inside the grid (the head sees nothing beyond it), submitted as detections
    inside = {}
    for t in tokens:
        lab = sample_labels(data, t)
        cells = grid.cell_of(lab.centre)
        inside[t] = boxes_of_labels(lab.take((cells[:, 0] >= 0) & (cells[:, 0] < nx) & (cells[:, 1] >= 0)
                                             & (cells[:, 1] < ny)), attributes=False)
    # every decoded box is one ground-truth box of the grid, to rounding, one to one
    import dataclasses
    matched = {}
    for t, d in zip(tokens, decoded):
        truth_boxes, found = list(inside[t]), []
        assert len(d.names) == len(truth_boxes), t
        for box in boxes_of(d):
            j = min((j for j, g in enumerate(truth_boxes) if g is not None and g.name == box.name),
                    key=lambda j: np.hypot(*np.subtract(truth_boxes[j].centre[:2], box.centre[:2])))
            g = truth_boxes[j]
            assert np.allclose(box.centre, g.centre, atol=1e-3) and np.allclose(box.size, g.size, rtol=1e-3), (t, box, g)
            assert abs(np.sin(box.yaw - g.yaw)) < 1e-3 and np.cos(box.yaw - g.yaw) > 0, (t, box, g)
            found.append(dataclasses.replace(g, score=box.score))
            truth_boxes[j] = None
        matched[t] = found
    # the truth scored in the decoded boxes' order and scores: every score is tied (all targets are
    # peaks of 1), and the devkit breaks ties by submission order, which moved APs by a few points
    truth = evaluate_submission(data.db, make_submission(matched, poses), scenes, tmp / "truth")
    assert ours.mean_ap > 0.1
    assert ours.mean_ap == pytest.approx(truth.mean_ap, abs=0.01)
    # per class as the ground truth within the grid (the devkit scores boxes out to 40-50 m, beyond
    # the smoke grid's 24 m, hence APs below 1); the matched boxes sit where the truth is
    for cls, ap in truth.class_ap.items():
        assert ours.class_ap[cls] == pytest.approx(ap, abs=0.01), cls
        if ap > 0:
            assert ours.class_tp_errors[cls]["trans_err"] < 0.05 and ours.class_tp_errors[cls]["orient_err"] < 0.05, cls
