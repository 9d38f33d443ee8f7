"""World generation speed: samples/s per domain and the cost of one camera image and one LiDAR
sweep, measured side by side in one run (single process; the world stage runs 2 workers).

    python -m benchmarks.bench_world [--profile default] [--samples 4]
"""
from __future__ import annotations

import argparse
import tempfile
import time
from dataclasses import replace
from pathlib import Path

import numpy as np
import yaml

from dualcross.config import SceneGroup, resolve
from dualcross.world import generate as gen


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--params", default="params.yaml")
    ap.add_argument("--profile", default="default")
    ap.add_argument("--samples", type=int, default=4, help="key frames per scene")
    args = ap.parse_args(argv)
    raw = yaml.safe_load(Path(args.params).read_text())
    raw["profile"] = args.profile
    cfg = resolve(raw).world
    domains = [("boston day dry", "nuscenes", "boston-seaport", False, False),
               ("singapore night", "nuscenes", "singapore-onenorth", True, False),
               ("singapore rain", "nuscenes", "singapore-hollandvillage", False, True),
               ("lyft day", "lyft", "Palo Alto", False, False)]
    t0 = time.perf_counter()
    for _, ds, loc, _, _ in domains:
        gen._SCENERY.setdefault(loc, gen.build_location(loc, cfg))
    maps_s = time.perf_counter() - t0
    print(f"profile {args.profile}: image_scale {cfg.image_scale}, LiDAR azimuth {cfg.lidar_azimuth_step_deg} deg, "
          f"{cfg.sweeps_per_keyframe} sweeps/key frame; {len(domains)} maps built in {maps_s:.1f} s")
    rows = []
    with tempfile.TemporaryDirectory() as tmp:
        for name, ds, loc, night, rain in domains:
            c = replace(cfg, samples_per_scene=args.samples,
                        scenes=[SceneGroup(ds, loc, night, rain, 1)])
            job = gen.plan_jobs(c)[0]
            t = time.perf_counter()
            gen._run_job((job, c, tmp))
            dt = time.perf_counter() - t
            rows.append((name, args.samples / dt, dt / args.samples))
    base = rows[0][1]
    print(f"{'domain':<18}{'samples/s':>10}{'s/sample':>10}{'vs day':>8}")
    for name, sps, sp in rows:
        print(f"{name:<18}{sps:>10.2f}{sp:>10.2f}{sps / base:>8.2f}")
    mean = float(np.mean([r[1] for r in rows]))
    print(f"mean {mean:.2f} samples/s per process; 2 workers -> about {2 * mean:.2f} samples/s")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
