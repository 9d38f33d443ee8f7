"""Benchmark: where a default-profile training step spends its time, before and after.

    python -m benchmarks.bench_step                 # about 4 minutes
    python -m benchmarks.bench_step --steps 12 --methods dualcross

Two steps of the synthetic default profile (small trunk, lean decoder, 64x176 input, 5 of 6
cameras, 100x100 BEV at 0.5 m, batch 4 + 4 target): ``lss`` (source only) and ``dualcross``
(source + target batch, frozen LiDAR teacher, L_T, L_dp, D1, D2). Each under two paths, side by
side in one run:

* **before**: the data path and settings of the code before the speed work: JPEGs decoded from
  the world's files every time and torchvision's colour-jitter ops (``legacy_images``), fp32,
  2 torch threads, one DataLoader worker per domain;
* **after**: images from the decoded cache, the numpy colour jitter, bf16 autocast (where the
  CPU has AMX / AVX512-BF16, else fp32), 1 thread, no DataLoader worker: the default now.

For each it prints the step's wall time (the loop waiting for its batches included) and a
breakdown: data (the wait for the next batches), image encoder forward/backward, lift + voxel
pooling, BEV decoder, discriminators, teacher forward, optimizer, and the rest (losses,
autograd bookkeeping), in ms and % of the step. The parts are timed one by one on the step's own
batches and modules (forward, then backward of a unit gradient); "rest" is what the step takes
beyond them. GFLOP of the step (torch.utils.flop_counter) and the achieved GFLOP/s are printed
beside it. Finally the **machine throughput**: training steps per second of the whole 2-core
machine with one 2-thread training against two 1-thread trainings running at once (what
``python -m dualcross.runner -j 2`` does).

It builds a small world of the default profile's rendering in a temporary folder (about a minute)
unless ``--world/--cache/--splits`` name the pipeline's (``data/world``, ``data/cache``,
``data/splits`` after ``dvc repro depth_gt``).
"""
from __future__ import annotations

import argparse
import contextlib
import dataclasses
import json
import multiprocessing as mp
import os
import statistics
import tempfile
import time
from pathlib import Path

import torch
import yaml

REPO = Path(__file__).resolve().parents[1]
SHIFT = "day2night"
SMALL_WORLD = [
    {"dataset": "nuscenes", "location": "boston-seaport", "night": False, "rain": False, "train": 6, "val": 1},
    {"dataset": "nuscenes", "location": "singapore-onenorth", "night": True, "rain": False, "train": 4, "val": 1},
    {"dataset": "lyft", "location": "Palo Alto", "night": False, "rain": False, "train": 1, "val": 1},
]
PATHS = {
    "before": {"precision": "fp32", "threads": 2, "workers": 1, "legacy": True},
    "after": {"precision": "auto", "threads": 1, "workers": 0, "legacy": False},
}


def default_params(tmp: Path, small_world: bool) -> Path:
    raw = yaml.safe_load((REPO / "params.yaml").read_text())
    raw["profile"] = "default"
    raw["seeds"] = [0]
    if small_world:
        raw["world"]["scenes"] = SMALL_WORLD
        raw["shifts"] = [SHIFT]           # the split stage refuses a shift whose domains the small world lacks
    path = tmp / "params.yaml"
    path.write_text(yaml.safe_dump(raw, sort_keys=False))
    return path


def build_data(params: Path, tmp: Path) -> tuple[Path, Path, Path]:
    from stages import depth_gt, split, world
    w, s, c = tmp / "world", tmp / "splits", tmp / "cache"
    with open(os.devnull, "w") as sink, contextlib.redirect_stdout(sink):
        world.main(["--params", str(params), "--out", str(w)])
        split.main(["--params", str(params), "--world", str(w), "--out", str(s)])
        depth_gt.main(["--params", str(params), "--world", str(w), "--splits", str(s), "--out", str(c)])
    return w, s, c


def make_setup(params_path: Path, world: Path, splits: Path, cache: Path, method: str, path: dict, out: Path):
    """The RunSetup of ``method`` under a path's settings; the teacher is an untrained LiDAR
    teacher (its cost does not depend on its weights)."""
    from dualcross.config import load
    from dualcross.model.factory import build_network
    from dualcross.runtime import configure
    from dualcross.train import run as run_module
    from dualcross.train.data import load_manifest, make_dataset
    params = load(params_path)
    params = dataclasses.replace(params, train=dataclasses.replace(
        params.train, precision=path["precision"], threads=path["threads"], num_workers=path["workers"]))
    original = run_module._load_teacher

    def untrained_teacher(m, teacher_dir, p, seed, task="segmentation"):
        if m.teacher is None:
            return None, None
        return (build_network(p.model, p.grid, p.data.final_dim, len(p.labels.classes), m.teacher),
                {"fingerprint": "bench", "steps": 0, "seed": seed})
    run_module._load_teacher = untrained_teacher
    try:
        setup, info = run_module.prepare(params, method, SHIFT, splits, cache, out, None, seed=0)
    finally:
        run_module._load_teacher = original
    if path["legacy"]:
        manifest = load_manifest(splits, SHIFT)
        roots = {"nuscenes": world / "nuscenes", "lyft": world / "lyft"}
        setup.source = make_dataset(cache, manifest["source"], manifest["source_train"], params, train=True,
                                    label=0, seed=0, wide_aug=True, legacy_images=roots["nuscenes"])
        for phase in setup.phases:
            if phase.target is not None:
                phase.target = make_dataset(cache, manifest["target"], manifest["target_train"], params,
                                            train=True, label=1, seed=0, wide_aug=True,
                                            legacy_images=roots["nuscenes"])
    runtime = configure(path["threads"], path["precision"])
    return setup, runtime


def _timed(fn, repeats: int) -> float:
    fn()
    times = []
    for _ in range(repeats):
        start = time.perf_counter()
        fn()
        times.append(time.perf_counter() - start)
    return statistics.median(times)


def breakdown(setup, runtime, steps: int) -> dict:
    """Wall time per step with its data wait, then the parts timed one by one (module doc)."""
    from torch.utils.flop_counter import FlopCounterMode

    from dualcross.train.data import stream
    from dualcross.train.loop import train_step
    from dualcross.train.objective import freeze_teacher
    model = setup.model.to(memory_format=torch.channels_last).train()
    if setup.teacher is not None:
        freeze_teacher(setup.teacher).to(memory_format=torch.channels_last)
    optimizer = torch.optim.Adam(model.parameters(), lr=1e-3)
    cfg = setup.train
    source = stream(setup.source, setup.batch_size, 0, 0, cfg.num_workers)
    target_ds = setup.phases[0].target
    target = stream(target_ds, setup.batch_size, 0, 0, cfg.num_workers) if setup.target_forward else None
    waits, walls, last = [], [], None
    for step in range(steps + 2):                       # two warm-up steps (oneDNN primitives, workers)
        start = time.perf_counter()
        batches = (next(source), next(target) if target is not None else None)
        waited = time.perf_counter() - start
        train_step(setup, optimizer, *batches, step + 1)
        if step >= 2:
            waits.append(waited)
            walls.append(time.perf_counter() - start)
        last = batches
    with FlopCounterMode(display=False) as counter:
        train_step(setup, optimizer, *last, 0)
    flops = counter.get_total_flops()
    parts = component_times(setup, runtime, optimizer, *last)
    wall, data = statistics.median(walls), statistics.median(waits)
    parts = {"data": data, **parts}
    parts["rest"] = max(0.0, wall - sum(parts.values()))
    return {"wall": wall, "parts": parts, "gflop": flops / 1e9}


def component_times(setup, runtime, optimizer, source, target, repeats: int = 3) -> dict[str, float]:
    """Each part of a step timed alone on the step's batches (forward + backward of ones)."""
    net = setup.model.network
    member = net.members[0]

    def backward(*outs):
        outs = [o for o in outs if o is not None and o.requires_grad]
        torch.autograd.backward([o.float() for o in outs], [torch.ones_like(o, dtype=torch.float32) for o in outs])

    passes = [source] + ([target] if target is not None else [])
    enc = lift = dec = disc = 0.0
    for batch in passes:
        images = batch.images.flatten(0, 1).contiguous(memory_format=torch.channels_last)

        def encoder():
            with runtime.autocast():
                d, c, n = member.encoder(images)
            backward(d, c, n)
        enc += _timed(encoder, repeats)
        with torch.no_grad(), runtime.autocast():
            index = net.pool_index(batch)
            feats, _, neck = member.camera_features(batch)
        feats = feats.detach().requires_grad_(True)

        def pool():
            with runtime.autocast():
                bev = net.pooling(feats, index)
            backward(bev)
        lift += _timed(pool, repeats)
        with torch.no_grad(), runtime.autocast():
            bev_in = net.pooling(feats, index)
        bev_in = bev_in.detach().requires_grad_(True)

        def decoder():
            with runtime.autocast():
                logits, feature = member.decoder(bev_in)
            backward(logits, feature)
        dec += _timed(decoder, repeats)
        if setup.model.heads is not None:
            with torch.no_grad(), runtime.autocast():
                out = net(batch)
            bev_f = out.bev_feature.detach().requires_grad_(True)
            img_f = out.image_feature.detach().requires_grad_(True)

            def discriminators():
                with runtime.autocast():
                    outs = [setup.model.heads.discriminators[n](f) for n, f in (("D1", bev_f), ("D2", img_f))
                            if n in setup.model.heads.discriminators]
                backward(*outs)
            disc += _timed(discriminators, repeats)
    parts = {"image encoder": enc, "lift + voxel pooling": lift, "BEV decoder": dec, "discriminators": disc}
    if setup.teacher is not None:
        def teacher():
            with torch.no_grad(), runtime.autocast():
                setup.teacher(source)
        parts["teacher forward"] = _timed(teacher, repeats)
    else:
        parts["teacher forward"] = 0.0
    # the optimizer step on the gradients of a real step
    optimizer.zero_grad(set_to_none=True)
    from dualcross.train.objective import objective
    with runtime.autocast():
        loss, _ = objective(setup.model, setup.teacher, source, target, setup.weights, setup.train.pos_weight)
    loss.backward()
    parts["optimizer"] = _timed(optimizer.step, repeats)
    return parts


def _throughput_worker(args) -> float:
    """Steps per second of one training process (run in a child: its own threads)."""
    params_path, world, splits, cache, method, path, out, steps = args
    setup, runtime = make_setup(Path(params_path), Path(world), Path(splits), Path(cache), method, path, Path(out))
    result = breakdown(setup, runtime, steps)
    return 1.0 / result["wall"]


def throughput(data, method: str, steps: int, tmp: Path) -> dict[str, float]:
    """Machine steps/s: one 2-thread training vs two 1-thread trainings at once."""
    params, world, splits, cache = data
    after = PATHS["after"]
    ctx = mp.get_context("spawn")
    one = {**after, "threads": 2}
    with ctx.Pool(1) as pool:
        single = pool.map(_throughput_worker, [(params, world, splits, cache, method, one, tmp / "t1", steps)])[0]
    with ctx.Pool(2) as pool:
        pair = pool.map(_throughput_worker, [(params, world, splits, cache, method, after, tmp / f"t2{i}", steps)
                                             for i in range(2)])
    return {"one 2-thread training": single, "two 1-thread trainings": sum(pair)}


def evaluation_rate(params_path: Path, splits: Path, cache: Path, threads: int, precision: str,
                    legacy_world: Path | None = None) -> float:
    """Samples per second of evaluation (IoU over a val split, 6 cameras, eval.batch_size) with an
    untrained student; ``legacy_world``: decode JPEGs as before the image cache."""
    from dualcross.config import load
    from dualcross.evaluate import evaluate_split
    from dualcross.model.factory import build_network
    from dualcross.runtime import configure
    from dualcross.train.data import eval_loader, load_manifest, make_dataset
    params = load(params_path)
    runtime = configure(threads, precision)
    manifest = load_manifest(splits, SHIFT)
    dataset = make_dataset(cache, manifest["source"], manifest["source_val"], params, train=False, label=0,
                           seed=0, legacy_images=legacy_world)
    net = build_network(params.model, params.grid, params.data.final_dim, len(params.labels.classes), "student",
                        cache_geometry=True).to(memory_format=torch.channels_last)
    loader = eval_loader(dataset, params.eval.batch_size, 0)
    evaluate_split(net, loader, list(params.labels.classes), params.grid, params.eval.ranges_m, runtime.autocast)
    start = time.perf_counter()
    result = evaluate_split(net, loader, list(params.labels.classes), params.grid, params.eval.ranges_m,
                            runtime.autocast)
    return result["samples"] / (time.perf_counter() - start)


def report(method: str, results: dict[str, dict]) -> None:
    parts = list(results["before"]["parts"])
    print(f"\n== {method} step (default profile, batch 4{' + 4 target' if method != 'lss' else ''})")
    print(f"   {'':22s}" + "".join(f"{p:>22s}" for p in results))
    for part in parts:
        cells = []
        for name, r in results.items():
            value = r["parts"][part]
            cells.append(f"{value * 1e3:9.1f} ms {value / r['wall']:5.0%}   ")
        print(f"   {part:22s}" + "".join(f"{c:>22s}" for c in cells))
    print(f"   {'step (wall)':22s}" + "".join(f"{r['wall'] * 1e3:12.1f} ms       " for r in results.values()))
    print(f"   {'GFLOP, GFLOP/s':22s}" + "".join(f"{r['gflop']:8.1f}, {r['gflop'] / r['wall']:6.1f}      "
                                                for r in results.values()))
    ratio = results["before"]["wall"] / results["after"]["wall"]
    print(f"   before / after: {ratio:.2f}x per training process")


def main(argv: list[str] | None = None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--methods", nargs="+", default=["lss", "dualcross"])
    ap.add_argument("--steps", type=int, default=8, help="timed steps per path (after 2 warm-up steps)")
    ap.add_argument("--world", type=Path)
    ap.add_argument("--splits", type=Path)
    ap.add_argument("--cache", type=Path)
    ap.add_argument("--no-throughput", action="store_true")
    args = ap.parse_args(argv)
    os.environ.setdefault("DUALCROSS_TRACKING", "off")
    from dualcross.runtime import cpu_supports_bf16
    with tempfile.TemporaryDirectory(prefix="bench_step") as tmp_name:
        tmp = Path(tmp_name)
        own = args.cache is None
        params = default_params(tmp, small_world=own)
        if own:
            print("bench_step: building a small default-profile world ...", flush=True)
            world, splits, cache = build_data(params, tmp)
        else:
            world, splits, cache = args.world, args.splits, args.cache
        print(f"torch {torch.__version__}; CPU bf16: {cpu_supports_bf16()}; {os.cpu_count()} cores; "
              f"load average {os.getloadavg()[0]:.2f}")
        summary = {}
        for method in args.methods:
            results = {}
            for name, path in PATHS.items():
                setup, runtime = make_setup(params, world, splits, cache, method, path, tmp / f"{method}-{name}")
                results[name] = breakdown(setup, runtime, args.steps)
                results[name]["precision"] = runtime.precision
            report(method, results)
            summary[method] = {k: {"wall_ms": v["wall"] * 1e3, "precision": v["precision"]} for k, v in results.items()}
            if not args.no_throughput:
                tp = throughput((params, world, splits, cache), method, args.steps, tmp)
                before = 1.0 / results["before"]["wall"]
                print(f"   machine throughput: before (one 2-thread fp32 training) {before:.2f} steps/s; "
                      + "; ".join(f"{k} {v:.2f} steps/s ({v / before:.2f}x)" for k, v in tp.items()))
                summary[method]["throughput_steps_per_s"] = {"before": before, **tp}
        before = evaluation_rate(params, splits, cache, 2, "fp32", world / "nuscenes")
        after = evaluation_rate(params, splits, cache, 1, "auto")
        after2 = evaluation_rate(params, splits, cache, 2, "auto")
        print(f"\n== evaluation (source val, 6 cameras, batch {4}): before (fp32, 2 threads, JPEGs) {before:.0f} "
              f"samples/s; after: {after:.0f} samples/s on 1 thread, {after2:.0f} on 2 threads "
              f"({after2 / before:.2f}x)")
        summary["evaluation_samples_per_s"] = {"before": before, "after_1_thread": after, "after_2_threads": after2}
        print("\n" + json.dumps(summary, indent=1))
        print(f"load average at the end {os.getloadavg()[0]:.2f}")


if __name__ == "__main__":
    main()
