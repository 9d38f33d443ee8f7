"""Where and how a stage computes: threads, precision (autocast) and device.

* **Threads.** :func:`configure` sets torch's intra-op threads from params (``train.threads`` /
  ``eval.threads``). Results are bit-identical run to run at a fixed thread count, also while
  other processes load the machine; a different count changes the order of floating-point sums
  in the convolutions (oneDNN splits the reductions by thread), so the count is a param, and
  part of what a run's outputs depend on. On 2 cores, two 1-thread trainings at once train more
  steps per hour than one 2-thread training (benchmarks/bench_step.py), which is what
  ``python -m dualcross.runner`` does.
* **Precision.** ``fp32``, ``bf16`` or ``auto``: bf16 autocast of the forward passes where the
  hardware runs it fast (a CPU with AMX or AVX512-BF16, a CUDA device with bf16), else fp32.
  Losses are computed in fp32 (dualcross.train.objective casts logits and features), BatchNorm
  keeps fp32 running statistics, and the optimizer updates fp32 master weights.
* **Deterministic algorithms** are switched on (``torch.use_deterministic_algorithms``), and
  ``cudnn.benchmark`` off. On the CPU every kernel the models use has a deterministic
  implementation, so a new one without fails loudly. On CUDA, ``index_add_`` (the voxel pooling)
  and bilinear upsampling's backward use atomic adds and have none: there the mode only warns,
  and CUDA runs are reproducible to float tolerance, not to the bit.
* **Device.** ``auto`` is CUDA when torch sees a GPU, else the CPU; the loops move the model and
  every batch (pinned memory, non-blocking copies) to it.
"""
from __future__ import annotations

import contextlib
import os
from dataclasses import dataclass

import torch


def cpu_supports_bf16() -> bool:
    """Whether this CPU has native bf16 matrix instructions (AMX tiles or AVX512-BF16)."""
    try:
        return bool(torch.cpu._is_amx_tile_supported() or torch.cpu._is_avx512_bf16_supported())
    except AttributeError:          # an older torch without the probes
        return False


def resolve_device(name: str = "auto") -> torch.device:
    if name == "cpu" or (name == "auto" and not torch.cuda.is_available()):
        return torch.device("cpu")
    if not torch.cuda.is_available():
        raise RuntimeError("device 'cuda' was asked for but torch sees no CUDA device")
    return torch.device("cuda")


def resolve_precision(precision: str, device: torch.device) -> str:
    """'fp32' or 'bf16' for a params value ``fp32 | bf16 | auto`` on ``device``."""
    if precision not in ("fp32", "bf16", "auto"):
        raise ValueError(f"precision {precision!r}: expected fp32, bf16 or auto")
    if precision != "auto":
        return precision
    if device.type == "cuda":
        return "bf16" if torch.cuda.is_bf16_supported() else "fp32"
    return "bf16" if cpu_supports_bf16() else "fp32"


@dataclass(frozen=True)
class Runtime:
    device: torch.device
    precision: str                  # resolved: fp32 | bf16
    threads: int

    def autocast(self):
        """The autocast context of a forward pass (a no-op in fp32)."""
        if self.precision == "fp32":
            return contextlib.nullcontext()
        return torch.autocast(self.device.type, dtype=torch.bfloat16)

    def describe(self) -> dict[str, str]:
        return {"device": str(self.device), "precision": self.precision, "threads": str(self.threads)}


def configure(threads: int, precision: str, device: str = "auto") -> Runtime:
    """Set threads and deterministic algorithms for this process; returns its Runtime."""
    import cv2
    torch.set_num_threads(int(threads))
    cv2.setNumThreads(int(threads))              # the data pipeline's resize / warp / colour ops
    dev = resolve_device(device)
    os.environ.setdefault("CUBLAS_WORKSPACE_CONFIG", ":4096:8")      # deterministic cuBLAS
    torch.use_deterministic_algorithms(True, warn_only=dev.type == "cuda")
    torch.backends.cudnn.benchmark = False
    return Runtime(dev, resolve_precision(precision, dev), int(threads))
