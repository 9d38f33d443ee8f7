"""Stage `det_labels`: the ground-truth detection boxes of every nuScenes sample the manifests use.

Per sample, in its ego frame (the key-frame LIDAR_TOP ego pose): centre, size (w, l, h), yaw,
velocity (null where the devkit cannot estimate it), the nuScenes detection class and the LiDAR +
radar point count, read through the devkit (dualcross.detection.labels.sample_labels) from the
same annotations as the segmentation labels. Detection training (stage ``train_det``) encodes its
targets from this file; the evaluation reads the ground truth through the devkit itself.
Lyft has no detection table, so only the nuScenes dataset gets a file."""
from __future__ import annotations

import argparse
import json
from pathlib import Path

from tqdm import tqdm

from dualcross.config import load
from dualcross.data.sources import open_datasets
from dualcross.detection.classes import DETECTION_CLASSES
from dualcross.detection.labels import sample_labels
from dualcross.detection.model import LABELS_FILE, labels_record
from stages.depth_gt import needed_scenes


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--params", default="params.yaml")
    ap.add_argument("--world", required=True)
    ap.add_argument("--splits", required=True)
    ap.add_argument("--out", required=True)
    args = ap.parse_args(argv)
    load(args.params)                                   # the params must be valid; none is read
    datasets = open_datasets(Path(args.world))
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    if "nuscenes" not in datasets:
        raise SystemExit(f"det_labels: {args.world} has no nuScenes dataset; the detection tables need one")
    data = datasets["nuscenes"]
    wanted = needed_scenes(Path(args.splits))
    scenes = [s for s in data.db.scene if s["name"] in wanted]
    samples, counts = {}, {c: 0 for c in DETECTION_CLASSES}
    for scene in tqdm(scenes, desc="det_labels", unit="scene"):
        for token in data.sample_tokens(scene["token"]):
            labels = sample_labels(data, token)
            samples[token] = labels_record(labels)
            for name in labels.names:
                counts[name] += 1
    record = {"dataset": "nuscenes", "frame": "sample ego (key-frame LIDAR_TOP ego pose)",
              "classes": list(DETECTION_CLASSES), "boxes_per_class": counts, "samples": samples}
    (out / LABELS_FILE.format(dataset="nuscenes")).write_text(json.dumps(record, sort_keys=True))
    print(f"det_labels: {len(samples)} samples of {len(scenes)} scenes; boxes per class: "
          + ", ".join(f"{k} {v}" for k, v in counts.items() if v))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
