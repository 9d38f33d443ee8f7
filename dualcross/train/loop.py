"""The one training loop: LiDAR teacher, input-fusion teacher, camera student and every baseline.

A step takes one source batch and, when the method has a domain term (lambda_D1 or lambda_D2 > 0),
one target batch. **By default they share one optimizer step**: one forward on source, one on
target, one summed loss (:func:`dualcross.train.objective.objective`), one backward, one gradient
clip, one Adam step. ``train.alternate`` gives the official code's alternation instead: the source
loss is stepped, then the target's domain loss is stepped on its own (two optimizer steps per
loop step, so a step still means one source batch). The two forwards keep BatchNorm statistics
per domain as the official code has them; a joint forward would mix them.

Progressive adaptation: the target is a list of phases (e.g. Boston -> Singapore-day for N1 steps,
then -> all Singapore for N2 steps). The model, optimizer state and step run through; only the
target stream changes. The learning rate and GRL coefficient are pure functions of the step over
the whole run.

Every loss part (unweighted), the total, the gradient norm, the learning rate and the GRL
coefficient are logged every ``train.log_every`` steps as window means; a tqdm bar shows the step, losses and speed.
Checkpoints every ``train.checkpoint_every`` steps and at the end; a run restarted with the same
fingerprint resumes from its checkpoint and ends with the same numbers (dualcross.train.data).

**Divergence** stops the run with :class:`DivergenceError` naming the step, the part and the
value: a non-finite loss part or gradient norm (checked every step), a loss above
``train.max_loss_ratio`` times the run's first-step loss, or a non-finite parameter or BatchNorm
statistic (checked at every log and before every checkpoint, so no checkpoint holds one).
Forward passes run under the runtime's autocast (bf16 or none, dualcross.runtime).

**Several processes** (torchrun, dualcross.distributed): a step's forward is one call of
:class:`StepModule`, which DDP wraps; each rank takes its block of the global batch, the logged
parts are means over the ranks, and rank 0 alone writes checkpoints. One process is this same
path with no wrapper.
"""
from __future__ import annotations

import contextlib
import math
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Iterator, Protocol

import torch
from tqdm import tqdm

from torch import nn

from dualcross import distributed
from dualcross.config import TrainConfig
from dualcross.data.batch import Batch
from dualcross.data.dataset import DriveDataset
from dualcross.model.network import LiftSplatNet
from dualcross.train.checkpoint import load_checkpoint, restore, save_checkpoint
from dualcross.train.data import stream
from dualcross.train.objective import (LossWeights, TrainedModel, adapt_statistics, add_parts,
                                       freeze_teacher, objective, source_parts, target_parts, weighted_sum)
from dualcross.train.schedules import grl_coefficient, learning_rate


class StepLogger(Protocol):
    """Where the loop's logged values go (dualcross.tracking's run, or a list in tests)."""

    def resume(self, step: int) -> None: ...

    def log_step(self, step: int, values: dict[str, float]) -> None: ...


@dataclass
class Phase:
    """``steps`` steps against one target training set (None: a method without target)."""

    name: str
    steps: int
    target: DriveDataset | None


@dataclass
class RunSetup:
    model: TrainedModel
    teacher: LiftSplatNet | None
    weights: LossWeights
    source: DriveDataset
    phases: list[Phase]
    batch_size: int
    train: TrainConfig
    seed: int
    checkpoint: Path
    params: dict                    # stored in the checkpoint (dataclasses.asdict of Params)
    fingerprint: str
    desc: str = "train"
    autocast: object = contextlib.nullcontext    # () -> the forward passes' autocast context
    target_forward: bool = False    # a target batch every step without a D term (bn_adapt)
    device: torch.device = torch.device("cpu")
    dist: distributed.Dist = distributed.SINGLE
    batch_key: str = "train.student_batch_size"     # the param batch_size comes from (errors name it)
    distill: str = "feature"        # L_T on the BEV feature (feature) or the BEV logits (logits)
    boxes: object | None = None     # a detection run's BoxTable: the source batches' box targets


@dataclass
class TrainResult:
    steps: int
    resumed_from: int
    final: dict[str, float]         # the last logged window's means
    wall_s: float
    s_per_step: float
    history: list[dict[str, float]] = field(default_factory=list)


class _Window:
    """Running sums of the logged values since the last log (kept in the checkpoint)."""

    def __init__(self, sums: dict[str, float] | None = None, count: int = 0) -> None:
        self.sums, self.count = dict(sums or {}), count

    def add(self, values: dict[str, float]) -> None:
        for key, value in values.items():
            self.sums[key] = self.sums.get(key, 0.0) + value
        self.count += 1

    def means(self) -> dict[str, float]:
        return {key: value / max(1, self.count) for key, value in self.sums.items()}

    def state(self) -> dict:
        return {"sums": self.sums, "count": self.count}


def phase_at(phases: list[Phase], step: int) -> tuple[int, int]:
    """(phase index, the phase's first step) of a 0-based step."""
    start = 0
    for i, phase in enumerate(phases):
        if step < start + phase.steps:
            return i, start
        start += phase.steps
    return len(phases) - 1, start - phases[-1].steps


def _stream(setup: RunSetup, dataset: DriveDataset, offset: int) -> Iterator[Batch]:
    block = setup.dist.block(setup.batch_size, setup.batch_key) if setup.dist.active else None
    return stream(dataset, setup.batch_size, setup.seed, offset, setup.train.num_workers, setup.device, block)


def _target_stream(setup: RunSetup, phase: Phase, offset: int) -> Iterator[Batch] | None:
    if not (setup.weights.uses_target or setup.target_forward):
        return None
    if phase.target is None:
        raise ValueError(f"phase {phase.name!r}: the method needs a target dataset")
    return _stream(setup, phase.target, offset)


class StepModule(nn.Module):
    """A step's forward as one module call: ``part`` "all" is the whole objective (source, target,
    discriminators, teacher); "source" / "target" are train.alternate's two halves. Returns (loss,
    parts). The teacher is not a submodule: frozen, outside DDP's parameters and buffers."""

    def __init__(self, model, teacher: LiftSplatNet | None, weights: LossWeights, pos_weight,
                 distill: str = "feature") -> None:
        super().__init__()
        self.model = model
        self._teacher = (teacher,)
        self.weights, self.pos_weight, self.distill = weights, pos_weight, distill

    def forward(self, source: Batch | None, target: Batch | None, part: str = "all"):
        teacher = self._teacher[0]
        if part == "all":
            return objective(self.model, teacher, source, target, self.weights, self.pos_weight, self.distill)
        if part == "source":
            parts = source_parts(self.model, teacher, source, self.weights, self.pos_weight, self.distill)
        elif part == "target":
            parts = target_parts(self.model, target, self.weights)
        else:
            raise ValueError(f"part must be all, source or target, got {part!r}")
        loss = weighted_sum(parts, self.weights)
        return loss, {**parts, "loss": loss}


def _optimizer_step(setup: RunSetup, optimizer: torch.optim.Optimizer, loss: torch.Tensor) -> float:
    optimizer.zero_grad(set_to_none=True)
    loss.backward()
    norm = torch.nn.utils.clip_grad_norm_(setup.model.parameters(), setup.train.grad_clip)
    optimizer.step()
    return float(norm)


class DivergenceError(FloatingPointError):
    """Training diverged; the message names the step, the part and the value."""


def step_module(setup: RunSetup) -> nn.Module:
    """The module a step calls: StepModule, in DDP on several processes."""
    module = StepModule(setup.model, setup.teacher, setup.weights, setup.train.pos_weight, setup.distill)
    # a detection run computes the segmentation logits that no loss reads; depth_net's BEV decoder
    # gets no gradient (no L_GT)
    unused = setup.train.alternate or setup.boxes is not None or setup.weights.GT == 0
    return distributed.wrap(module, setup.dist, find_unused=unused)


def train_step(setup: RunSetup, optimizer: torch.optim.Optimizer, source: Batch,
               target: Batch | None, step: int = 0, module: nn.Module | None = None) -> dict[str, float]:
    """One step (module docstring); returns the unweighted parts, the total and the grad norm.
    ``step`` (1-based, the step being taken) only names it in a DivergenceError; ``module`` is
    step_module(setup) (made here when None). On several processes every check sees the parts'
    means over the ranks, so all ranks stop together."""
    module = step_module(setup) if module is None else module
    if not setup.train.alternate or target is None:
        with setup.autocast():
            loss, parts = module(source, target)
        values = _check_finite(parts, step, setup.dist)
        norm = _optimizer_step(setup, optimizer, loss)
    else:
        with setup.autocast():
            src_loss, src = module(source, None, "source")
        _check_finite(src, step, setup.dist)
        norm = _optimizer_step(setup, optimizer, src_loss)
        src = {k: v for k, v in src.items() if k != "loss"}
        if not setup.weights.uses_target:                      # bn_adapt: statistics only
            with setup.autocast():
                adapt_statistics(setup.model, target)
            parts = {**src, "loss": src_loss.detach()}
        else:
            with setup.autocast():
                tgt_loss, tgt = module(None, target, "target")
            _check_finite(tgt, step, setup.dist)
            _optimizer_step(setup, optimizer, tgt_loss)
            tgt = {k: v for k, v in tgt.items() if k != "loss"}
            parts = {**add_parts(src, tgt), "loss": src_loss.detach() + tgt_loss.detach()}
        values = distributed.mean_values({key: float(value.detach()) for key, value in parts.items()}, setup.dist)
    values["grad_norm"] = norm
    if not math.isfinite(norm):
        raise DivergenceError(f"diverged at step {step}: the gradient norm is {norm} "
                              f"(losses {_describe(values)})")
    return values


def _describe(values: dict[str, float]) -> str:
    return ", ".join(f"{k}={v:.4g}" for k, v in values.items())


def _check_finite(parts: dict[str, torch.Tensor], step: int,
                  dist: distributed.Dist = distributed.SINGLE) -> dict[str, float]:
    """The parts as floats (means over the ranks); DivergenceError when one is not finite."""
    values = distributed.mean_values({k: float(v.detach()) for k, v in parts.items()}, dist)
    bad = [k for k, v in values.items() if not math.isfinite(v)]
    if bad:
        raise DivergenceError(f"diverged at step {step}: non-finite {', '.join(bad)} ({_describe(values)})")
    return values


def check_loss_scale(values: dict[str, float], reference: float, ratio: float, step: int) -> None:
    """DivergenceError when the step's loss exceeds ``ratio`` times the first step's."""
    if values["loss"] > ratio * max(abs(reference), 1e-6):
        raise DivergenceError(f"diverged at step {step}: loss = {values['loss']:.4g}, over {ratio:g} x the "
                              f"first step's {reference:.4g} (train.max_loss_ratio); parts: {_describe(values)}")


def check_model_finite(model: torch.nn.Module, step: int) -> None:
    """DivergenceError naming the first parameter or buffer (BatchNorm statistics) that is not finite."""
    for kind, items in (("parameter", model.named_parameters()), ("buffer", model.named_buffers())):
        for name, tensor in items:
            if tensor.is_floating_point() and not torch.isfinite(tensor).all():
                worst = tensor.detach().float().abs().nan_to_num(nan=float("inf")).max()
                raise DivergenceError(f"diverged at step {step}: {kind} {name} is not finite (max |value| "
                                      f"{float(worst):.4g}); no checkpoint is written")


def _resume(setup: RunSetup, optimizer: torch.optim.Optimizer) -> tuple[int, _Window, float | None]:
    """(step to continue from, open log window, first-step loss) from a checkpoint of the same
    fingerprint."""
    if Path(setup.checkpoint).is_file():
        state = load_checkpoint(setup.checkpoint)
        if state["fingerprint"] == setup.fingerprint:
            extra = state["extra"]
            return (restore(state, setup.model, optimizer), _Window(**extra.get("window", {})),
                    extra.get("reference_loss"))
        print(f"{setup.desc}: {setup.checkpoint} was written for other params or data; starting afresh")
    return 0, _Window(), None


def _set_schedules(setup: RunSetup, optimizer: torch.optim.Optimizer, step: int, total: int) -> dict[str, float]:
    lr = learning_rate(step, total, setup.train.lr, setup.train.lr_schedule)
    for group in optimizer.param_groups:
        group["lr"] = lr
    grl = grl_coefficient(step, total, setup.train.grl)
    if setup.model.heads is not None:
        setup.model.heads.set_coefficient(grl)
    return {"lr": lr, "grl": grl}


def train(setup: RunSetup, logger: StepLogger, stop_after: int | None = None,
          resume: bool = True) -> TrainResult:
    """Train to ``sum(phase.steps)`` steps, resuming from ``setup.checkpoint`` when it exists and
    has the same fingerprint. ``stop_after`` ends (with a checkpoint) after that many steps, as
    if the run were killed there."""
    total, cfg = sum(p.steps for p in setup.phases), setup.train
    optimizer = torch.optim.Adam(setup.model.parameters(), lr=cfg.lr, weight_decay=cfg.weight_decay)
    start, window, reference = _resume(setup, optimizer) if resume else (0, _Window(), None)
    logger.resume(start)
    # channels-last: ~8 % faster convolutions on CPU (oneDNN); the checkpoint loads either way.
    setup.model.to(setup.device, memory_format=torch.channels_last).train()
    if start:                                   # the optimizer state follows its parameters' device
        optimizer.load_state_dict(optimizer.state_dict())
    if setup.teacher is not None:
        freeze_teacher(setup.teacher).to(setup.device, memory_format=torch.channels_last)
    source_iter = _stream(setup, setup.source, start)
    if setup.boxes is not None:                 # detection: the box targets of each source batch
        from dualcross.detection.model import attach_targets
        source_iter = attach_targets(source_iter, setup.boxes)
    module = step_module(setup)
    phase_index, phase_start = phase_at(setup.phases, start)
    target_iter = _target_stream(setup, setup.phases[phase_index], start - phase_start)
    history: list[dict[str, float]] = []
    began, done = time.perf_counter(), start
    bar = tqdm(total=total, initial=start, desc=setup.desc, unit="step", dynamic_ncols=True, mininterval=2.0,
               disable=not setup.dist.is_main)
    try:
        for step in range(start, total):
            index, first = phase_at(setup.phases, step)
            if index != phase_index:                         # progressive: the next target phase
                phase_index, target_iter = index, _target_stream(setup, setup.phases[index], step - first)
                bar.write(f"{setup.desc}: step {step}: target phase {setup.phases[index].name!r}")
            schedules = _set_schedules(setup, optimizer, step, total)
            target = next(target_iter) if target_iter is not None else None
            values = train_step(setup, optimizer, next(source_iter), target, step + 1, module)
            reference = values["loss"] if reference is None else reference
            check_loss_scale(values, reference, cfg.max_loss_ratio, step + 1)
            window.add({**values, **schedules})
            done = step + 1
            bar.update(1)
            bar.set_postfix({k: f"{v:.3g}" for k, v in values.items() if k.startswith("L") or k == "loss"},
                            refresh=False)
            if done % cfg.log_every == 0 or done == total:
                check_model_finite(setup.model, done)
                history.append({"step": done, **window.means()})
                logger.log_step(done, window.means())
                window = _Window()
            stopping = stop_after is not None and done >= stop_after
            if (done % cfg.checkpoint_every == 0 or done == total or stopping) and setup.dist.is_main:
                check_model_finite(setup.model, done)
                save_checkpoint(setup.checkpoint, setup.model, optimizer, done, setup.params,
                                setup.fingerprint, {"window": window.state(), "reference_loss": reference})
            if stopping:
                break
    finally:
        bar.close()
    wall = time.perf_counter() - began
    return TrainResult(steps=done, resumed_from=start, final=history[-1] if history else {}, wall_s=wall,
                       s_per_step=wall / (done - start) if done > start else math.nan, history=history)
