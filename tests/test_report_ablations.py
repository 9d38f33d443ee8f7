"""The ablation tables rendered from the main runs (component ablation, naive LiDAR supervision)
with seed-paired differences, and the claims C2 and C8, on hand-made records."""
from __future__ import annotations

import pytest

from dualcross.report.claims import FAILS, HOLDS, NOT_RUN, evaluate_claims
from dualcross.report.results import Lookup, aggregate, build_tables, render_markdown

SEEDS = [0, 1, 2]


def records(values: dict[tuple[str, str], list[float]]) -> list[dict]:
    """Per-seed vehicle target-val records (IoU %) of {(shift, method): [seed 0, 1, 2]}, plus aggregates."""
    out = []
    for (shift, method), per_seed in values.items():
        for seed, v in zip(SEEDS, per_seed):
            out.append({"table": None, "shift": shift, "method": method, "class": "vehicle", "split": "target_val",
                        "metric": "iou", "value": v, "seed": seed, "profile": "default", "dataset": "synthetic"})
    return out + aggregate(out)


def context(methods) -> dict:
    return {"shifts": ["day2night", "dry2rain", "boston2singapore", "nuscenes2lyft"], "methods": list(methods),
            "seeds": SEEDS}


def section(doc, title_start: str):
    return next(s for s in doc.sections if s.title.startswith(title_start))


def test_component_ablation_rows_are_the_main_runs_with_seed_paired_differences():
    rs = records({("day2night", "lss"): [10.0, 11.0, 12.0], ("day2night", "wide_aug"): [12.0, 14.0, 13.0],
                  ("day2night", "vanilla_da"): [12.5, 14.5, 13.5]})
    doc = build_tables(rs, context(["lss", "lss_dp", "wide_aug", "vanilla_da", "depth_supv_da", "dualcross"]))
    table = section(doc, "Component ablation").blocks[1]
    assert table.header[1:5] == ("Vehicle: this pipeline", "Vehicle: paper", "Vehicle − Baseline: this pipeline",
                                 "Vehicle − Baseline: paper")
    rows = {r[0].text: r for r in table.rows}
    assert rows["Baseline = `lss`"][1].text == "11.0 ± 2.5" and rows["Baseline = `lss`"][3].text == "—"
    # wide_aug - lss per seed: +2, +3, +1 -> mean +2.0, sd 1, t(2) 4.303 / sqrt 3 = 2.48
    assert rows["Baseline + WA = `wide_aug`"][3].text == "+2.0 ± 2.5, n = 3"
    assert rows["Baseline + WA + AD = `vanilla_da`"][3].text == "+2.5 ± 2.5, n = 3"
    assert rows["Baseline + LS = `lss_dp`"][1].kind == "not_run" and "evaluate@day2night-lss_dp-0" in rows[
        "Baseline + LS = `lss_dp`"][1].text
    assert rows["Baseline + WA = `wide_aug`"][4].text == "3.6"          # the paper's printed difference
    assert "Component ablation" in render_markdown(doc)


def test_naive_lidar_supervision_has_a_column_pair_per_shift():
    rs = records({(s, m): [10.0, 11.0, 12.0] if m == "lss" else [10.5, 11.0, 11.5]
                  for s in ("boston2singapore", "dry2rain", "nuscenes2lyft") for m in ("lss", "lss_dp")})
    doc = build_tables(rs, context(["lss", "lss_dp", "dualcross"]))
    table = section(doc, "Naive LiDAR supervision").blocks[1]
    assert len(table.header) == 1 + 6 * 2
    row = next(r for r in table.rows if "`lss_dp`" in r[0].text)
    assert [row[i].text for i in (3, 7, 11)] == ["+0.0 ± 1.2, n = 3"] * 3


def test_a_difference_in_the_tables_reads_as_in_the_claims():
    # measured dry2rain vehicle IoUs of lss and lss_dp (seeds 0-2): the paired half-width is
    # 1.6502, which printed from the unrounded value (1.7) and from the claims' stored 1.65 (1.6) apart
    from dualcross.report.claims import _fmt
    rs = records({("dry2rain", "lss"): [11.62, 11.96, 11.79], ("dry2rain", "lss_dp"): [12.35, 11.52, 11.39]})
    ctx = context(["lss", "lss_dp", "dualcross"])
    table = section(build_tables(rs, ctx), "Naive LiDAR supervision").blocks[1]
    row = next(r for r in table.rows if "`lss_dp`" in r[0].text)
    c2 = next(c for c in evaluate_claims(Lookup(rs), ctx) if c["id"] == "C2")
    comp = next(c for c in c2["comparisons"] if c["shift"] == "dry2rain")
    assert row[7].text == f"{_fmt(comp)}, n = 3" == "-0.0 ± 1.6, n = 3"


def test_claim_c2_is_inconclusive_without_a_clear_difference_and_holds_only_when_l_dp_is_clearly_worse():
    # C2 claims no gain: an interval that contains 0 is no evidence either way (inconclusive, as
    # every other comparison), one wholly below 0 supports it, one wholly above 0 refutes it.
    from dualcross.report.claims import UNSURE
    methods = ["lss", "lss_dp"]
    shifts = ("day2night", "boston2singapore", "dry2rain", "nuscenes2lyft")
    same = {(s, m): [10.0, 11.0, 12.0] if m == "lss" else [10.4, 10.9, 12.1] for s in shifts for m in methods}
    c2 = next(c for c in evaluate_claims(Lookup(records(same)), context(methods)) if c["id"] == "C2")
    assert c2["verdict"] == UNSURE and all(c["verdict"] == UNSURE for c in c2["comparisons"])
    worse = {(s, m): [10.0, 11.0, 12.0] if m == "lss" else [8.0, 9.1, 9.9] for s in shifts for m in methods}
    c2 = next(c for c in evaluate_claims(Lookup(records(worse)), context(methods)) if c["id"] == "C2")
    assert c2["verdict"] == HOLDS and all(c["verdict"] == HOLDS for c in c2["comparisons"])
    gain = dict(worse)
    gain[("dry2rain", "lss_dp")] = [13.0, 14.1, 14.9]                  # +3 on every seed
    c2 = next(c for c in evaluate_claims(Lookup(records(gain)), context(methods)) if c["id"] == "C2")
    assert c2["verdict"] == FAILS
    assert [c["verdict"] for c in c2["comparisons"]] == [HOLDS, HOLDS, FAILS, HOLDS]
    c2 = next(c for c in evaluate_claims(Lookup(records({})), context(methods)) if c["id"] == "C2")
    assert c2["verdict"] == NOT_RUN


def test_a_comparison_over_fewer_seeds_than_params_list_says_so_and_c9_notes_what_it_left_out():
    from dualcross.report.claims import render_claims
    methods = ["vanilla_da", "bn_adapt"]
    values = {("day2night", "vanilla_da"): [12.0, 13.0, 14.5], ("day2night", "bn_adapt"): [10.0, 11.5, 12.0]}
    rs = records(values)
    rs = [r for r in rs if not (r["method"] == "bn_adapt" and r.get("seed") == 2)]   # seed 2 of one side missing
    claims = evaluate_claims(Lookup(rs), context(methods))
    c9 = next(c for c in claims if c["id"] == "C9")
    first = next(c for c in c9["comparisons"] if c["shift"] == "day2night" and c["class"] == "vehicle")
    assert first["n"] == 2 and first["seeds_not_run"] == [2]
    text = render_claims(claims, context(methods))
    assert "day2night vehicle: vanilla_da − bn_adapt | +1.8 ± 3.2 (n = 2: seed 2 not run)" in text
    assert "left out of the verdict" in (c9["note"] or "")
    complete = evaluate_claims(Lookup(records(values)), context(methods))
    assert all("seeds_not_run" not in c for c in next(c for c in complete if c["id"] == "C9")["comparisons"])


def test_claim_c8_compares_progressive_with_vanilla_da_on_the_mixed_shift():
    rs = records({("boston2singapore", "vanilla_da"): [10.0, 11.0, 12.0],
                  ("boston2singapore", "progressive_da"): [12.0, 13.2, 13.9]})
    c8 = next(c for c in evaluate_claims(Lookup(rs), context(["vanilla_da", "progressive_da"])) if c["id"] == "C8")
    vehicle = next(c for c in c8["comparisons"] if c["class"] == "vehicle")
    assert vehicle["verdict"] == HOLDS and vehicle["mean"] == pytest.approx(2.0333, abs=1e-3)
    assert "Table 5" in c8["paper_table"]


def test_variant_tables_and_their_claims():
    rs = records({("day2night", "dualcross"): [15.0, 16.0, 17.0], ("day2night", "dualcross_dp_majority"): [13.0, 14.2, 14.9],
                  ("day2night", "dualcross_soft_label"): [15.1, 15.8, 17.2]})
    ctx = {**context(["dualcross"]), "configured": [("day2night", "dualcross"), ("day2night", "dualcross_dp_majority"),
                                                    ("day2night", "dualcross_dp_random"),
                                                    ("day2night", "dualcross_soft_label")],
           "tables": ["main", "depth_supervision", "teacher_supervision"]}
    doc = build_tables(rs, ctx)
    depth = {r[0].text: r for r in section(doc, "Depth ground-truth signal").blocks[1].rows}
    assert depth["Majority Voting"][1].text == "14.0 ± 2.4" and depth["Point Number Distribution"][1].text == "16.0 ± 2.5"
    assert depth["Random Selection"][1].kind == "not_run"                    # chosen, not run yet
    teacher = {r[0].text: r for r in section(doc, "LiDAR-teacher supervision").blocks[1].rows}
    assert teacher["Soft-label Supervision"][1].text.startswith("16.0 ±")
    lookup = Lookup(rs)
    claims = {c["id"]: c for c in evaluate_claims(lookup, ctx)}
    vehicle = [c for c in claims["C5"]["comparisons"] if c["class"] == "vehicle" and c["b"] == "dualcross_dp_majority"]
    assert vehicle[0]["verdict"] == HOLDS
    c6 = [c for c in claims["C6"]["comparisons"] if c["class"] == "vehicle"][0]
    assert c6["verdict"] not in (HOLDS, NOT_RUN)                              # within noise: inconclusive
    unchosen = build_tables(rs, {**context(["dualcross"]), "tables": ["main"]})
    row = {r[0].text: r for r in section(unchosen, "Depth ground-truth signal").blocks[1].rows}["Random Selection"]
    assert row[1].text == "not chosen: table `depth_supervision`"


def test_the_domain_gaps_table_differences_are_to_the_first_row_of_each_block():
    rs = records({("day2night", "vanilla_da"): [11.0, 12.0, 13.0], ("day2night", "dualcross_no_dp"): [13.0, 15.0, 14.0],
                  ("day2night", "dualcross_no_da"): [7.0, 8.0, 9.0], ("day2night", "dualcross_d1"): [9.0, 10.0, 11.0],
                  ("day2night", "dualcross"): [15.0, 16.0, 17.0]})
    ctx = {**context(["vanilla_da", "dualcross"]), "configured": [
        ("day2night", m) for m in ("vanilla_da", "dualcross_no_dp", "dualcross_no_da", "dualcross_d1", "dualcross")]}
    rows = section(build_tables(rs, ctx), "Designs on Day").blocks[1].rows
    by = {r[0].text.split(" = ")[0]: r for r in rows}
    assert by["LiDAR Teacher Feature Supervision"][3].text == "+2.0 ± 2.5, n = 3"       # - vanilla_da
    assert by["LiDAR Teacher Feature + Depth Supervision"][3].text.startswith("+4.0")
    assert by["Feature Alignment at Final layer"][3].text.startswith("+2.0")           # - dualcross_no_da
    assert by["Feature Alignment at Mid + Final layer"][3].text.startswith("+8.0")
    assert by["Without Domain Alignment"][3].text == "—" and by["Image-only Baseline"][3].text == "—"


def test_the_density_section_figure_and_claim_c7(tmp_path):
    from dualcross.report.figures import density_figure
    values = {("day2night", "dualcross@sweeps1"): [10.0, 11.0, 12.0], ("day2night", "dualcross"): [13.0, 14.0, 15.0],
              ("day2night", "dualcross@sweeps5"): [15.0, 16.5, 17.2]}
    rs = records(values)
    ctx = {**context(["dualcross"]), "density": {"shift": "day2night", "methods": ["dualcross", "depth_supv_da"],
                                                 "sweeps": [1, 2, 3, 4, 5], "default": 3}}
    rows = section(build_tables(rs, ctx), "LiDAR density").blocks[1].rows
    vehicle = [r for r in rows if r[0].text == "DualCross" and r[1].text == "vehicle"][0]
    assert vehicle[2].text == "11.0 ± 2.5" and vehicle[4].text == "14.0 ± 2.5" and vehicle[3].kind == "not_run"
    assert vehicle[3].text.startswith("not run yet: `dvc repro pipelines/evaluate/day2night-0/dvc.yaml:"
                                      "evaluate@day2night-dualcross-0-sweeps2 ")
    assert "pipelines/evaluate/day2night-1/dvc.yaml:evaluate@day2night-dualcross-1-sweeps2" in vehicle[3].text
    shown = density_figure(rs, ctx, tmp_path)
    assert shown.path == tmp_path / "lidar-density.png" and shown.path.stat().st_size > 10_000
    c7 = {c["id"]: c for c in evaluate_claims(Lookup(rs), ctx)}["C7"]
    v = [c for c in c7["comparisons"] if c["class"] == "vehicle"][0]
    assert v["a"] == "dualcross@sweeps5" and v["b"] == "dualcross@sweeps1" and v["verdict"] == HOLDS
    unchosen = section(build_tables(rs, context(["dualcross"])), "LiDAR density").blocks[0]
    assert unchosen.startswith("Not chosen") and "tables=[main,lidar_density]" in unchosen


def test_claim_c4_tests_both_halves_with_table_7s_rows_and_the_main_tables_proxy():
    # Table 7 rows: on day→night depth supervision adds +3 and mid-layer alignment +5 on every seed,
    # on dry→rain both add about nothing; the main tables' depth_supv_da/vanilla_da are not run
    values = {("day2night", "dualcross"): [15.0, 16.0, 17.0], ("day2night", "dualcross_no_dp"): [12.0, 13.0, 14.0],
              ("day2night", "dualcross_d1"): [10.0, 11.0, 12.0],
              ("dry2rain", "dualcross"): [20.0, 21.0, 22.0], ("dry2rain", "dualcross_no_dp"): [19.9, 21.1, 22.0],
              ("dry2rain", "dualcross_d1"): [20.2, 20.9, 21.8]}
    c4 = {c["id"]: c for c in evaluate_claims(Lookup(records(values)), context(["dualcross"]))}["C4"]
    parts = {c["part"].split(" (")[0]: c for c in c4["comparisons"]}
    assert set(parts) == {"depth supervision", "mid-layer alignment", "depth supervision without the teacher"}
    depth, mid = parts["depth supervision"], parts["mid-layer alignment"]
    assert (depth["first"]["a"], depth["first"]["b"]) == ("dualcross", "dualcross_no_dp")
    assert (mid["first"]["a"], mid["first"]["b"], mid["second"]["shift"]) == ("dualcross", "dualcross_d1", "dry2rain")
    assert depth["mean"] == pytest.approx(3.0, abs=1e-3) and mid["mean"] == pytest.approx(5.0 - 0.0333, abs=1e-3)
    assert depth["verdict"] == HOLDS and mid["verdict"] == HOLDS
    assert parts["depth supervision without the teacher"]["verdict"] == NOT_RUN
    assert c4["verdict"] == HOLDS and "left out of the verdict" in c4["note"]
    # mid-layer alignment helping dry→rain more refutes the claim
    values[("dry2rain", "dualcross_d1")] = [10.0, 10.5, 11.5]
    c4 = {c["id"]: c for c in evaluate_claims(Lookup(records(values)), context(["dualcross"]))}["C4"]
    assert c4["verdict"] == FAILS
    assert {c["id"]: c for c in evaluate_claims(Lookup(records({})), context([]))}["C4"]["verdict"] == NOT_RUN


def test_the_mixed_domain_table_gives_each_rows_steps_per_target_phase():
    from dualcross.report.results import records_from_metrics

    def metrics(method, seed, phases, vehicle):
        return {"shift": "boston2singapore", "method": method, "seed": seed, "profile": "default",
                "dataset": "synthetic", "target_val": {"iou": {"vehicle": vehicle, "road": 0.5, "lane": 0.1}},
                "train_steps": sum(n for _, n in phases),
                "phases": [{"name": name, "steps": n} for name, n in phases]}
    per_seed = []
    for seed in SEEDS:
        per_seed += records_from_metrics(metrics("vanilla_da", seed, [("singapore", 300)], 0.10 + 0.01 * seed))
        per_seed += records_from_metrics(metrics("progressive_da", seed, [("singapore_day", 120), ("singapore", 180)],
                                                 0.12 + 0.01 * seed))
    steps = [r for r in per_seed if r["metric"] == "phase_steps" and r["method"] == "progressive_da" and r["seed"] == 0]
    assert [(r["class"], r["value"], r["split"]) for r in steps] == [("0:singapore_day", 120, "train"),
                                                                     ("1:singapore", 180, "train")]
    doc = build_tables(per_seed + aggregate(per_seed), {**context(["lss", "vanilla_da", "progressive_da", "dualcross"]),
                                                         "tables": ["mixed_domain"]})
    sec = section(doc, "Mixed domain gap")
    table = sec.blocks[1]
    assert table.header[-1] == "training steps: this pipeline" and "progressive row walks" in sec.blocks[0]
    rows = {r[0].text: r for r in table.rows}
    assert rows["Progressive DA"][-1].text == "120 on singapore_day, then 180 on singapore"
    assert rows["Vanilla DA"][-1].text == "300 on singapore" and rows["Vanilla DA"][1].text.startswith("11.0 ±")
    assert rows["DualCross"][-1].text == "—"                                # no run, no schedule
    # a metrics file written before the schedule was recorded gives no steps, and nothing breaks
    old = records_from_metrics({k: v for k, v in metrics("lss", 0, [], 0.1).items() if k not in ("phases", "train_steps")})
    assert all(r["metric"] != "phase_steps" for r in old)


def test_each_claim_says_how_many_of_its_comparisons_would_leave_0_by_chance():
    # C1 on vehicle only: dualcross against lss (+2 on every seed, holds), wide_aug (mixed, inconclusive)
    # and vanilla_da (−1 on every seed with a little spread, does not hold); the other baselines not run
    rs = records({("day2night", "dualcross"): [12.0, 13.0, 14.0], ("day2night", "lss"): [10.0, 11.0, 12.0],
                  ("day2night", "wide_aug"): [11.0, 14.0, 13.0], ("day2night", "vanilla_da"): [13.1, 13.9, 15.0]})
    ctx = context(["lss", "wide_aug", "vanilla_da", "dualcross"])
    claims = evaluate_claims(Lookup(rs), ctx)
    c1 = next(c for c in claims if c["id"] == "C1")
    assert c1["tests"] == 3 and c1["by_chance"] == 0.15
    assert c1["tested_verdicts"] == {HOLDS: 1, FAILS: 1, "inconclusive": 1}
    from dualcross.report.claims import render_claims
    text = render_claims(claims, ctx)
    assert ("Multiplicity: Of its 3 comparisons with an interval, 1 holds, 1 does not hold and 1 is inconclusive. "
            "If no method differed, each would leave 0 with probability 5%, so about 0.15 of them would come out holds or does not hold by chance alone.") in text
    c8 = next(c for c in claims if c["id"] == "C8")                   # not run: no line
    assert c8["tests"] == 0 and "Multiplicity" not in text.split("## C8")[1].split("## C9")[0]


def test_intervals_are_computed_from_unrounded_values_and_only_results_json_rounds_them():
    # Three seeds at 12.2549 %: rounding each to 0.01 first gave 12.25, which tables.md printed as
    # 12.2; the mean of the evaluations' own numbers prints as 12.3.
    from dualcross.report.results import collect, format_mean, stored
    import json
    from pathlib import Path
    import tempfile
    with tempfile.TemporaryDirectory() as folder:
        files = []
        for seed in SEEDS:
            f = Path(folder) / f"day2night-lss-{seed}.json"
            f.write_text(json.dumps({"shift": "day2night", "method": "lss", "seed": seed, "profile": "default",
                                     "dataset": "synthetic", "target_val": {"iou": {"vehicle": 0.122549}}}))
            files.append(f)
        per_seed = collect(files)
        assert [r["value"] for r in per_seed] == pytest.approx([12.2549] * 3, abs=1e-9)
        agg = aggregate(per_seed)[0]
        assert format_mean(agg) == "12.3 ± 0.0"
        assert format_mean(aggregate(stored(per_seed))[0]) == "12.2 ± 0.0"   # what rounding first gave
        assert [r["value"] for r in stored(per_seed)] == [12.25] * 3       # results.json keeps 2 digits
        assert stored([agg]) == [agg]                                     # aggregates as computed

        files[1].write_text(json.dumps({"shift": "day2night", "method": "lss", "seed": 1, "profile": "default",
                                        "dataset": "synthetic", "target_val": {"iou": {"vehicle": float("nan")}}}))
        with pytest.raises(ValueError, match=r"day2night-lss-1\.json: target_val\.iou\.vehicle is nan"):
            collect(files)


def test_the_iou_chart_draws_no_error_bar_for_a_single_seed(tmp_path, monkeypatch):
    from matplotlib.axes import Axes
    from dualcross.report.figures import iou_figure
    seen = []
    real = Axes.bar

    def bar(self, *args, yerr=None, **kwargs):
        seen.append(list(yerr))
        return real(self, *args, yerr=yerr, **kwargs)
    monkeypatch.setattr(Axes, "bar", bar)
    one = [{"table": None, "shift": "day2night", "method": "lss", "class": "vehicle", "split": "target_val",
            "metric": "iou", "value": 11.0, "seed": 0, "profile": "default", "dataset": "synthetic"}]
    three = records({("day2night", "lss"): [10.0, 11.0, 12.0]})
    iou_figure("day2night", one + aggregate(one), context(["lss"]), tmp_path)
    iou_figure("day2night", three, context(["lss"]), tmp_path)
    import math
    assert math.isnan(seen[0][0]) and seen[1][0] == pytest.approx(2.484, abs=1e-3)


def test_two_evaluations_of_one_method_and_seed_are_refused_naming_their_profiles():
    # a per-seed record of another profile would otherwise replace this one's in the lookup
    rs = records({("day2night", "lss"): [10.0, 11.0, 12.0]})
    other = {**rs[1], "value": 40.0, "profile": "smoke"}
    with pytest.raises(ValueError, match=r"day2night, method lss, vehicle iou on target_val, seed 1: "
                                         r"profile 'default'.*profile 'smoke'"):
        Lookup(rs + [other])
    Lookup(rs)                                      # one record per key and seed, aggregates included
