"""LiDAR sweeps through the same ray caster as the cameras.

LiDAR is an active sensor, so night does not change it. Rain does, and more than it changes the
images (the paper's point): attenuation dropout that grows with range, range noise, a shorter
maximum range and spurious near returns from droplets.
"""
from __future__ import annotations

import numpy as np

from dualcross.world.camera import ground_material
from dualcross.world.raycast import Boxes, cast
from dualcross.world.rigs import LidarSpec
from dualcross.world.scenery import GROUND_LANE_PAINT, GROUND_ROAD_PAINT, GROUND_SIDEWALK, GROUND_ZEBRA

_GROUND_REFLECT = np.array([0.12, 0.06, 0.15, 0.7, 0.7, 0.7, 0.1, 0.1], np.float32)
_GROUND_REFLECT[[GROUND_ROAD_PAINT, GROUND_LANE_PAINT, GROUND_ZEBRA]] = 0.7
_GROUND_REFLECT[GROUND_SIDEWALK] = 0.15


def sweep(spec: LidarSpec, global_T_lidar: np.ndarray, boxes: Boxes, ground: np.ndarray,
          rain: float, rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray]:
    """One sweep. Returns points (P, 5) float32 in the sensor frame (x, y, z, intensity 0-255,
    ring) and, per box, the number of returned points that hit it (M,)."""
    dirs_s, ring = spec.directions()
    dirs = dirs_s @ global_T_lidar[:3, :3].T.astype(np.float32)
    origin = global_T_lidar[:3, 3].astype(np.float32)
    max_range = spec.max_range * (1.0 - 0.2 * min(rain, 2.0))
    hits = cast(origin, dirs, boxes, max_range)
    keep = np.isfinite(hits.t)
    refl = np.zeros(len(hits.t), np.float32)
    refl[hits.ground] = _GROUND_REFLECT[ground_material(ground, hits.point[hits.ground, :2])]
    on_box = hits.box >= 0
    refl[on_box] = boxes.reflect[hits.box[on_box]]
    cos = np.abs((hits.normal * dirs).sum(1))
    rng_t = hits.t.copy()
    if rain > 0:
        attenuation = 1.0 - np.exp(-2 * 0.006 * rain * np.where(keep, hits.t, 0))
        keep &= rng.random(len(keep)) > (0.12 * rain + attenuation)
        rng_t = rng_t + rng.normal(0, 0.02 + 0.05 * rain, len(rng_t)).astype(np.float32)
    intensity = 255.0 * refl * (0.3 + 0.7 * cos) * rng.uniform(0.85, 1.15, len(refl))
    pts = dirs_s * np.where(keep, rng_t, 0.0)[:, None]
    out = [np.concatenate([pts[keep], intensity[keep, None], ring[keep, None]], 1)]
    if rain > 0:
        # droplet returns: a few percent of all beams report something within a few metres
        near = rng.random(len(dirs_s)) < 0.06 * rain
        r = np.minimum(rng.exponential(1.5, near.sum()) + 0.4, 9.0)
        out.append(np.concatenate([dirs_s[near] * r[:, None], rng.uniform(0, 8, (near.sum(), 1)),
                                   ring[near, None]], 1))
    counts = np.bincount(hits.box[keep & on_box], minlength=len(boxes)) if len(boxes) else np.zeros(0, np.int64)
    return np.concatenate(out).astype(np.float32), counts
