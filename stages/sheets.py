"""Stage `sheets`: a contact sheet per domain (6 cameras with LiDAR coloured by depth + BEV
labels) and the per-domain world statistics, measured on the data on disk."""
from __future__ import annotations

import argparse
import json
from pathlib import Path

import numpy as np

from dualcross.config import load
from dualcross.data.cache import Cache
from dualcross.data.sources import open_datasets
from dualcross.data.splits import SceneInfo, domains_of
from dualcross.data.worldstats import world_statistics
from dualcross.viz import contact_sheet, points_on_image, save_rgb


def domain_name(kind: str, rec: dict) -> str:
    dom = domains_of(SceneInfo(rec["scene"], rec["description"], rec["location"], kind))
    if kind == "lyft":
        return "lyft"
    city = "boston" if "boston" in dom else "singapore"
    return f"{city}-{'night' if 'night' in dom else 'day'}-{'rain' if 'rain' in dom else 'dry'}"


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--params", default="params.yaml")
    ap.add_argument("--world", required=True)
    ap.add_argument("--cache", required=True)
    ap.add_argument("--out", required=True)
    args = ap.parse_args(argv)
    params = load(args.params)
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    written = []
    for kind in ("nuscenes", "lyft"):
        folder = Path(args.cache) / kind
        if not folder.is_dir():
            continue
        cache = Cache(folder)
        seen = set()
        for i, rec in enumerate(cache.samples):
            name = domain_name(kind, rec)
            if name in seen:
                continue
            seen.add(name)
            images, titles = [], []
            for c, cam in enumerate(rec["cameras"]):
                img = cache.image(i, c)
                native = cam["width"], cam["height"]
                uvd = cache.camera_points(i, c)[::4].copy()
                uvd[:, 0] = (uvd[:, 0] + 0.5) * img.shape[1] / native[0] - 0.5      # native -> stored pixels
                uvd[:, 1] = (uvd[:, 1] + 0.5) * img.shape[0] / native[1] - 0.5
                images.append(points_on_image(np.ascontiguousarray(img), uvd))
                titles.append(cam["channel"])
            # the classes this sample has labels for (the cache's valid: Lyft has no map layers)
            described = f"  \"{rec['description']}\"" if rec["description"] else ""
            sheet = contact_sheet(images, titles, cache.labels(i), list(cache.index["classes"]),
                                  f"{name}  scene {rec['scene']}{described}  ({rec['location']})",
                                  cell_m=params.grid.xbound[2], valid=cache.valid[i],
                                  dataset=cache.index.get("dataset", kind))
            save_rgb(out / "contact_sheets" / f"{name}.png", sheet)
            written.append(name)
    stats = world_statistics(open_datasets(Path(args.world)))
    stats["sheets"] = written
    (out / "world_stats.json").write_text(json.dumps(stats, indent=1))
    print(json.dumps(stats, indent=1))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
