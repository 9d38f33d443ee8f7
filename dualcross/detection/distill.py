"""MonoDistill's three distillation terms (Chong et al., ICLR 2022), on the BEV feature.

MonoDistill distils a LiDAR-input detector of the same architecture into a monocular one at three
levels; the DualCross paper extends it to six cameras for its detection tables. Here the teacher
is the LiDAR teacher with the detection head (the LiDAR-input BEV detector) and the three terms
act on the BEV feature (``NetOutput.bev_feature``) and the head's outputs, the places a
multi-camera BEV detector has:

* ``L_sf``, scene-level distillation: the L1 distance between the student's and the teacher's
  affinity matrices (cosine similarity of every pair of positions of the feature, average-pooled
  to ``AFFINITY_SIZE`` x ``AFFINITY_SIZE`` as MonoDistill pools its feature to keep the matrix small);
* ``L_of``, object-level feature distillation: the mean squared feature difference inside the
  object regions;
* ``L_or``, object-level response distillation: the L1 distance of the heatmap probabilities and
  of the box channels inside the object regions.

Object regions are MonoDistill's ground-truth box regions, on the BEV grid: the cells where the
ground-truth centre heatmap (the targets' Gaussian window around every object centre) is
positive. The teacher runs frozen, in eval mode, under ``no_grad`` (dualcross.train.objective).
"""
from __future__ import annotations

import torch
import torch.nn.functional as F

AFFINITY_SIZE = 16


def affinity(feature: torch.Tensor, size: int = AFFINITY_SIZE) -> torch.Tensor:
    """(B, C, X, Y) -> (B, P, P) cosine similarities of the P = size^2 pooled positions."""
    pooled = F.adaptive_avg_pool2d(feature.float(), size).flatten(2)          # (B, C, P)
    pooled = F.normalize(pooled, dim=1)
    return pooled.transpose(1, 2) @ pooled


def scene_term(student: torch.Tensor, teacher: torch.Tensor) -> torch.Tensor:
    """L_sf: mean |A_student - A_teacher| over the affinity matrices."""
    return (affinity(student) - affinity(teacher)).abs().mean()


def object_mask(heatmap_target: torch.Tensor) -> torch.Tensor:
    """(B, K, X, Y) target heat -> (B, 1, X, Y) float mask of the object regions."""
    return (heatmap_target.amax(dim=1, keepdim=True) > 0).float()


def object_feature_term(student: torch.Tensor, teacher: torch.Tensor, mask: torch.Tensor) -> torch.Tensor:
    """L_of: squared feature difference averaged over the object cells and channels (0 without objects)."""
    diff = (student.float() - teacher.float()) ** 2 * mask
    return diff.sum() / (mask.sum() * student.shape[1]).clamp(min=1.0)


def object_response_term(student: dict[str, torch.Tensor], teacher: dict[str, torch.Tensor],
                         mask: torch.Tensor) -> torch.Tensor:
    """L_or: L1 of the heatmap probabilities plus L1 of the box channels, each averaged over the
    object cells and its channels."""
    cells = mask.sum().clamp(min=1.0)
    heat = ((torch.sigmoid(student["heatmap"].float()) - torch.sigmoid(teacher["heatmap"].float())).abs()
            * mask).sum() / (cells * student["heatmap"].shape[1])
    box = ((student["box"].float() - teacher["box"].float()).abs() * mask).sum() / (cells * student["box"].shape[1])
    return heat + box
