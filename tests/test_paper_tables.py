"""The transcription of the paper's tables (dualcross/report/paper_tables.yaml).

Structure checks run everywhere; the checks against the LaTeX source (every number is a literal of
its own table, every row matches one printed row with the same numbers, label, check marks, bold
and superscripts, no printed row is missing) need the paper's LaTeX source, named by the
environment variable DUALCROSS_PAPER_TEX, and are skipped without it.
"""
from __future__ import annotations

import os
import re
from collections import Counter
from pathlib import Path

import pytest
import yaml

REPO_ROOT = Path(__file__).resolve().parents[1]

from dualcross.report.paper import (
    DEFAULT_PATH, PaperTablesError, load_paper, load_paper_facts, load_paper_tables, paper_records,
    paper_value,
)

TEX_PATH = os.environ.get("DUALCROSS_PAPER_TEX", "")

# Tables whose rows carry no printed label (rows are identified by check marks only).
LABELS_NOT_PRINTED = {"ablation_modules"}

# Printed differences that do not match the printed numbers (paper errata, transcribed as printed).
KNOWN_DIFF_INCONSISTENCIES = {
    ("naive_lidar_supervision", "naive_lidar_supv", "nuscenes2lyft_diff"),   # 20.3 - 20.6 printed -0.2
    ("naive_lidar_supervision", "dualcross", "nuscenes2lyft_diff"),          # 24.4 - 20.6 printed +3.9
}


@pytest.fixture(scope="module")
def raw():
    return yaml.safe_load(DEFAULT_PATH.read_text(encoding="utf-8"))


@pytest.fixture(scope="module")
def tables():
    return load_paper_tables()


@pytest.fixture(scope="module")
def tex() -> str:
    if TEX_PATH and Path(TEX_PATH).is_file():
        return Path(TEX_PATH).read_text(encoding="utf-8")
    pytest.skip("the paper's LaTeX source is not available (set DUALCROSS_PAPER_TEX to DualCross.tex)")


# --------------------------------------------------------------------------------------------
# Structure
# --------------------------------------------------------------------------------------------

EXPECTED_IDS = [
    "day2night", "dry2rain", "boston2singapore", "nuscenes2lyft", "ablation_modules", "mixed_domain",
    "complexity", "depth_supervision", "teacher_supervision", "lyft2nuscenes", "different_domain_gaps",
    "detection_msds", "detection_ms", "scale_fov", "separate_tasks", "naive_lidar_supervision",
]


def test_ids_unique_and_expected(raw, tables):
    ids = [t["id"] for t in raw["tables"]]
    assert len(ids) == len(set(ids)), Counter(ids).most_common(3)
    assert ids == EXPECTED_IDS
    assert list(tables) == EXPECTED_IDS
    for t in raw["tables"]:
        methods = [r["method"] for r in t["rows"]]
        assert len(methods) == len(set(methods)), (t["id"], methods)
        cols = [c["id"] for c in t["columns"]]
        assert len(cols) == len(set(cols)), (t["id"], cols)
    fact_ids = [f["id"] for f in raw["facts"]]
    assert len(fact_ids) == len(set(fact_ids))


def test_every_row_has_every_column(raw):
    for t in raw["tables"]:
        cols = [c["id"] for c in t["columns"]]
        flags = [f["id"] for f in t.get("flag_columns") or []]
        for r in t["rows"]:
            assert set(r["values"]) == set(cols), (t["id"], r["method"])
            for c in cols:                # a number, or an explicit null for a blank cell
                v = r["values"][c]
                assert v is None or (isinstance(v, (int, float)) and not isinstance(v, bool)), (t["id"], r["method"], c)
            assert set(r.get("flags") or {}) == set(flags), (t["id"], r["method"])


def test_shapes(tables):
    shapes = {tid: (len(t.rows), len(t.columns)) for tid, t in tables.items()}
    assert shapes == {
        "day2night": (8, 3), "dry2rain": (8, 3), "boston2singapore": (8, 3), "nuscenes2lyft": (8, 1),
        "ablation_modules": (6, 2), "mixed_domain": (4, 3), "complexity": (3, 2),
        "depth_supervision": (5, 3), "teacher_supervision": (3, 3), "lyft2nuscenes": (8, 1),
        "different_domain_gaps": (6, 4), "detection_msds": (4, 2), "detection_ms": (4, 2),
        "scale_fov": (3, 1), "separate_tasks": (3, 2), "naive_lidar_supervision": (3, 6),
    }


@pytest.mark.parametrize("table_id, method, column, expected", [
    ("day2night", "dualcross", "vehicle", 17.0),
    ("day2night", "monolayout", "road", 37.7),
    ("dry2rain", "oft", "road", 79.8),
    ("dry2rain", "dualcross", "lane", 19.5),
    ("boston2singapore", "lss", "lane", 10.6),
    ("boston2singapore", "vanilla_da", "vehicle", 13.0),
    ("nuscenes2lyft", "dualcross", "vehicle", 24.4),
    ("nuscenes2lyft", "wide_aug", "vehicle", 21.9),
    ("lyft2nuscenes", "dualcross", "vehicle", 19.2),
    ("lyft2nuscenes", "input_fusion_teacher", "vehicle", 15.1),
    ("ablation_modules", "baseline_ls", "vehicle_diff", -0.3),
    ("ablation_modules", "baseline_wa_ad_ls", "vehicle", 15.7),
    ("mixed_domain", "progressive_da", "lane", 13.2),
    ("complexity", "dualcross", "params_M", 15),
    ("complexity", "lss", "fps", 35),
    ("depth_supervision", "majority_voting", "vehicle", 14.1),
    ("teacher_supervision", "soft_label", "road", 50.7),
    ("different_domain_gaps", "align_final", "day2night_diff", 5.1),
    ("different_domain_gaps", "image_only_baseline", "day2night_diff", None),
    ("detection_msds", "dualcross", "NDS", 26.1),
    ("detection_ms", "set2set", "mAP", 33.1),
    ("scale_fov", "none", "vehicle", 23.5),
    ("separate_tasks", "lidar_teacher_al", "depth_cee", 1.41),
    ("naive_lidar_supervision", "dualcross", "nuscenes2lyft_diff", 3.9),
    ("naive_lidar_supervision", "lss", "dry2rain", 27.9),
])
def test_spot_values(tables, table_id, method, column, expected):
    assert paper_value(tables, table_id, method, column) == expected


def test_flags_and_marks(tables):
    t = tables["nuscenes2lyft"]
    assert t.row("wide_aug").da is True and t.row("wide_aug").cm is False
    assert dict(t.row("wide_aug").marks) == {"da": "*"}
    assert t.row("dualcross").da and t.row("dualcross").cm
    assert tables["day2night"].row("lss").da is False
    assert dict(tables["ablation_modules"].row("baseline_ls").flags) == {
        "baseline": True, "wa": False, "ad": False, "ls": True, "lt": False}
    assert tables["complexity"].row("lss").da is None


def test_unknown_ids_raise(tables):
    with pytest.raises(KeyError):
        paper_value(tables, "no_such_table", "dualcross", "vehicle")
    with pytest.raises(KeyError):
        paper_value(tables, "day2night", "no_such_method", "vehicle")
    with pytest.raises(KeyError):
        paper_value(tables, "nuscenes2lyft", "dualcross", "road")


def test_records(tables):
    records = paper_records(tables)
    n_cells = sum(v is not None for t in tables.values() for r in t.rows for v in r.values.values())
    assert len(records) == n_cells
    assert {"table", "shift", "method", "class", "split", "metric", "value"} <= set(records[0])
    by_key = {(r["table"], r["method"], r["column"]): r for r in records}
    rec = by_key[("naive_lidar_supervision", "dualcross", "dry2rain")]
    assert (rec["shift"], rec["class"], rec["metric"], rec["value"]) == ("dry2rain", "vehicle", "iou", 29.6)
    rec = by_key[("day2night", "dualcross", "lane")]
    assert (rec["shift"], rec["class"], rec["split"], rec["metric"]) == ("day2night", "lane", "target_val", "iou")
    assert ("different_domain_gaps", "image_only_baseline", "day2night_diff") not in by_key


def test_printed_differences_match(tables):
    """A diff column equals its column minus the block's first row (to the printed precision)."""
    for t in tables.values():
        for c in t.columns:
            if c.diff_of is None:
                continue
            for r in t.rows:
                ref = next(x for x in t.rows if x.group == r.group)
                d = r.values[c.id]
                if d is None:
                    assert r is ref, (t.id, r.method, c.id)
                    continue
                if (t.id, r.method, c.id) in KNOWN_DIFF_INCONSISTENCIES:
                    assert abs(d - (r.values[c.diff_of] - ref.values[c.diff_of])) > 0.05
                    continue
                assert abs(d - (r.values[c.diff_of] - ref.values[c.diff_of])) < 0.051, (t.id, r.method, c.id)


def test_rows_shared_between_tables(tables):
    """Identities the paper's tables imply (guards against a row copied from the wrong table)."""
    v = lambda tid, m, c: paper_value(tables, tid, m, c)  # noqa: E731
    for abl, main in [("baseline", "lss"), ("baseline_wa", "wide_aug"), ("baseline_wa_ad", "vanilla_da"),
                      ("baseline_wa_ad_ls", "depth_supv_da"), ("baseline_wa_ad_ls_lt", "dualcross")]:
        assert v("ablation_modules", abl, "vehicle") == v("day2night", main, "vehicle")
    for cls in ("vehicle", "road", "lane"):
        for mixed, b2s in [("direct_inference", "lss"), ("vanilla_da", "vanilla_da"), ("dualcross", "dualcross")]:
            assert v("mixed_domain", mixed, cls) == v("boston2singapore", b2s, cls)
        assert v("depth_supervision", "no_lidar", cls) == v("day2night", "vanilla_da", cls)
        assert v("depth_supervision", "point_number_distribution", cls) == v("day2night", "dualcross", cls)
        assert v("teacher_supervision", "no_lidar_teacher", cls) == v("day2night", "depth_supv_da", cls)
        assert v("teacher_supervision", "feature_supervision", cls) == v("day2night", "dualcross", cls)
    assert v("scale_fov", "with_both", "vehicle") == v("nuscenes2lyft", "dualcross", "vehicle")
    assert v("complexity", "dualcross", "params_M") == load_paper_facts()["dualcross_params"].value


def test_loader_rejects_malformed(tmp_path, raw):
    bad = yaml.safe_load(yaml.safe_dump(raw))
    del bad["tables"][0]["rows"][0]["values"]["lane"]
    bad["tables"][1]["id"] = bad["tables"][0]["id"]
    bad["tables"][2]["rows"][0]["colour"] = "red"
    path = tmp_path / "bad.yaml"
    path.write_text(yaml.safe_dump(bad), encoding="utf-8")
    with pytest.raises(PaperTablesError) as err:
        load_paper(path)
    text = "\n".join(err.value.problems)
    assert "explicit null" in text and "duplicate table id" in text and "colour: unknown key" in text


# --------------------------------------------------------------------------------------------
# Against the LaTeX source
# --------------------------------------------------------------------------------------------

_NUMBER = re.compile(r"(?<![\w.])[-+]?\d+(?:\.\d+)?(?![\w.])")


def _clean(line: str) -> str:
    line = re.sub(r"\\cite\{[^}]*\}", "", line)
    line = re.sub(r"\\(?:multicolumn|multirow)\{\d+\}\{[^}]*\}", "", line)
    return line


def _numbers(text: str) -> list[float]:
    return [float(x) for x in _NUMBER.findall(_clean(text))]


def _norm(text: str) -> str:
    text = _clean(text).replace("\\ourwork", "DualCross")
    return re.sub(r"[^a-z0-9]", "", text.lower())


def _table_block(tex: str, label: str, part: int | None) -> str:
    """The LaTeX of one (sub-)table: the minipage holding the label, else the `part`-th minipage
    (or \\multirow block), else the whole table environment."""
    pos = tex.index("\\label{%s}" % label)
    start = max(tex.rfind("\\begin{table}", 0, pos), tex.rfind("\\begin{table*}", 0, pos))
    end = tex.index("\\end{table", pos)
    env = tex[start:end]
    at = pos - start
    minipages = [(m.start(), env.index("\\end{minipage}", m.start()))
                 for m in re.finditer(r"\\begin\{minipage\}", env)]
    for a, b in minipages:
        if a <= at < b:
            return env[a:b]
    if part is not None:
        if minipages:
            a, b = minipages[part - 1]
            return env[a:b]
        starts = [m.start() for m in re.finditer(r"\\multirow", env)]
        assert len(starts) >= part, (label, part)
        return env[starts[part - 1]: starts[part] if part < len(starts) else len(env)]
    return env


def _data_lines(block: str) -> list[str]:
    return [ln for ln in block.splitlines() if "&" in ln and _numbers(ln)]


def _flag_cells(line: str) -> list[bool]:
    """Check-mark cells before the first number cell: True (\\cmark, \\checkmark), False (\\xmark, blank)."""
    out = []
    for cell in _clean(line).split("&"):
        if _NUMBER.search(cell):
            break
        if "\\cmark" in cell or "\\checkmark" in cell:
            out.append(True)
        elif "\\xmark" in cell or not re.sub(r"[{}\s\\]", "", cell):
            out.append(False)
    return out


def _bold_numbers(line: str) -> list[float]:
    return [n for body in re.findall(r"\\textbf\s*\{([^{}]*)\}", _clean(line)) for n in _numbers(body)]


def _literal(x) -> str:
    return repr(x)            # YAML numbers are written exactly as printed (9.0, 0, 22, 1.41)


def test_every_latex_table_is_transcribed(tex, raw):
    tex_labels = set(re.findall(r"\\label\{(tab:[^}]+)\}", tex))
    assert tex_labels == {t["latex_label"] for t in raw["tables"]}
    skipped = {n["latex_label"] for n in raw["not_transcribed"]}
    assert "fig:ablation-lidar-sweep" in skipped
    assert skipped <= set(re.findall(r"\\label\{(fig:[^}]+)\}", tex))


def test_every_number_is_a_literal_of_its_table(tex, raw):
    for t in raw["tables"]:
        block = _table_block(tex, t["latex_label"], t.get("latex_part"))
        for r in t["rows"]:
            for col, v in r["values"].items():
                if v is None:
                    continue
                lit = re.escape(_literal(abs(v)) if _literal(v).startswith("-") and v == 0 else _literal(v))
                assert re.search(r"(?<![\d.])%s(?![\d])" % lit, block), (t["id"], r["method"], col, v)


def test_rows_match_printed_rows(tex, tables):
    for t in tables.values():
        block = _table_block(tex, t.latex_label, t.latex_part)
        lines = _data_lines(block)
        used: dict[str, str] = {}
        for r in t.rows:
            expected = [v for v in (r.values[c] for c in t.column_ids) if v is not None]
            candidates = [ln for ln in lines if _numbers(ln) == expected
                          and (t.id in LABELS_NOT_PRINTED or _norm(r.label) in _norm(ln))]
            assert candidates, f"{t.id}/{r.method}: no printed row with numbers {expected} and label {r.label!r}"
            problems = []
            for ln in candidates:
                p = []
                if t.flag_columns and _flag_cells(ln) != [r.flags[f.id] for f in t.flag_columns]:
                    p.append(f"flags {_flag_cells(ln)} != {dict(r.flags)}")
                if not t.flag_columns and re.search(r"\\(cmark|xmark|checkmark)", ln):
                    p.append("printed row has check marks but the table has no flag columns")
                if sorted(_bold_numbers(ln)) != sorted(r.values[b] for b in r.bold):
                    p.append(f"bold {_bold_numbers(ln)} != {list(r.bold)}")
                if sorted(re.findall(r"\$\^\{?([^$}]+)\}?\$", ln)) != sorted(r.marks.values()):
                    p.append(f"superscripts differ from marks {dict(r.marks)}")
                if not p:
                    assert ln not in used, f"{t.id}: rows {used.get(ln)} and {r.method} match the same printed row"
                    used[ln] = r.method
                    break
                problems.append(p)
            else:
                pytest.fail(f"{t.id}/{r.method}: {problems}")
        missing = [ln.strip() for ln in lines if ln not in used]
        assert not missing, f"{t.id}: printed rows not transcribed: {missing}"


def test_facts_are_quoted_verbatim(tex):
    flat = " ".join(tex.split())
    facts = load_paper_facts()
    assert {"dualcross_params", "dualcross_fps", "training_hours", "teacher_steps", "student_steps",
            "progressive_city_steps", "progressive_full_target_steps"} <= set(facts)
    for f in facts.values():
        assert " ".join(f.quote.split()) in flat, f.id
        assert f.printed in f.quote, f.id
