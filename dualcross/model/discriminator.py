"""Adversarial domain alignment: gradient reversal (Ganin & Lempitsky 2015) and the domain
discriminator. Domain labels: source 0, target 1 (the discriminator's logit is for "target")."""
from __future__ import annotations

import torch
from torch import nn


class _ReverseGradient(torch.autograd.Function):
    """Identity forward; the gradient times -coefficient backward."""

    @staticmethod
    def forward(ctx, x: torch.Tensor, coefficient: float) -> torch.Tensor:
        ctx.coefficient = coefficient
        return x.view_as(x)

    @staticmethod
    def backward(ctx, grad: torch.Tensor):
        return grad * -ctx.coefficient, None


class GradientReversal(nn.Module):
    """Gradient reversal layer. ``coefficient`` (lambda) is a plain attribute so that a schedule,
    a pure function of the step, can set it before each step; the official code keeps it at 1."""

    def __init__(self, coefficient: float = 1.0):
        super().__init__()
        self.coefficient = float(coefficient)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return _ReverseGradient.apply(x, self.coefficient)

    def extra_repr(self) -> str:
        return f"coefficient={self.coefficient}"


class DomainDiscriminator(nn.Module):
    """(B, C, H, W) feature map -> (B,) domain logits (positive: target).

    Global average pooling followed by two fully connected layers, as the paper's implementation
    details describe. The official code instead applies 1x1 convs (C -> 64, BN, ReLU, 64 -> 1) at
    every position and averages the logits; we follow the paper.
    """

    def __init__(self, in_channels: int, hidden: int):
        super().__init__()
        self.in_channels = in_channels
        self.pool = nn.AdaptiveAvgPool2d(1)
        self.head = nn.Sequential(nn.Linear(in_channels, hidden), nn.ReLU(inplace=True),
                                  nn.Linear(hidden, 1))

    def forward(self, features: torch.Tensor) -> torch.Tensor:
        assert features.dim() == 4 and features.shape[1] == self.in_channels, \
            f"expected (B, {self.in_channels}, H, W), got {tuple(features.shape)}"
        pooled = self.pool(features).flatten(1)                                      # (B, C)
        return self.head(pooled).squeeze(1)                                          # (B,)
