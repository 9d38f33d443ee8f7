"""Camera encoder: a torchvision trunk, a stride-8 fusion neck and a 1x1 depth/context head.

As DualCross's ``CamEncode`` with ``up_scale=4`` (docs/official-code.md §4): the trunk's stride-8, 16
and 32 features (EfficientNet-B0 reduction_3/4/5: 40/112/320 channels) are upsampled to stride 8,
concatenated and fused by two [3x3 conv, BN, ReLU] to ``neck_channels``; a 1x1 conv gives D depth
logits and C context channels per stride-8 cell. The LiDAR teacher (``CamEncode_DepthBin_GT``)
takes its depth from LiDAR, so its head has only the C context channels (``depth_bins=0``).

Trunks are built with ``weights=None``; ImageNet weights come from a local torchvision-format
state-dict file (``ModelConfig.encoder_weights``), never from the network.
"""
from __future__ import annotations

from pathlib import Path
from typing import Callable

import torch
import torch.nn.functional as F
import torchvision
from torch import nn

from dualcross.model.bev_decoder import resnet_stage
from dualcross.model.spec import ModelConfig


def load_weights_file(module: nn.Module, path: str, what: str) -> None:
    """Load a state dict saved with ``torch.save(module.state_dict(), path)`` into ``module``
    (strict); '' or 'random' leaves the random init ('random' says so on purpose, which the
    paper profile requires when it trains without ImageNet weights). Errors name the file and
    what it was meant for."""
    if not path or path == "random":
        return
    if not Path(path).is_file():
        raise FileNotFoundError(f"{what} weights file {path!r} does not exist "
                                f"(set model.encoder_weights to a local state-dict file, or 'random' for random init)")
    try:
        state = torch.load(path, map_location="cpu", weights_only=True)
    except Exception as err:  # pickle, zip and torch errors alike: report the file
        raise ValueError(f"{what} weights file {path!r} is not a readable torch state dict: {err}") from err
    if not isinstance(state, dict):
        raise ValueError(f"{what} weights file {path!r} holds a {type(state).__name__}, not a state dict")
    try:
        module.load_state_dict(state, strict=True)
    except RuntimeError as err:
        raise ValueError(f"{what} weights file {path!r} does not match the {what} architecture: {err}") from err


class SmallTrunk(nn.Module):
    """A CPU-profile trunk: a 3x3 stride-2 stem and one ResNet BasicBlock per stride-2 stage,
    widths 32/32/64/128/256 at strides 2/4/8/16/32 (1.2 M parameters), initialised as the BEV
    decoder's ResNet stages.

    Measured on 2 CPU threads at 64x176, batch 24, forward+backward+Adam: 3.2 ms/image against
    25.5 for EfficientNet-B0 (3.6 M; depthwise backward is slow on CPU), 14.2 for ResNet-18
    (11.2 M) and 3.4 for MobileNetV3-small (0.9 M). Plain dense convs are what CPUs run well.
    """

    def __init__(self) -> None:
        super().__init__()
        self.stem = nn.Sequential(nn.Conv2d(3, 32, 3, 2, 1, bias=False), nn.BatchNorm2d(32),
                                  nn.ReLU(inplace=True), resnet_stage(32, 32, 1, 2))
        self.stage8 = resnet_stage(32, 64, 1, 2)
        self.stage16 = resnet_stage(64, 128, 1, 2)
        self.stage32 = resnet_stage(128, 256, 1, 2)

    def forward(self, images: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
        r8 = self.stage8(self.stem(images))
        r16 = self.stage16(r8)
        return r8, r16, self.stage32(r16)


def _efficientnet_b0(weights: str, stochastic_depth: float) -> tuple[list[nn.Module], tuple[int, ...]]:
    net = torchvision.models.efficientnet_b0(weights=None, stochastic_depth_prob=stochastic_depth)
    load_weights_file(net, weights, "efficientnet_b0")
    blocks = net.features  # 0 stem, 1-7 MBConv stages, 8 the 1280-channel head (unused, as LSS)
    return [blocks[:4], blocks[4:6], blocks[6:8]], (40, 112, 320)


def _resnet50(weights: str, stochastic_depth: float) -> tuple[list[nn.Module], tuple[int, ...]]:
    net = torchvision.models.resnet50(weights=None)
    load_weights_file(net, weights, "resnet50")
    stem = nn.Sequential(net.conv1, net.bn1, net.relu, net.maxpool, net.layer1, net.layer2)
    return [stem, net.layer3, net.layer4], (512, 1024, 2048)


def _small(weights: str, stochastic_depth: float) -> tuple[list[nn.Module], tuple[int, ...]]:
    net = SmallTrunk()
    load_weights_file(net, weights, "small")
    return [nn.Sequential(net.stem, net.stage8), net.stage16, net.stage32], (64, 128, 256)


TRUNKS: dict[str, Callable[[str, float], tuple[list[nn.Module], tuple[int, ...]]]] = {
    "efficientnet_b0": _efficientnet_b0,
    "resnet50": _resnet50,
    "small": _small,
}
"""name -> builder(weights path, stochastic depth) giving the stride-8/16/32 stages and their widths."""


def _widen_first_conv(module: nn.Module, in_channels: int) -> None:
    """Give the first conv ``in_channels`` inputs: RGB filters kept, the extra (LiDAR-paint)
    filters zero, so pretrained weights behave as before until the painted channels are learnt."""
    for name, child in module.named_modules():
        if isinstance(child, nn.Conv2d):
            break
    if child.in_channels == in_channels:
        return
    wide = nn.Conv2d(in_channels, child.out_channels, child.kernel_size, child.stride, child.padding,
                     bias=child.bias is not None)
    with torch.no_grad():
        wide.weight.zero_()
        wide.weight[:, :child.in_channels] = child.weight
        if child.bias is not None:
            wide.bias.copy_(child.bias)
    parent = module.get_submodule(name.rpartition(".")[0]) if "." in name else module
    setattr(parent, name.rpartition(".")[2], wide)


class StrideEightFusion(nn.Module):
    """DualCross's ``Up2``: upsample the stride-32 feature x4 and the stride-16 one x2 (bilinear,
    align_corners as the official code), concatenate with the stride-8 one, two [3x3, BN, ReLU]."""

    def __init__(self, in_channels: tuple[int, ...], out_channels: int) -> None:
        super().__init__()
        self.conv = nn.Sequential(
            nn.Conv2d(sum(in_channels), out_channels, 3, padding=1, bias=False),
            nn.BatchNorm2d(out_channels), nn.ReLU(inplace=True),
            nn.Conv2d(out_channels, out_channels, 3, padding=1, bias=False),
            nn.BatchNorm2d(out_channels), nn.ReLU(inplace=True))

    def forward(self, r8: torch.Tensor, r16: torch.Tensor, r32: torch.Tensor) -> torch.Tensor:
        # Resize to r8's size rather than by x2/x4: a width such as 176 is not a multiple of 32.
        size = r8.shape[-2:]
        r16 = F.interpolate(r16, size=size, mode="bilinear", align_corners=True)
        r32 = F.interpolate(r32, size=size, mode="bilinear", align_corners=True)
        return self.conv(torch.cat([r8, r16, r32], dim=1))


class CameraEncoder(nn.Module):
    """Images (B*N, in_channels, H, W) -> depth logits (B*N, D, H/8, W/8) or None,
    context (B*N, C, H/8, W/8) and the neck feature (B*N, neck_channels, H/8, W/8).

    ``in_channels`` is 3, or 6 for the input-fusion teacher (RGB + painted LiDAR x, y, z).
    ``depth_bins`` is D, or 0 for a network whose depth comes from LiDAR (no depth head).
    """

    stride = 8

    def __init__(self, cfg: ModelConfig, in_channels: int, depth_bins: int) -> None:
        super().__init__()
        stages, widths = TRUNKS[cfg.encoder](cfg.encoder_weights, cfg.stochastic_depth)
        _widen_first_conv(stages[0], in_channels)
        self.stage8, self.stage16, self.stage32 = stages
        self.fusion = StrideEightFusion(widths, cfg.neck_channels)
        self.head = nn.Conv2d(cfg.neck_channels, depth_bins + cfg.context_channels, 1)
        self.in_channels = in_channels
        self.neck_channels = cfg.neck_channels
        self.depth_bins = depth_bins

    def forward(self, images: torch.Tensor) -> tuple[torch.Tensor | None, torch.Tensor, torch.Tensor]:
        assert images.dim() == 4 and images.shape[1] == self.in_channels, \
            f"images {tuple(images.shape)}: expected (B*N, {self.in_channels}, H, W)"
        assert images.shape[-2] % self.stride == 0 and images.shape[-1] % self.stride == 0, \
            f"image size {tuple(images.shape[-2:])} is not a multiple of {self.stride}"
        r8 = self.stage8(images)                                              # (B*N, c8, H/8, W/8)
        r16 = self.stage16(r8)
        r32 = self.stage32(r16)
        neck = self.fusion(r8, r16, r32)                                      # (B*N, neck, H/8, W/8)
        head = self.head(neck)                                                # (B*N, D + C, H/8, W/8)
        depth_logits = head[:, :self.depth_bins] if self.depth_bins else None
        return depth_logits, head[:, self.depth_bins:], neck
