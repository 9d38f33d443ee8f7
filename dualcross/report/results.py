"""The report: our evaluation metrics as flat records, aggregated over seeds, the paper's tables
with our numbers beside the paper's, the headline metrics, the figures and the results page.

``reports/results.json`` is a list of records with the fields of :data:`RECORD_FIELDS` (later
tools read it, keep the names): one per seed (``seed`` an int) and one aggregate per group of
seeds (``seed`` null) whose ``value`` is the mean over the seeds, with ``n`` the number of seeds
and ``ci95`` the half-width of the 95 % confidence interval of the mean (Student t with n - 1
degrees of freedom; null for n = 1), and ``seeds`` the seeds it pools.

``reports/tables.md`` renders each paper table with columns of ours ("this pipeline": mean ±
ci95 over the seeds) beside the paper's ("paper"), per class. The tables are built once as a
:class:`Document` (sections of paragraphs and :class:`Table` s of typed :class:`Cell` s), which
:func:`render_markdown` writes as tables.md and :mod:`dualcross.report.page` as HTML. A cell of
ours without a number says why, with the command that would fill it, in one of three wordings:

* ``not implemented: ...``: no such method in ``dualcross.train.methods`` yet;
* ``not configured: add `x` to `methods` (or `shifts`) in params.yaml, then `dvc repro```;
* ``not run yet: `dvc repro pipelines/evaluate/<shift>-<seed>/dvc.yaml:evaluate@<shift>-<method>-<seed>```:
  configured, but its metrics file is missing.

A "—" under "paper" means the paper has no such row or prints no number there.

``metrics/headline.json`` (:func:`headline`, the stage's ``--headline``) is the DVC metric, what
``dvc exp show`` puts in columns to compare experiments, kept to a few dozen values so that its
columns fit a screen: for each configured shift, each configured method with runs, its
target-val mean IoU % (over the classes the target labels), the mean over the seeds rounded to
0.1 (as in tables.md), and per shift ``gain``, DualCross - LSS, from the unrounded
means (when both ran). Per-class values are in tables.md and results.json::

    {"day2night": {"lss": 26.4, "wide_aug": 28.2, ..., "dualcross": 32.4, "gain": 6.0}, ...}

The classes of a shift are those its target val measures (vehicle only for nuScenes → Lyft).
"""
from __future__ import annotations

import hashlib
import json
import math
from collections import defaultdict
from dataclasses import dataclass, field
from pathlib import Path

from dualcross.report.paper import PaperTable, load_paper_tables
from dualcross.tables import repro_command

RECORD_FIELDS = ("table", "shift", "method", "class", "split", "metric", "value", "seed", "profile", "dataset")
AGGREGATE_FIELDS = RECORD_FIELDS + ("n", "ci95", "seeds")
SHIFT_TABLES = ("day2night", "dry2rain", "boston2singapore", "nuscenes2lyft", "lyft2nuscenes")
SHIFT_NAMES = {
    "day2night": "Day → Night",
    "dry2rain": "Dry → Rain",
    "boston2singapore": "Boston → Singapore",
    "nuscenes2lyft": "nuScenes → Lyft",
    "lyft2nuscenes": "Lyft → nuScenes",
}
# headings: no parentheses, no LaTeX labels; the paper's table is named after the dash
TITLES = {
    "day2night": "Day → Night — paper: Table 1, left",
    "dry2rain": "Dry → Rain — paper: Table 1, right",
    "boston2singapore": "Boston → Singapore — paper: Table 2",
    "nuscenes2lyft": "nuScenes → Lyft, vehicle — paper: Table 3",
    "lyft2nuscenes": "Lyft → nuScenes, vehicle — paper: appendix",
    "mixed_domain": "Mixed domain gap, Boston → Singapore — paper: Table 5",
    "ablation_modules": "Component ablation, Day → Night, vehicle — paper: Table 4",
    "naive_lidar_supervision": "Naive LiDAR supervision on the other shifts, vehicle — paper: appendix",
    "different_domain_gaps": "Designs on Day → Night against Dry → Rain, vehicle — paper: appendix",
    "scale_fov": "Scaling augmentation and FoV matching, nuScenes → Lyft — paper: appendix",
    "complexity": "Model size and inference speed — paper: Table 6",
    "separate_tasks": "Depth estimation and segmentation apart, Day → Night — paper: appendix",
    "depth_supervision": "Depth ground-truth signal for L_dp, Day → Night — paper: appendix, depth supervision",
    "teacher_supervision": "LiDAR-teacher supervision signal, Day → Night — paper: appendix, depth supervision",
}
# paper table id -> {paper row id: our method id}
TABLE_ROWS = {
    **{t: {m: m for m in ("monolayout", "oft", "lss", "wide_aug", "vanilla_da", "depth_supv_da",
                          "input_fusion_teacher", "dualcross")} for t in SHIFT_TABLES},
    "mixed_domain": {"direct_inference": "lss", "vanilla_da": "vanilla_da", "progressive_da": "progressive_da",
                     "dualcross": "dualcross"},
    # the cumulative module rows are the main table's runs (the paper's numbers coincide too)
    "ablation_modules": {"baseline": "lss", "baseline_ls": "lss_dp", "baseline_wa": "wide_aug",
                         "baseline_wa_ad": "vanilla_da", "baseline_wa_ad_ls": "depth_supv_da",
                         "baseline_wa_ad_ls_lt": "dualcross"},
    "naive_lidar_supervision": {"lss": "lss", "naive_lidar_supv": "lss_dp", "dualcross": "dualcross"},
    "depth_supervision": {"no_lidar": "vanilla_da", "majority_voting": "dualcross_dp_majority",
                          "random_selection": "dualcross_dp_random", "softmax_distribution": "dualcross_dp_softmax",
                          "point_number_distribution": "dualcross"},
    "teacher_supervision": {"no_lidar_teacher": "depth_supv_da", "soft_label": "dualcross_soft_label",
                            "feature_supervision": "dualcross"},
    "different_domain_gaps": {"image_only_baseline": "vanilla_da", "lidar_teacher_feature": "dualcross_no_dp",
                              "lidar_teacher_feature_depth": "dualcross", "no_domain_alignment": "dualcross_no_da",
                              "align_final": "dualcross_d1", "align_mid_final": "dualcross"},
    "scale_fov": {"none": "dualcross_no_scale_fov", "scaling_aug": "dualcross_no_fov", "with_both": "dualcross"},
    "complexity": {"oft": "oft", "lss": "lss", "dualcross": "dualcross"},
    "separate_tasks": {"direct_inference": "lss", "adversarial_learning": "vanilla_da", "lidar_teacher_al": "depth_supv_da"},
}
FPS_NOTE = "a timing, never a pipeline output: `python -m benchmarks.complexity` measures it on this machine"
# the separate-tasks table's segmentation column: students on the frozen depth of depth_net
SEPARATE_SEGMENTATION = {"direct_inference": "frozen_depth_lss", "adversarial_learning": "frozen_depth_da",
                         "lidar_teacher_al": "frozen_depth_dualcross"}
# day2night tables of method variants, rendered like the shift tables (rows: the mapping above)
VARIANT_TABLES = ("depth_supervision", "teacher_supervision", "scale_fov")
# tables with printed differences to their first row: (table id, the baseline row's paper method id)
DIFF_TABLES = {"ablation_modules": "baseline", "naive_lidar_supervision": "lss",
               # per block (the row's group): the block's first row
               "different_domain_gaps": {"supervision": "image_only_baseline", "alignment": "no_domain_alignment"}}
# rows of ours the paper's shift tables lack
EXTRA_ROWS = {
    "bn_adapt": "BN adaptation only — control: target batches, no domain loss",
    "target_supervised": "Target-supervised camera student — upper bound",
    "lidar_teacher_on_target": "LiDAR teacher with target LiDAR — the paper's oracle",
}
# short names of our methods (legends, the domain-gap tables)
METHOD_LABELS = {
    "monolayout": "MonoLayout", "oft": "OFT", "lss": "LSS", "wide_aug": "Wide-range Aug.",
    "vanilla_da": "Vanilla DA", "depth_supv_da": "Depth-Supv DA", "input_fusion_teacher": "Input-fusion Teacher",
    "dualcross": "DualCross", "progressive_da": "Progressive DA", "lss_dp": "LSS + L_dp",
    "dualcross_dp_majority": "DualCross, L_dp majority", "dualcross_dp_random": "DualCross, L_dp random point",
    "dualcross_dp_softmax": "DualCross, L_dp softmax", "dualcross_soft_label": "DualCross, soft labels",
    "dualcross_no_dp": "DualCross without L_dp", "dualcross_no_da": "DualCross without alignment",
    "dualcross_d1": "DualCross, final-layer alignment only", "dualcross_no_scale_fov": "DualCross, no scaling or FoV",
    "dualcross_no_fov": "DualCross, no FoV matching",
    "bn_adapt": "BN adaptation only", "frozen_depth_lss": "Frozen depth, source only",
    "frozen_depth_da": "Frozen depth + D1 + D2", "frozen_depth_dualcross": "Frozen depth + D1 + D2 + L_T",
    "target_supervised": "Target-supervised", "lidar_teacher_on_target": "LiDAR teacher on target",
}
MIXED_SHIFT = "boston2singapore"
METRICS = (("iou", "iou"), ("iou_near", "iou_near"), ("iou_mid", "iou_mid"), ("iou_far", "iou_far"))


def method_label(method: str) -> str:
    return METHOD_LABELS.get(method, method)


# --------------------------------------------------------------------------------------------
# Records
# --------------------------------------------------------------------------------------------

# Digits a per-seed value keeps in results.json. The values are rounded only there: means,
# intervals and paired differences are computed from the evaluation's unrounded numbers (rounding
# each seed to 0.01 first moved some 1-decimal cells of tables.md by 0.1).
STORED_DIGITS = {"iou": 2, "iou_near": 2, "iou_mid": 2, "iou_far": 2, "mAP": 2, "NDS": 2, "depth_cee": 4,
                 "params_m": 3}


def stored(records: list[dict]) -> list[dict]:
    """The records as results.json keeps them: per-seed values rounded (:data:`STORED_DIGITS`;
    TP errors 4 digits), aggregates as they are (mean and half-width already at 3 decimals)."""
    out = []
    for r in records:
        digits = STORED_DIGITS.get(r["metric"], 4 if r["metric"] in DET_ERRORS else None)
        if r.get("seed") is not None and digits is not None:
            r = {**r, "value": round(r["value"], digits)}
        out.append(r)
    return out


def _finite(value, what: str):
    if not isinstance(value, (int, float)) or isinstance(value, bool) or not math.isfinite(value):
        raise ValueError(f"{what} is {value!r}: expected a finite number")
    return value


def records_from_metrics(metrics: dict) -> list[dict]:
    """Flat IoU records (value in %, unrounded: :func:`stored` rounds them for results.json) of
    one evaluation's metrics file (one seed). A value that is not a finite number is an error
    naming it."""
    out = []
    for split in ("target_val", "source_val"):
        part = metrics.get(split) or {}
        for region_key, metric in METRICS:
            for cls, value in (part.get(region_key) or {}).items():
                if value is None:
                    continue
                value = _finite(value, f"{split}.{region_key}.{cls}")
                out.append({"table": metrics["shift"], "shift": metrics["shift"], "method": metrics["method"],
                            "class": cls, "split": split, "metric": metric, "value": 100.0 * value,
                            "seed": metrics.get("seed"), "profile": metrics.get("profile"),
                            "dataset": metrics.get("dataset")})
        if part.get("depth_cee") is not None:       # depth cross-entropy against the LiDAR distribution
            out.append({"table": metrics["shift"], "shift": metrics["shift"], "method": metrics["method"],
                        "class": "depth", "split": split, "metric": "depth_cee",
                        "value": _finite(part["depth_cee"], f"{split}.depth_cee"),
                        "seed": metrics.get("seed"), "profile": metrics.get("profile"),
                        "dataset": metrics.get("dataset")})
    # the training schedule of the evaluated network: steps per phase, in order ("<k>:<phase>")
    for k, phase in enumerate(metrics.get("phases") or []):
        out.append({"table": metrics["shift"], "shift": metrics["shift"], "method": metrics["method"],
                    "class": f"{k}:{phase['name']}", "split": "train", "metric": "phase_steps",
                    "value": int(phase["steps"]), "seed": metrics.get("seed"), "profile": metrics.get("profile"),
                    "dataset": metrics.get("dataset")})
    if metrics.get("params_m") is not None:         # the deployed network's size (BatchNorm folded)
        out.append({"table": metrics["shift"], "shift": metrics["shift"], "method": metrics["method"],
                    "class": "network", "split": "model", "metric": "params_m", "value": _finite(metrics["params_m"], "params_m"),
                    "seed": metrics.get("seed"), "profile": metrics.get("profile"), "dataset": metrics.get("dataset")})
    return out


DET_METRICS = ("mAP", "NDS")
DET_ERRORS = ("mATE", "mASE", "mAOE", "mAVE", "mAAE")


def det_method(method: str, encoder: str, profile_encoder: bool) -> str:
    """The record name of a detection run: ``det:<method>`` or ``det:<method>@<encoder>`` when the
    row replaced model.encoder (dualcross.tables.det_key)."""
    return f"det:{method}" if profile_encoder else f"det:{method}@{encoder}"


def records_from_det_metrics(metrics: dict, record_method: str) -> list[dict]:
    """Flat records of one detection evaluation (stage evaluate_det): mAP and NDS in %, the TP
    errors as the devkit gives them (m, 1 - IoU, rad, m/s, 1 - accuracy), class ``all``."""
    out = []
    base = {"table": metrics["shift"], "shift": metrics["shift"], "method": record_method, "class": "all",
            "split": metrics["split"], "seed": metrics.get("seed"), "profile": metrics.get("profile"),
            "dataset": metrics.get("dataset")}
    for name in DET_METRICS:
        out.append({**base, "metric": name, "value": 100.0 * _finite(metrics[name], name)})
    for name in DET_ERRORS:
        value = metrics["tp_errors"].get(name)
        if value is not None and math.isfinite(value):
            out.append({**base, "metric": name, "value": value})
    return [{f: r[f] for f in RECORD_FIELDS} for r in out]


def collect_detection(det_files: dict[Path, str]) -> list[dict]:
    """Records of the detection metrics files that exist ({file: record method name})."""
    records = []
    for f, name in det_files.items():
        if Path(f).is_file():
            try:
                records += records_from_det_metrics(json.loads(Path(f).read_text()), name)
            except ValueError as err:
                raise ValueError(f"report: metrics file {f}: {err}") from None
    return records


def collect(metric_files: list[Path], aliases: dict[str, str] | None = None) -> list[dict]:
    """Records of the metrics files; ``aliases`` {file stem: method name} renames the method of a
    run that is a variant of another (the density runs: ``dualcross@sweeps1``)."""
    records = []
    for f in metric_files:
        if not Path(f).is_file():
            raise FileNotFoundError(f"report: metrics file {f} is missing; run its evaluate stage")
        try:
            rs = records_from_metrics(json.loads(Path(f).read_text()))
        except ValueError as err:
            raise ValueError(f"report: metrics file {f}: {err}") from None
        alias = (aliases or {}).get(Path(f).stem)
        records += [{**r, "method": alias} for r in rs] if alias else rs
    return records


def density_method(method: str, sweeps: int, default: int) -> str:
    """The record name of a method's run with ``sweeps`` LiDAR sweeps (the main run at the default)."""
    return method if sweeps == default else f"{method}@sweeps{sweeps}"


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
    """Per-seed values and aggregates of the records, by (shift, method, class, split, metric).

    The key has no profile or dataset: one report is of one run of the pipeline. Two records of
    one key and seed (evaluations of two profiles, or a metrics file read twice) are an error
    naming them, never one silently taking the other's place."""

    def __init__(self, records: list[dict]) -> None:
        self.per_seed: dict[tuple, dict[int, float]] = defaultdict(dict)
        self.agg: dict[tuple, dict] = {}
        self.ran: dict[tuple, set[int]] = defaultdict(set)
        self.profiles: dict[tuple, tuple[str, str]] = {}
        first: dict[tuple, dict] = {}
        for r in records:
            key = (r["shift"], r["method"], r["class"], r["split"], r["metric"])
            seen = first.setdefault((*key, r.get("seed")), r)
            if seen is not r:
                raise ValueError(
                    f"report: two records of shift {key[0]}, method {key[1]}, {key[2]} {key[4]} on {key[3]}, "
                    f"seed {r.get('seed')}: profile {seen.get('profile')!r} / dataset {seen.get('dataset')!r} and "
                    f"profile {r.get('profile')!r} / dataset {r.get('dataset')!r}; one report takes one "
                    f"evaluation of each method and seed")
            if r.get("seed") is None:
                self.agg[key] = r
            else:
                self.per_seed[key][r["seed"]] = r["value"]
                self.ran[(r["shift"], r["method"])].add(r["seed"])
                self.profiles[(r["shift"], r["method"])] = (r.get("profile"), r.get("dataset"))

    def seeds(self, shift, method, cls, split="target_val", metric="iou") -> dict[int, float]:
        return self.per_seed.get((shift, method, cls, split, metric), {})

    def aggregate(self, shift, method, cls, split="target_val", metric="iou") -> dict | None:
        return self.agg.get((shift, method, cls, split, metric))

    def ran_seeds(self, shift, method) -> set[int]:
        """The seeds with any record of a method on a shift (its metrics file exists)."""
        return self.ran.get((shift, method), set())


# --------------------------------------------------------------------------------------------
# The table model, shared by tables.md and index.html
# --------------------------------------------------------------------------------------------

# Cell kinds: "label" (a row's name), "ours" (a number of this pipeline), "paper" (the paper's
# number), "blank" (no number: "—"), and the three empty cells of ours (module docstring).
EMPTY_KINDS = ("not_implemented", "not_configured", "not_run")


@dataclass(frozen=True)
class Cell:
    """One table cell. ``text`` is inline markdown (`code`, **bold**), as in tables.md."""

    text: str
    kind: str = "label"


@dataclass(frozen=True)
class Table:
    header: tuple[str, ...]
    rows: tuple[tuple[Cell, ...], ...]


@dataclass(frozen=True)
class Section:
    """A heading (``id``: its anchor) with paragraphs (inline markdown) and tables, in order."""

    id: str
    title: str
    blocks: tuple[str | Table, ...]


@dataclass(frozen=True)
class Document:
    title: str
    intro: tuple[str, ...]
    sections: tuple[Section, ...] = field(default_factory=tuple)


def format_mean(agg: dict | None, digits: int = 1) -> str | None:
    if agg is None:
        return None
    if agg["ci95"] is None:
        return f"{agg['value']:.{digits}f}"
    return f"{agg['value']:.{digits}f} ± {agg['ci95']:.{digits}f}"


def not_run_command(shift: str, method: str, seeds) -> str:
    return "`" + repro_command([f"evaluate@{shift}-{method}-{s}" for s in seeds]) + "`"


def why_missing(method: str, shift: str, context: dict, lookup: "Lookup | None" = None) -> Cell:
    """Why a cell of ours is empty, with the command that would fill it (module docstring)."""
    from dualcross.train.methods import METHODS
    if method not in METHODS:
        return Cell(f"not implemented: no `{method}` in `dualcross.train.methods` yet", "not_implemented")
    # the (shift, method) pairs the chosen tables run (dualcross.tables); without the key, the main table's
    configured = ({tuple(p) for p in context["configured"]} if "configured" in context
                  else {(s, m) for s in context["shifts"] for m in context["methods"]})
    if (shift, method) not in configured:       # no chosen table runs it
        from dualcross.tables import TABLES
        owners = [t for t, runs in TABLES.items()
                  if shift in (runs.shifts if runs.shifts is not None else context["shifts"])
                  and method in (runs.methods if runs.methods is not None else context["methods"])]
        if owners:
            # the command is in the document's intro, once (a wide table would repeat it per cell)
            return Cell(f"not chosen: table `{owners[0]}`", "not_configured")
        if shift not in context["shifts"]:
            return Cell(f"not configured: add `{shift}` to `shifts` in params.yaml, then `dvc repro`",
                        "not_configured")
        return Cell(f"not configured: add `{method}` to `methods` in params.yaml, then `dvc repro`",
                    "not_configured")
    ran = lookup.ran_seeds(shift, method) if lookup is not None else set()
    missing = [s for s in context["seeds"] if s not in ran]
    if not missing:      # it ran, but its metrics have no value for this class
        return Cell("—", "blank")
    return Cell(f"not run yet: {not_run_command(shift, method, missing)}", "not_run")


def ours_cell(lookup: "Lookup", shift: str, method: str, cls: str, context: dict, split: str = "target_val") -> Cell:
    """Our mean ± ci95 of a method on a shift and class, or why there is none. A mean over fewer
    seeds than configured says which are missing and how to run them."""
    text = format_mean(lookup.aggregate(shift, method, cls, split))
    if text is None:
        return why_missing(method, shift, context, lookup)
    ran = lookup.ran_seeds(shift, method)
    missing = [s for s in context["seeds"] if s not in ran]
    if missing:
        n = len(context["seeds"]) - len(missing)
        text += f"; n = {n} of {len(context['seeds'])}, not run yet: {not_run_command(shift, method, missing)}"
    return Cell(text, "ours")


def paper_cell(value: float | None) -> Cell:
    return Cell("—", "blank") if value is None else Cell(f"{value:.1f}", "paper")


def _provenance(records: list[dict], shift: str) -> str:
    rs = [r for r in records if r["shift"] == shift and r.get("seed") is not None]
    if not rs:
        return "no runs of this shift yet"
    profiles = sorted({(r["profile"], r["dataset"]) for r in rs})
    seeds = sorted({r["seed"] for r in rs})
    where = "; ".join(f"profile `{p}`, dataset `{d}`" for p, d in profiles)
    interval = "" if len(seeds) > 1 else ": one seed, so no interval"
    return f"{where}; seeds {', '.join(map(str, seeds))}, n = {len(seeds)}{interval}"


def _row_label(label: str) -> str:
    # "(ours)" is the paper's name for its own method; here "ours" would read as this pipeline.
    # Other parentheses become a comma: a table cell has no parentheses ("DualCross, Full Model").
    import re
    label = label.replace(" (ours)", "").replace(" (Ours)", "")
    return re.sub(r"\s*\(([^)]*)\)", r", \1", label)


def schedule_text(lookup: "Lookup", shift: str, method: str) -> str | None:
    """The training steps of a method's runs on a shift, phase by phase ("120 on singapore_day,
    then 180 on singapore"), from the evaluations' metrics; None when they do not say."""
    phases = sorted(((int(k[2].split(":", 1)[0]), k[2].split(":", 1)[1]), agg) for k, agg in lookup.agg.items()
                    if k[:2] == (shift, method) and k[3:] == ("train", "phase_steps"))
    if not phases:
        return None
    return ", then ".join(f"{agg['value']:g} on {name}" for (_, name), agg in phases)


def table_section(table: PaperTable, lookup: "Lookup", records: list[dict], shift: str, context: dict,
                  extra_rows: bool = True, steps_column: bool = False) -> Section:
    """A paper table with this pipeline's columns beside the paper's; ``steps_column`` adds each
    row's training steps per target phase (the mixed-domain table: which rows are progressive)."""
    cols = [c for c in table.columns if c.metric == "iou"]
    title = TITLES.get(table.id, table.id)
    if shift not in context["shifts"] and not any(s == shift for s, _ in context.get("configured", ())):
        intro = (f"Not configured: add `{shift}` to `shifts` in params.yaml, then `dvc repro`. "
                 f"The paper's target-val IoU %:")
        header = ("method",) + tuple(f"{c.label}: paper" for c in cols)
        rows = tuple((Cell(_row_label(row.label)),) + tuple(paper_cell(row.value(c.id)) for c in cols)
                     for row in table.rows)
        return Section(f"table-{table.id}", title, (intro, Table(header, rows)))
    intro = ("Target-val IoU %. Under \"this pipeline\": mean ± half-width of the 95 % interval over the seeds "
             f"(Student t); {_provenance(records, shift)}.")
    header = ("method",) + tuple(h for c in cols for h in (f"{c.label}: this pipeline", f"{c.label}: paper"))
    if steps_column:
        header += ("training steps: this pipeline",)
        intro += (" The last column gives each row's training steps per target phase: a progressive row walks "
                  "the shift's phases (params `train.phase_steps`), the others train on the full target.")
    mapping = TABLE_ROWS.get(table.id, {})
    rows = []
    for row in table.rows:
        ours_id = mapping.get(row.method, row.method)
        cells = [Cell(_row_label(row.label))]
        for c in cols:
            cells += [ours_cell(lookup, shift, ours_id, c.cls, context), paper_cell(row.value(c.id))]
        if steps_column:
            steps = schedule_text(lookup, shift, ours_id)
            cells.append(Cell(steps, "ours") if steps else Cell("—", "blank"))
        rows.append(tuple(cells))
    if extra_rows:
        for method, label in EXTRA_ROWS.items():
            cells = [Cell(label)]
            for c in cols:
                cells += [ours_cell(lookup, shift, method, c.cls, context), Cell("—", "blank")]
            rows.append(tuple(cells))
    return Section(f"table-{table.id}", title, (intro, Table(header, tuple(rows))))


def paired_difference(lookup: "Lookup", shift: str, method: str, base: str, cls: str) -> tuple[float, float | None, int] | None:
    """(mean, 95 % half-width, n) of method - base over the seeds both ran (paired by seed), or None.
    Mean and half-width are rounded to 3 decimals like the claims' comparisons (``claims.paired``),
    so that a difference printed in both reports reads the same: formatting the unrounded 1.6502
    gives 1.7 where the claims' stored 1.65 gives 1.6."""
    a, b = lookup.seeds(shift, method, cls), lookup.seeds(shift, base, cls)
    common = sorted(set(a) & set(b))
    if not common:
        return None
    mean, ci = mean_ci([a[s] - b[s] for s in common])
    return round(mean, 3), None if ci is None else round(ci, 3), len(common)


def format_diff(mean: float, ci: float | None, n: int) -> str:
    """A seed-paired difference cell: ``+1.2 ± 0.9, n = 3`` (no interval for one seed)."""
    return f"{mean:+.1f}" + ("" if ci is None else f" ± {ci:.1f}") + f", n = {n}"


def diff_table_section(table: PaperTable, lookup: "Lookup", records: list[dict], context: dict) -> Section:
    """A paper table whose columns may each have their own shift and whose difference columns
    (metric ``iou_diff``) print a row minus the table's first row: ours is the seed-paired
    difference, mean ± 95 % half-width over the seeds both runs have."""
    mapping = TABLE_ROWS[table.id]
    bases = DIFF_TABLES[table.id]
    if isinstance(bases, str):
        bases = {row.group: bases for row in table.rows}
    shifts = sorted({c.shift for c in table.columns if c.shift})
    base_label = (_row_label(next(r.label for r in table.rows if r.method == next(iter(bases.values()))))
                  if len(set(bases.values())) == 1 else "first row of its block")

    def column_name(c) -> str:
        name = c.label if c.label not in ("", "Results") else (c.cls or c.id).capitalize()
        return name.replace("->", "→")
    names = {c.id: column_name(c) for c in table.columns if c.metric == "iou"}
    header = ["method"]
    for c in table.columns:
        name = names[c.id] if c.metric == "iou" else f"{names[c.diff_of]} − {base_label}"
        header += [f"{name}: this pipeline", f"{name}: paper"]
    rows = []
    for row in table.rows:
        ours_id = mapping.get(row.method, row.method)
        base = mapping[bases[row.group]]
        cells = [Cell(_row_label(row.label) + ("" if ours_id == row.method else f" = `{ours_id}`"))]
        for c in table.columns:
            if c.metric == "iou":
                cells.append(ours_cell(lookup, c.shift, ours_id, c.cls, context))
            elif row.method == bases[row.group]:
                cells.append(Cell("—", "blank"))
            else:
                d = paired_difference(lookup, c.shift, ours_id, base, c.cls)
                if ours_id == base:
                    cells.append(Cell("—", "blank"))
                elif d is None:
                    cells.append(why_missing(ours_id, c.shift, context, lookup) if format_mean(
                        lookup.aggregate(c.shift, ours_id, c.cls)) is None else why_missing(base, c.shift, context, lookup))
                else:
                    cells.append(Cell(format_diff(*d), "ours"))
            cells.append(paper_cell(row.value(c.id)))
        rows.append(tuple(cells))
    where = "; ".join(f"{sh}: {_provenance(records, sh)}" for sh in shifts)
    base_names = ", ".join(f"`{mapping[b]}`" for b in dict.fromkeys(bases.values()))
    intro = (f"Target-val IoU %; differences to {base_names} (the {base_label}) are paired by seed. Under \"this pipeline\": "
             f"mean ± half-width of the 95 % interval over the seeds (Student t); {where}. Rows that are runs of "
             "the shift tables name them; nothing is trained twice.")
    return Section(f"table-{table.id}", TITLES.get(table.id, table.id), (intro, Table(tuple(header), tuple(rows))))


def complexity_section(table: PaperTable, lookup: "Lookup", context: dict) -> Section:
    """Parameters (M) of the deployed networks, from the evaluations (the first shift that ran the
    method); FPS is a timing and lives in a benchmark."""
    header = ("method", "#Params M: this pipeline", "#Params M: paper", "FPS: this pipeline", "FPS: paper")
    rows = []
    for row in table.rows:
        ours = TABLE_ROWS[table.id][row.method]
        agg = next((lookup.aggregate(sh, ours, "network", "model", "params_m")
                    for sh in context["shifts"] + [s for s, _ in context.get("configured", ())]
                    if lookup.aggregate(sh, ours, "network", "model", "params_m")), None)
        size = Cell(f"{agg['value']:.2f}", "ours") if agg else why_missing(ours, (context["shifts"] or ["day2night"])[0],
                                                                            context, lookup)
        rows.append((Cell(_row_label(row.label)), size, paper_cell(row.value("params_M")), Cell(FPS_NOTE, "blank"),
                     paper_cell(row.value("fps"))))
    intro = ("Parameters of the network each method deploys, at this pipeline's profile (BatchNorm folded into "
             "its convolutions; the paper's networks are at its own scale). The paper measured FPS on a V100.")
    return Section(f"table-{table.id}", TITLES[table.id], (intro, Table(header, tuple(rows))))


def separate_tasks_section(table: PaperTable, lookup: "Lookup", context: dict) -> Section:
    """The two tasks apart, on target val: depth CEE of the DA steps (lower is better), and
    vehicle IoU of segmentation students lifting with a frozen pretrained depth network."""
    header = ("method", "Depth CEE: this pipeline", "Depth CEE: paper", "Segmentation vehicle IoU: this pipeline",
              "Segmentation vehicle IoU: paper")
    rows = []
    for row in table.rows:
        ours = TABLE_ROWS[table.id][row.method]
        agg = lookup.aggregate(table.shift, ours, "depth", "target_val", "depth_cee")
        cee = Cell(f"{agg['value']:.3f}" + ("" if agg["ci95"] is None else f" ± {agg['ci95']:.3f}"), "ours") if agg \
            else why_missing(ours, table.shift, context, lookup)
        seg_method = SEPARATE_SEGMENTATION[row.method]
        seg = format_mean(lookup.aggregate(table.shift, seg_method, "vehicle"))
        seg_cell = Cell(seg, "ours") if seg else why_missing(seg_method, table.shift, context, lookup)
        paper_cee = row.value("depth_cee")
        rows.append((Cell(f"{_row_label(row.label)} = `{ours}`, `{seg_method}`"), cee,
                     Cell("—", "blank") if paper_cee is None else Cell(f"{paper_cee:.2f}", "paper"),
                     seg_cell, paper_cell(row.value("seg_iou"))))
    methods = set(TABLE_ROWS[table.id].values()) | set(SEPARATE_SEGMENTATION.values())
    provenance = _provenance([r for r in lookup_records(lookup) if r["method"] in methods], table.shift)
    intro = (f"Target val, mean ± half-width of the 95 % interval over the seeds; {provenance}. Depth: "
             "cross-entropy against the "
             "LiDAR point-number distribution (lower is better); in the paper's depth column the LiDAR-teacher "
             "supervision is L_dp, so its third row is Depth-Supv DA here. Segmentation: vehicle IoU % of students "
             "that lift with the depth of a pretrained depth network (`depth_net`: the camera encoder trained on "
             "source with L_dp alone), frozen, so that the rows differ only after depth: source only, + D1 + D2, "
             "+ D1 + D2 + L_T (here the LiDAR-teacher supervision is L_T). All three use the wide augmentation.")
    return Section(f"table-{table.id}", TITLES[table.id], (intro, Table(header, tuple(rows))))


def _with_table(context: dict, table: str) -> str:
    """The tables chosen now and ``table``: the value of ``-S 'tables=[...]'`` that adds it."""
    return ",".join(dict.fromkeys([*context.get("tables", ["main"]), table]))


def density_section(lookup: "Lookup", context: dict) -> Section:
    """Target-val IoU against the number of aggregated LiDAR sweeps (table lidar_density): the
    numbers of the figure ``lidar-density.png``."""
    density = context.get("density")
    title = "LiDAR density: target-val IoU against aggregated sweeps, Day → Night — paper: figure"
    if not density:
        return Section("table-lidar_density", title, (
            f"Not chosen: `python -m dualcross.tables exp-run -S 'tables=[{_with_table(context, 'lidar_density')}]'` "
            "builds a cache per "
            "sweep count (1-5), its teachers and the four methods' students. The paper gives this ablation as a "
            "figure only, so there are no paper numbers to set beside ours.",))
    shift, sweeps = density["shift"], density["sweeps"]
    header = ("method", "class") + tuple(f"{k} sweeps: this pipeline" for k in sweeps)
    rows = []
    for method in density["methods"]:
        for cls in ("vehicle", "road", "lane"):
            cells = [Cell(method_label(method)), Cell(cls)]
            for k in sweeps:
                name = density_method(method, k, density["default"])
                text = format_mean(lookup.aggregate(shift, name, cls))
                cells.append(Cell(text, "ours") if text else Cell(
                    "not run yet: `" + repro_command([f"evaluate@{shift}-{method}-{seed}"
                                                      f"{'' if k == density['default'] else f'-sweeps{k}'}"
                                                      for seed in context["seeds"]]) + "`", "not_run"))
            rows.append(tuple(cells))
    intro = (f"Target-val IoU %, mean ± half-width of the 95 % interval over the seeds, with the LiDAR of 1-5 "
             f"aggregated sweeps in training (teachers, L_dp, the input-fusion paint) and for the LiDAR teacher on the "
             f"target; {density['default']} sweeps is `depth_gt.nsweeps`, the main runs. Figure: "
             "`reports/figures/lidar-density.png`. The paper gives this ablation as a figure only.")
    return Section("table-lidar_density", title, (intro, Table(header, tuple(rows))))


DET_TITLES = {"detection_msds": "3D detection under modality + domain shift, Singapore → Boston — paper: appendix",
              "detection_ms": "3D detection under modality shift only, nuScenes train → val — paper: appendix"}
DET_SPEED_NOTE = ("ms per frame is a timing, never a pipeline output: `python -m benchmarks.complexity --detection` "
                  "measures every detector side by side on this machine (the paper: DualCross 42 ms, MonoDistill "
                  "80 ms per frame, on its GPU)")


def detection_section(table: PaperTable, lookup: "Lookup", context: dict) -> Section:
    """A detection table: mAP and NDS (%) of the camera detectors scored by the devkit's
    DetectionEval, mean ± ci95 over the seeds, beside the paper's."""
    from dualcross.tables import DETECTION_TABLES, PROFILE_ENCODER, det_key
    spec = DETECTION_TABLES[table.id]
    chosen = table.id in context.get("det_tables", ())
    seeds = context["seeds"]
    split = "source_val" if spec.shift == "nuscenes_trainval" else "target_val"
    header = ("method", "run: this pipeline") + tuple(h for m in DET_METRICS for h in (f"{m}: this pipeline",
                                                                                      f"{m}: paper"))
    rows = []
    for row in table.rows:
        paper = [paper_cell(row.value(m)) for m in DET_METRICS]
        if row.method in (spec.not_run or {}):
            cell = Cell(f"not run: {spec.not_run[row.method]}", "not_implemented")
            rows.append((Cell(_row_label(row.label)), Cell("—", "blank"), cell, paper[0], cell, paper[1]))
            continue
        r = spec.rows[row.method]
        name = det_method(r.method, r.encoder, r.encoder == PROFILE_ENCODER)
        run = f"`{r.method}`" + ("" if r.encoder == PROFILE_ENCODER else f", {r.encoder} trunk")
        cells = [Cell(_row_label(row.label)), Cell(run)]
        for m, p in zip(DET_METRICS, paper):
            agg = lookup.aggregate(spec.shift, name, "all", split, m)
            ran = {s for s in seeds if s in lookup.seeds(spec.shift, name, "all", split, m)}
            if agg is not None:
                text = format_mean(agg)
                missing = [s for s in seeds if s not in ran]
                if missing:
                    text += (f"; n = {len(ran)} of {len(seeds)}, not run yet: `"
                             + repro_command([f"evaluate_det@{det_key(spec.shift, r, s)}" for s in missing]) + "`")
                cells.append(Cell(text, "ours"))
            elif not chosen:
                cells.append(Cell(f"not chosen: table `{table.id}`", "not_configured"))
            else:
                cells.append(Cell("not run yet: `" + repro_command(
                    [f"evaluate_det@{det_key(spec.shift, r, s)}" for s in seeds]) + "`", "not_run"))
            cells.append(p)
        rows.append(tuple(cells))
    errors = []
    for row in table.rows:
        if row.method in (spec.not_run or {}):
            continue
        r = spec.rows[row.method]
        name = det_method(r.method, r.encoder, r.encoder == PROFILE_ENCODER)
        values = [format_mean(lookup.aggregate(spec.shift, name, "all", split, e), 2) for e in DET_ERRORS]
        if any(values):
            errors.append((Cell(_row_label(row.label)),) + tuple(Cell(v or "—", "ours" if v else "blank") for v in values))
    where = "target val (Boston)" if split == "target_val" else "nuScenes val (no domain shift)"
    intro = (f"mAP and NDS % of the nuScenes devkit's `DetectionEval` (detection_cvpr_2019) on {where}, "
             f"mean ± half-width of the 95 % interval over the seeds (Student t); "
             f"{_provenance([r for r in lookup_records(lookup) if r['method'].startswith('det:')], spec.shift)}. "
             "mAP and NDS average over all ten nuScenes classes, as the devkit defines them; the synthetic world "
             "has no traffic cones or barriers, so its mAP is at most 80. " + DET_SPEED_NOTE + ".")
    blocks: tuple = (intro, Table(header, tuple(rows)))
    if errors:
        blocks += ("True-positive errors (the devkit's mATE m, mASE 1 - IoU, mAOE rad, mAVE m/s, mAAE 1 - accuracy; "
                   "lower is better):", Table(("method",) + tuple(f"{e}: this pipeline" for e in DET_ERRORS),
                                              tuple(errors)))
    return Section(f"table-{table.id}", DET_TITLES[table.id], blocks)


def lookup_records(lookup: "Lookup") -> list[dict]:
    """The per-seed records a Lookup holds (for the provenance line)."""
    return [{"shift": k[0], "method": k[1], "seed": seed, "profile": lookup.profiles.get(k[:2], ("?", "?"))[0],
             "dataset": lookup.profiles.get(k[:2], ("?", "?"))[1]}
            for k, by_seed in lookup.per_seed.items() for seed in by_seed]


def dial_section(lookup: "Lookup", context: dict) -> Section:
    """Target-val IoU against the severity of night and of rain (table severity_dial): the numbers
    of the figure ``severity-dial.png``."""
    from dualcross.tables import severity_tag
    title = "The domain-shift dial: target-val IoU against the severity of night and of rain — beyond the paper"
    dial = context.get("dial")
    if not dial:
        return Section("table-severity_dial", title, (
            f"Not chosen: `python -m dualcross.tables exp-run -S 'tables=[{_with_table(context, 'severity_dial')}]'` "
            "renders the target "
            "domain (night, rain) at severities 0, 0.25, 0.5 and 0.75, retrains the DA students on each and "
            "evaluates LSS, Vanilla DA and DualCross on each. No paper has these numbers.",))
    severities = sorted(set(dial["severities"]) | set(dial["main"].values()))
    low = min(severities)
    base = "lss" if "lss" in dial["methods"] else dial["methods"][0]   # source only: the row the others are read against
    header = (("shift", "method", "class") + tuple(f"severity {v:g}: this pipeline" for v in severities)
              + (f"main world − severity {low:g}: this pipeline",
                 f"that change − {method_label(base)}'s: this pipeline"))
    rows = []

    def change(shift: str, method: str, cls: str) -> dict[int, float]:
        """{seed: IoU in the main world − IoU at the lowest severity} (the same seed's runs)."""
        at_main = lookup.seeds(shift, method, cls)
        at_low = lookup.seeds(shift, f"{method}@{severity_tag(shift, low)}", cls)
        return {s: at_main[s] - at_low[s] for s in sorted(set(at_main) & set(at_low))}

    def diff_cell(values: list[float]) -> Cell:
        if not values:
            return Cell("—", "blank")
        return Cell(format_diff(*mean_ci(values), len(values)), "ours")

    for shift in dial["shifts"]:
        for method in dial["methods"]:
            for cls in ("vehicle", "road", "lane"):
                cells = [Cell(SHIFT_NAMES.get(shift, shift)), Cell(method_label(method)), Cell(cls)]
                for v in severities:
                    main = v == dial["main"][shift]
                    name = method if main else f"{method}@{severity_tag(shift, v)}"
                    text = format_mean(lookup.aggregate(shift, name, cls))
                    if text:
                        cells.append(Cell(text, "ours"))
                    elif v in dial["severities"] or main:
                        tail = "" if main else f"-{severity_tag(shift, v)}"
                        cells.append(Cell("not run yet: `" + repro_command(
                            [f"evaluate@{shift}-{method}-{seed}{tail}" for seed in context["seeds"]]) + "`", "not_run"))
                    else:
                        cells.append(Cell("—", "blank"))
                ours, source_only = change(shift, method, cls), change(shift, base, cls)
                cells.append(diff_cell(list(ours.values())))
                cells.append(Cell("—", "blank") if method == base else
                              diff_cell([ours[s] - source_only[s] for s in ours if s in source_only]))
                rows.append(tuple(cells))
    intro = ("Target-val IoU %, mean ± half-width of the 95 % interval over the seeds, with the target domain "
             "rendered at each severity (`world.illumination.severity` for night, `world.weather.severity` for "
             "rain; 0: rendered as day / dry, the same scenes); the main world's severity is the main runs. Only the "
             "target images change: the teachers and LSS are the main runs, Vanilla DA and DualCross are retrained "
             f"per severity. The last two columns are paired by seed: what the shift costs a method (its IoU in the "
             f"main world minus at severity {low:g}), and that cost minus {method_label(base)}'s (above 0: the method "
             f"loses less than {method_label(base)}). Figure: `reports/figures/severity-dial.png`.")
    return Section("table-severity_dial", title, (intro, Table(header, tuple(rows))))


def gap_blocks(lookup: "Lookup", shift: str, classes: list[str], context: dict) -> tuple[str | Table, ...]:
    """Source val beside target val (the domain gap) of every configured method on a shift."""
    methods = list(context["methods"])
    if not methods:
        return ()
    labels = {c: c.capitalize() for c in classes}
    header = ("method",) + tuple(h for c in classes for h in (f"{labels[c]}: this pipeline, source val",
                                                               f"{labels[c]}: this pipeline, target val"))
    rows = []
    for m in methods:
        cells = [Cell(method_label(m))]
        for c in classes:
            cells += [ours_cell(lookup, shift, m, c, context, "source_val"), ours_cell(lookup, shift, m, c, context)]
        rows.append(tuple(cells))
    intro = ("Domain gap of this pipeline's runs: IoU % on source val and on target val, mean ± half-width of "
             "the 95 % interval over the seeds.")
    return (intro, Table(header, tuple(rows)))


def intro(context: dict) -> tuple[str, str]:
    """The document's opening paragraphs: where the numbers come from and what an empty cell says;
    the command of a "not chosen" cell is given here once, with the tables chosen now."""
    return (
        "Every number under \"this pipeline\" comes from runs of this pipeline (`reports/results.json`, per "
        "seed and aggregated); numbers under \"paper\" are transcribed once in `dualcross/report/paper_tables.yaml`. "
        "The claims these numbers test are in `reports/claims.md`.",
        "Empty cells of this pipeline say why and what fills them: **not implemented**: no such method in "
        "`dualcross.train.methods` yet; **not configured**: the method or shift is not in `methods` / `shifts` of "
        "params.yaml, add it and run `dvc repro`; **not chosen: table `<table>`**: an ablation table's run, "
        "built when `tables` lists that table: `python -m dualcross.tables exp-run -S "
        f"'tables=[{_with_table(context, '<table>')}]'`; **not run yet**: configured, but its evaluation's metrics file is "
        "missing, the cell gives the `dvc repro pipelines/evaluate/<shift>-<seed>/dvc.yaml:evaluate@<shift>-<method>-<seed>` command. A \"—\" under \"paper\" "
        "means the paper has no such row.",
    )


def build_tables(records: list[dict], context: dict) -> Document:
    """The tables of tables.md and index.html (module docstring)."""
    tables = load_paper_tables()
    lookup = Lookup(records)
    sections = []
    for tid in SHIFT_TABLES:
        table = tables[tid]
        section = table_section(table, lookup, records, tid, context)
        if tid in context["shifts"]:
            classes = [c.cls for c in table.columns if c.metric == "iou"]
            section = Section(section.id, section.title,
                              section.blocks + gap_blocks(lookup, tid, classes, context))
        sections.append(section)
    sections.append(table_section(tables["mixed_domain"], lookup, records, MIXED_SHIFT, context, extra_rows=False,
                                  steps_column=True))
    for tid in DIFF_TABLES:
        sections.append(diff_table_section(tables[tid], lookup, records, context))
    for tid in VARIANT_TABLES:
        sections.append(table_section(tables[tid], lookup, records, tables[tid].shift, context, extra_rows=False))
    sections.append(separate_tasks_section(tables["separate_tasks"], lookup, context))
    sections.append(complexity_section(tables["complexity"], lookup, context))
    sections.append(density_section(lookup, context))
    sections.append(dial_section(lookup, context))
    for tid in DET_TITLES:
        sections.append(detection_section(tables[tid], lookup, context))
    return Document("DualCross: this pipeline's numbers beside the paper's", intro(context), tuple(sections))


def _md_cell(text: str) -> str:
    return text.replace("|", "\\|")


def render_markdown(doc: Document) -> str:
    parts = [f"# {doc.title}", ""]
    for p in doc.intro:
        parts += [p, ""]
    for section in doc.sections:
        parts += [f"### {section.title}", ""]
        for block in section.blocks:
            if isinstance(block, Table):
                parts.append("| " + " | ".join(_md_cell(h) for h in block.header) + " |")
                parts.append("|" + "---|" * len(block.header))
                for row in block.rows:
                    parts.append("| " + " | ".join(_md_cell(c.text) for c in row) + " |")
            else:
                parts.append(block)
            parts.append("")
    return "\n".join(parts)


def render(records: list[dict], context: dict) -> str:
    """tables.md."""
    return render_markdown(build_tables(records, context))


# --------------------------------------------------------------------------------------------
# Headline metrics (metrics/headline.json)
# --------------------------------------------------------------------------------------------

def headline(records: list[dict], context: dict) -> dict:
    """Target-val mean IoU % per shift and method, and DualCross - LSS (module docstring)."""
    lookup = Lookup(records)
    out: dict[str, dict] = {}
    for shift in context["shifts"]:
        classes = sorted({r["class"] for r in records if r["shift"] == shift and r["split"] == "target_val"
                          and r["metric"] == "iou"})
        entry: dict[str, float] = {}
        means: dict[str, float] = {}
        for method in context["methods"]:
            values = [a["value"] for c in classes if (a := lookup.aggregate(shift, method, c)) is not None]
            if not values:
                continue
            means[method] = sum(values) / len(values)
            entry[method] = round(means[method], 1)
        if "dualcross" in means and "lss" in means:
            entry["gain"] = round(means["dualcross"] - means["lss"], 1)
        if entry:
            out[shift] = entry
    return out


# --------------------------------------------------------------------------------------------
# Digests (the page's header)
# --------------------------------------------------------------------------------------------

def params_digest(values: dict) -> str:
    """sha256 of the resolved params the report reads, serialised as dualcross.stage_params writes
    them: equal to ``sha256sum data/params/report.json``."""
    text = json.dumps(values, indent=1, sort_keys=True, allow_nan=False) + "\n"
    return hashlib.sha256(text.encode()).hexdigest()


def metrics_digest(files: list[Path]) -> str:
    """sha256 of the ``sha256sum`` listing ("<hex>  <file name>" lines) of the evaluation files
    that exist, sorted by file name."""
    present = sorted((Path(f) for f in files if Path(f).is_file()), key=lambda f: f.name)
    lines = [f"{hashlib.sha256(f.read_bytes()).hexdigest()}  {f.name}\n" for f in present]
    return hashlib.sha256("".join(lines).encode()).hexdigest()


# --------------------------------------------------------------------------------------------
# Writing everything
# --------------------------------------------------------------------------------------------

@dataclass
class Report:
    """What write_report wrote: the records, the evaluation files it did not find, its outputs."""

    records: list[dict]
    missing: list[Path]
    outputs: dict[str, Path]
    figures: list[Path]
    notes: list[str]


def _write_json(path: Path, value) -> None:
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(json.dumps(value, indent=1, allow_nan=False) + "\n")


def write_report(metric_files: list[Path], out_dir: Path, context: dict, *, headline_path: Path | None = None,
                 curves: Path | None = None, pictures: Path | None = None,
                 aliases: dict[str, str] | None = None, det_files: dict[Path, str] | None = None) -> Report:
    """Write results.json, tables.md, the claims (dualcross.report.claims), the figures
    (dualcross.report.figures) and index.html (dualcross.report.page) under ``out_dir``, and the
    headline metrics to ``headline_path`` when given.

    ``context``: {"shifts", "methods", "seeds"} of the params, and for the page's header
    "profile", "dataset" and "params_digest". An evaluation file that does not exist yet is left
    out (its cells say "not run yet"); ``curves`` is the folder of the students' loss CSVs and
    ``pictures`` the folder of the evaluation folders (None: those parts of the page say so).
    ``det_files``: the detection evaluations' metrics files and their record names
    (records_from_det_metrics); a missing one is left out as well.
    """
    from dualcross.report import figures as figs
    from dualcross.report.claims import evaluate_claims, render_claims
    from dualcross.report.page import render_page

    out_dir = Path(out_dir)
    det_files = dict(det_files or {})
    missing = [Path(f) for f in [*metric_files, *det_files] if not Path(f).is_file()]
    per_seed = collect([f for f in metric_files if Path(f).is_file()], aliases) + collect_detection(det_files)
    records = per_seed + aggregate(per_seed)
    out_dir.mkdir(parents=True, exist_ok=True)
    outputs = {"results": out_dir / "results.json", "tables": out_dir / "tables.md",
               "claims": out_dir / "claims.md", "claims_json": out_dir / "claims.json",
               "page": out_dir / "index.html", "figures": out_dir / "figures"}
    (out_dir / "results.json").write_text(json.dumps(stored(records), indent=1, allow_nan=False))
    doc = build_tables(records, context)
    (out_dir / "tables.md").write_text(render_markdown(doc))
    claims = evaluate_claims(Lookup(records), context)
    (out_dir / "claims.json").write_text(json.dumps(claims, indent=1, allow_nan=False))
    (out_dir / "claims.md").write_text(render_claims(claims, context))
    if headline_path is not None:
        _write_json(Path(headline_path), headline(records, context))
        outputs["headline"] = Path(headline_path)

    shown = figs.write_figures(records, context, out_dir / "figures", curves)
    shown_pictures = figs.pick_pictures(context, pictures, out_dir / "figures")
    all_files = [*metric_files, *det_files]
    ctx = {**context, "metrics_digest": metrics_digest(all_files),
           "evaluations": len(all_files) - len(missing), "evaluations_configured": len(all_files)}
    (out_dir / "index.html").write_text(render_page(doc, claims, ctx, shown, shown_pictures))
    written = [s.path for entries in shown.values() for s in entries if s.path is not None]
    notes = [s.caption for entries in shown.values() for s in entries if s.path is None]
    return Report(records, missing, outputs, written, notes)
