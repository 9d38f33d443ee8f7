"""The per-dataset training cache written by the ``depth_gt`` stage: everything training reads.

For every key-frame sample it stores:

* the camera records (file, intrinsics, camera -> sample-ego transform with the ego motion
  between the LiDAR and camera timestamps folded in, native image size);
* the BEV labels on the params grid (packed bits) and which classes are labelled;
* the **projected LiDAR points** of each camera: native-image (u, v) and depth of the aggregated,
  motion-compensated sweeps. The depth distribution is binned from these *after* augmentation,
  in the dataset, so the cache is exact under any resize, crop, flip or rotation;
* the **decoded camera images** (uint8 RGB) at ``depth_gt.image_scale`` of their native size, so
  training decodes no JPEG, reads no file of the dataset, and depends (in DVC) only on the cache.
  Every image and LiDAR file is checked while the cache is built (dualcross.data.images).

Files (folder per dataset): ``index.json``, ``labels.npz`` (bits (S, K, X, Y) + valid (S, K)),
``points.npy`` (P, 3) float16 with ``offsets.npy`` (S, N + 1) int64 into it, ``images.npy``
(flat uint8) with ``image_index.npy`` (S, N, 3) int64 (offset, height, width), and
``digest.json``: the SHA-256 of every other file, which run fingerprints use (content, not mtime).
Nothing in these files depends on the clock or on absolute paths.
"""
from __future__ import annotations

import contextlib
import hashlib
import json
from dataclasses import asdict, dataclass
from pathlib import Path

import numpy as np
from tqdm import tqdm

from dualcross.config import DepthGTConfig, GridConfig, LabelConfig
from dualcross.data.devkit import CAMERAS, DataError, DriveData
from dualcross.data.images import check_lidar_file, read_image, resize_for_cache
from dualcross.data.labels import bev_labels
from dualcross.geometry import invert, project

MIN_DEPTH = 0.5           # m; points nearer than this are not stored
FILES = ("index.json", "labels.npz", "points.npy", "offsets.npy", "images.npy", "image_index.npy")
DIGEST = "digest.json"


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


def file_sha256(path: Path) -> str:
    digest = hashlib.sha256()
    with open(path, "rb") as f:
        for chunk in iter(lambda: f.read(1 << 22), b""):
            digest.update(chunk)
    return digest.hexdigest()


_BUILD: tuple | None = None     # (data, tokens, grid, labels, depth) of the running build_cache,
                                # inherited by its forked workers


def _sample_entry(i: int) -> tuple:
    """Everything the cache keeps of sample ``i`` of the running build: per camera the projected
    LiDAR (u, v, depth) and the decoded image, the packed BEV labels, which are valid, the record."""
    data, tokens, grid, labels, depth = _BUILD
    scene, tok = tokens[i]
    for path in data.lidar_files(tok, depth.nsweeps):
        check_lidar_file(path)
    cams = data.cameras(tok)
    pts = data.lidar_ego(tok, depth.nsweeps, depth.min_distance)
    per_cam = project_to_cameras(pts, cams)
    imgs = [resize_for_cache(read_image(data.path(cam.filename), cam.width, cam.height), depth.image_scale)
            for cam in cams]
    lab, ok = bev_labels(data, tok, grid, labels)
    record = SampleRecord(tok, scene.name, scene.description, scene.location, [
        {"channel": c.channel, "filename": c.filename, "intrinsic": c.intrinsic.tolist(),
         "ego_T_cam": c.ego_T_cam.tolist(), "width": c.width, "height": c.height} for c in cams])
    return per_cam, imgs, np.packbits(lab, axis=-1), ok, record


def build_cache(data: DriveData, scene_names: set[str] | None, out: Path, grid: GridConfig,
                labels: LabelConfig, depth: DepthGTConfig, workers: int = 2) -> dict:
    """Write the cache of the dataset's samples (of ``scene_names`` if given); returns a summary.
    A missing, empty, cut or undecodable sensor file is a DataError naming it.

    The samples are computed by ``workers`` forked processes (each sample is a function of the
    dataset alone) and written in sample order, so every count of workers writes the same bytes
    (dualcross.workers.forked_pool: what the calling process must not have run before)."""
    global _BUILD
    out.mkdir(parents=True, exist_ok=True)
    records, bits, valid, chunks, offsets = [], [], [], [], []
    images, image_index = [], []
    cursor, image_cursor = 0, 0
    scenes = [s for s in data.scenes() if scene_names is None or s.name in scene_names]
    tokens = [(s, t) for s in scenes for t in data.sample_tokens(s.token)]
    if data.has_map() and any(c != "vehicle" for c in labels.classes):
        for location in sorted({s.location for s in scenes}):
            data.map_api(location)              # loaded once here, shared by the forked workers
    _BUILD = (data, tokens, grid, labels, depth)
    try:
        with contextlib.ExitStack() as stack:
            if workers > 1 and len(tokens) > 1:
                from dualcross.workers import forked_pool   # the depth_gt stage's, not training's
                pool = stack.enter_context(forked_pool(min(workers, len(tokens))))
                entries = pool.imap(_sample_entry, range(len(tokens)), chunksize=4)
            else:
                entries = map(_sample_entry, range(len(tokens)))
            for per_cam, imgs, packed, ok, record in tqdm(entries, total=len(tokens),
                                                          desc=f"depth_gt: {data.kind}", unit="sample"):
                row = [cursor]
                for uvd in per_cam:
                    chunks.append(uvd)
                    cursor += len(uvd)
                    row.append(cursor)
                offsets.append(row)
                cam_rows = []
                for img in imgs:
                    images.append(img.reshape(-1))
                    cam_rows.append((image_cursor, img.shape[0], img.shape[1]))
                    image_cursor += img.size
                image_index.append(cam_rows)
                bits.append(packed)
                valid.append(ok)
                records.append(record)
    finally:
        _BUILD = None
    if not records:
        raise DataError(f"{data.kind}: no samples in the scenes the splits need")
    # float16 halves the cache: u, v keep 1/4 px up to 1024 px and depth 3 cm up to 64 m
    points = np.concatenate(chunks).astype(np.float16) if chunks else np.zeros((0, 3), np.float16)
    np.save(out / "points.npy", points)
    np.save(out / "offsets.npy", np.asarray(offsets, np.int64).reshape(len(records), len(CAMERAS) + 1))
    np.save(out / "images.npy", np.concatenate(images))
    np.save(out / "image_index.npy", np.asarray(image_index, np.int64).reshape(len(records), len(CAMERAS), 3))
    shape = (len(labels.classes),) + tuple(int(round((b[1] - b[0]) / b[2])) for b in (grid.xbound, grid.ybound))
    # np.savez writes zip entries with a fixed date, so the file is a function of the arrays
    np.savez(out / "labels.npz", bits=np.asarray(bits).reshape((len(records),) + shape[:2] + (-1,)),
             valid=np.asarray(valid, bool).reshape(len(records), len(labels.classes)), shape=np.asarray(shape))
    index = {"dataset": data.kind, "classes": list(labels.classes), "image_scale": depth.image_scale,
             "samples": [asdict(r) for r in records]}
    (out / "index.json").write_text(json.dumps(index))
    (out / DIGEST).write_text(json.dumps({name: file_sha256(out / name) for name in FILES}, indent=1))
    return {"samples": len(records), "points": int(len(points)),
            "points_per_camera": float(len(points) / max(1, len(records) * len(CAMERAS))),
            "image_bytes": int(image_cursor)}


def cache_digest(folder: Path) -> dict[str, str]:
    """The content digest of a cache folder (``digest.json``); DataError when it is missing."""
    path = Path(folder) / DIGEST
    if not path.is_file():
        raise DataError(f"depth_gt cache file {path} is missing; run `dvc repro depth_gt`")
    return json.loads(path.read_text())


class Cache:
    """Read side of the cache (memory-mapped points and images)."""

    def __init__(self, folder: Path):
        folder = Path(folder)
        for name in FILES:
            if not (folder / name).is_file():
                raise DataError(f"depth_gt cache file {folder / name} is missing; run `dvc repro depth_gt`")
        self.folder = folder
        self.index = json.loads((folder / "index.json").read_text())
        self.samples = self.index["samples"]
        self.by_token = {s["token"]: i for i, s in enumerate(self.samples)}
        labels = np.load(folder / "labels.npz")
        self._bits, self.valid, self.label_shape = labels["bits"], labels["valid"], tuple(labels["shape"])
        self.points = np.load(folder / "points.npy", mmap_mode="r")
        self.offsets = np.load(folder / "offsets.npy")
        self._images = np.load(folder / "images.npy", mmap_mode="r")
        self.image_index = np.load(folder / "image_index.npy")

    def labels(self, i: int) -> np.ndarray:
        """(K, X, Y) uint8 labels of sample i."""
        k, x, y = self.label_shape
        return np.unpackbits(self._bits[i], axis=-1, count=y).reshape(k, x, y)

    def camera_points(self, i: int, cam: int) -> np.ndarray:
        return np.asarray(self.points[self.offsets[i, cam]:self.offsets[i, cam + 1]], dtype=np.float32)

    def image(self, i: int, cam: int) -> np.ndarray:
        """(h, w, 3) uint8 RGB image of sample i, camera cam, as stored (see image_scale); a
        read-only view into the memory map."""
        start, h, w = (int(v) for v in self.image_index[i, cam])
        return self._images[start:start + h * w * 3].reshape(h, w, 3)

    def scene_samples(self, scenes: set[str]) -> list[int]:
        return [i for i, s in enumerate(self.samples) if s["scene"] in scenes]
