"""What the training stages (teacher, student, train_det) share: their command-line arguments."""
from __future__ import annotations

import argparse


def add_run_arguments(ap: argparse.ArgumentParser) -> None:
    """The arguments every training stage (teacher, student) takes besides its method."""
    ap.add_argument("--params", default="params.yaml")
    ap.add_argument("--splits", required=True, help="split manifests folder (stage split)")
    ap.add_argument("--cache", required=True, help="depth-GT cache folder (stage depth_gt)")
    ap.add_argument("--shift", required=True)
    ap.add_argument("--seed", type=int, required=True, help="the training seed (one of params `seeds`)")
    ap.add_argument("--out", required=True, help="run folder")
    ap.add_argument("--losses", default=None, help="per-step CSV (default <out>/losses.csv)")
    ap.add_argument("--train-metrics", default=None, help="summary JSON (default <out>/train_metrics.json)")
    ap.add_argument("--no-resume", action="store_true", help="ignore an existing checkpoint")
    ap.add_argument("--stop-after", type=int, default=None, help=argparse.SUPPRESS)   # tests: a kill
