"""Benchmark: the complexity table's networks side by side, parameters and inference speed.

OFT, LSS and DualCross (the camera student: DualCross deploys the LSS network, its extra terms
are training-only), MonoLayout too, at the paper setting and at the CPU default, each measured in
this run on this machine: parameters (M), and batch-1 inference in ms per frame (all cameras of a
sample) and frames per second, with BatchNorm folded and ``torch.inference_mode``, after warm-up.
The paper's FPS were measured on a V100; the ratios printed compare networks of this run only.
FPS is a timing, so it is never a pipeline output; the report's complexity table points here.

    python -m benchmarks.complexity                 # both settings (about 2 minutes on 2 cores)
    python -m benchmarks.complexity --only cpu --threads 1
    python -m benchmarks.complexity --detection     # the detection tables' detectors instead

``--detection`` times the camera detectors of the detection tables (dualcross.detection.model:
the BEV network with the centre-heatmap head, plus the head's peak-picking decode) on the
EfficientNet-B0 and ResNet-50 trunks. LSS, Depth-Supv DA, DualCross and MonoDistill deploy the
same camera network (their differences are training terms), so they share a row per trunk; the
paper's 80 ms of MonoDistill is that of MonoDistill's own monocular network, which this pipeline
does not build.
"""
from __future__ import annotations

import argparse
import time

import torch

from benchmarks.bench_model import SETTINGS, make_batch
from dualcross.model.factory import build_network
from dualcross.model.fuse import fuse_batchnorm
from dualcross.model.network import count_parameters

NETWORKS = (("OFT", "oft"), ("LSS / DualCross", "student"), ("MonoLayout", "monolayout"))


def time_ms(once, iters: int) -> float:
    """ms per call of ``once`` under inference mode, after two warm-up calls."""
    with torch.inference_mode():
        for _ in range(2):
            once()
        began = time.perf_counter()
        for _ in range(iters):
            once()
    return (time.perf_counter() - began) / iters * 1e3


def measure(setting, role: str, iters: int) -> tuple[float, float]:
    """(parameters M, ms per frame at batch 1) of a role's deployed network."""
    torch.manual_seed(0)
    net = build_network(setting.model, setting.grid, setting.final_dim, 3, role)
    params = count_parameters(net) / 1e6
    net = fuse_batchnorm(net.eval()).to(memory_format=torch.channels_last)
    batch = make_batch(setting, 1)
    return params, time_ms(lambda: net(batch), iters)


def measure_detector(setting, encoder: str, iters: int) -> tuple[float, float]:
    """(parameters M, ms per frame at batch 1, decoding included) of a camera detector."""
    import dataclasses

    from dualcross.detection.centerhead import decode
    from dualcross.detection.classes import DETECTION_CLASSES
    from dualcross.detection.model import DetectionNet, detection_grid
    torch.manual_seed(0)
    model = dataclasses.replace(setting.model, encoder=encoder)
    net = DetectionNet(build_network(model, setting.grid, setting.final_dim, 3, "student"), len(DETECTION_CLASSES),
                       64, 0.25)
    params = count_parameters(net) / 1e6
    net = fuse_batchnorm(net.eval()).to(memory_format=torch.channels_last)
    grid = detection_grid(setting.grid)
    batch = make_batch(setting, 1)

    return params, time_ms(lambda: decode(net(batch).det, list(DETECTION_CLASSES), grid), iters)


def detection_main(args) -> int:
    print(f"torch {torch.__version__}, {torch.get_num_threads()} thread(s), batch 1, fp32, BatchNorm folded, "
          f"decode included")
    for name, setting in SETTINGS.items():
        if args.only and name != args.only:
            continue
        print(f"\n{name}: {setting.final_dim[0]}x{setting.final_dim[1]}, {setting.cams} cameras, "
              f"{setting.model.bev_decoder} decoder, the detection head on the BEV feature")
        print(f"  {'camera detector':62s} {'params M':>9s} {'ms/frame':>9s} {'FPS':>7s} {'time / B0':>9s}")
        rows = [(f"LSS / Depth-Supv DA / DualCross / MonoDistill, {enc}", *measure_detector(setting, enc, args.iters))
                for enc in ("efficientnet_b0", "resnet50")]
        base = rows[0][2]
        for label, params, ms in rows:
            print(f"  {label:62s} {params:9.2f} {ms:9.1f} {1e3 / ms:7.1f} {ms / base:9.2f}")
    return 0


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--only", choices=sorted(SETTINGS), default=None)
    ap.add_argument("--threads", type=int, default=2)
    ap.add_argument("--iters", type=int, default=5)
    ap.add_argument("--detection", action="store_true", help="time the detection tables' camera detectors")
    args = ap.parse_args(argv)
    torch.set_num_threads(args.threads)
    if args.detection:
        return detection_main(args)
    print(f"torch {torch.__version__}, {torch.get_num_threads()} thread(s), batch 1, fp32, BatchNorm folded")
    for name, setting in SETTINGS.items():
        if args.only and name != args.only:
            continue
        print(f"\n{name}: {setting.model.encoder}, {setting.final_dim[0]}x{setting.final_dim[1]}, "
              f"{setting.cams} cameras, {setting.model.bev_decoder} decoder")
        print(f"  {'network':18s} {'params M':>9s} {'ms/frame':>9s} {'FPS':>7s} {'time / LSS':>10s}")
        rows = [(label, *measure(setting, role, args.iters)) for label, role in NETWORKS]
        lss_ms = next(ms for label, _, ms in rows if label.startswith("LSS"))
        for label, params, ms in rows:
            print(f"  {label:18s} {params:9.2f} {ms:9.1f} {1e3 / ms:7.1f} {ms / lss_ms:10.2f}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
