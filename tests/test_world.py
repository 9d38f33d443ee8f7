"""The synthetic world read back through the real devkits."""
import json
import warnings

import numpy as np
import pytest

from dualcross.config import load
from dualcross.geometry import transform_matrix
from dualcross.world import generate as gen
from dualcross.world.raycast import PEDESTRIAN, VEHICLE, Boxes, cast
from dualcross.world.scene import PEDESTRIAN_CATEGORY
from dualcross.world.tables import TABLES, token


@pytest.fixture(scope="module")
def nusc(smoke_world):
    from nuscenes.nuscenes import NuScenes
    with warnings.catch_warnings():
        warnings.simplefilter("error", DeprecationWarning)
        return NuScenes(gen.NUSCENES_VERSION, str(smoke_world.world / "nuscenes"), verbose=False)


def test_tables_and_files(smoke_world, nusc):
    root = smoke_world.world / "nuscenes"
    for name in TABLES:
        assert (root / gen.NUSCENES_VERSION / f"{name}.json").is_file()
    assert {s["channel"] for s in nusc.sensor} == {"LIDAR_TOP", "CAM_FRONT", "CAM_FRONT_LEFT", "CAM_FRONT_RIGHT",
                                                   "CAM_BACK", "CAM_BACK_LEFT", "CAM_BACK_RIGHT"}
    for sd in nusc.sample_data:
        assert (root / sd["filename"]).is_file()
        if sd["next"]:
            nxt = nusc.get("sample_data", sd["next"])
            assert nxt["prev"] == sd["token"] and nxt["timestamp"] > sd["timestamp"]
    lidar = [sd for sd in nusc.sample_data if sd["filename"].endswith(".pcd.bin")]
    assert any(not sd["is_key_frame"] for sd in lidar) and any(sd["is_key_frame"] for sd in lidar)
    pts = np.fromfile(root / lidar[0]["filename"], dtype=np.float32).reshape(-1, 5)
    assert len(pts) > 100 and set(np.unique(pts[:, 4])) <= set(range(64))
    for cs in nusc.calibrated_sensor:
        assert abs(np.linalg.norm(cs["rotation"]) - 1) < 1e-6
    cats = {nusc.get("category", i["category_token"])["name"] for i in nusc.instance}
    assert any(c.startswith("vehicle.") for c in cats)
    assert all(a["visibility_token"] in {"1", "2", "3", "4"} for a in nusc.sample_annotation)


def test_descriptions_and_locations(nusc):
    for scene in nusc.scene:
        log = nusc.get("log", scene["log_token"])
        assert log["location"] in ("boston-seaport", "singapore-onenorth", "singapore-queenstown",
                                   "singapore-hollandvillage")
        d = scene["description"].lower()
        if log["location"].startswith("boston"):
            assert "night" not in d            # as in nuScenes, Boston has no night scenes
    assert any("night" in s["description"].lower() for s in nusc.scene)
    assert any("rain" in s["description"].lower() for s in nusc.scene)


def test_maps_load_through_devkit(smoke_world):
    from nuscenes.map_expansion.map_api import NuScenesMap
    m = NuScenesMap(str(smoke_world.world / "nuscenes"), "boston-seaport")
    assert m.road_segment and m.lane and m.road_divider and m.lane_divider and m.drivable_area
    lane = m.lane[0]
    poly = m.extract_polygon(lane["polygon_token"])
    c = poly.representative_point()
    assert lane["token"] in m.layers_on_point(c.x, c.y)["lane"] or m.layers_on_point(c.x, c.y)["lane"]


def test_lyft_loads_through_sdk(smoke_world):
    from lyft_dataset_sdk.lyftdataset import LyftDataset
    from lyft_dataset_sdk.utils.map_mask import MapMask
    ly = LyftDataset(data_path=str(smoke_world.world / "lyft"), json_path=str(smoke_world.world / "lyft" / "data"),
                     verbose=False)
    path, boxes, K = ly.get_sample_data(ly.sample[0]["data"]["CAM_FRONT"])
    assert path.exists() and K.shape == (3, 3)
    ego = ly.get("ego_pose", ly.get("sample_data", ly.sample[0]["data"]["LIDAR_TOP"])["ego_pose_token"])
    mask = MapMask(smoke_world.world / "lyft" / ly.map[0]["filename"], resolution=0.1)
    assert mask.is_on_mask(ego["translation"][0], ego["translation"][1])     # the ego drives on the road


def _rebuild(smoke_world, scene_name):
    params = load(smoke_world.params)
    job = next(j for j in gen.plan_jobs(params.world) if j.name == scene_name and j.dataset == "nuscenes")
    scenery = gen.build_location(job.location, params.world)
    scene, _ = gen.scene_of(job, params.world, scenery)
    return job, scenery, scene


def test_devkit_boxes_land_on_rendered_vehicles(smoke_world, nusc):
    """A box from the devkit's own get_sample_data projects onto pixels our ray caster shows as
    that vehicle, and LiDAR points inside it match num_lidar_pts."""
    from nuscenes.utils.geometry_utils import points_in_box, view_points
    checked = hits = 0
    for scene in nusc.scene[:2]:
        job, scenery, world_scene = _rebuild(smoke_world, scene["name"])
        inst_of = {token("nuscenes", "inst", job.index, i): i for i in range(len(world_scene.movers))}
        sample = nusc.get("sample", scene["first_sample_token"])
        for channel in ("CAM_FRONT", "CAM_FRONT_LEFT", "CAM_FRONT_RIGHT", "CAM_BACK"):
            sd = nusc.get("sample_data", sample["data"][channel])
            _, boxes, K = nusc.get_sample_data(sd["token"])
            pose = nusc.get("ego_pose", sd["ego_pose_token"])
            cs = nusc.get("calibrated_sensor", sd["calibrated_sensor_token"])
            global_T_cam = transform_matrix(pose["translation"], pose["rotation"]) @ \
                transform_matrix(cs["translation"], cs["rotation"])
            t = (sd["timestamp"] - job.t0_us) / 1e6
            dyn = world_scene.boxes(t)
            all_boxes = Boxes.concat([scenery.boxes, dyn])
            for box in boxes:
                ann = nusc.get("sample_annotation", box.token)
                if ann["visibility_token"] != "4" or box.center[2] > 35:
                    continue
                u, v = view_points(box.center[:, None], K, normalize=True)[:2, 0]
                if not (0 <= u < sd["width"] and 0 <= v < sd["height"]):
                    continue
                ray = np.linalg.inv(K) @ np.array([u, v, 1.0])
                d = global_T_cam[:3, :3] @ (ray / np.linalg.norm(ray))
                hit = cast(global_T_cam[:3, 3], d[None].astype(np.float32), all_boxes, 150.0)
                checked += 1
                b = hit.box[0]
                hits += b >= len(scenery.boxes) and all_boxes.ident[b] == inst_of[ann["instance_token"]]
        lidar = nusc.get("sample_data", sample["data"]["LIDAR_TOP"])
        _, lboxes, _ = nusc.get_sample_data(lidar["token"])
        pts = np.fromfile(smoke_world.world / "nuscenes" / lidar["filename"], np.float32).reshape(-1, 5)
        if "rain" not in scene["description"].lower():
            for box in lboxes:
                ann = nusc.get("sample_annotation", box.token)
                inside = points_in_box(box, pts[:, :3].T, wlh_factor=1.05).sum()   # points lie on the faces
                # points on an edge shared with an occluder can fall either way of the 5 % margin
                assert abs(int(inside) - ann["num_lidar_pts"]) <= max(2, 0.15 * ann["num_lidar_pts"])
    assert checked >= 3
    assert hits / checked > 0.9


def test_world_summary(smoke_world):
    summary = json.loads((smoke_world.world / "world.json").read_text())
    assert summary["datasets"]["nuscenes"]["scenes"] > 0 and summary["datasets"]["lyft"]["scenes"] > 0


def test_same_seed_same_world(tmp_path, smoke_world):
    """Tables are byte-identical when one scene is regenerated from the same seed."""
    params = load(smoke_world.params)
    job = gen.plan_jobs(params.world)[0]
    gen._SCENERY[job.location] = gen.build_location(job.location, params.world)
    a = gen._run_job((job, params.world, str(tmp_path / "a")))
    b = gen._run_job((job, params.world, str(tmp_path / "b")))
    assert json.dumps(a["records"]) == json.dumps(b["records"])
    img = a["records"]["sample_data"][0]["filename"]
    assert (tmp_path / "a" / "nuscenes" / img).read_bytes() == (tmp_path / "b" / "nuscenes" / img).read_bytes()


def test_descriptions_follow_the_scene(smoke_world, nusc):
    """Keywords come only from the domain; the other phrases describe what the scene holds."""
    params = load(smoke_world.params)
    for scene in nusc.scene:
        job = next(j for j in gen.plan_jobs(params.world) if j.name == scene["name"])
        d = scene["description"].lower()
        assert ("night" in d) == (job.night > 0) and ("rain" in d) == (job.rain > 0)
        if "parked cars" in d or "bus" in d or "truck" in d:
            _, _, world_scene = _rebuild(smoke_world, scene["name"])
            cats = {m.category for m in world_scene.movers}
            assert ("bus" not in d or "vehicle.bus.rigid" in cats) and ("truck" not in d or cats & {"vehicle.truck", "vehicle.trailer"})


def test_val_scenes_are_driven_in_the_held_out_region(smoke_world, nusc):
    """Every key-frame ego position of a val scene lies in the map's val region, and those of a
    train scene in its train region: the two are region_margin_m (>= the BEV half extent times
    sqrt(2), the corner of the window turned with the ego) away from the boundary, so no val BEV
    window overlaps a training one."""
    params = load(smoke_world.params)
    regions = params.world.regions()
    lists = json.loads((smoke_world.world / "nuscenes" / "world_split.json").read_text())
    split_of = {n: "train" for n in lists["train"]} | {n: "val" for n in lists["val"]}
    assert set(split_of) == {s["name"] for s in nusc.scene}
    half = max(abs(v) for v in params.grid.xbound[:2] + params.grid.ybound[:2])
    for scene in nusc.scene:
        lo, hi = regions[split_of[scene["name"]]]
        token = scene["first_sample_token"]
        while token:
            sample = nusc.get("sample", token)
            pose = nusc.get("ego_pose", nusc.get("sample_data", sample["data"]["LIDAR_TOP"])["ego_pose_token"])
            assert lo <= pose["translation"][0] <= hi, (scene["name"], pose["translation"])
            token = sample["next"]
    assert regions["val"][0] - regions["train"][1] >= 2 * half * 2 ** 0.5


def test_more_sweeps_keep_the_images_the_shared_sweeps_and_the_cache(smoke_world, tmp_path):
    """A world written with 4 LiDAR sweeps per key frame (table lidar_density) instead of the
    smoke profile's 2 has byte-identical camera images, key-frame LiDAR and the sweeps both write,
    only more sweeps; and its depth-GT cache (depth_gt.nsweeps of them) is byte-identical, so
    choosing lidar_density re-runs the world and depth_gt but no training of the other tables."""
    import hashlib

    import yaml

    from stages import depth_gt, world
    raw = yaml.safe_load(smoke_world.params.read_text())
    assert raw["profiles"]["smoke"]["world"]["sweeps_per_keyframe"] == 2
    raw["profiles"]["smoke"]["world"]["sweeps_per_keyframe"] = 4
    params = tmp_path / "params.yaml"
    params.write_text(yaml.safe_dump(raw, sort_keys=False))
    w, c = tmp_path / "world", tmp_path / "cache"
    assert world.main(["--params", str(params), "--out", str(w)]) == 0

    def files(root, part):
        return {p.relative_to(root): p.read_bytes() for p in root.rglob("*") if p.is_file() and part in p.parts}
    for part in ("samples", "sweeps"):
        two, four = files(smoke_world.world, part), files(w, part)
        assert two and set(two) <= set(four)
        assert [k for k in two if two[k] != four[k]] == []
        if part == "sweeps":
            assert len(four) > len(two)           # the extra sweeps are there
    assert depth_gt.main(["--params", str(params), "--world", str(w), "--splits", str(smoke_world.splits),
                          "--out", str(c)]) == 0

    def digest(root):
        return {p.relative_to(root): hashlib.sha256(p.read_bytes()).hexdigest()
                for p in sorted(root.rglob("*")) if p.is_file()}
    assert digest(c) == digest(smoke_world.cache)


def _tree_bytes(root):
    return {p.relative_to(root).as_posix(): p.read_bytes() for p in sorted(root.rglob("*")) if p.is_file()}


def test_one_worker_writes_the_bytes_of_two(tmp_path, smoke_world):
    """The maps are built (and their files written) in the worker pool, the scenes after them in a
    second pool: one worker and two write the same world, to the byte."""
    params = load(smoke_world.params)
    gen.generate(params.world, tmp_path / "one", workers=1)
    ours = _tree_bytes(tmp_path / "one")
    theirs = {k: v for k, v in _tree_bytes(smoke_world.world).items() if k != "manifest.json"}
    assert sorted(ours) == sorted(theirs)
    assert [k for k in ours if ours[k] != theirs[k]] == []


def _boxes_one_by_one(scene, t):
    """The plain reference of ``Scene.boxes``: one ``Mover.pose`` call per mover."""
    n = len(scene.movers)
    centre, size = np.zeros((n, 3), np.float32), np.zeros((n, 3), np.float32)
    yaw, kind = np.zeros(n, np.float32), np.zeros(n, np.int16)
    for i, m in enumerate(scene.movers):
        xy, heading = m.pose(t)
        centre[i] = (xy[0], xy[1], m.size[2] / 2)
        size[i] = m.size
        yaw[i] = heading
        kind[i] = PEDESTRIAN if m.category == PEDESTRIAN_CATEGORY else VEHICLE
    return centre, size, yaw, kind


def test_vectorised_poses_are_the_movers_own_to_the_bit(smoke_world):
    """``Scene.poses`` / ``moving`` / ``boxes`` (all movers in one GEOS call) give exactly what
    ``Mover.pose`` / ``moving`` give one mover at a time, before the start, on the way, at and
    beyond the end of a path (where a mover stops)."""
    params = load(smoke_world.params)
    checked = 0
    for job in gen.plan_jobs(params.world)[:4]:
        scenery = gen._SCENERY.setdefault(job.location, gen.build_location(job.location, params.world))
        scene, _ = gen.scene_of(job, params.world, scenery)
        assert len(scene.movers) > 5
        for t in (-0.2, 0.0, 0.05, 0.3, 1.234, 3.9, 400.0):
            xy, yaw = scene.poses(t)
            ref = [m.pose(t) for m in scene.movers]
            np.testing.assert_array_equal(xy, np.array([r[0] for r in ref]))
            np.testing.assert_array_equal(yaw, np.array([r[1] for r in ref]))
            np.testing.assert_array_equal(scene.moving(t), [m.moving(t) for m in scene.movers])
            boxes = scene.boxes(t)
            for got, want in zip((boxes.centre, boxes.size, boxes.yaw, boxes.kind), _boxes_one_by_one(scene, t)):
                assert got.dtype == want.dtype
                np.testing.assert_array_equal(got, want)
            checked += len(ref)
        # at t = 400 s every mover has reached the end of its path and none is moving
        assert not scene.moving(400.0).any()
    assert checked > 100
