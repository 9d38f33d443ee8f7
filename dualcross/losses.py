"""The loss terms of DualCross, each a small function returning a scalar tensor.

The weighted sum and the logging of every part live in the training loop; a weight of 0 turns a
term off. Terms that can have nothing to average over return a zero that is still attached to the
graph, so the sum can always be backpropagated.
"""
from __future__ import annotations

from collections.abc import Sequence

import torch
import torch.nn.functional as F


def bev_bce(logits: torch.Tensor, target: torch.Tensor, valid: torch.Tensor,
            pos_weight: float | Sequence[float]) -> torch.Tensor:
    """BEV segmentation loss L_F: binary cross-entropy with logits, one sigmoid per class.

    logits, target: (B, K, X, Y), target in {0, 1}; valid: (B, K) bool, the class is labelled for
    that sample (Lyft has no road/lane). pos_weight multiplies the positive term (LSS: 2.13), one
    value for all classes or one per class.
    The mean runs over all pixels of the valid (sample, class) pairs only. The paper writes L_GT
    as a softmax cross-entropy; the official code trains binary sigmoid heads, as here.
    """
    assert logits.shape == target.shape and logits.dim() == 4, \
        f"logits {tuple(logits.shape)} vs target {tuple(target.shape)}"
    assert valid.shape == logits.shape[:2], f"valid {tuple(valid.shape)} vs {tuple(logits.shape)}"
    weight = logits.new_tensor(pos_weight)
    if weight.dim() == 1:
        assert weight.numel() == logits.shape[1], f"{weight.numel()} pos_weights for {logits.shape[1]} classes"
        weight = weight.view(-1, 1, 1)
    per_pixel = F.binary_cross_entropy_with_logits(logits, target.to(logits.dtype),
                                                   pos_weight=weight, reduction="none")
    per_pair = per_pixel.mean(dim=(2, 3))                                            # (B, K)
    per_pair = torch.where(valid, per_pair, torch.zeros_like(per_pair))
    return per_pair.sum() / valid.sum().clamp(min=1)


def depth_ce(depth_logits: torch.Tensor, depth_gt: torch.Tensor,
             depth_valid: torch.Tensor) -> torch.Tensor:
    """Depth loss L_dp: cross-entropy of the predicted depth against the LiDAR distribution.

    depth_logits, depth_gt: (B, N, D, fH, fW) or (B*N, D, fH, fW), D depth bins on dim -3;
    depth_valid: (B, N, fH, fW) or (B*N, fH, fW) bool (any layout with the same cells).
    Per valid cell: -sum_d gt_d log softmax(logits)_d, with gt renormalised to sum to 1 (as the
    official code does); the mean runs over valid cells only. The official code takes log of the
    softmax and drops cells whose smallest probability underflowed to 0; ``log_softmax`` is finite
    there, so no such filter is needed. Returns 0 (attached to the graph) when no cell is valid.
    """
    assert depth_logits.shape == depth_gt.shape, \
        f"depth_logits {tuple(depth_logits.shape)} vs depth_gt {tuple(depth_gt.shape)}"
    log_prob = F.log_softmax(depth_logits, dim=-3)
    gt = depth_gt.to(log_prob.dtype)
    gt = gt / gt.sum(dim=-3, keepdim=True).clamp(min=1e-12)
    # where(): a bin with gt = 0 adds exactly 0 even if its log-probability is -inf.
    per_bin = torch.where(gt > 0, gt * log_prob, torch.zeros_like(log_prob))
    per_cell = -per_bin.sum(dim=-3)                                       # (..., fH, fW)
    valid = depth_valid.reshape(per_cell.shape)
    per_cell = torch.where(valid, per_cell, torch.zeros_like(per_cell))
    return per_cell.sum() / valid.sum().clamp(min=1)


def feature_l2(student: torch.Tensor, teacher: torch.Tensor) -> torch.Tensor:
    """Teacher supervision L_T: mean squared error over all elements of two same-shape feature
    maps (e.g. (B, 256, 100, 100)). The teacher is detached: only the student learns from it
    (the official code did not detach)."""
    assert student.shape == teacher.shape, f"student {tuple(student.shape)} vs teacher {tuple(teacher.shape)}"
    return F.mse_loss(student, teacher.detach())


def domain_bce(logits: torch.Tensor, domain: torch.Tensor | int) -> torch.Tensor:
    """Discriminator loss L_D: binary cross-entropy with logits against the domain label.

    logits: (B,) discriminator outputs (positive: target); domain: (B,) int64 / float, or one int
    for the whole batch, with 0 = source and 1 = target. Mean over the batch. Built from the
    logits' own dtype and device (the official DomainLoss used ``.get_device()`` and failed on CPU).
    """
    if isinstance(domain, int):
        target = torch.full_like(logits, float(domain))
    else:
        assert domain.shape == logits.shape, f"domain {tuple(domain.shape)} vs logits {tuple(logits.shape)}"
        target = domain.to(device=logits.device, dtype=logits.dtype)
    return F.binary_cross_entropy_with_logits(logits, target)
