import json

import pytest

from dualcross.data.splits import (EXPECTED_REAL, SHIFTS, Manifest, SceneInfo, block_split, build_manifest,
                                   check_real_counts, domains_of, members, split_domain, validate_manifest)

FIXTURE = [
    SceneInfo("scene-0001", "Night, big street, bus stop", "singapore-onenorth", "nuscenes"),
    SceneInfo("scene-0002", "Rain, parking lot", "boston-seaport", "nuscenes"),
    SceneInfo("scene-0003", "Wait at intersection, peds", "boston-seaport", "nuscenes"),
    SceneInfo("scene-0004", "night, RAIN, heavy traffic", "singapore-queenstown", "nuscenes"),
    SceneInfo("scene-0005", "Parked cars, nightclub district", "singapore-hollandvillage", "nuscenes"),
    SceneInfo("host-a101-lidar0-1", "", "Palo Alto", "lyft"),
]


def test_keyword_and_location_rules():
    d = {s.name: domains_of(s) for s in FIXTURE}
    assert {"night", "dry", "singapore", "nuscenes"} <= d["scene-0001"]
    assert {"day", "rain", "boston"} <= d["scene-0002"]
    assert {"day", "dry", "boston"} <= d["scene-0003"]
    assert {"night", "rain", "singapore"} <= d["scene-0004"] and "singapore_day" not in d["scene-0004"]
    # the rule is the plain case-insensitive substring test, so "nightclub" counts as night
    assert "night" in d["scene-0005"]
    assert d["host-a101-lidar0-1"] == {"lyft", "day", "dry"}
    assert members(FIXTURE, "day") == ["scene-0002", "scene-0003"]      # Lyft joins no nuScenes domain
    assert members(FIXTURE, "lyft") == ["host-a101-lidar0-1"]


def test_block_rule():
    names = [f"s{i:03d}" for i in range(19)]
    train, val = block_split(names, "night")
    assert val[:4] == ["s006", "s007", "s014", "s015"] and val[-1] == "s018"
    assert len(train) == 14 and len(val) == 5 and not set(train) & set(val)


@pytest.mark.parametrize("domain,total", [("boston", 467), ("singapore", 383), ("night", 99), ("rain", 165),
                                          ("singapore_day", 284), ("lyft", 180)])
def test_block_rule_gives_the_papers_counts(domain, total):
    train, val = block_split([f"n{i:04d}" for i in range(total)], domain)
    assert (len(train), len(val)) == EXPECTED_REAL[domain]


def _real_like():
    """Scenes with nuScenes trainval's domain sizes (names made up): Boston 467 (60 rain), then
    Singapore 383 whose 99 night scenes (16 also rain) sit at 73 of the block rule's Singapore-train
    positions and 26 of its val positions, as the official lists nest Singapore-day in Singapore's
    parts (214/70); 89 Singapore day scenes are rain; 180 Lyft scenes."""
    scenes = [SceneInfo(f"scene-{i:04d}", "Rain" if i < 60 else "Day", "boston-seaport", "nuscenes")
              for i in range(467)]
    singapore = [f"scene-{i:04d}" for i in range(467, 850)]
    sg_train, sg_val = block_split(singapore, "singapore")
    night = set(sg_train[:73]) | set(sg_val[:26])
    night_rain = set(sorted(night)[:16])
    day_rain = set([n for n in singapore if n not in night][:89])
    for name in singapore:
        desc = ("Night, rain" if name in night_rain else "Night") if name in night else \
            ("Rain" if name in day_rain else "Day")
        scenes.append(SceneInfo(name, desc, "singapore-onenorth", "nuscenes"))
    for k in range(180):
        scenes.append(SceneInfo(f"host-{k:03d}", "", "Palo Alto", "lyft"))
    official = {"train": [s.name for s in scenes if s.dataset == "nuscenes"][:700],
                "val": [s.name for s in scenes if s.dataset == "nuscenes"][700:]}
    return scenes, official


def test_real_count_check_passes_and_fails():
    scenes, official = _real_like()
    assert check_real_counts(scenes, official) == []
    first = next(i for i, s in enumerate(scenes) if s.description == "Night, rain")
    broken = scenes[:first] + scenes[first + 1:]          # one night+rain scene missing
    problems = check_real_counts(broken, official)
    assert any(p.startswith("night:") for p in problems) and any(p.startswith("rain:") for p in problems)


def test_manifests_of_the_synthetic_world(smoke_world):
    world_split = {}
    for kind in ("nuscenes", "lyft"):
        lists = json.loads((smoke_world.world / kind / "world_split.json").read_text())
        world_split.update({n: "train" for n in lists["train"]}, **{n: "val" for n in lists["val"]})
    for name in SHIFTS:
        m = json.loads((smoke_world.splits / f"{name}.json").read_text())
        if SHIFTS[name].same_domain:         # no target: scored on source val
            assert m["source_train"] and m["source_val"] and not m["target_train"] and not m["target_val"]
        else:
            assert m["source_train"] and m["target_train"] and m["target_val"]
        assert validate_manifest(m) == []
        # every part follows the world's own split: train parts hold train-region scenes only
        for part in ("source_train", "target_train"):
            assert {world_split[n] for n in m[part]} == ({"train"} if m[part] else set()), (name, part)
        for part in ("source_val", "target_val"):
            assert {world_split[n] for n in m[part]} <= {"val"}, (name, part)
    b2s = json.loads((smoke_world.splits / "boston2singapore.json").read_text())
    phase = b2s["phases"]["singapore_day"]
    assert phase["target_train"] and set(phase["target_train"]) <= set(b2s["target_train"])    # cut from train
    assert set(phase["target_val"]) <= set(b2s["target_val"])
    named = json.loads((smoke_world.splits / "splits.json").read_text())
    assert all(k.startswith("dualcross_") for k in named)            # no clash with the devkit's names
    from nuscenes.utils.splits import create_splits_scenes
    assert not set(named) & set(create_splits_scenes(verbose=False))


def test_manifest_with_paper_source_uses_whole_domain():
    scenes, official = _real_like()
    m = build_manifest(scenes, SHIFTS["day2night"], hold_out_source_val=False, lists=official, real=True)
    assert len(m.source_train) == 751 and m.source_val == [] and (len(m.target_train), len(m.target_val)) == (74, 25)
    assert validate_manifest(m) == []
    # a dataset source keeps its train part, as the paper does (700 nuScenes, 132 Lyft scenes)
    m = build_manifest(scenes, SHIFTS["lyft2nuscenes"], hold_out_source_val=False, lists=official, real=True)
    assert (len(m.source_train), len(m.source_val)) == (132, 48)
    m = build_manifest(scenes, SHIFTS["nuscenes2lyft"], hold_out_source_val=False, lists=official, real=True)
    assert (len(m.source_train), len(m.source_val)) == (700, 150)


def _leaky_scenes():
    """Singapore scenes whose day subset, split on its own by the block rule, puts target-val
    scenes of Singapore into the phase's train part (what the phase split did before)."""
    scenes = []
    for i in range(16):
        night = i in (0, 1)
        scenes.append(SceneInfo(f"scene-{i:04d}", "Night" if night else "Day", "singapore-onenorth", "nuscenes"))
    return scenes


def test_a_phase_split_on_its_own_would_leak_and_the_manifest_check_refuses_it():
    scenes = _leaky_scenes()
    tgt_train, tgt_val = block_split(members(scenes, "singapore"), "singapore", real=False)
    own_train, _ = block_split(members(scenes, "singapore_day"), "singapore_day", real=False)
    assert set(own_train) & set(tgt_val)                               # the old way trains on target val
    leaky = Manifest("boston2singapore", "boston", "singapore", ["b1"], ["b2"], tgt_train, tgt_val,
                     {"singapore_day": {"target_train": own_train, "target_val": []}})
    problems = validate_manifest(leaky)
    assert problems and "phase singapore_day target_train" in problems[0] and "boston2singapore" in problems[0]
    # the manifest builder cuts the phase from the target's parts instead
    clean = build_manifest(scenes + [SceneInfo("b1", "Day", "boston-seaport", "nuscenes")],
                           SHIFTS["boston2singapore"], True, None, real=False)
    assert validate_manifest(clean) == []
    assert set(clean.phases["singapore_day"]["target_train"]) <= set(clean.target_train)


def test_the_manifest_check_names_scenes_in_two_parts():
    m = Manifest("day2night", "day", "night", ["a", "b"], ["c"], ["d"], ["b", "e"])
    problems = validate_manifest(m)
    assert problems == ["day2night: 1 scene(s) in both source_train and target_val: b"]


def test_a_scene_in_no_list_of_the_split_is_refused_by_name():
    scenes = [SceneInfo("scene-0001", "Day", "boston-seaport", "nuscenes"),
              SceneInfo("scene-0002", "Day", "boston-seaport", "nuscenes")]
    with pytest.raises(ValueError, match="scene-0002"):
        split_domain(scenes, "boston", {"train": ["scene-0001"], "val": []}, real=False)


def test_the_split_stage_refuses_a_leaking_manifest(smoke_world, tmp_path, monkeypatch):
    """A world whose split lists put one scene in both train and val: the stage stops naming it."""
    import shutil

    from stages import split
    world = tmp_path / "world"
    shutil.copytree(smoke_world.world, world)
    path = world / "nuscenes" / "world_split.json"
    lists = json.loads(path.read_text())
    lists["val"].append(lists["train"][0])
    path.write_text(json.dumps(lists))
    with pytest.raises(SystemExit, match=lists["train"][0]):
        split.main(["--params", str(smoke_world.params), "--world", str(world), "--out", str(tmp_path / "s")])


def test_training_on_the_held_out_region_of_a_map_the_shift_validates_on_is_refused():
    from dualcross.data.splits import region_problems
    lists = {"train": ["a", "b", "c"], "val": ["v1", "v2", "w1"]}
    where = {"a": "onenorth", "b": "onenorth", "c": "boston", "v1": "onenorth", "v2": "onenorth", "w1": "boston"}
    clean = {"shift": "day2night", "source_train": ["a"], "source_val": [], "target_train": ["b"],
             "target_val": ["v1"], "phases": {}}
    assert region_problems(clean, lists, where) == []
    # a val-region drive on a map where target_val drives, trained on: refused by name
    leak = {**clean, "source_train": ["a", "v2"]}
    assert region_problems(leak, lists, where) == [
        "day2night: source_train has 1 scene(s) the world drove in its val region of onenorth, where "
        "validation drives of this shift are: v2"]
    # the same on a map no val part drives is no leak (Boston day scenes of day→night)
    assert region_problems({**clean, "source_train": ["a", "w1"]}, lists, where) == []
    # and a val scene driven in a training region of a map the shift trains on
    swapped = {**clean, "target_val": ["v1", "a"], "source_train": ["b"], "target_train": ["c"]}
    assert any("target_val has 1 scene(s) the world drove in its train region of onenorth" in p
               for p in region_problems(swapped, lists, where))


def test_the_split_stage_refuses_holding_no_source_val_out_on_the_synthetic_world(smoke_world, tmp_path):
    """split.hold_out_source_val: false (the paper's setting for real data) would train day→night's
    source on the day val drives of the Singapore maps that the night val drives share."""
    from pathlib import Path

    import yaml

    from stages import split
    raw = yaml.safe_load(Path(smoke_world.params).read_text())
    raw["split"]["hold_out_source_val"] = False
    params = tmp_path / "params.yaml"
    params.write_text(yaml.safe_dump(raw, sort_keys=False))
    with pytest.raises(SystemExit, match=r"(?s)day2night: source_train has \d+ scene\(s\) the world drove in its "
                                         r"val region of singapore-onenorth.*split\.hold_out_source_val: false"):
        split.main(["--params", str(params), "--world", str(smoke_world.world), "--out", str(tmp_path / "s")])


def _planned_manifests(params):
    """The manifests the split stage builds from the world that ``params`` plan, without rendering
    it: the world's scene plan (names, maps, domains, train or val region) through build_manifest."""
    from dualcross.world.generate import plan_jobs
    jobs = plan_jobs(params.world)
    scenes = [SceneInfo(j.name, ", ".join(["Night"] * j.night_domain + ["Rain"] * j.rain_domain), j.location,
                        j.dataset) for j in jobs]
    lists = {"train": [j.name for j in jobs if j.split == "train"], "val": [j.name for j in jobs if j.split == "val"]}
    return {name: build_manifest(scenes, SHIFTS[name], params.split.hold_out_source_val, lists)
            for name in params.shifts}


def test_the_planned_manifests_are_the_split_stages(smoke_world):
    from dualcross.config import load
    from dataclasses import asdict
    for name, planned in _planned_manifests(load(smoke_world.params)).items():
        assert asdict(planned) == json.loads((smoke_world.splits / f"{name}.json").read_text()), name


def test_every_shift_of_the_default_profile_validates_on_at_least_200_samples_a_side():
    from pathlib import Path

    from dualcross.config import load
    params = load(Path(__file__).resolve().parents[1] / "params.yaml")
    assert params.profile == "default"
    per_scene = params.world.samples_per_scene
    counts = {name: (per_scene * len(m.target_val), per_scene * len(m.source_val))
              for name, m in _planned_manifests(params).items()}
    assert set(counts) == {"day2night", "dry2rain", "boston2singapore", "nuscenes2lyft"}
    small = {name: c for name, c in counts.items() if min(c) < 200}
    assert not small, f"(target-val, source-val) samples under 200: {small}"
    assert counts["day2night"] == (200, 328) and counts["boston2singapore"] == (312, 216)   # the README's
