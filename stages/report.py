"""Stage `report`: reports/results.json (per-seed and aggregate records), reports/tables.md (the
paper's tables with our mean ± 95 % interval beside the paper's) and reports/claims.md / .json
(each claim of the paper, the comparison that tests it and its verdict), from the evaluations of
the configured shifts, methods and seeds."""
from __future__ import annotations

import argparse
from pathlib import Path

from dualcross.config import load
from dualcross.report.results import write_report


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--params", default="params.yaml")
    ap.add_argument("--eval", required=True, help="folder of evaluation metrics (<shift>-<method>-<seed>.json)")
    ap.add_argument("--out", required=True)
    args = ap.parse_args(argv)
    params = load(args.params)
    files = [Path(args.eval) / f"{s}-{m}-{seed}.json" for s in params.shifts for m in params.methods
             for seed in params.seeds]
    context = {"shifts": list(params.shifts), "methods": list(params.methods), "seeds": list(params.seeds)}
    records = write_report(files, Path(args.out), context)
    print(f"report: {len(records)} records from {len(files)} evaluations -> {args.out}/results.json, "
          f"tables.md, claims.md")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
