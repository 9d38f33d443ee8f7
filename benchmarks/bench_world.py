"""World generation speed: samples/s per domain at two counts of LiDAR sweeps per key frame
(the profile's and ``--sweeps``), measured side by side in one run (single process; the world
stage runs 2 workers), and from their difference the cost of one LiDAR sweep.

    python -m benchmarks.bench_world [--profile default] [--samples 4] [--sweeps 4]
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
    ap.add_argument("--sweeps", type=int, default=4, help="sweeps per key frame to compare with the profile's")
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
    counts = [cfg.sweeps_per_keyframe, args.sweeps]
    times: dict[tuple[str, int], float] = {}
    with tempfile.TemporaryDirectory() as tmp:
        for name, ds, loc, night, rain in domains:
            for sweeps in counts:           # interleaved, so that a change of machine load hits both
                c = replace(cfg, samples_per_scene=args.samples, sweeps_per_keyframe=sweeps,
                            scenes=[SceneGroup(ds, loc, night, rain, 1, 0)])
                job = gen.plan_jobs(c)[0]
                t = time.perf_counter()
                gen._run_job((job, c, str(Path(tmp) / f"{sweeps}")))
                times[name, sweeps] = time.perf_counter() - t
    a, b = counts
    print(f"{'domain':<18}" + "".join(f"{f's/sample {n} sw':>15}" for n in counts) + f"{'ratio':>8}{'s/sweep':>9}")
    for name, *_ in domains:
        ta, tb = times[name, a] / args.samples, times[name, b] / args.samples
        per_sweep = (tb - ta) / (b - a) if b != a else float("nan")
        print(f"{name:<18}{ta:>15.2f}{tb:>15.2f}{tb / ta:>8.2f}{per_sweep:>9.3f}")
    for n in counts:
        mean = float(np.mean([args.samples / times[name, n] for name, *_ in domains]))
        print(f"{n} sweeps/key frame: mean {mean:.2f} samples/s per process; 2 workers -> about {2 * mean:.2f} samples/s")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
