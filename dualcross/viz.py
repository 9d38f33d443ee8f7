"""Pictures a person would rather look at than read: contact sheets and BEV maps.

BEV pictures put ego x (forward) up and ego y (left) to the left, as a driver sees the road.
"""
from __future__ import annotations

from pathlib import Path

import cv2
import matplotlib
import numpy as np

CLASS_RGB = {"vehicle": (30, 110, 255), "road": (120, 120, 120), "lane": (40, 200, 40)}


def bev_picture(labels: np.ndarray, classes: list[str], scale: int = 2, cell_m: float = 0.5) -> np.ndarray:
    """(K, X, Y) {0,1} -> RGB uint8 picture, +x (forward) up and +y (left) left, ego drawn black."""
    k, x, y = labels.shape
    img = np.full((x, y, 3), 255, np.uint8)
    for name in ("road", "lane", "vehicle"):
        if name in classes:
            img[labels[classes.index(name)] > 0.5] = CLASS_RGB[name]
    img = np.rot90(img, 2)            # row 0 = far ahead (+x), col 0 = far left (+y)
    img = np.ascontiguousarray(img)
    cx, cy = x // 2, y // 2
    hl, hw = max(1, int(round(2.3 / cell_m))), max(1, int(round(0.95 / cell_m)))
    cv2.rectangle(img, (cy - hw, cx - hl), (cy + hw - 1, cx + hl - 1), (0, 0, 0), -1)   # the ego
    return cv2.resize(img, (y * scale, x * scale), interpolation=cv2.INTER_NEAREST) if scale != 1 else img


def points_on_image(img: np.ndarray, uvd: np.ndarray, max_depth: float = 50.0, radius: int = 1,
                    height: int = 360) -> np.ndarray:
    """The image resized to ``height`` with LiDAR points (P, 3) (native u, v, depth) drawn on it,
    coloured by depth (turbo: near red, far blue)."""
    s = height / img.shape[0]
    out = cv2.resize(img, (int(round(img.shape[1] * s)), height), interpolation=cv2.INTER_LINEAR)
    uvd = np.concatenate([(uvd[:, :2] + 0.5) * s - 0.5, uvd[:, 2:]], 1)
    cmap = matplotlib.colormaps["turbo"]
    order = np.argsort(-uvd[:, 2])
    for u, v, d in uvd[order]:
        r, g, b, _ = cmap(1.0 - min(d / max_depth, 1.0))
        cv2.circle(out, (int(u), int(v)), radius, (int(r * 255), int(g * 255), int(b * 255)), -1)
    return out


def contact_sheet(images: list[np.ndarray], titles: list[str], bev: np.ndarray, header: str) -> np.ndarray:
    """Six camera tiles in two rows (front row, back row) plus the BEV picture on the right."""
    h = 180
    tiles = []
    for img, title in zip(images, titles):
        t = cv2.resize(img, (int(img.shape[1] * h / img.shape[0]), h))
        cv2.putText(t, title, (4, 14), cv2.FONT_HERSHEY_SIMPLEX, 0.4, (255, 255, 0), 1, cv2.LINE_AA)
        tiles.append(t)
    w = max(t.shape[1] for t in tiles)
    tiles = [cv2.copyMakeBorder(t, 0, 0, 0, w - t.shape[1], cv2.BORDER_CONSTANT) for t in tiles]
    grid = np.concatenate([np.concatenate(tiles[:3], 1), np.concatenate(tiles[3:6], 1)], 0)
    side = cv2.resize(bev, (grid.shape[0], grid.shape[0]), interpolation=cv2.INTER_NEAREST)
    sheet = np.concatenate([grid, side], 1)
    bar = np.zeros((24, sheet.shape[1], 3), np.uint8)
    cv2.putText(bar, header, (6, 17), cv2.FONT_HERSHEY_SIMPLEX, 0.5, (255, 255, 255), 1, cv2.LINE_AA)
    return np.concatenate([bar, sheet], 0)


def save_rgb(path: Path, img: np.ndarray):
    path.parent.mkdir(parents=True, exist_ok=True)
    cv2.imwrite(str(path), np.ascontiguousarray(img[..., ::-1]))


# --------------------------------------------------------------------------------------------
# Prediction pictures (model issue): cameras + predicted BEV + ground truth, as the paper's Fig. 3
# --------------------------------------------------------------------------------------------

def denormalise(image: np.ndarray) -> np.ndarray:
    """(3, H, W) ImageNet-normalised float -> (H, W, 3) uint8 RGB."""
    mean = np.array([0.485, 0.456, 0.406], np.float32)[:, None, None]
    std = np.array([0.229, 0.224, 0.225], np.float32)[:, None, None]
    return np.clip((image * std + mean) * 255.0, 0, 255).astype(np.uint8).transpose(1, 2, 0)


def prediction_sheet(cameras: list[np.ndarray], titles: list[str], pred: np.ndarray, gt: np.ndarray,
                     classes: list[str], header: str, height: int = 120) -> np.ndarray:
    """Cameras in two rows of three (as given) on the left; the predicted BEV (K, X, Y) and the
    ground truth side by side on the right, each as tall as the camera block. RGB uint8."""
    tiles = []
    for img, title in zip(cameras, titles):
        t = cv2.resize(img, (int(img.shape[1] * height / img.shape[0]), height))
        cv2.putText(t, title, (4, 14), cv2.FONT_HERSHEY_SIMPLEX, 0.4, (255, 255, 0), 1, cv2.LINE_AA)
        tiles.append(t)
    tiles += [np.zeros_like(tiles[0])] * (-len(tiles) % 3)
    rows = [np.concatenate(tiles[i:i + 3], 1) for i in range(0, len(tiles), 3)]
    grid = np.concatenate(rows, 0)
    side = grid.shape[0]
    panels = []
    for name, labels in (("prediction", pred), ("ground truth", gt)):
        panel = cv2.resize(bev_picture(labels, classes, scale=1), (side, side), interpolation=cv2.INTER_NEAREST)
        cv2.putText(panel, name, (4, 14), cv2.FONT_HERSHEY_SIMPLEX, 0.45, (0, 0, 0), 1, cv2.LINE_AA)
        panels.append(panel)
    sheet = np.concatenate([grid, *panels], 1)
    bar = np.zeros((24, sheet.shape[1], 3), np.uint8)
    cv2.putText(bar, header, (6, 17), cv2.FONT_HERSHEY_SIMPLEX, 0.5, (255, 255, 255), 1, cv2.LINE_AA)
    return np.concatenate([bar, sheet], 0)
