"""A detection run folder -> boxes, a nuScenes submission, the devkit's mAP / NDS, pictures.

What the ``evaluate_det`` stage calls. The network is rebuilt with the params it was trained with
(its checkpoint's); ``eval`` (batch size, precision, device, threads, pictures) and ``detection``
(decoding: ``max_boxes``, ``score_threshold``; the devkit configuration) come from the current
params. The evaluated split is the shift's target val, or the source val on a shift without a
domain shift (``nuscenes_trainval``, the modality-shift-only table).

Boxes are decoded by peak picking (dualcross.detection.centerhead.decode) on the head's grid
(dualcross.detection.model.detection_grid), taken from the sample ego frame to the global frame
and written as a submission (dualcross.detection.submission), which the devkit's
``DetectionEval`` scores (dualcross.detection.evaluate) on the split's scenes.

Outputs are pure functions of their inputs: the devkit's ``metrics_summary.json`` carries its own
run time (``eval_time``), which is dropped from the file kept; the batch-1 inference time goes to
MLflow and stdout only.
"""
from __future__ import annotations

import contextlib
import dataclasses
import json
import shutil
from pathlib import Path

import numpy as np
import torch
from tqdm import tqdm

from dualcross.detection.centerhead import Detections, decode
from dualcross.detection.evaluate import SUMMARY, evaluate_submission
from dualcross.detection.model import detection_grid
from dualcross.detection.submission import EgoBox, make_submission


def boxes_of(det: Detections) -> list[EgoBox]:
    return [EgoBox(tuple(det.centre[i]), tuple(det.size[i]), float(det.yaw[i]), tuple(det.velocity[i]),
                   det.names[i], float(det.score[i])) for i in range(len(det.names))]


def eval_split(manifest: dict) -> tuple[str, str, list[str]]:
    """(split name, domain, scenes) a detection run is scored on."""
    from dualcross.data.splits import SHIFTS
    if SHIFTS[manifest["shift"]].same_domain:
        return "source_val", manifest["source"], list(manifest["source_val"])
    return "target_val", manifest["target"], list(manifest["target_val"])


def detect(network, loader, classes: list[str], grid, max_boxes: int, score_threshold: float, device,
           autocast=None) -> dict[str, Detections]:
    """The decoded boxes of every sample of ``loader`` (ego frame), by sample token."""
    out: dict[str, Detections] = {}
    network.eval()
    with torch.inference_mode(), (autocast or contextlib.nullcontext)():
        for batch in tqdm(loader, desc="detect", unit="batch", mininterval=2.0):
            batch = batch.to(device)
            output = network(batch)
            for token, det in zip(batch.tokens, decode(output.det, classes, grid, max_boxes, score_threshold)):
                out[token] = det
    return out


def box_picture(path: Path, labels: dict, det: Detections, grid, title: str, top: int = 30) -> Path:
    """A BEV picture of one sample: ground-truth boxes and the ``top`` predicted boxes by score
    (opacity and the number beside each: its score), ego car at the origin, with a legend."""
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from matplotlib.patches import Polygon

    def corners(centre, size, yaw):
        w, length = size[0], size[1]
        local = np.array([[length, w], [length, -w], [-length, -w], [-length, w]]) / 2
        rot = np.array([[np.cos(yaw), -np.sin(yaw)], [np.sin(yaw), np.cos(yaw)]])
        return local @ rot.T + np.asarray(centre[:2])

    fig, ax = plt.subplots(figsize=(6.4, 6.4), dpi=100)
    for c, s, y in zip(labels["centre"], labels["size"], labels["yaw"]):
        ax.add_patch(Polygon(corners(c, s, y), closed=True, fill=False, edgecolor="tab:green", linewidth=1.6))
    keep = np.argsort(-det.score)[:top]
    for c, s, y, sc in zip(det.centre[keep], det.size[keep], det.yaw[keep], det.score[keep]):
        ax.add_patch(Polygon(corners(c, s, y), closed=True, fill=False, edgecolor="tab:red", linewidth=1.0,
                             alpha=float(min(1.0, 0.25 + sc))))
        ax.annotate(f"{sc:.2f}", xy=(c[0], c[1]), fontsize=6, color="tab:red", ha="center", va="center")
    ax.add_patch(Polygon(corners((0, 0), (1.9, 4.6), 0.0), closed=True, color="black"))
    ax.annotate("", xy=(4.5, 0), xytext=(0, 0), arrowprops={"arrowstyle": "->", "color": "black"})
    ax.set_xlim(grid.xbound[0], grid.xbound[1])
    ax.set_ylim(grid.ybound[0], grid.ybound[1])
    ax.set_aspect("equal")
    ax.set_xlabel("ego x (forward), m")
    ax.set_ylabel("ego y (left), m")
    ax.set_title(title, fontsize=9)
    ax.legend(handles=[Polygon([[0, 0]], fill=False, edgecolor="tab:green", label="ground truth"),
                       Polygon([[0, 0]], fill=False, edgecolor="tab:red", label=f"predicted, top {top} by score"),
                       Polygon([[0, 0]], color="black", label="ego car, arrow: forward")],
              loc="upper right", fontsize=8)
    ax.grid(True, linewidth=0.3)
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, metadata={"Software": None})
    plt.close(fig)
    return path


def evaluate_detection_run(run_dir: Path, splits_dir: Path, cache_root: Path, world: Path, det_labels: Path,
                           out_dir: Path, metrics_path: Path, current, stage: str = "evaluate_det") -> dict:
    """Score a detection run folder (module docstring); writes the submission, the devkit's
    summary and details, pictures under ``out_dir`` and the metrics JSON; one MLflow run."""
    from dualcross import tracking
    from dualcross.data.sources import open_datasets
    from dualcross.detection.model import BoxTable
    from dualcross.evaluate import measure_speed, picture_indices
    from dualcross.model.fuse import fuse_batchnorm
    from dualcross.model.network import count_parameters
    from dualcross.runtime import configure
    from dualcross.train.data import dataset_of, eval_loader, load_manifest, make_dataset
    from dualcross.train.run import checkpoint_of, load_network, write_json

    cfg, det_cfg = current.eval, current.detection
    runtime = configure(cfg.threads, cfg.precision, cfg.device, None)
    network, params, info = load_network(run_dir, cache_geometry=True, current=current)
    if info.get("task") != "detection":
        raise ValueError(f"{run_dir} holds a {info.get('task', 'segmentation')} run; evaluate_det scores "
                         f"detection runs (stage train_det)")
    manifest = load_manifest(splits_dir, info["shift"])
    split, domain, scenes = eval_split(manifest)
    if dataset_of(domain) != "nuscenes":
        raise ValueError(f"shift {info['shift']}: the devkit's detection evaluation reads nuScenes; {split} is {domain}")
    classes = list(params.detection.classes)
    grid = detection_grid(params.grid)
    dataset = make_dataset(cache_root, domain, scenes, params, train=False, label=1 if split == "target_val" else 0,
                           seed=info["seed"], with_paint=info["network"] == "input_fusion")
    out_dir = Path(out_dir)
    shutil.rmtree(out_dir, ignore_errors=True)
    seed = info["seed"]
    tags = tracking.run_tags(stage, info["shift"], info["method"], info["profile"], seed)
    tags.update({"checkpoint": tracking.repo_relative(checkpoint_of(run_dir, info)), "encoder": info["encoder"],
                 **runtime.describe()})
    with tracking.start_run(experiment=current.tracking.experiment, stage=stage,
                            name=f"{stage}/{info['shift']}/{info['method']}", tags=tags,
                            params={"seed": seed, "encoder": info["encoder"], "eval": dataclasses.asdict(cfg),
                                    "detection": dataclasses.asdict(det_cfg)}) as run:
        network = fuse_batchnorm(network).to(runtime.device, memory_format=torch.channels_last)
        loader = eval_loader(dataset, cfg.batch_size, cfg.num_workers)
        detections = detect(network, loader, classes, grid, det_cfg.max_boxes, det_cfg.score_threshold,
                             runtime.device, runtime.autocast)
        data = open_datasets(Path(world))["nuscenes"]
        poses = {t: data.global_T_ego(t) for t in detections}
        submission = make_submission({t: boxes_of(d) for t, d in detections.items()}, poses)
        result = evaluate_submission(data.db, submission, scenes, out_dir / "devkit", config=det_cfg.eval_config)
        summary_path = out_dir / "devkit" / SUMMARY
        summary = json.loads(summary_path.read_text())
        summary.pop("eval_time", None)                  # a timing: not in a DVC output
        summary_path.write_text(json.dumps(summary, indent=1, sort_keys=True))
        metrics = {"shift": info["shift"], "method": info["method"], "encoder": info["encoder"],
                   "profile": info["profile"], "seed": seed, "dataset": info["dataset"], "split": split,
                   "domain": domain, "samples": len(detections), "scenes": len(scenes),
                   "precision": runtime.precision, "params_m": count_parameters(network) / 1e6,
                   "mAP": result.mean_ap, "NDS": result.nd_score, "tp_errors": result.tp_errors,
                   "class_ap": result.class_ap, "classes_with_gt": result.classes_with_gt,
                   "devkit_config": det_cfg.eval_config}
        write_json(Path(metrics_path), metrics)
        labels = BoxTable.load(Path(det_labels), "nuscenes", classes, grid, 1, 1)
        pictures = []
        for index in picture_indices(len(dataset), cfg.pictures):
            token = dataset.cache.samples[dataset.ids[index]]["token"]      # the record: no images decoded
            title = (f"{info['method']} ({info['encoder']})  {info['shift']}  seed {seed}  {split}  "
                     f"{token[:8]}\nmAP {100 * result.mean_ap:.1f}  NDS {100 * result.nd_score:.1f} (whole split)")
            pictures.append(box_picture(out_dir / "pictures" / f"{index:04d}_{token[:12]}.png",
                                        labels.sample(token), detections[token], grid, title))
        first = next(iter(eval_loader(dataset, 1)))
        speed = measure_speed(network, first, cfg.fps_iterations, runtime.autocast)
        run.log_metrics({"mAP": 100 * result.mean_ap, "NDS": 100 * result.nd_score,
                         **{k: v for k, v in result.tp_errors.items()}, **speed})
        run.log_artifact(Path(metrics_path))
        if pictures:
            run.log_artifact(out_dir / "pictures", "pictures")
    print(f"{info['method']} ({info['encoder']}) {info['shift']} seed {seed}: {split} mAP {100 * result.mean_ap:.1f}, "
          f"NDS {100 * result.nd_score:.1f} on {len(detections)} samples; {speed['ms_per_sample']:.1f} ms per "
          f"frame at batch 1 ({runtime.precision}, {speed['threads']} thread(s))")
    return metrics
