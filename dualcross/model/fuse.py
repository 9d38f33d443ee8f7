"""Inference-time fusion of BatchNorm into the convolution before it.

In eval mode a BatchNorm is an affine map with fixed (running) statistics, so it folds into the
preceding convolution's weights and bias (``torch.nn.utils.fusion.fuse_conv_bn_eval``): the same
outputs up to float rounding, one op less per layer. Evaluation uses it (about 10 % of the
default model's inference time was BatchNorm); training never does.

Pairs found: consecutive ``Conv2d``, ``BatchNorm2d`` children of an ``nn.Sequential`` (our
stems, necks, decoder heads, torchvision's ``Conv2dNormActivation``), and ``convK`` / ``bnK``
attribute pairs (torchvision's ResNet blocks), including a block's ``downsample`` Sequential.
"""
from __future__ import annotations

import copy

from torch import nn
from torch.nn.utils.fusion import fuse_conv_bn_eval


def _fusable(conv: nn.Module, bn: nn.Module) -> bool:
    return (isinstance(conv, nn.Conv2d) and isinstance(bn, nn.BatchNorm2d) and bn.track_running_stats
            and conv.out_channels == bn.num_features)


def fuse_batchnorm(module: nn.Module) -> nn.Module:
    """A copy of ``module`` (put in eval mode) with every Conv2d -> BatchNorm2d pair fused."""
    fused = copy.deepcopy(module).eval()
    for parent in list(fused.modules()):
        if isinstance(parent, nn.Sequential):
            names = list(parent._modules)
            for a, b in zip(names, names[1:]):
                conv, bn = parent._modules[a], parent._modules[b]
                if _fusable(conv, bn):
                    parent._modules[a] = fuse_conv_bn_eval(conv, bn)
                    parent._modules[b] = nn.Identity()
        for k in range(1, 4):
            conv, bn = getattr(parent, f"conv{k}", None), getattr(parent, f"bn{k}", None)
            if conv is not None and bn is not None and _fusable(conv, bn):
                setattr(parent, f"conv{k}", fuse_conv_bn_eval(conv, bn))
                setattr(parent, f"bn{k}", nn.Identity())
    return fused


def count_batchnorms(module: nn.Module) -> int:
    return sum(isinstance(m, nn.BatchNorm2d) for m in module.modules())
