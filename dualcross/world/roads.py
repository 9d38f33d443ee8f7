"""Procedural road networks: roads with curves and intersections, lanes, dividers, sidewalks.

All geometry is in the global (map) frame, metres. A road is a smooth centreline; where two roads
cross, their overlap is an intersection. Between intersections a road is cut into *segments*,
and each segment carries lanes (directed centrelines), dividers, curbs and sidewalks, all built
as offset curves of the segment centreline (shapely ``offset_curve``: positive = left).
"""
from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
from shapely import ops
from shapely.geometry import LineString, Polygon
from shapely.ops import unary_union

from dualcross.world.styles import CityStyle


@dataclass
class Lane:
    polygon: Polygon
    centreline: LineString          # in the driving direction
    left_divider: LineString | None
    right_divider: LineString | None
    segment: int                    # index of its RoadSegment


@dataclass
class RoadSegment:
    centreline: LineString          # the road's centreline between two intersections
    polygon: Polygon                # curb to curb (lanes + shoulders)
    lanes_per_direction: int
    lane_width: float
    shoulder: float
    sidewalk: float

    @property
    def half_width(self) -> float:
        return self.lanes_per_direction * self.lane_width + self.shoulder


@dataclass
class RoadNetwork:
    location: str
    size: float
    style: CityStyle
    segments: list[RoadSegment] = field(default_factory=list)
    intersections: list[Polygon] = field(default_factory=list)
    lanes: list[Lane] = field(default_factory=list)
    road_dividers: list[LineString] = field(default_factory=list)
    lane_dividers: list[LineString] = field(default_factory=list)
    edge_lines: list[LineString] = field(default_factory=list)     # painted, not a label layer
    walkways: list[Polygon] = field(default_factory=list)
    crossings: list[Polygon] = field(default_factory=list)
    parking: list[LineString] = field(default_factory=list)        # shoulder centre lines, both sides
    drivable: Polygon | None = None

    def driving_lanes(self) -> list[Lane]:
        return [lane for lane in self.lanes if lane.centreline.length > 30.0]


def _band(line: LineString, left: float, right: float) -> Polygon:
    """The polygon between offsets ``left`` > ``right`` of a line."""
    a = line.offset_curve(left)
    b = line.offset_curve(right)
    ring = list(a.coords) + list(b.coords)[::-1]
    poly = Polygon(ring)
    return poly if poly.is_valid else poly.buffer(0)


def _centrelines(size: float, style: CityStyle, rng: np.random.Generator) -> list[LineString]:
    margin = 25.0
    lines = []
    for axis in (0, 1):
        pos = margin + rng.uniform(20.0, style.block_spacing[0] / 2)
        while pos < size - margin:
            t = np.arange(5.0, size - 5.0, 2.0)
            bend = 0.0 if rng.random() < 0.4 else rng.uniform(0.3, 1.0) * style.curve_amplitude
            period = rng.uniform(280.0, 520.0)
            phase = rng.uniform(0, 2 * np.pi)
            off = pos + bend * np.sin(2 * np.pi * t / period + phase)
            pts = np.stack([t, off], 1) if axis == 0 else np.stack([off, t], 1)
            lines.append(LineString(pts))
            pos += rng.uniform(*style.block_spacing)
    return lines


def _cut_intervals(line: LineString, blockers: list[Polygon], pad: float) -> list[tuple[float, float]]:
    """Arc-length intervals of ``line`` outside the (padded) blockers."""
    inside = []
    for poly in blockers:
        piece = line.intersection(poly.buffer(pad))
        for part in getattr(piece, "geoms", [piece]):
            if part.is_empty or part.length == 0:
                continue
            s = sorted(line.project(pt) for pt in (part.interpolate(0), part.interpolate(part.length)))
            inside.append((s[0], s[1]))
    inside.sort()
    out, cursor = [], 0.0
    for lo, hi in inside:
        if lo > cursor:
            out.append((cursor, lo))
        cursor = max(cursor, hi)
    if cursor < line.length:
        out.append((cursor, line.length))
    return [(a, b) for a, b in out if b - a > 8.0]


def build_network(location: str, size: float, style: CityStyle, rng: np.random.Generator) -> RoadNetwork:
    """A grid of gently curved roads over a ``size`` x ``size`` m map."""
    net = RoadNetwork(location=location, size=size, style=style)
    lines = _centrelines(size, style, rng)
    lanes_per_road = [int(rng.choice(style.lanes_per_direction)) for _ in lines]
    half = [n * style.lane_width + style.shoulder for n in lanes_per_road]
    full = [ln.buffer(h, cap_style="flat") for ln, h in zip(lines, half)]
    for i in range(len(lines)):
        for j in range(i + 1, len(lines)):
            overlap = full[i].intersection(full[j])
            if not overlap.is_empty and overlap.area > 1.0:
                # a little of both approaches belongs to the intersection, so that the segments
                # cut at its boundary leave no sliver between them and it
                box = overlap.convex_hull.buffer(2.0, join_style="mitre")
                net.intersections.append(box.intersection(full[i].union(full[j])).convex_hull)
    for road, line in enumerate(lines):
        for lo, hi in _cut_intervals(line, net.intersections, pad=0.0):
            # the curb-to-curb polygon reaches 1.5 m into the intersection (no gaps when the
            # roads cross at an angle); lanes and dividers stop at its edge
            body = ops.substring(line, max(lo - 1.5, 0.0), min(hi + 1.5, line.length))
            _add_segment(net, ops.substring(line, lo, hi), body, lanes_per_road[road],
                         touches_start=lo > 0.1, touches_end=hi < line.length - 0.1)
    net.drivable = unary_union([s.polygon for s in net.segments] + net.intersections)
    net.walkways = [w.difference(net.drivable) for w in net.walkways]
    net.walkways = [w for w in net.walkways if not w.is_empty and w.area > 1.0]
    return net


def _add_segment(net: RoadNetwork, centre: LineString, body: LineString, n: int,
                 touches_start: bool, touches_end: bool):
    style = net.style
    w = style.lane_width
    hw = n * w + style.shoulder
    seg_id = len(net.segments)
    seg = RoadSegment(centreline=centre, polygon=_band(body, hw, -hw), lanes_per_direction=n,
                      lane_width=w, shoulder=style.shoulder, sidewalk=style.sidewalk)
    net.segments.append(seg)
    net.road_dividers.append(centre)
    for side in (1.0, -1.0):
        # Lanes left of the centreline drive against it in right-hand traffic, and with it in
        # left-hand traffic.
        forward = (side < 0) != style.left_hand_traffic
        for k in range(n):
            inner, outer = side * k * w, side * (k + 1) * w
            lane_line = centre.offset_curve(side * (k + 0.5) * w)
            if not forward:
                lane_line = LineString(list(lane_line.coords)[::-1])
            inner_line = centre.offset_curve(inner) if k > 0 else None
            outer_line = centre.offset_curve(outer) if k < n - 1 else None
            if k > 0:
                net.lane_dividers.append(centre.offset_curve(inner))
            # left/right relative to the driving direction
            left, right = (inner_line, outer_line) if (side > 0) == forward else (outer_line, inner_line)
            net.lanes.append(Lane(polygon=_band(centre, max(inner, outer), min(inner, outer)),
                                  centreline=lane_line, left_divider=left, right_divider=right,
                                  segment=seg_id))
        net.edge_lines.append(centre.offset_curve(side * n * w))
        net.parking.append(centre.offset_curve(side * (n * w + style.shoulder / 2)))
        net.walkways.append(_band(centre, max(side * hw, side * (hw + style.sidewalk)),
                                  min(side * hw, side * (hw + style.sidewalk))))
    for touches, s0 in ((touches_start, 0.5), (touches_end, centre.length - 4.0)):
        if touches and centre.length > 12.0:
            net.crossings.append(_band(ops.substring(centre, s0, s0 + 3.5), hw, -hw))
