import json

import pytest

from dualcross.data.splits import (EXPECTED_REAL, SHIFTS, SceneInfo, block_split, build_manifest,
                                   check_real_counts, domains_of, members)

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
    """Scenes with nuScenes trainval's domain sizes (names made up)."""
    scenes, i = [], 0
    def add(n, desc, loc, ds="nuscenes"):
        nonlocal i
        for _ in range(n):
            scenes.append(SceneInfo(f"scene-{i:04d}", desc, loc, ds))
            i += 1
    # 99 night (all Singapore), 165 rain, 16 of them both; Boston 467, Singapore 383
    add(16, "Night, rain", "singapore-onenorth")
    add(83, "Night", "singapore-queenstown")
    add(149 - 60, "Rain", "singapore-hollandvillage")
    add(60, "Rain", "boston-seaport")
    add(467 - 60, "Day", "boston-seaport")
    add(383 - 16 - 83 - 89, "Day", "singapore-onenorth")
    for k in range(180):
        scenes.append(SceneInfo(f"host-{k:03d}", "", "Palo Alto", "lyft"))
    official = {"train": [s.name for s in scenes if s.dataset == "nuscenes"][:700],
                "val": [s.name for s in scenes if s.dataset == "nuscenes"][700:]}
    return scenes, official


def test_real_count_check_passes_and_fails():
    scenes, official = _real_like()
    assert check_real_counts(scenes, official) == []
    broken = scenes[1:]                       # one night+rain scene missing
    problems = check_real_counts(broken, official)
    assert any(p.startswith("night:") for p in problems) and any(p.startswith("rain:") for p in problems)


def test_manifests_of_the_synthetic_world(smoke_world):
    for name in SHIFTS:
        m = json.loads((smoke_world.splits / f"{name}.json").read_text())
        assert m["source_train"] and m["target_train"] and m["target_val"]
        assert not set(m["target_train"]) & set(m["target_val"])
        assert not set(m["source_train"]) & set(m["target_train"] + m["target_val"]) or name == "lyft2nuscenes"
        assert not set(m["source_train"]) & set(m["source_val"])       # held out in the default params
    b2s = json.loads((smoke_world.splits / "boston2singapore.json").read_text())
    phase = b2s["phases"]["singapore_day"]
    assert set(phase["target_train"]) <= set(b2s["target_train"] + b2s["target_val"])
    named = json.loads((smoke_world.splits / "splits.json").read_text())
    assert all(k.startswith("dualcross_") for k in named)            # no clash with the devkit's names
    from nuscenes.utils.splits import create_splits_scenes
    assert not set(named) & set(create_splits_scenes(verbose=False))


def test_manifest_with_paper_source_uses_whole_domain():
    scenes, official = _real_like()
    m = build_manifest(scenes, SHIFTS["day2night"], hold_out_source_val=False, official=official, real=True)
    assert len(m.source_train) == 751 and (len(m.target_train), len(m.target_val)) == (74, 25)
