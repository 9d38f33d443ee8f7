"""Stage `train_det`: train a detection run, the LiDAR teacher detector or a camera detector.

The same training as the ``teacher`` / ``student`` stages (dualcross.train.run, the method table,
the loss terms, checkpoints and MLflow), with the centre-heatmap detection head on the BEV
feature and L_GT its focal + box loss against the boxes of ``--det-labels`` (stage det_labels);
``--encoder`` replaces model.encoder (the detection table's ResNet-50 / EfficientNet-B0 rows).
A method with a teacher (DualCross, MonoDistill) reads ``--teacher``, the LiDAR teacher
detector's run folder of the same shift and seed."""
from __future__ import annotations

import argparse
import typing
from pathlib import Path

from dualcross.config import load
from dualcross.model.spec import ModelConfig
from dualcross.tables import PROFILE_ENCODER
from dualcross.train.loop import DivergenceError
from dualcross.train.methods import METHODS, get_method
from dualcross.train.run import execute, read_objective
from stages.common import add_run_arguments

TRAINABLE = sorted(name for name, m in METHODS.items() if m.kind != "evaluate_only")
ENCODERS = typing.get_args(typing.get_type_hints(ModelConfig)["encoder"])


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__)
    add_run_arguments(ap)
    ap.add_argument("--method", required=True, choices=TRAINABLE)
    ap.add_argument("--det-labels", required=True, help="the det_labels folder")
    ap.add_argument("--encoder", default=PROFILE_ENCODER, choices=(PROFILE_ENCODER, *ENCODERS),
                    help=f"camera trunk instead of model.encoder ({PROFILE_ENCODER!r}: model.encoder)")
    ap.add_argument("--teacher", default="", help="the teacher detector's run folder ('' = none)")
    ap.add_argument("--objective", default=None, help="the method's objective JSON (stage params)")
    args = ap.parse_args(argv)
    params = load(args.params)
    method = get_method(args.method)
    if method.kind == "teacher" or method.teacher is None:
        teacher = None                  # dvc.yaml passes the split file in its place
    elif not args.teacher:
        raise SystemExit(f"train_det: method {method.name!r} distils from a {method.teacher!r} detector: "
                         f"pass --teacher <run folder>")
    else:
        teacher = Path(args.teacher)
    # a teacher has no objective file (L_GT only); dvc.yaml passes its stage file in its place
    weights = read_objective(Path(args.objective), args.method) if args.objective and method.kind != "teacher" else None
    kind = "teacher" if method.kind == "teacher" else "student"
    try:
        execute(params, args.method, args.shift, Path(args.splits), Path(args.cache), Path(args.out), teacher,
                stage=f"train_det_{kind}", seed=args.seed, resume=not args.no_resume,
                stop_after=args.stop_after, weights=weights, losses=args.losses,
                train_metrics=args.train_metrics, task="detection",
                encoder=None if args.encoder == PROFILE_ENCODER else args.encoder,
                det_labels=Path(args.det_labels))
    except DivergenceError as err:      # one line, no traceback: the message says what and where
        raise SystemExit(f"train_det {args.shift} {args.method} seed {args.seed}: {err}") from None
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
