"""Stage `student`: train a method on a shift (source labels + LiDAR, target images only).

The teacher a method distils from (``dualcross``: the LiDAR teacher, ``input_fusion_teacher``:
the input-fusion teacher) and the one ``lidar_teacher_on_target`` evaluates (nothing is trained:
the folder gets a run.json pointing at the LiDAR teacher's checkpoint) is ``--teacher <run
folder>``, or ``--teachers <folder>`` holding ``<shift>-<teacher method>-<seed>`` run folders
(stage teacher); every seed has its own teachers. A frozen_depth method (the separate-tasks
table) also reads its depth network, ``--depth-net <run folder>`` (a teacher-stage run of
``depth_net``).
``--objective`` is the method's objective file (stage objective); without it the weights come
from the top-level ``lambda_*`` params. Writes ``<out>/checkpoint.pt``, ``<out>/run.json``, the
per-step losses (``--losses``, default ``<out>/losses.csv``) and the training summary
(``--train-metrics``, default ``<out>/train_metrics.json``)."""
from __future__ import annotations

import argparse
from pathlib import Path

from dualcross.config import load
from stages.common import add_run_arguments
from dualcross.train.methods import METHODS, get_method
from dualcross.train.loop import DivergenceError
from dualcross.train.run import execute, read_objective

STUDENTS = sorted(name for name, m in METHODS.items() if m.kind != "teacher")


def _run_folder(args, needed: str | None, given: str | None, flags: str) -> Path | None:
    """The run folder of the ``needed`` teacher-stage method: ``given``, or ``<teachers>/<shift>-<needed>-<seed>``."""
    if needed is None:
        return None
    if given:
        return Path(given)
    if args.teachers:
        return Path(args.teachers) / f"{args.shift}-{needed}-{args.seed}"
    raise ValueError(f"method {args.method!r} needs its {needed!r} run: pass {flags}")


def teacher_folder(args) -> Path | None:
    """The teacher run a method distils from or evaluates (``--teacher``, or from ``--teachers``)."""
    method = get_method(args.method)
    return _run_folder(args, method.teacher or method.evaluates, args.teacher, "--teacher or --teachers")


def depth_folder(args) -> Path | None:
    """The depth_net run a frozen_depth method lifts with (``--depth-net``, or from ``--teachers``)."""
    return _run_folder(args, get_method(args.method).depth_net, args.depth_net, "--depth-net or --teachers")


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__)
    add_run_arguments(ap)
    ap.add_argument("--method", required=True, choices=STUDENTS)
    ap.add_argument("--teacher", default=None, help="the teacher's run folder")
    ap.add_argument("--teachers", default=None, help="folder of <shift>-<teacher method> run folders")
    ap.add_argument("--depth-net", default=None,
                    help="the depth_net run folder a frozen_depth method lifts with (ignored by the others)")
    ap.add_argument("--objective", default=None, help="the method's objective JSON (stage objective)")
    ap.add_argument("--target-cache", default=None,
                    help="cache of the target images when not --cache (table severity_dial)")
    args = ap.parse_args(argv)
    params = load(args.params)
    weights = read_objective(Path(args.objective), args.method) if args.objective else None
    try:
        execute(params, args.method, args.shift, Path(args.splits), Path(args.cache), Path(args.out),
                teacher_folder(args), stage="student", seed=args.seed, resume=not args.no_resume,
                stop_after=args.stop_after, weights=weights, losses=args.losses, train_metrics=args.train_metrics,
                target_cache=Path(args.target_cache) if args.target_cache else None, depth_dir=depth_folder(args))
    except DivergenceError as err:      # one line, no traceback: the message says what and where
        raise SystemExit(f"student {args.shift} {args.method} seed {args.seed}: {err}") from None
    if args.losses and get_method(args.method).kind == "evaluate_only":
        # an evaluate-only method trains nothing; its declared curve is empty
        Path(args.losses).parent.mkdir(parents=True, exist_ok=True)
        Path(args.losses).write_text("step,loss\n")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
