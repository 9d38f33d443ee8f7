"""Which datasets a run reads: the synthetic world's two datasets, or real nuScenes / Lyft.

The ``world`` stage writes ``manifest.json`` in its output folder; every later stage opens the
datasets through it. For real data the manifest is a small pointer (the roots as params give
them, version, table sizes), so DVC depends on it instead of a million raw files; a relative
real-data root is relative to the repository root (the stages' working directory).
"""
from __future__ import annotations

import json
from pathlib import Path

from dualcross.config import SourceConfig
from dualcross.data.devkit import DataError, DriveData
from dualcross.world.generate import NUSCENES_VERSION

MANIFEST = "manifest.json"


def synthetic_manifest(world_dir: Path) -> dict:
    return {"kind": "synthetic",
            "nuscenes": {"root": "nuscenes", "version": NUSCENES_VERSION},
            "lyft": {"root": "lyft", "json": "data"}}


def real_manifest(cfg: SourceConfig) -> dict:
    """Pointer manifest for real data; fails naming the missing folder or table."""
    out: dict = {"kind": "real"}
    if cfg.nuscenes_root:
        tables = Path(cfg.nuscenes_root) / cfg.nuscenes_version
        if not tables.is_dir():
            raise DataError(f"source.nuscenes_root/nuscenes_version: {tables} does not exist")
        out["nuscenes"] = {"root": cfg.nuscenes_root, "version": cfg.nuscenes_version,
                           "tables": {p.name: p.stat().st_size for p in sorted(tables.glob("*.json"))}}
    if cfg.lyft_root:
        tables = Path(cfg.lyft_root) / cfg.lyft_json
        if not tables.is_dir():
            raise DataError(f"source.lyft_root/lyft_json: {tables} does not exist")
        out["lyft"] = {"root": cfg.lyft_root, "json": cfg.lyft_json,
                       "tables": {p.name: p.stat().st_size for p in sorted(tables.glob("*.json"))}}
    if "nuscenes" not in out and "lyft" not in out:
        raise DataError("source.dataset is real but neither source.nuscenes_root nor source.lyft_root is set")
    return out


def write_manifest(world_dir: Path, manifest: dict):
    world_dir.mkdir(parents=True, exist_ok=True)
    (world_dir / MANIFEST).write_text(json.dumps(manifest, indent=2))


def open_datasets(world_dir: Path) -> dict[str, DriveData]:
    """{'nuscenes': DriveData, 'lyft': DriveData} for the datasets the manifest names."""
    world_dir = Path(world_dir)
    f = world_dir / MANIFEST
    if not f.is_file():
        raise DataError(f"{f} is missing; run the `world` stage first (dvc repro world)")
    manifest = json.loads(f.read_text())
    out = {}
    for kind in ("nuscenes", "lyft"):
        if kind not in manifest:
            continue
        entry = manifest[kind]
        root = Path(entry["root"])
        if not root.is_absolute() and manifest["kind"] == "synthetic":
            root = world_dir / root
        if not root.exists() and manifest["kind"] == "synthetic":
            continue                     # a world without scenes of this dataset
        out[kind] = DriveData(kind, root, version=entry.get("version", ""), json_path=entry.get("json", ""))
    return out
