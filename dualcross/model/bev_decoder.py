"""BEV decoder: ResNet-18 layers 1-3 on the pooled BEV features, upsampled back to the grid.

LSS's ``BevEncode`` plus DualCross's extra output (docs/official-code.md §4): conv1 7x7 stride 2 with
bn1 and ReLU (no max-pool), layer1 (X/2), layer2 (X/4), layer3 (X/8); ``up1`` upsamples layer3 to
layer1's size, concatenates and fuses to 256 channels: that X/2 feature is both the teacher
distillation target (L_T) and the BEV-side discriminator (D1) input. ``up2`` upsamples it to the
grid, 3x3 conv to 128, BN, ReLU, and a 1x1 conv to the K logits.

The "lean" variant (CPU profiles) keeps the topology at half the width with one block per stage,
and a narrow upsampling path (64-channel feature, 32-channel head conv): at a 100x100 grid the
full-resolution head conv and ``up1`` are ~85% of the decoder's multiply-adds, so narrowing them
makes the decoder ~2.5x cheaper (measured: benchmarks/bench_model.py).
The decoder is never pretrained (the official code builds ``resnet18(pretrained=False)``).
"""
from __future__ import annotations

from dataclasses import dataclass

import torch
import torch.nn.functional as F
from torch import nn
from torchvision.models.resnet import BasicBlock


@dataclass(frozen=True)
class DecoderShape:
    width: int      # layer1 width; layer2/layer3 have 2x/4x
    blocks: int     # BasicBlocks per stage (ResNet-18: 2)
    feature: int    # up1's output: the X/2 distillation / D1 feature (ResNet-18: 256)
    head: int       # up2's 3x3 conv before the 1x1 logits (ResNet-18: 128)


BEV_DECODERS: dict[str, DecoderShape] = {
    "resnet18": DecoderShape(width=64, blocks=2, feature=256, head=128),
    "lean": DecoderShape(width=32, blocks=1, feature=64, head=32),
}


def resnet_stage(in_channels: int, out_channels: int, blocks: int, stride: int) -> nn.Sequential:
    """ResNet ``_make_layer`` for BasicBlocks, with torchvision's init and ``zero_init_residual``
    (as LSS's ``resnet18(zero_init_residual=True)``): each block starts as the identity."""
    shortcut = None
    if stride != 1 or in_channels != out_channels:
        shortcut = nn.Sequential(nn.Conv2d(in_channels, out_channels, 1, stride, bias=False),
                                 nn.BatchNorm2d(out_channels))
    layers = [BasicBlock(in_channels, out_channels, stride, shortcut)]
    layers += [BasicBlock(out_channels, out_channels) for _ in range(blocks - 1)]
    stage = nn.Sequential(*layers)
    for module in stage.modules():
        if isinstance(module, nn.Conv2d):
            nn.init.kaiming_normal_(module.weight, mode="fan_out", nonlinearity="relu")
        elif isinstance(module, nn.BatchNorm2d):
            nn.init.ones_(module.weight)
            nn.init.zeros_(module.bias)
    for block in layers:
        nn.init.zeros_(block.bn2.weight)
    return stage


def _conv_bn_relu(in_channels: int, out_channels: int) -> list[nn.Module]:
    return [nn.Conv2d(in_channels, out_channels, 3, padding=1, bias=False),
            nn.BatchNorm2d(out_channels), nn.ReLU(inplace=True)]


class BevDecoder(nn.Module):
    """Pooled BEV features (B, in_channels, X, Y) -> logits (B, K, X, Y) and the distillation /
    D1 feature (B, feature_channels, ceil(X/2), ceil(Y/2)); feature_channels is 256 for ResNet-18."""

    def __init__(self, in_channels: int, num_classes: int, variant: str) -> None:
        super().__init__()
        if variant not in BEV_DECODERS:
            raise ValueError(f"unknown BEV decoder {variant!r}; known: {sorted(BEV_DECODERS)}")
        shape = BEV_DECODERS[variant]
        width, blocks = shape.width, shape.blocks
        self.stem = nn.Sequential(nn.Conv2d(in_channels, width, 7, 2, 3, bias=False),
                                  nn.BatchNorm2d(width), nn.ReLU(inplace=True))
        self.layer1 = resnet_stage(width, width, blocks, 1)
        self.layer2 = resnet_stage(width, 2 * width, blocks, 2)
        self.layer3 = resnet_stage(2 * width, 4 * width, blocks, 2)
        self.up1 = nn.Sequential(*_conv_bn_relu(5 * width, shape.feature),
                                 *_conv_bn_relu(shape.feature, shape.feature))
        self.up2 = nn.Sequential(*_conv_bn_relu(shape.feature, shape.head),
                                 nn.Conv2d(shape.head, num_classes, 1))
        self.in_channels = in_channels
        self.feature_channels = shape.feature

    def forward(self, bev: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        assert bev.dim() == 4 and bev.shape[1] == self.in_channels, \
            f"bev {tuple(bev.shape)}: expected (B, {self.in_channels}, X, Y)"
        x1 = self.layer1(self.stem(bev))                                      # (B, w, X/2, Y/2)
        x3 = self.layer3(self.layer2(x1))                                     # (B, 4w, X/8, Y/8)
        # Upsample to x1's size, not by x4: X/8 is rounded up when X is not a multiple of 8.
        x3 = F.interpolate(x3, size=x1.shape[-2:], mode="bilinear", align_corners=True)
        feature = self.up1(torch.cat([x1, x3], dim=1))                        # (B, F, X/2, Y/2)
        up = F.interpolate(feature, size=bev.shape[-2:], mode="bilinear", align_corners=True)
        return self.up2(up), feature                                          # (B, K, X, Y)
