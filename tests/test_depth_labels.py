"""Depth GT binning, augmentation consistency, BEV labels and the dataset."""
import numpy as np
import pytest
import torch
from shapely.geometry import LineString, Polygon

from dualcross.config import AugmentConfig, load
from dualcross.data.augment import depth_distribution, draw_aug, warp_image
from dualcross.data.cache import Cache, project_to_cameras
from dualcross.data.dataset import DatasetOptions, DriveDataset, collate
from dualcross.data.devkit import CameraRecord
from dualcross.data.labels import draw_lines, fill_polygons
from dualcross.geometry import BevGrid, depth_bin
from dualcross.world.rigs import make_rig

DB = (4.0, 45.0, 1.0)
NO_AUG = AugmentConfig((1.0, 1.0), (0.0, 0.0), 0.0, False, (0.0, 0.0, 0.0, 0.0), 6)


def test_point_counts_give_the_point_number_distribution():
    # one cell (pixel block 0..7 x 0..7) gets 3 points at 10 m and 1 point at 20 m; another gets 1
    uvd = np.array([[1, 1, 10.0], [2, 3, 10.2], [5, 5, 9.8], [6, 2, 20.0], [20, 3, 7.0]], np.float32)
    A = np.eye(3)
    rng = np.random.default_rng(0)
    dist, valid = depth_distribution(uvd, A, (16, 32), 8, DB, "count", rng)
    assert dist.shape == (41, 2, 4) and valid.sum() == 2
    assert dist[6, 0, 0] == pytest.approx(0.75) and dist[16, 0, 0] == pytest.approx(0.25)
    assert dist[3, 0, 2] == 1.0 and dist[:, 1].sum() == 0
    uni, _ = depth_distribution(uvd, A, (16, 32), 8, DB, "uniform", rng)
    assert uni[6, 0, 0] == uni[16, 0, 0] == 0.5          # the official code's (buggy) output
    maj, _ = depth_distribution(uvd, A, (16, 32), 8, DB, "majority", rng)
    assert maj[6, 0, 0] == 1.0 and maj[:, 0, 0].sum() == 1.0
    soft, _ = depth_distribution(uvd, A, (16, 32), 8, DB, "softmax", rng)
    assert soft[6, 0, 0] > soft[16, 0, 0] > soft[0, 0, 0] > 0
    rnd, _ = depth_distribution(uvd, A, (16, 32), 8, DB, "random", rng)
    assert rnd[:, 0, 0].sum() == 1.0 and (rnd[6, 0, 0] == 1.0 or rnd[16, 0, 0] == 1.0)
    with pytest.raises(ValueError):
        depth_distribution(uvd, A, (16, 32), 8, DB, "mode", rng)


def test_depth_bin_edges():
    assert list(depth_bin(np.array([3.4, 3.6, 4.0, 44.4, 44.6, 10.49]), DB)) == [-1, 0, 0, 40, -1, 6]


def test_known_point_lands_on_known_pixel_and_bin():
    rig = make_rig("nuscenes", 0.22, 1.0)
    front = next(c for c in rig.cameras if c.channel == "CAM_FRONT")
    cam = CameraRecord("CAM_FRONT", "x.jpg", front.intrinsic, front.ego_T_cam, front.width, front.height)
    # a point 20 m ahead of the camera on its optical axis projects to the principal point
    p_ego = front.ego_T_cam[:3, :3] @ np.array([0, 0, 20.0]) + front.ego_T_cam[:3, 3]
    (uvd,) = project_to_cameras(p_ego[None], [cam])
    assert uvd[0, :2] == pytest.approx(front.intrinsic[:2, 2], abs=1e-3) and uvd[0, 2] == pytest.approx(20.0)
    # at 352x198 the principal point (179.2, 107.7) is in stride-8 cell (13, 22); 20 m is bin 16
    dist, valid = depth_distribution(uvd, np.eye(3), (198, 352), 8, DB, "count", np.random.default_rng(0))
    assert valid.sum() == 1 and valid[13, 22] and dist[16, 13, 22] == 1.0
    # and a point 10 m ahead, 2 m left of the ego, 0.5 m up: x right = -2 (camera frame)
    p = np.array([front.translation[0] + 10.0, 2.0, 0.5])
    (uvd,) = project_to_cameras(p[None], [cam])
    K = front.intrinsic
    assert uvd[0, 0] == pytest.approx(K[0, 2] + K[0, 0] * (-(2.0 - front.translation[1])) / 10.0, abs=1e-3)
    assert uvd[0, 1] == pytest.approx(K[1, 2] + K[1, 1] * -(0.5 - front.translation[2]) / 10.0, abs=1e-3)


def test_augmentation_keeps_depth_and_image_aligned():
    """A bright marker drawn where a point projects stays on the point's cell after augmentation."""
    rng = np.random.default_rng(3)
    cfg = AugmentConfig((0.8, 1.2), (0.0, 0.2), 5.4, True, (0.0, 0.0, 0.0, 0.0), 6)
    h, w, final = 198, 352, (128, 352)
    for _ in range(20):
        u, v = rng.uniform(60, 290), rng.uniform(110, 180)
        img = np.zeros((h, w, 3), np.uint8)
        img[int(round(v)) - 1:int(round(v)) + 2, int(round(u)) - 1:int(round(u)) + 2] = 255
        aug = draw_aug(w, h, final, cfg, True, rng)
        out = warp_image(img, aug, final).max(-1)
        if out.max() < 50:
            continue                                   # cropped away
        dist, valid = depth_distribution(np.array([[u, v, 12.0]], np.float32), aug.A, final, 8, DB, "count", rng)
        r, c = np.unravel_index(np.argmax(out), out.shape)
        assert valid.sum() == 1 and valid[r // 8, c // 8] or abs(r % 8 - 3.5) > 3 or abs(c % 8 - 3.5) > 3


def test_label_rasterization_cells():
    grid = BevGrid((-10.0, 10.0, 0.5), (-10.0, 10.0, 0.5), (-10.0, 10.0, 20.0))
    mask = np.zeros((40, 40), np.uint8)
    # a 2 m x 1 m box from x in [2, 4), y in [-1, 0): cells ix 24..27, iy 18..19
    fill_polygons(mask, [Polygon([(2, -1), (4, -1), (4, 0), (2, 0)])], grid)
    assert set(zip(*np.nonzero(mask))) == {(ix, iy) for ix in range(24, 28) for iy in range(18, 20)}
    lane = np.zeros((40, 40), np.uint8)
    draw_lines(lane, [LineString([(-10, 3.0), (10, 3.0)])], grid, width_m=1.0)
    rows = np.nonzero(lane[20])[0]
    assert list(rows) == [25, 26]                                   # 1 m wide at y = 3 m: cells [2.5, 3.5)


def test_dataset_batch(smoke_world):
    params = load(smoke_world.params)
    cache = Cache(smoke_world.cache / "nuscenes")
    ds = DriveDataset(cache, list(range(len(cache.samples))), params.data, params.grid,
                      DatasetOptions(train=True, domain=1, seed=5, with_paint=True))
    b = collate([ds[0], ds[1]])
    H, W = params.data.final_dim
    n = params.data.augment.ncams_train
    D = int(round((params.grid.dbound[1] - params.grid.dbound[0]) / params.grid.dbound[2]))
    assert b.images.shape == (2, n, 3, H, W) and b.depth_gt.shape == (2, n, D, H // 8, W // 8)
    assert b.lidar_paint.shape == (2, n, 3, H, W) and b.lidar_paint.abs().sum() > 0
    assert torch.all(b.domain == 1) and b.bev.shape[1] == 3 and b.bev_valid.all()
    s = b.depth_gt.sum(2)
    assert torch.allclose(s[b.depth_valid], torch.ones(1)) and torch.all(s[~b.depth_valid] == 0)
    again = collate([ds[0], ds[1]])
    assert torch.equal(again.images, b.images)                     # same seed, same augmentation
    ds.set_epoch(1)
    assert not torch.equal(collate([ds[0]]).images, b.images[:1])
    val = DriveDataset(cache, [0], params.data, params.grid, DatasetOptions(train=False, domain=0, seed=5))
    assert collate([val[0]]).images.shape[1] == 6 and collate([val[0]]).lidar_paint is None


def test_fov_matching_scales_target_to_source_focal(smoke_world):
    params = load(smoke_world.params)
    lyft = Cache(smoke_world.cache / "lyft")
    nus = Cache(smoke_world.cache / "nuscenes")
    from dualcross.data.dataset import reference_focal
    ref = reference_focal(nus, [0], params.data.final_dim)
    ds = DriveDataset(lyft, [0], params.data, params.grid, DatasetOptions(False, 1, 0, reference_focal=ref))
    cam = lyft.samples[0]["cameras"][1]
    aug = draw_aug(cam["width"], cam["height"], params.data.final_dim, params.data.augment, False,
                   np.random.default_rng(0), ds.fov_scale(cam))
    assert cam["intrinsic"][0][0] * aug.A[0, 0] == pytest.approx(ref[cam["channel"]])


def test_missing_table_and_file_errors_name_the_file(tmp_path, smoke_world):
    import shutil
    from dualcross.data.devkit import DataError, DriveData
    from dualcross.world.generate import NUSCENES_VERSION
    root = tmp_path / "nus"
    shutil.copytree(smoke_world.world / "nuscenes" / NUSCENES_VERSION, root / NUSCENES_VERSION)
    (root / NUSCENES_VERSION / "ego_pose.json").unlink()
    with pytest.raises(DataError, match="ego_pose.json is missing"):
        DriveData("nuscenes", root, NUSCENES_VERSION)
    data = DriveData("nuscenes", smoke_world.world / "nuscenes", NUSCENES_VERSION)
    with pytest.raises(DataError, match="no_such.jpg is missing"):
        data.path("samples/CAM_FRONT/no_such.jpg")
    with pytest.raises(FileNotFoundError, match="labels.npz is missing"):
        Cache(_copy_without(smoke_world.cache / "nuscenes", tmp_path / "c", "labels.npz"))


def _copy_without(src, dst, name):
    import shutil
    shutil.copytree(src, dst)
    (dst / name).unlink()
    return dst


def test_the_depth_gt_stage_builds_a_cache_with_another_sweep_count(smoke_world, tmp_path):
    """--nsweeps 1 (the density caches): fewer points than the default's 3 sweeps, same samples;
    more sweeps than the world has is refused naming the param."""
    import numpy as np

    from stages import depth_gt
    out = tmp_path / "cache-sweeps1"
    assert depth_gt.main(["--params", str(smoke_world.params), "--world", str(smoke_world.world), "--splits",
                          str(smoke_world.splits), "--nsweeps", "1", "--datasets", "nuscenes", "--out", str(out)]) == 0
    assert not (out / "lyft").exists()
    one = np.load(out / "nuscenes" / "points.npy", mmap_mode="r")
    three = np.load(smoke_world.cache / "nuscenes" / "points.npy", mmap_mode="r")
    assert 0 < len(one) < len(three)
    with pytest.raises(SystemExit, match="world.sweeps_per_keyframe"):
        depth_gt.main(["--params", str(smoke_world.params), "--world", str(smoke_world.world), "--splits",
                       str(smoke_world.splits), "--nsweeps", "9", "--out", str(tmp_path / "x")])
