"""Stage `depth_gt`: per dataset, the cache of camera records, BEV labels and projected LiDAR.

``--nsweeps`` replaces ``depth_gt.nsweeps`` and ``--datasets`` limits the datasets: the
LiDAR-density caches (stage ``depth_gt_sweeps@sweeps<k>``, table lidar_density)."""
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
    ap.add_argument("--nsweeps", type=int, default=None, help="aggregated LiDAR sweeps (default depth_gt.nsweeps)")
    ap.add_argument("--datasets", nargs="+", default=None, choices=("nuscenes", "lyft"),
                    help="only these datasets (default: every one a configured shift uses)")
    ap.add_argument("--workers", type=int, default=2,
                    help="processes computing the samples (the bytes written do not depend on it)")
    args = ap.parse_args(argv)
    params = load(args.params)
    depth = params.depth_gt
    if args.nsweeps is not None:
        import dataclasses
        have = params.world.sweeps_per_keyframe + 1
        if params.source.dataset == "synthetic" and args.nsweeps > have:
            raise SystemExit(f"depth_gt: --nsweeps {args.nsweeps}: the world has {have} sweeps per key frame "
                             f"(world.sweeps_per_keyframe = {have - 1}); raise it to {args.nsweeps - 1}")
        depth = dataclasses.replace(depth, nsweeps=args.nsweeps)
    scenes = needed_scenes(Path(args.splits))
    summary = {}
    for kind, data in open_datasets(Path(args.world)).items():
        if args.datasets is not None and kind not in args.datasets:
            continue
        if not scenes & {s.name for s in data.scenes()}:
            print(f"depth_gt: no configured shift uses {kind}; no cache for it")
            continue
        summary[kind] = build_cache(data, scenes, Path(args.out) / kind, params.grid, params.labels, depth,
                                    workers=args.workers)
    Path(args.out, "summary.json").write_text(json.dumps(summary, indent=1))
    print(json.dumps(summary, indent=1))
    return 0


if __name__ == "__main__":
    try:
        raise SystemExit(main())
    except DataError as err:           # a damaged or missing input: the file's name, not a traceback
        raise SystemExit(f"depth_gt: error: {err}") from None
