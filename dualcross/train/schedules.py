"""Schedules: pure functions of the step (STYLE.md practice 9), so a resumed run needs no state.

``step`` counts completed optimizer steps before the current one (0 for the first step) and
``total`` is the run's step count; the value applies to the step being taken.
"""
from __future__ import annotations

import math

from dualcross.config import GrlConfig, LrSchedule


def learning_rate(step: int, total: int, base_lr: float, cfg: LrSchedule) -> float:
    """The learning rate of step ``step`` (0-based) of a ``total``-step run."""
    if cfg.warmup_steps and step < cfg.warmup_steps:
        return base_lr * (step + 1) / cfg.warmup_steps
    if cfg.name == "constant":
        return base_lr
    if cfg.name == "step":
        return base_lr * cfg.gamma ** ((step - cfg.warmup_steps) // cfg.step_every)
    if cfg.name == "cosine":
        span = max(1, total - cfg.warmup_steps - 1)
        progress = min(1.0, (step - cfg.warmup_steps) / span)
        floor = cfg.final_ratio * base_lr
        return floor + (base_lr - floor) * 0.5 * (1.0 + math.cos(math.pi * progress))
    raise ValueError(f"unknown lr schedule {cfg.name!r}")


def grl_coefficient(step: int, total: int, cfg: GrlConfig) -> float:
    """The gradient reversal coefficient of step ``step``: constant, or DANN's ramp
    2 / (1 + exp(-10 p)) - 1 from 0 to ~1 with p = step / total (Ganin & Lempitsky 2015)."""
    if cfg.schedule == "constant":
        return cfg.coefficient
    if cfg.schedule == "dann":
        progress = step / max(1, total)
        return cfg.coefficient * (2.0 / (1.0 + math.exp(-10.0 * progress)) - 1.0)
    raise ValueError(f"unknown GRL schedule {cfg.schedule!r}")
