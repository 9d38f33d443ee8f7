"""BEV labels: vehicle boxes, road and lane from the map, drawn on the params grid.

Classes (reference-code.md 1.5):

* vehicle: every ``vehicle.*`` annotation (Lyft: LSS's vehicle set), box footprints filled;
* road: the union of the ``labels.road_layers`` polygons. The default is ``road_segment + lane``
  as the official code (``drivable_area`` is the alternative and changes IoU by several points);
  unlike the official code, polygon holes are kept;
* lane: ``road_divider + lane_divider`` lines drawn 1 m wide (whatever the cell size).

The map is queried with the devkit's patch API (``NuScenesMapExplorer.get_map_geom``: records in
the patch, rotated into the ego frame); we rasterize the returned shapes ourselves because the
devkit's ``get_map_mask`` fails on curved dividers under shapely 2 (MultiLineString) and on patch
edges that coincide with polygon edges. A cell is set when its centre is inside a shape, with the
cell convention of dualcross.geometry (``[ix, iy]``, floor cells), so labels and the splat agree.
"""
from __future__ import annotations

import cv2
import numpy as np

from dualcross.config import GridConfig, LabelConfig
from dualcross.data.devkit import DriveData
from shapely import affinity

from dualcross.geometry import BevGrid

_SHIFT = 4                        # cv2 sub-pixel bits


def _grid(grid: GridConfig) -> BevGrid:
    return BevGrid(grid.xbound, grid.ybound, grid.zbound)


def _to_px(xy: np.ndarray, grid: BevGrid) -> np.ndarray:
    """Ego (x, y) (N, 2) -> cv2 points (col = iy, row = ix) at cell centres, fixed point."""
    col = (xy[:, 1] - grid.ybound[0]) / grid.ybound[2] - 0.5
    row = (xy[:, 0] - grid.xbound[0]) / grid.xbound[2] - 0.5
    return np.round(np.stack([col, row], 1) * (1 << _SHIFT)).astype(np.int32)


def _polygons(geoms) -> list:
    out = []
    for g in geoms:
        for part in getattr(g, "geoms", [g]):
            if part.geom_type == "Polygon" and not part.is_empty:
                out.append(part)
            elif part.geom_type in ("MultiPolygon", "GeometryCollection"):
                out += _polygons([part])
    return out


def _lines(geoms) -> list:
    out = []
    for g in geoms:
        for part in getattr(g, "geoms", [g]):
            if part.geom_type == "LineString" and not part.is_empty:
                out.append(part)
            elif part.geom_type in ("MultiLineString", "GeometryCollection"):
                out += _lines([part])
    return out


def fill_polygons(mask: np.ndarray, polygons, grid: BevGrid):
    """Fill shapely polygons (ego frame) into mask (X, Y); holes stay empty (even-odd rule)."""
    for poly in polygons:
        rings = [np.asarray(poly.exterior.coords)[:, :2]] + [np.asarray(r.coords)[:, :2] for r in poly.interiors]
        cv2.fillPoly(mask, [_to_px(r, grid) for r in rings], 1, shift=_SHIFT)


def draw_lines(mask: np.ndarray, lines, grid: BevGrid, width_m: float = 1.0):
    thick = max(1, int(round(width_m / grid.xbound[2])))
    for line in lines:
        cv2.polylines(mask, [_to_px(np.asarray(line.coords)[:, :2], grid)], False, 1, thick, shift=_SHIFT)


def map_layers_ego(data: DriveData, sample_token: str, grid: BevGrid, layers: list[str]) -> dict:
    """Map geometry of ``layers`` around the sample, in the sample ego frame (shapely, metres)."""
    nmap = data.map_api(data.location(sample_token))
    global_T_ego = data.global_T_ego(sample_token)
    yaw = float(np.arctan2(global_T_ego[1, 0], global_T_ego[0, 0]))
    cx = (grid.xbound[0] + grid.xbound[1]) / 2
    cy = (grid.ybound[0] + grid.ybound[1]) / 2
    centre = global_T_ego[:3, :3] @ np.array([cx, cy, 0.0]) + global_T_ego[:3, 3]
    h = grid.ybound[1] - grid.ybound[0]
    w = grid.xbound[1] - grid.xbound[0]
    geom = nmap.explorer.get_map_geom((centre[0], centre[1], h, w), np.degrees(yaw), layers)
    # get_map_geom returns coordinates relative to the patch centre, rotated by -yaw
    return {name: [affinity.translate(g, cx, cy) for g in (shapes or [])] for name, shapes in geom}


def bev_labels(data: DriveData, sample_token: str, grid_cfg: GridConfig, cfg: LabelConfig) -> tuple[np.ndarray, np.ndarray]:
    """(labels (K, X, Y) uint8, valid (K,) bool) for the classes of ``cfg.classes``."""
    grid = _grid(grid_cfg)
    nx, ny, _ = grid.shape
    out = np.zeros((len(cfg.classes), nx, ny), np.uint8)
    valid = np.zeros(len(cfg.classes), bool)
    geoms = None
    if data.has_map() and any(c != "vehicle" for c in cfg.classes):
        geoms = map_layers_ego(data, sample_token, grid, list(cfg.road_layers) + list(cfg.lane_layers))
    for k, name in enumerate(cfg.classes):
        mask = np.zeros((nx, ny), np.uint8)
        if name == "vehicle":
            for corners in data.vehicle_footprints(sample_token):
                cv2.fillPoly(mask, [_to_px(corners, grid)], 1, shift=_SHIFT)
            valid[k] = True
        elif geoms is not None:
            if name == "road":
                fill_polygons(mask, _polygons(sum((geoms[n] for n in cfg.road_layers), [])), grid)
            else:
                draw_lines(mask, _lines(sum((geoms[n] for n in cfg.lane_layers), [])), grid)
            valid[k] = True
        out[k] = mask
    return out, valid
