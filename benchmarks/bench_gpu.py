"""GPU check and benchmark: the paper config on CUDA, and the smoke profile end to end on it.

    python -m benchmarks.bench_gpu                  # on a machine with a CUDA GPU
    python -m benchmarks.bench_gpu --device cpu --ddp 2   # the same code path on the CPU (a dry run)

1. **Paper config** (EfficientNet-B0, 128x352, 6 cameras, 200x200 at 0.5 m, 41 depth bins,
   ResNet-18 decoder, 3 classes): batch-1 inference in fp32 and under bf16 autocast (frames per
   second; the paper's goal is >= 100 FPS on an H100 with AMP), and a full DualCross training
   step at batch 4 (+4 target, a frozen teacher, every loss term, one Adam step) in fp32 and
   bf16, timed with CUDA synchronisation after warm-up.
2. **Smoke end to end on CUDA**: world, split, cache, a LiDAR teacher, a DualCross student and
   its evaluation with ``train.device: cuda`` / ``eval.device: cuda`` in a temporary folder.
3. **DDP on the GPUs it has** (two or more, or ``--ddp N``): the same student and its evaluation
   through ``stages.launch`` on N processes (torchrun, NCCL), with the same global batch as the
   one-process run beside it: wall time, step-1 loss and target-val IoU of both.
   ``--device cpu --ddp 2`` runs this part with gloo on the CPU.

It prints the card's name with every number; nothing here is typed in.
"""
from __future__ import annotations

import argparse
import contextlib
import dataclasses
import os
import tempfile
import time
from pathlib import Path

import torch
import yaml

REPO = Path(__file__).resolve().parents[1]


def _sync(device: torch.device) -> None:
    if device.type == "cuda":
        torch.cuda.synchronize()


def timed(fn, device: torch.device, iters: int) -> float:
    for _ in range(3):
        fn()
    _sync(device)
    start = time.perf_counter()
    for _ in range(iters):
        fn()
    _sync(device)
    return (time.perf_counter() - start) / iters


def paper_config(device: torch.device, iters: int) -> None:
    from benchmarks.bench_model import SETTINGS, make_batch
    from dualcross.model.factory import build_network
    from dualcross.train.objective import LossWeights, TrainedModel, build_heads, freeze_teacher, objective
    setting = dataclasses.replace(SETTINGS["paper"], classes=3)      # vehicle, road, lane in one model
    torch.manual_seed(0)
    net = build_network(setting.model, setting.grid, setting.final_dim, setting.classes, "student", cache_geometry=True)
    net = net.to(device, memory_format=torch.channels_last).eval()
    one = make_batch(setting, 1).to(device)
    for precision in ("fp32", "bf16"):
        def infer():
            with torch.inference_mode(), torch.autocast(device.type, torch.bfloat16, enabled=precision == "bf16"):
                net(one)
        seconds = timed(infer, device, iters)
        print(f"paper config inference, batch 1, {precision}: {seconds * 1e3:.1f} ms, {1 / seconds:.0f} FPS")
    weights = LossWeights(T=1.0, dp=0.05, D1=0.1, D2=0.01)
    student = build_network(setting.model, setting.grid, setting.final_dim, setting.classes, "student")
    model = TrainedModel(student, build_heads(student, setting.model, weights)).to(device, memory_format=torch.channels_last)
    teacher = freeze_teacher(build_network(setting.model, setting.grid, setting.final_dim, setting.classes, "lidar_teacher")
                             .to(device, memory_format=torch.channels_last))
    source, target = make_batch(setting, 4), make_batch(setting, 4)
    target.domain.fill_(1)
    source, target = source.to(device), target.to(device)
    optimizer = torch.optim.Adam(model.parameters(), lr=1e-3)
    model.train()
    for precision in ("fp32", "bf16"):
        def step():
            with torch.autocast(device.type, torch.bfloat16, enabled=precision == "bf16"):
                loss, _ = objective(model, teacher, source, target, weights, [2.13, 2.13, 2.13])
            optimizer.zero_grad(set_to_none=True)
            loss.backward()
            optimizer.step()
        seconds = timed(step, device, max(2, iters // 4))
        print(f"paper config DualCross step, batch 4 + 4 target, {precision}: {seconds * 1e3:.0f} ms")


def smoke_end_to_end(device: torch.device, ddp: int = 0) -> None:
    """The smoke chain on ``device``; with ``ddp`` >= 2 the DualCross student and its evaluation
    again on that many processes through stages.launch (torchrun; NCCL on CUDA, gloo on the CPU),
    beside the one-process run with the same global batch."""
    import csv
    import json
    import subprocess
    import sys

    from stages import depth_gt, evaluate, split, student, teacher, world
    with tempfile.TemporaryDirectory(prefix="bench_gpu") as tmp_name:
        tmp = Path(tmp_name)
        raw = yaml.safe_load((REPO / "params.yaml").read_text())
        raw["profile"] = "smoke"
        raw["seeds"] = [0]
        raw["train"]["device"] = raw["eval"]["device"] = device.type
        if ddp >= 2:            # a global batch every process count divides, for both runs
            raw["profiles"]["smoke"]["train"]["student_batch_size"] = ddp
        params = tmp / "params.yaml"
        params.write_text(yaml.safe_dump(raw, sort_keys=False))
        os.environ["DUALCROSS_TRACKING"] = "off"
        common = ["--params", str(params), "--splits", str(tmp / "s"), "--cache", str(tmp / "c")]
        start = time.perf_counter()
        with contextlib.redirect_stdout(open(os.devnull, "w")):
            world.main(["--params", str(params), "--out", str(tmp / "w")])
            split.main(["--params", str(params), "--world", str(tmp / "w"), "--out", str(tmp / "s")])
            depth_gt.main(["--params", str(params), "--world", str(tmp / "w"), "--splits", str(tmp / "s"),
                           "--out", str(tmp / "c")])
        run = common + ["--shift", "day2night", "--seed", "0"]
        teacher.main(run + ["--out", str(tmp / "t" / "day2night-lidar_teacher-0")])
        student.main(run + ["--method", "dualcross", "--teachers", str(tmp / "t"), "--out", str(tmp / "dc")])
        evaluate.main(common + ["--model", str(tmp / "dc"), "--out", str(tmp / "e"), "--metrics", str(tmp / "e.json")])
        print(f"smoke profile end to end on {device}: {time.perf_counter() - start:.0f} s")
        if ddp < 2:
            return
        many = dict(raw)
        many["train"] = {**raw["train"], "devices": ddp}
        many["eval"] = {**raw["eval"], "devices": ddp}
        params_n = tmp / "params-ddp.yaml"
        params_n.write_text(yaml.safe_dump(many, sort_keys=False))
        common_n = ["--params", str(params_n), "--splits", str(tmp / "s"), "--cache", str(tmp / "c")]
        env = {**os.environ, "PYTHONPATH": str(REPO)}
        began = time.perf_counter()
        for section, module, args in (
                ("train", "stages.student", run[:0] + common_n + run[len(common):] + [
                    "--method", "dualcross", "--teachers", str(tmp / "t"), "--out", str(tmp / "dc-ddp")]),
                ("eval", "stages.evaluate", common_n + ["--model", str(tmp / "dc-ddp"), "--out", str(tmp / "e-ddp"),
                                                        "--metrics", str(tmp / "e-ddp.json")])):
            subprocess.run([sys.executable, "-m", "stages.launch", "--params", str(params_n), "--section", section,
                            "--", module, *args], cwd=REPO, env=env, check=True)
        wall = time.perf_counter() - began

        def first(path: Path) -> dict:
            with open(path) as f:
                return next(csv.DictReader(f))
        one, n = first(tmp / "dc" / "losses.csv"), first(tmp / "dc-ddp" / "losses.csv")
        iou1 = json.loads((tmp / "e.json").read_text())["target_val"]["iou"]
        iou_n = json.loads((tmp / "e-ddp.json").read_text())["target_val"]["iou"]
        print(f"DDP on {ddp} processes ({device.type}): student + evaluation {wall:.0f} s; step-1 loss "
              f"{float(n['loss']):.5f} against {float(one['loss']):.5f} on one process; target-val IoU "
              f"{iou_n} against {iou1}")


def main(argv: list[str] | None = None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--device", default="cuda")
    ap.add_argument("--iters", type=int, default=20)
    ap.add_argument("--ddp", type=int, default=None,
                    help="processes for the DDP part (default: every visible GPU when there are 2 or more; 0: skip)")
    args = ap.parse_args(argv)
    device = torch.device(args.device)
    if device.type == "cuda":
        if not torch.cuda.is_available():
            raise SystemExit("bench_gpu: torch sees no CUDA device (use --device cpu for a dry run)")
        print(f"device: {torch.cuda.get_device_name(0)}, torch {torch.__version__}, CUDA {torch.version.cuda}")
    else:
        print(f"device: CPU ({torch.get_num_threads()} threads), torch {torch.__version__}")
    paper_config(device, args.iters)
    ddp = args.ddp if args.ddp is not None else (torch.cuda.device_count() if device.type == "cuda" else 0)
    smoke_end_to_end(device, ddp if ddp >= 2 else 0)


if __name__ == "__main__":
    main()
