"""The synthetic world's map, written in the nuScenes map formats.

Two files per location, both in the **global (map) frame**: x east, y north, metres, origin at the
south-west corner of the canvas, every geometry inside ``[0, w] x [0, h]`` with
``(w, h) = canvas_edge``. Headings (arcline poses, carpark orientation) are radians
counter-clockwise from +x (east).

* ``maps/expansion/<location>.json``: the vector map expansion, version 1.3, exactly the keys that
  ``nuscenes.map_expansion.map_api.NuScenesMap`` (devkit 1.2.0) reads.
* ``maps/<hash>.png``: the semantic prior raster of the ``map`` table (``nuscenes.utils.map_mask.
  MapMask`` and lyft_dataset_sdk's copy of it), uint8, 255 on drivable area, 0 elsewhere, at the
  devkit's native 0.1 m/px. Its orientation is fixed by ``MapMask.to_pixel_coords``::

      col = round(x / res),   row = round(H - y / res)        (H = image height in pixels)

  so row 0 is the north edge and pixel ``[row, col]`` is centred on global
  ``(col * res, (H - row) * res)``. The file name is the one nuScenes ships for that location, so
  ``map_expansion.bitmap.BitMap(..., 'semantic_prior')`` finds it too.

What the devkit does with these files, and why some choices below matter:

* ``NuScenesMap.get_records_in_patch`` counts a line record (road/lane divider) as in a patch only
  if one of its *nodes* lies strictly inside it, so lines are densified to ``max_node_spacing``.
* Nodes are shared between records by coordinate (rounded to 1 mm) and every node lying on a
  polygon's ring is inserted into that ring, as in the real maps: a lane's edge lines are made of
  its polygon's nodes and of the next road's, which ``NuScenesMap.get_next_roads`` relies on.
* ``NuScenesMap.get_map_mask(patch_box=(cx, cy, h, w), patch_angle_deg, layers, (rows, cols))``
  returns ``[layer, row, col]`` in the patch's local frame ``local = R(-angle) @ (p - (cx, cy))``:
  col runs along local +x (the heading ``patch_angle``; east at 0), row along local +y (north at 0),
  so row 0 is the patch's *south* edge at angle 0 (the array is upside down compared with an
  image), and pixel ``[row, col]`` is centred on local
  ``(col * w / cols - w / 2, row * h / rows - h / 2)``: cv2 takes integer coordinates as pixel
  centres, so the patch edge runs through the centres of row/col 0, not along their outer side.
  A pixel is set when the polygon, its vertices rounded to pixel centres, covers its centre
  (boundary included); lines are drawn 2 px wide from truncated coordinates. With
  ``patch_angle = degrees(ego yaw)`` col is ego forward and row ego left, so a BEV grid indexed
  ``[ix, iy]`` is the mask transposed, and cells covering ``[lower + i * d, lower + (i + 1) * d)``
  need the patch centre moved by +d/2 along both local axes.
"""
from __future__ import annotations

import hashlib
import json
import math
from dataclasses import dataclass, field
from pathlib import Path

import cv2
import numpy as np
import shapely
from PIL import Image
from shapely.geometry import LineString, Point, Polygon, box
from shapely.geometry.base import BaseGeometry
from shapely.ops import unary_union
from shapely.strtree import STRtree

from dualcross.config import NUSCENES_LOCATIONS

MAP_VERSION = "1.3"
NATIVE_RESOLUTION = 0.1          # m/px that MapMask assumes the PNG is stored at
STRAIGHT_RADIUS = 999.999        # the radius nuScenes gives arcline paths whose arcs have length 0
LANE_DIVIDER_TYPE = "SINGLE_DASHED_WHITE"
ROAD_DIVIDER_TYPE = "DOUBLE_SOLID_YELLOW"
# nuScenes' own semantic-prior file names (map_expansion/bitmap.py).
_PRIOR_HASHES = {
    "singapore-onenorth": "53992ee3023e5494b90c316c183be829",
    "singapore-hollandvillage": "37819e65e09e5547b8a3ceaefba56bb2",
    "singapore-queenstown": "93406b464a165eaba6d9de76ca09f5da",
    "boston-seaport": "36092f0b03a857c6a3403e25b4b7aab3",
}
_NODE_DECIMALS = 3               # node coordinates are stored (and shared) at 1 mm
_EDGE_INSET_M = 0.05             # edge lines are cut this far inside a lane's end, then snapped
_SNAP_M = 0.3                    # to polygon vertices closer than this
_STOP_CUE_M = 1.0                # a stop line this close to a ped crossing is cued by it
_FILL_SHIFT = 3                  # cv2.fillPoly sub-pixel bits


@dataclass(frozen=True)
class LaneRecord:
    """One lane (or lane connector) in the global frame, metres.

    ``centreline`` runs in the driving direction; ``left_divider`` / ``right_divider`` are the
    painted lines on its left / right seen in that direction (None at a kerb; ignored for lane
    connectors, which have no divider fields in nuScenes). ``incoming`` / ``outgoing`` index
    ``MapGeometry.lane + MapGeometry.lane_connector`` (the lanes ending where this one starts /
    starting where it ends).
    """

    polygon: Polygon
    centreline: LineString
    left_divider: LineString | None = None
    right_divider: LineString | None = None
    incoming: tuple[int, ...] = ()
    outgoing: tuple[int, ...] = ()
    lane_type: str = "CAR"


@dataclass(frozen=True)
class RoadSegmentRecord:
    """A road segment polygon (global frame, m); intersections are segments with the flag set."""

    polygon: Polygon
    is_intersection: bool = False


@dataclass(frozen=True)
class MapGeometry:
    """The whole vector map of one location as plain shapely geometry (global frame, metres).

    Road blocks carry no direction of their own: their from/to edge lines follow the lane that runs
    furthest through them. Lane-divider paint types are derived: a lane's divider lying on a
    ``road_divider`` is ``DOUBLE_SOLID_YELLOW``, any other ``SINGLE_DASHED_WHITE``.
    """

    location: str
    canvas_edge: tuple[float, float]
    drivable_area: list[Polygon]
    road_segment: list[RoadSegmentRecord]
    road_block: list[Polygon]
    lane: list[LaneRecord]
    ped_crossing: list[Polygon] = field(default_factory=list)
    walkway: list[Polygon] = field(default_factory=list)
    carpark_area: list[Polygon] = field(default_factory=list)
    stop_line: list[Polygon] = field(default_factory=list)
    road_divider: list[LineString] = field(default_factory=list)
    lane_divider: list[LineString] = field(default_factory=list)
    lane_connector: list[LaneRecord] = field(default_factory=list)

    def __post_init__(self) -> None:
        if self.location not in NUSCENES_LOCATIONS:
            raise ValueError(f"location {self.location!r} is not one of {NUSCENES_LOCATIONS}")
        w, h = self.canvas_edge
        if not (w > 0 and h > 0):
            raise ValueError(f"canvas_edge {self.canvas_edge} must be positive (w, h) in metres")
        canvas = box(0.0, 0.0, w, h)
        polygons = {name: getattr(self, name) for name in (
            "drivable_area", "road_block", "ped_crossing", "walkway", "carpark_area", "stop_line")}
        polygons["road_segment"] = [s.polygon for s in self.road_segment]
        polygons["lane"] = [lane.polygon for lane in self.lane]
        polygons["lane_connector"] = [lane.polygon for lane in self.lane_connector]
        lines = {"road_divider": self.road_divider, "lane_divider": self.lane_divider,
                 "centreline": [lane.centreline for lane in self.all_lanes]}
        for name, geoms in {**polygons, **lines}.items():
            for i, geom in enumerate(geoms):
                if geom.is_empty or not geom.is_valid or not canvas.covers(geom):
                    raise ValueError(f"{name}[{i}] is empty, invalid or outside the canvas {w} x {h} m")
                if name in lines and geom.length <= 0.0:
                    raise ValueError(f"{name}[{i}] has zero length")
        n = len(self.all_lanes)
        for i, lane in enumerate(self.all_lanes):
            if any(not 0 <= j < n for j in (*lane.incoming, *lane.outgoing)):
                raise ValueError(f"lane {i}: incoming/outgoing index outside lane + lane_connector ({n})")

    @property
    def all_lanes(self) -> list[LaneRecord]:
        """Lanes then lane connectors: the index space of ``LaneRecord.incoming/outgoing``."""
        return [*self.lane, *self.lane_connector]


def map_expansion_name(location: str) -> str:
    """Path of the vector map relative to the dataroot, as NuScenesMap builds it."""
    return f"maps/expansion/{location}.json"


def map_png_name(location: str) -> str:
    """Path of the semantic-prior PNG relative to the dataroot (store it in ``map.filename``)."""
    return f"maps/{_PRIOR_HASHES[location]}.png"


def write_map_expansion(geometry: MapGeometry, path: Path, max_node_spacing: float = 2.0) -> Path:
    """Write ``path / maps/expansion/<location>.json`` (``path`` is the dataroot); return the file.

    ``max_node_spacing`` (m) densifies divider lines so that patch queries see them (see module doc).
    """
    out = Path(path) / map_expansion_name(geometry.location)
    out.parent.mkdir(parents=True, exist_ok=True)
    out.write_text(json.dumps(_MapBuilder(geometry, max_node_spacing).build()))
    return out


def rasterize_drivable(geometry: MapGeometry, resolution: float = NATIVE_RESOLUTION) -> np.ndarray:
    """Drivable-area mask, uint8 (H, W) = (round(h / res), round(w / res)), 255 on drivable area.

    Row 0 is north: pixel ``[row, col]`` is centred on global ``(col * res, (H - row) * res)``, the
    inverse of ``MapMask.to_pixel_coords``; a pixel is set when its centre is inside (cv2 rule).
    """
    w, h = geometry.canvas_edge
    rows, cols = int(round(h / resolution)), int(round(w / resolution))
    mask = np.zeros((rows, cols), np.uint8)
    union = unary_union(geometry.drivable_area)
    rings = [ring for poly in getattr(union, "geoms", [union])
             for ring in (poly.exterior, *poly.interiors)]
    scale = 2 ** _FILL_SHIFT

    def to_pixels(ring: BaseGeometry) -> np.ndarray:
        xy = np.asarray(ring.coords)                                          # (N, 2) global m
        px = np.stack([xy[:, 0] / resolution, rows - xy[:, 1] / resolution], axis=1)
        return np.round(px * scale).astype(np.int32)                          # (N, 2) col, row

    # One call with every ring: cv2's scanline fill is even-odd, so holes (and islands in them)
    # come out right whatever the drawing order.
    if rings:
        cv2.fillPoly(mask, [to_pixels(r) for r in rings], 255, lineType=cv2.LINE_8, shift=_FILL_SHIFT)
    return mask


def write_map_png(geometry: MapGeometry, path: Path, resolution: float = NATIVE_RESOLUTION) -> Path:
    """Write the semantic-prior PNG to ``path / map_png_name(location)``; return the file.

    MapMask assumes the stored file is at 0.1 m/px (it rescales by ``0.1 / map_resolution``), so
    any other ``resolution`` gives a file only readers told its resolution can use.
    """
    out = Path(path) / map_png_name(geometry.location)
    out.parent.mkdir(parents=True, exist_ok=True)
    Image.fromarray(rasterize_drivable(geometry, resolution)).save(out)   # 2-D uint8 -> mode 'L'
    return out


class _Matcher:
    """Finds, for a query geometry, the candidate record it overlaps most (else the nearest)."""

    def __init__(self, candidates: list[BaseGeometry], tokens: list[str]):
        self.candidates, self.tokens = candidates, tokens
        self.tree = STRtree(candidates) if candidates else None

    def best(self, geom: BaseGeometry) -> str | None:
        if self.tree is None:
            return None
        overlap = []
        for i in self.tree.query(geom):
            shared = geom.intersection(self.candidates[int(i)])
            overlap.append((shared.area or shared.length, int(i)))   # length when geom is a line
        best = max(overlap, default=(0.0, -1))
        return self.tokens[best[1] if best[0] > 0 else int(self.tree.nearest(geom))]


class _MapBuilder:
    """Turns a MapGeometry into the map-expansion JSON dict (records in MapGeometry's order)."""

    def __init__(self, geometry: MapGeometry, max_node_spacing: float):
        self.geo, self.spacing = geometry, max_node_spacing
        self.node: list[dict] = []
        self.line: list[dict] = []
        self.polygon: list[dict] = []
        self._node_by_xy: dict[tuple[float, float], str] = {}
        # A lane divider lying on a road divider is painted like one.
        self._road_divider_zone = (unary_union(geometry.road_divider).buffer(0.05)
                                   if geometry.road_divider else None)
        self._centrelines = STRtree([lane.centreline for lane in geometry.all_lanes])

    def token(self, layer: str, index: int) -> str:
        """Deterministic 32-hex token, like nuScenes'."""
        return hashlib.md5(f"dualcross/{self.geo.location}/{layer}/{index}".encode()).hexdigest()

    def add_nodes(self, coords) -> list[str]:
        """Node tokens of (x, y) points, sharing a node with any earlier point at the same mm."""
        out = []
        for x, y in coords:
            key = (round(float(x), _NODE_DECIMALS), round(float(y), _NODE_DECIMALS))
            if key not in self._node_by_xy:
                self._node_by_xy[key] = self.token("node", len(self.node))
                self.node.append({"token": self._node_by_xy[key], "x": key[0], "y": key[1]})
            out.append(self._node_by_xy[key])
        return out

    def add_line(self, line: LineString) -> str:
        tok = self.token("line", len(self.line))
        self.line.append({"token": tok, "node_tokens": self.add_nodes(line.coords)})
        return tok

    def add_polygon(self, poly: Polygon) -> str:
        tok = self.token("polygon", len(self.polygon))
        # Rings are stored open (nuScenes does not repeat the first node).
        holes = [{"node_tokens": self.add_nodes(ring.coords[:-1])} for ring in poly.interiors]
        self.polygon.append({"token": tok, "holes": holes,
                             "exterior_node_tokens": self.add_nodes(poly.exterior.coords[:-1])})
        return tok

    def dense(self, line: LineString) -> LineString:
        return shapely.segmentize(line, self.spacing)

    def build(self) -> dict:
        g = self.geo
        t = {name: [self.token(name, i) for i in range(len(getattr(g, name)))] for name in (
            "drivable_area", "road_segment", "road_block", "lane", "ped_crossing", "walkway",
            "stop_line", "carpark_area", "road_divider", "lane_divider", "lane_connector")}
        segments = _Matcher([s.polygon for s in g.road_segment], t["road_segment"])
        blocks = _Matcher(g.road_block, t["road_block"])
        crossings = _Matcher(g.ped_crossing, t["ped_crossing"])
        drivable = _Matcher(g.drivable_area, t["drivable_area"])
        out: dict = {"version": MAP_VERSION, "canvas_edge": [float(v) for v in g.canvas_edge]}
        out["drivable_area"] = [{"token": tok, "polygon_tokens": [self.add_polygon(p)]}
                                for tok, p in zip(t["drivable_area"], g.drivable_area)]
        out["road_segment"] = [{"token": tok, "polygon_token": self.add_polygon(s.polygon),
                                "is_intersection": bool(s.is_intersection),
                                "drivable_area_token": drivable.best(s.polygon)}
                               for tok, s in zip(t["road_segment"], g.road_segment)]
        out["road_block"] = [self.road_block(tok, p, segments)
                             for tok, p in zip(t["road_block"], g.road_block)]
        out["lane"] = [self.lane(tok, lane) for tok, lane in zip(t["lane"], g.lane)]
        out["ped_crossing"] = [{"token": tok, "polygon_token": self.add_polygon(p),
                                "road_segment_token": segments.best(p)}
                               for tok, p in zip(t["ped_crossing"], g.ped_crossing)]
        out["walkway"] = [{"token": tok, "polygon_token": self.add_polygon(p)}
                          for tok, p in zip(t["walkway"], g.walkway)]
        out["stop_line"] = [self.stop_line(tok, p, crossings, blocks)
                            for tok, p in zip(t["stop_line"], g.stop_line)]
        out["carpark_area"] = [{"token": tok, "polygon_token": self.add_polygon(p),
                                "orientation": _long_axis_heading(p), "road_block_token": blocks.best(p)}
                               for tok, p in zip(t["carpark_area"], g.carpark_area)]
        out["road_divider"] = [{"token": tok, "line_token": self.add_line(self.dense(ln)),
                                "road_segment_token": segments.best(ln)}
                               for tok, ln in zip(t["road_divider"], g.road_divider)]
        out["lane_divider"] = [self.lane_divider(tok, ln)
                               for tok, ln in zip(t["lane_divider"], g.lane_divider)]
        out["traffic_light"] = []         # the synthetic world has no signals; stop lines say STOP_SIGN
        out["lane_connector"] = [{"token": tok, "polygon_token": self.add_polygon(lane.polygon)}
                                 for tok, lane in zip(t["lane_connector"], g.lane_connector)]
        lane_tokens = t["lane"] + t["lane_connector"]
        out["arcline_path_3"] = {tok: _arcline_paths(lane.centreline)
                                 for tok, lane in zip(lane_tokens, g.all_lanes)}
        out["connectivity"] = {tok: {"incoming": [lane_tokens[j] for j in lane.incoming],
                                     "outgoing": [lane_tokens[j] for j in lane.outgoing]}
                               for tok, lane in zip(lane_tokens, g.all_lanes)}
        self.node_rings()
        out.update(polygon=self.polygon, line=self.line, node=self.node)
        return out

    def node_rings(self) -> None:
        """Insert into every polygon ring, in order, the nodes of any record lying on its edges."""
        if not self.polygon:
            return
        xy = np.array([[n["x"], n["y"]] for n in self.node])                    # (N, 2) global m
        index = {n["token"]: i for i, n in enumerate(self.node)}
        tree = STRtree(shapely.points(xy))

        def noded(ring: list[str]) -> list[str]:
            out = []
            for a, b in zip(ring, ring[1:] + ring[:1]):
                edge = LineString([xy[index[a]], xy[index[b]]])
                on = [int(i) for i in tree.query(edge, predicate="dwithin", distance=2e-3)]
                on = sorted((i for i in on if self.node[i]["token"] not in (a, b)),
                            key=lambda i: edge.project(Point(xy[i])))
                out += [a, *(self.node[i]["token"] for i in on)]
            return out

        for poly in self.polygon:
            poly["exterior_node_tokens"] = noded(poly["exterior_node_tokens"])
            for hole in poly["holes"]:
                hole["node_tokens"] = noded(hole["node_tokens"])

    def lane(self, tok: str, lane: LaneRecord) -> dict:
        poly_tok = self.add_polygon(lane.polygon)
        line = lane.centreline
        from_edge = _edge_line(lane.polygon, line.coords[0], _heading_at(line, 0.0), +1)
        to_edge = _edge_line(lane.polygon, line.coords[-1], _heading_at(line, line.length), -1)
        return {"token": tok, "polygon_token": poly_tok, "lane_type": lane.lane_type,
                "from_edge_line_token": self.add_line(from_edge),
                "to_edge_line_token": self.add_line(to_edge),
                "left_lane_divider_segments": self.divider_segments(lane.left_divider),
                "right_lane_divider_segments": self.divider_segments(lane.right_divider)}

    def divider_segments(self, divider: LineString | None) -> list[dict]:
        """[{node_token, segment_type}] along a lane's divider; [] at a kerb."""
        if divider is None:
            return []
        zone = self._road_divider_zone
        kind = ROAD_DIVIDER_TYPE if zone is not None and zone.covers(divider) else LANE_DIVIDER_TYPE
        return [{"node_token": n, "segment_type": kind} for n in self.add_nodes(self.dense(divider).coords)]

    def lane_divider(self, tok: str, line: LineString) -> dict:
        line_tok = self.add_line(self.dense(line))
        nodes = self.line[-1]["node_tokens"]
        segments = [{"node_token": n, "segment_type": LANE_DIVIDER_TYPE} for n in nodes]
        return {"token": tok, "line_token": line_tok, "lane_divider_segments": segments}

    def road_block(self, tok: str, poly: Polygon, segments: _Matcher) -> dict:
        """Edge lines across the block where the lane running furthest through it enters and leaves."""
        centrelines = [self.geo.all_lanes[int(i)].centreline for i in self._centrelines.query(poly)]
        runs = [(line.intersection(poly).length, i) for i, line in enumerate(centrelines)]
        length, best = max(runs, default=(0.0, -1))
        if length > 0:
            centreline = centrelines[best]
            inside = centreline.intersection(poly)
            parts = getattr(inside, "geoms", [inside])
            s = [centreline.project(Point(c)) for part in parts for c in part.coords]
            s0, s1 = min(s), max(s)
            start, end = centreline.interpolate(s0).coords[0], centreline.interpolate(s1).coords[0]
            h0, h1 = _heading_at(centreline, s0), _heading_at(centreline, s1)
        else:  # no lane crosses it: cut across its long axis, in an arbitrary but fixed direction
            h0 = h1 = _long_axis_heading(poly)
            d = np.array([math.cos(h0), math.sin(h0)])
            along = [float(np.dot(c, d)) for c in poly.exterior.coords]
            centre = np.asarray(poly.centroid.coords[0])
            start, end = (tuple(centre + (a - np.dot(centre, d)) * d) for a in (min(along), max(along)))
        return {"token": tok, "polygon_token": self.add_polygon(poly),
                "from_edge_line_token": self.add_line(_edge_line(poly, start, h0, +1)),
                "to_edge_line_token": self.add_line(_edge_line(poly, end, h1, -1)),
                "road_segment_token": segments.best(poly)}

    def stop_line(self, tok: str, poly: Polygon, crossings: _Matcher, blocks: _Matcher) -> dict:
        cues = [cue for cue, crossing in zip(crossings.tokens, crossings.candidates)
                if poly.distance(crossing) <= _STOP_CUE_M]
        return {"token": tok, "polygon_token": self.add_polygon(poly),
                "stop_line_type": "PED_CROSSING" if cues else "STOP_SIGN",
                "ped_crossing_tokens": cues, "traffic_light_tokens": [],
                "road_block_token": blocks.best(poly)}


def _heading_at(line: LineString, s: float, step: float = 0.1) -> float:
    """Heading (rad, CCW from east) of ``line`` at arc length ``s`` (m), from a +-``step`` chord."""
    a = line.interpolate(max(s - step, 0.0)).coords[0]
    b = line.interpolate(min(s + step, line.length)).coords[0]
    return math.atan2(b[1] - a[1], b[0] - a[0])


def _long_axis_heading(poly: Polygon) -> float:
    """Heading (rad, in (-pi, pi]) of the longer side of the polygon's minimum rotated rectangle."""
    rect = np.asarray(poly.minimum_rotated_rectangle.exterior.coords[:3])     # (3, 2) corners
    side = max(rect[1] - rect[0], rect[2] - rect[1], key=np.linalg.norm)
    return float(math.atan2(side[1], side[0]))


def _edge_line(poly: Polygon, point, heading: float, inward: int) -> LineString:
    """Cross-section of ``poly`` perpendicular to ``heading`` at ``point``, ends snapped to vertices.

    The cut is made ``_EDGE_INSET_M`` inside (``inward`` = +1 along the heading, -1 against it) so
    it does not run along the polygon's own end edge, then its ends move to polygon vertices within
    ``_SNAP_M``, which makes the edge line share nodes with the polygon like nuScenes' do.
    """
    d = np.array([math.cos(heading), math.sin(heading)])                       # along the lane
    n = np.array([-d[1], d[0]])                                                 # across it, to the left
    p = np.asarray(point, float) + inward * _EDGE_INSET_M * d
    x0, y0, x1, y1 = poly.bounds
    reach = math.hypot(x1 - x0, y1 - y0)
    cut = LineString([p - reach * n, p + reach * n]).intersection(poly)
    pieces = [g for g in getattr(cut, "geoms", [cut]) if g.geom_type == "LineString" and g.length > 0]
    if not pieces:
        raise ValueError(f"no cross-section of a polygon at {tuple(point)}: is the centreline inside it?")
    piece = min(pieces, key=lambda g: g.distance(Point(p)))
    vertices = np.asarray(poly.exterior.coords[:-1])                            # (V, 2)
    ends = []
    for end in (np.asarray(piece.coords[0]), np.asarray(piece.coords[-1])):
        dist = np.linalg.norm(vertices - end, axis=1)
        ends.append(tuple(vertices[dist.argmin()]) if dist.min() <= _SNAP_M else tuple(end))
    return LineString(ends if ends[0] != ends[1] else [piece.coords[0], piece.coords[-1]])


def _arcline_paths(centreline: LineString) -> list[dict]:
    """Arcline paths (nuScenes ``arcline_path_3``) tracing a polyline centreline exactly.

    Each polyline segment becomes one 'LSR' path whose two arcs have length 0, i.e. a straight
    segment; poses are [x, y, yaw] (m, m, rad). Curves are as smooth as the polyline is dense.
    """
    xy = np.asarray(centreline.coords)[:, :2]                                   # (N, 2)
    paths = []
    for a, b in zip(xy[:-1], xy[1:]):
        length = float(np.linalg.norm(b - a))
        if length < 1e-6:   # repeated vertex: the devkit asserts positive path lengths
            continue
        yaw = float(math.atan2(b[1] - a[1], b[0] - a[0]))
        paths.append({"start_pose": [float(a[0]), float(a[1]), yaw],
                      "end_pose": [float(b[0]), float(b[1]), yaw],
                      "shape": "LSR", "radius": STRAIGHT_RADIUS, "segment_length": [0.0, length, 0.0]})
    return paths
