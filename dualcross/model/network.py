"""The lift-splat network shared by the camera student, the LiDAR teacher and the baselines.

``LiftSplatNet.forward`` is LSS's four steps: geometry (frustum -> ego frame -> BEV cell of every
frustum point), camera features (encoder, then depth (x) context: the "lift"), voxel pooling (the
"splat") and the BEV decoder. Frames and layouts: see dualcross.geometry and dualcross.model.splat.

Depth source: "predicted" lifts with the softmax of the encoder's depth logits (student,
baselines); "lidar" lifts with ``batch.depth_gt``, the normalised LiDAR point-count distribution
(zero where a cell has no point), and the encoder has no depth head (the LiDAR teacher,
``CamEncode_DepthBin_GT``); "frozen" lifts with the softmax of a second, frozen camera encoder's
depth logits (a pretrained depth network's, loaded by dualcross.train.run), and the trained
encoder gives only the context. The discriminators live with the training method, not here.
"""
from __future__ import annotations

from dataclasses import dataclass
from typing import Literal

import torch
from torch import nn

from dualcross.config import GridConfig
from dualcross.data.batch import Batch
from dualcross.geometry import BevGrid
from dualcross.model.bev_decoder import BevDecoder
from dualcross.model.encoders import CameraEncoder
from dualcross.model.lift import frustum_to_ego, make_frustum
from dualcross.model.spec import ModelConfig
from dualcross.model.splat import PoolIndex, VoxelPooling


@dataclass
class NetOutput:
    """What the network returns; M = members (1 for heads="joint", K for "per_class").

    logits:        (B, K, X, Y) BEV logits, [ix, iy] = [ego x, ego y]
    bev_feature:   (B, M*F, ceil(X/2), ceil(Y/2)) decoder ``up1`` feature (F = 256 for ResNet-18):
                   the distillation target and the BEV-side discriminator (D1) input
    depth_logits:  (B, N, M*D, fH, fW) or None when the depth comes from LiDAR
    image_feature: (B*N, M*neck, fH, fW) stride-8 neck feature, the image-side discriminator (D2) input
    members:       M; a per_class network concatenates its members' outputs along the channel axis
    det:           the detection head's {"heatmap", "box"} maps when the network has one
                   (dualcross.detection.model.DetectionNet), else None
    """

    logits: torch.Tensor
    bev_feature: torch.Tensor
    depth_logits: torch.Tensor | None
    image_feature: torch.Tensor
    members: int = 1
    det: dict[str, torch.Tensor] | None = None

    def member_depth_logits(self) -> list[torch.Tensor]:
        """Each member's depth logits (B, N, D, fH, fW), for a per-member depth loss."""
        assert self.depth_logits is not None, "this network takes its depth from LiDAR"
        return list(self.depth_logits.chunk(self.members, dim=2))

    @staticmethod
    def concatenate(outputs: list["NetOutput"]) -> "NetOutput":
        if len(outputs) == 1:
            return outputs[0]
        depth = None if outputs[0].depth_logits is None else torch.cat([o.depth_logits for o in outputs], 2)
        return NetOutput(logits=torch.cat([o.logits for o in outputs], 1),
                         bev_feature=torch.cat([o.bev_feature for o in outputs], 1),
                         depth_logits=depth,
                         image_feature=torch.cat([o.image_feature for o in outputs], 1),
                         members=sum(o.members for o in outputs))


class GeometryCache:
    """The PoolIndex of the last calibration + augmentation seen (one entry).

    The key is the values of (intrinsics, ego_T_cam, post_rot, post_tran); a fixed rig without
    augmentation (validation, benchmarks) hits every call, augmented training always misses and
    pays one comparison of a few hundred numbers.
    """

    def __init__(self) -> None:
        self.key: tuple[torch.Tensor, ...] | None = None
        self.index: PoolIndex | None = None

    def lookup(self, key: tuple[torch.Tensor, ...]) -> PoolIndex | None:
        if self.key is None or any(a.shape != b.shape or a.device != b.device or not torch.equal(a, b)
                                   for a, b in zip(key, self.key)):
            return None
        if self.index.cell.is_inference() and not torch.is_inference_mode_enabled():
            return None  # made under inference_mode: autograd may not save it for backward
        return self.index

    def store(self, key: tuple[torch.Tensor, ...], index: PoolIndex) -> None:
        self.key = tuple(k.detach().clone() for k in key)
        self.index = index


class LiftSplatMember(nn.Module):
    """One camera encoder + BEV decoder; a per_class network holds K of them."""

    def __init__(self, cfg: ModelConfig, depth_bins: int, depth_source: Literal["predicted", "lidar", "frozen"],
                 in_channels: int, nz: int, num_classes: int) -> None:
        super().__init__()
        self.depth_source = depth_source
        self.encoder = CameraEncoder(cfg, in_channels, depth_bins if depth_source == "predicted" else 0)
        self.decoder = BevDecoder(cfg.context_channels * nz, num_classes, cfg.bev_decoder)
        self.depth_bins = depth_bins
        # "frozen": the depth network, never trained here (no gradient, BatchNorm in eval mode)
        self.depth_encoder = CameraEncoder(cfg, in_channels, depth_bins) if depth_source == "frozen" else None
        if self.depth_encoder is not None:
            self.depth_encoder.requires_grad_(False)
            self.depth_encoder.eval()

    def train(self, mode: bool = True) -> "LiftSplatMember":
        super().train(mode)
        if self.depth_encoder is not None:
            self.depth_encoder.eval()      # its BatchNorm statistics stay the depth network's
        return self

    def camera_features(self, batch: Batch) -> tuple[torch.Tensor, torch.Tensor | None, torch.Tensor]:
        """Lifted features (B, N, D, fH, fW, C), depth logits (B, N, D, fH, fW) or None, and the
        neck feature (B*N, neck, fH, fW)."""
        batch_size, cams = batch.images.shape[:2]
        images = batch.images                                                 # (B, N, 3, H, W)
        if self.encoder.in_channels == 6:
            assert batch.lidar_paint is not None, "the input-fusion network needs batch.lidar_paint"
            images = torch.cat([images, batch.lidar_paint], dim=2)            # (B, N, 6, H, W)
        depth_logits, context, neck = self.encoder(images.flatten(0, 1))      # (B*N, ., fH, fW)
        if self.depth_source == "frozen":
            with torch.no_grad():
                depth_logits, _, _ = self.depth_encoder(images.flatten(0, 1))
        if self.depth_source in ("predicted", "frozen"):
            depth = depth_logits.softmax(dim=1)                               # (B*N, D, fH, fW)
            depth_logits = depth_logits.unflatten(0, (batch_size, cams))      # (B, N, D, fH, fW)
        else:
            expected = (batch_size, cams, self.depth_bins, *context.shape[-2:])
            assert tuple(batch.depth_gt.shape) == expected, \
                f"depth_gt {tuple(batch.depth_gt.shape)}: expected (B, N, D, fH, fW) = {expected}"
            depth = batch.depth_gt.flatten(0, 1)                              # (B*N, D, fH, fW)
        # Outer product depth (x) context, built directly in the pooling layout.
        context = context.permute(0, 2, 3, 1).unsqueeze(1)                    # (B*N, 1, fH, fW, C)
        features = depth.unsqueeze(-1) * context                              # (B*N, D, fH, fW, C)
        return features.unflatten(0, (batch_size, cams)), depth_logits, neck  # (B, N, D, fH, fW, C)


class CameraBevNet(nn.Module):
    """What the single-network baselines (OFT, MonoLayout) share: one camera encoder, one BEV
    decoder, the discriminator input sizes and the input-size check. Subclasses set
    ``encoder``, ``decoder`` and ``final_dim``."""

    @property
    def bev_feature_channels(self) -> int:
        return self.decoder.feature_channels

    @property
    def image_feature_channels(self) -> int:
        return self.encoder.neck_channels

    def check_input(self, batch: Batch) -> None:
        assert tuple(batch.images.shape[-2:]) == self.final_dim, \
            f"images {tuple(batch.images.shape)} vs final_dim {self.final_dim}"


class LiftSplatNet(nn.Module):
    """Batch -> NetOutput. ``final_dim`` is the (H, W) of the augmented input images."""

    def __init__(self, cfg: ModelConfig, grid: GridConfig, final_dim: tuple[int, int], num_classes: int,
                 depth_source: Literal["predicted", "lidar", "frozen"], in_channels: int,
                 cache_geometry: bool = False) -> None:
        super().__init__()
        if grid.stride != CameraEncoder.stride:
            raise ValueError(f"grid.stride={grid.stride}: the camera encoder's fused features are at "
                             f"stride {CameraEncoder.stride} (DualCross's Up2 neck)")
        if depth_source not in ("predicted", "lidar", "frozen") or in_channels not in (3, 6):
            raise ValueError(f"depth_source {depth_source!r} / in_channels {in_channels}: expected "
                             f"'predicted', 'lidar' or 'frozen' / 3 or 6")
        bev_grid = BevGrid(tuple(grid.xbound), tuple(grid.ybound), tuple(grid.zbound))
        # Not persistent: the state dict stays loadable across input sizes (the official code's
        # frustum Parameter blocks that).
        self.register_buffer("frustum", make_frustum(final_dim, grid.stride, grid.dbound), persistent=False)
        depth_bins = self.frustum.shape[0]
        nz = bev_grid.shape[2]
        heads = [num_classes] if cfg.heads == "joint" else [1] * num_classes
        self.members = nn.ModuleList(
            LiftSplatMember(cfg, depth_bins, depth_source, in_channels, nz, k) for k in heads)
        self.pooling = VoxelPooling(bev_grid, cfg.pooling)
        self.geometry_cache = GeometryCache() if cache_geometry else None
        self.final_dim = tuple(final_dim)
        self.num_classes = num_classes

    def forward(self, batch: Batch) -> NetOutput:
        assert tuple(batch.images.shape[-2:]) == self.final_dim, \
            f"images {tuple(batch.images.shape)} vs final_dim {self.final_dim}"
        index = self.pool_index(batch)                              # 1. geometry
        outputs = []
        for member in self.members:
            features, depth_logits, image_feature = member.camera_features(batch)   # 2. lift
            bev = self.pooling(features, index)                     # 3. splat: (B, C*nz, X, Y)
            logits, bev_feature = member.decoder(bev)               # 4. BEV decoder
            outputs.append(NetOutput(logits, bev_feature, depth_logits, image_feature))
        return NetOutput.concatenate(outputs)

    @property
    def bev_feature_channels(self) -> int:
        """Channels of NetOutput.bev_feature (the D1 input), over all members."""
        return len(self.members) * self.members[0].decoder.feature_channels

    @property
    def image_feature_channels(self) -> int:
        """Channels of NetOutput.image_feature (the D2 input), over all members."""
        return len(self.members) * self.members[0].encoder.neck_channels

    def pool_index(self, batch: Batch) -> PoolIndex:
        """The BEV cell of every frustum point of the batch's cameras (cached if enabled)."""
        key = (batch.intrinsics, batch.ego_T_cam, batch.post_rot, batch.post_tran)
        index = self.geometry_cache.lookup(key) if self.geometry_cache is not None else None
        if index is None:
            # Positions in float32 whatever the autocast: bf16 has a 0.25 m resolution at 50 m.
            with torch.autocast(batch.intrinsics.device.type, enabled=False):
                points = frustum_to_ego(self.frustum, batch.intrinsics.float(), batch.ego_T_cam.float(),
                                        batch.post_rot.float(), batch.post_tran.float())
            index = self.pooling.indices(points)                    # over (B, N, D, fH, fW)
            if self.geometry_cache is not None:
                self.geometry_cache.store(key, index)
        return index


def count_parameters(module: nn.Module, trainable_only: bool = False) -> int:
    """Number of parameters (elements) of ``module``."""
    return sum(p.numel() for p in module.parameters() if p.requires_grad or not trainable_only)
