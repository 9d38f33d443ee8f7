"""A location's static world: the ground material raster and the scenery boxes.

The ground raster is indexed ``[row, col] = [floor(y / res), floor(x / res)]`` in the global
frame (rows grow with y, north). Materials: see ``GROUND_*``. Dashes, double lines and zebra
stripes exist only here (what a camera sees); the map layers keep whole divider lines.
"""
from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np
from shapely import ops
from shapely.geometry import LineString

from dualcross.world.raycast import BUILDING, CANOPY, LAMP, POLE, TRUNK, Boxes
from dualcross.world.roads import RoadNetwork

GROUND_GRASS, GROUND_ASPHALT, GROUND_SIDEWALK, GROUND_ROAD_PAINT, GROUND_LANE_PAINT, GROUND_ZEBRA = range(6)
RASTER_RES = 0.1  # m per pixel


@dataclass
class Scenery:
    network: RoadNetwork
    ground: np.ndarray          # (H, W) uint8 material, RASTER_RES m/px
    boxes: Boxes                # buildings, trees, poles, lamp heads
    lamps: np.ndarray           # (L, 3) global positions of the street-lamp light sources


def _px(coords, res: float) -> np.ndarray:
    return np.round(np.asarray(coords)[:, :2] / res).astype(np.int32)


def _fill(img, polys, value, res):
    for poly in polys:
        for part in getattr(poly, "geoms", [poly]):
            if part.is_empty:
                continue
            cv2.fillPoly(img, [_px(part.exterior.coords, res)], int(value))
            for hole in part.interiors:
                cv2.fillPoly(img, [_px(hole.coords, res)], 0)


def _lines(img, lines, value, width_m, res):
    thick = max(1, int(round(width_m / res)))
    for line in lines:
        for part in getattr(line, "geoms", [line]):
            if part.length > 0:
                cv2.polylines(img, [_px(part.coords, res)], False, int(value), thick)


def _dashes(line: LineString, dash: float, gap: float) -> list[LineString]:
    out, s = [], 0.0
    while s < line.length:
        out.append(ops.substring(line, s, min(s + dash, line.length)))
        s += dash + gap
    return out


def rasterize_ground(net: RoadNetwork, res: float = RASTER_RES) -> np.ndarray:
    n = int(np.ceil(net.size / res))
    img = np.zeros((n, n), np.uint8)
    _fill(img, net.walkways, GROUND_SIDEWALK, res)
    _fill(img, [net.drivable], GROUND_ASPHALT, res)
    style = net.style
    double = style.road_divider_rgb[2] < 0.5      # yellow centre lines are painted double
    for line in net.road_dividers:
        offsets = (0.12, -0.12) if double else (0.0,)
        _lines(img, [line.offset_curve(o) for o in offsets], GROUND_ROAD_PAINT, 0.12, res)
    for line in net.lane_dividers:
        _lines(img, _dashes(line, *style.dash), GROUND_LANE_PAINT, 0.15, res)
    _lines(img, net.edge_lines, GROUND_LANE_PAINT, 0.15, res)
    for poly in net.crossings:
        img_cross = np.zeros_like(img)
        _fill(img_cross, [poly], 1, res)
        # zebra stripes along the road: a stripe pattern in the crossing's own frame is costly,
        # so stripes run along the global axis nearest to the crossing's long side
        minx, miny, maxx, maxy = poly.bounds
        ys, xs = np.nonzero(img_cross)
        along_x = (maxx - minx) > (maxy - miny)
        coord = xs if along_x else ys
        stripe = ((coord * res) % 1.2) < 0.6
        img[ys[stripe], xs[stripe]] = GROUND_ZEBRA
    return img


def _frame(line: LineString, s: float):
    p = line.interpolate(s)
    q = line.interpolate(min(s + 0.5, line.length))
    p0 = line.interpolate(max(s - 0.5, 0.0))
    heading = np.arctan2(q.y - p0.y, q.x - p0.x)
    return np.array([p.x, p.y]), heading


def _box_free(occ: np.ndarray, centre, length, width, yaw, res: float = 1.0) -> bool:
    c, s = np.cos(yaw), np.sin(yaw)
    pts = np.array([[1, 1], [-1, 1], [-1, -1], [1, -1]]) * [length / 2, width / 2]
    pts = centre + pts @ np.array([[c, s], [-s, c]])
    px = np.round(pts / res).astype(np.int32)
    if px.min() < 0 or px.max() >= occ.shape[0]:
        return False
    test = np.zeros_like(occ)
    cv2.fillPoly(test, [px], 1)
    if (occ & test).any():
        return False
    occ |= test
    return True


def place_scenery(net: RoadNetwork, ground: np.ndarray, rng: np.random.Generator) -> Scenery:
    style = net.style
    coarse = cv2.resize((ground > 0).astype(np.uint8), None, fx=RASTER_RES, fy=RASTER_RES,
                        interpolation=cv2.INTER_AREA)
    occ = (cv2.dilate((coarse > 0).astype(np.uint8), np.ones((3, 3), np.uint8)) > 0).astype(np.uint8)
    rows = []    # (x, y, z, l, w, h, yaw, kind, r, g, b, reflect)
    lamps = []
    for seg in net.segments:
        line, hw = seg.centreline, seg.half_width
        for side in (1.0, -1.0):
            _buildings(rows, occ, line, side * (hw + seg.sidewalk + rng.uniform(0.5, 3.0)), side, rng, style)
            _trees(rows, ground, line, side * (hw + seg.sidewalk - 0.7), rng, style)
        s = rng.uniform(0, 20)
        side = 1.0
        while s < line.length - 2:
            xy, heading = _frame(line, s)
            normal = np.array([-np.sin(heading), np.cos(heading)])
            pole = xy + normal * side * (hw + 0.4)
            rows.append((*pole, 3.75, 0.2, 0.2, 7.5, heading, POLE, 0.45, 0.45, 0.47, 0.4))
            head = xy + normal * side * (hw - 0.6)
            rows.append((*head, 7.45, 0.7, 2.0, 0.2, heading, LAMP, 0.5, 0.5, 0.5, 0.4))
            lamps.append((*(xy + normal * side * (hw - 1.2)), 7.25))
            side = -side
            s += 32.0 if not style.left_hand_traffic else 27.0
    arr = np.asarray(rows, np.float32).reshape(-1, 12)
    boxes = Boxes(centre=arr[:, 0:3], size=arr[:, 3:6], yaw=arr[:, 6], kind=arr[:, 7].astype(np.int16),
                  rgb=arr[:, 8:11], reflect=arr[:, 11], ident=np.full(len(arr), -1, np.int32))
    return Scenery(network=net, ground=ground, boxes=boxes, lamps=np.asarray(lamps, np.float32).reshape(-1, 3))


def _buildings(rows, occ, line, offset, side, rng, style):
    s = rng.uniform(0, 8)
    while s < line.length:
        front = rng.uniform(10, 28)
        depth = rng.uniform(10, 22)
        height = rng.uniform(*style.building_height)
        xy, heading = _frame(line, min(s + front / 2, line.length))
        normal = np.array([-np.sin(heading), np.cos(heading)])
        centre = xy + normal * (offset + np.sign(side) * depth / 2)
        if _box_free(occ, centre, front, depth, heading):
            rgb = np.asarray(style.building_rgbs[rng.integers(len(style.building_rgbs))])
            rgb = np.clip(rgb * rng.uniform(0.85, 1.12), 0, 1)
            rows.append((*centre, height / 2, front, depth, height, heading, BUILDING, *rgb, 0.25))
        s += front + rng.uniform(*style.building_gap)


def _trees(rows, ground, line, offset, rng, style):
    s = rng.uniform(0, style.tree_spacing)
    while s < line.length:
        if rng.random() < style.tree_probability:
            xy, heading = _frame(line, s)
            normal = np.array([-np.sin(heading), np.cos(heading)])
            base = xy + normal * offset
            r, c = int(base[1] / RASTER_RES), int(base[0] / RASTER_RES)
            if 0 <= r < ground.shape[0] and 0 <= c < ground.shape[1] and ground[r, c] != 1:
                trunk = rng.uniform(2.2, 3.2)
                size = rng.uniform(*style.tree_size)
                green = np.array([0.16, 0.36, 0.12]) * rng.uniform(0.75, 1.25)
                rows.append((*base, trunk / 2, 0.35, 0.35, trunk, 0.0, TRUNK, 0.30, 0.22, 0.14, 0.2))
                rows.append((*base, trunk - 0.3 + 0.4 * size, size, size, 0.8 * size,
                             rng.uniform(0, np.pi), CANOPY, *np.clip(green, 0, 1), 0.15))
        s += style.tree_spacing
