"""Evaluation: BEV IoU (all / near / mid / far), depth cross-entropy error, size and speed.

* **IoU** per class at probability 0.5 (logit > 0), as the official ``get_val_info``: Sigma
  intersection / Sigma union over every pixel of every sample of the split, not a mean of
  per-sample IoUs (docs/official-code.md §6). Samples whose class is unlabelled (``bev_valid`` False:
  Lyft's road and lane) are left out of that class. None when a class has no valid sample or
  an empty union. Values are fractions in [0, 1].
* **Near / mid / far** (the official ``viz_bad_samples`` square masks): a cell is *near* when
  its centre has max(|x|, |y|) < r1, *mid* when < r2, *far* otherwise, with (r1, r2) =
  ``eval.ranges_m`` (official: 15, 30 m, i.e. the centre 60x60 cells, the 120x120 ring and the
  rest of a 200x200 grid at 0.5 m). The official labels "0-30 m, 30-60 m, 60-100 m" are box widths.
* **Depth CEE** (appendix table "Our proposed modules..."): the mean over LiDAR-covered feature
  cells of -Sigma_d alpha_d log p_d, alpha the LiDAR distribution (the depth_gt of the batch).
  Our cache has LiDAR on every split, so it is given on target and source val; None for a network
  that takes its depth from LiDAR.
* **Size and speed**: parameters of the deployed network (no discriminators, no teacher) go
  into the metrics; batch-1 inference speed (inference mode, channels-last, cached pooling index)
  is a timing, so it is printed and logged to MLflow, never written into a DVC output.

Forward passes run under the params' evaluation precision (``eval.precision``, dualcross.runtime).
A non-finite logit stops the evaluation naming the model and the samples, on every process of a
sharded evaluation: no NaN reaches a metrics file.
"""
from __future__ import annotations

import statistics
import time
from dataclasses import dataclass, field

import numpy as np
import torch
import torch.nn.functional as F

from dualcross.config import GridConfig
from dualcross.data.batch import Batch
from dualcross.model.network import LiftSplatNet, NetOutput, count_parameters

REGIONS = ("near", "mid", "far")


def region_masks(grid: GridConfig, ranges_m: tuple[float, float]) -> torch.Tensor:
    """(3, X, Y) bool masks near / mid / far of the BEV grid (module docstring)."""
    def centres(bound: tuple[float, float, float]) -> torch.Tensor:
        lo, hi, step = bound
        n = int(round((hi - lo) / step))
        return lo + step * (torch.arange(n, dtype=torch.float64) + 0.5)
    x, y = centres(grid.xbound), centres(grid.ybound)
    radius = torch.maximum(x.abs()[:, None], y.abs()[None, :])                # (X, Y)
    near = radius < ranges_m[0]
    mid = (radius < ranges_m[1]) & ~near
    return torch.stack([near, mid, ~(near | mid)])


@dataclass
class IouTotals:
    """Sigma intersection and Sigma union per region (all, near, mid, far) and class."""

    classes: list[str]
    masks: torch.Tensor                                  # (3, X, Y) bool
    intersection: torch.Tensor = field(init=False)       # (4, K) float64
    union: torch.Tensor = field(init=False)
    labelled: torch.Tensor = field(init=False)           # (K,) samples with the class labelled

    def __post_init__(self) -> None:
        k = len(self.classes)
        self.intersection = torch.zeros(4, k, dtype=torch.float64)
        self.union = torch.zeros(4, k, dtype=torch.float64)
        self.labelled = torch.zeros(k, dtype=torch.int64)

    def update(self, logits: torch.Tensor, bev: torch.Tensor, valid: torch.Tensor) -> None:
        """logits, bev (B, K, X, Y); valid (B, K) bool."""
        assert logits.shape == bev.shape, f"logits {tuple(logits.shape)} vs bev {tuple(bev.shape)}"
        pred = logits > 0                                                      # p > 0.5
        gt = bev > 0.5
        keep = valid[:, :, None, None]                                         # (B, K, 1, 1)
        inter = (pred & gt & keep)
        union = ((pred | gt) & keep)
        regions = torch.cat([torch.ones_like(self.masks[:1]), self.masks]).to(logits.device)  # (4, X, Y)
        # (B, K, X, Y) x (4, X, Y) -> (4, K)
        self.intersection += torch.einsum("bkxy,rxy->rk", inter.double(), regions.double()).cpu()
        self.union += torch.einsum("bkxy,rxy->rk", union.double(), regions.double()).cpu()
        self.labelled += valid.sum(0).cpu()

    def iou(self) -> dict[str, dict[str, float | None]]:
        """{"iou": {class: value}, "iou_near": ..., "iou_mid": ..., "iou_far": ...}."""
        out = {}
        for r, region in enumerate(("iou",) + tuple(f"iou_{n}" for n in REGIONS)):
            out[region] = {name: (float(self.intersection[r, k] / self.union[r, k])
                                  if self.labelled[k] > 0 and self.union[r, k] > 0 else None)
                           for k, name in enumerate(self.classes)}
        values = [v for v in out["iou"].values() if v is not None]
        out["iou_mean"] = float(np.mean(values)) if values else None
        return out


def depth_ce_totals(output: NetOutput, batch: Batch) -> tuple[float, int]:
    """(Sigma over LiDAR-covered cells of the depth cross-entropy, number of cells)."""
    total, cells = 0.0, 0
    for logits in output.member_depth_logits():                              # (B, N, D, fH, fW)
        log_prob = F.log_softmax(logits.double(), dim=2)
        gt = batch.depth_gt.double()
        gt = gt / gt.sum(dim=2, keepdim=True).clamp(min=1e-12)
        per_cell = -torch.where(gt > 0, gt * log_prob, torch.zeros_like(log_prob)).sum(dim=2)
        valid = batch.depth_valid                                              # (B, N, fH, fW)
        total += float(per_cell[valid].sum())
        cells += int(valid.sum())
    return total, cells


def evaluate_split(network: LiftSplatNet, loader, classes: list[str], grid: GridConfig,
                   ranges_m: tuple[float, float], autocast=None, dist=None) -> dict:
    """IoUs and depth CEE of ``network`` over every batch of ``loader``; ``autocast`` () -> the
    forward passes' autocast context (None: fp32). With ``dist`` (several processes, each with its
    shard of the samples) the sums are reduced over the ranks before any ratio is taken."""
    import contextlib
    network.eval()
    totals = IouTotals(list(classes), region_masks(grid, ranges_m))
    ce_sum, ce_cells, samples = 0.0, 0, 0
    device = next(network.parameters()).device
    bad = None                                   # the tokens of the first batch with a non-finite logit
    with torch.inference_mode(), (autocast or contextlib.nullcontext)():
        for batch in loader:
            batch = batch.to(device, non_blocking=True)
            output = network(batch)
            if not torch.isfinite(output.logits).all():
                bad = list(batch.tokens)
                break
            totals.update(output.logits.float(), batch.bev, batch.bev_valid)
            if output.depth_logits is not None:
                s, c = depth_ce_totals(output, batch)
                ce_sum, ce_cells = ce_sum + s, ce_cells + c
            samples += batch.size
    active = dist is not None and dist.active
    # Every rank learns whether any rank met a non-finite logit before the sums are reduced, and
    # all of them stop with this error: a rank that raised alone left the others in the all-reduce
    # below, where they failed with gloo's "Connection reset by peer" once it exited (or waited for
    # the group's timeout while it lingered), an error that names neither the model nor the samples.
    broken = bad is not None
    if active:
        from dualcross.distributed import all_sum
        broken = bool(all_sum(torch.tensor([float(broken)], dtype=torch.float64), dist).item() > 0)
    if broken:
        where = f"samples {bad}" if bad is not None else "the samples of another process"
        raise FloatingPointError(f"non-finite BEV logits on {where}: the model is broken (diverged "
                                 f"training?); no metrics written")
    if active:
        totals.intersection = all_sum(totals.intersection, dist)
        totals.union = all_sum(totals.union, dist)
        totals.labelled = all_sum(totals.labelled, dist)
        ce_sum, ce_cells, samples = all_sum(torch.tensor([ce_sum, ce_cells, samples], dtype=torch.float64),
                                            dist).tolist()
        ce_cells, samples = int(ce_cells), int(samples)
    return {"samples": samples, **totals.iou(),
            "depth_cee": ce_sum / ce_cells if ce_cells else None}


def measure_speed(network: LiftSplatNet, batch: Batch, iterations: int, autocast=None) -> dict:
    """Batch-1 inference speed of the deployed network (a timing: MLflow and stdout only)."""
    import contextlib
    network.eval()
    one = Batch(**{k: (v[:1] if torch.is_tensor(v) else v[:1]) if v is not None else None
                   for k, v in vars(batch).items()}).to(next(network.parameters()).device)
    times = []
    with torch.inference_mode(), (autocast or contextlib.nullcontext)():
        network(one)                                                           # warm-up
        for _ in range(iterations):
            start = time.perf_counter()
            network(one)
            if one.images.is_cuda:
                torch.cuda.synchronize()
            times.append(time.perf_counter() - start)
    seconds = statistics.median(times)
    return {"ms_per_sample": seconds * 1e3, "fps": 1.0 / seconds, "threads": torch.get_num_threads()}


def iou_change(reference: dict, other: dict) -> dict[str, float | None]:
    """Per-class IoU difference other - reference (e.g. bf16 - fp32)."""
    return {k: (None if v is None or other["iou"][k] is None else other["iou"][k] - v)
            for k, v in reference["iou"].items()}


def picture_indices(size: int, count: int) -> list[int]:
    """``count`` sample indices spread evenly over a split of ``size`` samples."""
    if size == 0 or count == 0:
        return []
    return sorted({int(i) for i in np.linspace(0, size - 1, min(count, size)).round()})


def prediction_pictures(network: LiftSplatNet, dataset, count: int, classes: list[str],
                        out_dir, header: str, autocast=None) -> list:
    """Render ``count`` samples of ``dataset`` (cameras + predicted BEV + ground truth) as PNGs
    named after their sample tokens; returns the paths."""
    from pathlib import Path

    from dualcross.data.dataset import collate
    from dualcross.viz import denormalise, prediction_sheet, save_rgb
    import contextlib
    network.eval()
    out_dir = Path(out_dir)
    paths = []
    for index in picture_indices(len(dataset), count):
        sample = dataset[index]
        with torch.inference_mode(), (autocast or contextlib.nullcontext)():
            batch = collate([sample]).to(next(network.parameters()).device)
            logits = network(batch).logits[0].float().cpu()                       # (K, X, Y)
        pred = (logits > 0).numpy().astype(np.float32)
        record = dataset.cache.samples[dataset.ids[index]]
        titles = [c["channel"].replace("CAM_", "") for c in record["cameras"]]
        cameras = [denormalise(img) for img in sample["images"]]
        # bev_valid: the classes labelled for this sample (Lyft: vehicles only, no map layers)
        sheet = prediction_sheet(cameras, titles, pred, sample["bev"], list(classes),
                                 f"{header}  {record['scene']}  {sample['token'][:8]}",
                                 valid=sample["bev_valid"], dataset=dataset.cache.index.get("dataset", ""),
                                 cell_m=dataset.grid.xbound[2])
        path = out_dir / f"{index:04d}_{sample['token'][:12]}.png"
        save_rgb(path, sheet)
        paths.append(path)
    return paths


# --------------------------------------------------------------------------------------------
# A run folder -> metrics JSON + pictures (what the ``evaluate`` stage calls)
# --------------------------------------------------------------------------------------------

def register_model(run, run_dir, current, info: dict, classes: list[str], batch, metrics: dict) -> str | None:
    """Log the evaluated network (as trained: BatchNorm not folded) as the evaluation run's
    MLflow model and register it as ``dualcross-<shift>-<method>``, a version per evaluation,
    with the alias ``seed<k>`` (``models:/<name>/latest`` is the newest version)."""
    from dualcross.serving import BevSegmenter, example_inputs, inputs_of
    from dualcross.train.run import load_network
    network, _, _ = load_network(run_dir, current=current)
    needs = inputs_of(info["network"])
    module = BevSegmenter(network.cpu().float(), classes, needs)
    target = metrics.get("target_val") or {}
    iou = ", ".join(f"{k} {100 * v:.1f}" for k, v in (target.get("iou") or {}).items() if v is not None)
    description = (f"{info['method']} on {info['shift']} ({info['source']} -> {info['target']}), seed "
                   f"{info['seed']}, profile {info['profile']}; target-val IoU % {iou or 'n/a'}")
    return run.log_model(module, example_inputs(batch, needs), f"dualcross-{info['shift']}-{info['method']}",
                         aliases=(f"seed{info['seed']}",), description=description)


def evaluate_run(run_dir, splits_dir, cache_root, out_dir, current, stage: str = "evaluate",
                 metrics_path=None, target_cache=None) -> dict:
    """Evaluate a run folder (dualcross.train.run) on its shift's target val and source val with
    the params it was trained with; writes the metrics JSON (``metrics_path``, default
    ``<out>/metrics.json``) and ``<out>/pictures/``, and logs one MLflow run. ``current`` are the
    current params: their ``eval`` and ``tracking`` sections are used, and they fill params keys
    added since the checkpoint was written. ``target_cache``: the cache of the target-val images
    when it is not ``cache_root`` (the severity dial; source val and FoV matching read the main one)."""
    from pathlib import Path

    from dualcross import distributed
    from dualcross.runtime import configure
    from dualcross.train.run import load_network
    out_dir = Path(out_dir)
    metrics_path = Path(metrics_path) if metrics_path else out_dir / "metrics.json"
    cfg, experiment = current.eval, current.tracking.experiment
    dist = distributed.setup(cfg.devices, cfg.device, "eval.devices")
    try:
        runtime = configure(cfg.threads, cfg.precision, cfg.device, dist.local_rank if dist.active else None)
        network, params, info = load_network(run_dir, cache_geometry=True, current=current)
        caches = (cache_root, target_cache or cache_root)
        if not dist.is_main:
            _evaluate_shards(network, run_dir, splits_dir, caches, params, info, cfg, runtime, dist)
            return {}
        metrics = _evaluate_main(network, params, info, run_dir, splits_dir, caches, out_dir, current,
                                 stage, metrics_path, cfg, experiment, runtime, dist)
    finally:
        distributed.teardown(dist)
    return metrics


def _splits(manifest: dict, cache_root, params, method_name: str = "") -> dict:
    """{split: (domain, scenes, domain label, FoV-matching focal or None)}; a method with
    ``fov_match: False`` is evaluated without FoV matching, as it was trained."""
    from dualcross.train.data import source_focal
    from dualcross.train.methods import METHODS
    method = METHODS.get(method_name)
    focal = None if method is not None and method.fov_match is False else source_focal(cache_root, manifest, params)
    return {"target_val": (manifest["target"], manifest["target_val"], 1, focal),
            "source_val": (manifest["source"], manifest["source_val"], 0, None)}


def _shard_metrics(network, manifest, caches, params, info, cfg, runtime, dist) -> tuple[dict, dict]:
    """({split: metrics}, {split: its whole dataset}); each rank evaluates its block of samples.
    ``caches``: (the main cache, the target-val images' cache)."""
    from torch.utils.data import Subset

    from dualcross.train.data import eval_loader, make_dataset
    paint = info["network"] == "input_fusion"
    metrics, datasets = {}, {}
    for name, (domain, scenes, label, focal) in _splits(manifest, caches[0], params, info["method"]).items():
        if not scenes:
            metrics[name] = None
            continue
        root = caches[1] if name == "target_val" else caches[0]
        datasets[name] = make_dataset(root, domain, scenes, params, train=False, label=label,
                                      seed=info["seed"], with_paint=paint, focal=focal)
        shard = datasets[name] if not dist.active else Subset(datasets[name], list(dist.shard(len(datasets[name]))))
        loader = eval_loader(shard, cfg.batch_size, cfg.num_workers)
        metrics[name] = evaluate_split(network, loader, list(params.labels.classes), params.grid, cfg.ranges_m,
                                       runtime.autocast, dist)
    return metrics, datasets


def _evaluate_shards(network, run_dir, splits_dir, caches, params, info, cfg, runtime, dist) -> None:
    """A rank other than 0: its shards' sums go into rank 0's reduction; it writes nothing."""
    from dualcross.model.fuse import fuse_batchnorm
    from dualcross.train.data import load_manifest
    network = fuse_batchnorm(network).to(runtime.device, memory_format=torch.channels_last)
    _shard_metrics(network, load_manifest(splits_dir, info["shift"]), caches, params, info, cfg, runtime, dist)


def _evaluate_main(network, params, info, run_dir, splits_dir, caches, out_dir, current, stage,
                   metrics_path, cfg, experiment, runtime, dist) -> dict:
    import dataclasses
    import shutil

    from dualcross import tracking
    from dualcross.model.fuse import fuse_batchnorm
    from dualcross.train.data import eval_loader, load_manifest
    from dualcross.train.run import checkpoint_of, write_json
    seed = info["seed"]
    tags = tracking.run_tags(stage, info["shift"], info["method"], info["profile"], seed)
    tags.update({"checkpoint": tracking.repo_relative(checkpoint_of(run_dir, info)), **runtime.describe()})
    trained = {k: v for k, v in dataclasses.asdict(params).items()
               if k not in (*tracking.NOT_LOGGED, "eval", "tracking")}
    weights = tracking.loss_weight_params(info.get("weights", {}))
    with tracking.start_run(experiment=experiment, stage=stage, name=f"{stage}/{info['shift']}/{info['method']}",
                            tags=tags, params={**trained, "seed": seed, "eval": dataclasses.asdict(cfg),
                                               **weights}) as run:
        # BatchNorm folded into its convolution (dualcross.model.fuse): same outputs to rounding
        network = fuse_batchnorm(network).to(runtime.device, memory_format=torch.channels_last)
        manifest = load_manifest(splits_dir, info["shift"])
        classes = list(params.labels.classes)
        metrics: dict = {"shift": info["shift"], "method": info["method"], "profile": info["profile"],
                         "seed": seed, "dataset": info["dataset"], "classes": classes,
                         "precision": runtime.precision, "params_m": count_parameters(network) / 1e6,
                         # what the evaluated network was trained on, phase by phase (the report's
                         # step counts: a progressive run walks the shift's target phases)
                         "train_steps": info.get("steps"),
                         "phases": [{"name": ph["name"], "steps": ph["steps"]} for ph in info.get("phases", [])]}
        split_metrics, datasets = _shard_metrics(network, manifest, caches, params, info, cfg, runtime, dist)
        metrics.update(split_metrics)
        target = datasets["target_val"]
        first = next(iter(eval_loader(target, 1)))
        speed = measure_speed(network, first, cfg.fps_iterations, runtime.autocast)
        header = f"{info['method']}  {info['shift']}  seed {seed}  target val ({manifest['target']})"
        shutil.rmtree(out_dir / "pictures", ignore_errors=True)
        pictures = prediction_pictures(network, target, cfg.pictures, classes, out_dir / "pictures", header,
                                       runtime.autocast)
        write_json(metrics_path, metrics)
        # IoU in %, the report's unit (the metrics file keeps fractions)
        run.log_metrics({**tracking.percent({k: v for k, v in metrics.items() if k not in ("seed",)}), **speed})
        run.log_artifact(metrics_path)
        if pictures:
            run.log_artifact(out_dir / "pictures", "pictures")
        register_model(run, run_dir, current, info, classes, first, metrics)
    print(f"{info['method']} {info['shift']} seed {seed}: {speed['ms_per_sample']:.1f} ms per sample at batch 1 "
          f"({speed['fps']:.0f} FPS, {runtime.precision}, {speed['threads']} thread(s))")
    return metrics
