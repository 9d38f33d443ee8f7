"""The network's hyperparameters (the ``model`` section of params.yaml).

The paper's values (Sec. 4 Implementation Details, official ``src/models.py``): EfficientNet-B0 trunk
(ImageNet weights), neck 512 channels at stride 8, C = 64 context channels, ResNet-18 BEV decoder,
sum pooling (the released code; the paper's text says mean), one binary model per class. The
discriminator width is the official ``Naive_Discriminator``'s 64.
"""
from __future__ import annotations

from dataclasses import dataclass
from typing import Literal


@dataclass(frozen=True)
class ModelConfig:
    """Architecture of the camera student / LiDAR teacher (they share it) and its discriminators.

    encoder:            camera trunk; "efficientnet_b0" (the paper), "resnet50" (the paper's
                        detection table), "small" (a CPU-profile trunk, see encoders.SmallTrunk)
    encoder_weights:    path of a local torchvision-format state dict for the trunk ('' or
                        'random' = random init; the paper profile asks for 'random' explicitly);
                        nothing is ever downloaded
    stochastic_depth:   EfficientNet drop-connect probability in training (the official code
                        inherits 0.2 from efficientnet_pytorch); 0 keeps forward deterministic
    neck_channels:      width of the stride-8 fused feature, the image-side discriminator's input
    context_channels:   C, the per-pixel feature that is lifted along the depth bins
    bev_decoder:        "resnet18" (LSS/DualCross) or "lean" (half width, one block per stage, narrow upsampling path)
    pooling:            how frustum points falling in one BEV cell are combined
    heads:              "joint": one network with K logits; "per_class": K independent
                        single-class networks (what the official code trains), outputs concatenated
    discriminator_hidden: hidden width of the domain discriminators (owned by the training method)
    """

    encoder: Literal["efficientnet_b0", "resnet50", "small"]
    encoder_weights: str
    stochastic_depth: float
    neck_channels: int
    context_channels: int
    bev_decoder: Literal["resnet18", "lean"]
    pooling: Literal["mean", "sum"]
    heads: Literal["joint", "per_class"]
    discriminator_hidden: int

    def validate(self, key: str) -> list[str]:
        problems = []
        for name in ("neck_channels", "context_channels", "discriminator_hidden"):
            if getattr(self, name) <= 0:
                problems.append(f"{key}.{name}: must be > 0, got {getattr(self, name)}")
        if not 0.0 <= self.stochastic_depth < 1.0:
            problems.append(f"{key}.stochastic_depth: expected a probability in [0, 1), "
                            f"got {self.stochastic_depth}")
        if self.stochastic_depth > 0 and self.encoder != "efficientnet_b0":
            problems.append(f"{key}.stochastic_depth: only the efficientnet_b0 trunk has stochastic "
                            f"depth; set it to 0 for encoder {self.encoder!r}")
        return problems

