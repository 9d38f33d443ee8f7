"""Stage `world`: generate the synthetic world, or point at real data (source.dataset)."""
from __future__ import annotations

import argparse
import json
import shutil
from pathlib import Path

from dualcross.config import load
from dualcross.data.sources import real_manifest, synthetic_manifest, write_manifest
from dualcross.world.generate import generate


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--params", default="params.yaml")
    ap.add_argument("--out", required=True, help="output folder (the world or the real-data manifest)")
    ap.add_argument("--workers", type=int, default=2)
    args = ap.parse_args(argv)
    params = load(args.params)
    out = Path(args.out)
    if out.exists():
        shutil.rmtree(out)
    if params.source.dataset == "synthetic":
        summary = generate(params.world, out, workers=args.workers)
        write_manifest(out, synthetic_manifest(out))
        print(json.dumps(summary, indent=2))
    else:
        write_manifest(out, real_manifest(params.source))
        print(f"world: real data, manifest written to {out}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
