"""Frames, transforms and projections used everywhere in dualcross.

Conventions (written down once, used everywhere):

* **ego frame**: x forward, y left, z up, metres, origin on the ground under the rear axle
  (nuScenes' convention). The ego frame of a *sample* is the ego pose at the key-frame LIDAR_TOP
  timestamp; BEV labels and the lift-splat grid live in it.
* **camera frame**: x right, y down, z forward (optical axis), metres.
* **image**: u right, v down, pixels; pixel (u, v) = (0, 0) is the *centre* of the top-left pixel.
* **global frame**: the map frame of the log's location, x east, y north, z up.
* ``a_T_b`` is a 4x4 homogeneous matrix mapping points from frame b to frame a, so
  ``global_T_cam = global_T_ego @ ego_T_cam``.
* Quaternions are (w, x, y, z), as in the nuScenes tables.
* BEV arrays are indexed ``[..., ix, iy]`` with ix along ego x (forward) and iy along ego y (left);
  cell ix covers ``[lower_x + ix * dx, lower_x + (ix + 1) * dx)`` (floor, not truncation).
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from pyquaternion import Quaternion

# Camera frame (x right, y down, z forward) -> a frame whose x is the optical axis, y left, z up.
_ROT_AXES_T_CAM = np.array([[0.0, 0.0, 1.0],
                            [-1.0, 0.0, 0.0],
                            [0.0, -1.0, 0.0]])


def yaw_quaternion(yaw: float) -> Quaternion:
    """Rotation about +z by ``yaw`` radians."""
    return Quaternion(axis=[0.0, 0.0, 1.0], angle=float(yaw))


def quaternion_yaw(q: Quaternion | list[float]) -> float:
    """Yaw (radians, about +z) of a rotation; for a pure-yaw rotation this inverts yaw_quaternion."""
    q = q if isinstance(q, Quaternion) else Quaternion(q)
    forward = q.rotation_matrix @ np.array([1.0, 0.0, 0.0])
    return float(np.arctan2(forward[1], forward[0]))


def transform_matrix(translation, rotation) -> np.ndarray:
    """4x4 ``a_T_b`` from the translation (3,) and rotation (Quaternion or wxyz) of frame b in frame a."""
    q = rotation if isinstance(rotation, Quaternion) else Quaternion(rotation)
    out = np.eye(4)
    out[:3, :3] = q.rotation_matrix
    out[:3, 3] = np.asarray(translation, dtype=float)
    return out


def invert(a_T_b: np.ndarray) -> np.ndarray:
    """Inverse of a rigid 4x4 transform (``b_T_a``)."""
    out = np.eye(4)
    rot = a_T_b[:3, :3]
    out[:3, :3] = rot.T
    out[:3, 3] = -rot.T @ a_T_b[:3, 3]
    return out


def camera_rotation(yaw: float, pitch: float = 0.0) -> Quaternion:
    """Rotation of a camera frame in the ego frame for an optical axis at ``yaw`` (left positive)
    and ``pitch`` (down positive), both radians."""
    rot = (yaw_quaternion(yaw).rotation_matrix
           @ Quaternion(axis=[0.0, 1.0, 0.0], angle=float(pitch)).rotation_matrix
           @ _ROT_AXES_T_CAM)
    return Quaternion(matrix=rot)


def apply(a_T_b: np.ndarray, points: np.ndarray) -> np.ndarray:
    """Map points (N, 3) from frame b to frame a."""
    return points @ a_T_b[:3, :3].T + a_T_b[:3, 3]


def project(intrinsic: np.ndarray, points_cam: np.ndarray) -> np.ndarray:
    """Pinhole projection of camera-frame points (N, 3) to (N, 3) = (u, v, depth), depth = z metres.

    Points with z <= 0 get non-finite u, v; callers mask on depth.
    """
    z = points_cam[:, 2]
    with np.errstate(divide="ignore", invalid="ignore"):
        uv = (points_cam @ intrinsic.T)[:, :2] / z[:, None]
    return np.concatenate([uv, z[:, None]], axis=1)


def scale_intrinsic(intrinsic: np.ndarray, scale: float) -> np.ndarray:
    """Intrinsics of the same camera after resizing the image by ``scale`` (pixel-centre convention)."""
    out = np.array(intrinsic, dtype=float)
    out[:2, :2] *= scale
    out[:2, 2] = (out[:2, 2] + 0.5) * scale - 0.5
    return out


def horizontal_fov(intrinsic: np.ndarray, width: int) -> float:
    """Horizontal field of view in radians."""
    return float(2.0 * np.arctan(width / (2.0 * intrinsic[0, 0])))


def feature_cell_centres(height: int, width: int, stride: int) -> tuple[np.ndarray, np.ndarray]:
    """Pixel coordinates (u of shape (W/stride,), v of shape (H/stride,)) of the stride-s feature
    cell centres. Feature cell (r, c) covers pixels ``[c*s, (c+1)*s) x [r*s, (r+1)*s)``; the same
    convention bins the LiDAR depth ground truth, so GT and frustum rays line up."""
    us = (np.arange(width // stride) + 0.5) * stride - 0.5
    vs = (np.arange(height // stride) + 0.5) * stride - 0.5
    return us, vs


@dataclass(frozen=True)
class BevGrid:
    """The BEV grid in the sample's ego frame. Bounds are [lower, upper, step] in metres."""

    xbound: tuple[float, float, float]
    ybound: tuple[float, float, float]
    zbound: tuple[float, float, float]

    @property
    def lower(self) -> np.ndarray:
        return np.array([self.xbound[0], self.ybound[0], self.zbound[0]])

    @property
    def step(self) -> np.ndarray:
        return np.array([self.xbound[2], self.ybound[2], self.zbound[2]])

    @property
    def shape(self) -> tuple[int, int, int]:
        """(nx, ny, nz) cell counts."""
        return tuple(int(round((b[1] - b[0]) / b[2])) for b in (self.xbound, self.ybound, self.zbound))

    def cell_of(self, points: np.ndarray) -> np.ndarray:
        """Integer cell (N, 3) of ego-frame points (N, 3), by floor; may lie outside the grid."""
        return np.floor((points - self.lower) / self.step).astype(np.int64)

    def cell_centre(self, cells: np.ndarray) -> np.ndarray:
        """Ego-frame centre (N, 3) of integer cells (N, 3)."""
        return self.lower + (np.asarray(cells) + 0.5) * self.step


def depth_planes(dbound: tuple[float, float, float]) -> np.ndarray:
    """Depth plane centres (D,), e.g. [4, 45, 1] -> 4, 5, ..., 44 (as LSS's arange)."""
    lo, hi, step = dbound
    return lo + step * np.arange(int(round((hi - lo) / step)))


def depth_bin(depth: np.ndarray, dbound: tuple[float, float, float]) -> np.ndarray:
    """Nearest depth plane index (int64) of depths in metres; -1 outside half a bin around the planes."""
    lo, hi, step = dbound
    n = int(round((hi - lo) / step))
    idx = np.floor((np.asarray(depth) - lo) / step + 0.5).astype(np.int64)
    idx[(idx < 0) | (idx >= n)] = -1
    return idx
