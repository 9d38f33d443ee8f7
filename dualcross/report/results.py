"""The report: our evaluation metrics as flat records, and the paper's tables with our numbers.

``reports/results.json`` is a list of records with the fields of :data:`RECORD_FIELDS` (later
tools read it, keep the names). ``reports/tables.md`` renders each paper table with our number
beside the paper's; a cell with no run says "not run". Further tables (ablations) slot in by
adding an entry to :data:`TABLE_ROWS` mapping their paper rows to our method ids.
"""
from __future__ import annotations

import json
from pathlib import Path

from dualcross.report.paper import PaperTable, load_paper_tables

RECORD_FIELDS = ("table", "shift", "method", "class", "split", "metric", "value", "seed", "profile", "dataset")
SHIFT_TABLES = ("day2night", "dry2rain", "boston2singapore", "nuscenes2lyft", "lyft2nuscenes")
# paper table id -> {paper row id: our method id}; rows we run that the paper lacks are appended
TABLE_ROWS = {
    **{t: {m: m for m in ("monolayout", "oft", "lss", "wide_aug", "vanilla_da", "depth_supv_da",
                          "input_fusion_teacher", "dualcross")} for t in SHIFT_TABLES},
    "mixed_domain": {"direct_inference": "lss", "vanilla_da": "vanilla_da", "progressive_da": "progressive_da",
                     "dualcross": "dualcross"},
}
EXTRA_ROWS = {t: {"oracle": "LiDAR teacher on target (oracle, upper bound)"} for t in SHIFT_TABLES}
MIXED_SHIFT = "boston2singapore"


def records_from_metrics(metrics: dict) -> list[dict]:
    """Flat IoU records (value in %) of one evaluation's metrics.json."""
    out = []
    for split in ("target_val", "source_val"):
        part = metrics.get(split) or {}
        for region_key, metric in (("iou", "iou"), ("iou_near", "iou_near"), ("iou_mid", "iou_mid"),
                                   ("iou_far", "iou_far")):
            for cls, value in (part.get(region_key) or {}).items():
                if value is None:
                    continue
                out.append({"table": metrics["shift"], "shift": metrics["shift"], "method": metrics["method"],
                            "class": cls, "split": split, "metric": metric, "value": round(100.0 * value, 2),
                            "seed": metrics.get("seed"), "profile": metrics.get("profile"),
                            "dataset": metrics.get("dataset")})
    return out


def collect(metric_files: list[Path]) -> list[dict]:
    records = []
    for f in metric_files:
        if not Path(f).is_file():
            raise FileNotFoundError(f"report: metrics file {f} is missing; run its evaluate stage")
        records += records_from_metrics(json.loads(Path(f).read_text()))
    return records


def _lookup(records, shift, method, cls, split="target_val", metric="iou"):
    for r in records:
        if (r["shift"], r["method"], r["class"], r["split"], r["metric"]) == (shift, method, cls, split, metric):
            return r["value"]
    return None


def _cell(ours, paper) -> str:
    mine = "not run" if ours is None else f"{ours:.1f}"
    theirs = "—" if paper is None else f"{paper:.1f}"
    return f"{mine} ({theirs})"


def _provenance(records, shift) -> str:
    rs = [r for r in records if r["shift"] == shift]
    if not rs:
        return "no runs"
    keys = sorted({(r["profile"], r["dataset"], r["seed"]) for r in rs}, key=str)
    return "; ".join(f"profile `{p}`, dataset `{d}`, seed {s}" for p, d, s in keys)


def render_table(table: PaperTable, records: list[dict], shift: str) -> str:
    cols = [c for c in table.columns if c.metric == "iou"]
    lines = [f"### {table.caption}", "",
             f"Ours on target val beside the paper's (in parentheses), IoU %. Produced by: {_provenance(records, shift)}.", "",
             "| method | " + " | ".join(c.label for c in cols) + " |",
             "|---|" + "---|" * len(cols)]
    mapping = TABLE_ROWS.get(table.id, {})
    for row in table.rows:
        ours_id = mapping.get(row.method, row.method)
        cells = [_cell(_lookup(records, shift, ours_id, c.cls), row.value(c.id)) for c in cols]
        lines.append(f"| {row.label} | " + " | ".join(cells) + " |")
    for method, label in EXTRA_ROWS.get(table.id, {}).items():
        cells = [_cell(_lookup(records, shift, method, c.cls), None) for c in cols]
        lines.append(f"| {label} | " + " | ".join(cells) + " |")
    methods = sorted({r["method"] for r in records if r["shift"] == shift and r["split"] == "source_val"})
    if methods:
        lines += ["", "Domain gap: source val (target val) IoU % of our runs.", "",
                  "| method | " + " | ".join(c.label for c in cols) + " |", "|---|" + "---|" * len(cols)]
        for m in methods:
            cells = []
            for c in cols:
                s, t = _lookup(records, shift, m, c.cls, "source_val"), _lookup(records, shift, m, c.cls)
                cells.append(("—" if s is None else f"{s:.1f}") + " (" + ("—" if t is None else f"{t:.1f}") + ")")
            lines.append(f"| {m} | " + " | ".join(cells) + " |")
    return "\n".join(lines) + "\n"


def render(records: list[dict]) -> str:
    tables = load_paper_tables()
    parts = ["# DualCross: our numbers beside the paper's", "",
             "Every number of ours comes from a run of this pipeline (`reports/results.json`); a cell "
             "without a run says \"not run\". Paper numbers are transcribed once in "
             "`dualcross/report/paper_tables.yaml`. MonoLayout and OFT are not implemented yet.", ""]
    for tid in SHIFT_TABLES:
        parts.append(render_table(tables[tid], records, tid))
    parts.append(render_table(tables["mixed_domain"], records, MIXED_SHIFT))
    return "\n".join(parts)


def write_report(metric_files: list[Path], out_dir: Path) -> list[dict]:
    records = collect(metric_files)
    out_dir.mkdir(parents=True, exist_ok=True)
    (out_dir / "results.json").write_text(json.dumps(records, indent=1))
    (out_dir / "tables.md").write_text(render(records))
    return records
