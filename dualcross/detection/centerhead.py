"""A centre-heatmap detection head on the BEV feature (CenterPoint's choice for BEV detectors).

Per BEV cell the head predicts a heatmap logit per class and, at object centres, the box:

===========  ==========  ==================================================================
output       channels    meaning
===========  ==========  ==================================================================
heatmap      K           class-wise centre heat (sigmoid); a Gaussian around each centre
offset       2           sub-cell centre (x, y) in cells, from the cell's lower corner
height       1           centre z, m (ego frame)
size         3           log(width, length, height), m (nuScenes order)
rotation     2           sin(yaw), cos(yaw)
velocity     2           vx, vy, m/s (ego frame)
===========  ==========  ==================================================================

Targets (:func:`encode`): a box's centre cell is ``floor((x - x0) / dx)`` on the grid's (X, Y)
axes, the axes of the segmentation labels (``BevGrid.cell_of``); its heat is a Gaussian of
CenterNet's radius (the corner radius at IoU 0.1, at least ``min_radius`` cells, CenterPoint's
defaults), the max where two overlap. Losses (:func:`loss`): CenterNet's penalty-reduced focal
loss on the heatmap (alpha 2, beta 4) and L1 on the box channels at the centre cells, both
normalised by the number of objects. Decoding (:func:`decode`) is NMS-free peak picking: a cell
is a detection when its heat is the maximum of its 3 x 3 neighbourhood, top ``max_boxes`` by
score; boxes come back in the ego frame.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import torch
import torch.nn.functional as F
from torch import nn

from dualcross.geometry import BevGrid

BOX_CHANNELS = {"offset": 2, "height": 1, "size": 3, "rotation": 2, "velocity": 2}
BOX_DIM = sum(BOX_CHANNELS.values())                    # 10
# L1 weight per box channel (CenterPoint's nuScenes code_weights: velocity at 0.2)
CODE_WEIGHTS = (1.0, 1.0, 1.0, 1.0, 1.0, 1.0, 1.0, 1.0, 0.2, 0.2)


class CenterHead(nn.Module):
    """Shared 3x3 conv + BN + ReLU, then one small branch per output (3x3 conv, ReLU, 1x1 conv)."""

    def __init__(self, in_channels: int, num_classes: int, hidden: int = 64, prior: float = 0.1) -> None:
        super().__init__()
        self.shared = nn.Sequential(nn.Conv2d(in_channels, hidden, 3, padding=1, bias=False),
                                    nn.BatchNorm2d(hidden), nn.ReLU(inplace=True))

        def branch(out: int) -> nn.Sequential:
            return nn.Sequential(nn.Conv2d(hidden, hidden, 3, padding=1), nn.ReLU(inplace=True),
                                 nn.Conv2d(hidden, out, 1))
        self.heatmap = branch(num_classes)
        self.box = nn.ModuleDict({name: branch(n) for name, n in BOX_CHANNELS.items()})
        # a low prior on the heat (CenterNet's -2.19 at prior 0.1), so the focal loss starts stable
        nn.init.constant_(self.heatmap[-1].bias, -math.log((1 - prior) / prior))

    def forward(self, bev: torch.Tensor) -> dict[str, torch.Tensor]:
        """bev (B, C, X, Y) -> {"heatmap": (B, K, X, Y) logits, "box": (B, 10, X, Y)}."""
        x = self.shared(bev)
        return {"heatmap": self.heatmap(x), "box": torch.cat([self.box[n](x) for n in BOX_CHANNELS], dim=1)}


def gaussian_radius(length_cells: float, width_cells: float, min_overlap: float = 0.1) -> float:
    """CenterNet's radius (cells) within which a corner shift keeps IoU >= ``min_overlap``
    (the smallest root of its three cases)."""
    h, w = length_cells, width_cells
    b1, c1 = h + w, w * h * (1 - min_overlap) / (1 + min_overlap)
    r1 = (b1 + math.sqrt(b1 ** 2 - 4 * c1)) / 2
    b2, c2 = 2 * (h + w), (1 - min_overlap) * w * h
    r2 = (b2 + math.sqrt(b2 ** 2 - 16 * c2)) / 2
    a3 = 4 * min_overlap
    b3, c3 = -2 * min_overlap * (h + w), (min_overlap - 1) * w * h
    r3 = (b3 + math.sqrt(b3 ** 2 - 4 * a3 * c3)) / 2
    return min(r1, r2, r3)


@dataclass
class Targets:
    """Training targets of a batch (encode)."""

    heatmap: torch.Tensor          # (B, K, X, Y) in [0, 1], 1 at centre cells
    box: torch.Tensor              # (B, M, 10) regression targets of up to M objects
    index: torch.Tensor            # (B, M) flat centre-cell index x * Y + y
    mask: torch.Tensor             # (B, M) bool: a real object


def encode(samples: list[dict], classes: list[str], grid: BevGrid, min_radius: int = 2,
           max_objects: int = 128) -> Targets:
    """Targets of a batch; each sample is {"centre": (N, 3), "size": (N, 3) w, l, h, "yaw": (N,),
    "velocity": (N, 2) (NaN: unknown, target 0), "names": [class]} in the ego frame. Boxes of
    another class or whose centre is off the grid are left out."""
    nx, ny, _ = grid.shape
    k = len(classes)
    b = len(samples)
    heat = np.zeros((b, k, nx, ny), np.float32)
    box = np.zeros((b, max_objects, BOX_DIM), np.float32)
    index = np.zeros((b, max_objects), np.int64)
    mask = np.zeros((b, max_objects), bool)
    dx, dy = grid.step[0], grid.step[1]
    xs, ys = np.arange(nx)[:, None], np.arange(ny)[None, :]
    for i, s in enumerate(samples):
        m = 0
        for j, name in enumerate(s["names"]):
            if name not in classes or m >= max_objects:
                continue
            centre = np.asarray(s["centre"][j], np.float64)
            cell = grid.cell_of(centre[None])[0]
            if not (0 <= cell[0] < nx and 0 <= cell[1] < ny):
                continue
            w, length, h = (float(v) for v in s["size"][j])
            radius = max(min_radius, int(gaussian_radius(length / dx, w / dy)))
            sigma = (2 * radius + 1) / 6
            window = (np.abs(xs - cell[0]) <= radius) & (np.abs(ys - cell[1]) <= radius)
            g = np.exp(-((xs - cell[0]) ** 2 + (ys - cell[1]) ** 2) / (2 * sigma ** 2)) * window
            c = classes.index(name)
            heat[i, c] = np.maximum(heat[i, c], g)
            offset = (centre[:2] - grid.lower[:2]) / grid.step[:2] - cell[:2]
            yaw = float(s["yaw"][j])
            velocity = np.nan_to_num(np.asarray(s["velocity"][j], np.float64), nan=0.0)
            box[i, m] = [offset[0], offset[1], centre[2], math.log(w), math.log(length), math.log(h),
                         math.sin(yaw), math.cos(yaw), velocity[0], velocity[1]]
            index[i, m] = cell[0] * ny + cell[1]
            mask[i, m] = True
            m += 1
    return Targets(torch.from_numpy(heat), torch.from_numpy(box), torch.from_numpy(index), torch.from_numpy(mask))


def focal_loss(logits: torch.Tensor, target: torch.Tensor, alpha: float = 2.0, beta: float = 4.0) -> torch.Tensor:
    """CenterNet's penalty-reduced focal loss, summed and divided by the number of centres
    (cells where the target is 1; at least 1)."""
    p = torch.sigmoid(logits.float()).clamp(1e-4, 1 - 1e-4)
    pos = target.eq(1).float()
    pos_loss = -torch.log(p) * (1 - p) ** alpha * pos
    neg_loss = -torch.log(1 - p) * p ** alpha * (1 - target) ** beta * (1 - pos)
    return (pos_loss.sum() + neg_loss.sum()) / pos.sum().clamp(min=1.0)


def gather(box: torch.Tensor, index: torch.Tensor) -> torch.Tensor:
    """(B, 10, X, Y) predictions at flat cell indices (B, M) -> (B, M, 10)."""
    b, c = box.shape[:2]
    flat = box.reshape(b, c, -1).transpose(1, 2)                               # (B, X*Y, 10)
    return flat.gather(1, index[..., None].expand(-1, -1, c))


def loss(output: dict[str, torch.Tensor], targets: Targets, box_weight: float = 0.25) -> dict[str, torch.Tensor]:
    """{"heatmap": focal loss, "box": weighted L1 at centres / objects, "loss": heatmap + box_weight * box}
    (CenterPoint weighs the box term 0.25)."""
    heat = focal_loss(output["heatmap"], targets.heatmap.to(output["heatmap"].device))
    pred = gather(output["box"].float(), targets.index.to(output["box"].device))
    mask = targets.mask.to(pred.device)[..., None].float()
    weights = torch.tensor(CODE_WEIGHTS, device=pred.device)
    l1 = ((pred - targets.box.to(pred.device)).abs() * weights * mask).sum() / mask.sum().clamp(min=1.0)
    return {"heatmap": heat, "box": l1, "loss": heat + box_weight * l1}


@dataclass
class Detections:
    """Decoded boxes of one sample, ego frame."""

    centre: np.ndarray             # (N, 3)
    size: np.ndarray               # (N, 3) w, l, h
    yaw: np.ndarray                # (N,)
    velocity: np.ndarray           # (N, 2)
    score: np.ndarray              # (N,)
    names: list[str]


def decode(output: dict[str, torch.Tensor], classes: list[str], grid: BevGrid, max_boxes: int = 200,
           score_threshold: float = 0.05) -> list[Detections]:
    """NMS-free peak picking (module docstring) -> the boxes of every sample of the batch."""
    heat = torch.sigmoid(output["heatmap"].float())
    peaks = heat == F.max_pool2d(heat, 3, stride=1, padding=1)
    heat = torch.where(peaks, heat, torch.zeros_like(heat))
    b, k, nx, ny = heat.shape
    scores, flat = heat.reshape(b, -1).topk(min(max_boxes, k * nx * ny))
    out = []
    for i in range(b):
        keep = scores[i] > score_threshold
        s, f = scores[i][keep], flat[i][keep]
        cls, cell = f // (nx * ny), f % (nx * ny)
        ix, iy = cell // ny, cell % ny
        box = gather(output["box"][i:i + 1].float(), cell[None])[0].detach().cpu().numpy().astype(np.float64)
        ix, iy = ix.cpu().numpy(), iy.cpu().numpy()
        x = grid.lower[0] + (ix + box[:, 0]) * grid.step[0]
        y = grid.lower[1] + (iy + box[:, 1]) * grid.step[1]
        out.append(Detections(centre=np.stack([x, y, box[:, 2]], axis=1), size=np.exp(box[:, 3:6]),
                              yaw=np.arctan2(box[:, 6], box[:, 7]), velocity=box[:, 8:10],
                              score=s.detach().cpu().numpy().astype(np.float64),
                              names=[classes[c] for c in cls.cpu().numpy()]))
    return out
