"""The domain-shift dial (table severity_dial): severity worlds of the target domain's scenes, the
students that read their target images from such a world's cache, the evaluations on it, the run
lists, and the report's table and figure."""
from __future__ import annotations

import json
import os

import pytest

from dualcross.config import load


@pytest.fixture(scope="module")
def dial(smoke_world, tmp_path_factory):
    """The smoke world's night scenes at illumination severity 0 and their cache."""
    from stages import depth_gt, world
    tmp = tmp_path_factory.mktemp("dial")
    w, c = tmp / "world-night0", tmp / "cache-night0"
    assert world.main(["--params", str(smoke_world.params), "--out", str(w), "--only", "night", "--severity", "0"]) == 0
    assert depth_gt.main(["--params", str(smoke_world.params), "--world", str(w), "--splits", str(smoke_world.splits),
                          "--datasets", "nuscenes", "--out", str(c)]) == 0
    return smoke_world, w, c, tmp


def _tables(root):
    return {t: json.loads((root / "nuscenes" / "v1.0-synthetic" / f"{t}.json").read_text())
            for t in ("scene", "sample", "sample_data")}


def test_a_severity_world_holds_the_target_scenes_with_the_same_tokens(dial):
    """The night world has exactly the main world's night scenes, with the same scene and sample
    tokens and descriptions (still 'Night': domain membership does not follow the strength), and
    at severity 0 its camera images differ from the main world's night images."""
    smoke, w, _, _ = dial
    main, night = _tables(smoke.world), _tables(w)
    night_main = {s["name"]: s for s in main["scene"] if "night" in s["description"].lower()}
    assert {s["name"] for s in night["scene"]} == set(night_main)
    for s in night["scene"]:
        assert s["token"] == night_main[s["name"]]["token"] and s["description"] == night_main[s["name"]]["description"]
    assert {x["token"] for x in night["sample"]} <= {x["token"] for x in main["sample"]}
    cam = next(d for d in night["sample_data"] if d["filename"].startswith("samples/CAM_FRONT/"))
    assert (w / "nuscenes" / cam["filename"]).read_bytes() != (smoke.world / "nuscenes" / cam["filename"]).read_bytes()


def test_severity_worlds_need_only_and_severity_together(smoke_world, tmp_path):
    from stages import world
    with pytest.raises(SystemExit, match="--only and --severity go together"):
        world.main(["--params", str(smoke_world.params), "--out", str(tmp_path / "w"), "--only", "night"])


def test_a_student_reads_its_target_from_the_severity_cache(dial):
    """A DA student with a target cache trains on the target scenes of that cache, and its
    fingerprint differs from the main run's; a source-only student is unchanged by it."""
    from dualcross.train.run import prepare
    smoke, _, cache, tmp = dial
    params = load(smoke.params)
    main, _ = prepare(params, "vanilla_da", "day2night", smoke.splits, smoke.cache, tmp / "a", seed=0)
    dial_setup, _ = prepare(params, "vanilla_da", "day2night", smoke.splits, smoke.cache, tmp / "b", seed=0,
                            target_cache=cache)
    assert dial_setup.fingerprint != main.fingerprint
    assert str(dial_setup.phases[-1].target.cache.folder).startswith(str(cache))
    assert str(dial_setup.source.cache.folder).startswith(str(smoke.cache))
    same, _ = prepare(params, "vanilla_da", "day2night", smoke.splits, smoke.cache, tmp / "c", seed=0,
                      target_cache=smoke.cache)
    assert same.fingerprint == main.fingerprint


def test_evaluation_on_the_severity_cache(dial):
    """A camera student evaluated on day2night's target val from the severity-0 cache sees other
    target images (another depth CEE) than on the main cache, and the same source val."""
    from dualcross.evaluate import evaluate_run
    smoke, _, cache, tmp = dial
    params = load(smoke.params)
    os.environ["DUALCROSS_TRACKING"] = "off"
    try:
        from dualcross.train.run import execute
        run = tmp / "lss-d2n"
        execute(params, "lss", "day2night", smoke.splits, smoke.cache, run, None, stage="student", seed=0)
        a = evaluate_run(run, smoke.splits, smoke.cache, tmp / "ea", params)
        b = evaluate_run(run, smoke.splits, smoke.cache, tmp / "eb", params, target_cache=cache)
    finally:
        os.environ.pop("DUALCROSS_TRACKING")
    assert a["source_val"] == b["source_val"]
    assert a["target_val"]["depth_cee"] != b["target_val"]["depth_cee"]


def test_dial_runs():
    """Per shift and severity one world and cache; DA students per severity with their teacher of
    the seed; LSS evaluated from its main run; the main runs of the dial's methods included."""
    from dualcross.tables import runs
    r = runs(["severity_dial"], ["day2night"], ["lss"], [0, 1])
    assert set(r["world_severity"]) == {f"{f}{v:g}" for f in ("night", "rain") for v in (0, 0.25, 0.5, 0.75)}
    assert r["world_severity"]["night0.25"] == {"only": "night", "severity": 0.25, "out": "data/world-night0.25"}
    assert r["cache_severity"]["rain0"] == {"world": "data/world-rain0", "out": "data/cache-rain0"}
    s = r["student"]["day2night-dualcross-1-night0.5"]
    assert s["target_cache"] == "data/cache-night0.5" and s["teacher"] == "data/teacher/day2night-lidar_teacher-1"
    assert "day2night-lss-0-night0.5" not in r["student"]
    e = r["evaluate"]["day2night-lss-0-night0.5"]
    assert e["model"] == "data/student/day2night-lss-0" and e["severity"] == 0.5
    assert r["evaluate"]["dry2rain-vanilla_da-0-rain0"]["model"] == "data/student/dry2rain-vanilla_da-0-rain0"
    assert {"day2night-lss-0", "dry2rain-dualcross-1"} <= set(r["student"])
    main = r["student"]["day2night-lss-0"]
    assert main["target_cache"] == "data/cache" and main["target_dep"] == "data/splits/day2night.json"


def test_dial_section_and_figure(tmp_path):
    from dualcross.report.figures import dial_figure
    from dualcross.report.results import aggregate, build_tables
    rs = []
    for seed in (0, 1, 2):
        for name, v in (("lss", 10.0), ("lss@night0", 30.0), ("dualcross", 15.0), ("dualcross@night0", 32.0)):
            rs.append({"table": None, "shift": "day2night", "method": name, "class": "vehicle", "split": "target_val",
                       "metric": "iou", "value": v + seed, "seed": seed, "profile": "smoke", "dataset": "synthetic"})
    rs += aggregate(rs)
    context = {"shifts": ["day2night"], "methods": ["lss", "dualcross"], "seeds": [0, 1, 2],
               "dial": {"shifts": ["day2night", "dry2rain"], "methods": ["lss", "vanilla_da", "dualcross"],
                        "severities": [0.0, 0.25, 0.5, 0.75], "main": {"day2night": 1.0, "dry2rain": 1.0}}}
    doc = build_tables(rs, context)
    section = next(s for s in doc.sections if s.id == "table-severity_dial")
    row = next(r for r in section.blocks[1].rows if r[1].text == "LSS" and r[2].text == "vehicle"
               and r[0].text == "Day → Night")
    assert section.blocks[1].header[3] == "severity 0: this pipeline"
    assert row[3].text == "31.0 ± 2.5" and row[7].text == "11.0 ± 2.5"
    # paired by seed: what night costs LSS (10 - 30), and DualCross's cost (15 - 32) minus LSS's
    assert section.blocks[1].header[8:] == ("main world − severity 0: this pipeline",
                                            "that change − LSS's: this pipeline")
    assert row[8].text == "-20.0 ± 0.0, n = 3" and row[9].kind == "blank"
    dc = next(r for r in section.blocks[1].rows if r[1].text == "DualCross" and r[2].text == "vehicle"
              and r[0].text == "Day → Night")
    assert dc[8].text == "-17.0 ± 0.0, n = 3" and dc[9].text == "+3.0 ± 0.0, n = 3"
    va = next(r for r in section.blocks[1].rows if r[1].text == "Vanilla DA" and r[2].text == "vehicle"
              and r[0].text == "Day → Night")
    assert va[8].kind == "blank" and va[9].kind == "blank"        # no runs: no change
    assert row[4].kind == "not_run" and ("pipelines/evaluate/day2night-2/dvc.yaml:evaluate@day2night-lss-2-night0.25"
                                         in row[4].text)
    shown = dial_figure(rs, context, tmp_path)
    assert shown.path is not None and shown.path.is_file()


def test_dial_pictures_stack_one_sample_through_the_severities(tmp_path):
    """The report's dial strip: per dial shift and method (LSS, DualCross) the same sample's
    evaluation picture at each severity that has one, top to bottom, the legend only once; a
    severity without pictures is named in the caption, and fewer than two rows give no strip."""
    import numpy as np
    from PIL import Image
    from dualcross.report.figures import LEGEND_LINE_RGB, dial_strip, legend_top, pick_dial_pictures
    from dualcross.viz import prediction_sheet, save_rgb
    rng = np.random.default_rng(0)
    classes = ["vehicle", "road", "lane"]

    def picture(run, name, shade):
        cams = [np.full((90, 160, 3), shade, np.uint8) for _ in range(6)]
        pred, gt = (rng.random((3, 40, 40)) > 0.5 for _ in range(2))
        sheet = prediction_sheet(cams, [f"CAM_{i}" for i in range(6)], pred, gt, classes, f"{run} {name}",
                                 dataset="nuscenes")
        save_rgb(tmp_path / "eval" / run / "pictures" / f"{name}.png", sheet)
        return sheet

    sheet = picture("day2night-lss-0", "0000_aa", 40)
    for sev, shade in ((0, 200), (0.5, 120)):
        picture(f"day2night-lss-0-night{sev:g}", "0000_aa", shade)
        picture(f"day2night-lss-0-night{sev:g}", "0066_bb", shade)     # later samples are not shown
    picture("day2night-dualcross-0", "0000_aa", 40)                    # one row only: no strip

    top = legend_top(sheet)                # viz's legend footer starts at its grey line
    assert top < sheet.shape[0] and tuple(sheet[top, 0]) == LEGEND_LINE_RGB
    assert np.all(sheet[top] == LEGEND_LINE_RGB) and not np.all(sheet[top - 1] == LEGEND_LINE_RGB)

    context = {"dial": {"shifts": ["day2night"], "methods": ["lss", "vanilla_da", "dualcross"],
                        "severities": [0.0, 0.25, 0.5, 0.75], "main": {"day2night": 1.0}}}
    shown = pick_dial_pictures(context, tmp_path / "eval", tmp_path / "figures", 0)["severity_dial"]
    assert [s.path is not None for s in shown] == [True, False]
    lss, dc = shown
    assert lss.path.name == "picture-dial-day2night-lss-0.jpg"
    assert "(0, 0.5, 1, top to bottom)" in lss.caption and "Not evaluated yet: severity 0.25, 0.75." in lss.caption
    assert "evaluate@day2night-dualcross-0-night0.25" in dc.caption
    strip = np.asarray(Image.open(lss.path).convert("RGB")).astype(int)
    from dualcross.report.figures import DIAL_BAND
    assert strip.shape == (3 * DIAL_BAND + 2 * top + sheet.shape[0], sheet.shape[1], 3)
    # the rows in order of severity: the first camera's shade 200 (severity 0), 120, 40 (the main world)
    y_cam = int(np.all(sheet[:, 150] == 40, axis=1).nonzero()[0][0])
    shades = [int(strip[r * (DIAL_BAND + top) + DIAL_BAND + y_cam + 10, 150, 0]) for r in range(3)]
    assert [abs(a - b) < 8 for a, b in zip(shades, (200, 120, 40))] == [True] * 3, shades
    # same inputs, same bytes
    again = dial_strip([("a", tmp_path / "eval" / "day2night-lss-0" / "pictures" / "0000_aa.png")] * 2,
                       tmp_path / "x.jpg").read_bytes()
    assert again == dial_strip([("a", tmp_path / "eval" / "day2night-lss-0" / "pictures" / "0000_aa.png")] * 2,
                               tmp_path / "y.jpg").read_bytes()
