"""The per-dataset cache written by the ``depth_gt`` stage and read by training.

For every key-frame sample it stores:

* the camera records (file, intrinsics, camera -> sample-ego transform with the ego motion
  between the LiDAR and camera timestamps folded in, image size);
* the BEV labels on the params grid (packed bits) and which classes are labelled;
* the **projected LiDAR points** of each camera: native-image (u, v) and depth of the aggregated,
  motion-compensated sweeps. The depth distribution is binned from these *after* augmentation,
  in the dataset, so the cache is exact under any resize, crop, flip or rotation.

Files (folder per dataset): ``index.json``, ``labels.npz`` (bits (S, K, X, Y) + valid (S, K)),
``points.npy`` (P, 3) float16 with ``offsets.npy`` (S, N + 1) int64 into it.
"""
from __future__ import annotations

import json
from dataclasses import asdict, dataclass
from pathlib import Path

import numpy as np
from tqdm import tqdm

from dualcross.config import DepthGTConfig, GridConfig, LabelConfig
from dualcross.data.devkit import CAMERAS, DriveData
from dualcross.data.labels import bev_labels
from dualcross.geometry import invert, project

MIN_DEPTH = 0.5           # m; points nearer than this are not stored


@dataclass
class SampleRecord:
    token: str
    scene: str
    description: str
    location: str
    cameras: list[dict]       # channel, filename, intrinsic (3x3), ego_T_cam (4x4), width, height


def project_to_cameras(points_ego: np.ndarray, cameras) -> list[np.ndarray]:
    """Per camera, (u, v, depth) (P_i, 3) float32 of ego points inside its native image."""
    out = []
    for cam in cameras:
        cam_T_ego = invert(cam.ego_T_cam)
        pc = points_ego @ cam_T_ego[:3, :3].T + cam_T_ego[:3, 3]
        uvd = project(cam.intrinsic, pc)
        ok = (uvd[:, 2] > MIN_DEPTH) & (uvd[:, 0] > -0.5) & (uvd[:, 0] < cam.width - 0.5) & \
             (uvd[:, 1] > -0.5) & (uvd[:, 1] < cam.height - 0.5)
        out.append(uvd[ok].astype(np.float32))
    return out


def build_cache(data: DriveData, scene_names: set[str] | None, out: Path, grid: GridConfig,
                labels: LabelConfig, depth: DepthGTConfig) -> dict:
    """Write the cache of the dataset's samples (of ``scene_names`` if given); returns a summary."""
    out.mkdir(parents=True, exist_ok=True)
    records, bits, valid, chunks, offsets = [], [], [], [], []
    cursor = 0
    scenes = [s for s in data.scenes() if scene_names is None or s.name in scene_names]
    tokens = [(s, t) for s in scenes for t in data.sample_tokens(s.token)]
    for scene, tok in tqdm(tokens, desc=f"depth_gt: {data.kind}", unit="sample"):
        cams = data.cameras(tok)
        pts = data.lidar_ego(tok, depth.nsweeps, depth.min_distance)
        per_cam = project_to_cameras(pts, cams)
        row = [cursor]
        for uvd in per_cam:
            chunks.append(uvd)
            cursor += len(uvd)
            row.append(cursor)
        offsets.append(row)
        lab, ok = bev_labels(data, tok, grid, labels)
        bits.append(np.packbits(lab, axis=-1))
        valid.append(ok)
        records.append(SampleRecord(tok, scene.name, scene.description, scene.location, [
            {"channel": c.channel, "filename": c.filename, "intrinsic": c.intrinsic.tolist(),
             "ego_T_cam": c.ego_T_cam.tolist(), "width": c.width, "height": c.height} for c in cams]))
    # float16 halves the cache: u, v keep 1/4 px up to 1024 px and depth 3 cm up to 64 m
    points = np.concatenate(chunks).astype(np.float16) if chunks else np.zeros((0, 3), np.float16)
    np.save(out / "points.npy", points)
    np.save(out / "offsets.npy", np.asarray(offsets, np.int64).reshape(len(records), len(CAMERAS) + 1))
    shape = (len(labels.classes),) + tuple(int(round((b[1] - b[0]) / b[2])) for b in (grid.xbound, grid.ybound))
    np.savez(out / "labels.npz", bits=np.asarray(bits).reshape((len(records),) + shape[:2] + (-1,)),
             valid=np.asarray(valid, bool).reshape(len(records), len(labels.classes)), shape=np.asarray(shape))
    index = {"dataset": data.kind, "root": str(data.root), "classes": list(labels.classes),
             "samples": [asdict(r) for r in records]}
    (out / "index.json").write_text(json.dumps(index))
    return {"samples": len(records), "points": int(len(points)),
            "points_per_camera": float(len(points) / max(1, len(records) * 6))}


class Cache:
    """Read side of the cache (memory-mapped points)."""

    def __init__(self, folder: Path):
        folder = Path(folder)
        for name in ("index.json", "labels.npz", "points.npy", "offsets.npy"):
            if not (folder / name).is_file():
                raise FileNotFoundError(f"depth_gt cache file {folder / name} is missing; run `dvc repro depth_gt`")
        self.folder = folder
        self.index = json.loads((folder / "index.json").read_text())
        self.root = Path(self.index["root"])
        self.samples = self.index["samples"]
        self.by_token = {s["token"]: i for i, s in enumerate(self.samples)}
        labels = np.load(folder / "labels.npz")
        self._bits, self.valid, self.label_shape = labels["bits"], labels["valid"], tuple(labels["shape"])
        self.points = np.load(folder / "points.npy", mmap_mode="r")
        self.offsets = np.load(folder / "offsets.npy")

    def labels(self, i: int) -> np.ndarray:
        """(K, X, Y) uint8 labels of sample i."""
        k, x, y = self.label_shape
        return np.unpackbits(self._bits[i], axis=-1, count=y).reshape(k, x, y)

    def camera_points(self, i: int, cam: int) -> np.ndarray:
        return np.asarray(self.points[self.offsets[i, cam]:self.offsets[i, cam + 1]], dtype=np.float32)

    def scene_samples(self, scenes: set[str]) -> list[int]:
        return [i for i, s in enumerate(self.samples) if s["scene"] in scenes]
