"""MonoLayout (Mani et al. 2020) for every camera of the rig, as LSS evaluated its monocular baselines.

Per camera, with weights shared across cameras: the students' camera encoder (neck feature at
stride 8), then a layout decoder that turns the perspective feature into a top-down layout of the
camera's own ground plane, ``LAYOUT_CELLS`` x ``LAYOUT_CELLS`` cells covering ``range`` metres
ahead and ``range`` metres across, centred on the optical axis. The decoder knows no geometry: the
view change is learned (MonoLayout's point), by pooling the feature map to a small grid and
upsampling it with convolutions into the layout.

Each camera's layout is then put into the ego BEV grid with the camera's extrinsics, the step LSS
took for its monocular baselines: an ego cell's centre is rotated and translated into the
camera's ground frame (forward along the optical axis projected on the ground, lateral to its
left) and the layout is sampled there (bilinear); a cell outside the layout or outside the
camera's horizontal field of view (from its intrinsics and the crop) takes nothing from it, and a
cell takes the mean of the cameras that cover it. The students' BEV decoder gives the logits and
the BEV feature, so L_GT, L_T and D1 / D2 apply unchanged. MonoLayout's adversarial layout prior is
the loss term ``L_adv`` of the method (dualcross.train.objective.layout_term): a discriminator on
BEV layouts, ground truth against the predicted probabilities behind the gradient reversal.
"""
from __future__ import annotations

import torch
import torch.nn.functional as F
from torch import nn

from dualcross.config import GridConfig
from dualcross.data.batch import Batch
from dualcross.model.bev_decoder import BevDecoder
from dualcross.model.encoders import CameraEncoder
from dualcross.model.network import CameraBevNet, NetOutput
from dualcross.model.spec import ModelConfig

LAYOUT_CELLS = 32


class LayoutDecoder(nn.Module):
    """(B*N, neck, fH, fW) perspective feature -> (B*N, C, L, L) top-down layout (rows: forward
    distance from the camera, near first; columns: lateral, from the camera's left to its right)."""

    def __init__(self, in_channels: int, channels: int, cells: int = LAYOUT_CELLS) -> None:
        super().__init__()
        self.start = cells // 8
        self.squeeze = nn.Sequential(nn.Conv2d(in_channels, channels, 1, bias=False), nn.BatchNorm2d(channels),
                                     nn.ReLU(inplace=True))

        def up() -> nn.Sequential:
            return nn.Sequential(nn.Upsample(scale_factor=2, mode="nearest"),
                                 nn.Conv2d(channels, channels, 3, padding=1, bias=False), nn.BatchNorm2d(channels),
                                 nn.ReLU(inplace=True))
        self.up = nn.Sequential(up(), up(), up())
        # the learned view change: every layout cell sees the whole pooled image grid
        self.view = nn.Linear(self.start * self.start, self.start * self.start)

    def forward(self, feature: torch.Tensor) -> torch.Tensor:
        x = F.adaptive_avg_pool2d(self.squeeze(feature), self.start)               # (M, C, s, s)
        x = self.view(x.flatten(2)).unflatten(2, (self.start, self.start))
        return self.up(x)                                                           # (M, C, L, L)


class MonoLayoutNet(CameraBevNet):
    """Batch -> NetOutput, the interface of LiftSplatNet (no depth logits)."""

    def __init__(self, cfg: ModelConfig, grid: GridConfig, final_dim: tuple[int, int], num_classes: int) -> None:
        super().__init__()
        if cfg.heads != "joint":
            raise ValueError("MonoLayout is built with model.heads: joint (one network, K logits)")
        self.final_dim = tuple(final_dim)
        self.range = float(max(abs(b) for b in (*grid.xbound[:2], *grid.ybound[:2])))
        self.encoder = CameraEncoder(cfg, 3, 0)
        self.layout = LayoutDecoder(cfg.neck_channels, cfg.context_channels)
        self.decoder = BevDecoder(cfg.context_channels, num_classes, cfg.bev_decoder)
        nx = int(round((grid.xbound[1] - grid.xbound[0]) / grid.xbound[2]))
        ny = int(round((grid.ybound[1] - grid.ybound[0]) / grid.ybound[2]))
        xs = grid.xbound[0] + (torch.arange(nx, dtype=torch.float32) + 0.5) * grid.xbound[2]
        ys = grid.ybound[0] + (torch.arange(ny, dtype=torch.float32) + 0.5) * grid.ybound[2]
        self.register_buffer("cells", torch.stack(torch.meshgrid(xs, ys, indexing="ij"), -1), persistent=False)
        self.num_classes = num_classes

    def sampling_grid(self, batch: Batch) -> tuple[torch.Tensor, torch.Tensor]:
        """(grid (B*N, X, Y, 2) for grid_sample into each camera's layout, covered (B, N, X, Y) bool)."""
        ego_T_cam = batch.ego_T_cam.float()
        b, n = ego_T_cam.shape[:2]
        axis = ego_T_cam[..., :3, 2]                                  # optical axis (camera z) in ego
        yaw = torch.atan2(axis[..., 1], axis[..., 0])                 # (B, N)
        d = self.cells[None, None] - ego_T_cam[..., None, None, :2, 3]  # (B, N, X, Y, 2)
        c, s = torch.cos(yaw)[..., None, None], torch.sin(yaw)[..., None, None]
        forward = c * d[..., 0] + s * d[..., 1]
        left = -s * d[..., 0] + c * d[..., 1]
        # horizontal field of view of the (cropped, resized) image: native columns at its two edges
        k = batch.intrinsics.float()
        fx, cx = k[..., 0, 0], k[..., 0, 2]
        scale, shift = batch.post_rot.float()[..., 0, 0], batch.post_tran.float()[..., 0]
        u0, u1 = (0.0 - 0.5 - shift) / scale, (self.final_dim[1] - 0.5 - shift) / scale
        # camera x points right: tan(angle to the right) = (u - cx) / fx
        right = -left / forward.clamp(min=1e-3)
        lo, hi = ((u0 - cx) / fx)[..., None, None], ((u1 - cx) / fx)[..., None, None]
        covered = (forward > 0) & (forward < self.range) & (left.abs() < self.range / 2) & (right >= lo) & (right <= hi)
        gx = (-left) / (self.range / 2)                               # columns: camera's left (-1) to right (+1)
        gy = 2 * forward / self.range - 1                             # rows: near (-1) to far (+1)
        return torch.stack([gx, gy], -1).flatten(0, 1), covered

    def forward(self, batch: Batch) -> NetOutput:
        self.check_input(batch)
        b, n = batch.images.shape[:2]
        _, _, neck = self.encoder(batch.images.flatten(0, 1))
        layouts = self.layout(neck)                                                 # (B*N, C, L, L)
        bev = self.compose(layouts, batch)
        logits, bev_feature = self.decoder(bev)
        return NetOutput(logits, bev_feature, None, neck)

    def compose(self, layouts: torch.Tensor, batch: Batch) -> torch.Tensor:
        """Per-camera layouts (B*N, C, L, L) -> the ego BEV feature (B, C, X, Y), mean over the
        cameras that cover each cell."""
        b, n = batch.images.shape[:2]
        with torch.autocast(batch.intrinsics.device.type, enabled=False):
            grid, covered = self.sampling_grid(batch)
        sampled = F.grid_sample(layouts.float(), grid, mode="bilinear", padding_mode="zeros", align_corners=False)
        weight = covered.flatten(0, 1)[:, None].to(sampled.dtype)                   # (B*N, 1, X, Y)
        summed = (sampled * weight).unflatten(0, (b, n)).sum(1)
        count = weight.unflatten(0, (b, n)).sum(1).clamp(min=1)
        return (summed / count).to(layouts.dtype)


class LayoutDiscriminator(nn.Module):
    """MonoLayout's adversarial layout prior: a patch discriminator on BEV layouts (K class
    probabilities); one logit per patch."""

    def __init__(self, num_classes: int, hidden: int) -> None:
        super().__init__()
        self.net = nn.Sequential(
            nn.Conv2d(num_classes, hidden, 4, 2, 1), nn.LeakyReLU(0.2, inplace=True),
            nn.Conv2d(hidden, hidden, 4, 2, 1), nn.LeakyReLU(0.2, inplace=True),
            nn.Conv2d(hidden, 1, 3, 1, 1))

    def forward(self, layout: torch.Tensor) -> torch.Tensor:
        return self.net(layout)
