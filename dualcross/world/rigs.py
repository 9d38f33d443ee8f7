"""Sensor rigs: the nuScenes-like rig (six cameras, 32-beam LIDAR_TOP) and the Lyft-like one.

Camera values follow the nuScenes layout (positions, yaws, focal lengths at 1600x900); the
rendered images are scaled by ``world.image_scale`` and the intrinsics with them. The Lyft-like
rig differs in resolution (1920x1080), field of view, mounting height and LiDAR (64 beams);
``world.rig.severity`` moves it away from the nuScenes rig (0 = the same rig, 1 = Lyft-like).
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from dualcross.geometry import camera_rotation, scale_intrinsic, transform_matrix, yaw_quaternion

CAMERAS = ("CAM_FRONT_LEFT", "CAM_FRONT", "CAM_FRONT_RIGHT", "CAM_BACK_LEFT", "CAM_BACK", "CAM_BACK_RIGHT")


@dataclass(frozen=True)
class CameraSpec:
    channel: str
    width: int
    height: int
    intrinsic: np.ndarray          # (3, 3) at width x height
    translation: tuple[float, float, float]
    yaw: float                     # optical axis, radians, left positive
    pitch: float
    delay: float                   # s after the key-frame LiDAR timestamp

    @property
    def ego_T_cam(self) -> np.ndarray:
        return transform_matrix(self.translation, camera_rotation(self.yaw, self.pitch))

    @property
    def rotation(self):
        return camera_rotation(self.yaw, self.pitch)


@dataclass(frozen=True)
class LidarSpec:
    channel: str
    translation: tuple[float, float, float]
    yaw: float                     # sensor x axis in the ego frame (nuScenes' points right: -90 deg)
    elevations: np.ndarray         # (beams,) radians
    azimuth_step: float            # radians
    max_range: float

    @property
    def rotation(self):
        return yaw_quaternion(self.yaw)

    @property
    def ego_T_lidar(self) -> np.ndarray:
        return transform_matrix(self.translation, self.rotation)

    def directions(self) -> tuple[np.ndarray, np.ndarray]:
        """Unit ray directions (R, 3) in the sensor frame and their ring (beam) index (R,)."""
        az = np.arange(-np.pi, np.pi, self.azimuth_step)
        el, a = np.meshgrid(self.elevations, az, indexing="ij")
        dirs = np.stack([np.cos(el) * np.cos(a), np.cos(el) * np.sin(a), np.sin(el)], -1)
        ring = np.broadcast_to(np.arange(len(self.elevations))[:, None], el.shape)
        return dirs.reshape(-1, 3).astype(np.float32), ring.reshape(-1).astype(np.float32)


@dataclass(frozen=True)
class Rig:
    name: str                      # "nuscenes" or "lyft"
    cameras: tuple[CameraSpec, ...]
    lidar: LidarSpec


# channel: (x, y, z, yaw deg, fx, cx, cy, delay ms) at 1600 x 900, after the nuScenes calibration
_NUSCENES_CAMS = {
    "CAM_FRONT": (1.70, 0.02, 1.51, 0.0, 1266.4, 816.3, 491.5, 0.0),
    "CAM_FRONT_RIGHT": (1.55, -0.49, 1.49, -55.0, 1260.8, 808.0, 495.3, 8.0),
    "CAM_BACK_RIGHT": (1.05, -0.81, 1.56, -110.0, 1259.5, 807.3, 501.2, 17.0),
    "CAM_BACK": (0.03, 0.00, 1.57, 180.0, 809.2, 829.2, 481.8, 25.0),
    "CAM_BACK_LEFT": (1.04, 0.81, 1.56, 110.0, 1256.7, 792.1, 492.8, -17.0),
    "CAM_FRONT_LEFT": (1.52, 0.49, 1.51, 55.0, 1272.6, 826.6, 479.8, -8.0),
}
# the Lyft-like rig at 1920 x 1080: wider lenses and a taller roof rack
_LYFT_CAMS = {
    "CAM_FRONT": (1.45, 0.00, 1.86, 0.0, 1100.0, 960.0, 540.0, 0.0),
    "CAM_FRONT_RIGHT": (1.30, -0.55, 1.84, -60.0, 1050.0, 960.0, 540.0, 9.0),
    "CAM_BACK_RIGHT": (0.70, -0.78, 1.86, -125.0, 1050.0, 960.0, 540.0, 19.0),
    "CAM_BACK": (-0.30, 0.00, 1.88, 180.0, 700.0, 960.0, 540.0, 27.0),
    "CAM_BACK_LEFT": (0.70, 0.78, 1.86, 125.0, 1050.0, 960.0, 540.0, -19.0),
    "CAM_FRONT_LEFT": (1.30, 0.55, 1.84, 60.0, 1050.0, 960.0, 540.0, -9.0),
}


def _cameras(table, width, height, scale, pitch_deg) -> tuple[CameraSpec, ...]:
    out = []
    for channel in CAMERAS:
        x, y, z, yaw, f, cx, cy, delay = table[channel]
        k = np.array([[f, 0, cx], [0, f, cy], [0, 0, 1.0]])
        out.append(CameraSpec(channel, int(round(width * scale)), int(round(height * scale)),
                              scale_intrinsic(k, scale), (x, y, z), np.deg2rad(yaw),
                              np.deg2rad(pitch_deg), delay / 1000.0))
    return tuple(out)


def _mix(a, b, w):
    return a + (b - a) * w


def make_rig(dataset: str, image_scale: float, azimuth_step_deg: float, severity: float = 1.0) -> Rig:
    """The sensor rig of a dataset; the Lyft-like rig is blended from the nuScenes one by severity."""
    nus_lidar = LidarSpec("LIDAR_TOP", (0.94, 0.0, 1.84), -np.pi / 2,
                          np.deg2rad(np.linspace(-30.67, 10.67, 32)), np.deg2rad(azimuth_step_deg), 70.0)
    if dataset == "nuscenes":
        return Rig("nuscenes", _cameras(_NUSCENES_CAMS, 1600, 900, image_scale, 0.0), nus_lidar)
    if dataset != "lyft":
        raise ValueError(f"unknown rig {dataset!r}; expected 'nuscenes' or 'lyft'")
    w = float(severity)
    table = {}
    for ch in CAMERAS:
        n, l = np.array(_NUSCENES_CAMS[ch]), np.array(_LYFT_CAMS[ch])
        # focal lengths are compared at equal image width, so the field of view is what blends
        n_scaled = n.copy()
        n_scaled[4:7] = n[4:7] * (1920 / 1600)
        table[ch] = tuple(_mix(n_scaled, l, w))
    width = int(round(_mix(1920.0, 1920.0, w)))
    height = int(round(_mix(1080.0, 1080.0, w)))
    beams = int(round(_mix(32, 64, w)))
    lidar = LidarSpec("LIDAR_TOP", (_mix(0.94, 1.1, w), 0.0, _mix(1.84, 2.05, w)), _mix(-np.pi / 2, 0.0, w),
                      np.deg2rad(np.linspace(_mix(-30.67, -25.0, w), _mix(10.67, 10.0, w), beams)),
                      np.deg2rad(azimuth_step_deg), _mix(70.0, 90.0, w))
    return Rig("lyft", _cameras(table, width, height, image_scale, _mix(0.0, 2.0, w)), lidar)
