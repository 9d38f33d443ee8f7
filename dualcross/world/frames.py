"""Render one scene's key frames and LiDAR sweeps and return its table records.

Timing: key frames at 2 Hz; the key-frame LIDAR_TOP sweep at the key time; ``sweeps_per_keyframe``
LiDAR sweeps at 20 Hz before it (the other 20 Hz sweeps between key frames are not written, to
keep the world small; the prev/next chain links the ones that are); each camera fires at the key
time plus its rig delay (as the nuScenes cameras fire while the LiDAR spins past them).
"""
from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import cv2
import numpy as np

from dualcross.geometry import transform_matrix, yaw_quaternion
from dualcross.world.camera import Lighting, camera_rays, finish, pixel_directions, render
from dualcross.world.lidar import sweep
from dualcross.world.raycast import VEHICLE, Boxes
from dualcross.world.rigs import CAMERAS, Rig
from dualcross.world.scene import Scene
from dualcross.world.scenery import Scenery
from dualcross.world.tables import TableBuilder, token, visibility_token

KEYFRAME_DT = 0.5
SWEEP_DT = 0.05
ANNOTATION_RANGE = 75.0       # m from the ego; covers the 100 m x 100 m BEV square


@dataclass(frozen=True)
class SceneJob:
    index: int                # global scene index (tokens, seeds)
    dataset: str              # nuscenes | lyft
    name: str
    description: str
    location: str
    night: float              # severity-scaled strengths, 0 = day / dry
    rain: float
    seed: int
    t0_us: int                # scene start timestamp, microseconds
    log_name: str
    vehicle: str
    split: str = "train"      # train | val: the map region the ego drives in
    night_domain: bool = False  # a member of the night / rain domain (its description says so), also
    rain_domain: bool = False   # at severity 0, where it renders as day / dry (the severity dial)


class FileLayout:
    """Where a dataset keeps its files (relative to its data root)."""

    def __init__(self, dataset: str):
        self.dataset = dataset

    def camera(self, job: SceneJob, channel: str, ts: int) -> str:
        if self.dataset == "nuscenes":
            return f"samples/{channel}/{job.log_name}__{channel}__{ts}.jpg"
        return f"images/{job.vehicle}_cam{CAMERAS.index(channel)}_{ts}.jpeg"

    def lidar(self, job: SceneJob, key: bool, ts: int) -> str:
        if self.dataset == "nuscenes":
            return f"{'samples' if key else 'sweeps'}/LIDAR_TOP/{job.log_name}__LIDAR_TOP__{ts}.pcd.bin"
        return f"lidar/{job.vehicle}_lidar1_{ts}.bin"


def _ego_T(scene: Scene, t: float) -> np.ndarray:
    xy, yaw = scene.ego_pose(t)
    return transform_matrix((xy[0], xy[1], 0.0), yaw_quaternion(yaw))


def _lighting(job: SceneJob, scenery: Scenery, dyn: Boxes, scene: Scene, t: float, sun, movers_moving) -> Lighting:
    empty = np.zeros((0, 3), np.float32)
    if job.night <= 0:
        return Lighting(0.0, job.rain, sun, empty, empty, empty, empty, empty)
    ego_xy, ego_yaw = scene.ego_pose(t)
    lamps = scenery.lamps
    d = np.linalg.norm(lamps[:, :2] - ego_xy, axis=1)
    near = lamps[np.argsort(d)[:20]]
    warm = np.array([1.0, 0.78, 0.45]) if scenery.network.style.road_divider_rgb[2] < 0.5 else np.array([0.9, 0.95, 1.0])
    lights, rgbs, dirs, spots, spot_rgb = [near], [np.tile(warm * 1.4, (len(near), 1))], [np.zeros_like(near)], [near], []
    spot_rgb.append(np.tile(warm * 2.0, (len(near), 1)))
    heading = np.stack([np.cos(dyn.yaw), np.sin(dyn.yaw), np.zeros_like(dyn.yaw)], 1)
    lateral = np.stack([-np.sin(dyn.yaw), np.cos(dyn.yaw), np.zeros_like(dyn.yaw)], 1)
    lit = np.nonzero((dyn.kind == VEHICLE) & movers_moving &
                     (np.linalg.norm(dyn.centre[:, :2] - ego_xy, axis=1) < 60))[0]
    for i in lit:
        front = dyn.centre[i] + heading[i] * (dyn.size[i, 0] / 2 + 0.05)
        front[2] = 0.7
        rear = dyn.centre[i] - heading[i] * (dyn.size[i, 0] / 2 + 0.05)
        rear[2] = 0.8
        lights.append(front[None] + heading[i] * 0.5)
        rgbs.append(np.array([[1.0, 0.95, 0.85]]) * 2.5)
        dirs.append(heading[i][None])
        w = dyn.size[i, 1] / 2 - 0.25
        spots += [front[None] + lateral[i] * w, front[None] - lateral[i] * w,
                  rear[None] + lateral[i] * w, rear[None] - lateral[i] * w]
        spot_rgb += [np.array([[2.0, 2.0, 1.8]])] * 2 + [np.array([[1.6, 0.08, 0.05]])] * 2
    ego_dir = np.array([np.cos(ego_yaw), np.sin(ego_yaw), 0.0])
    lights.append(np.array([[*(ego_xy + ego_dir[:2] * 4.0), 0.7]]))
    rgbs.append(np.array([[1.0, 0.95, 0.85]]) * 3.0)
    dirs.append(ego_dir[None])
    k = job.night
    return Lighting(min(k, 1.0), job.rain, sun, np.concatenate(lights).astype(np.float32),
                    (np.concatenate(rgbs) * k).astype(np.float32), np.concatenate(dirs).astype(np.float32),
                    np.concatenate(spots).astype(np.float32), (np.concatenate(spot_rgb) * k).astype(np.float32))


def render_scene(job: SceneJob, scene: Scene, scenery: Scenery, rig: Rig, samples: int, sweeps: int,
                 root: Path, tables: TableBuilder) -> dict:
    """Render and write one scene's files; return its records per table and image statistics."""
    rng = np.random.default_rng([job.seed, job.index, 1])
    layout = FileLayout(job.dataset)
    rec = {name: [] for name in ("log", "scene", "sample", "sample_data", "ego_pose", "calibrated_sensor",
                                 "sample_annotation", "instance")}
    log_tok = token(job.dataset, "log", job.index)
    rec["log"].append({"token": log_tok, "logfile": job.log_name, "vehicle": job.vehicle,
                       "date_captured": job.log_name.split("-", 1)[-1][:10] if job.dataset == "nuscenes" else "2019-05-01",
                       "location": job.location})
    calib = {}
    for cam in rig.cameras:
        calib[cam.channel] = token(job.dataset, "calib", job.index, cam.channel)
        rec["calibrated_sensor"].append({"token": calib[cam.channel], "sensor_token": tables.sensor(cam.channel, "camera"),
                                         "translation": list(cam.translation), "rotation": list(cam.rotation.elements),
                                         "camera_intrinsic": cam.intrinsic.tolist()})
    calib["LIDAR_TOP"] = token(job.dataset, "calib", job.index, "LIDAR_TOP")
    rec["calibrated_sensor"].append({"token": calib["LIDAR_TOP"], "sensor_token": tables.sensor("LIDAR_TOP", "lidar"),
                                     "translation": list(rig.lidar.translation),
                                     "rotation": list(rig.lidar.rotation.elements), "camera_intrinsic": []})
    sun_az, sun_el = rng.uniform(-np.pi, np.pi), rng.uniform(0.5, 1.1)
    sun = np.array([np.cos(sun_el) * np.cos(sun_az), np.cos(sun_el) * np.sin(sun_az), np.sin(sun_el)], np.float32)
    static = scenery.boxes
    chains: dict[str, list[dict]] = {}
    ann_chain: dict[int, list[dict]] = {}
    stats = {"brightness": [], "lidar_points": []}
    sample_tokens = [token(job.dataset, "sample", job.index, k) for k in range(samples)]

    def add_sd(channel, t, filename, key, k, width=0, height=0):
        ts = job.t0_us + int(round(t * 1e6))
        tok = token(job.dataset, "sd", job.index, channel, ts)
        xy, yaw = scene.ego_pose(t)
        rec["ego_pose"].append({"token": tok, "timestamp": ts, "translation": [float(xy[0]), float(xy[1]), 0.0],
                                "rotation": list(yaw_quaternion(yaw).elements)})
        sd = {"token": tok, "sample_token": sample_tokens[k], "ego_pose_token": tok,
              "calibrated_sensor_token": calib[channel], "timestamp": ts,
              "fileformat": "jpg" if channel.startswith("CAM") else "pcd", "is_key_frame": key,
              "height": height, "width": width, "filename": filename, "prev": "", "next": "", "channel": channel}
        chains.setdefault(channel, []).append(sd)
        return sd

    def frame_boxes(t):
        xy, _ = scene.ego_pose(t)
        near = np.nonzero(np.linalg.norm(static.centre[:, :2] - xy, axis=1) < 110.0)[0]
        dyn = scene.boxes(t)
        return Boxes.concat([static.take(near), dyn]), dyn, len(near)

    cam_dirs = {cam.channel: pixel_directions(cam.intrinsic, cam.width, cam.height) for cam in rig.cameras}
    for k in range(samples):
        t_key = 0.3 + k * KEYFRAME_DT
        ts_key = job.t0_us + int(round(t_key * 1e6))
        for j in range(sweeps, -1, -1):
            t = t_key - j * SWEEP_DT
            boxes, dyn, n_static = frame_boxes(t)
            global_T_lidar = _ego_T(scene, t) @ rig.lidar.ego_T_lidar
            # Each sweep draws from a generator of its own (scene, key frame, sweep), not from the
            # camera's stream: so the number of sweeps written changes neither the images nor
            # the sweeps both counts write, and a world with more sweeps (table lidar_density)
            # keeps the default's images, key-frame LiDAR and depth-GT cache.
            sweep_rng = np.random.default_rng([job.seed, job.index, 2, k, j])
            pts, counts = sweep(rig.lidar, global_T_lidar, boxes, scenery.ground, job.rain, sweep_rng)
            ts = job.t0_us + int(round(t * 1e6))
            fname = layout.lidar(job, j == 0, ts)
            (root / fname).parent.mkdir(parents=True, exist_ok=True)
            pts.astype(np.float32).tofile(root / fname)
            add_sd("LIDAR_TOP", t, fname, j == 0, k)
            if j == 0:
                key_counts = counts[n_static:]
                stats["lidar_points"].append(len(pts))
        vis_hit = np.zeros(len(scene.movers))
        vis_all = np.zeros(len(scene.movers))
        for cam in rig.cameras:
            t = t_key + cam.delay
            boxes, dyn, n_static = frame_boxes(t)
            global_T_cam = _ego_T(scene, t) @ cam.ego_T_cam
            origin, dirs = camera_rays(cam_dirs[cam.channel], global_T_cam)
            moving = scene.moving(t)
            light = _lighting(job, scenery, dyn, scene, t, sun, moving)
            rgb, hits = render(origin, dirs, boxes, scenery.ground, scenery.network.style, light)
            img = finish(rgb, hits, cam.width, cam.height, cam.intrinsic, global_T_cam, light, rng)
            first = hits.box[hits.box >= n_static] - n_static
            vis_hit += np.bincount(first, minlength=len(scene.movers))
            vis_all += hits.box_rays[n_static:]
            ts = job.t0_us + int(round(t * 1e6))
            fname = layout.camera(job, cam.channel, ts)
            (root / fname).parent.mkdir(parents=True, exist_ok=True)
            cv2.imwrite(str(root / fname), img[..., ::-1], [cv2.IMWRITE_JPEG_QUALITY, 92])
            add_sd(cam.channel, t, fname, True, k, cam.width, cam.height)
            stats["brightness"].append(float(img.mean()))
        _annotate(rec, ann_chain, job, scene, tables, t_key, sample_tokens[k], key_counts,
                  vis_hit / np.maximum(vis_all, 1), vis_all > 0)
        rec["sample"].append({"token": sample_tokens[k], "timestamp": ts_key, "scene_token": "",
                              "prev": sample_tokens[k - 1] if k else "",
                              "next": sample_tokens[k + 1] if k + 1 < samples else ""})
    _link(chains, rec, ann_chain, tables, scene)
    scene_tok = token(job.dataset, "scene", job.index)
    for s in rec["sample"]:
        s["scene_token"] = scene_tok
    rec["scene"].append({"token": scene_tok, "log_token": log_tok, "nbr_samples": samples,
                         "first_sample_token": sample_tokens[0], "last_sample_token": sample_tokens[-1],
                         "name": job.name, "description": job.description})
    return {"records": rec, "stats": stats}


def _annotate(rec, ann_chain, job, scene, tables, t, sample_tok, lidar_counts, visible, seen):
    ego_xy, _ = scene.ego_pose(t)
    poses, yaws = scene.poses(t)
    movings = scene.moving(t)
    for i, m in enumerate(scene.movers):
        xy, yaw = poses[i], float(yaws[i])
        if np.linalg.norm(xy - ego_xy) > ANNOTATION_RANGE:
            continue
        tok = token(job.dataset, "ann", job.index, i, sample_tok)
        moving = bool(movings[i])
        ann = {"token": tok, "sample_token": sample_tok, "instance_token": token(job.dataset, "inst", job.index, i),
               "visibility_token": visibility_token(float(visible[i])) if seen[i] else "1",
               "attribute_tokens": [tables.attribute_of(m.category, moving, m.parked)],
               "translation": [float(xy[0]), float(xy[1]), float(m.size[2] / 2)],
               "size": [float(m.size[1]), float(m.size[0]), float(m.size[2])],      # w, l, h
               "rotation": list(yaw_quaternion(yaw).elements), "prev": "", "next": "",
               "num_lidar_pts": int(lidar_counts[i]), "num_radar_pts": 0}
        ann_chain.setdefault(i, []).append(ann)


def _link(chains, rec, ann_chain, tables, scene: Scene):
    for channel, items in chains.items():
        items.sort(key=lambda sd: sd["timestamp"])
        for a, b in zip(items[:-1], items[1:]):
            a["next"], b["prev"] = b["token"], a["token"]
        for sd in items:
            sd.pop("channel")
        rec["sample_data"].extend(items)
    for i, anns in ann_chain.items():
        for a, b in zip(anns[:-1], anns[1:]):
            a["next"], b["prev"] = b["token"], a["token"]
        rec["sample_annotation"].extend(anns)
        rec["instance"].append({"token": anns[0]["instance_token"],
                                "category_token": tables.category_of(scene.movers[i].category),
                                "nbr_annotations": len(anns),
            "first_annotation_token": anns[0]["token"], "last_annotation_token": anns[-1]["token"]})
