"""Generate the synthetic multi-domain world: maps, scenes, files and tables, from one seed.

Layout written under ``out``::

    nuscenes/                      a nuScenes dataroot: NuScenes(version=VERSION, dataroot=...)
        v1.0-synthetic/*.json      the 13 tables
        samples/, sweeps/          JPEG images and .pcd.bin LiDAR (float32 x, y, z, intensity, ring)
        maps/expansion/<loc>.json  map expansion v1.3;  maps/<hash>.png  semantic prior
    lyft/                          a Lyft data_path: LyftDataset(data_path=..., json_path=.../data)
        data/*.json, images/, lidar/, maps/map_raster_palo_alto.png
    <dataset>/world_split.json     the world's own train / val scene lists (like the devkit's
                                   official split): train scenes are driven in the map's training
                                   region, val scenes in its held-out region (WorldConfig.regions)
    world.json                     what was generated (counts), for the record

Nothing here depends on the clock or the machine: the same config writes the same bytes.
"""
from __future__ import annotations

import json
from dataclasses import asdict
from pathlib import Path

import cv2
import numpy as np
from shapely.geometry import Point
from shapely.geometry import box as shapely_box
from tqdm import tqdm

from dualcross.config import WorldConfig
from dualcross.workers import forked_pool
from dualcross.world.frames import SceneJob, render_scene
from dualcross.world.map_format import (LaneRecord, MapGeometry, RoadSegmentRecord, map_png_name,
                                        write_map_expansion, write_map_png)
from dualcross.world.rigs import make_rig
from dualcross.world.roads import RoadNetwork, build_network
from dualcross.world.scene import Scene, build_scene
from dualcross.world.scenery import Scenery, place_scenery, rasterize_ground
from dualcross.world.styles import LYFT_CITY, city_style
from dualcross.world.tables import TableBuilder, token

NUSCENES_VERSION = "v1.0-synthetic"
WORLD_SPLIT = "world_split.json"
LYFT_LOCATION_MAP = "maps/map_raster_palo_alto.png"
_NEAR_M = 40.0            # objects this close to the ego's mid-scene position count for the description

_SCENERY: dict[str, Scenery] = {}      # filled before the worker pool forks


def _location_seed(seed: int, location: str) -> list[int]:
    return [seed, int(token("location", location)[:8], 16)]


def build_location(location: str, cfg: WorldConfig) -> Scenery:
    style = LYFT_CITY if location == "Palo Alto" else city_style(location, cfg.city.severity)
    rng = np.random.default_rng(_location_seed(cfg.seed, location))
    net = build_network(location, cfg.map_size_m, style, rng)
    ground = rasterize_ground(net)
    return place_scenery(net, ground, rng)


def map_geometry(net: RoadNetwork) -> MapGeometry:
    """The road network as map-expansion geometry, clipped to the canvas."""
    canvas = shapely_box(0.01, 0.01, net.size - 0.01, net.size - 0.01)

    def clip(geoms):
        out = []
        for g in geoms:
            c = g.intersection(canvas)
            for part in getattr(c, "geoms", [c]):
                if not part.is_empty and part.is_valid and (part.area > 0.5 or part.length > 0.5) \
                        and part.geom_type in ("Polygon", "LineString"):
                    out.append(part)
        return out

    lanes = []
    for lane in net.lanes:
        poly = lane.polygon.intersection(canvas)
        line = lane.centreline.intersection(canvas)
        if poly.geom_type != "Polygon" or line.geom_type != "LineString" or line.length < 1.0:
            continue
        side = [d.intersection(canvas) if d is not None else None for d in (lane.left_divider, lane.right_divider)]
        side = [d if d is not None and d.geom_type == "LineString" and d.length > 0.5 else None for d in side]
        lanes.append(LaneRecord(polygon=poly, centreline=line, left_divider=side[0], right_divider=side[1]))
    segments = [RoadSegmentRecord(p, False) for p in clip([s.polygon for s in net.segments])]
    segments += [RoadSegmentRecord(p, True) for p in clip(net.intersections)]
    return MapGeometry(location=net.location, canvas_edge=(net.size, net.size),
                       drivable_area=clip([net.drivable]), road_segment=segments,
                       road_block=clip([s.polygon for s in net.segments]), lane=lanes,
                       ped_crossing=clip(net.crossings), walkway=clip(net.walkways),
                       road_divider=clip(net.road_dividers), lane_divider=clip(net.lane_dividers))


def _write_lyft_raster(net: RoadNetwork, path: Path, res: float = 0.1):
    """Drivable area at 0.1 m/px, row 0 north (MapMask's convention: row = H - y / res)."""
    n = int(round(net.size / res))
    mask = np.zeros((n, n), np.uint8)
    for poly in getattr(net.drivable, "geoms", [net.drivable]):
        rings = [poly.exterior, *poly.interiors]
        pts = [np.round(np.stack([np.asarray(r.coords)[:, 0] / res, n - np.asarray(r.coords)[:, 1] / res], 1))
               .astype(np.int32) for r in rings]
        cv2.fillPoly(mask, pts, 255)
    path.parent.mkdir(parents=True, exist_ok=True)
    cv2.imwrite(str(path), mask)


def _describe(scene: Scene, net: RoadNetwork, night: bool, rain: bool, rng: np.random.Generator) -> str:
    """A nuScenes-style description from what the scene holds (and the night/rain keywords)."""
    centre, _ = scene.ego_pose(scene.duration / 2)
    near = [m for m in scene.movers if np.linalg.norm(m.pose(scene.duration / 2)[0] - centre) < _NEAR_M]
    facts = {
        "parked cars": sum(m.parked and m.category.startswith("vehicle") for m in near) >= 2,
        "peds on sidewalk": any(m.category.startswith("human") for m in near),
        "bus": any(m.category.startswith("vehicle.bus") for m in near),
        "truck": any(m.category in ("vehicle.truck", "vehicle.trailer") for m in near),
        "cyclist": any(m.category == "vehicle.bicycle" for m in near),
        "intersection": any(p.distance(Point(*centre)) < _NEAR_M for p in net.intersections),
    }
    lanes = next((s.lanes_per_direction for s in net.segments if s.polygon.distance(Point(*centre)) < 1.0), 1)
    facts["big street" if lanes >= 2 else "narrow street"] = True
    words = (["Night"] if night else []) + (["rain" if night else "Rain"] if rain else [])
    if scene.ego.speed == 0:
        words.append("wait at intersection" if facts.pop("intersection") else "waiting")
    present = [name for name, yes in facts.items() if yes]
    words += list(rng.choice(present, size=min(3, len(present)), replace=False)) if present else []
    text = ", ".join(words)
    return text[0].upper() + text[1:]


def plan_jobs(cfg: WorldConfig) -> list[SceneJob]:
    """One job per scene: every group's train scenes, then its val scenes, numbered per dataset."""
    jobs = []
    counters = {"nuscenes": 0, "lyft": 0}
    for group in cfg.scenes:
        for split in ["train"] * group.train + ["val"] * group.val:
            i = len(jobs)
            n = counters[group.dataset]
            counters[group.dataset] += 1
            night = float(group.night) * cfg.illumination.severity
            rain = float(group.rain) * cfg.weather.severity
            t0 = 1_530_000_000_000_000 + i * 100_000_000
            if group.dataset == "nuscenes":
                vehicle = "n008" if group.location.startswith("boston") else "n015"
                log = f"{vehicle}-2018-08-{1 + n % 28:02d}-{10 + n % 12:02d}-{n % 60:02d}-00"
                name = f"scene-{n + 1:04d}"
            else:
                vehicle = f"host-a{101 + n % 30}"
                log = f"{vehicle}-{n:04d}"
                name = f"{vehicle}-lidar0-{t0 * 1000}-{(t0 + 20_000_000) * 1000}"
            jobs.append(SceneJob(index=i, dataset=group.dataset, name=name, description="",
                                 location=group.location, night=night, rain=rain, seed=cfg.seed,
                                 t0_us=t0, log_name=log, vehicle=vehicle, split=split,
                                 night_domain=group.night, rain_domain=group.rain))
    return jobs


DOMAIN_FILTERS = {"night": lambda job: job.night_domain, "rain": lambda job: job.rain_domain}
"""``generate(only=...)``: the scenes of one condition domain (a severity world of the dial)."""


def scene_of(job: SceneJob, cfg: WorldConfig, scenery: Scenery) -> tuple[Scene, np.random.Generator]:
    """The dynamic scene of a job (deterministic from the world seed and the job index), its ego
    driving inside the map region of the job's split."""
    rng = np.random.default_rng([cfg.seed, job.index, 0])
    duration = (cfg.samples_per_scene - 1) * 0.5 + 0.6
    return build_scene(scenery.network, duration, rng, region=cfg.regions()[job.split]), rng


def _map_job(args) -> tuple[str, Scenery]:
    """Build one location's map and write its map files (nuScenes: the map expansion and the
    semantic prior PNG; Lyft: the raster) into the dataset's root."""
    location, dataset, cfg, root = args
    scenery = build_location(location, cfg)
    root = Path(root) / dataset
    if dataset == "nuscenes":
        geometry = map_geometry(scenery.network)
        write_map_expansion(geometry, root)
        write_map_png(geometry, root)
    else:
        _write_lyft_raster(scenery.network, root / LYFT_LOCATION_MAP)
    return location, scenery


def _run_job(args):
    job, cfg, root = args
    scenery = _SCENERY[job.location]
    scene, rng = scene_of(job, cfg, scenery)
    rig = make_rig(job.dataset, cfg.image_scale, cfg.lidar_azimuth_step_deg, cfg.rig.severity)
    # the domain keywords follow the scene's group, not its strength: at severity 0 a night scene
    # renders as day and is still a member of the night domain (the severity dial's 0 point)
    desc = _describe(scene, scenery.network, job.night_domain, job.rain_domain, rng) if job.dataset == "nuscenes" else ""
    job = SceneJob(**{**asdict(job), "description": desc})
    tables = TableBuilder(job.dataset, "world")
    out = render_scene(job, scene, scenery, rig, cfg.samples_per_scene, cfg.sweeps_per_keyframe,
                       Path(root) / job.dataset, tables)
    out["job"] = job
    out["sensors"] = tables.tables["sensor"]
    return out


def generate(cfg: WorldConfig, out: Path, workers: int = 2, only: str | None = None) -> dict:
    """Generate the world into ``out`` (see the module docstring); returns a summary dict.
    ``only`` ("night" or "rain") keeps the scenes of that domain: the same scenes, names and
    tokens as the whole world's (a scene is a function of the world seed and its global index),
    rendered with ``cfg``'s severities; the severity dial's target worlds."""
    out = Path(out)
    jobs = plan_jobs(cfg)
    if only is not None:
        if only not in DOMAIN_FILTERS:
            raise ValueError(f"only: expected one of {sorted(DOMAIN_FILTERS)}, got {only!r}")
        jobs = [j for j in jobs if DOMAIN_FILTERS[only](j)]
    dataset_of = {j.location: j.dataset for j in jobs}
    locations = sorted(dataset_of)
    # The maps are built and their files written in the pool too (each is a function of the
    # world seed and its location alone), and only then the scene workers fork, so they share
    # every map the parent holds (forked_pool: what the parent must not have run before).
    with forked_pool(max(1, min(workers, len(locations)))) as pool:
        tasks = [(loc, dataset_of[loc], cfg, str(out)) for loc in locations]
        for loc, scenery in tqdm(pool.imap_unordered(_map_job, tasks), total=len(tasks),
                                 desc="world: maps", unit="map"):
            _SCENERY[loc] = scenery
    builders = {ds: TableBuilder(ds, "world") for ds in ("nuscenes", "lyft")}
    results = []
    with forked_pool(max(1, workers)) as pool:
        it = pool.imap(_run_job, [(j, cfg, str(out)) for j in jobs])
        for res in tqdm(it, total=len(jobs), desc="world: scenes", unit="scene"):
            results.append(res)
    for res in results:
        b = builders[res["job"].dataset]
        for s in res["sensors"]:
            b.sensor(s["channel"], s["modality"])
        b.extend(res["records"])
    summary = {"scenes": len(jobs), "samples": len(jobs) * cfg.samples_per_scene, "datasets": {}}
    for ds, b in builders.items():
        if not b.tables["scene"]:
            continue
        root = out / ds
        logs_by_loc: dict[str, list[str]] = {}
        for log in b.tables["log"]:
            logs_by_loc.setdefault(log["location"], []).append(log["token"])
        for loc, logs in logs_by_loc.items():
            filename = map_png_name(loc) if ds == "nuscenes" else LYFT_LOCATION_MAP   # written by _map_job
            b.tables["map"].append({"token": token(ds, "map", loc), "log_tokens": logs,
                                    "category": "semantic_prior", "filename": filename})
        b.write(root / (NUSCENES_VERSION if ds == "nuscenes" else "data"))
        split = {name: sorted(r["job"].name for r in results if r["job"].dataset == ds and r["job"].split == name)
                 for name in ("train", "val")}
        (root / WORLD_SPLIT).write_text(json.dumps(split, indent=1))
        summary["datasets"][ds] = {"scenes": len(b.tables["scene"]), "samples": len(b.tables["sample"]),
                                   "train_scenes": len(split["train"]), "val_scenes": len(split["val"])}
    brightness = [v for r in results for v in r["stats"]["brightness"]]
    summary["mean_brightness"] = float(np.mean(brightness)) if brightness else 0.0
    (out / "world.json").write_text(json.dumps(summary, indent=2))
    return summary
