"""Per-domain statistics measured on the data on disk (through the devkits), showing that each
domain knob does what it claims: image brightness by illumination, LiDAR points per sweep and
near returns by weather, traffic side and centre-line colour by city.
"""
from __future__ import annotations

from collections import defaultdict

import cv2
import numpy as np

from dualcross.data.devkit import DriveData
from dualcross.data.labels import _lines, map_layers_ego
from dualcross.data.splits import domains_of
from dualcross.geometry import BevGrid, invert, project

NEAR_M = 3.0              # m; sensor-frame range below which a return counts as near (the ground starts at ~3.2 m)


def _mean(values) -> float | None:
    return float(np.mean(values)) if len(values) else None


def _divider_colour(data: DriveData, token: str, front) -> np.ndarray | None:
    """Mean RGB (3,) of the CAM_FRONT pixels on road-divider lines 6-30 m ahead."""
    grid = BevGrid((0.0, 40.0, 0.5), (-20.0, 20.0, 0.5), (-10.0, 10.0, 20.0))
    geoms = map_layers_ego(data, token, grid, ["road_divider"])
    pts = []
    for line in _lines(geoms["road_divider"]):
        for d in np.arange(0, line.length, 0.25):
            p = line.interpolate(d)
            if 6.0 < p.x < 30.0:
                pts.append((p.x, p.y, 0.0))
    if not pts:
        return None
    cam_T_ego = invert(front.ego_T_cam)
    pc = np.asarray(pts) @ cam_T_ego[:3, :3].T + cam_T_ego[:3, 3]
    uvd = project(front.intrinsic, pc)
    ok = (uvd[:, 2] > 1) & (uvd[:, 0] >= 0) & (uvd[:, 0] < front.width - 1) & (uvd[:, 1] >= 0) & (uvd[:, 1] < front.height - 1)
    if ok.sum() < 5:
        return None
    img = cv2.imread(str(data.path(front.filename)))[..., ::-1]
    return img[uvd[ok, 1].astype(int), uvd[ok, 0].astype(int)].mean(0)


def world_statistics(datasets: dict[str, DriveData], samples_per_scene: int = 2) -> dict:
    acc = defaultdict(list)
    for kind, data in datasets.items():
        for scene in data.scenes():
            dom = domains_of(scene)
            light = "night" if "night" in dom else "day"
            weather = "rain" if "rain" in dom else "dry"
            city = kind if kind == "lyft" else ("boston" if "boston" in dom else "singapore")
            for tok in data.sample_tokens(scene.token)[:samples_per_scene]:
                cams = data.cameras(tok)
                for cam in cams:
                    img = cv2.imread(str(data.path(cam.filename)), cv2.IMREAD_GRAYSCALE)
                    acc[f"brightness/{kind}/{light}"].append(img.mean())
                pts = data.keyframe_lidar(tok)
                rng = np.linalg.norm(pts[:, :3], axis=1)
                acc[f"lidar_points/{kind}/{weather}"].append(len(pts))
                acc[f"lidar_near_fraction/{kind}/{weather}"].append(float((rng < NEAR_M).mean()))
                movers = data.moving_vehicles(tok)
                rel = np.abs((movers[:, 2] + np.pi) % (2 * np.pi) - np.pi)
                oncoming = movers[rel > np.deg2rad(150)]
                if len(oncoming):
                    acc[f"oncoming_on_left/{city}"].append(float((oncoming[:, 1] > 0).mean()))
                if data.has_map() and light == "day" and weather == "dry":
                    colour = _divider_colour(data, tok, cams[1])
                    if colour is not None:
                        acc[f"centre_line_rgb/{city}"].append(colour)
    out = {}
    for key, values in sorted(acc.items()):
        if key.startswith("centre_line_rgb"):
            rgb = np.mean(values, 0)
            out[key] = [round(float(v), 1) for v in rgb]
            out[key.replace("centre_line_rgb", "centre_line_yellowness")] = round(float((rgb[0] + rgb[1]) / 2 - rgb[2]), 1)
        else:
            out[key] = round(_mean(values), 4)
        out[key.split("/")[0] + "_n/" + "/".join(key.split("/")[1:])] = len(values)
    return out
