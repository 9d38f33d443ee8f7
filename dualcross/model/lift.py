"""Lift: the frustum of (u, v, depth) points of every feature cell and its position in the ego frame.

Frames as in :mod:`dualcross.geometry`: image u right / v down with (0, 0) the centre of the top-left
pixel; camera x right / y down / z forward; ego x forward / y left / z up, metres.
"""
from __future__ import annotations

import numpy as np
import torch

from dualcross.geometry import depth_planes, feature_cell_centres


def make_frustum(final_dim: tuple[int, int], stride: int,
                 dbound: tuple[float, float, float]) -> torch.Tensor:
    """The (u, v, d) frustum of one camera, float32 of shape (D, fH, fW, 3).

    ``final_dim`` is the (H, W) of the *augmented* image fed to the network; u, v are pixels of
    that image at the feature-cell centres (cell (r, c) covers pixels [c*s, (c+1)*s) x
    [r*s, (r+1)*s), see :func:`dualcross.geometry.feature_cell_centres`), d is the depth plane in
    metres (:func:`dualcross.geometry.depth_planes`). LSS used ``linspace(0, W-1, fW)`` instead,
    which puts the rays off the cells that the LiDAR depth ground truth is binned into.
    """
    height, width = final_dim
    if height % stride or width % stride:
        raise ValueError(f"final_dim {final_dim} is not a multiple of the stride {stride}")
    us, vs = feature_cell_centres(height, width, stride)
    ds = depth_planes(dbound)
    d, v, u = np.meshgrid(ds, vs, us, indexing="ij")                         # each (D, fH, fW)
    return torch.from_numpy(np.stack([u, v, d], axis=-1)).float()            # (D, fH, fW, 3)


def frustum_to_ego(frustum: torch.Tensor, intrinsics: torch.Tensor, ego_T_cam: torch.Tensor,
                   post_rot: torch.Tensor, post_tran: torch.Tensor) -> torch.Tensor:
    """Ego-frame positions (B, N, D, fH, fW, 3), metres, of the frustum points of every camera.

    frustum:    (D, fH, fW, 3) (u, v, d) in augmented-image pixels and metres (make_frustum)
    intrinsics: (B, N, 3, 3) of the native image
    ego_T_cam:  (B, N, 4, 4) camera -> ego
    post_rot:   (B, N, 3, 3), post_tran: (B, N, 3), the augmentation
                ``aug_uvd = post_rot @ native_uvd + post_tran``

    The augmentation is undone first (subtract post_tran, apply post_rot^-1), then the native pixel
    is un-projected at its depth, ``x_cam = K^-1 (u d, v d, d)``, and mapped by ego_T_cam.
    The result follows the dtype and device of ``intrinsics``.
    """
    batch, cams = intrinsics.shape[:2]
    assert frustum.dim() == 4 and frustum.shape[-1] == 3, f"frustum {tuple(frustum.shape)}"
    assert intrinsics.shape == (batch, cams, 3, 3), f"intrinsics {tuple(intrinsics.shape)}"
    assert ego_T_cam.shape == (batch, cams, 4, 4), f"ego_T_cam {tuple(ego_T_cam.shape)}"
    assert post_rot.shape == (batch, cams, 3, 3), f"post_rot {tuple(post_rot.shape)}"
    assert post_tran.shape == (batch, cams, 3), f"post_tran {tuple(post_tran.shape)}"
    dtype = intrinsics.dtype
    frustum = frustum.to(device=intrinsics.device, dtype=dtype)

    # Undo the image augmentation: native_uvd = post_rot^-1 (aug_uvd - post_tran).
    points = frustum - post_tran.to(dtype).view(batch, cams, 1, 1, 1, 3)  # (B, N, D, fH, fW, 3)
    native_T_aug = torch.linalg.inv(post_rot.to(dtype))                          # (B, N, 3, 3)
    points = torch.einsum("bnij,bndhwj->bndhwi", native_T_aug, points)   # (B, N, D, fH, fW, 3)

    # Un-project: (u d, v d, d), then ego_T_cam[:3, :3] K^-1 and the camera position.
    points = torch.cat([points[..., :2] * points[..., 2:3], points[..., 2:3]], dim=-1)
    rotation = ego_T_cam[..., :3, :3].to(dtype) @ torch.linalg.inv(intrinsics)  # (B, N, 3, 3)
    points = torch.einsum("bnij,bndhwj->bndhwi", rotation, points)       # (B, N, D, fH, fW, 3)
    return points + ego_T_cam[..., :3, 3].to(dtype).view(batch, cams, 1, 1, 1, 3)
