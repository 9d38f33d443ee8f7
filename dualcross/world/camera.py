"""Camera rendering: ray cast, shade, then the illumination and weather effects of the domain.

Night: dark ambient, street lamps and vehicle lights as light sources and bright spots, sensor
gain with noise, lower contrast. Rain: overcast light, wet road with mirrored reflections,
streaks, lens droplets, blur and lower contrast. LiDAR is not touched here (see lidar.py).
"""
from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np

from dualcross.geometry import invert
from dualcross.world.raycast import BUILDING, CANOPY, LAMP, PEDESTRIAN, VEHICLE, Boxes, Hits, cast
from dualcross.world.scenery import (GROUND_ASPHALT, GROUND_LANE_PAINT, GROUND_ROAD_PAINT,
                                     GROUND_SIDEWALK, GROUND_ZEBRA, RASTER_RES)
from dualcross.world.styles import CityStyle


@dataclass
class Lighting:
    """The light of one frame (global frame)."""

    night: float                    # 0 day .. 1 full night (severity-scaled)
    rain: float                     # 0 dry .. 1 calibrated rain
    sun: np.ndarray                 # (3,) unit vector towards the sun
    lights: np.ndarray              # (L, 3) point-light positions
    light_rgb: np.ndarray           # (L, 3) colour * intensity
    light_dir: np.ndarray           # (L, 3) spot direction, zeros for omni lights
    spots: np.ndarray               # (S, 3) visible emitters drawn as glowing dots
    spot_rgb: np.ndarray            # (S, 3)


def ground_palette(style: CityStyle) -> np.ndarray:
    pal = np.zeros((8, 3), np.float32)
    pal[0] = style.ground_rgb
    pal[GROUND_ASPHALT] = style.asphalt_rgb
    pal[GROUND_SIDEWALK] = style.sidewalk_rgb
    pal[GROUND_ROAD_PAINT] = style.road_divider_rgb
    pal[GROUND_LANE_PAINT] = style.lane_divider_rgb
    pal[GROUND_ZEBRA] = (0.9, 0.9, 0.9)
    return pal


def ground_material(ground: np.ndarray, xy: np.ndarray) -> np.ndarray:
    """Material id (N,) of global points (N, 2); outside the raster it is grass (0)."""
    r = np.floor(xy[:, 1] / RASTER_RES).astype(np.int64)
    c = np.floor(xy[:, 0] / RASTER_RES).astype(np.int64)
    ok = (r >= 0) & (r < ground.shape[0]) & (c >= 0) & (c < ground.shape[1])
    out = np.zeros(len(xy), np.uint8)
    out[ok] = ground[r[ok], c[ok]]
    return out


_NOISE = np.random.default_rng(12345).uniform(-1, 1, (256, 256)).astype(np.float32)


def _albedo(hits: Hits, boxes: Boxes, ground: np.ndarray, palette: np.ndarray, night: float):
    """Base colour (R, 3) and emitted light (R, 3) of every hit."""
    n = len(hits.t)
    rgb = np.zeros((n, 3), np.float32)
    emit = np.zeros((n, 3), np.float32)
    g = hits.ground
    mat = ground_material(ground, hits.point[g, :2])
    tex = _NOISE[(hits.point[g, 1] / 0.1).astype(np.int64) % 256, (hits.point[g, 0] / 0.1).astype(np.int64) % 256]
    rgb[g] = palette[mat] * (1.0 + 0.07 * tex[:, None])
    b = hits.box >= 0
    if b.any():
        idx = hits.box[b]
        kind = boxes.kind[idx]
        base = boxes.rgb[idx].copy()
        h = boxes.size[idx, 2]
        zrel = hits.local[b, 2] / h + 0.5
        side = np.abs(hits.normal[b, 2]) < 0.5
        veh = kind == VEHICLE
        glass = veh & side & (zrel > 0.55) & (zrel < 0.9)
        base[glass] = (0.10, 0.12, 0.16)
        base[veh & side & (zrel < 0.2)] *= 0.25
        ped = kind == PEDESTRIAN
        base[ped & (zrel > 0.86)] = (0.80, 0.62, 0.50)
        base[ped & (zrel < 0.47)] = (0.12, 0.12, 0.16)
        bld = (kind == BUILDING) & side
        along = np.where(np.abs(hits.local[b, 0]) * 2 < boxes.size[idx, 0] - 0.01,
                         hits.local[b, 0], hits.local[b, 1])
        z = hits.point[b, 2]
        window = bld & ((along % 3.0) > 0.8) & ((along % 3.0) < 2.2) & ((z % 3.4) > 1.0) & ((z % 3.4) < 2.4) & (z > 2.0)
        base[window] = (0.12, 0.14, 0.19)
        cell = (np.floor(along / 3.0) * 7 + np.floor(z / 3.4) * 13 + idx * 31).astype(np.int64)
        lit = window & ((cell * 2654435761) % 100 < 30)
        e = np.zeros_like(base)
        e[lit] = np.array([1.0, 0.82, 0.5]) * 0.55 * night
        lamp_bottom = (kind == LAMP) & (hits.normal[b, 2] < -0.5)
        e[lamp_bottom] = np.array([1.0, 0.9, 0.7]) * 3.0 * night
        canopy = kind == CANOPY
        tex_b = _NOISE[(hits.point[b, 2] * 9).astype(np.int64) % 256, (hits.point[b, 0] * 9 + hits.point[b, 1] * 5).astype(np.int64) % 256]
        base[canopy] *= (1.0 + 0.35 * tex_b[canopy, None])
        rgb[b] = base
        emit[b] = e
    return rgb, emit


def _shade(hits: Hits, boxes: Boxes, ground, palette, light: Lighting, sky_rgb, haze) -> np.ndarray:
    rgb, emit = _albedo(hits, boxes, ground, palette, light.night)
    day = 1.0 - light.night
    overcast = light.rain
    ambient = (0.42 + 0.25 * overcast) * day + 0.025 * light.night
    diffuse = (0.72 * (1 - 0.75 * overcast)) * day
    lambert = np.clip(hits.normal @ light.sun, 0, None)
    shade = ambient + diffuse * lambert
    out = rgb * shade[:, None]
    if len(light.lights):
        out += rgb * _point_lights(hits, light)
    out += emit
    hit = np.isfinite(hits.t)
    fog = np.exp(-haze * (1 + 2.5 * light.rain) * np.where(hit, hits.t, 0.0))[:, None]
    sky = np.asarray(sky_rgb, np.float32) * (day * (1 - 0.3 * light.rain)) + np.array([0.02, 0.025, 0.045]) * light.night
    sky = sky + light.rain * day * np.array([0.16, 0.14, 0.10], np.float32)
    out = np.where(hit[:, None], out * fog + sky[None, :] * (1 - fog), sky[None, :])
    return out.astype(np.float32)


def _point_lights(hits: Hits, light: Lighting, max_lights: int = 12) -> np.ndarray:
    """Sum over lights of colour * cos / (1 + d^2 / r0^2) * spot falloff, (R, 3).

    Only the ``max_lights`` lights nearest to the hits' centre are evaluated; the falloff makes
    the others negligible."""
    out = np.zeros((len(hits.t), 3), np.float32)
    hit = np.nonzero(np.isfinite(hits.t) & (hits.t < 60.0))[0]
    if not len(hit) or not len(light.lights):
        return out
    p = hits.point[hit]                                                      # (P, 3)
    centre = p.mean(0)
    order = np.argsort(np.linalg.norm(light.lights - centre, axis=1))[:max_lights]
    lights, colours, dirs = light.lights[order], light.light_rgb[order], light.light_dir[order]
    vec = lights[None, :, :] - p[:, None, :]                                 # (P, L, 3)
    dist2 = np.einsum("plk,plk->pl", vec, vec) + 1e-6                       # (P, L)
    inv = 1.0 / np.sqrt(dist2)
    cos = np.clip(np.einsum("plk,pk->pl", vec, hits.normal[hit]) * inv, 0, None)
    spot = np.einsum("plk,lk->pl", vec, dirs) * -inv                         # cos to the spot axis
    has_dir = np.any(dirs != 0, axis=1)
    w = cos / (1.0 + dist2 / 36.0) * np.where(has_dir[None, :], np.clip(spot, 0, None) ** 6, 1.0)
    out[hit] = w.astype(np.float32) @ colours
    return out


def render(origin: np.ndarray, dirs: np.ndarray, boxes: Boxes, ground: np.ndarray, style: CityStyle,
           light: Lighting, max_range: float = 150.0) -> tuple[np.ndarray, Hits]:
    """Linear RGB (R, 3) of rays from ``origin``, with wet-road reflections in rain."""
    palette = ground_palette(style)
    hits = cast(origin, dirs, boxes, max_range)
    rgb = _shade(hits, boxes, ground, palette, light, style.sky_rgb, style.haze)
    if light.rain > 0:
        wet = hits.ground & np.isin(ground_material(ground, hits.point[:, :2]),
                                    (GROUND_ASPHALT, GROUND_ROAD_PAINT, GROUND_LANE_PAINT, GROUND_ZEBRA))
        if wet.any():
            # the reflection of a ground hit is the ray from the camera mirrored in z = 0
            mirror_o = origin * np.array([1, 1, -1], np.float32)
            mirror_d = dirs[wet] * np.array([1, 1, -1], np.float32)
            refl_hits = cast(mirror_o, mirror_d, boxes, max_range, ground=False)
            refl = _shade(refl_hits, boxes, ground, palette, light, style.sky_rgb, style.haze)
            k = 0.45 * min(light.rain, 1.5)
            rgb[wet] = rgb[wet] * (1 - 0.35 * k) + refl * k
    return rgb, hits


def pixel_directions(intrinsic: np.ndarray, width: int, height: int) -> np.ndarray:
    """Unit directions (H*W, 3) in the camera frame of every pixel centre."""
    u, v = np.meshgrid(np.arange(width, dtype=np.float64), np.arange(height, dtype=np.float64))
    pix = np.stack([u, v, np.ones_like(u)], -1).reshape(-1, 3)                # (H*W, 3)
    d = pix @ np.linalg.inv(intrinsic).T
    return (d / np.linalg.norm(d, axis=1, keepdims=True)).astype(np.float32)


def camera_rays(cam_dirs: np.ndarray, global_T_cam: np.ndarray):
    """Origin (3,) and unit directions (H*W, 3) in the global frame for camera-frame ``cam_dirs``."""
    return global_T_cam[:3, 3].astype(np.float32), cam_dirs @ global_T_cam[:3, :3].T.astype(np.float32)


def _spots(img: np.ndarray, intrinsic, global_T_cam, depth: np.ndarray, light: Lighting, scale: float):
    """Draw glowing dots of visible emitters (lamps, head/tail lights) with a depth test."""
    if not len(light.spots):
        return img
    cam_T_global = invert(global_T_cam)
    pc = light.spots @ cam_T_global[:3, :3].T + cam_T_global[:3, 3]
    h, w = depth.shape
    layer = np.zeros_like(img)
    for p, col in zip(pc, light.spot_rgb):
        if p[2] < 0.5:
            continue
        u, v = (intrinsic @ p)[:2] / p[2]
        if not (0 <= u < w and 0 <= v < h):
            continue
        if depth[int(v), int(u)] < p[2] - 1.0:
            continue
        radius = max(1, int(round(scale * 60.0 / p[2])))
        cv2.circle(layer, (int(u), int(v)), radius, tuple(float(c) for c in col), -1)
    glow = cv2.GaussianBlur(layer, (0, 0), max(1.0, 3.0 * scale * 10))
    return img + layer + 1.5 * glow


def finish(rgb: np.ndarray, hits: Hits, width: int, height: int, intrinsic, global_T_cam,
           light: Lighting, rng: np.random.Generator) -> np.ndarray:
    """From linear colours (H*W, 3) to the final uint8 image (H, W, 3) with the domain effects."""
    img = rgb.reshape(height, width, 3)
    depth = np.where(np.isfinite(hits.t), hits.t, 1e4).reshape(height, width)
    scale = width / 1600.0
    img = _spots(img, intrinsic, global_T_cam, depth, light, scale)
    if light.night > 0:
        gain = 1.0 + 0.5 * light.night
        img = img * gain
        img = img * (1 - 0.3 * light.night) + 0.035 * light.night      # lifted black, low contrast
    if light.rain > 0:
        img = _rain(img, light.rain, rng, scale)
    sigma = 0.008 + 0.045 * light.night
    img = img + rng.normal(0, sigma, img.shape).astype(np.float32)
    img = np.clip(img, 0, 1) ** (1 / 1.15)
    return (img * 255 + 0.5).astype(np.uint8)


def _rain(img: np.ndarray, rain: float, rng: np.random.Generator, scale: float) -> np.ndarray:
    h, w, _ = img.shape
    img = cv2.GaussianBlur(img, (0, 0), 0.4 + 0.9 * rain * max(scale / 0.22, 0.5))
    mean = img.mean(axis=(0, 1), keepdims=True)
    img = img * (1 - 0.22 * rain) + mean * 0.22 * rain
    streaks = np.zeros((h, w), np.float32)
    for _ in range(int(0.004 * rain * h * w)):
        x, y = rng.integers(0, w), rng.integers(0, h)
        length = rng.uniform(6, 18) * max(scale / 0.22, 0.4)
        dx = length * 0.15
        cv2.line(streaks, (int(x), int(y)), (int(x + dx), int(y + length)), float(rng.uniform(0.3, 1.0)), 1)
    img = img + 0.22 * rain * streaks[..., None]
    blurred = cv2.GaussianBlur(img, (0, 0), 4.0 * max(scale / 0.22, 0.5))
    for _ in range(rng.poisson(5 * rain)):
        mask = np.zeros((h, w), np.float32)
        r = int(rng.uniform(0.02, 0.06) * w)
        cv2.circle(mask, (int(rng.integers(0, w)), int(rng.integers(0, h))), r, 1.0, -1)
        mask = cv2.GaussianBlur(mask, (0, 0), max(1.0, r / 3))[..., None]
        img = img * (1 - mask) + (blurred * 1.05 + 0.03) * mask
    return img
