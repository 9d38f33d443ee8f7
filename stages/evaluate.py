"""Stage `evaluate`: a trained run folder on its shift's target val and source val.

Writes ``--metrics`` (default ``<out>/metrics.json``: IoU all/near/mid/far per class, depth CEE,
parameters, FPS) and ``<out>/pictures/`` (cameras + predicted BEV + ground truth of ``eval.pictures`` target-val
samples). The model is rebuilt with the params it was trained with (stored in its checkpoint);
only ``eval`` and ``tracking`` come from ``--params``."""
from __future__ import annotations

import argparse
from pathlib import Path

from dualcross.config import load
from dualcross.evaluate import evaluate_run


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--params", default="params.yaml")
    ap.add_argument("--splits", required=True, help="split manifests folder (stage split)")
    ap.add_argument("--cache", required=True, help="depth-GT cache folder (stage depth_gt)")
    ap.add_argument("--model", required=True, help="run folder of stage teacher or student")
    ap.add_argument("--out", required=True, help="evaluation folder (pictures/, and metrics.json)")
    ap.add_argument("--metrics", default=None, help="metrics JSON (default <out>/metrics.json)")
    ap.add_argument("--target-cache", default=None,
                    help="cache of the target-val images when not --cache (table severity_dial)")
    args = ap.parse_args(argv)
    params = load(args.params)
    metrics = evaluate_run(Path(args.model), Path(args.splits), Path(args.cache), Path(args.out), params,
                           metrics_path=args.metrics,
                           target_cache=Path(args.target_cache) if args.target_cache else None)
    if not metrics:                     # a rank other than 0 of a sharded evaluation writes nothing
        return 0
    iou = metrics["target_val"]["iou"] if metrics["target_val"] else {}
    print(f"{metrics['method']} {metrics['shift']}: target-val IoU "
          + ", ".join(f"{k} {'-' if v is None else f'{100 * v:.1f}'}" for k, v in iou.items()))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
