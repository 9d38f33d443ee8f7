"""Forked worker pools for the data stages (world, depth_gt).

:func:`forked_pool` gives each worker one BLAS and one OpenCV thread. The workers already fill the
cores; each one's own thread pools on top of them oversubscribe the machine, and OpenBLAS's
spinning threads then make two workers slower than one process (benchmarks/bench_world_phases.py).
Thread counts split rows, not sums, in these libraries, so the bytes do not change.

The workers fork, so they share what the parent holds (maps, the devkit's tables). The parent must
not have run OpenCV's parallel code (a resize, a blur) before it forks: OpenCV's thread pool does
not survive a fork, and the workers would deadlock in their first parallel call.
"""
from __future__ import annotations

import multiprocessing as mp

_THREAD_LIMITS = None       # held for the worker's lifetime


def _one_thread() -> None:
    global _THREAD_LIMITS
    import cv2
    import threadpoolctl
    cv2.setNumThreads(1)
    _THREAD_LIMITS = threadpoolctl.threadpool_limits(limits=1)


def forked_pool(processes: int):
    """A fork-context ``multiprocessing.Pool`` of ``processes`` workers, one thread each."""
    return mp.get_context("fork").Pool(processes, _one_thread)
