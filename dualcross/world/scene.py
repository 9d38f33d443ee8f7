"""One synthetic scene: the ego drive and the traffic around it, as functions of time.

Every dynamic object follows a directed polyline (a lane centreline, a parking line or a walkway
path) at constant speed, stopping at the polyline's end (traffic queuing at an intersection).
Time is in seconds from the scene start.
"""
from __future__ import annotations

from dataclasses import dataclass
from functools import cached_property

import numpy as np
import shapely
from shapely.geometry import LineString, Point

from dualcross.world.raycast import PEDESTRIAN, VEHICLE, Boxes
from dualcross.world.roads import RoadNetwork
from dualcross.world.styles import VEHICLE_SIZES, CityStyle

PEDESTRIAN_CATEGORY = "human.pedestrian.adult"


@dataclass
class Mover:
    path: LineString
    s0: float
    speed: float
    size: tuple[float, float, float]      # length, width, height
    category: str
    rgb: tuple[float, float, float]
    parked: bool

    def pose(self, t: float) -> tuple[np.ndarray, float]:
        """(x, y) centre and heading (rad) at time t."""
        s = float(np.clip(self.s0 + self.speed * t, 0.0, self.path.length - 0.05))
        p = self.path.interpolate(s)
        q = self.path.interpolate(min(s + 0.5, self.path.length))
        p0 = self.path.interpolate(max(s - 0.5, 0.0))
        return np.array([p.x, p.y]), float(np.arctan2(q.y - p0.y, q.x - p0.x))

    def moving(self, t: float) -> bool:
        return self.speed > 0 and self.s0 + self.speed * t < self.path.length - 0.05


@dataclass
class Scene:
    ego: Mover
    movers: list[Mover]
    duration: float

    def ego_pose(self, t: float) -> tuple[np.ndarray, float]:
        return self.ego.pose(t)

    @cached_property
    def _tracks(self) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """The movers' paths (object array), path lengths, start positions and speeds."""
        paths = np.empty(len(self.movers), object)
        paths[:] = [m.path for m in self.movers]
        return (paths, shapely.length(paths).astype(np.float64),
                np.array([m.s0 for m in self.movers], np.float64),
                np.array([m.speed for m in self.movers], np.float64))

    def poses(self, t: float) -> tuple[np.ndarray, np.ndarray]:
        """Every mover's (x, y) centre (n, 2) and heading (n,) at time t: the values of
        ``Mover.pose`` to the bit, in one vectorised GEOS call per point instead of three Python
        calls per mover (the same arithmetic, elementwise; the heading's arctan2 stays a scalar
        call per mover, since numpy may take a SIMD path for arrays and a libm one for scalars)."""
        paths, length, s0, speed = self._tracks
        if not len(paths):
            return np.zeros((0, 2)), np.zeros(0)
        s = np.clip(s0 + speed * t, 0.0, length - 0.05)
        p = shapely.line_interpolate_point(paths, s)
        q = shapely.line_interpolate_point(paths, np.minimum(s + 0.5, length))
        p0 = shapely.line_interpolate_point(paths, np.maximum(s - 0.5, 0.0))
        xy = np.stack([shapely.get_x(p), shapely.get_y(p)], 1)
        dy = shapely.get_y(q) - shapely.get_y(p0)
        dx = shapely.get_x(q) - shapely.get_x(p0)
        yaw = np.array([float(np.arctan2(float(a), float(b))) for a, b in zip(dy, dx)], np.float64)
        return xy, yaw

    def moving(self, t: float) -> np.ndarray:
        """(n,) bool, ``Mover.moving`` of every mover."""
        _, length, s0, speed = self._tracks
        return (speed > 0) & (s0 + speed * t < length - 0.05)

    def boxes(self, t: float) -> Boxes:
        """The dynamic objects at time t (ident = index into ``movers``)."""
        n = len(self.movers)
        xy, heading = self.poses(t)
        size = np.asarray([m.size for m in self.movers], np.float32).reshape(n, 3)
        centre = np.zeros((n, 3), np.float32)
        centre[:, :2] = xy
        centre[:, 2] = [m.size[2] / 2 for m in self.movers]
        yaw = heading.astype(np.float32)
        kind = np.array([PEDESTRIAN if m.category == PEDESTRIAN_CATEGORY else VEHICLE for m in self.movers],
                        np.int16)
        rgb = np.asarray([m.rgb for m in self.movers], np.float32).reshape(n, 3)
        reflect = np.where(kind == VEHICLE, 0.45, 0.2).astype(np.float32)
        return Boxes(centre, size, yaw, kind, rgb, reflect, np.arange(n, dtype=np.int32))


def _vehicle(rng, style: CityStyle, cars_only: bool = False):
    names = [c for c, _ in style.vehicle_mix]
    weights = np.array([w for _, w in style.vehicle_mix])
    if cars_only:
        weights = np.array([w if c == "vehicle.car" else 0.0 for c, w in style.vehicle_mix])
    cat = names[rng.choice(len(names), p=weights / weights.sum())]
    (l0, l1), (w0, w1), (h0, h1) = VEHICLE_SIZES[cat]
    k = style.vehicle_scale if cat == "vehicle.car" else 1.0
    size = (rng.uniform(l0, l1) * k, rng.uniform(w0, w1) * k, rng.uniform(h0, h1) * k)
    rgb = np.asarray(style.vehicle_rgbs[rng.integers(len(style.vehicle_rgbs))])
    return cat, size, tuple(np.clip(rgb * rng.uniform(0.85, 1.15), 0, 1))


def _inside(mover: Mover, duration: float, region: tuple[float, float] | None) -> bool:
    """Whether the drive's ego x stays in ``region`` (checked every 0.25 s, a drive is < 10 m/s)."""
    if region is None:
        return True
    xs = [mover.pose(t)[0][0] for t in np.arange(-0.2, duration + 0.25, 0.25)]
    return region[0] <= min(xs) and max(xs) <= region[1]


def build_scene(net: RoadNetwork, duration: float, rng: np.random.Generator, radius: float = 80.0,
                max_tries: int = 400, region: tuple[float, float] | None = None) -> Scene:
    """Pick an ego drive on a lane long enough for ``duration`` and populate its surroundings.

    ``region`` (x_lo, x_hi), map frame: the ego stays inside it for the whole drive. The world
    drives its train and val scenes in two such regions far enough apart that no labelled BEV
    window of one overlaps the other (WorldConfig.regions)."""
    lanes = net.driving_lanes()
    if region is not None:
        lanes = [ln for ln in lanes if ln.centreline.bounds[0] < region[1] and ln.centreline.bounds[2] > region[0]]
    ego = None
    for _ in range(max_tries if lanes else 0):
        lane = lanes[rng.integers(len(lanes))]
        speed = 0.0 if rng.random() < 0.12 else rng.uniform(3.0, 9.0)
        need = speed * duration + 12.0
        if lane.centreline.length <= need + 10.0:
            continue
        s0 = rng.uniform(5.0, lane.centreline.length - need)
        candidate = Mover(lane.centreline, s0, speed, (4.6, 1.9, 1.7), "vehicle.car", (0.9, 0.9, 0.9), False)
        if _inside(candidate, duration, region):
            ego = candidate
            break
    if ego is None:
        raise ValueError(f"{net.location}: no lane holds a {duration:.1f} s drive inside x in {region} m "
                         f"after {max_tries} tries; enlarge world.map_size_m or the region")
    s0 = ego.s0
    centre = Point(*ego.pose(duration / 2)[0])
    movers: list[Mover] = []
    style = net.style
    for other in net.lanes:
        line = other.centreline
        if line.distance(centre) > radius:
            continue
        same = other is lane
        lane_speed = speed if same else (0.0 if rng.random() < 0.2 else rng.uniform(2.0, 11.0))
        s = rng.uniform(0.0, 15.0)
        while s < line.length - 3.0:
            cat, size, rgb = _vehicle(rng, style)
            if same and abs(s - s0) < size[0] / 2 + 8.0 + speed * duration * (s > s0):
                s += 10.0
                continue
            if Point(line.interpolate(s).coords[0]).distance(centre) < radius:
                movers.append(Mover(line, s, lane_speed, size, cat, rgb, False))
            s += size[0] + rng.uniform(6.0, 30.0)
    parked_rate = 0.45 if not style.left_hand_traffic else 0.3
    for line in net.parking:
        if line.distance(centre) > radius:
            continue
        s = rng.uniform(0.0, 6.0)
        while s < line.length - 3.0:
            if rng.random() < parked_rate:
                cat, size, rgb = _vehicle(rng, style, cars_only=rng.random() < 0.85)
                if Point(line.interpolate(s).coords[0]).distance(centre) < radius:
                    movers.append(Mover(line, s, 0.0, size, cat, rgb, True))
                s += size[0] + rng.uniform(0.8, 3.0)
            else:
                s += rng.uniform(5.0, 9.0)
    _pedestrians(movers, net, centre, rng)
    return Scene(ego=ego, movers=movers, duration=duration)


def _pedestrians(movers: list[Mover], net: RoadNetwork, centre: Point, rng: np.random.Generator):
    for seg in net.segments:
        if seg.centreline.distance(centre) > 60.0:
            continue
        for side in (1.0, -1.0):
            path = seg.centreline.offset_curve(side * (seg.half_width + seg.sidewalk * 0.45))
            if rng.random() < 0.5:
                path = LineString(list(path.coords)[::-1])
            for _ in range(rng.poisson(2.0)):
                s = rng.uniform(0, path.length)
                if Point(path.interpolate(s).coords[0]).distance(centre) > 60.0:
                    continue
                walking = rng.random() < 0.7
                shirt = tuple(rng.uniform(0.1, 0.9, 3))
                movers.append(Mover(path, s, rng.uniform(0.9, 1.6) if walking else 0.0,
                                    (0.6, 0.6, rng.uniform(1.55, 1.9)), PEDESTRIAN_CATEGORY, shirt, not walking))
