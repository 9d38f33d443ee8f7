"""World stage: its two phases before and after the speed work, side by side in one run.

    python -m benchmarks.bench_world_phases [--profile default] [--scenes 6]   # about 3 minutes
    python -m benchmarks.bench_world_phases --world data/world      # + depth_gt's two sides

* **maps**: building every location's map (road network, ground raster, scenery) and writing its
  map files, one location after the other in the main process (before) against the pool of
  ``generate`` (after: two workers, then the scene workers fork);
* **dynamic objects of a frame**: the boxes of every mover at one time, by one ``Mover.pose``
  call per mover (before: three shapely calls each) against ``Scene.poses`` (after: one
  vectorised GEOS call per point for all movers). A scene renders ``samples x (sweeps + 1 +
  cameras)`` such frames, and annotates each key frame once more;
* **scenes in the pool of 2**: rendering scenes in two worker processes whose BLAS and OpenCV
  keep their own thread pools (before) against one thread each (after);
* **depth_gt** (with ``--world``, a generated world of the profile): the cache of the nuScenes
  samples of ``--cache-scenes`` scenes in one process (before) against two workers (after).

Both sides give the same bytes (``tests/test_world.py``); this prints only times and ratios.
"""
from __future__ import annotations

import argparse
import multiprocessing as mp
import tempfile
import time
from pathlib import Path

import numpy as np
import yaml

from dualcross.config import resolve
from dualcross.world import generate as gen
from dualcross.world.raycast import PEDESTRIAN, VEHICLE
from dualcross.world.scene import PEDESTRIAN_CATEGORY
from dualcross.workers import forked_pool


def boxes_one_by_one(scene, t: float) -> np.ndarray:
    """The code before: one Mover.pose per mover (centre and yaw of the frame's boxes)."""
    n = len(scene.movers)
    centre, yaw, kind = np.zeros((n, 3), np.float32), np.zeros(n, np.float32), np.zeros(n, np.int16)
    for i, m in enumerate(scene.movers):
        xy, heading = m.pose(t)
        centre[i] = (xy[0], xy[1], m.size[2] / 2)
        yaw[i] = heading
        kind[i] = PEDESTRIAN if m.category == PEDESTRIAN_CATEGORY else VEHICLE
    return centre


def in_child(fn, *args):
    """``fn(*args)`` in a forked child process. This process must not run OpenCV's parallel code
    itself before it forks the pools: OpenCV's thread pool does not survive a fork, and a worker
    forked after it ran deadlocks in its first parallel call."""
    child = mp.get_context("fork").Process(target=fn, args=args)      # not a daemon: it may fork a pool
    child.start()
    child.join()
    if child.exitcode != 0:
        raise SystemExit(f"bench_world_phases: {fn.__name__} failed in its child process ({child.exitcode})")


def _serial_maps(tasks) -> None:
    for task in tasks:          # the code before: one map after another in one process
        gen._map_job(task)


def scenes_pool(cfg, jobs, n: int) -> None:
    step = max(1, len(jobs) // n)
    picked = jobs[::step][:n]
    times = {}
    with tempfile.TemporaryDirectory() as tmp:
        for name, make_pool in (("own thread pools", mp.get_context("fork").Pool), ("one thread each", forked_pool)):
            t = time.perf_counter()
            with make_pool(2) as pool:
                list(pool.imap(gen._run_job, [(j, cfg, str(Path(tmp) / name)) for j in picked]))
            times[name] = time.perf_counter() - t
    a, b = times.values()
    print(f"{len(picked)} scenes in a pool of 2: " + ", ".join(f"{k} {v:.1f} s" for k, v in times.items())
          + f": {a / b:.2f}x")


def depth_gt_workers(raw: dict, world: Path, n: int) -> None:
    from dualcross.data.cache import build_cache
    from dualcross.data.sources import open_datasets
    params = resolve(raw)
    data = open_datasets(world)["nuscenes"]
    names = {s.name for s in data.scenes()[:n]}
    times = {}
    with tempfile.TemporaryDirectory() as tmp:
        for workers in (1, 2):
            t = time.perf_counter()
            in_child(build_cache, data, names, Path(tmp) / str(workers), params.grid, params.labels,
                     params.depth_gt, workers)
            times[workers] = time.perf_counter() - t
    print(f"depth_gt, {n} nuScenes scenes: one process {times[1]:.1f} s, two workers {times[2]:.1f} s: "
          f"{times[1] / times[2]:.2f}x")


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--params", default="params.yaml")
    ap.add_argument("--profile", default="default")
    ap.add_argument("--scenes", type=int, default=6, help="scenes whose frames are timed")
    ap.add_argument("--pool-scenes", type=int, default=12, help="scenes rendered in the pool, each side")
    ap.add_argument("--world", default="", help="a world of the profile (data/world): time depth_gt too")
    ap.add_argument("--cache-scenes", type=int, default=24, help="nuScenes scenes cached, each side")
    args = ap.parse_args(argv)
    raw = yaml.safe_load(Path(args.params).read_text())
    raw["profile"] = args.profile
    cfg = resolve(raw).world
    jobs = gen.plan_jobs(cfg)
    dataset_of = {j.location: j.dataset for j in jobs}
    locations = sorted(dataset_of)
    with tempfile.TemporaryDirectory() as tmp:
        t = time.perf_counter()
        in_child(_serial_maps, [(loc, dataset_of[loc], cfg, str(Path(tmp) / "serial")) for loc in locations])
        serial = time.perf_counter() - t
        t = time.perf_counter()
        with mp.get_context("fork").Pool(2) as pool:
            for loc, scenery in pool.imap_unordered(
                    gen._map_job, [(loc, dataset_of[loc], cfg, str(Path(tmp) / "pool")) for loc in locations]):
                gen._SCENERY[loc] = scenery
        pooled = time.perf_counter() - t
    print(f"profile {args.profile}: {len(jobs)} scenes, {len(locations)} maps")
    print(f"maps (build + files): one after another {serial:.1f} s, pool of 2 {pooled:.1f} s: "
          f"{serial / pooled:.2f}x")
    step = max(1, len(jobs) // args.scenes)
    before = after = 0.0
    frames = movers = 0
    per_scene = cfg.samples_per_scene * (cfg.sweeps_per_keyframe + 1 + 6 + 1)
    for job in jobs[::step][:args.scenes]:
        scene, _ = gen.scene_of(job, cfg, gen._SCENERY[job.location])
        times = np.linspace(0.0, scene.duration, 12)
        for t_ in times:       # interleaved, so that a change of machine load hits both sides
            t = time.perf_counter()
            boxes_one_by_one(scene, float(t_))
            before += time.perf_counter() - t
            t = time.perf_counter()
            scene.boxes(float(t_))
            after += time.perf_counter() - t
        frames += len(times)
        movers += len(scene.movers) * len(times)
    scenes_pool(cfg, jobs, args.pool_scenes)
    if args.world:
        depth_gt_workers(raw, Path(args.world), args.cache_scenes)
    print(f"dynamic objects of a frame ({movers / frames:.0f} movers on average, {frames} frames): "
          f"one pose per mover {1e3 * before / frames:.2f} ms, vectorised {1e3 * after / frames:.2f} ms: "
          f"{before / after:.1f}x; about {per_scene * (before - after) / frames:.2f} s less per scene "
          f"({per_scene} frames a nuScenes scene: 6 cameras)")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
