"""The report: our evaluation metrics as flat records, aggregated over seeds, and the paper's
tables with our numbers beside the paper's.

``reports/results.json`` is a list of records with the fields of :data:`RECORD_FIELDS` (later
tools read it, keep the names): one per seed (``seed`` an int) and one aggregate per group of
seeds (``seed`` null) whose ``value`` is the mean over the seeds, with ``n`` the number of seeds
and ``ci95`` the half-width of the 95 % confidence interval of the mean (Student t with n - 1
degrees of freedom; null for n = 1), and ``seeds`` the seeds it pools.

``reports/tables.md`` renders each paper table with a column of ours ("this pipeline": mean ±
ci95 over the seeds) and one of the paper's, per class. A cell of ours without a number says
why: the method is not implemented, is not in ``methods``, or the shift is not in ``shifts``,
with the command that would fill it.
"""
from __future__ import annotations

import json
import math
from collections import defaultdict
from pathlib import Path

from dualcross.report.paper import PaperTable, load_paper_tables

RECORD_FIELDS = ("table", "shift", "method", "class", "split", "metric", "value", "seed", "profile", "dataset")
AGGREGATE_FIELDS = RECORD_FIELDS + ("n", "ci95", "seeds")
SHIFT_TABLES = ("day2night", "dry2rain", "boston2singapore", "nuscenes2lyft", "lyft2nuscenes")
TITLES = {
    "day2night": "Day → Night (paper: Table 1, left)",
    "dry2rain": "Dry → Rain (paper: Table 1, right)",
    "boston2singapore": "Boston → Singapore (paper: Table 2)",
    "nuscenes2lyft": "nuScenes → Lyft, vehicle (paper: Table 3)",
    "lyft2nuscenes": "Lyft → nuScenes, vehicle (paper: appendix)",
    "mixed_domain": "Mixed domain gap, Boston → Singapore (paper: Table 6)",
}
# paper table id -> {paper row id: our method id}
TABLE_ROWS = {
    **{t: {m: m for m in ("monolayout", "oft", "lss", "wide_aug", "vanilla_da", "depth_supv_da",
                          "input_fusion_teacher", "dualcross")} for t in SHIFT_TABLES},
    "mixed_domain": {"direct_inference": "lss", "vanilla_da": "vanilla_da", "progressive_da": "progressive_da",
                     "dualcross": "dualcross"},
}
# rows of ours the paper's shift tables lack
EXTRA_ROWS = {
    "bn_adapt": "BN adaptation only (control: target batches, no domain loss)",
    "target_supervised": "Target-supervised camera student (upper bound)",
    "lidar_teacher_on_target": "LiDAR teacher with target LiDAR (the paper's oracle)",
}
MIXED_SHIFT = "boston2singapore"
METRICS = (("iou", "iou"), ("iou_near", "iou_near"), ("iou_mid", "iou_mid"), ("iou_far", "iou_far"))


# --------------------------------------------------------------------------------------------
# Records
# --------------------------------------------------------------------------------------------

def records_from_metrics(metrics: dict) -> list[dict]:
    """Flat IoU records (value in %) of one evaluation's metrics file (one seed)."""
    out = []
    for split in ("target_val", "source_val"):
        part = metrics.get(split) or {}
        for region_key, metric in METRICS:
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


def t_quantile(n: int) -> float:
    """The 0.975 quantile of Student's t with n - 1 degrees of freedom."""
    from scipy.stats import t
    return float(t.ppf(0.975, n - 1))


def mean_ci(values: list[float]) -> tuple[float, float | None]:
    """(mean, half-width of the 95 % interval of the mean), None for one value."""
    n = len(values)
    mean = sum(values) / n
    if n < 2:
        return mean, None
    sd = math.sqrt(sum((v - mean) ** 2 for v in values) / (n - 1))
    return mean, t_quantile(n) * sd / math.sqrt(n)


def aggregate(records: list[dict]) -> list[dict]:
    """One aggregate record per (table, shift, method, class, split, metric, profile, dataset)
    over its seeds (module docstring)."""
    groups: dict[tuple, list[dict]] = defaultdict(list)
    for r in records:
        if r.get("seed") is None:
            continue
        key = tuple(r[f] for f in RECORD_FIELDS if f not in ("value", "seed"))
        groups[key].append(r)
    out = []
    for key, rs in groups.items():
        rs = sorted(rs, key=lambda r: r["seed"])
        mean, ci = mean_ci([r["value"] for r in rs])
        rec = dict(zip([f for f in RECORD_FIELDS if f not in ("value", "seed")], key))
        rec.update(value=round(mean, 3), seed=None, n=len(rs), ci95=None if ci is None else round(ci, 3),
                   seeds=[r["seed"] for r in rs])
        out.append({f: rec[f] for f in AGGREGATE_FIELDS})
    return out


class Lookup:
    """Per-seed values and aggregates of the records, by (shift, method, class, split, metric)."""

    def __init__(self, records: list[dict]) -> None:
        self.per_seed: dict[tuple, dict[int, float]] = defaultdict(dict)
        self.agg: dict[tuple, dict] = {}
        for r in records:
            key = (r["shift"], r["method"], r["class"], r["split"], r["metric"])
            if r.get("seed") is None:
                self.agg[key] = r
            else:
                self.per_seed[key][r["seed"]] = r["value"]

    def seeds(self, shift, method, cls, split="target_val", metric="iou") -> dict[int, float]:
        return self.per_seed.get((shift, method, cls, split, metric), {})

    def aggregate(self, shift, method, cls, split="target_val", metric="iou") -> dict | None:
        return self.agg.get((shift, method, cls, split, metric))


# --------------------------------------------------------------------------------------------
# Tables
# --------------------------------------------------------------------------------------------

def format_mean(agg: dict | None) -> str | None:
    if agg is None:
        return None
    if agg["ci95"] is None:
        return f"{agg['value']:.1f}"
    return f"{agg['value']:.1f} ± {agg['ci95']:.1f}"


def why_missing(method: str, shift: str, context: dict) -> str:
    """Why a cell of ours is empty, with the command that would fill it."""
    from dualcross.train.methods import METHODS
    if method not in METHODS:
        return "not implemented"
    if shift not in context["shifts"]:
        return f"shift not in `shifts` (`dvc exp run -S 'shifts=[...,{shift}]'`)"
    if method not in context["methods"]:
        return f"not in `methods` (`dvc exp run -S 'methods=[...,{method}]'`)"
    return "no evaluation of it (`dvc repro`)"


def _provenance(lookup: Lookup, records: list[dict], shift: str) -> str:
    rs = [r for r in records if r["shift"] == shift and r.get("seed") is not None]
    if not rs:
        return "no runs of this shift"
    profiles = sorted({(r["profile"], r["dataset"]) for r in rs})
    seeds = sorted({r["seed"] for r in rs})
    where = "; ".join(f"profile `{p}`, dataset `{d}`" for p, d in profiles)
    return f"{where}; seeds {', '.join(map(str, seeds))} (n = {len(seeds)})"


def render_table(table: PaperTable, lookup: Lookup, records: list[dict], shift: str, context: dict,
                 extra_rows: bool = True) -> str:
    cols = [c for c in table.columns if c.metric == "iou"]
    header = " | ".join(f"{c.label}: this pipeline | {c.label}: paper" for c in cols)
    lines = [f"### {TITLES.get(table.id, table.id)}", ""]
    if shift not in context["shifts"]:
        lines += [f"Not run: shift `{shift}` is not in `shifts` (`dvc exp run -S 'shifts=[...,{shift}]'` "
                  f"runs it). The paper's target-val IoU %:", "",
                  "| method | " + " | ".join(f"{c.label}: paper" for c in cols) + " |", "|---|" + "---|" * len(cols)]
        for row in table.rows:
            lines.append(f"| {row.label} | " + " | ".join("—" if row.value(c.id) is None else f"{row.value(c.id):.1f}"
                                                          for c in cols) + " |")
        return "\n".join(lines) + "\n"
    lines += [f"Target-val IoU %. This pipeline: mean ± half-width of the 95 % interval over seeds "
              f"(Student t); {_provenance(lookup, records, shift)}.", "",
              f"| method | {header} |", "|---|" + "---|---|" * len(cols)]
    mapping = TABLE_ROWS.get(table.id, {})
    for row in table.rows:
        ours_id = mapping.get(row.method, row.method)
        cells = []
        for c in cols:
            mine = format_mean(lookup.aggregate(shift, ours_id, c.cls)) or why_missing(ours_id, shift, context)
            theirs = row.value(c.id)
            cells += [mine, "—" if theirs is None else f"{theirs:.1f}"]
        lines.append(f"| {row.label} | " + " | ".join(cells) + " |")
    if extra_rows:
        for method, label in EXTRA_ROWS.items():
            cells = []
            for c in cols:
                cells += [format_mean(lookup.aggregate(shift, method, c.cls)) or why_missing(method, shift, context),
                          "—"]
            lines.append(f"| {label} | " + " | ".join(cells) + " |")
    return "\n".join(lines) + "\n"


def render_gap(lookup: Lookup, shift: str, classes: list[str], methods: list[str]) -> str:
    """Source val beside target val (the domain gap) of every method run on a shift."""
    rows = [m for m in methods if any(lookup.aggregate(shift, m, c, "source_val") or lookup.aggregate(shift, m, c)
                                      for c in classes)]
    if not rows:
        return ""
    header = " | ".join(f"{c}: source val | {c}: target val" for c in classes)
    lines = ["", f"Domain gap of this pipeline's runs: IoU % on source val and on target val (mean ± 95 % "
             f"interval half-width).", "", f"| method | {header} |", "|---|" + "---|---|" * len(classes)]
    for m in rows:
        cells = []
        for c in classes:
            cells += [format_mean(lookup.aggregate(shift, m, c, "source_val")) or "—",
                      format_mean(lookup.aggregate(shift, m, c)) or "—"]
        lines.append(f"| {m} | " + " | ".join(cells) + " |")
    return "\n".join(lines) + "\n"


def render(records: list[dict], context: dict) -> str:
    tables = load_paper_tables()
    lookup = Lookup(records)
    parts = ["# DualCross: this pipeline's numbers beside the paper's", "",
             "Every number under \"this pipeline\" comes from runs of this pipeline "
             "(`reports/results.json`, per seed and aggregated); numbers under \"paper\" are transcribed "
             "once in `dualcross/report/paper_tables.yaml`. \"DualCross (ours)\" is the paper's name for its "
             "method. The claims these numbers test are in `reports/claims.md`.", ""]
    for tid in SHIFT_TABLES:
        table = tables[tid]
        parts.append(render_table(table, lookup, records, tid, context))
        classes = [c.cls for c in table.columns if c.metric == "iou"]
        if tid in context["shifts"]:
            parts.append(render_gap(lookup, tid, classes, context["methods"]))
    parts.append(render_table(tables["mixed_domain"], lookup, records, MIXED_SHIFT, context, extra_rows=False))
    return "\n".join(parts)


def write_report(metric_files: list[Path], out_dir: Path, context: dict) -> list[dict]:
    """Write results.json, tables.md and the claims (dualcross.report.claims); returns the records.
    ``context``: {"shifts", "methods", "seeds"} of the params."""
    from dualcross.report.claims import evaluate_claims, render_claims
    per_seed = collect(metric_files)
    records = per_seed + aggregate(per_seed)
    out_dir.mkdir(parents=True, exist_ok=True)
    (out_dir / "results.json").write_text(json.dumps(records, indent=1, allow_nan=False))
    (out_dir / "tables.md").write_text(render(records, context))
    claims = evaluate_claims(Lookup(records), context)
    (out_dir / "claims.json").write_text(json.dumps(claims, indent=1, allow_nan=False))
    (out_dir / "claims.md").write_text(render_claims(claims, context))
    return records
