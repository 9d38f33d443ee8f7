"""Stage `report`: reports/results.json (flat records) and reports/tables.md (the paper's tables
with our numbers beside the paper's) from the evaluations of the configured shifts and methods."""
from __future__ import annotations

import argparse
from pathlib import Path

from dualcross.config import load
from dualcross.report.results import write_report


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--params", default="params.yaml")
    ap.add_argument("--eval", required=True, help="folder of evaluation metrics (<shift>-<method>.json)")
    ap.add_argument("--out", required=True)
    args = ap.parse_args(argv)
    params = load(args.params)
    files = [Path(args.eval) / f"{s}-{m}.json" for s in params.shifts for m in params.methods]
    records = write_report(files, Path(args.out))
    print(f"report: {len(records)} records from {len(files)} evaluations -> {args.out}/results.json, tables.md")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
