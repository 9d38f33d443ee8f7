"""Stage `evaluate_det`: a detection run folder (stage train_det) scored by the nuScenes devkit.

Writes ``--out`` (the submission, the devkit's ``metrics_summary.json`` without its run time and
``metrics_details.json``, and BEV box pictures of ``eval.pictures`` samples) and ``--metrics``
(mAP, NDS, the TP errors and per-class AP; dualcross.detection.run_eval)."""
from __future__ import annotations

import argparse
from pathlib import Path

from dualcross.config import load
from dualcross.detection.run_eval import evaluate_detection_run


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--params", default="params.yaml")
    ap.add_argument("--splits", required=True, help="split manifests folder (stage split)")
    ap.add_argument("--cache", required=True, help="depth-GT cache folder (stage depth_gt)")
    ap.add_argument("--world", required=True, help="the dataset folder (stage world), read through the devkit")
    ap.add_argument("--det-labels", required=True, help="the det_labels folder (pictures)")
    ap.add_argument("--model", required=True, help="run folder of stage train_det")
    ap.add_argument("--out", required=True)
    ap.add_argument("--metrics", required=True, help="metrics JSON")
    args = ap.parse_args(argv)
    params = load(args.params)
    evaluate_detection_run(Path(args.model), Path(args.splits), Path(args.cache), Path(args.world),
                           Path(args.det_labels), Path(args.out), Path(args.metrics), params)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
