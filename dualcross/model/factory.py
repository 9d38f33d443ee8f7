"""Which network a method trains: a named role -> (depth source, input channels).

* student:       camera-only; lifts with its predicted depth (also every camera-only baseline:
                 LSS, vanilla DA, Depth-Supv DA differ only in their loss weights)
* lidar_teacher: the LiDAR-Teacher; camera features lifted with the LiDAR depth distribution
* input_fusion:  the Input-fusion Teacher baseline; LiDAR (x, y, z) painted into the pixels as
                 three extra input channels, predicted depth (PointPainting-like, paper Sec. 4)
* frozen_depth:  the separate-tasks table's segmentation network: lifts with the depth of a
                 pretrained depth network (method depth_net), frozen; its own encoder gives
                 the context features only
* oft:           the OFT baseline: no depth at all, image features averaged into a voxel grid
                 (dualcross.model.oft)
* monolayout:    the MonoLayout baseline: a learned per-camera top-down layout, put into the ego
                 grid with the extrinsics (dualcross.model.monolayout)
"""
from __future__ import annotations

from dataclasses import dataclass
from typing import Literal

from dualcross.config import GridConfig
from dualcross.model.network import LiftSplatNet
from dualcross.model.spec import ModelConfig


@dataclass(frozen=True)
class Role:
    depth_source: Literal["predicted", "lidar", "frozen"]
    in_channels: int


ROLES: dict[str, Role] = {
    "student": Role(depth_source="predicted", in_channels=3),
    "lidar_teacher": Role(depth_source="lidar", in_channels=3),
    "input_fusion": Role(depth_source="predicted", in_channels=6),
    "frozen_depth": Role(depth_source="frozen", in_channels=3),
}


def build_network(cfg: ModelConfig, grid: GridConfig, final_dim: tuple[int, int], num_classes: int,
                  role: str, cache_geometry: bool = False) -> LiftSplatNet:
    """The LiftSplatNet of a role (OftNet for ``oft``); ``cache_geometry`` keeps the pooling index
    of the last calibration (useful when the rig and augmentation are fixed, e.g. evaluation)."""
    if role == "oft":
        from dualcross.model.oft import OftNet
        return OftNet(cfg, grid, final_dim, num_classes)
    if role == "monolayout":
        from dualcross.model.monolayout import MonoLayoutNet
        return MonoLayoutNet(cfg, grid, final_dim, num_classes)
    if role not in ROLES:
        raise ValueError(f"unknown network role {role!r}; known roles: {sorted(ROLES)}")
    spec = ROLES[role]
    return LiftSplatNet(cfg, grid, final_dim, num_classes, depth_source=spec.depth_source,
                        in_channels=spec.in_channels, cache_geometry=cache_geometry)
