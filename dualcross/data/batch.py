"""The typed batch every model, loss and metric consumes."""
from __future__ import annotations

from dataclasses import dataclass, fields

import torch


@dataclass
class Batch:
    """One batch of B samples with N cameras each. Frames: see dualcross.geometry.

    images:       (B, N, 3, H, W) float32, ImageNet-normalised, after augmentation
    intrinsics:   (B, N, 3, 3) float32, of the *native* image (before augmentation)
    ego_T_cam:    (B, N, 4, 4) float32, camera -> sample ego frame (key-frame LIDAR_TOP ego pose)
    post_rot:     (B, N, 3, 3) float32, augmentation: aug_uvd = post_rot @ native_uvd + post_tran
    post_tran:    (B, N, 3) float32     (the depth row/entry is the identity / zero)
    depth_gt:     (B, N, D, fH, fW) float32, LiDAR depth distribution per stride-s feature cell,
                  summing to 1 where depth_valid, all zeros elsewhere
    depth_valid:  (B, N, fH, fW) bool, the cell has at least one LiDAR point
    bev:          (B, K, X, Y) float32 in {0, 1}, K classes in params order, [ix, iy] = [ego x, ego y]
    bev_valid:    (B, K) bool, the class is labelled for this sample (Lyft has no road/lane)
    domain:       (B,) int64, 0 = source, 1 = target
    lidar_paint:  (B, N, 3, H, W) float32 or None, ego-frame (x, y, z) / 50 m of the LiDAR point
                  nearest the camera in each augmented pixel, 0 where none (input-fusion teacher)
    tokens:       list of B sample tokens
    depth_target: (B, N, D, fH, fW) float32 or None: the student's L_dp target when a method asks
                  for another distribution than depth_gt's (the depth-GT ablation); None: depth_gt
    boxes:        detection training targets (dualcross.detection.centerhead.Targets, CPU tensors) of a
                  detection run's source batches, else None
    """

    images: torch.Tensor
    intrinsics: torch.Tensor
    ego_T_cam: torch.Tensor
    post_rot: torch.Tensor
    post_tran: torch.Tensor
    depth_gt: torch.Tensor
    depth_valid: torch.Tensor
    bev: torch.Tensor
    bev_valid: torch.Tensor
    domain: torch.Tensor
    lidar_paint: torch.Tensor | None
    tokens: list[str]
    depth_target: torch.Tensor | None = None
    boxes: object | None = None

    def to(self, device: torch.device | str, non_blocking: bool = False) -> "Batch":
        moved = {}
        for f in fields(self):
            value = getattr(self, f.name)
            moved[f.name] = value.to(device, non_blocking=non_blocking) if torch.is_tensor(value) else value
        return Batch(**moved)

    @property
    def size(self) -> int:
        return self.images.shape[0]
