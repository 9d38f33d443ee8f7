"""The objective L = L_GT + lambda_T L_T + lambda_dp L_dp + lambda_D1 L_D1 + lambda_D2 L_D2.

Small functions, one per term, and one weighted sum that returns every part (STYLE.md practice 8).
A weight of 0 switches its term off *without computing it*: no teacher forward without L_T, no
target forward without L_D1 / L_D2.

* L_GT: BEV BCE on source (pos_weight from params); weight 1 as the paper (the official README
  used 0.1).
* L_T: L2 between the student's and the frozen teacher's BEV decoder feature on source. The
  teacher runs in eval mode under ``no_grad`` with its parameters frozen, and never on target
  batches (the official code did none of these, docs/official-code.md §5).
* L_dp: depth cross-entropy of the student's depth against the LiDAR distribution on source
  (mean over a per-class network's members).
* L_D1 / L_D2: domain BCEs of the discriminators on the BEV decoder feature (D1) and on the
  image encoder's neck feature (D2, one logit per camera image), each behind a GradientReversal.
  Source is labelled 0, target 1. A term is the sum of its source and target BCEs (each a mean over
  its batch), i.e. what the official code's source step and target step add up to.
"""
from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import torch
import torch.nn.functional as F
from torch import nn

from dualcross.data.batch import Batch
from dualcross.losses import bev_bce, depth_ce, domain_bce, feature_l2
from dualcross.model.discriminator import DomainDiscriminator, GradientReversal
from dualcross.model.network import LiftSplatNet, NetOutput
from dualcross.model.spec import ModelConfig

SOURCE, TARGET = 0, 1


def _field(term: str) -> str:
    return "or_" if term == "or" else term


@dataclass(frozen=True)
class LossWeights:
    """Weights of the terms; GT is 1 in every method but depth_net (trained for depth alone)."""

    T: float
    dp: float
    D1: float
    D2: float
    GT: float = 1.0
    adv: float = 0.0                # MonoLayout's adversarial layout prior (layout_term)
    sf: float = 0.0                 # MonoDistill's scene-level affinity distillation (detection)
    of: float = 0.0                 # MonoDistill's object-level feature distillation (detection)
    # MonoDistill's object-level response distillation (detection); ``or`` is a Python keyword,
    # so the field is or_ and from_dict / weighted_sum map the term name to it
    or_: float = 0.0

    @classmethod
    def from_dict(cls, weights: dict[str, float]) -> "LossWeights":
        return cls(**{_field(k): v for k, v in weights.items()})

    def of_term(self, term: str) -> float:
        """The weight of a term by its name ("GT", "T", ..., "or")."""
        return getattr(self, _field(term))

    @property
    def uses_target(self) -> bool:
        return self.D1 > 0 or self.D2 > 0


class DomainHeads(nn.Module):
    """The discriminators a method trains (only those with a weight > 0) behind one shared
    GradientReversal; its ``coefficient`` is set from the schedule before every step."""

    def __init__(self, bev_channels: int, image_channels: int, hidden: int, weights: LossWeights,
                 num_classes: int = 0) -> None:
        super().__init__()
        self.reversal = GradientReversal(1.0)
        self.discriminators = nn.ModuleDict()
        if weights.D1 > 0:
            self.discriminators["D1"] = DomainDiscriminator(bev_channels, hidden)
        if weights.D2 > 0:
            self.discriminators["D2"] = DomainDiscriminator(image_channels, hidden)
        if weights.adv > 0:
            from dualcross.model.monolayout import LayoutDiscriminator
            self.discriminators["adv"] = LayoutDiscriminator(num_classes, hidden)

    def set_coefficient(self, coefficient: float) -> None:
        self.reversal.coefficient = float(coefficient)

    def logits(self, name: str, output: NetOutput) -> torch.Tensor:
        """(B,) BEV-feature logits for D1, (B*N,) per-camera-image logits for D2."""
        feature = output.bev_feature if name == "D1" else output.image_feature
        return self.discriminators[name](self.reversal(feature))


class TrainedModel(nn.Module):
    """What one run optimises and checkpoints: the network plus its domain heads (if any)."""

    def __init__(self, network: LiftSplatNet, heads: DomainHeads | None) -> None:
        super().__init__()
        self.network = network
        self.heads = heads


def build_heads(network: LiftSplatNet, cfg: ModelConfig, weights: LossWeights) -> DomainHeads | None:
    """Domain heads sized for ``network``'s features (a per-class network concatenates its
    members' features), or None when no D term is on."""
    if not weights.uses_target and weights.adv == 0:
        return None
    return DomainHeads(network.bev_feature_channels, network.image_feature_channels, cfg.discriminator_hidden,
                       weights, network.num_classes)


# --------------------------------------------------------------------------------------------
# The terms
# --------------------------------------------------------------------------------------------

def gt_term(output: NetOutput, batch: Batch, pos_weight: Sequence[float]) -> torch.Tensor:
    return bev_bce(output.logits.float(), batch.bev, batch.bev_valid, pos_weight)


def detection_gt_term(output: NetOutput, batch: Batch, box_weight: float) -> torch.Tensor:
    """L_GT of a detection run: the centre head's focal loss plus ``box_weight`` x its box L1
    (dualcross.detection.centerhead.loss) against the batch's box targets."""
    from dualcross.detection.centerhead import loss
    assert batch.boxes is not None, "a detection run's source batches carry their box targets (Batch.boxes)"
    return loss(output.det, batch.boxes, box_weight)["loss"]


def distill_terms(output: NetOutput, teacher: nn.Module, batch: Batch, weights: "LossWeights") -> dict[str, torch.Tensor]:
    """MonoDistill's L_sf, L_of, L_or (those with a weight > 0) against the frozen teacher detector
    on the same source batch (dualcross.detection.distill)."""
    from dualcross.detection import distill
    assert not teacher.training and not any(p.requires_grad for p in teacher.parameters()), \
        "the teacher must be frozen (freeze_teacher) before distilling"
    assert output.det is not None, "MonoDistill's terms need a detection network"
    with torch.no_grad():
        out = teacher(batch)
    parts = {}
    if weights.sf > 0:
        parts["L_sf"] = distill.scene_term(output.bev_feature, out.bev_feature)
    if weights.of > 0 or weights.or_ > 0:
        mask = distill.object_mask(batch.boxes.heatmap.to(output.bev_feature.device))
        if weights.of > 0:
            parts["L_of"] = distill.object_feature_term(output.bev_feature, out.bev_feature, mask)
        if weights.or_ > 0:
            parts["L_or"] = distill.object_response_term(output.det, out.det, mask)
    return parts


def teacher_term(output: NetOutput, teacher: LiftSplatNet, batch: Batch, distill: str = "feature") -> torch.Tensor:
    """L_T against the frozen teacher run on the same (source) batch: the L2 distance of the BEV
    decoder features (``feature``, the paper's), or soft-label supervision (``logits``, the
    teacher-signal ablation): the BCE of the student's BEV logits against the teacher's
    probabilities, mean over cells and classes."""
    assert not teacher.training and not any(p.requires_grad for p in teacher.parameters()), \
        "the teacher must be frozen (freeze_teacher) before distilling"
    with torch.no_grad():
        out = teacher(batch)
    if distill == "logits":
        return F.binary_cross_entropy_with_logits(output.logits.float(), torch.sigmoid(out.logits.float()))
    return feature_l2(output.bev_feature.float(), out.bev_feature.float())


def depth_term(output: NetOutput, batch: Batch) -> torch.Tensor:
    """L_dp against the batch's LiDAR distribution (``depth_target`` where a method asks for another
    one than depth_gt's, the depth-GT ablation)."""
    members = output.member_depth_logits()
    target = batch.depth_gt if batch.depth_target is None else batch.depth_target
    return sum(depth_ce(d.float(), target, batch.depth_valid) for d in members) / len(members)


def domain_term(heads: DomainHeads, name: str, output: NetOutput, domain: int) -> torch.Tensor:
    logits = heads.logits(name, output)
    return domain_bce(logits.float(), domain)


def layout_term(heads: DomainHeads, output: NetOutput, batch: Batch) -> torch.Tensor:
    """MonoLayout's adversarial layout prior on a source batch: the layout discriminator's BCE on
    the ground-truth BEV layouts (label 1) plus on the predicted probabilities behind the gradient
    reversal (label 0), so the network learns to make layouts the discriminator takes for real.
    Classes a sample has no label for (Lyft's road and lane) are zero on both sides."""
    valid = batch.bev_valid[:, :, None, None].to(output.logits.dtype)
    real = batch.bev.float() * valid.float()
    fake = torch.sigmoid(output.logits.float()) * valid.float()
    d = heads.discriminators["adv"]
    return (domain_bce(d(real).flatten().float(), TARGET)
            + domain_bce(d(heads.reversal(fake)).flatten().float(), SOURCE))


def freeze_teacher(teacher: LiftSplatNet) -> LiftSplatNet:
    teacher.eval()
    teacher.requires_grad_(False)
    return teacher


# --------------------------------------------------------------------------------------------
# The weighted sum
# --------------------------------------------------------------------------------------------

def source_parts(model: TrainedModel, teacher: LiftSplatNet | None, batch: Batch, weights: LossWeights,
                 pos_weight: Sequence[float], distill: str = "feature") -> dict[str, torch.Tensor]:
    """Unweighted terms on a source batch: L_GT, and L_T, L_dp, the source halves of L_D1/L_D2
    where their weight is > 0."""
    output = model.network(batch)
    parts = {}
    if weights.GT > 0:                      # 0: depth_net, trained for depth alone
        parts["L_GT"] = (detection_gt_term(output, batch, model.network.box_weight) if output.det is not None
                         else gt_term(output, batch, pos_weight))
    if weights.T > 0:
        assert teacher is not None, "lambda_T > 0 needs a teacher"
        parts["L_T"] = teacher_term(output, teacher, batch, distill)
    if weights.dp > 0:
        parts["L_dp"] = depth_term(output, batch)
    for name in ("D1", "D2"):
        if getattr(weights, name) > 0:
            parts[f"L_{name}"] = domain_term(model.heads, name, output, SOURCE)
    if weights.adv > 0:
        parts["L_adv"] = layout_term(model.heads, output, batch)
    if weights.sf > 0 or weights.of > 0 or weights.or_ > 0:
        assert teacher is not None, "MonoDistill's terms need a teacher"
        parts.update(distill_terms(output, teacher, batch, weights))
    return parts


def target_parts(model: TrainedModel, batch: Batch, weights: LossWeights) -> dict[str, torch.Tensor]:
    """The target halves of L_D1/L_D2. Reads only images and calibration: never the target's
    labels or LiDAR, and no teacher."""
    output = model.network(batch)
    return {f"L_{name}": domain_term(model.heads, name, output, TARGET)
            for name in ("D1", "D2") if getattr(weights, name) > 0}


def weighted_sum(parts: dict[str, torch.Tensor], weights: LossWeights) -> torch.Tensor:
    return sum(weights.of_term(key[2:]) * value for key, value in parts.items())


def add_parts(*groups: dict[str, torch.Tensor]) -> dict[str, torch.Tensor]:
    """Sum parts with the same name (a D term's source and target halves)."""
    out: dict[str, torch.Tensor] = {}
    for group in groups:
        for key, value in group.items():
            out[key] = out[key] + value if key in out else value
    return out


def adapt_statistics(model: TrainedModel, batch: Batch) -> None:
    """A forward pass of a target batch in train mode without gradients: only the BatchNorm
    running statistics change (the bn_adapt control)."""
    with torch.no_grad():
        model.network(batch)


def objective(model: TrainedModel, teacher: LiftSplatNet | None, source: Batch, target: Batch | None,
              weights: LossWeights, pos_weight: Sequence[float],
              distill: str = "feature") -> tuple[torch.Tensor, dict[str, torch.Tensor]]:
    """The loss of one step (one source and, when a D term is on, one target batch) and every
    unweighted part, ``parts["loss"]`` being the weighted sum. A target batch without a D term
    only adapts the BatchNorm statistics (adapt_statistics)."""
    parts = source_parts(model, teacher, source, weights, pos_weight, distill)
    if weights.uses_target:
        assert target is not None, "lambda_D1 / lambda_D2 > 0 need a target batch"
        parts = add_parts(parts, target_parts(model, target, weights))
    elif target is not None:
        adapt_statistics(model, target)
    loss = weighted_sum(parts, weights)
    return loss, {**parts, "loss": loss}
