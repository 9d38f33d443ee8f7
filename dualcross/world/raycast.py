"""The one geometry of the synthetic world: a flat textured ground plane plus yaw-oriented boxes.

Cameras and LiDAR both call :func:`cast`, so a LiDAR point projected into an image lands on the
surface that the camera pixel shows. All rays of one call share an origin (a camera centre or
a LiDAR centre; mirrored reflection rays use the mirrored camera), which lets boxes be culled
per azimuth sector.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

# box kinds
BUILDING, CANOPY, TRUNK, POLE, LAMP, VEHICLE, PEDESTRIAN = 1, 2, 3, 4, 5, 10, 11


@dataclass
class Boxes:
    """M yaw-oriented boxes in the global frame.

    centre: (M, 3) box centre, metres; size: (M, 3) length (local x), width (local y), height;
    yaw: (M,) radians; kind: (M,) int; rgb: (M, 3) albedo in [0, 1]; reflect: (M,) LiDAR
    reflectivity in [0, 1]; ident: (M,) int, the dynamic object's index, -1 for scenery.
    """

    centre: np.ndarray
    size: np.ndarray
    yaw: np.ndarray
    kind: np.ndarray
    rgb: np.ndarray
    reflect: np.ndarray
    ident: np.ndarray

    def __len__(self) -> int:
        return len(self.yaw)

    def take(self, idx: np.ndarray) -> "Boxes":
        return Boxes(*(getattr(self, f)[idx] for f in _FIELDS))

    @staticmethod
    def concat(parts: list["Boxes"]) -> "Boxes":
        parts = [p for p in parts if len(p)]
        if not parts:
            return empty_boxes()
        return Boxes(*(np.concatenate([getattr(p, f) for p in parts]) for f in _FIELDS))

    def corners_xy(self) -> np.ndarray:
        """(M, 4, 2) footprint corners, counter-clockwise."""
        c, s = np.cos(self.yaw), np.sin(self.yaw)
        hl, hw = self.size[:, 0] / 2, self.size[:, 1] / 2
        local = np.array([[1, 1], [-1, 1], [-1, -1], [1, -1]], dtype=np.float32)
        lx = local[None, :, 0] * hl[:, None]
        ly = local[None, :, 1] * hw[:, None]
        x = self.centre[:, None, 0] + c[:, None] * lx - s[:, None] * ly
        y = self.centre[:, None, 1] + s[:, None] * lx + c[:, None] * ly
        return np.stack([x, y], -1)


_FIELDS = ("centre", "size", "yaw", "kind", "rgb", "reflect", "ident")


def empty_boxes() -> Boxes:
    return Boxes(np.zeros((0, 3), np.float32), np.zeros((0, 3), np.float32), np.zeros(0, np.float32),
                 np.zeros(0, np.int16), np.zeros((0, 3), np.float32), np.zeros(0, np.float32),
                 np.zeros(0, np.int32))


@dataclass
class Hits:
    """Per-ray result. t: (R,) distance along the unit ray (inf = no hit within range);
    box: (R,) index into the boxes (-1 = ground or nothing); ground: (R,) bool;
    point: (R, 3) global hit point; normal: (R, 3) unit world normal; local: (R, 3) hit point in
    the hit box's frame (zeros for ground). box_rays: (M,) rays whose line crosses each box within
    range whether or not something nearer hides it (for visibility)."""

    t: np.ndarray
    box: np.ndarray
    ground: np.ndarray
    point: np.ndarray
    normal: np.ndarray
    local: np.ndarray
    box_rays: np.ndarray


def _sector_boxes(origin: np.ndarray, boxes: Boxes, max_range: float, edges: np.ndarray) -> list:
    """For each azimuth sector [edges[k], edges[k+1]) the indices of boxes that may be hit."""
    corners = boxes.corners_xy() - origin[None, None, :2]                  # (M, 4, 2)
    dist = np.linalg.norm(boxes.centre[:, :2] - origin[:2], axis=1)
    radius = 0.5 * np.linalg.norm(boxes.size[:, :2], axis=1)
    near = dist < max_range + radius
    inside = dist <= radius + 0.05                                          # origin within footprint
    ang = np.arctan2(corners[..., 1], corners[..., 0])                      # (M, 4)
    ref = ang[:, :1]
    rel = (ang - ref + np.pi) % (2 * np.pi) - np.pi                         # relative to corner 0
    lo = (ref[:, 0] + rel.min(1))
    hi = (ref[:, 0] + rel.max(1))
    out = []
    for a0, a1 in zip(edges[:-1], edges[1:]):
        hit = np.zeros(len(boxes), bool)
        for shift in (-2 * np.pi, 0.0, 2 * np.pi):
            hit |= (lo + shift < a1) & (hi + shift > a0)
        out.append(np.nonzero(near & (hit | inside))[0])
    return out


def _slab(origin, dirs, boxes: Boxes, idx: np.ndarray, max_range: float):
    """Ray/box intersection for rays (R, 3) and boxes idx (m,): entry distance tnear (R, m)
    (inf = miss) and the box-frame ray origins p (m, 3) and directions q (R, m, 3)."""
    c, s = np.cos(boxes.yaw[idx]), np.sin(boxes.yaw[idx])                  # (m,)
    d = (origin[None, :] - boxes.centre[idx])                               # (m, 3)
    p = np.stack([c * d[:, 0] + s * d[:, 1], -s * d[:, 0] + c * d[:, 1], d[:, 2]], 1)   # (m, 3)
    qx = dirs[:, :1] * c + dirs[:, 1:2] * s                                 # (R, m)
    qy = -dirs[:, :1] * s + dirs[:, 1:2] * c
    qz = np.broadcast_to(dirs[:, 2:3], qx.shape)
    half = boxes.size[idx] / 2
    tnear = tfar = None
    for q, pc, h in ((qx, p[:, 0], half[:, 0]), (qy, p[:, 1], half[:, 1]), (qz, p[:, 2], half[:, 2])):
        inv = 1.0 / np.where(np.abs(q) < 1e-9, 1e-9, q)
        t1 = (-h - pc) * inv
        t2 = (h - pc) * inv
        lo, hi = np.minimum(t1, t2), np.maximum(t1, t2)
        tnear = lo if tnear is None else np.maximum(tnear, lo)
        tfar = hi if tfar is None else np.minimum(tfar, hi)
    ok = (tfar >= tnear) & (tnear > 1e-3) & (tnear < max_range)
    return np.where(ok, tnear, np.inf), p, (qx, qy, qz)


def _entry_normal(p_local: np.ndarray, half: np.ndarray, q: np.ndarray) -> np.ndarray:
    """Box-frame outward normal (n, 3) of the face a ray enters; p_local are the hit points."""
    dist = np.abs(np.abs(p_local) - half) / np.maximum(half, 1e-6)          # 0 on the entry face
    axis = dist.argmin(1)
    out = np.zeros_like(p_local)
    rows = np.arange(len(p_local))
    out[rows, axis] = -np.sign(q[rows, axis])
    return out


def cast(origin: np.ndarray, dirs: np.ndarray, boxes: Boxes, max_range: float,
         ground: bool = True, sectors: int = 32) -> Hits:
    """Cast unit rays ``dirs`` (R, 3) from ``origin`` (3,) into the ground plane z = 0 and boxes."""
    origin = np.asarray(origin, np.float32)
    dirs = np.asarray(dirs, np.float32)
    n = len(dirs)
    t = np.full(n, np.inf, np.float32)
    box = np.full(n, -1, np.int32)
    local = np.zeros((n, 3), np.float32)
    normal = np.zeros((n, 3), np.float32)
    normal[:, 2] = 1.0
    box_rays = np.zeros(len(boxes), np.int64)
    if ground and origin[2] > 0:
        down = dirs[:, 2] < -1e-6
        tg = np.where(down, -origin[2] / np.where(down, dirs[:, 2], -1.0), np.inf)
        t = np.where(tg < max_range, tg, np.inf).astype(np.float32)
    azimuth = np.arctan2(dirs[:, 1], dirs[:, 0])
    edges = np.linspace(-np.pi, np.pi, sectors + 1)
    sector = np.clip(np.searchsorted(edges, azimuth, side="right") - 1, 0, sectors - 1)
    if len(boxes):
        for k, idx in enumerate(_sector_boxes(origin, boxes, max_range, edges)):
            rays = np.nonzero(sector == k)[0]
            if len(idx) == 0 or len(rays) == 0:
                continue
            tnear, p, (qx, qy, qz) = _slab(origin, dirs[rays], boxes, idx, max_range)
            np.add.at(box_rays, idx, np.isfinite(tnear).sum(0))
            best = tnear.argmin(1)
            tb = tnear[np.arange(len(rays)), best]
            closer = tb < t[rays]
            r, j = rays[closer], best[closer]
            rows = np.nonzero(closer)[0]
            t[r] = tb[closer]
            box[r] = idx[j]
            q = np.stack([qx[rows, j], qy[rows, j], qz[rows, j]], 1)
            local[r] = p[j] + q * t[r][:, None]
            n_local = _entry_normal(local[r], boxes.size[idx[j]] / 2, q)
            c, s = np.cos(boxes.yaw[idx[j]]), np.sin(boxes.yaw[idx[j]])
            normal[r] = np.stack([c * n_local[:, 0] - s * n_local[:, 1],
                                  s * n_local[:, 0] + c * n_local[:, 1], n_local[:, 2]], 1)
    point = origin[None, :] + dirs * np.where(np.isfinite(t), t, 0.0)[:, None]
    is_ground = np.isfinite(t) & (box < 0)
    return Hits(t=t, box=box, ground=is_ground, point=point.astype(np.float32), normal=normal,
                local=local, box_rays=box_rays)
