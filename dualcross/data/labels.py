"""BEV labels: vehicle boxes, road and lane from the map, drawn on the params grid.

Classes (docs/official-code.md §1):

* vehicle: every ``vehicle.*`` annotation (Lyft: LSS's vehicle set), box footprints filled;
* road: the union of the ``labels.road_layers`` polygons. The default is ``road_segment + lane``
  as the official code (``drivable_area`` is the alternative and changes IoU by several points);
  unlike the official code, polygon holes are kept;
* lane: ``road_divider + lane_divider`` lines drawn 1 m wide (whatever the cell size).

The map is queried with the devkit's patch API (``NuScenesMapExplorer.get_map_geom``: records in
the patch, rotated into the ego frame); we rasterize the returned shapes ourselves because the
devkit's ``get_map_mask`` fails on curved dividers under shapely 2 (MultiLineString) and on patch
edges that coincide with polygon edges. A cell is set when its centre is inside a shape
(``shapely.contains_xy``; cv2.fillPoly also sets boundary cells, inflating boxes), with the
cell convention of dualcross.geometry (``[ix, iy]``, floor cells), so labels and the splat agree.
"""
from __future__ import annotations

import numpy as np

from dualcross.config import GridConfig, LabelConfig
from dualcross.data.devkit import DataError, DriveData
import shapely
from shapely import affinity
from shapely.geometry import Polygon

from dualcross.geometry import BevGrid

def _grid(grid: GridConfig) -> BevGrid:
    return BevGrid(grid.xbound, grid.ybound, grid.zbound)


def _flatten(geoms, kind: str) -> list:
    """The non-empty parts of type ``kind`` ('Polygon' or 'LineString') of shapely geometries,
    from inside Multi* and GeometryCollections (what patch clipping returns)."""
    out = []
    for g in geoms:
        if g.geom_type == kind:
            if not g.is_empty:
                out.append(g)
        elif hasattr(g, "geoms"):
            out += _flatten(g.geoms, kind)
    return out


def _polygons(geoms) -> list:
    return _flatten(geoms, "Polygon")


def _lines(geoms) -> list:
    return _flatten(geoms, "LineString")


def _centres(grid: BevGrid) -> tuple[np.ndarray, np.ndarray]:
    nx, ny, _ = grid.shape
    xs = grid.xbound[0] + (np.arange(nx) + 0.5) * grid.xbound[2]
    ys = grid.ybound[0] + (np.arange(ny) + 0.5) * grid.ybound[2]
    return xs, ys


def fill_polygons(mask: np.ndarray, polygons, grid: BevGrid):
    """Set the cells of mask (X, Y) whose centre lies inside a polygon (ego frame); holes stay empty."""
    xs, ys = _centres(grid)
    for poly in polygons:
        if poly.is_empty:
            continue
        x0, y0, x1, y1 = poly.bounds
        i = np.nonzero((xs > x0) & (xs < x1))[0]
        j = np.nonzero((ys > y0) & (ys < y1))[0]
        if not len(i) or not len(j):
            continue
        gx, gy = np.meshgrid(xs[i], ys[j], indexing="ij")
        inside = shapely.contains_xy(poly, gx, gy)
        mask[np.ix_(i, j)] |= inside.astype(mask.dtype)


def draw_lines(mask: np.ndarray, lines, grid: BevGrid, width_m: float = 1.0):
    """Set the cells within width_m / 2 of a line (a strip width_m wide at any cell size)."""
    fill_polygons(mask, [line.buffer(width_m / 2, cap_style="flat") for line in lines], grid)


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
    if data.kind == "nuscenes" and any(c != "vehicle" for c in cfg.classes):
        if data.has_map():
            geoms = map_layers_ego(data, sample_token, grid, list(cfg.road_layers) + list(cfg.lane_layers))
        elif cfg.require_map:
            raise DataError(f"nuScenes map expansion {data.root / 'maps' / 'expansion'} is missing: the road and "
                            f"lane labels are drawn from it (install the nuScenes map expansion there), or set "
                            f"labels.require_map: false to label vehicles only")
    for k, name in enumerate(cfg.classes):
        mask = np.zeros((nx, ny), np.uint8)
        if name == "vehicle":
            fill_polygons(mask, [Polygon(c) for c in data.vehicle_footprints(sample_token)], grid)
            valid[k] = True
        elif geoms is not None:
            if name == "road":
                fill_polygons(mask, _polygons(sum((geoms[n] for n in cfg.road_layers), [])), grid)
            else:
                draw_lines(mask, _lines(sum((geoms[n] for n in cfg.lane_layers), [])), grid)
            valid[k] = True
        out[k] = mask
    return out, valid
