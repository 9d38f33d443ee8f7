"""OFT, the orthographic feature transform (Roddick et al. 2018), for every camera of the rig.

The image side is the students' camera encoder (its context channels at stride 8, no depth
head). A 3D voxel grid covers the BEV grid's cells (x, y) and ``OFT_HEIGHTS`` layers in z. Each
voxel's eight corners are projected into every camera (ego -> camera -> native pixel -> the
augmented image, the inverse of dualcross.model.lift.frustum_to_ego); the voxel's feature in a
camera is the mean of the image features over the bounding box of its projection, read from an
integral image in four lookups (OFT's trick: a box sum costs the same at any size). A voxel
takes the mean over the cameras whose image its box lies in, wholly in front of the camera;
voxels no camera sees are 0. The height axis is collapsed by a learned 1x1 convolution over
(channels x layers), OFT's "topdown" collapse, and the BEV decoder is the students' decoder, so
L_GT, L_T, D1 and D2 apply unchanged.

Feature coordinates: feature cell c covers augmented pixels [c s - 0.5, (c + 1) s - 0.5), the
convention of the frustum and the depth ground truth (dualcross.geometry.feature_cell_centres).
Box corners are rounded to whole cells with at least one cell per side, so a far voxel whose
box is smaller than a cell reads the cell it falls in.
"""
from __future__ import annotations

import torch
from torch import nn

from dualcross.config import GridConfig
from dualcross.data.batch import Batch
from dualcross.geometry import BevGrid
from dualcross.model.bev_decoder import BevDecoder
from dualcross.model.encoders import CameraEncoder
from dualcross.model.network import CameraBevNet, NetOutput
from dualcross.model.spec import ModelConfig

OFT_HEIGHTS = (-1.0, 3.0, 1.0)      # z from, to, step (m, ego frame): 4 layers over the road's objects
MIN_DEPTH = 0.1                     # m: a corner nearer than this (or behind) puts the voxel out of view


def voxel_corners(grid: BevGrid, heights: tuple[float, float, float] = OFT_HEIGHTS) -> torch.Tensor:
    """(X+1, Y+1, Z+1, 3) ego-frame lattice of the voxel corners."""
    nx, ny, _ = grid.shape
    nz = int(round((heights[1] - heights[0]) / heights[2]))
    xs = grid.xbound[0] + torch.arange(nx + 1, dtype=torch.float64) * grid.xbound[2]
    ys = grid.ybound[0] + torch.arange(ny + 1, dtype=torch.float64) * grid.ybound[2]
    zs = heights[0] + torch.arange(nz + 1, dtype=torch.float64) * heights[2]
    return torch.stack(torch.meshgrid(xs, ys, zs, indexing="ij"), dim=-1)


def project(points: torch.Tensor, intrinsics: torch.Tensor, ego_T_cam: torch.Tensor, post_rot: torch.Tensor,
            post_tran: torch.Tensor, stride: int) -> tuple[torch.Tensor, torch.Tensor]:
    """Ego points (P, 3) -> (feature coordinates (B, N, P, 2) as (col, row) in cell units, depth
    (B, N, P) in metres), through each camera and its augmentation."""
    cam_T_ego = torch.linalg.inv(ego_T_cam)                                    # (B, N, 4, 4)
    cam = torch.einsum("bnij,pj->bnpi", cam_T_ego[..., :3, :3], points) + cam_T_ego[..., None, :3, 3]
    pix = torch.einsum("bnij,bnpj->bnpi", intrinsics, cam)                     # (u d, v d, d)
    depth = pix[..., 2]
    uv = pix[..., :2] / depth.clamp(min=1e-6)[..., None]
    uvd = torch.cat([uv, depth[..., None]], dim=-1)
    aug = torch.einsum("bnij,bnpj->bnpi", post_rot, uvd) + post_tran[:, :, None, :]
    return (aug[..., :2] + 0.5) / stride, depth


def integral_image(features: torch.Tensor) -> torch.Tensor:
    """(M, C, H, W) -> (M, C, H + 1, W + 1), entry [i, j] = the sum over rows < i, cols < j."""
    ii = features.cumsum(dim=-1).cumsum(dim=-2)
    return nn.functional.pad(ii, (1, 0, 1, 0))


class OftNet(CameraBevNet):
    """Batch -> NetOutput, the interface of LiftSplatNet (no depth logits)."""

    def __init__(self, cfg: ModelConfig, grid: GridConfig, final_dim: tuple[int, int], num_classes: int,
                 heights: tuple[float, float, float] = OFT_HEIGHTS) -> None:
        super().__init__()
        if cfg.heads != "joint":
            raise ValueError("OFT is built with model.heads: joint (one network, K logits)")
        self.bev_grid = BevGrid(tuple(grid.xbound), tuple(grid.ybound), tuple(grid.zbound))
        self.stride = grid.stride
        self.final_dim = tuple(final_dim)
        self.encoder = CameraEncoder(cfg, 3, 0)
        self.register_buffer("corners", voxel_corners(self.bev_grid, heights).float(), persistent=False)
        nz = self.corners.shape[2] - 1
        self.collapse = nn.Sequential(nn.Conv2d(cfg.context_channels * nz, cfg.context_channels, 1, bias=False),
                                      nn.BatchNorm2d(cfg.context_channels), nn.ReLU(inplace=True))
        self.decoder = BevDecoder(cfg.context_channels, num_classes, cfg.bev_decoder)
        self.num_classes = num_classes

    def voxel_boxes(self, batch: Batch) -> tuple[torch.Tensor, torch.Tensor]:
        """(boxes (B, N, V, 4) long, seen (B, N, V) bool) of every voxel V = X Y Z in every camera."""
        nx, ny, nz1 = self.corners.shape[:3]
        with torch.autocast(batch.intrinsics.device.type, enabled=False):
            f, depth = project(self.corners.reshape(-1, 3).to(batch.intrinsics.device), batch.intrinsics.float(),
                               batch.ego_T_cam.float(), batch.post_rot.float(), batch.post_tran.float(), self.stride)
        b, n = f.shape[:2]
        f = f.reshape(b, n, nx, ny, nz1, 2)
        depth = depth.reshape(b, n, nx, ny, nz1)
        lo = hi = near = None
        for di in (0, 1):                 # the 8 corners of voxel (i, j, k): lattice (i + di, j + dj, k + dk)
            for dj in (0, 1):
                for dk in (0, 1):
                    corner = f[:, :, di:nx - 1 + di, dj:ny - 1 + dj, dk:nz1 - 1 + dk]
                    d = depth[:, :, di:nx - 1 + di, dj:ny - 1 + dj, dk:nz1 - 1 + dk]
                    lo = corner if lo is None else torch.minimum(lo, corner)
                    hi = corner if hi is None else torch.maximum(hi, corner)
                    near = d if near is None else torch.minimum(near, d)
        fh, fw = self.final_dim[0] // self.stride, self.final_dim[1] // self.stride
        size = torch.tensor([fw, fh], device=lo.device)
        in_front = near > MIN_DEPTH
        overlaps = (hi > 0).all(dim=-1) & (lo < size).all(dim=-1)
        start = torch.minimum(torch.floor(lo).clamp(min=0).long(), size - 1)
        end = torch.maximum(torch.ceil(hi).long().clamp(max=size), start + 1)
        boxes = torch.cat([start, end], dim=-1).reshape(b, n, -1, 4)                          # c0, r0, c1, r1
        return boxes, (in_front & overlaps).reshape(b, n, -1)

    def forward(self, batch: Batch) -> NetOutput:
        self.check_input(batch)
        _, context, neck = self.encoder(batch.images.flatten(0, 1))                # (B*N, C, fH, fW)
        bev = self.voxel_features(context, batch)                                  # (B, C*Z, X, Y)
        logits, bev_feature = self.decoder(self.collapse(bev))
        return NetOutput(logits, bev_feature, None, neck)

    def voxel_features(self, context: torch.Tensor, batch: Batch) -> torch.Tensor:
        """Image features (B*N, C, fH, fW) -> voxel features (B, C*Z, X, Y), channel-major in C*Z.
        Only the (camera, voxel) pairs where the camera sees the voxel are read (about a fifth)."""
        b, n = batch.images.shape[:2]
        boxes, seen = self.voxel_boxes(batch)
        nx, ny, nz1 = self.corners.shape[:3]
        v = (nx - 1) * (ny - 1) * (nz1 - 1)
        ii = integral_image(context.float())                                       # (B*N, C, fH+1, fW+1)
        w1 = ii.shape[-1]
        table = ii.flatten(2).transpose(1, 2)                                      # (B*N, (fH+1)(fW+1), C)
        cam, vox = seen.flatten(0, 1).nonzero(as_tuple=True)                       # the seen pairs
        c0, r0, c1, r1 = boxes.flatten(0, 1)[cam, vox].unbind(-1)

        def at(r, col):
            return table[cam, r * w1 + col]                                        # (P, C)
        total = at(r1, c1) - at(r0, c1) - at(r1, c0) + at(r0, c0)
        means = total / ((c1 - c0) * (r1 - r0)).clamp(min=1).to(total.dtype)[:, None]
        target = (cam // n) * v + vox                                              # (sample, voxel)
        summed = torch.zeros(b * v, means.shape[1], dtype=means.dtype, device=means.device).index_add_(0, target, means)
        count = torch.bincount(target, minlength=b * v).clamp(min=1).to(means.dtype)
        voxels = (summed / count[:, None]).reshape(b, nx - 1, ny - 1, nz1 - 1, -1)  # (B, X, Y, Z, C)
        return voxels.permute(0, 4, 3, 1, 2).flatten(1, 2).to(context.dtype)      # (B, C*Z, X, Y)
