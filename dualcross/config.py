"""Strict, typed loading of ``params.yaml``: the only place hyperparameters live.

The file is parsed into frozen dataclasses. Unknown keys (DVC's ``-S`` silently adds a misspelt
one), missing keys and wrong types are all reported, each on its own line naming the dotted key.

Profiles: ``profile`` names one entry of ``profiles``; that entry holds overrides (same key layout
as the top level) deep-merged onto the top-level sections before validation. An override may only
name keys that exist at the top level.

``python -m dualcross.config params.yaml`` validates a file without running anything.
"""
from __future__ import annotations

import dataclasses
import math
import re
import sys
import types
import typing
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Literal

import yaml

from dualcross.model.spec import ModelConfig  # torch-free; the model's own section


class Yaml12Loader(yaml.SafeLoader):
    """PyYAML's safe loader with YAML 1.2's floats: ``1e-3`` is a number (PyYAML's YAML 1.1 needs
    ``1.0e-3`` and reads ``1e-3`` as a string). DVC parses params.yaml as YAML 1.2, so ``dvc exp
    run -S train.lr=1e-3`` writes ``1e-3``; this loader reads it as DVC does."""


Yaml12Loader.add_implicit_resolver(
    "tag:yaml.org,2002:float",
    re.compile(r"""^(?:[-+]?(?:[0-9][0-9_]*)\.[0-9_]*(?:[eE][-+]?[0-9]+)?
                    |[-+]?(?:[0-9][0-9_]*)(?:[eE][-+]?[0-9]+)
                    |\.[0-9_]+(?:[eE][-+]?[0-9]+)?
                    |[-+]?\.(?:inf|Inf|INF)
                    |\.(?:nan|NaN|NAN))$""", re.X),
    list("-+0123456789."))


class ConfigError(ValueError):
    """One or more problems in a params file; ``problems`` has one line per problem."""

    def __init__(self, problems: list[str], source: str = "params"):
        self.problems = problems
        super().__init__(f"{source}: invalid parameters:\n  " + "\n  ".join(problems))


# --------------------------------------------------------------------------------------------
# Sections
# --------------------------------------------------------------------------------------------

DATASETS = ("nuscenes", "lyft")
NUSCENES_LOCATIONS = ("boston-seaport", "singapore-onenorth", "singapore-queenstown",
                      "singapore-hollandvillage")


@dataclass(frozen=True)
class SceneGroup:
    """Synthetic scenes sharing their domain factors: ``train`` of them are driven in the map's
    training region and ``val`` in its held-out validation region (WorldConfig.val_region)."""

    dataset: Literal["nuscenes", "lyft"]
    location: str
    night: bool
    rain: bool
    train: int
    val: int

    def validate(self, key: str) -> list[str]:
        problems = []
        for name in ("train", "val"):
            if getattr(self, name) < 0:
                problems.append(f"{key}.{name}: must be >= 0, got {getattr(self, name)}")
        if self.dataset == "nuscenes" and self.location not in NUSCENES_LOCATIONS:
            problems.append(f"{key}.location: a nuScenes location is one of {list(NUSCENES_LOCATIONS)}, "
                            f"got {self.location!r}")
        if self.dataset == "lyft" and (self.night or self.rain):
            problems.append(f"{key}: the Lyft-like dataset has only day/dry scenes (no description "
                            f"keywords), got night={self.night} rain={self.rain}")
        return problems


@dataclass(frozen=True)
class Severity:
    """A domain factor's strength: 0 switches its effects off, 1 is the calibrated default."""

    severity: float

    def validate(self, key: str) -> list[str]:
        return [] if self.severity >= 0 else [f"{key}.severity: must be >= 0, got {self.severity}"]


@dataclass(frozen=True)
class WorldConfig:
    """The synthetic multi-domain world (stage ``world``)."""

    seed: int
    scenes: list[SceneGroup]
    samples_per_scene: int
    sweeps_per_keyframe: int        # LiDAR sweeps (20 Hz) written before each key frame
    image_scale: float              # render size relative to the native sensor (1600x900, 1920x1080)
    lidar_azimuth_step_deg: float
    map_size_m: float
    val_region: float               # the map's x beyond this fraction of map_size_m is the val region
    region_margin_m: float          # ego positions stay this far from the train/val boundary
    illumination: Severity          # night
    weather: Severity               # rain
    city: Severity                  # Boston-like vs Singapore-like style distance
    rig: Severity                   # nuScenes-like vs Lyft-like sensor rig distance

    def regions(self) -> dict[str, tuple[float, float]]:
        """{"train": (x_lo, x_hi), "val": (x_lo, x_hi)}: the map-frame x range of the ego's drives
        of each split. Roads run within 25 m of the map edge (world.roads)."""
        edge, cut = 25.0, self.val_region * self.map_size_m
        return {"train": (edge, cut - self.region_margin_m),
                "val": (cut + self.region_margin_m, self.map_size_m - edge)}

    def validate(self, key: str) -> list[str]:
        problems = []
        if not 0.2 <= self.val_region <= 0.8:
            problems.append(f"{key}.val_region: expected a fraction in [0.2, 0.8], got {self.val_region}")
        elif self.region_margin_m < 0:
            problems.append(f"{key}.region_margin_m: must be >= 0, got {self.region_margin_m}")
        else:
            for split, (lo, hi) in self.regions().items():
                if hi - lo < 40.0:
                    problems.append(f"{key}: the {split} region is x in [{lo:.0f}, {hi:.0f}] m, under the "
                                    f"40 m a drive needs; raise map_size_m or lower region_margin_m")
        for i, group in enumerate(self.scenes):
            problems += group.validate(f"{key}.scenes[{i}]")
        for name in ("samples_per_scene", "sweeps_per_keyframe"):
            if getattr(self, name) < (1 if name == "samples_per_scene" else 0):
                problems.append(f"{key}.{name}: must be positive, got {getattr(self, name)}")
        if not 0.02 <= self.image_scale <= 1.0:
            problems.append(f"{key}.image_scale: expected a value in [0.02, 1], got {self.image_scale}")
        if not 0.05 <= self.lidar_azimuth_step_deg <= 5.0:
            problems.append(f"{key}.lidar_azimuth_step_deg: expected [0.05, 5], got {self.lidar_azimuth_step_deg}")
        if self.map_size_m < 200:
            problems.append(f"{key}.map_size_m: must be >= 200 m, got {self.map_size_m}")
        return problems


@dataclass(frozen=True)
class SourceConfig:
    """Where the data comes from: the synthetic world or a real dataset on disk."""

    dataset: Literal["synthetic", "nuscenes", "lyft"]
    nuscenes_root: str              # real nuScenes dataroot ('' when unused)
    nuscenes_version: str           # e.g. v1.0-trainval
    lyft_root: str                  # real Lyft data_path ('' when unused)
    lyft_json: str                  # real Lyft json_path, relative to lyft_root


@dataclass(frozen=True)
class SplitConfig:
    hold_out_source_val: bool       # True: source_val scenes are not trained on (the paper trains on all)


@dataclass(frozen=True)
class GridConfig:
    """BEV grid, depth bins and feature stride, shared by labels, depth GT and the model."""

    xbound: tuple[float, float, float]
    ybound: tuple[float, float, float]
    zbound: tuple[float, float, float]
    dbound: tuple[float, float, float]
    stride: int

    def validate(self, key: str) -> list[str]:
        problems = []
        for name in ("xbound", "ybound", "zbound", "dbound"):
            lo, hi, step = getattr(self, name)
            if not (hi > lo and step > 0):
                problems.append(f"{key}.{name}: expected [lower, upper, step] with upper > lower and step > 0")
            elif abs((hi - lo) / step - round((hi - lo) / step)) > 1e-6:
                problems.append(f"{key}.{name}: (upper - lower) must be a multiple of step")
        if self.stride not in (4, 8, 16):
            problems.append(f"{key}.stride: expected 4, 8 or 16, got {self.stride}")
        return problems


@dataclass(frozen=True)
class LabelConfig:
    classes: list[Literal["vehicle", "road", "lane"]]
    road_layers: list[Literal["road_segment", "lane", "drivable_area"]]
    lane_layers: list[Literal["road_divider", "lane_divider"]]
    require_map: bool               # nuScenes data must have the map expansion for road / lane
                                    # (a missing map file is an error); false: no map, vehicles only


@dataclass(frozen=True)
class DepthGTConfig:
    """The ``depth_gt`` stage's training cache (dualcross.data.cache)."""

    nsweeps: int
    min_distance: float             # LiDAR points closer than this (m, sensor frame xy) are removed
    image_scale: float              # camera images are stored decoded at this fraction of their
                                    # native size (enough for the widest augmentation scale)

    def validate(self, key: str) -> list[str]:
        problems = [] if 1 <= self.nsweeps <= 10 else [f"{key}.nsweeps: expected 1..10, got {self.nsweeps}"]
        if not 0.05 <= self.image_scale <= 1.0:
            problems.append(f"{key}.image_scale: expected a fraction in [0.05, 1], got {self.image_scale}")
        return problems


@dataclass(frozen=True)
class AugmentConfig:
    """Image augmentation. Scales are relative to the *fit* scale max(H_out/H, W_out/W), so 1.0 is
    the validation scale on any camera (LSS's nuScenes (0.193, 0.225) is (0.877, 1.023) here)."""

    resize_lim: tuple[float, float]
    bot_pct_lim: tuple[float, float]
    rot_lim_deg: float
    flip: bool
    color_jitter: tuple[float, float, float, float]   # brightness, contrast, saturation, hue
    ncams_train: int


@dataclass(frozen=True)
class DataConfig:
    final_dim: tuple[int, int]      # network input (H, W)
    augment: AugmentConfig
    depth_distribution: Literal["count", "majority", "random", "softmax", "uniform"]
    fov_match: bool                 # scale target images to the source field of view


# ---- training, evaluation, methods, tracking (the model issue's sections) -------------------

@dataclass(frozen=True)
class LrSchedule:
    """The learning rate as a pure function of the step (dualcross.train.schedules.learning_rate).

    name:          "constant" (the paper and the official code), "cosine" (to final_ratio * lr at
                   the last step) or "step" (times gamma every step_every steps)
    warmup_steps:  linear warm-up from 0 over this many steps (0: none)
    """

    name: Literal["constant", "cosine", "step"]
    warmup_steps: int
    final_ratio: float
    step_every: int
    gamma: float

    def validate(self, key: str) -> list[str]:
        problems = []
        if self.warmup_steps < 0:
            problems.append(f"{key}.warmup_steps: must be >= 0, got {self.warmup_steps}")
        if not 0.0 <= self.final_ratio <= 1.0:
            problems.append(f"{key}.final_ratio: expected [0, 1], got {self.final_ratio}")
        if self.step_every < 1:
            problems.append(f"{key}.step_every: must be >= 1, got {self.step_every}")
        if not 0.0 < self.gamma <= 1.0:
            problems.append(f"{key}.gamma: expected (0, 1], got {self.gamma}")
        return problems


@dataclass(frozen=True)
class GrlConfig:
    """Gradient reversal coefficient: ``constant`` (the official code, 1.0) or ``dann``, Ganin &
    Lempitsky's ramp coefficient * (2 / (1 + exp(-10 p)) - 1) with p the fraction of the run."""

    coefficient: float
    schedule: Literal["constant", "dann"]

    def validate(self, key: str) -> list[str]:
        return [] if self.coefficient >= 0 else [f"{key}.coefficient: must be >= 0, got {self.coefficient}"]


@dataclass(frozen=True)
class TrainConfig:
    """One training run (teacher or student). A step is one source batch plus, for methods that
    use the target, one target batch; both go into one summed loss and one optimizer step (or,
    with ``alternate``, the official code's two optimizer steps: source, then target)."""

    teacher_steps: int
    student_steps: int
    phase_steps: list[int]          # progressive methods on a shift with phases: steps per target
                                    # phase in order (their sum replaces student_steps)
    teacher_batch_size: int
    student_batch_size: int         # per domain: B source + B target samples a step
    lr: float
    weight_decay: float
    grad_clip: float                # max global gradient norm
    pos_weight: list[float]         # BCE positive weight of L_GT per class, labels.classes order
                                    # (LSS: 2.13 for vehicles; the official code uses it for all)
    lr_schedule: LrSchedule
    grl: GrlConfig
    alternate: bool
    log_every: int                  # steps between logged loss parts
    checkpoint_every: int           # steps between checkpoints (the last step always writes one)
    num_workers: int                # DataLoader workers per domain (batches do not depend on it)
    device: Literal["auto", "cpu", "cuda"]   # auto: CUDA when torch sees a GPU, else the CPU
    threads: int                    # torch intra-op threads of a training process (results are
                                    # bit-identical for a fixed count, not across counts)
    precision: Literal["fp32", "bf16", "auto"]   # autocast of forward passes (losses, BN statistics,
                                    # optimizer in fp32); auto = bf16 where the CPU has AMX /
                                    # AVX512-BF16 or on CUDA, else fp32 (dualcross.runtime)
    max_loss_ratio: float           # stop as diverged when the loss exceeds this times its first
                                    # logged window (non-finite values always stop)
    devices: int                    # processes per node (torchrun --nproc-per-node; dualcross.distributed)
    nodes: int                      # machines (torchrun --nnodes); devices x nodes share each global batch
    sync_batchnorm: bool            # BatchNorm statistics over the global batch on several processes

    def validate(self, key: str) -> list[str]:
        problems = []
        if self.threads < 1:
            problems.append(f"{key}.threads: must be >= 1, got {self.threads}")
        for name in ("devices", "nodes"):
            if getattr(self, name) < 1:
                problems.append(f"{key}.{name}: must be >= 1, got {getattr(self, name)}")
        world = self.devices * self.nodes
        for name in ("teacher_batch_size", "student_batch_size"):
            if world > 1 and getattr(self, name) % world:
                problems.append(f"{key}.{name}: {getattr(self, name)} does not split over {key}.devices x "
                                f"{key}.nodes = {world} processes; use a multiple of {world}")
        if self.max_loss_ratio <= 1:
            problems.append(f"{key}.max_loss_ratio: must be > 1, got {self.max_loss_ratio}")
        for name in ("teacher_steps", "student_steps", "teacher_batch_size", "student_batch_size",
                     "log_every", "checkpoint_every"):
            if getattr(self, name) < 1:
                problems.append(f"{key}.{name}: must be >= 1, got {getattr(self, name)}")
        for i, steps in enumerate(self.phase_steps):
            if steps < 1:
                problems.append(f"{key}.phase_steps[{i}]: must be >= 1, got {steps}")
        for name in ("lr", "grad_clip"):
            if getattr(self, name) <= 0:
                problems.append(f"{key}.{name}: must be > 0, got {getattr(self, name)}")
        for i, weight in enumerate(self.pos_weight):
            if weight <= 0:
                problems.append(f"{key}.pos_weight[{i}]: must be > 0, got {weight}")
        if self.weight_decay < 0:
            problems.append(f"{key}.weight_decay: must be >= 0, got {self.weight_decay}")
        if self.num_workers < 0:
            problems.append(f"{key}.num_workers: must be >= 0, got {self.num_workers}")
        return problems


@dataclass(frozen=True)
class EvalConfig:
    """Evaluation (dualcross.evaluate). IoU is always at probability 0.5."""

    batch_size: int
    ranges_m: tuple[float, float]   # near / mid / far split: cell-centre max(|x|, |y|) < r1 is near,
                                    # < r2 mid, else far (the official square masks: 15, 30 m)
    pictures: int                   # target-val samples rendered as prediction pictures
    fps_iterations: int             # timed batch-1 forward passes (speed goes to MLflow only)
    precision: Literal["fp32", "bf16", "auto"]   # autocast of the evaluation forward passes
    device: Literal["auto", "cpu", "cuda"]
    threads: int                    # torch intra-op threads
    num_workers: int                # DataLoader workers
    devices: int                    # processes (torchrun on one node): samples sharded, sums reduced

    def validate(self, key: str) -> list[str]:
        problems = []
        if self.threads < 1:
            problems.append(f"{key}.threads: must be >= 1, got {self.threads}")
        if self.devices < 1:
            problems.append(f"{key}.devices: must be >= 1, got {self.devices}")
        if self.batch_size < 1 or self.fps_iterations < 1 or self.pictures < 0 or self.num_workers < 0:
            problems.append(f"{key}: batch_size and fps_iterations must be >= 1, pictures and "
                            f"num_workers >= 0")
        if not 0 < self.ranges_m[0] < self.ranges_m[1]:
            problems.append(f"{key}.ranges_m: expected 0 < near < mid, got {list(self.ranges_m)}")
        return problems


@dataclass(frozen=True)
class WideAugConfig:
    """The random-scale range of every method with wide augmentation (the paper's "Wide-range
    Aug.", whose range it does not record); relative to the fit scale, as data.augment.resize_lim."""

    resize_lim: tuple[float, float]

    def validate(self, key: str) -> list[str]:
        lo, hi = self.resize_lim
        return [] if 0 < lo <= hi else [f"{key}.resize_lim: expected 0 < lo <= hi, got {[lo, hi]}"]


@dataclass(frozen=True)
class DetectionConfig:
    """3D detection (stages train_det / evaluate_det, dualcross.detection): the centre-heatmap head
    on the BEV feature, its targets, decoding and the devkit's evaluation configuration."""

    classes: list[str]              # nuScenes detection classes the head predicts (heatmap channels)
    head_channels: int              # width of the head's shared and branch convolutions
    min_radius: int                 # least Gaussian radius of a centre's heat, cells (CenterPoint: 2)
    max_objects: int                # boxes per sample the targets keep
    box_weight: float               # weight of the box L1 against the heatmap focal loss (CenterPoint: 0.25)
    max_boxes: int                  # decoded boxes per sample (the devkit scores at most 500)
    score_threshold: float          # decoded boxes below this heat are dropped
    eval_config: str                # the devkit's DetectionConfig name (config_factory)

    def validate(self, key: str) -> list[str]:
        from dualcross.detection.classes import DETECTION_CLASSES   # stdlib-only
        problems = []
        unknown = [c for c in self.classes if c not in DETECTION_CLASSES]
        if unknown or not self.classes or len(set(self.classes)) != len(self.classes):
            problems.append(f"{key}.classes: expected distinct nuScenes detection classes "
                            f"({', '.join(DETECTION_CLASSES)}), got {list(self.classes)}")
        for name in ("head_channels", "min_radius", "max_objects", "max_boxes"):
            if getattr(self, name) < 1:
                problems.append(f"{key}.{name}: must be >= 1, got {getattr(self, name)}")
        if self.max_boxes > 500:
            problems.append(f"{key}.max_boxes: the devkit scores at most 500 boxes a sample, got {self.max_boxes}")
        if self.box_weight < 0:
            problems.append(f"{key}.box_weight: must be >= 0, got {self.box_weight}")
        if not 0.0 <= self.score_threshold < 1.0:
            problems.append(f"{key}.score_threshold: expected [0, 1), got {self.score_threshold}")
        if self.eval_config not in ("detection_cvpr_2019",):
            problems.append(f"{key}.eval_config: expected detection_cvpr_2019 (the nuScenes benchmark's), "
                            f"got {self.eval_config!r}")
        return problems


@dataclass(frozen=True)
class TrackingConfig:
    experiment: str                 # MLflow experiment (one per project)
    log_checkpoint: bool            # copy the checkpoint file into MLflow (else only its path)


@dataclass(frozen=True)
class Params:
    profile: str
    seeds: list[int]
    lambda_T: float
    lambda_dp: float
    lambda_D1: float
    lambda_D2: float
    lambda_adv: float               # MonoLayout's adversarial layout prior (the monolayout baseline only)
    lambda_sf: float                # MonoDistill's scene-level (affinity) distillation (monodistill only)
    lambda_of: float                # MonoDistill's object-level feature distillation
    lambda_or: float                # MonoDistill's object-level response distillation
    shifts: list[str]
    source: SourceConfig
    world: WorldConfig
    split: SplitConfig
    grid: GridConfig
    labels: LabelConfig
    depth_gt: DepthGTConfig
    data: DataConfig
    model: ModelConfig
    train: TrainConfig
    eval: EvalConfig
    methods: list[str]
    tables: list[str]               # what dvc repro builds (dualcross.tables): main, ablation ids, or all
    wide_aug: WideAugConfig
    detection: DetectionConfig
    tracking: TrackingConfig
    profiles: dict[str, dict]

    def validate(self, key: str) -> list[str]:
        problems = []
        from dualcross.tables import TablesError, expand  # torch-free
        chosen: list[str] = []
        try:
            if not self.tables:
                problems.append("tables: list at least one table (main: the shift tables)")
            else:
                chosen = expand(list(self.tables))
        except TablesError as err:
            problems.append(str(err))
        if not self.seeds:
            problems.append("seeds: list at least one training seed")
        elif len(set(self.seeds)) != len(self.seeds) or min(self.seeds) < 0:
            problems.append(f"seeds: expected distinct non-negative integers, got {self.seeds}")
        for name in ("lambda_T", "lambda_dp", "lambda_D1", "lambda_D2", "lambda_adv", "lambda_sf", "lambda_of",
                     "lambda_or"):
            if getattr(self, name) < 0:
                problems.append(f"{name}: a loss weight must be >= 0, got {getattr(self, name)}")
        from dualcross.data.splits import SHIFTS  # local: config must not import torch-heavy modules
        for i, shift in enumerate(self.shifts):
            if shift not in SHIFTS:
                problems.append(f"shifts[{i}]: unknown shift {shift!r}; known: {sorted(SHIFTS)}")
            elif SHIFTS[shift].same_domain:
                problems.append(f"shifts[{i}]: {shift!r} has no domain shift (the detection table detection_ms "
                                f"uses it); the shift tables need a source and a target domain")
        from dualcross.train.methods import METHODS  # torch-free table
        for i, method in enumerate(self.methods):
            if method not in METHODS:
                problems.append(f"methods[{i}]: unknown method {method!r}; known: {sorted(METHODS)}")
            elif METHODS[method].kind == "teacher":
                problems.append(f"methods[{i}]: {method!r} is a teacher (stage teacher trains it); "
                                f"list the methods whose students to train and evaluate")
        if len(self.train.pos_weight) != len(self.labels.classes):
            problems.append(f"train.pos_weight: one weight per class of labels.classes "
                            f"({len(self.labels.classes)}: {list(self.labels.classes)}), got {len(self.train.pos_weight)}")
        if self.source.dataset == "synthetic" and "lidar_density" in chosen and self.world.sweeps_per_keyframe < 4:
            problems.append(f"tables: lidar_density trains with 1-5 aggregated LiDAR sweeps: set "
                            f"world.sweeps_per_keyframe to 4 (got {self.world.sweeps_per_keyframe})")
        if self.source.dataset != "synthetic" and "severity_dial" in chosen:
            problems.append("tables: severity_dial renders the target domain at other severities, which needs the "
                            "synthetic world (source.dataset: synthetic)")
        if self.source.dataset == "synthetic" and self.depth_gt.nsweeps > self.world.sweeps_per_keyframe + 1:
            problems.append(f"depth_gt.nsweeps: {self.depth_gt.nsweeps} sweeps need world.sweeps_per_keyframe "
                            f">= {self.depth_gt.nsweeps - 1}, got {self.world.sweeps_per_keyframe}")
        # The labelled window turns with the ego, so it reaches half * sqrt(2) from it (its corner);
        # train and val egos are 2 * region_margin_m apart at least (WorldConfig.regions).
        half = max(abs(v) for v in (*self.grid.xbound[:2], *self.grid.ybound[:2]))
        reach = math.ceil(half * math.sqrt(2) * 10) / 10
        if self.source.dataset == "synthetic" and self.world.region_margin_m < reach:
            problems.append(f"world.region_margin_m: {self.world.region_margin_m} m is less than the reach of the BEV "
                            f"grid's window from the ego ({reach} m: its half extent {half} m times sqrt(2), the "
                            f"corner of the window turned with the ego), so train and val drives could label the "
                            f"same street")
        if self.source.dataset != "synthetic" and not (self.source.nuscenes_root or self.source.lyft_root):
            problems.append(f"source: dataset {self.source.dataset!r} reads real data; set source.nuscenes_root "
                            f"and/or source.lyft_root")
        return problems


# --------------------------------------------------------------------------------------------
# The strict loader
# --------------------------------------------------------------------------------------------

def _type_name(tp) -> str:
    return getattr(tp, "__name__", None) or str(tp).replace("typing.", "")


def _convert(value: Any, tp, key: str, problems: list[str]) -> Any:
    """Check ``value`` against type ``tp``; return the converted value (or None on a problem)."""
    origin = typing.get_origin(tp)
    args = typing.get_args(tp)
    if dataclasses.is_dataclass(tp):
        return _build(tp, value, key, problems)
    if origin is Literal:
        if value not in args:
            problems.append(f"{key}: expected one of {list(args)}, got {value!r}")
            return None
        return value
    if origin in (list, tuple):
        if not isinstance(value, (list, tuple)):
            problems.append(f"{key}: expected a list, got {type(value).__name__} {value!r}")
            return None
        if origin is tuple and args and args[-1] is not Ellipsis:
            if len(value) != len(args):
                problems.append(f"{key}: expected {len(args)} values, got {len(value)}")
                return None
            return tuple(_convert(v, a, f"{key}[{i}]", problems) for i, (v, a) in enumerate(zip(value, args)))
        item = args[0] if args else Any
        out = [_convert(v, item, f"{key}[{i}]", problems) for i, v in enumerate(value)]
        return tuple(out) if origin is tuple else out
    if origin is dict:
        if not isinstance(value, dict):
            problems.append(f"{key}: expected a mapping, got {type(value).__name__}")
            return None
        return dict(value)
    if origin in (typing.Union, types.UnionType):
        for a in args:
            sub: list[str] = []
            out = _convert(value, a, key, sub)
            if not sub:
                return out
        problems.append(f"{key}: expected {' or '.join(_type_name(a) for a in args)}, got {value!r}")
        return None
    if tp is Any:
        return value
    if tp is bool:
        if not isinstance(value, bool):
            problems.append(f"{key}: expected true/false, got {value!r}")
            return None
        return value
    if tp is int:
        if isinstance(value, bool) or not isinstance(value, int):
            problems.append(f"{key}: expected an integer, got {value!r}")
            return None
        return value
    if tp is float:
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            problems.append(f"{key}: expected a number, got {value!r}")
            return None
        if not math.isfinite(value):
            problems.append(f"{key}: expected a finite number, got {value!r}")
            return None
        return float(value)
    if tp is str:
        if not isinstance(value, str):
            problems.append(f"{key}: expected a string, got {value!r}")
            return None
        return value
    raise TypeError(f"unsupported config type {tp} at {key}")


def _build(cls, raw: Any, key: str, problems: list[str]):
    where = key or "top level"
    if not isinstance(raw, dict):
        problems.append(f"{where}: expected a mapping, got {type(raw).__name__}")
        return None
    hints = typing.get_type_hints(cls)
    names = [f.name for f in dataclasses.fields(cls)]
    prefix = f"{key}." if key else ""
    for extra in sorted(set(raw) - set(names)):
        problems.append(f"{prefix}{extra}: unknown key (known: {', '.join(names)})")
    values = {}
    ok = True
    for name in names:
        if name not in raw:
            problems.append(f"{prefix}{name}: missing key")
            ok = False
            continue
        before = len(problems)
        values[name] = _convert(raw[name], hints[name], f"{prefix}{name}", problems)
        ok = ok and len(problems) == before
    if not ok or set(raw) - set(names):
        return None
    obj = cls(**values)
    if hasattr(obj, "validate"):
        problems.extend(obj.validate(key))
    return obj


def _merge(base: dict, override: dict, key: str, problems: list[str]) -> dict:
    out = dict(base)
    for name, value in override.items():
        sub = f"{key}.{name}" if key else name
        if name not in base:
            problems.append(f"{sub}: the profile overrides a key that does not exist at the top level")
        elif isinstance(value, dict) and isinstance(base[name], dict):
            out[name] = _merge(base[name], value, sub, problems)
        else:
            out[name] = value
    return out


def resolve(raw: dict, source: str = "params") -> Params:
    """Apply the chosen profile to a raw params mapping and validate it into ``Params``."""
    problems: list[str] = []
    if not isinstance(raw, dict):
        raise ConfigError(["top level: expected a mapping"], source)
    profiles = raw.get("profiles", {})
    profile = raw.get("profile")
    if not isinstance(profiles, dict):
        raise ConfigError(["profiles: expected a mapping of profile name -> overrides"], source)
    if profile not in profiles:
        raise ConfigError([f"profile: {profile!r} is not one of the profiles {sorted(profiles)}"], source)
    overrides = profiles[profile] or {}
    if not isinstance(overrides, dict):
        raise ConfigError([f"profiles.{profile}: expected a mapping of overrides"], source)
    merged = _merge({k: v for k, v in raw.items() if k != "profiles"}, overrides,
                    "", [])  # re-checked below with a profile-qualified key
    _merge({k: v for k, v in raw.items() if k != "profiles"}, overrides, f"profiles.{profile}", problems)
    merged["profiles"] = profiles
    params = _build(Params, merged, "", problems)
    if problems:
        raise ConfigError(problems, source)
    return params


def from_dict(raw: dict, source: str = "stored params") -> Params:
    """Rebuild and re-validate ``Params`` from ``dataclasses.asdict(params)`` (what checkpoints
    store), so a trained model is rebuilt with the params it was trained with."""
    problems: list[str] = []
    params = _build(Params, raw, "", problems)
    if problems:
        raise ConfigError(problems, source)
    return params


def load(path: str | Path) -> Params:
    """Load and validate a params file; raises ConfigError naming every bad key."""
    path = Path(path)
    if not path.is_file():
        raise ConfigError([f"{path}: no such params file"], str(path))
    try:
        raw = yaml.load(path.read_text(), Loader=Yaml12Loader)
    except yaml.YAMLError as err:
        raise ConfigError([f"{path}: not valid YAML: {err}"], str(path)) from err
    return resolve(raw, str(path))


def main(argv: list[str] | None = None) -> int:
    """Validate a params file; then list every resolved value of its profile that departs from
    the paper's settings (dualcross.paper_settings), with the documented reason or UNDOCUMENTED.
    Exit 1 on invalid params, and with ``--strict`` also on an undocumented departure."""
    import argparse

    from dualcross.paper_settings import departures, format_departures, weights_problems

    ap = argparse.ArgumentParser(prog="python -m dualcross.config", description=main.__doc__)
    ap.add_argument("params", nargs="?", default="params.yaml")
    ap.add_argument("--strict", action="store_true", help="exit 1 on an undocumented departure")
    args = ap.parse_args(sys.argv[1:] if argv is None else argv)
    path = args.params
    try:
        params = load(path)
    except ConfigError as err:
        for problem in err.problems:
            print(problem, file=sys.stderr)
        return 1
    print(f"{path}: valid (profile {params.profile})")
    rows = departures(params)
    for line in format_departures(rows):
        print(line)
    for problem in weights_problems(params):
        print(f"note: the params stage stops on this: {problem}")
    return 1 if args.strict and any(row.reason is None for row in rows) else 0


if __name__ == "__main__":
    raise SystemExit(main())
