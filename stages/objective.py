"""Stage `objective`: the loss weights a method uses, as a small file its students depend on.

The students' DVC stages depend on this file instead of on the top-level ``lambda_*`` params, so
``dvc exp run -S lambda_T=0.5`` re-runs exactly the students whose objective contains L_T: the
file of a method without the teacher term does not change, and DVC skips its students."""
from __future__ import annotations

import argparse
import json
from pathlib import Path

from dualcross.config import load
from dualcross.train.methods import get_method


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--params", default="params.yaml")
    ap.add_argument("--method", required=True)
    ap.add_argument("--out", required=True, help="the objective JSON file")
    args = ap.parse_args(argv)
    method = get_method(args.method)
    weights = method.weights(load(args.params))
    out = Path(args.out)
    out.parent.mkdir(parents=True, exist_ok=True)
    out.write_text(json.dumps({"method": method.name, "weights": weights}, indent=1, sort_keys=True) + "\n")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
