"""Benchmark: index-based voxel pooling vs LSS's sort + cumsum trick, on CPU.

Builds the frustum of a nuScenes-like six-camera rig with dualcross.model.lift, random lifted
features (softmax depth times context, as the camera encoder makes them), and times

* index pooling with a cached PoolIndex (geometry unchanged, e.g. fixed calibration at eval),
* index pooling with the index computed inside the timing (what a training step with augmentation
  pays),
* the cumsum reference (it recomputes cells and sort every call, as LSS does),

forward and forward + backward. Outputs and gradients of sum pooling must agree; both are also
compared with a float64 index-pooling result to show where float32 error comes from.

    python -m benchmarks.bench_voxel_pool            # paper config
    python -m benchmarks.bench_voxel_pool --small    # a quick run
Exit status 1 when index and cumsum pooling differ by more than --tolerance (relative to the
largest output / gradient magnitude).
"""
from __future__ import annotations

import argparse
import statistics
import sys
import time
from dataclasses import dataclass
from typing import Callable

import numpy as np
import torch

from dualcross.geometry import BevGrid, camera_rotation, scale_intrinsic, transform_matrix
from dualcross.model.lift import frustum_to_ego, make_frustum
from dualcross.model.splat import VoxelPooling, cumsum_pool_reference

NATIVE_SIZE = (900, 1600)                              # nuScenes camera (H, W)
NATIVE_K = np.array([[1266.4, 0.0, 816.3], [0.0, 1266.4, 491.5], [0.0, 0.0, 1.0]])
RIG_YAWS_DEG = (0.0, 55.0, -55.0, 110.0, -110.0, 180.0)
STRIDE = 8


@dataclass(frozen=True)
class Sizes:
    batch: int
    cams: int
    depth_bins: int
    feature_height: int
    feature_width: int
    channels: int
    grid_cells: int
    cell_size: float

    @property
    def grid(self) -> BevGrid:
        half = self.grid_cells * self.cell_size / 2
        return BevGrid((-half, half, self.cell_size), (-half, half, self.cell_size), (-10.0, 10.0, 20.0))


def parse_sizes(argv: list[str] | None) -> tuple[Sizes, int, float]:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--small", action="store_true", help="a small, quick configuration")
    parser.add_argument("--batch", type=int, default=4)
    parser.add_argument("--cams", type=int, default=6, choices=range(1, 7))
    parser.add_argument("--depth-bins", type=int, default=41)
    parser.add_argument("--feature-height", type=int, default=16)
    parser.add_argument("--feature-width", type=int, default=44)
    parser.add_argument("--channels", type=int, default=64)
    parser.add_argument("--grid-cells", type=int, default=200)
    parser.add_argument("--cell-size", type=float, default=0.5)
    parser.add_argument("--repeats", type=int, default=10)
    parser.add_argument("--tolerance", type=float, default=1e-4)
    args = parser.parse_args(argv)
    if args.small:
        sizes = Sizes(1, 6, 11, 8, 22, 16, 100, 1.0)
    else:
        sizes = Sizes(args.batch, args.cams, args.depth_bins, args.feature_height,
                      args.feature_width, args.channels, args.grid_cells, args.cell_size)
    return sizes, args.repeats, args.tolerance


def rig_points(sizes: Sizes) -> torch.Tensor:
    """Ego-frame frustum points (B, N, D, fH, fW, 3) of the six-camera rig, resized and
    bottom-cropped to the feature size times the stride (LSS: 0.22 and 128x352)."""
    final_dim = (sizes.feature_height * STRIDE, sizes.feature_width * STRIDE)
    scale = final_dim[1] / NATIVE_SIZE[1]
    crop_top = max(int(0.89 * NATIVE_SIZE[0] * scale) - final_dim[0], 0)
    post_rot = np.diag([scale, scale, 1.0])
    post_tran = np.array([0.5 * scale - 0.5, 0.5 * scale - 0.5 - crop_top, 0.0])
    # Sanity: the resize part agrees with geometry.scale_intrinsic's pixel-centre convention.
    assert np.allclose(scale_intrinsic(NATIVE_K, scale)[:2, 2], post_rot[:2, :2] @ NATIVE_K[:2, 2]
                       + post_tran[:2] + [0.0, crop_top])
    ego_T_cam = []
    for yaw in np.deg2rad(RIG_YAWS_DEG[:sizes.cams]):
        translation = (0.5 + 1.2 * np.cos(yaw), 0.6 * np.sin(yaw), 1.5)
        ego_T_cam.append(transform_matrix(translation, camera_rotation(yaw)))

    def batched(per_camera: list[np.ndarray]) -> torch.Tensor:
        """N arrays -> (B, N, ...) float32: the same rig in every sample."""
        stacked = np.stack(per_camera)
        return torch.tensor(np.broadcast_to(stacked, (sizes.batch,) + stacked.shape).copy(),
                            dtype=torch.float32)

    frustum = make_frustum(final_dim, STRIDE, (4.0, 4.0 + sizes.depth_bins, 1.0))
    same = [NATIVE_K] * sizes.cams, [post_rot] * sizes.cams, [post_tran] * sizes.cams
    return frustum_to_ego(frustum, batched(same[0]), batched(ego_T_cam), batched(same[1]),
                          batched(same[2]))


def lifted_features(sizes: Sizes, generator: torch.Generator) -> torch.Tensor:
    """Softmax depth times context features, (B, N, D, fH, fW, C) float32."""
    b, n, d, h, w, c = (sizes.batch, sizes.cams, sizes.depth_bins, sizes.feature_height,
                        sizes.feature_width, sizes.channels)
    depth = torch.softmax(torch.randn(b, n, d, h, w, generator=generator) * 2, dim=2)
    context = torch.randn(b, n, h, w, c, generator=generator)
    return depth.unsqueeze(-1) * context.unsqueeze(2)                        # (B, N, D, fH, fW, C)


def time_ms(fn: Callable[[], object]) -> float:
    start = time.perf_counter()
    fn()
    return (time.perf_counter() - start) * 1e3


def time_methods(methods: dict[str, Callable[[torch.Tensor], torch.Tensor]], features: torch.Tensor,
                 grad_out: torch.Tensor, repeats: int) -> dict[str, tuple[list[float], list[float]]]:
    """Forward (no graph) and forward + backward times in ms, ``repeats`` each after one warm-up.

    The methods take turns within each round, so a burst of noise from a shared machine hits all of
    them alike instead of one method's whole series.
    """
    times: dict[str, tuple[list[float], list[float]]] = {name: ([], []) for name in methods}
    for round_ in range(repeats + 1):
        for name, fn in methods.items():
            with torch.no_grad():
                fwd = time_ms(lambda: fn(features))
            both = time_ms(lambda: forward_and_backward(fn, features, grad_out))
            if round_ > 0:
                times[name][0].append(fwd)
                times[name][1].append(both)
    return times


def forward_and_backward(pool_fn: Callable[[torch.Tensor], torch.Tensor], features: torch.Tensor,
                         grad_out: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
    leaf = features.detach().requires_grad_(True)
    out = pool_fn(leaf)
    out.backward(grad_out)
    return out.detach(), leaf.grad


def relative_diff(a: torch.Tensor, b: torch.Tensor) -> tuple[float, float]:
    diff = (a.double() - b.double()).abs().max().item()
    return diff, diff / max(b.double().abs().max().item(), 1e-30)


def main(argv: list[str] | None = None) -> int:
    sizes, repeats, tolerance = parse_sizes(argv)
    torch.set_num_threads(2)
    generator = torch.Generator().manual_seed(0)
    grid = sizes.grid
    points = rig_points(sizes)
    features = lifted_features(sizes, generator)
    sum_pool, mean_pool = VoxelPooling(grid, "sum"), VoxelPooling(grid, "mean")
    index, mean_index = sum_pool.indices(points), mean_pool.indices(points)
    nx, ny, nz = grid.shape
    grad_out = torch.randn(sizes.batch, sizes.channels * nz, nx, ny, generator=generator)
    inside = (index.cell < index.num_cells).float().mean().item()
    print(f"B={sizes.batch} N={sizes.cams} D={sizes.depth_bins} fH={sizes.feature_height} "
          f"fW={sizes.feature_width} C={sizes.channels} grid {nx}x{ny}x{nz} at {sizes.cell_size} m; "
          f"{index.cell.numel():,} frustum points, {inside:.1%} inside; "
          f"torch {torch.__version__}, {torch.get_num_threads()} threads, {repeats} rounds")

    methods: dict[str, Callable[[torch.Tensor], torch.Tensor]] = {
        "index sum, cached index": lambda f: sum_pool(f, index),
        "index sum, index computed": lambda f: sum_pool(f, sum_pool.indices(points)),
        "index mean, cached index": lambda f: mean_pool(f, mean_index),
        "index mean, index computed": lambda f: mean_pool(f, mean_pool.indices(points)),
        "cumsum trick (LSS)": lambda f: cumsum_pool_reference(f, points, grid),
    }
    times = time_methods(methods, features, grad_out, repeats)
    summary = {name: [statistics.median(fwd), min(fwd), statistics.median(both), min(both)]
               for name, (fwd, both) in times.items()}
    reference = summary["cumsum trick (LSS)"]
    print(f"{'':<28}{'forward ms':>16}{'fwd+bwd ms':>16}   cumsum / this, median (min)")
    print(f"{'method':<28}{'median':>8}{'min':>8}{'median':>8}{'min':>8}{'forward':>17}{'fwd+bwd':>17}")
    for name, row in summary.items():
        ratios = [f"{reference[i] / row[i]:.2f}x ({reference[i + 1] / row[i + 1]:.2f}x)" for i in (0, 2)]
        print(f"{name:<28}" + "".join(f"{v:>8.1f}" for v in row) + "".join(f"{r:>17}" for r in ratios))
    return check(methods, sum_pool, index, features, grad_out, tolerance)


def check(methods: dict[str, Callable[[torch.Tensor], torch.Tensor]], sum_pool: VoxelPooling,
          index, features: torch.Tensor, grad_out: torch.Tensor, tolerance: float) -> int:
    """Index vs cumsum sum pooling, forward and backward; both also vs float64."""
    out_index, grad_index = forward_and_backward(methods["index sum, cached index"], features, grad_out)
    out_cumsum, grad_cumsum = forward_and_backward(methods["cumsum trick (LSS)"], features, grad_out)
    out_exact, grad_exact = forward_and_backward(lambda f: sum_pool(f, index),
                                                 features.double(), grad_out.double())
    rows = [("output, index vs cumsum", relative_diff(out_index, out_cumsum)),
            ("gradient, index vs cumsum", relative_diff(grad_index, grad_cumsum)),
            ("output, index vs float64", relative_diff(out_index, out_exact)),
            ("output, cumsum vs float64", relative_diff(out_cumsum, out_exact)),
            ("gradient, cumsum vs float64", relative_diff(grad_cumsum, grad_exact))]
    for name, (diff, rel) in rows:
        print(f"{name:<28} max abs diff {diff:.3e}  relative {rel:.3e}")
    failed = [name for name, (_, rel) in rows[:2] if rel > tolerance]
    if failed:
        print(f"FAIL: {', '.join(failed)} beyond {tolerance:g} relative")
        return 1
    print(f"OK: index and cumsum pooling agree within {tolerance:g} relative")
    return 0


if __name__ == "__main__":
    sys.exit(main())
