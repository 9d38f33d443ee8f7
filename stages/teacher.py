"""Stage `teacher`: train a shift's teacher on the source (L_GT only) with one training seed: the
LiDAR teacher (``--method lidar_teacher``, the default) or the input-fusion teacher
(``--method input_fusion``).

Writes ``<out>/checkpoint.pt``, ``<out>/run.json``, ``<out>/losses.csv`` and
``<out>/train_metrics.json`` (dualcross.train.run); ``--losses`` / ``--train-metrics`` get copies
(the DVC plot and metrics files). A killed run restarted with the same params, seed and data
resumes from its checkpoint."""
from __future__ import annotations

import argparse
from pathlib import Path

from dualcross.config import load
from stages.common import add_run_arguments
from dualcross.train.methods import METHODS
from dualcross.train.loop import DivergenceError
from dualcross.train.run import execute

TEACHERS = sorted(name for name, m in METHODS.items() if m.kind == "teacher")


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__)
    add_run_arguments(ap)
    ap.add_argument("--method", default="lidar_teacher", choices=TEACHERS)
    args = ap.parse_args(argv)
    params = load(args.params)
    try:
        execute(params, args.method, args.shift, Path(args.splits), Path(args.cache), Path(args.out), None,
                stage="teacher", seed=args.seed, resume=not args.no_resume, stop_after=args.stop_after,
                losses=args.losses, train_metrics=args.train_metrics)
    except DivergenceError as err:      # one line, no traceback: the message says what and where
        raise SystemExit(f"teacher {args.shift} {args.method} seed {args.seed}: {err}") from None
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
