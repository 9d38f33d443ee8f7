"""The real-data path, on the synthetic world dressed as real data: nuScenes v1.0-mini (the
devkit's mini split; the paper's counts apply to v1.0-trainval only), a scene in no list of the
split refused by name, and a nuScenes-only run that asks for a Lyft shift."""
from __future__ import annotations

import json
import shutil

import pytest
import yaml

from dualcross.world.generate import NUSCENES_VERSION
from stages import split, world

MINI = ["scene-0061", "scene-0553", "scene-0655", "scene-0757", "scene-0796", "scene-1077", "scene-1094",
        "scene-1100", "scene-0103", "scene-0916"]


def as_mini(smoke_world, tmp_path, names=MINI) -> tuple:
    """The smoke world's nuScenes part as a 'real' v1.0-mini dataset with mini scene names."""
    root = tmp_path / "nuscenes"
    shutil.copytree(smoke_world.world / "nuscenes", root)
    (root / NUSCENES_VERSION).rename(root / "v1.0-mini")
    table = root / "v1.0-mini" / "scene.json"
    scenes = json.loads(table.read_text())
    for scene, name in zip(scenes, names):
        scene["name"] = name
    table.write_text(json.dumps(scenes))
    raw = yaml.safe_load(smoke_world.params.read_text())
    raw["source"].update(dataset="nuscenes", nuscenes_root=str(root), nuscenes_version="v1.0-mini")
    raw["shifts"] = ["boston2singapore"]
    params = tmp_path / "params.yaml"
    params.write_text(yaml.safe_dump(raw, sort_keys=False))
    assert world.main(["--params", str(params), "--out", str(tmp_path / "world")]) == 0
    return params, [s["name"] for s in scenes]


def run_split(params, tmp_path):
    return split.main(["--params", str(params), "--world", str(tmp_path / "world"), "--out", str(tmp_path / "splits")])


def test_nuscenes_mini_uses_the_mini_split_and_skips_the_trainval_counts(smoke_world, tmp_path, capsys):
    params, names = as_mini(smoke_world, tmp_path)
    assert run_split(params, tmp_path) == 0
    assert "not checked" in capsys.readouterr().out
    m = json.loads((tmp_path / "splits" / "nuscenes2lyft.json").read_text()) \
        if (tmp_path / "splits" / "nuscenes2lyft.json").exists() else None
    assert m is None                                           # no Lyft data: that shift is not built
    b2s = json.loads((tmp_path / "splits" / "boston2singapore.json").read_text())
    assert b2s["source_train"] and b2s["target_val"]
    l2n = json.loads((tmp_path / "splits" / "boston2singapore.json").read_text())
    assert set(l2n["source_train"] + l2n["source_val"] + l2n["target_train"] + l2n["target_val"]) <= set(names)


def test_a_scene_in_neither_mini_list_is_refused_by_name(smoke_world, tmp_path):
    params, names = as_mini(smoke_world, tmp_path, names=["scene-9999"] + MINI[1:])
    assert "scene-9999" in names
    with pytest.raises(SystemExit, match="scene-9999"):
        run_split(params, tmp_path)


def test_a_nuscenes_only_run_names_the_missing_lyft_dataset(smoke_world, tmp_path):
    params, _ = as_mini(smoke_world, tmp_path)
    raw = yaml.safe_load(params.read_text())
    raw["shifts"] = ["boston2singapore", "nuscenes2lyft"]
    params.write_text(yaml.safe_dump(raw, sort_keys=False))
    with pytest.raises(SystemExit, match="shift nuscenes2lyft needs the lyft dataset .*source.lyft_root"):
        run_split(params, tmp_path)


def test_a_bad_dataset_root_fails_in_the_params_stage(smoke_world, tmp_path, capsys):
    from stages import params as params_stage
    raw = yaml.safe_load(smoke_world.params.read_text())
    raw["source"].update(dataset="nuscenes", nuscenes_root=str(tmp_path / "nowhere"), nuscenes_version="v1.0-mini")
    path = tmp_path / "params.yaml"
    path.write_text(yaml.safe_dump(raw, sort_keys=False))
    assert params_stage.main(["--params", str(path), "--out", str(tmp_path / "p")]) == 1
    err = capsys.readouterr().err
    assert "source.nuscenes_root / source.nuscenes_version" in err and "nowhere" in err
