"""Reading nuScenes-format and Lyft-format data through their devkits (the only module that does).

The synthetic world and the real datasets go through exactly this code. Frames: the *sample ego
frame* is the ego pose at the key-frame LIDAR_TOP timestamp (see dualcross.geometry).
"""
from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np
from pyquaternion import Quaternion

from dualcross.data.splits import SceneInfo
from dualcross.geometry import invert, transform_matrix

CAMERAS = ("CAM_FRONT_LEFT", "CAM_FRONT", "CAM_FRONT_RIGHT", "CAM_BACK_LEFT", "CAM_BACK", "CAM_BACK_RIGHT")
# Vehicle categories (docs/official-code.md §1): every nuScenes vehicle.*; LSS's Lyft vehicle set.
LYFT_VEHICLES = {"car", "bus", "truck", "other_vehicle", "bicycle"}


class DataError(FileNotFoundError):
    """A dataset file or table is missing or malformed; the message names it."""


@dataclass
class CameraRecord:
    channel: str
    filename: str                 # relative to the data root
    intrinsic: np.ndarray         # (3, 3)
    ego_T_cam: np.ndarray         # (4, 4) camera -> *sample* ego frame (ego motion to camera time included)
    width: int
    height: int


class DriveData:
    """One dataset on disk. ``kind`` is 'nuscenes' (NuScenes + NuScenesMap) or 'lyft' (LyftDataset)."""

    def __init__(self, kind: str, root: str | Path, version: str = "", json_path: str = "", verbose: bool = False):
        self.kind = kind
        self.root = Path(root)
        self.version = version
        if not self.root.is_dir():
            raise DataError(f"{kind} data root {self.root} does not exist")
        if kind == "nuscenes":
            from nuscenes.nuscenes import NuScenes
            table_dir = self.root / version
            if not table_dir.is_dir():
                raise DataError(f"nuScenes tables folder {table_dir} does not exist (version {version!r})")
            self._check_tables(table_dir)
            self.db = self._load(lambda: NuScenes(version=version, dataroot=str(self.root), verbose=verbose),
                                 table_dir)
        elif kind == "lyft":
            from lyft_dataset_sdk.lyftdataset import LyftDataset
            table_dir = self.root / json_path
            if not table_dir.is_dir():
                raise DataError(f"Lyft json folder {table_dir} does not exist")
            self._check_tables(table_dir)
            self.db = self._load(lambda: LyftDataset(data_path=str(self.root), json_path=str(table_dir),
                                                     verbose=verbose), table_dir)
        else:
            raise ValueError(f"unknown dataset kind {kind!r}; expected 'nuscenes' or 'lyft'")
        self._maps: dict = {}

    @staticmethod
    def _load(build, folder: Path):
        """Build the devkit's dataset object; a malformed table (the devkits' json.load names no
        file) is reported by name."""
        import json
        try:
            return build()
        except ValueError as err:            # json.JSONDecodeError is a ValueError
            for path in sorted(folder.glob("*.json")):
                try:
                    json.loads(path.read_text())
                except ValueError as bad:
                    raise DataError(f"table {path} is not valid JSON (truncated or damaged?): {bad}") from err
            raise

    @staticmethod
    def _check_tables(folder: Path):
        from dualcross.world.tables import TABLES
        for name in TABLES:
            if name in ("instance", "sample_annotation") and not (folder / f"{name}.json").exists():
                continue          # Lyft's test split has no annotations
            if not (folder / f"{name}.json").is_file():
                raise DataError(f"table {folder / (name + '.json')} is missing")

    def path(self, filename: str) -> Path:
        """The file of a sample_data record; Lyft's release keeps 'images/x' under 'train_images/x'."""
        p = self.root / filename
        if p.exists():
            return p
        alt = self.root / ("train_" + filename)
        if self.kind == "lyft" and alt.exists():
            return alt
        raise DataError(f"{self.kind} file {p} is missing")

    def scenes(self) -> list[SceneInfo]:
        out = []
        for scene in self.db.scene:
            log = self.db.get("log", scene["log_token"])
            out.append(SceneInfo(scene["name"], scene.get("description", ""), log["location"], self.kind,
                                 scene["token"]))
        return out

    def sample_tokens(self, scene_token: str) -> list[str]:
        scene = self.db.get("scene", scene_token)
        tokens, tok = [], scene["first_sample_token"]
        while tok:
            tokens.append(tok)
            tok = self.db.get("sample", tok)["next"]
        return tokens

    def global_T_ego(self, sample_token: str) -> np.ndarray:
        sd = self.db.get("sample_data", self.db.get("sample", sample_token)["data"]["LIDAR_TOP"])
        pose = self.db.get("ego_pose", sd["ego_pose_token"])
        return transform_matrix(pose["translation"], pose["rotation"])

    def cameras(self, sample_token: str) -> list[CameraRecord]:
        sample = self.db.get("sample", sample_token)
        ego_T_global = invert(self.global_T_ego(sample_token))
        out = []
        for channel in CAMERAS:
            if channel not in sample["data"]:
                raise DataError(f"sample {sample_token} has no {channel} image")
            sd = self.db.get("sample_data", sample["data"][channel])
            cs = self.db.get("calibrated_sensor", sd["calibrated_sensor_token"])
            pose = self.db.get("ego_pose", sd["ego_pose_token"])
            ego_T_cam = ego_T_global @ transform_matrix(pose["translation"], pose["rotation"]) @ \
                transform_matrix(cs["translation"], cs["rotation"])
            out.append(CameraRecord(channel, sd["filename"], np.asarray(cs["camera_intrinsic"], float),
                                    ego_T_cam, int(sd["width"]), int(sd["height"])))
        return out

    def lidar_ego(self, sample_token: str, nsweeps: int, min_distance: float) -> np.ndarray:
        """Aggregated LiDAR points (P, 3) in the sample ego frame, with the devkit's multi-sweep
        ego-motion compensation and close-point removal (in each sweep's sensor frame)."""
        sample = self.db.get("sample", sample_token)
        sd = self.db.get("sample_data", sample["data"]["LIDAR_TOP"])
        try:
            pc = self._lidar_cls().from_file_multisweep(self.db, sample, "LIDAR_TOP", "LIDAR_TOP",
                                                        nsweeps=nsweeps, min_distance=min_distance) \
                if self.kind == "nuscenes" else \
                self._lidar_cls().from_file_multisweep(self.db, sample, "LIDAR_TOP", "LIDAR_TOP",
                                                       num_sweeps=nsweeps, min_distance=min_distance)
        except (FileNotFoundError, ValueError) as err:
            raise DataError(f"LiDAR of sample {sample_token} ({sd['filename']}): {err}") from err
        points = pc[0].points[:3].T                                             # (P, 3) sensor frame
        cs = self.db.get("calibrated_sensor", sd["calibrated_sensor_token"])
        ego_T_lidar = transform_matrix(cs["translation"], cs["rotation"])
        return points @ ego_T_lidar[:3, :3].T + ego_T_lidar[:3, 3]

    def lidar_files(self, sample_token: str, nsweeps: int) -> list[Path]:
        """The files of the key-frame LIDAR_TOP sweep and up to ``nsweeps - 1`` sweeps before it
        (what lidar_ego aggregates), key frame first."""
        sd = self.db.get("sample_data", self.db.get("sample", sample_token)["data"]["LIDAR_TOP"])
        out = []
        while sd is not None and len(out) < nsweeps:
            out.append(self.path(sd["filename"]))
            sd = self.db.get("sample_data", sd["prev"]) if sd["prev"] else None
        return out

    def _lidar_cls(self):
        if self.kind == "nuscenes":
            from nuscenes.utils.data_classes import LidarPointCloud
        else:
            from lyft_dataset_sdk.utils.data_classes import LidarPointCloud
        return LidarPointCloud

    def vehicle_footprints(self, sample_token: str) -> list[np.ndarray]:
        """Bottom corners (4, 2) in the sample ego frame of every vehicle annotation."""
        sample = self.db.get("sample", sample_token)
        ego = self.global_T_ego(sample_token)
        translation, rotation = ego[:3, 3], Quaternion(matrix=ego[:3, :3])
        out = []
        for tok in sample["anns"]:
            ann = self.db.get("sample_annotation", tok)
            name = ann["category_name"]
            if not (name.startswith("vehicle.") if self.kind == "nuscenes" else name in LYFT_VEHICLES):
                continue
            box = self.db.get_box(tok)
            box.translate(-translation)
            box.rotate(rotation.inverse)
            out.append(box.bottom_corners()[:2].T)
        return out

    def keyframe_lidar(self, sample_token: str) -> np.ndarray:
        """The key-frame LIDAR_TOP sweep (P, 4) in its sensor frame (x, y, z, intensity)."""
        sd = self.db.get("sample_data", self.db.get("sample", sample_token)["data"]["LIDAR_TOP"])
        path = self.path(sd["filename"])         # nuScenes wants a str, Lyft a Path
        return self._lidar_cls().from_file(str(path) if self.kind == "nuscenes" else path).points.T

    def moving_vehicles(self, sample_token: str) -> np.ndarray:
        """(V, 3) ego-frame x, y and heading (rad, relative to the ego) of moving vehicles."""
        ego = self.global_T_ego(sample_token)
        translation, rotation = ego[:3, 3], Quaternion(matrix=ego[:3, :3])
        out = []
        for tok in self.db.get("sample", sample_token)["anns"]:
            ann = self.db.get("sample_annotation", tok)
            names = [self.db.get("attribute", a)["name"] for a in ann["attribute_tokens"]]
            if not any(n in ("vehicle.moving", "object_action_driving_straight_forward") for n in names):
                continue
            box = self.db.get_box(tok)
            box.translate(-translation)
            box.rotate(rotation.inverse)
            forward = box.orientation.rotation_matrix[:, 0]
            out.append((box.center[0], box.center[1], np.arctan2(forward[1], forward[0])))
        return np.asarray(out, float).reshape(-1, 3)

    def has_map(self) -> bool:
        return self.kind == "nuscenes" and (self.root / "maps" / "expansion").is_dir()

    def map_api(self, location: str):
        """The NuScenesMap of a location (loaded once), or None for Lyft (raster map only)."""
        if not self.has_map():
            return None
        if location not in self._maps:
            from nuscenes.map_expansion.map_api import NuScenesMap
            f = self.root / "maps" / "expansion" / f"{location}.json"
            if not f.is_file():
                raise DataError(f"map expansion {f} is missing (install the nuScenes map expansion)")
            self._maps[location] = NuScenesMap(dataroot=str(self.root), map_name=location)
        return self._maps[location]

    def location(self, sample_token: str) -> str:
        scene = self.db.get("scene", self.db.get("sample", sample_token)["scene_token"])
        return self.db.get("log", scene["log_token"])["location"]


OFFICIAL_SPLITS = {"v1.0-trainval": ("train", "val"), "v1.0-mini": ("mini_train", "mini_val")}


def official_nuscenes_split(version: str = "v1.0-trainval") -> dict[str, list[str]]:
    """The devkit's official train/val scene names of a nuScenes version: 700/150 for
    v1.0-trainval, the 8/2 mini_train/mini_val for v1.0-mini."""
    from nuscenes.utils.splits import create_splits_scenes
    if version not in OFFICIAL_SPLITS:
        raise DataError(f"source.nuscenes_version: {version!r} has no official train/val split in the devkit; "
                        f"expected one of {sorted(OFFICIAL_SPLITS)}")
    train, val = OFFICIAL_SPLITS[version]
    splits = create_splits_scenes(verbose=False)
    return {"train": list(splits[train]), "val": list(splits[val])}
