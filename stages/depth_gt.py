"""Stage `depth_gt`: per dataset, the cache of camera records, BEV labels and projected LiDAR."""
from __future__ import annotations

import argparse
import json
from pathlib import Path

from dualcross.config import load
from dualcross.data.cache import build_cache
from dualcross.data.devkit import DataError
from dualcross.data.sources import open_datasets


def needed_scenes(split_dir: Path) -> set[str]:
    names: set[str] = set()
    for f in sorted(split_dir.glob("*.json")):
        if f.name in ("splits.json", "counts.json"):
            continue
        m = json.loads(f.read_text())
        for part in ("source_train", "source_val", "target_train", "target_val"):
            names.update(m[part])
        for parts in m["phases"].values():
            for v in parts.values():
                names.update(v)
    return names


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--params", default="params.yaml")
    ap.add_argument("--world", required=True)
    ap.add_argument("--splits", required=True)
    ap.add_argument("--out", required=True)
    args = ap.parse_args(argv)
    params = load(args.params)
    scenes = needed_scenes(Path(args.splits))
    summary = {}
    for kind, data in open_datasets(Path(args.world)).items():
        if not scenes & {s.name for s in data.scenes()}:
            print(f"depth_gt: no configured shift uses {kind}; no cache for it")
            continue
        summary[kind] = build_cache(data, scenes, Path(args.out) / kind, params.grid, params.labels, params.depth_gt)
    Path(args.out, "summary.json").write_text(json.dumps(summary, indent=1))
    print(json.dumps(summary, indent=1))
    return 0


if __name__ == "__main__":
    try:
        raise SystemExit(main())
    except DataError as err:           # a damaged or missing input: the file's name, not a traceback
        raise SystemExit(f"depth_gt: error: {err}") from None
