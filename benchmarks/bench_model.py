"""Benchmark: the whole lift-splat network on CPU, naive baseline vs our fast path.

Two settings, side by side in one run (2 threads):

* paper: EfficientNet-B0, 128x352, 6 cameras, 200x200 grid at 0.5 m, D = 41 (4-45 m), stride 8,
  neck 512, C = 64, ResNet-18 decoder, one class (the official code trains one model per class);
* cpu:   the synthetic default profile (small trunk, lean decoder, 100x100 at 0.5 m, D = 16, 64x176).

For each: inference ms/sample (batch 1), a source training step (forward + backward + Adam step
with the BEV BCE and depth CE losses) at batch 1 and the profile batch size, and a full DualCross
step at batch 1 (a source and a target forward, a frozen teacher forward, L_GT + L_T + L_dp +
L_D1 + L_D2, one backward, one Adam step). Paths:

* naive: fp32, NCHW, autograd on even for inference, pooling index recomputed every call;
* fast:  channels_last, ``torch.inference_mode`` for inference, cached pooling index;
* fast+bf16 (``--bf16``): the fast path under CPU bf16 autocast; its output difference is shown.

Beside each time: its GFLOP (counted with ``torch.utils.flop_counter``) and the GFLOP/s it
reached, so the distance to the machine's matrix-multiply rate (printed at the start, measured
in the same run) is visible. Every ratio printed compares two things this run measured.

    python -m benchmarks.bench_model                # both settings, about 5 minutes
    python -m benchmarks.bench_model --bf16 --only cpu
"""
from __future__ import annotations

import argparse
import os
import time
from dataclasses import dataclass
from typing import Callable

import numpy as np
import torch

from dualcross.config import GridConfig
from dualcross.data.batch import Batch
from dualcross.geometry import camera_rotation, depth_planes, transform_matrix
from dualcross.losses import bev_bce, depth_ce
from dualcross.train.objective import LossWeights, TrainedModel, build_heads, freeze_teacher, objective
from dualcross.model.factory import build_network
from dualcross.model.network import LiftSplatNet, count_parameters
from dualcross.model.spec import ModelConfig

NATIVE_SIZE = (900, 1600)                              # nuScenes camera (H, W)
NATIVE_K = np.array([[1266.4, 0.0, 816.3], [0.0, 1266.4, 491.5], [0.0, 0.0, 1.0]])
RIG_YAWS_DEG = (0.0, 55.0, -55.0, 110.0, -110.0, 180.0)


@dataclass(frozen=True)
class Setting:
    name: str
    model: ModelConfig
    grid: GridConfig
    final_dim: tuple[int, int]
    cams: int
    batch_size: int                                    # the profile's training batch size
    classes: int = 1


def _square_grid(cells: int, size: float, dbound: tuple[float, float, float]) -> GridConfig:
    half = cells * size / 2
    return GridConfig((-half, half, size), (-half, half, size), (-10.0, 10.0, 20.0), dbound, 8)


SETTINGS = {
    "paper": Setting("paper", ModelConfig("efficientnet_b0", "", 0.0, 512, 64, "resnet18", "sum",
                                          "joint", 64),
                     _square_grid(200, 0.5, (4.0, 45.0, 1.0)), (128, 352), 6, 4),
    "cpu": Setting("cpu", ModelConfig("small", "", 0.0, 128, 32, "lean", "sum", "joint", 32),
                   _square_grid(100, 0.5, (4.0, 36.0, 2.0)), (64, 176), 6, 4),
}


def make_batch(setting: Setting, batch: int) -> Batch:
    """Random images on a nuScenes-like rig, resized to the input width and bottom-cropped."""
    height, width = setting.final_dim
    scale = width / NATIVE_SIZE[1]
    post_rot = np.diag([scale, scale, 1.0])
    post_tran = np.array([0.5 * scale - 0.5, 0.5 * scale - 0.5 - (NATIVE_SIZE[0] * scale - height), 0.0])
    yaws = RIG_YAWS_DEG[:setting.cams]
    rig = np.stack([transform_matrix((1.0, 0.0, 1.5), camera_rotation(np.deg2rad(y))) for y in yaws])

    def per_camera(a: np.ndarray, per_cam: bool = False) -> torch.Tensor:
        t = torch.tensor(a, dtype=torch.float32)
        t = t if per_cam else t.expand(setting.cams, *t.shape)                # (N, ...)
        return t.expand(batch, *t.shape).clone()                              # (B, N, ...)

    gen = torch.Generator().manual_seed(0)
    depth_bins, stride = len(depth_planes(setting.grid.dbound)), setting.grid.stride
    feat = (height // stride, width // stride)
    nearest = torch.randint(depth_bins, (batch, setting.cams, *feat), generator=gen)
    depth_gt = torch.nn.functional.one_hot(nearest, depth_bins).permute(0, 1, 4, 2, 3).float()
    cells = int(round((setting.grid.xbound[1] - setting.grid.xbound[0]) / setting.grid.xbound[2]))
    return Batch(images=torch.randn(batch, setting.cams, 3, height, width, generator=gen),
                 intrinsics=per_camera(NATIVE_K), ego_T_cam=per_camera(rig, per_cam=True),
                 post_rot=per_camera(post_rot), post_tran=per_camera(post_tran),
                 depth_gt=depth_gt,                                           # (B, N, D, fH, fW)
                 depth_valid=torch.ones(batch, setting.cams, *feat, dtype=torch.bool),
                 bev=(torch.rand(batch, setting.classes, cells, cells, generator=gen) > 0.9).float(),
                 bev_valid=torch.ones(batch, setting.classes, dtype=torch.bool),
                 domain=torch.zeros(batch, dtype=torch.int64), lidar_paint=None,
                 tokens=[f"bench{i}" for i in range(batch)])


def build(setting: Setting, fast: bool) -> LiftSplatNet:
    torch.manual_seed(0)                               # naive and fast paths get the same weights
    net = build_network(setting.model, setting.grid, setting.final_dim, setting.classes, "student",
                        cache_geometry=fast)
    return net.to(memory_format=torch.channels_last) if fast else net


def _busy_seconds() -> float:
    """CPU seconds run by all processes so far (/proc/stat, Linux; NaN elsewhere)."""
    try:
        with open("/proc/stat") as stat:
            user, nice, system, _idle, _iowait, irq, softirq, steal = map(int, stat.readline().split()[1:9])
    except (OSError, ValueError):
        return float("nan")
    return (user + nice + system + irq + softirq + steal) / os.sysconf("SC_CLK_TCK")


@dataclass(frozen=True)
class Timing:
    seconds: float          # the fastest timed call
    others: float           # share of all cores that other processes used during that call


def fastest(fn: Callable[[], object], iters: int) -> Timing:
    """Fastest of ``iters`` timed calls after one warm-up (allocator, oneDNN primitives): on a
    shared machine other processes only add time, so the minimum is the estimate, and the CPU
    they took during it (from /proc/stat) says how much to trust it."""
    fn()
    best = Timing(float("inf"), float("nan"))
    for _ in range(iters):
        busy, own, start = _busy_seconds(), time.process_time(), time.perf_counter()
        fn()
        wall = time.perf_counter() - start
        others = (_busy_seconds() - busy - (time.process_time() - own)) / (wall * os.cpu_count())
        if wall < best.seconds:
            best = Timing(wall, max(0.0, others))
    return best


def inference(setting: Setting, path: str, iters: int) -> tuple[Timing, torch.Tensor]:
    """Time per sample at batch 1 and the logits."""
    net, batch = build(setting, path != "naive").eval(), make_batch(setting, 1)
    if path == "naive":
        run = lambda: net(batch).logits                                       # autograd on
    else:
        def run() -> torch.Tensor:
            with torch.inference_mode(), torch.autocast("cpu", torch.bfloat16, enabled=path == "fast+bf16"):
                return net(batch).logits.float()
    timing = fastest(run, iters)
    return timing, run().detach().clone()


def _forward_backward(setting: Setting, batch_size: int) -> None:
    net, batch = build(setting, True).train(), make_batch(setting, batch_size)
    out = net(batch)
    loss = (bev_bce(out.logits.float(), batch.bev, batch.bev_valid, pos_weight=2.13)
            + 0.05 * depth_ce(out.depth_logits.float(), batch.depth_gt, batch.depth_valid))
    loss.backward()


def training(setting: Setting, path: str, batch_size: int, iters: int) -> Timing:
    """Time per training step (forward, losses, backward, Adam step)."""
    net, batch = build(setting, path != "naive").train(), make_batch(setting, batch_size)
    optimizer = torch.optim.Adam(net.parameters(), lr=1e-3, weight_decay=1e-7)

    def step() -> None:
        with torch.autocast("cpu", torch.bfloat16, enabled=path == "fast+bf16"):
            out = net(batch)
        loss = (bev_bce(out.logits.float(), batch.bev, batch.bev_valid, pos_weight=2.13)
                + 0.05 * depth_ce(out.depth_logits.float(), batch.depth_gt, batch.depth_valid))
        optimizer.zero_grad(set_to_none=True)
        loss.backward()
        optimizer.step()

    return fastest(step, iters)


def flops_of(fn: Callable[[], object]) -> float:
    """GFLOP of one call (matrix multiplies and convolutions, forward and backward)."""
    from torch.utils.flop_counter import FlopCounterMode
    with FlopCounterMode(display=False) as counter:
        fn()
    return counter.get_total_flops() / 1e9


def matmul_rate(dtype: torch.dtype) -> float:
    """GFLOP/s of a 2048^3 matrix multiply on this machine with the current threads."""
    a, b = torch.randn(2048, 2048, dtype=dtype), torch.randn(2048, 2048, dtype=dtype)
    seconds = fastest(lambda: a @ b, 3).seconds
    return 2 * 2048 ** 3 / seconds / 1e9


def dualcross_step(setting: Setting, path: str) -> tuple[Callable[[], None], Callable[[], None]]:
    """(one full DualCross step, the same step's forward + backward without the optimizer, for
    counting FLOPs) at batch 1."""
    weights = LossWeights(T=1.0, dp=0.05, D1=0.1, D2=0.01)
    net = build(setting, path != "naive").train()
    model = TrainedModel(net, build_heads(net, setting.model, weights))
    torch.manual_seed(1)
    teacher = build_network(setting.model, setting.grid, setting.final_dim, setting.classes, "lidar_teacher",
                            cache_geometry=path != "naive")
    teacher = freeze_teacher(teacher.to(memory_format=torch.channels_last) if path != "naive" else teacher)
    source, target = make_batch(setting, 1), make_batch(setting, 1)
    target.domain.fill_(1)
    optimizer = torch.optim.Adam(model.parameters(), lr=1e-3, weight_decay=1e-7)

    def forward_backward() -> None:
        with torch.autocast("cpu", torch.bfloat16, enabled=path == "fast+bf16"):
            loss, _ = objective(model, teacher, source, target, weights, 2.13)
        optimizer.zero_grad(set_to_none=True)
        loss.backward()

    def step() -> None:
        forward_backward()
        optimizer.step()
    return step, forward_backward


def run_setting(setting: Setting, paths: list[str], iters: int) -> None:
    net = build(setting, False)
    print(f"\n== {setting.name}: {setting.model}\n   grid {setting.grid}, input {setting.final_dim}, "
          f"{setting.cams} cameras, {count_parameters(net) / 1e6:.2f} M parameters")
    rows: dict[str, dict[str, Timing]] = {p: {} for p in paths}
    logits: dict[str, torch.Tensor] = {}
    # Paths interleaved per measurement, so that they see about the same background load.
    for path in paths:
        rows[path]["inference"], logits[path] = inference(setting, path, iters)
    for size in sorted({1, setting.batch_size}):
        for path in paths:
            rows[path][f"train@{size}"] = training(setting, path, size, iters)
    gflop = {"inference": flops_of(lambda: build(setting, True).eval()(make_batch(setting, 1)))}
    for size in sorted({1, setting.batch_size}):
        gflop[f"train@{size}"] = flops_of(lambda: _forward_backward(setting, size))
    for path in paths:
        step, forward_backward = dualcross_step(setting, path)
        rows[path]["dualcross@1"] = fastest(step, iters)
        if "dualcross@1" not in gflop:
            gflop["dualcross@1"] = flops_of(forward_backward)
    columns = list(rows[paths[0]])
    print("   ms (others' CPU %)" + "".join(f"{c:>20s}" for c in columns))
    for path in paths:
        print(f"   {path:17s}" + "".join(f"{rows[path][c].seconds * 1e3:13.1f} ({rows[path][c].others:3.0%})"
                                        for c in columns))
    print(f"   {'GFLOP':17s}" + "".join(f"{gflop[c]:13.1f}{'':7s}" for c in columns))
    for path in paths:
        print(f"   {'GFLOP/s ' + path:17s}" + "".join(f"{gflop[c] / rows[path][c].seconds:13.1f}{'':7s}"
                                                      for c in columns))
    for path in paths[1:]:
        print(f"   {'naive / ' + path:17s}" + "".join(
            f"{rows['naive'][c].seconds / rows[path][c].seconds:12.2f}x{'':7s}" for c in columns))
    for path in paths[1:]:
        diff = (logits[path] - logits["naive"]).abs().max().item()
        scale = logits["naive"].abs().max().item()
        print(f"   {path}: max |logits - naive| = {diff:.3g}, {diff / scale:.2%} of max |logit| {scale:.3g}")
    for path in paths[1:]:
        per_sample = {c: rows[path][c].seconds / (1 if c == "inference" else int(c.split("@")[1])) for c in columns}
        print(f"   {path} per sample: " + ", ".join(f"{c} {v * 1e3:.1f} ms" for c, v in per_sample.items()))


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--only", choices=sorted(SETTINGS), action="append", help="run only these settings")
    parser.add_argument("--iters", type=int, default=2, help="timed iterations after one warm-up")
    parser.add_argument("--bf16", action="store_true", help="also time the fast path under bf16 autocast")
    parser.add_argument("--threads", type=int, default=2)
    args = parser.parse_args(argv)
    torch.set_num_threads(args.threads)
    paths = ["naive", "fast"] + (["fast+bf16"] if args.bf16 else [])
    print(f"torch {torch.__version__}, {torch.get_num_threads()} threads, fastest of {args.iters} "
          f"after 1 warm-up; load average {os.getloadavg()[0]:.2f}")
    print(f"matrix multiply 2048^3 on this machine: fp32 {matmul_rate(torch.float32):.0f} GFLOP/s, "
          f"bf16 {matmul_rate(torch.bfloat16):.0f} GFLOP/s")
    for name in args.only or list(SETTINGS):
        run_setting(SETTINGS[name], paths, args.iters)
    print(f"\nload average at the end {os.getloadavg()[0]:.2f}")


if __name__ == "__main__":
    main()
