"""Damaged data is an error naming the file, found once in the data stages (not hours into a
training); the training cache is all a training reads; the world and the cache are pure functions
of the params."""
from __future__ import annotations

import json
import shutil

import cv2
import numpy as np
import pytest

from dualcross.data.devkit import DataError
from dualcross.data.images import read_image
from stages import depth_gt, world


@pytest.fixture()
def world_copy(smoke_world, tmp_path):
    """A private copy of the smoke world (the tests damage it)."""
    out = tmp_path / "world"
    shutil.copytree(smoke_world.world, out)
    return out


def first_file(world, pattern: str):
    return sorted((world / "nuscenes").glob(pattern))[0]


def build_cache(smoke_world, world_dir, tmp_path):
    return depth_gt.main(["--params", str(smoke_world.params), "--world", str(world_dir),
                          "--splits", str(smoke_world.splits), "--out", str(tmp_path / "cache")])


def keyframe_lidar(world_dir):
    return first_file(world_dir, "samples/LIDAR_TOP/*.pcd.bin")


def test_an_empty_keyframe_lidar_file_is_named(smoke_world, world_copy, tmp_path):
    path = keyframe_lidar(world_copy)
    path.write_bytes(b"")
    with pytest.raises(DataError, match=f"{path.name}.*empty"):
        build_cache(smoke_world, world_copy, tmp_path)


def test_a_lidar_file_cut_inside_a_record_is_named(smoke_world, world_copy, tmp_path):
    path = keyframe_lidar(world_copy)
    data = path.read_bytes()
    path.write_bytes(data[:len(data) - 7])
    with pytest.raises(DataError, match=f"{path.name}.*cut inside a record"):
        build_cache(smoke_world, world_copy, tmp_path)


def test_a_missing_image_fails_the_cache_not_the_training(smoke_world, world_copy, tmp_path):
    path = first_file(world_copy, "samples/CAM_BACK/*.jpg")
    path.unlink()
    with pytest.raises(DataError, match=f"{path.name}"):
        build_cache(smoke_world, world_copy, tmp_path)


def test_a_truncated_jpeg_is_named(tmp_path):
    img = (np.random.default_rng(0).random((72, 128, 3)) * 255).astype(np.uint8)
    path = tmp_path / "cut.jpg"
    cv2.imwrite(str(path), img)
    data = path.read_bytes()
    path.write_bytes(data[:len(data) // 2])
    with pytest.raises(DataError, match="cut.jpg"):
        read_image(path)


def test_a_partly_corrupt_jpeg_is_named(tmp_path):
    """libjpeg decodes it with only a nameless warning on stderr; we refuse it by name."""
    img = (np.random.default_rng(1).random((72, 128, 3)) * 255).astype(np.uint8)
    path = tmp_path / "bad.jpg"
    cv2.imwrite(str(path), img)
    data = bytearray(path.read_bytes())
    for i in range(len(data) // 2, len(data) // 2 + 40):
        data[i] = 0xFF if i % 2 else 0x00
    path.write_bytes(bytes(data))
    assert cv2.imread(str(path)) is not None                       # OpenCV alone would accept it
    with pytest.raises(DataError, match="bad.jpg.*damaged"):
        read_image(path)


def test_an_intact_image_reads_and_its_size_is_checked(tmp_path):
    img = (np.random.default_rng(2).random((72, 128, 3)) * 255).astype(np.uint8)
    path = tmp_path / "ok.png"
    cv2.imwrite(str(path), img[..., ::-1])
    assert np.array_equal(read_image(path, 128, 72), img)
    with pytest.raises(DataError, match="ok.png is 128x72, its sample_data record says 100x72"):
        read_image(path, 100, 72)


def test_a_truncated_table_is_named(world_copy):
    from dualcross.data.devkit import DriveData
    from dualcross.world.generate import NUSCENES_VERSION
    table = world_copy / "nuscenes" / NUSCENES_VERSION / "sample_annotation.json"
    text = table.read_text()
    table.write_text(text[:len(text) // 2])
    with pytest.raises(DataError, match="sample_annotation.json is not valid JSON"):
        DriveData("nuscenes", world_copy / "nuscenes", version=NUSCENES_VERSION)


def test_a_missing_map_expansion_fails_unless_params_say_no_map(smoke_world, world_copy, tmp_path):
    import yaml
    shutil.rmtree(world_copy / "nuscenes" / "maps" / "expansion")
    with pytest.raises(DataError, match="map expansion .*expansion is missing"):
        build_cache(smoke_world, world_copy, tmp_path)
    raw = yaml.safe_load(smoke_world.params.read_text())
    raw["labels"]["require_map"] = False
    params = tmp_path / "params.yaml"
    params.write_text(yaml.safe_dump(raw))
    assert depth_gt.main(["--params", str(params), "--world", str(world_copy), "--splits", str(smoke_world.splits),
                          "--out", str(tmp_path / "cache")]) == 0
    from dualcross.data.cache import Cache
    cache = Cache(tmp_path / "cache" / "nuscenes")
    assert cache.valid[:, 0].all() and not cache.valid[:, 1:].any()       # vehicles labelled, road/lane not


def test_training_reads_only_the_cache(smoke_world, tmp_path, monkeypatch):
    """The world's files may vanish (or be regenerated) under a training: it reads the cache."""
    monkeypatch.setenv("DUALCROSS_TRACKING", "off")
    cache = tmp_path / "cache"
    shutil.copytree(smoke_world.cache, cache)
    from dualcross.config import load
    from dualcross.train.run import execute
    hidden = smoke_world.world.with_name("world-hidden")
    smoke_world.world.rename(hidden)
    try:
        execute(load(smoke_world.params), "lss", "day2night", smoke_world.splits, cache, tmp_path / "run", None,
                stage="student", seed=0)
    finally:
        hidden.rename(smoke_world.world)
    assert (tmp_path / "run" / "run.json").is_file()


def test_world_and_cache_are_pure_functions_of_the_params(smoke_world, tmp_path):
    """No clock in any output: the same params write the same bytes (dvc.lock hashes match)."""
    assert world.main(["--params", str(smoke_world.params), "--out", str(tmp_path / "w")]) == 0
    summary = json.loads((tmp_path / "w" / "world.json").read_text())
    assert not {"seconds", "samples_per_second"} & set(summary)
    for name in ("world.json", "manifest.json", "nuscenes/world_split.json", "nuscenes/v1.0-synthetic/sample.json",
                 "lyft/data/sample_data.json"):
        assert (tmp_path / "w" / name).read_bytes() == (smoke_world.world / name).read_bytes(), name
    jpgs = sorted((smoke_world.world / "nuscenes" / "samples" / "CAM_FRONT").glob("*.jpg"))
    assert all((tmp_path / "w" / p.relative_to(smoke_world.world)).read_bytes() == p.read_bytes() for p in jpgs)
    assert build_cache(smoke_world, tmp_path / "w", tmp_path) == 0
    for kind in ("nuscenes", "lyft"):
        assert (tmp_path / "cache" / kind / "digest.json").read_text() == \
            (smoke_world.cache / kind / "digest.json").read_text()


def test_the_stage_command_prints_the_named_error_without_a_traceback(smoke_world, world_copy, tmp_path):
    import subprocess
    import sys
    path = keyframe_lidar(world_copy)
    path.write_bytes(b"")
    done = subprocess.run([sys.executable, "-m", "stages.depth_gt", "--params", str(smoke_world.params),
                           "--world", str(world_copy), "--splits", str(smoke_world.splits),
                           "--out", str(tmp_path / "cache")], capture_output=True, text=True)
    assert done.returncode == 1
    assert "Traceback" not in done.stderr
    last = done.stderr.strip().splitlines()[-1]
    assert last.startswith("depth_gt: error: LiDAR file") and path.name in last and "empty" in last


def test_one_cache_worker_writes_the_bytes_of_two(smoke_world, tmp_path):
    """depth_gt computes the samples in forked workers and writes them in sample order: one worker
    (no pool) writes every file of the cache as two do (the fixture's stage run)."""
    assert depth_gt.main(["--params", str(smoke_world.params), "--world", str(smoke_world.world),
                          "--splits", str(smoke_world.splits), "--out", str(tmp_path / "one"), "--workers", "1"]) == 0
    files = sorted(p.relative_to(smoke_world.cache) for p in smoke_world.cache.rglob("*") if p.is_file())
    assert files and files == sorted(p.relative_to(tmp_path / "one") for p in (tmp_path / "one").rglob("*")
                                     if p.is_file())
    assert [f for f in files if (tmp_path / "one" / f).read_bytes() != (smoke_world.cache / f).read_bytes()] == []


def test_a_damaged_file_found_by_a_worker_is_named(smoke_world, world_copy, tmp_path):
    """An error raised in a depth_gt worker reaches the stage with the file's name, as in one process."""
    lidar = sorted((world_copy / "nuscenes").glob("samples/LIDAR_TOP/*.pcd.bin"))[-1]     # a late sample
    lidar.write_bytes(b"")
    for workers in ("1", "2"):
        with pytest.raises(DataError, match=lidar.name):
            depth_gt.main(["--params", str(smoke_world.params), "--world", str(world_copy),
                           "--splits", str(smoke_world.splits), "--out", str(tmp_path / workers), "--workers", workers])


def test_training_refuses_a_manifest_edited_to_leak_and_a_cache_of_other_classes(smoke_world, tmp_path):
    """A manifest edited after the split stage wrote it (a target-val scene added to target_train)
    and a cache whose label channels are in another class order are refused by name, before any
    training or evaluation reads them."""
    from dualcross.config import load
    from dualcross.train.data import load_manifest, make_dataset
    splits = tmp_path / "splits"
    shutil.copytree(smoke_world.splits, splits)
    path = splits / "day2night.json"
    m = json.loads(path.read_text())
    assert load_manifest(splits, "day2night") == m
    m["target_train"].append(m["target_val"][0])
    path.write_text(json.dumps(m))
    with pytest.raises(ValueError, match=rf"(?s)day2night.json leaks scenes.*in both target_train and target_val: "
                                         rf"{m['target_val'][0]}"):
        load_manifest(splits, "day2night")

    params = load(smoke_world.params)
    m = json.loads((smoke_world.splits / "day2night.json").read_text())
    assert len(make_dataset(smoke_world.cache, m["target"], m["target_val"], params, train=False, label=1, seed=0))
    cache = tmp_path / "cache"
    shutil.copytree(smoke_world.cache, cache)
    index = cache / "nuscenes" / "index.json"
    raw = json.loads(index.read_text())
    raw["classes"] = ["road", "vehicle", "lane"]
    index.write_text(json.dumps(raw))
    with pytest.raises(ValueError, match=r"holds labels of classes \['road', 'vehicle', 'lane'\], params "
                                         r"labels.classes are \['vehicle', 'road', 'lane'\]"):
        make_dataset(cache, m["target"], m["target_val"], params, train=False, label=1, seed=0)
