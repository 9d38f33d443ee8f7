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
  every batch (pinned memory, non-blocking copies) to it. A torchrun process uses the GPU of its
  local rank. A single process on a machine with several GPUs *claims* one (:func:`claim_gpu`: an
  exclusive lock per GPU, held until the process ends), so that parallel stages (the runner's
  ``-j N``, ``dvc queue start -j N``) each get their own GPU without a per-worker
  ``CUDA_VISIBLE_DEVICES``; a stage waits while every GPU is claimed.
"""
from __future__ import annotations

import contextlib
import fcntl
import os
import tempfile
import time
from dataclasses import dataclass
from pathlib import Path

import torch


def cpu_supports_bf16() -> bool:
    """Whether this CPU has native bf16 matrix instructions (AMX tiles or AVX512-BF16)."""
    try:
        return bool(torch.cpu._is_amx_tile_supported() or torch.cpu._is_avx512_bf16_supported())
    except AttributeError:          # an older torch without the probes
        return False


_CLAIMS: list = []        # open lock files of this process's claimed GPUs (released at exit)


def lock_dir() -> Path:
    """Where GPU claims live: one folder per user on this machine (DUALCROSS_GPU_LOCKS overrides)."""
    return Path(os.environ.get("DUALCROSS_GPU_LOCKS") or Path(tempfile.gettempdir()) / f"dualcross-gpus-{os.getuid()}")


def claim_gpu(keys: list[str], folder: Path | None = None, wait_s: float = 5.0) -> int:
    """The index in ``keys`` (one per visible GPU, e.g. its UUID) of a GPU no other process holds,
    locked until this process ends; waits (printing once) while all are held."""
    folder = Path(folder or lock_dir())
    folder.mkdir(parents=True, exist_ok=True)
    said = False
    while True:
        for index, key in enumerate(keys):
            handle = open(folder / f"{key}.lock", "a+")
            try:
                fcntl.flock(handle, fcntl.LOCK_EX | fcntl.LOCK_NB)
            except BlockingIOError:
                handle.close()
                continue
            _CLAIMS.append(handle)
            return index
        if not said:
            print(f"all {len(keys)} GPUs are claimed by other stages ({folder}); waiting for one", flush=True)
            said = True
        time.sleep(wait_s)


def resolve_device(name: str = "auto", local_rank: int | None = None) -> torch.device:
    """The device of ``name`` (auto | cpu | cuda); on CUDA the GPU of ``local_rank`` (torchrun),
    or one claimed (claim_gpu) when several are visible."""
    if name == "cpu" or (name == "auto" and not torch.cuda.is_available()):
        return torch.device("cpu")
    if not torch.cuda.is_available():
        raise RuntimeError("device 'cuda' was asked for but torch sees no CUDA device")
    if local_rank is not None:
        index = local_rank
    elif torch.cuda.device_count() > 1:
        index = claim_gpu([str(torch.cuda.get_device_properties(i).uuid) for i in range(torch.cuda.device_count())])
    else:
        index = 0
    torch.cuda.set_device(index)
    return torch.device("cuda", index)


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


def configure(threads: int, precision: str, device: str = "auto", local_rank: int | None = None) -> Runtime:
    """Set threads and deterministic algorithms for this process; returns its Runtime
    (``local_rank``: a torchrun process's, which picks its GPU)."""
    import cv2
    torch.set_num_threads(int(threads))
    cv2.setNumThreads(int(threads))              # the data pipeline's resize / warp / colour ops
    dev = resolve_device(device, local_rank)
    os.environ.setdefault("CUBLAS_WORKSPACE_CONFIG", ":4096:8")      # deterministic cuBLAS
    torch.use_deterministic_algorithms(True, warn_only=dev.type == "cuda")
    torch.backends.cudnn.benchmark = False
    return Runtime(dev, resolve_precision(precision, dev), int(threads))
