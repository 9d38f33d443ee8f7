"""One torch Dataset for nuScenes-format and Lyft-format data (synthetic or real).

It reads the ``depth_gt`` cache only (camera records, labels, projected LiDAR, decoded images),
draws each camera's augmentation from a generator seeded by (seed, domain, epoch, index), and
returns the numpy pieces of a :class:`~dualcross.data.batch.Batch`; :func:`collate` stacks them.

``DatasetOptions.legacy_images`` is the data path before the image cache (JPEGs decoded from the
dataset's files each time, torchvision's colour-jitter ops); only ``benchmarks.bench_step`` uses
it, to time the two side by side.
"""
from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np
import torch
from torch.utils.data import Dataset

from dualcross.config import DataConfig, GridConfig
from pathlib import Path

from dualcross.data.augment import (colour_jitter, colour_jitter_np, depth_distribution, draw_aug, fit_scale,
                                    warp_image)
from dualcross.data.batch import Batch
from dualcross.data.cache import Cache
from dualcross.data.devkit import DataError

IMAGENET_MEAN = np.array([0.485, 0.456, 0.406], np.float32)
IMAGENET_STD = np.array([0.229, 0.224, 0.225], np.float32)
PAINT_SCALE = 50.0        # m; ego xyz painted into pixels is divided by this


@dataclass
class DatasetOptions:
    train: bool
    domain: int                           # 0 source, 1 target
    seed: int
    with_paint: bool = False              # LiDAR (x, y, z) painted into pixels (input-fusion teacher)
    reference_focal: dict | None = None   # channel -> fitted focal (px) of the source, for FoV matching
    legacy_images: Path | None = None     # benchmark only: decode JPEGs from this data root (module doc)
    depth_target: str | None = None       # also the L_dp target as this distribution (count, majority,
                                          # random, softmax, uniform): the depth-GT ablation; its random
                                          # draws come from a generator of their own, so depth_gt and the
                                          # augmentation are those of the dataset without it


class DriveDataset(Dataset):
    def __init__(self, cache: Cache, sample_ids: list[int], data: DataConfig, grid: GridConfig,
                 opts: DatasetOptions):
        self.cache, self.ids, self.cfg, self.grid, self.opts = cache, list(sample_ids), data, grid, opts
        self.epoch = 0

    def __len__(self) -> int:
        return len(self.ids)

    def set_epoch(self, epoch: int):
        self.epoch = epoch

    def _rng(self, index: int) -> np.random.Generator:
        return np.random.default_rng([self.opts.seed, self.opts.domain, self.epoch, index])

    def _legacy_image(self, filename: str) -> np.ndarray:
        path = Path(self.opts.legacy_images) / filename
        img = cv2.imread(str(path))
        if img is None:
            raise DataError(f"image {path} is missing or unreadable")
        return img[..., ::-1]

    def _camera_image(self, i: int, c: int, cam: dict, aug) -> np.ndarray:
        """The augmented float32 (fH, fW, 3) RGB image in [0, 1] of sample i, camera c."""
        if self.opts.legacy_images is not None:
            img = warp_image(self._legacy_image(cam["filename"]), aug, self.cfg.final_dim)
            t = torch.from_numpy(np.ascontiguousarray(img)).permute(2, 0, 1).float() / 255.0   # (3, H, W)
            return colour_jitter(t, aug).numpy().transpose(1, 2, 0)
        img = warp_image(self.cache.image(i, c), aug, self.cfg.final_dim, native=(cam["width"], cam["height"]))
        return colour_jitter_np(img.astype(np.float32) * np.float32(1.0 / 255.0), aug)

    def fov_scale(self, cam: dict) -> float:
        if self.opts.reference_focal is None:
            return 1.0
        f = cam["intrinsic"][0][0] * fit_scale(cam["width"], cam["height"], self.cfg.final_dim)
        return self.opts.reference_focal[cam["channel"]] / f

    def __getitem__(self, index: int) -> dict:
        rng = self._rng(index)
        i = self.ids[index]
        rec = self.cache.samples[i]
        cams = rec["cameras"]
        n_use = self.cfg.augment.ncams_train if self.opts.train else len(cams)
        chosen = sorted(rng.choice(len(cams), size=n_use, replace=False)) if n_use < len(cams) else range(len(cams))
        out = {k: [] for k in ("images", "intrinsics", "ego_T_cam", "post_rot", "post_tran", "depth_gt",
                               "depth_valid", "lidar_paint", "depth_target")}
        target_rng = (np.random.default_rng([self.opts.seed, self.opts.domain, self.epoch, index, 1])
                      if self.opts.depth_target is not None else None)
        for c in chosen:
            cam = cams[c]
            aug = draw_aug(cam["width"], cam["height"], self.cfg.final_dim, self.cfg.augment, self.opts.train,
                           rng, self.fov_scale(cam))
            t = self._camera_image(i, c, cam, aug)                                    # (H, W, 3)
            out["images"].append(((t - IMAGENET_MEAN) / IMAGENET_STD).transpose(2, 0, 1))
            uvd = self.cache.camera_points(i, c)
            dist, valid = depth_distribution(uvd, aug.A, self.cfg.final_dim, self.grid.stride, self.grid.dbound,
                                             self.cfg.depth_distribution, rng)
            post_rot, post_tran = np.eye(3), np.zeros(3)
            post_rot[:2, :2], post_tran[:2] = aug.A[:2, :2], aug.A[:2, 2]
            out["intrinsics"].append(np.asarray(cam["intrinsic"]))
            out["ego_T_cam"].append(np.asarray(cam["ego_T_cam"]))
            out["post_rot"].append(post_rot)
            out["post_tran"].append(post_tran)
            out["depth_gt"].append(dist)
            out["depth_valid"].append(valid)
            if target_rng is not None:
                out["depth_target"].append(depth_distribution(uvd, aug.A, self.cfg.final_dim, self.grid.stride,
                                                              self.grid.dbound, self.opts.depth_target, target_rng)[0])
            if self.opts.with_paint:
                out["lidar_paint"].append(self._paint(uvd, aug.A, cam))
        sample = {k: np.stack(v).astype(np.float32 if k != "depth_valid" else bool) for k, v in out.items() if v}
        sample["bev"] = self.cache.labels(i).astype(np.float32)
        sample["bev_valid"] = self.cache.valid[i].copy()
        sample["domain"] = self.opts.domain
        sample["token"] = rec["token"]
        return sample

    def _paint(self, uvd: np.ndarray, A: np.ndarray, cam: dict) -> np.ndarray:
        """(3, fH, fW) ego (x, y, z) / PAINT_SCALE of the nearest LiDAR point per pixel, 0 where none."""
        fh, fw = self.cfg.final_dim
        uv = uvd[:, :2] @ A[:2, :2].T + A[:2, 2]
        col, row = np.round(uv[:, 0]).astype(np.int64), np.round(uv[:, 1]).astype(np.int64)
        ok = (col >= 0) & (col < fw) & (row >= 0) & (row < fh)
        K = np.asarray(cam["intrinsic"])
        pix = np.concatenate([uvd[ok, :2], np.ones((ok.sum(), 1))], 1) * uvd[ok, 2:3]
        ego = (pix @ np.linalg.inv(K).T) @ np.asarray(cam["ego_T_cam"])[:3, :3].T + np.asarray(cam["ego_T_cam"])[:3, 3]
        out = np.zeros((3, fh, fw), np.float32)
        order = np.argsort(-uvd[ok, 2])                  # far first, so the nearest point is written last
        out[:, row[ok][order], col[ok][order]] = (ego[order] / PAINT_SCALE).T
        return out


def collate(samples: list[dict]) -> Batch:
    def stack(key):
        return torch.from_numpy(np.stack([s[key] for s in samples]))
    return Batch(images=stack("images"), intrinsics=stack("intrinsics"), ego_T_cam=stack("ego_T_cam"),
                 post_rot=stack("post_rot"), post_tran=stack("post_tran"), depth_gt=stack("depth_gt"),
                 depth_valid=stack("depth_valid"), bev=stack("bev"), bev_valid=stack("bev_valid"),
                 domain=torch.tensor([s["domain"] for s in samples], dtype=torch.int64),
                 lidar_paint=stack("lidar_paint") if "lidar_paint" in samples[0] else None,
                 tokens=[s["token"] for s in samples],
                 depth_target=stack("depth_target") if "depth_target" in samples[0] else None)


def reference_focal(cache: Cache, sample_ids: list[int], final_dim) -> dict:
    """Channel -> fitted focal length (px) of a dataset, for FoV matching another one to it."""
    rec = cache.samples[sample_ids[0]]
    return {c["channel"]: c["intrinsic"][0][0] * fit_scale(c["width"], c["height"], final_dim) for c in rec["cameras"]}


