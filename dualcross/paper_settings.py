"""The paper's settings key by key, and the pipeline's documented departures from them.

* ``PAPER``: {dotted params key: Setting(the paper's value, its source)}. The value is the one
  the paper states, else the official code's; where the two disagree the paper's text wins and
  the source names the code's alternative. Values are in params form (e.g. augmentation scales
  relative to the fit scale, see ``dualcross.config.AugmentConfig``).
* ``DEPARTURES``: {profile: {key: reason}}: the values a profile departs from ``PAPER`` on purpose,
  with the reason (params.yaml's comments give it at more length).
* ``ALWAYS``: {key: reason}: where the pipeline uses a value differently from the paper in every
  profile, the paper profile included (listed even when the value equals the paper's).

``departures(params)`` compares resolved params with the table; ``python -m dualcross.config``
prints the result, and marks a departure without a documented reason as UNDOCUMENTED.
``weights_problems(params)`` is the trunk-weights check of the ``params`` stage.

Torch-free and stdlib-only: the config validator and the first stage import it.
"""
from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any

if TYPE_CHECKING:
    from dualcross.config import Params

RANDOM_INIT = "random"
"""``model.encoder_weights`` value that asks for a random trunk init on purpose (the paper profile
refuses '', so that a missing weights file is never silently a random init)."""

WEIGHTS_SUGGESTION = "weights/{encoder}.pth"
"""Where the params stage suggests putting the trunk's ImageNet state dict (repo-relative)."""
TORCHVISION_TRUNKS = ("efficientnet_b0", "resnet50")
"""Trunks with torchvision ImageNet weights (``small`` has none)."""


class _Marker:
    """A paper value that is not a params value (shown as its text)."""

    def __init__(self, text: str) -> None:
        self.text = text

    def __repr__(self) -> str:
        return self.text


IMAGENET = _Marker("ImageNet weights file")
"""model.encoder_weights: any weights file matches ('' and 'random' do not)."""
NOT_RECORDED = _Marker("not recorded")
"""The paper does not record the value: every value is a departure (ALWAYS gives the reason)."""


@dataclass(frozen=True)
class Setting:
    value: Any          # the paper's value, or IMAGENET / NOT_RECORDED
    source: str         # paper section or official-code file (and the code's alternative)


PAPER: dict[str, Setting] = {
    # Loss weights: paper Sec. 4; L_GT has weight 1 in every method (methods.py), as the paper's Eq.
    "lambda_T": Setting(1.0, "paper Sec. 4 Implementation Details"),
    "lambda_dp": Setting(0.05, "paper Sec. 4 Implementation Details"),
    "lambda_D1": Setting(0.1, "paper Sec. 4; D1 on the BEV decoder feature (paper Sec. 3.3, official code)"),
    "lambda_D2": Setting(0.01, "paper Sec. 4; D2 on the image encoder's neck (paper Sec. 3.3, official code)"),
    "split.hold_out_source_val": Setting(False, "paper appendix A: the whole source domain trains; "
                                                "official code src/utils/splits.py"),
    "grid.xbound": Setting([-50.0, 50.0, 0.5], "paper Sec. 4: 100 m x 100 m, 0.5 m cells"),
    "grid.ybound": Setting([-50.0, 50.0, 0.5], "paper Sec. 4: 100 m x 100 m, 0.5 m cells"),
    "grid.zbound": Setting([-10.0, 10.0, 20.0], "official code train.py (one z bin)"),
    "grid.dbound": Setting([4.0, 45.0, 1.0], "paper Sec. 4: 1 m depth bins over 4-45 m"),
    "grid.stride": Setting(8, "paper Sec. 4: 8x down-sampled feature map"),
    "labels.classes": Setting(["vehicle", "road", "lane"], "paper Sec. 4 result tables"),
    "labels.road_layers": Setting(["road_segment", "lane"], "official code src/data.py"),
    "labels.lane_layers": Setting(["road_divider", "lane_divider"], "official code src/data.py"),
    "depth_gt.nsweeps": Setting(3, "official code train.py (the paper ablates 1-5)"),
    "depth_gt.min_distance": Setting(2.2, "official code src/tools.py"),
    "data.final_dim": Setting([128, 352], "paper Sec. 4"),
    "data.augment.resize_lim": Setting([0.9091, 1.0682], "official README rand_resize (0.20, 0.235) "
                                                         "over the fit scale 0.22"),
    "data.augment.bot_pct_lim": Setting([0.0, 0.22], "official code src/data.py"),
    "data.augment.rot_lim_deg": Setting(5.4, "official code src/data.py"),
    "data.augment.flip": Setting(True, "paper Sec. 4; official code rand_flip"),
    "data.augment.color_jitter": Setting([0.2, 0.2, 0.2, 0.1], "paper Sec. 4; values: official code train.py"),
    "data.augment.ncams_train": Setting(5, "official code train.py"),
    "data.depth_distribution": Setting("count", "paper Sec. 3.2, appendix B (official code: uniform)"),
    "data.fov_match": Setting(True, "paper appendix B 'Solving Scale Problem' (not in the official code)"),
    "model.encoder": Setting("efficientnet_b0", "paper Sec. 4"),
    "model.encoder_weights": Setting(IMAGENET, "paper Sec. 4: ImageNet-pretrained"),
    "model.stochastic_depth": Setting(0.2, "official code src/models.py (efficientnet_pytorch default)"),
    "model.neck_channels": Setting(512, "official code src/models.py"),
    "model.context_channels": Setting(64, "official code src/models.py"),
    "model.bev_decoder": Setting("resnet18", "paper Sec. 4"),
    "model.pooling": Setting("mean", "paper Sec. 4 (official code: sum)"),
    "model.heads": Setting("joint", "paper Sec. 3.4 (official code: per_class)"),
    "model.discriminator_hidden": Setting(64, "GAP + 2 FC: paper Sec. 4; width: official code src/models.py"),
    "train.teacher_steps": Setting(50000, "paper Sec. 4"),
    "train.student_steps": Setting(200000, "paper Sec. 4"),
    "train.phase_steps": Setting([100000, 150000], "paper Sec. 4.2 'Dealing with Mixed Domain Shift'"),
    "train.teacher_batch_size": Setting(8, "official README"),
    "train.student_batch_size": Setting(4, "official README"),
    "train.lr": Setting(1.0e-3, "paper Sec. 4 (Adam)"),
    "train.weight_decay": Setting(1.0e-7, "paper Sec. 4"),
    "train.grad_clip": Setting(5.0, "official code train.py"),
    "train.pos_weight": Setting([2.13, 2.13, 2.13], "official code src/tools.py"),
    "train.lr_schedule.name": Setting("constant", "official code train.py"),
    "train.lr_schedule.warmup_steps": Setting(0, "official code train.py"),
    "train.grl.coefficient": Setting(1.0, "official code src/models.py"),
    "train.grl.schedule": Setting("constant", "official code src/models.py"),
    "train.alternate": Setting(False, "paper Sec. 3.4 one objective (official code: alternates)"),
    "train.log_every": Setting(10, "official code train.py"),
    "train.checkpoint_every": Setting(10000, "official code train.py"),
    "train.precision": Setting("fp32", "official code train.py (no AMP)"),
    "eval.ranges_m": Setting([15.0, 30.0], "official code src/explore.py"),
    "eval.precision": Setting("fp32", "official code (no AMP)"),
    "wide_aug.resize_lim": Setting(NOT_RECORDED, "paper Sec. 4 Baselines ('Wide-range Aug.')"),
}

ALWAYS: dict[str, str] = {
    "data.fov_match": "on for every method of both cross-dataset shifts (nuScenes <-> Lyft) but the "
                      "scale ablation's variants without it (methods dualcross_no_fov, "
                      "dualcross_no_scale_fov); the paper shows it for its model on nuScenes->Lyft",
    "data.augment.resize_lim": "relative to each camera's fit scale: Lyft trains around its own val "
                               "scale (the official code's absolute scales miss it)",
    "wide_aug.resize_lim": "not recorded by the paper; ours is a guess, log-symmetric around 1",
}

# Values at the top level of params.yaml that the paper profile overrides, so that the other
# profiles inherit them.
_TOP: dict[str, str] = {
    "split.hold_out_source_val": "source val held out: the CPU recipe (pooling, lr, pos_weight) was "
                                 "chosen on it",
    "data.augment.resize_lim": "the official 0.20 / 0.22 and 0.235 / 0.22, rounded to two decimals",
    "model.encoder_weights": "the small CPU trunk has no ImageNet weights: random init",
    "train.precision": "bf16 where the hardware has it (AMX / AVX512-BF16 CPUs, CUDA), for speed",
    "eval.precision": "as train.precision",
}
_CPU = "CPU scale"
_SMOKE = "smoke: a seconds-long pipeline test, not an experiment"

DEPARTURES: dict[str, dict[str, str]] = {
    "paper": {},
    "default": {
        **_TOP,
        "grid.xbound": f"{_CPU}: the central 50 m (at 100 m camera students stayed at vehicle IoU ~0)",
        "grid.ybound": f"{_CPU}: as grid.xbound",
        "grid.dbound": f"{_CPU}: 16 bins of 2 m (the 50 m grid's corners are 35 m away)",
        "data.final_dim": f"{_CPU}: 64x176 input",
        "model.encoder": f"{_CPU}: the small trunk (EfficientNet-B0 is 8x slower per image on the CPU)",
        "model.stochastic_depth": "only EfficientNet has stochastic depth (0 for the small trunk)",
        "model.neck_channels": f"{_CPU}: narrower neck",
        "model.context_channels": f"{_CPU}: fewer context channels",
        "model.bev_decoder": f"{_CPU}: the lean decoder (ResNet-18 is ~4.7x slower a step)",
        "model.pooling": "sum (the official code's), chosen on day2night source val with LSS",
        "model.discriminator_hidden": f"{_CPU}: narrower discriminators",
        "train.teacher_steps": f"{_CPU}: what the 2-hour budget of three seeds affords",
        "train.student_steps": f"{_CPU}: as train.teacher_steps",
        "train.phase_steps": f"{_CPU}: the 300 steps split 2:3 as the paper's 100K + 150K",
        "train.teacher_batch_size": f"{_CPU}: batch 4",
        "train.lr": "chosen on day2night source val with LSS, for 300 steps",
        "train.lr_schedule.name": "chosen with train.lr on day2night source val",
        "train.lr_schedule.warmup_steps": "chosen with train.lr on day2night source val",
        "train.pos_weight": "chosen on day2night source val (at 2.13 vehicle probabilities stayed < 0.5)",
        "train.checkpoint_every": f"{_CPU}: every 100 of the 300 steps",
        "eval.ranges_m": "the 50 m grid: 10 / 20 m (the paper's 15 / 30 m on its 100 m grid)",
    },
    "smoke": {
        **_TOP,
        **{key: _SMOKE for key in (
            "grid.xbound", "grid.ybound", "grid.dbound", "data.final_dim", "model.encoder",
            "model.stochastic_depth", "model.neck_channels", "model.context_channels", "model.bev_decoder",
            "model.discriminator_hidden", "train.teacher_steps", "train.student_steps", "train.phase_steps",
            "train.teacher_batch_size", "train.student_batch_size", "train.log_every",
            "train.checkpoint_every")},
    },
}


@dataclass(frozen=True)
class Departure:
    key: str
    ours: Any
    paper: Any
    source: str             # of the paper's value
    reason: str | None      # None: undocumented
    same_value: bool        # an ALWAYS entry whose value equals the paper's


def lookup(tree: dict, key: str) -> Any:
    """The value of dotted ``key`` in a nested mapping (KeyError naming the key)."""
    value = tree
    for part in key.split("."):
        if not isinstance(value, dict) or part not in value:
            raise KeyError(f"{key}: not a params key")
        value = value[part]
    return value


def _equal(ours: Any, paper: Any) -> bool:
    if isinstance(paper, (list, tuple)):
        return (isinstance(ours, (list, tuple)) and len(ours) == len(paper)
                and all(_equal(a, b) for a, b in zip(ours, paper)))
    if isinstance(paper, bool) or isinstance(ours, bool):
        return ours is paper
    if isinstance(paper, (int, float)) and isinstance(ours, (int, float)):
        return math.isclose(ours, paper, rel_tol=1e-9, abs_tol=1e-12)
    return ours == paper


def matches(ours: Any, paper: Any) -> bool:
    """Whether our resolved value is the paper's."""
    if paper is IMAGENET:
        return isinstance(ours, str) and ours not in ("", RANDOM_INIT)
    if paper is NOT_RECORDED:
        return False
    return _equal(ours, paper)


def departures(params: Params) -> list[Departure]:
    """Every key of PAPER whose resolved value departs (or that ALWAYS lists), in PAPER order,
    with the documented reason of ``params.profile`` (None where there is none)."""
    tree = dataclasses.asdict(params)
    documented = DEPARTURES.get(params.profile, {})
    out = []
    for key, setting in PAPER.items():
        ours = lookup(tree, key)
        same = matches(ours, setting.value)
        if same and key not in ALWAYS:
            continue
        if same:
            reason = ALWAYS[key]
        elif key in documented:
            reason = documented[key]
        elif setting.value is NOT_RECORDED:
            reason = ALWAYS.get(key)
        else:
            reason = None
        out.append(Departure(key, ours, setting.value, setting.source, reason, same))
    return out


def format_value(value: Any) -> str:
    """A compact, YAML-like rendering: true, 0.001, [4, 45, 1], "" ."""
    if isinstance(value, _Marker):
        return value.text
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, float):
        return f"{value:g}"
    if isinstance(value, (list, tuple)):
        return "[" + ", ".join(format_value(v) for v in value) + "]"
    if isinstance(value, str):
        return value if value else '""'
    return str(value)


def format_departures(rows: list[Departure]) -> list[str]:
    """One aligned line per departure (key, ours, paper, why), after a header line."""
    if not rows:
        return ["departures from the paper's settings: none"]
    undocumented = sum(row.reason is None for row in rows)
    head = (f"departures from the paper's settings (dualcross/paper_settings.py): {len(rows)}, "
            + (f"{undocumented} UNDOCUMENTED" if undocumented else "all documented"))
    table = [("key", "ours", "paper", "why")]
    for row in rows:
        ours = "(as paper)" if row.same_value else format_value(row.ours)
        table.append((row.key, ours, format_value(row.paper), row.reason or "UNDOCUMENTED"))
    widths = [max(len(cells[i]) for cells in table) for i in range(3)]
    lines = [head]
    for cells in table:
        lines.append("  " + "  ".join(c.ljust(w) for c, w in zip(cells[:3], widths)) + "  " + cells[3])
    return lines


def weights_problems(params: Params, root: Path | None = None) -> list[str]:
    """Problems with ``model.encoder_weights`` (checked by the params stage before anything runs):
    a named weights file must exist (a relative path is taken from ``root``, the working folder
    the stages run in, by default); the paper profile needs one, unless the params say ``random``
    (a random trunk init on purpose)."""
    weights = params.model.encoder_weights
    encoder = params.model.encoder
    how = (f" (e.g. on a machine with internet: torch.save(torchvision.models.{encoder}"
           f"(weights='DEFAULT').state_dict(), path))" if encoder in TORCHVISION_TRUNKS else "")
    if weights == RANDOM_INIT:
        return []
    if not weights:
        if params.profile != "paper":
            return []
        return [f"model.encoder_weights: the paper profile needs ImageNet {encoder} weights, and the "
                f"pipeline downloads nothing; put a torchvision state-dict file at "
                f"{WEIGHTS_SUGGESTION.format(encoder=encoder)}{how} and set model.encoder_weights to "
                f"its path, or set model.encoder_weights: {RANDOM_INIT} to train from random "
                f"initialisation on purpose"]
    path = Path(weights) if root is None or Path(weights).is_absolute() else Path(root) / weights
    if not path.is_file():
        return [f"model.encoder_weights: the weights file {weights} does not exist; put a torchvision "
                f"{encoder} state-dict file there{how}, or set model.encoder_weights: {RANDOM_INIT} to "
                f"train from random initialisation on purpose"]
    return []
