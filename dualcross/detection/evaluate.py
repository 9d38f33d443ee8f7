"""Score a detection submission with the devkit's ``DetectionEval`` on a list of scenes.

The devkit picks the evaluated samples from ``eval_set``: a predefined split name
(``create_splits_scenes``: train, val, mini_val, ...) or, since devkit 1.2, a custom split read
from ``<dataroot>/<version>/splits.json``. Our scene lists (the split stage's manifests; its
``splits.json`` has exactly that format) are neither predefined nor stored in the dataset folder,
which is a stage output or a read-only copy of real nuScenes.

SceneListEval is the adapter: a DetectionEval whose constructor takes scene names instead of a
split name and then does what the devkit's constructor does for a custom split, with the devkit's
own functions (``get_samples_of_scenes``, ``load_prediction_of_sample_tokens``,
``load_gt_of_sample_tokens``, ``add_center_dist``, ``filter_eval_boxes``). Matching, AP, the TP
errors and NDS are the devkit's ``evaluate``/``main``, untouched; tests/test_detection_eval.py
checks that the adapter gives the same numbers as the unmodified DetectionEval reading a custom
``splits.json``. The same code scores real nuScenes (e.g. the devkit's official ``val`` scenes,
dualcross.data.devkit.official_nuscenes_split).

The metrics are the devkit's ``metrics_summary.json`` (written into the output folder with
``metrics_details.json`` and the submission). mAP and NDS average over all ten detection classes,
as the devkit defines them; a class without ground truth in the evaluated scenes has AP 0 and TP
errors 1 (NaN for those the devkit skips for cones and barriers). The synthetic world has no
cones or barriers, so its mAP is at most 0.8; DetectionResult.classes_with_gt says which classes
had ground truth.
"""
from __future__ import annotations

import contextlib
import io
import json
import os
from dataclasses import dataclass, field
from pathlib import Path

from dualcross.detection.submission import write_submission

SUBMISSION = "detection_submission.json"
SUMMARY = "metrics_summary.json"
ERROR_NAMES = {"trans_err": "mATE", "scale_err": "mASE", "orient_err": "mAOE", "vel_err": "mAVE",
               "attr_err": "mAAE"}


def scene_sample_tokens(nusc, scene_names: list[str]) -> list[str]:
    """The sample tokens of the named scenes, through the devkit (in its table order)."""
    from nuscenes.eval.common.loaders import get_samples_of_scenes
    known = {s["name"] for s in nusc.scene}
    missing = sorted(set(scene_names) - known)
    if missing:
        raise ValueError(f"scenes not in {nusc.version}: {', '.join(missing[:10])}")
    return get_samples_of_scenes(scene_names=list(scene_names), nusc=nusc)


def split_scenes(splits_json: Path, name: str) -> list[str]:
    """The scene names of a named split in the split stage's splits.json (devkit custom-split format)."""
    named = json.loads(Path(splits_json).read_text())
    if name not in named:
        raise ValueError(f"{splits_json} has no split {name!r}; it has {', '.join(sorted(named))}")
    return list(named[name])


def _detection_eval_class():
    from nuscenes.eval.common.loaders import (add_center_dist, filter_eval_boxes, load_gt_of_sample_tokens,
                                              load_prediction_of_sample_tokens)
    from nuscenes.eval.detection.data_classes import DetectionBox
    from nuscenes.eval.detection.evaluate import DetectionEval

    class SceneListEval(DetectionEval):
        """DetectionEval on the samples of ``scene_names`` (the devkit's custom-split path)."""

        def __init__(self, nusc, config, result_path: str, scene_names: list[str], output_dir: str,
                     verbose: bool = False, name: str = "dualcross_scenes"):
            self.nusc = nusc
            self.result_path = result_path
            self.eval_set = name
            self.output_dir = output_dir
            self.verbose = verbose
            self.cfg = config
            assert os.path.exists(result_path), "Error: The result file does not exist!"
            self.plot_dir = os.path.join(self.output_dir, "plots")
            os.makedirs(self.plot_dir, exist_ok=True)
            tokens = scene_sample_tokens(nusc, scene_names)
            self.pred_boxes, self.meta = load_prediction_of_sample_tokens(
                self.result_path, self.cfg.max_boxes_per_sample, DetectionBox, sample_tokens=tokens, verbose=verbose)
            self.gt_boxes = load_gt_of_sample_tokens(nusc, tokens, DetectionBox, verbose=verbose)
            assert set(self.pred_boxes.sample_tokens) == set(self.gt_boxes.sample_tokens), \
                "Samples in split doesn't match samples in predictions."
            self.pred_boxes = add_center_dist(nusc, self.pred_boxes)
            self.gt_boxes = add_center_dist(nusc, self.gt_boxes)
            self.pred_boxes = filter_eval_boxes(nusc, self.pred_boxes, self.cfg.class_range, verbose=verbose)
            self.gt_boxes = filter_eval_boxes(nusc, self.gt_boxes, self.cfg.class_range, verbose=verbose)
            self.sample_tokens = self.gt_boxes.sample_tokens

    return SceneListEval


@dataclass
class DetectionResult:
    mean_ap: float                         # the devkit's mAP (over the ten classes)
    nd_score: float                        # NDS
    tp_errors: dict[str, float]            # mATE, mASE, mAOE, mAVE, mAAE
    class_ap: dict[str, float]             # per class, averaged over the distance thresholds
    class_ap_by_threshold: dict[str, dict[float, float]]   # class -> {threshold (m): AP}
    class_tp_errors: dict[str, dict[str, float]]
    classes_with_gt: list[str] = field(default_factory=list)   # after the devkit's filtering
    summary: dict = field(default_factory=dict)               # metrics_summary.json as written
    output_dir: Path | None = None


def evaluate_submission(nusc, submission: dict | Path, scene_names: list[str], output_dir: Path,
                        config="detection_cvpr_2019", verbose: bool = False,
                        render_curves: bool = False) -> DetectionResult:
    """Score a submission (a dict, written to ``output_dir``, or a JSON file) on the samples of
    ``scene_names`` with the devkit; ``nusc`` is a NuScenes object (DriveData.db). ``config`` is
    the name of a devkit configuration or a DetectionConfig (the CVPR 2019 one, the benchmark's,
    by default)."""
    from nuscenes.eval.common.config import config_factory
    output_dir = Path(output_dir)
    output_dir.mkdir(parents=True, exist_ok=True)
    if isinstance(submission, dict):
        path = write_submission(submission, output_dir / SUBMISSION)
        results = submission["results"]
    else:
        path = Path(submission)
        results = json.loads(path.read_text())["results"]
    tokens = scene_sample_tokens(nusc, scene_names)
    missing = [t for t in tokens if t not in results]
    if missing:
        raise ValueError(f"the submission lacks {len(missing)} of the {len(tokens)} samples of the scenes "
                         f"(e.g. {missing[0]}); give every sample, with an empty list if nothing is detected")
    cls = _detection_eval_class()
    out = io.StringIO()
    with contextlib.redirect_stdout(out) if not verbose else contextlib.nullcontext():
        cfg = config_factory(config) if isinstance(config, str) else config
        ev = cls(nusc, cfg, str(path), list(scene_names), str(output_dir), verbose=verbose)
        summary = ev.main(plot_examples=0, render_curves=render_curves)
    with_gt = sorted({b.detection_name for b in ev.gt_boxes.all})
    return DetectionResult(
        mean_ap=float(summary["mean_ap"]), nd_score=float(summary["nd_score"]),
        tp_errors={ERROR_NAMES[k]: float(v) for k, v in summary["tp_errors"].items()},
        class_ap={k: float(v) for k, v in summary["mean_dist_aps"].items()},
        class_ap_by_threshold={k: {float(th): float(ap) for th, ap in v.items()}
                               for k, v in summary["label_aps"].items()},
        class_tp_errors={k: dict(v) for k, v in summary["label_tp_errors"].items()},
        classes_with_gt=with_gt, summary=summary, output_dir=output_dir)
