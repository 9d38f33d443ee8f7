"""Stage `teacher`: train a shift's teacher on the source (L_GT only): the LiDAR teacher
(``--method lidar_teacher``, the default) or the input-fusion teacher (``--method input_fusion``).

Writes ``<out>/checkpoint.pt`` and ``<out>/run.json`` (dualcross.train.run), the per-step losses
(``--losses``, default ``<out>/losses.csv``, a DVC plot) and the training summary
(``--train-metrics``, default ``<out>/train_metrics.json``). A killed run restarted with the same
params and data resumes from its checkpoint."""
from __future__ import annotations

import argparse
from pathlib import Path

from dualcross.config import load
from stages import add_run_arguments
from dualcross.train.methods import METHODS
from dualcross.train.run import execute

TEACHERS = sorted(name for name, m in METHODS.items() if m.kind == "teacher")


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__)
    add_run_arguments(ap)
    ap.add_argument("--method", default="lidar_teacher", choices=TEACHERS)
    args = ap.parse_args(argv)
    params = load(args.params)
    execute(params, args.method, args.shift, Path(args.splits), Path(args.cache), Path(args.out), None,
            stage="teacher", resume=not args.no_resume, stop_after=args.stop_after, losses=args.losses,
            train_metrics=args.train_metrics)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
