"""Per-camera image augmentation as one affine map, and the LiDAR depth distribution under it.

The map from native pixels to network-input pixels is resize -> crop -> flip -> rotate (LSS's
order), composed into ``A`` (3x3, pixel-centre convention: pixel (i, j) sits at (j, i)). The
image is warped with it, ``post_rot``/``post_tran`` carry it to the geometry, and the cached
LiDAR (u, v) go through the same ``A``, so depth GT, image and frustum always agree.

Scales are relative to the *fit* scale ``max(H_out / H, W_out / W)`` (1.0 = validation).
FoV matching (paper appendix, "Solving Scale Problem") multiplies the scale by
``f_ref / f`` so that a target camera's focal length after resizing equals the source's.
"""
from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np
import torch
import torchvision.transforms.v2.functional as TF

from dualcross.config import AugmentConfig


@dataclass
class CameraAug:
    A: np.ndarray             # (3, 3) native pixel -> input pixel
    resize: float
    flip: bool
    jitter: tuple | None      # (order, brightness, contrast, saturation, hue) or None


def fit_scale(width: int, height: int, final_dim: tuple[int, int]) -> float:
    return max(final_dim[0] / height, final_dim[1] / width)


def draw_aug(width: int, height: int, final_dim: tuple[int, int], cfg: AugmentConfig, train: bool,
             rng: np.random.Generator, extra_scale: float = 1.0) -> CameraAug:
    fh, fw = final_dim
    base = fit_scale(width, height, final_dim) * extra_scale
    if train:
        s = base * rng.uniform(*cfg.resize_lim)
        bot = rng.uniform(*cfg.bot_pct_lim)
    else:
        s = base
        bot = float(np.mean(cfg.bot_pct_lim))
    new_w, new_h = width * s, height * s
    crop_y = int((1 - bot) * new_h) - fh
    crop_x = rng.uniform(0, max(0.0, new_w - fw)) if train else max(0.0, new_w - fw) / 2
    flip = bool(train and cfg.flip and rng.random() < 0.5)
    angle = np.deg2rad(rng.uniform(-cfg.rot_lim_deg, cfg.rot_lim_deg)) if train else 0.0
    A = np.array([[s, 0, 0.5 * s - 0.5], [0, s, 0.5 * s - 0.5], [0, 0, 1.0]])     # resize
    A = np.array([[1, 0, -crop_x], [0, 1, -crop_y], [0, 0, 1.0]]) @ A             # crop
    if flip:
        A = np.array([[-1, 0, fw - 1], [0, 1, 0], [0, 0, 1.0]]) @ A
    if angle:
        c, sn = np.cos(angle), np.sin(angle)
        cx, cy = (fw - 1) / 2, (fh - 1) / 2
        R = np.array([[c, -sn, 0], [sn, c, 0], [0, 0, 1.0]])
        A = np.array([[1, 0, cx], [0, 1, cy], [0, 0, 1.0]]) @ R @ np.array([[1, 0, -cx], [0, 1, -cy], [0, 0, 1.0]]) @ A
    jitter = None
    if train and any(cfg.color_jitter):
        b, c, sat, h = cfg.color_jitter
        jitter = (rng.permutation(4), rng.uniform(1 - b, 1 + b), rng.uniform(1 - c, 1 + c),
                  rng.uniform(1 - sat, 1 + sat), rng.uniform(-h, h))
    return CameraAug(A, s, flip, jitter)


def stored_T_native(native: tuple[int, int], stored: tuple[int, int]) -> np.ndarray:
    """(3, 3) pixel map from a native (W, H) image to the same image stored at (w, h) (the
    cache's resized copy), pixel-centre convention: u' = (u + 0.5) w / W - 0.5."""
    sx, sy = stored[0] / native[0], stored[1] / native[1]
    return np.array([[sx, 0, 0.5 * sx - 0.5], [0, sy, 0.5 * sy - 0.5], [0, 0, 1.0]])


def warp_image(img: np.ndarray, aug: CameraAug, final_dim: tuple[int, int],
               native: tuple[int, int] | None = None) -> np.ndarray:
    """Apply the augmentation to a uint8 (H, W, 3) image -> (fH, fW, 3); area-filtered downscale.
    ``native`` (W, H): the size ``aug.A`` was drawn for when ``img`` is a resized copy."""
    fh, fw = final_dim
    h, w = img.shape[:2]
    if native is not None and native != (w, h):
        aug = CameraAug(aug.A @ np.linalg.inv(stored_T_native(native, (w, h))), aug.resize * native[0] / w,
                        aug.flip, aug.jitter)
    if aug.resize < 0.8:
        # shrink with an area filter first (a plain warp aliases), then warp the rest
        sw, sh = max(1, int(round(w * aug.resize))), max(1, int(round(h * aug.resize)))
        small = cv2.resize(img, (sw, sh), interpolation=cv2.INTER_AREA)
        pre = np.array([[sw / w, 0, 0.5 * sw / w - 0.5], [0, sh / h, 0.5 * sh / h - 0.5], [0, 0, 1.0]])
        M = aug.A @ np.linalg.inv(pre)
        img = small
    else:
        M = aug.A
    return cv2.warpAffine(img, M[:2], (fw, fh), flags=cv2.INTER_LINEAR, borderMode=cv2.BORDER_CONSTANT)


_GRAY = np.array([0.2989, 0.587, 0.114], np.float32)      # torchvision's rgb_to_grayscale weights


def colour_jitter_np(img: np.ndarray, aug: CameraAug) -> np.ndarray:
    """torchvision's ColorJitter ops, in the drawn order with the drawn factors, on a float32
    (H, W, 3) RGB image in [0, 1]: the same formulas (brightness scales, contrast blends with the
    mean grey, saturation with the per-pixel grey, each clamped to [0, 1]; hue rotates H in HSV),
    4x faster than the tensor ops at this size; they agree to ~2e-6 (tests/test_augment.py)."""
    if aug.jitter is None:
        return img
    order, b, c, s, h = aug.jitter
    x = img
    for i in order:
        if i == 0:
            x = np.clip(x * np.float32(b), 0.0, 1.0)
        elif i == 1:
            mean = np.float32((x @ _GRAY).mean())
            x = np.clip(np.float32(c) * x + np.float32(1.0 - c) * mean, 0.0, 1.0)
        elif i == 2:
            grey = (x @ _GRAY)[..., None]
            x = np.clip(np.float32(s) * x + np.float32(1.0 - s) * grey, 0.0, 1.0)
        else:
            hsv = cv2.cvtColor(np.ascontiguousarray(x, np.float32), cv2.COLOR_RGB2HSV)   # H in [0, 360)
            hsv[..., 0] = np.mod(hsv[..., 0] + np.float32(360.0 * h), np.float32(360.0))
            x = cv2.cvtColor(hsv, cv2.COLOR_HSV2RGB)
    return x


def colour_jitter(img: torch.Tensor, aug: CameraAug) -> torch.Tensor:
    """torchvision's ColorJitter ops in the drawn order with the drawn factors; img (3, H, W) in
    [0, 1]. The reference for colour_jitter_np (and the data path before it)."""
    if aug.jitter is None:
        return img
    order, b, c, s, h = aug.jitter
    ops = [lambda x: TF.adjust_brightness(x, b), lambda x: TF.adjust_contrast(x, c),
           lambda x: TF.adjust_saturation(x, s), lambda x: TF.adjust_hue(x, h)]
    for i in order:
        img = ops[i](img)
    return img


def depth_distribution(uvd: np.ndarray, A: np.ndarray, final_dim, stride: int, dbound, method: str,
                       rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray]:
    """LiDAR depth distribution per stride-s cell of the augmented image.

    uvd: (P, 3) native (u, v, depth m). Returns (dist (D, fH, fW) float32, valid (fH, fW) bool).
    Methods (paper appendix table): ``count`` = points per bin / points in the cell (the paper's);
    ``majority`` = one-hot at the most populated bin (random among ties); ``random`` = one-hot at
    a random point's bin; ``softmax`` = softmax of the counts; ``uniform`` = uniform over the
    occupied bins (what the official code computes by accident, docs/official-code.md §3).
    """
    from dualcross.geometry import depth_bin
    fh, fw = final_dim[0] // stride, final_dim[1] // stride
    n_d = int(round((dbound[1] - dbound[0]) / dbound[2]))
    uv = uvd[:, :2] @ A[:2, :2].T + A[:2, 2]
    col = np.floor((uv[:, 0] + 0.5) / stride).astype(np.int64)
    row = np.floor((uv[:, 1] + 0.5) / stride).astype(np.int64)
    b = depth_bin(uvd[:, 2], dbound)
    ok = (col >= 0) & (col < fw) & (row >= 0) & (row < fh) & (b >= 0)
    cell = row[ok] * fw + col[ok]
    counts = np.bincount(cell * n_d + b[ok], minlength=fh * fw * n_d).reshape(fh * fw, n_d).astype(np.float32)
    total = counts.sum(1)
    valid = total > 0
    dist = np.zeros_like(counts)
    if method == "count":
        dist[valid] = counts[valid] / total[valid, None]
    elif method == "uniform":
        occ = (counts[valid] > 0).astype(np.float32)
        dist[valid] = occ / occ.sum(1, keepdims=True)
    elif method == "softmax":
        e = np.exp(counts[valid] - counts[valid].max(1, keepdims=True))
        dist[valid] = e / e.sum(1, keepdims=True)
    elif method == "majority":
        c = counts[valid]
        ties = (c == c.max(1, keepdims=True)) * rng.random(c.shape)
        dist[np.nonzero(valid)[0], ties.argmax(1)] = 1.0
    elif method == "random":
        order = rng.permutation(len(cell))
        chosen = np.full(fh * fw, -1)
        chosen[cell[order]] = b[ok][order]             # the last write per cell wins: a random point
        dist[np.nonzero(valid)[0], chosen[valid]] = 1.0
    else:
        raise ValueError(f"unknown depth distribution {method!r}")
    return dist.T.reshape(n_d, fh, fw), valid.reshape(fh, fw)
