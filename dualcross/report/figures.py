"""The report's figures (``reports/figures/``) and the evaluation pictures the results page shows.

* ``loss-<shift>.png``: the training curves of the shift's configured methods, overlaid, from the
  students' loss CSVs (``plots/student/<shift>-<method>-<seed>.csv``): left the ``loss`` column
  (the method's whole objective, so the DA methods' sum holds their domain terms), right ``L_GT``
  (the segmentation term every method shares, the comparable one); a line is the mean over the
  seeds at the steps all of them logged and the band their min-max.
* ``iou-<shift>.png``: target-val IoU % per class, one bar per method (the mean over the seeds)
  with its 95 % interval as the error bar, and the paper's number as a black diamond where the
  paper has one (dualcross/report/paper_tables.yaml).
* ``severity-dial.png`` (table ``severity_dial``): target-val IoU against the severity of night
  and of rain; ``picture-dial-<shift>-<method>-<seed>.jpg``: one target-val sample's evaluation
  picture at each severity, stacked, for LSS and DualCross (``pick_dial_pictures``).

A figure whose inputs are missing is not drawn; the page says why instead. Each method keeps its
colour in every figure. The bytes are a function of the inputs only: Agg, a fixed size and dpi,
Matplotlib's default style whatever a local matplotlibrc says, and no "Software" tag.
"""
from __future__ import annotations

import csv
import math
from contextlib import contextmanager
from dataclasses import dataclass
from pathlib import Path

from dualcross.report.paper import load_paper_tables
from dualcross.tables import repro_command
from dualcross.report.results import (
    SHIFT_NAMES, TABLE_ROWS, TITLES, Lookup, method_label,
)

DPI = 100
COLOURS = {  # tab10, DualCross in red
    "lss": "#1f77b4", "wide_aug": "#ff7f0e", "vanilla_da": "#2ca02c", "dualcross": "#d62728",
    "depth_supv_da": "#9467bd", "input_fusion_teacher": "#8c564b", "bn_adapt": "#e377c2",
    "target_supervised": "#7f7f7f", "lidar_teacher_on_target": "#bcbd22", "progressive_da": "#17becf",
}
CLASS_ORDER = {"vehicle": 0, "road": 1, "lane": 2}


def colour(method: str) -> str:
    return COLOURS.get(method, "#17becf")


@dataclass(frozen=True)
class Shown:
    """A figure or picture for the page: ``path`` with its caption, or None and a note saying why not."""

    kind: str           # "loss" | "iou" | "picture"
    shift: str
    path: Path | None
    caption: str


def _save(fig, path: Path) -> Path:
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=DPI, format="png", metadata={"Software": None})
    return path


@contextmanager
def default_style():
    """Matplotlib's default style, whatever a local matplotlibrc or style says (restored after)."""
    import matplotlib
    with matplotlib.rc_context():
        matplotlib.rcdefaults()
        yield


# --------------------------------------------------------------------------------------------
# Loss curves
# --------------------------------------------------------------------------------------------

def read_curve(path: Path) -> dict[str, dict[int, float]]:
    """{column: {step: value}} of a loss CSV (empty cells and non-finite values left out)."""
    out: dict[str, dict[int, float]] = {}
    with open(path, newline="") as fh:
        for row in csv.DictReader(fh):
            step = int(float(row["step"]))
            for key, value in row.items():
                if key == "step" or value in (None, ""):
                    continue
                v = float(value)
                if math.isfinite(v):
                    out.setdefault(key, {})[step] = v
    return out


def seed_band(curves: list[dict[int, float]]) -> tuple[list[int], list[float], list[float], list[float]]:
    """Steps every curve has, and the mean, min and max over the curves there."""
    steps = sorted(set.intersection(*(set(c) for c in curves))) if curves else []
    mean = [sum(c[s] for c in curves) / len(curves) for s in steps]
    return steps, mean, [min(c[s] for c in curves) for s in steps], [max(c[s] for c in curves) for s in steps]


def loss_figure(shift: str, context: dict, curves: Path | None, out: Path) -> Shown:
    name = SHIFT_NAMES.get(shift, shift)
    if curves is None:
        return Shown("loss", shift, None, f"No loss curves of {name}: the report was run without `--curves`.")
    data: dict[str, dict[str, list[dict[int, float]]]] = {}
    without = []
    for method in context["methods"]:
        per_column: dict[str, list[dict[int, float]]] = {}
        for seed in context["seeds"]:
            path = Path(curves) / f"{shift}-{method}-{seed}.csv"
            if not path.is_file():
                continue
            for column, values in read_curve(path).items():
                if values:
                    per_column.setdefault(column, []).append(values)
        if per_column.get("loss"):
            data[method] = per_column
        else:
            without.append(method)
    if not data:
        return Shown("loss", shift, None,
                     f"No loss curves of {name}: no `{shift}-<method>-<seed>.csv` with rows in the curves "
                     f"folder; run its students (`{repro_command([f'student@{shift}-*'])}`).")
    with default_style():
        from matplotlib.figure import Figure
        fig = Figure(figsize=(13, 5.2), dpi=DPI, layout="constrained")
        panels = [("loss", "loss: the method's whole objective")]
        if any(d.get("L_GT") for d in data.values()):
            panels.append(("L_GT", "L_GT: the BEV segmentation term, comparable across methods"))
        axes = fig.subplots(1, len(panels), squeeze=False)[0]
        for ax, (column, title) in zip(axes, panels):
            for method, per_column in data.items():
                runs = per_column.get(column)
                if not runs:
                    continue
                steps, mean, lo, hi = seed_band(runs)
                if not steps:
                    continue
                c = colour(method)
                ax.fill_between(steps, lo, hi, color=c, alpha=0.15, linewidth=0)
                ax.plot(steps, mean, color=c, linewidth=2.4 if method == "dualcross" else 1.4,
                        label=f"{method_label(method)}, n = {len(runs)}")
            ax.set_title(title, fontsize=11)
            ax.set_xlabel("training step")
            ax.set_ylabel(column)
            ax.grid(True, alpha=0.3)
        handles, labels = axes[0].get_legend_handles_labels()
        fig.legend(handles, labels, loc="outside lower center", ncol=min(5, len(labels)), fontsize=9,
                   frameon=False)
        fig.suptitle(f"{name}: training loss, mean over seeds with the min–max band", fontsize=12)
        path = _save(fig, out / f"loss-{shift}.png")
    caption = (f"{name}: training loss of each method, mean over seeds, band = min to max over the seeds. "
               "Left the whole objective (the domain-adaptation methods' sum includes their domain terms), "
               "right L_GT alone.")
    if without:
        caption += (" No training curve: " + ", ".join(method_label(m) for m in without)
                    + " (an evaluated teacher has none of its own; the teachers' curves are in `plots/teacher/`).")
    return Shown("loss", shift, path, caption)


# --------------------------------------------------------------------------------------------
# IoU bars
# --------------------------------------------------------------------------------------------

def paper_values(shift: str) -> tuple[dict[tuple[str, str], float], str]:
    """{(our method, class): the paper's target-val IoU %} of a shift's table, and its name."""
    tables = load_paper_tables()
    if shift not in tables:
        return {}, ""
    table = tables[shift]
    mapping = TABLE_ROWS.get(shift, {})
    out = {}
    for row in table.rows:
        for c in table.columns:
            if c.metric == "iou" and c.cls is not None and row.value(c.id) is not None:
                out[(mapping.get(row.method, row.method), c.cls)] = row.value(c.id)
    title = TITLES.get(shift, "")
    return out, title.split("— paper: ", 1)[1] if "— paper: " in title else "the paper"


def iou_figure(shift: str, records: list[dict], context: dict, out: Path) -> Shown:
    name = SHIFT_NAMES.get(shift, shift)
    lookup = Lookup(records)
    classes = sorted({r["class"] for r in records if r["shift"] == shift and r["split"] == "target_val"
                      and r["metric"] == "iou" and r.get("seed") is None},
                     key=lambda c: (CLASS_ORDER.get(c, 3), c))
    methods = [m for m in context["methods"] if any(lookup.aggregate(shift, m, c) for c in classes)]
    if not methods:
        return Shown("iou", shift, None,
                     f"No IoU chart of {name}: none of its evaluations has run yet "
                     f"(`{repro_command([f'evaluate@{shift}-*'])}`).")
    paper, paper_name = paper_values(shift)
    with default_style():
        from matplotlib.figure import Figure
        from matplotlib.lines import Line2D
        fig = Figure(figsize=(max(8.0, 4.4 * len(classes)), 5.6), dpi=DPI, layout="constrained")
        ax = fig.subplots()
        width = 0.84 / len(methods)
        top = 0.0
        paper_shown = False
        for i, method in enumerate(methods):
            xs, ys, errs = [], [], []
            for k, cls in enumerate(classes):
                agg = lookup.aggregate(shift, method, cls)
                if agg is None:
                    continue
                xs.append(k - 0.42 + width * (i + 0.5))
                ys.append(agg["value"])
                # one seed: no interval, so no bar (a 0-length bar with caps reads as no spread)
                errs.append(float("nan") if agg["ci95"] is None else agg["ci95"])
                top = max(top, agg["value"] + (agg["ci95"] or 0.0))
                if (method, cls) in paper:
                    v = paper[(method, cls)]
                    ax.plot([xs[-1]], [v], marker="D", markersize=6, color="black", markeredgecolor="white",
                            linestyle="none", zorder=4)
                    top = max(top, v)
                    paper_shown = True
            n = max((lookup.aggregate(shift, method, c) or {}).get("n", 0) for c in classes)
            ax.bar(xs, ys, width * 0.92, yerr=errs, capsize=2, color=colour(method),
                   error_kw={"elinewidth": 1, "ecolor": "#333333"}, label=f"{method_label(method)}, n = {n}")
        ax.set_xticks(range(len(classes)), [c for c in classes], fontsize=11)
        ax.set_xlim(-0.5, len(classes) - 0.5)
        ax.set_ylim(0, max(1.0, top) * 1.08)
        ax.set_ylabel("target-val IoU %")
        ax.grid(True, axis="y", alpha=0.3)
        handles, labels = ax.get_legend_handles_labels()
        if paper_shown:
            handles.append(Line2D([], [], marker="D", color="black", markeredgecolor="white", linestyle="none"))
            labels.append(f"paper, {paper_name}")
        fig.legend(handles, labels, loc="outside lower center", ncol=min(5 if len(classes) > 1 else 3, len(labels)),
                   fontsize=9, frameon=False)
        fig.suptitle(f"{name}: target-val IoU %, mean over seeds, error bar = 95 % interval", fontsize=12)
        path = _save(fig, out / f"iou-{shift}.png")
    caption = (f"{name}: target-val IoU % per class and method, the mean over seeds with its 95 % interval "
               "(Student t; no bar for one seed)")
    caption += (f"; black diamonds: the paper's numbers, {paper_name}." if paper_shown
                else "; the paper has no numbers here.")
    return Shown("iou", shift, path, caption)


def write_figures(records: list[dict], context: dict, out: Path, curves: Path | None) -> dict[str, list[Shown]]:
    """{shift: [loss figure, IoU figure]} of every configured shift (module docstring)."""
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    wanted = {f"{kind}-{shift}.png" for shift in context["shifts"] for kind in ("loss", "iou")}
    wanted |= {"lidar-density.png"} if context.get("density") else set()
    wanted |= {"severity-dial.png"} if context.get("dial") else set()
    for stale in sorted(out.glob("*.png")):       # the folder holds this run's figures only
        if stale.name not in wanted:
            stale.unlink()
    for stale in sorted(out.glob("picture-*.jpg")):   # pick_pictures writes this run's
        stale.unlink()
    shown = {}
    for shift in context["shifts"]:
        shown[shift] = [loss_figure(shift, context, curves, out), iou_figure(shift, records, context, out)]
        for s in shown[shift]:
            if s.path is None:
                (out / f"{s.kind}-{shift}.png").unlink(missing_ok=True)
    if context.get("density"):
        shown["lidar_density"] = [density_figure(records, context, out)]
    if context.get("dial"):
        shown["severity_dial"] = [dial_figure(records, context, out)]
    return shown


def dial_points(lookup: Lookup, dial: dict, shift: str, method: str, cls: str) -> list[tuple[float, dict]]:
    """(severity, aggregate record) of a method on a shift and class along the dial: the dial's
    severities, then the main world's (the main runs)."""
    from dualcross.tables import severity_tag
    pts = [(sev, lookup.aggregate(shift, f"{method}@{severity_tag(shift, sev)}", cls)) for sev in dial["severities"]]
    pts.append((dial["main"][shift], lookup.aggregate(shift, method, cls)))
    return [(sev, a) for sev, a in sorted(pts, key=lambda p: p[0]) if a]


def dial_figure(records: list[dict], context: dict, out: Path) -> Shown:
    """Target-val IoU % against the severity of night (day→night) and of rain (dry→rain): a row
    per shift, a panel per class, a line per method with the 95 % interval over seeds as error
    bars (table severity_dial)."""
    dial = context["dial"]
    lookup = Lookup(records)
    shifts = dial["shifts"]
    if not any(dial_points(lookup, dial, sh, m, c) for sh in shifts for m in dial["methods"]
               for c in ("vehicle", "road", "lane")):
        (out / "severity-dial.png").unlink(missing_ok=True)
        return Shown("dial", "severity_dial", None, "No severity-dial figure: none of its evaluations has run yet "
                     f"(`{repro_command(['evaluate@*-night*', 'evaluate@*-rain*'])}` and the "
                     "main runs).")
    with default_style():
        from matplotlib.figure import Figure
        fig = Figure(figsize=(13.0, 4.2 * len(shifts) + 0.6), dpi=DPI, layout="constrained")
        axes = fig.subplots(len(shifts), 3, squeeze=False)
        for row, shift in zip(axes, shifts):
            factor = "night" if shift == "day2night" else "rain"
            for ax, cls in zip(row, ("vehicle", "road", "lane")):
                top = 1.0
                for i, method in enumerate(dial["methods"]):
                    pts = dial_points(lookup, dial, shift, method, cls)
                    if not pts:
                        continue
                    top = max([top] + [a["value"] + (a["ci95"] or 0.0) for _, a in pts])
                    ax.errorbar([sev + 0.012 * (i - 1) for sev, _ in pts], [a["value"] for _, a in pts],
                                yerr=[a["ci95"] or 0.0 for _, a in pts], marker="o", capsize=3, color=colour(method),
                                label=method_label(method))
                ax.set_title(f"{SHIFT_NAMES.get(shift, shift)}, {cls}")
                ax.set_ylim(0, top * 1.1)
                ticks = sorted(set(dial["severities"]) | {dial["main"][shift]})
                ax.set_xticks(ticks)
                ax.set_xlim(min(ticks) - 0.06, max(ticks) + 0.06)
                ax.set_xlabel(f"{factor} severity (0: rendered as {'day' if factor == 'night' else 'dry'}; "
                              f"{dial['main'][shift]:g}: the main world)")
                ax.grid(True, alpha=0.3)
            row[0].set_ylabel("target-val IoU %")
        handles, labels = axes[0][0].get_legend_handles_labels()
        fig.legend(handles, labels, loc="outside lower center", ncol=max(1, len(labels)), fontsize=9, frameon=False)
        fig.suptitle("The domain-shift dial: target-val IoU % against the severity of the shift, mean over seeds, "
                     "error bar = 95 % interval", fontsize=12)
        path = _save(fig, out / "severity-dial.png")
    return Shown("dial", "severity_dial", path,
                 "Target-val IoU % of LSS, Vanilla DA and DualCross as the target domain's night (rain) goes from "
                 "none to the main world's; only the target images change, so the teachers and the source-only "
                 "students are shared and the DA students are retrained per severity.")


def density_figure(records: list[dict], context: dict, out: Path) -> Shown:
    """Target-val IoU % against aggregated LiDAR sweeps, one panel per class, a line per method
    with the 95 % interval over seeds as error bars (table lidar_density)."""
    from dualcross.report.results import density_method
    density = context["density"]
    lookup = Lookup(records)
    shift, sweeps = density["shift"], density["sweeps"]
    found = [(m, c) for m in density["methods"] for c in ("vehicle", "road", "lane")
             if any(lookup.aggregate(shift, density_method(m, k, density["default"]), c) for k in sweeps)]
    if not found:
        (out / "lidar-density.png").unlink(missing_ok=True)
        return Shown("density", "lidar_density", None,
                     "No LiDAR-density figure: none of its evaluations has run yet "
                     f"(`{repro_command([f'evaluate@{shift}-*-sweeps*'])}` and the main runs).")
    with default_style():
        from matplotlib.figure import Figure
        fig = Figure(figsize=(13.0, 4.6), dpi=DPI, layout="constrained")
        axes = fig.subplots(1, 3, sharex=True)
        for ax, cls in zip(axes, ("vehicle", "road", "lane")):
            top = 1.0
            for i, method in enumerate(density["methods"]):
                pts = [(k, lookup.aggregate(shift, density_method(method, k, density["default"]), cls)) for k in sweeps]
                pts = [(k + 0.06 * (i - 1.5), a) for k, a in pts if a]
                if not pts:
                    continue
                top = max([top] + [a["value"] + (a["ci95"] or 0.0) for _, a in pts])
                ax.errorbar([k for k, _ in pts], [a["value"] for _, a in pts], yerr=[a["ci95"] or 0.0 for _, a in pts],
                            marker="o", capsize=3, color=colour(method), label=method_label(method))
            ax.set_title(cls)
            ax.set_ylim(0, top * 1.1)
            ax.set_xticks(sweeps)
            ax.set_xlabel("aggregated LiDAR sweeps")
            ax.grid(True, alpha=0.3)
        axes[0].set_ylabel("target-val IoU %")
        handles, labels = axes[0].get_legend_handles_labels()
        fig.legend(handles, labels, loc="outside lower center", ncol=len(labels), fontsize=9, frameon=False)
        fig.suptitle(f"{SHIFT_NAMES.get(shift, shift)}: target-val IoU % against LiDAR density, mean over seeds, "
                     "error bar = 95 % interval", fontsize=12)
        path = _save(fig, out / "lidar-density.png")
    return Shown("density", "lidar_density", path,
                 f"{SHIFT_NAMES.get(shift, shift)}: target-val IoU % of DualCross, the input-fusion teacher, "
                 "Depth-Supv DA and the LiDAR teacher on the target, trained and (the teacher) evaluated with 1-5 "
                 f"aggregated sweeps; {density['default']} sweeps are the main runs.")


# --------------------------------------------------------------------------------------------
# Evaluation pictures
# --------------------------------------------------------------------------------------------

PICTURES = (("dualcross", 2), ("lss", 1))   # method, how many of its first pictures


JPEG_QUALITY = 88   # the pictures as JPEG copies: ~8x smaller than the evaluation's PNGs in the page


def jpeg_copy(source: Path, target: Path) -> Path:
    """``source`` (a PNG) re-encoded as a JPEG at ``target`` (deterministic: same bytes in, same out)."""
    import cv2
    image = cv2.imread(str(source), cv2.IMREAD_COLOR)
    if image is None:
        raise ValueError(f"{source}: not a readable picture")
    return write_jpeg(image, target)


def write_jpeg(image_bgr, target: Path) -> Path:
    """A BGR uint8 image as a JPEG of ``JPEG_QUALITY`` at ``target`` (same pixels, same bytes)."""
    import cv2
    ok, data = cv2.imencode(".jpg", image_bgr, [cv2.IMWRITE_JPEG_QUALITY, JPEG_QUALITY])
    target.parent.mkdir(parents=True, exist_ok=True)
    target.write_bytes(data.tobytes())
    return target


def pick_pictures(context: dict, pictures: Path | None, out: Path | None = None) -> dict[str, list[Shown]]:
    """Per configured shift: DualCross's first two prediction pictures and LSS's first (seed 0, or
    the lowest configured seed), sorted by file name, or a note saying why there are none. With
    ``out`` (the figures folder) each is copied there as ``picture-<run>-<k>.jpg`` (the page and
    `dvc plots show` show those copies)."""
    seeds = list(context["seeds"])
    seed = 0 if 0 in seeds else (min(seeds) if seeds else 0)
    shown: dict[str, list[Shown]] = {}
    for shift in context["shifts"]:
        name = SHIFT_NAMES.get(shift, shift)
        entries = []
        for method, count in PICTURES:
            run = f"{shift}-{method}-{seed}"
            if pictures is None:
                entries.append(Shown("picture", shift, None, f"{method_label(method)}: no pictures, the report "
                                     "was run without `--pictures`."))
                continue
            if method not in context["methods"]:
                entries.append(Shown("picture", shift, None, f"{method_label(method)}: not configured, add "
                                     f"`{method}` to `methods` in params.yaml, then `dvc repro`."))
                continue
            folder = Path(pictures) / run / "pictures"
            files = sorted(folder.glob("*.png")) if folder.is_dir() else []
            if not files:
                entries.append(Shown("picture", shift, None, f"{method_label(method)}: no pictures of `{run}` "
                                     f"yet, `{repro_command([f'evaluate@{run}'])}` makes them."))
                continue
            for k, f in enumerate(files[:count]):
                shown_path = f if out is None else jpeg_copy(f, Path(out) / f"picture-{run}-{k}.jpg")
                entries.append(Shown("picture", shift, shown_path, f"{method_label(method)}, seed {seed}, {name}: "
                                     f"target-val sample `{f.stem}` (`{run}/pictures/{f.name}`)."))
        shown[shift] = entries
    shown.update(pick_detection_pictures(context, pictures, out, seed))
    shown.update(pick_dial_pictures(context, pictures, out, seed))
    return shown


DIAL_PICTURE_METHODS = ("lss", "dualcross")   # the dial's strips: source only, and ours
LEGEND_LINE_RGB = (200, 200, 200)             # dualcross.viz.legend_strip's line over the legend
DIAL_BAND = 30                                # px: the severity label above each row of a strip


def legend_top(picture) -> int:
    """The first row of an evaluation picture's legend footer (the grey line that
    ``dualcross.viz.legend_strip`` draws over it), or the picture's height if it has none."""
    import numpy as np
    grey = np.all(picture == LEGEND_LINE_RGB, axis=(1, 2)).nonzero()[0]
    grey = grey[grey > picture.shape[0] // 2]
    return int(grey[-1]) if grey.size else picture.shape[0]


def dial_strip(rows: list[tuple[str, Path]], target: Path) -> Path:
    """The evaluation pictures ``rows`` ((label, PNG)) stacked top to bottom, each under a band
    with its label, as one JPEG at ``target`` (deterministic: same bytes in, same out)."""
    import cv2
    import numpy as np
    from dualcross.viz import BAR_RGB, put_text
    images = []
    for label, path in rows:
        image = cv2.imread(str(path), cv2.IMREAD_COLOR)
        if image is None:
            raise ValueError(f"{path}: not a readable picture")
        images.append((label, image[:, :, ::-1]))             # BGR -> RGB for put_text
    width = max(im.shape[1] for _, im in images)
    blocks = []
    for k, (label, im) in enumerate(images):
        if k < len(images) - 1:      # the legend once, under the last row
            im = im[:legend_top(im)]
        band = np.empty((DIAL_BAND, width, 3), np.uint8)
        band[...] = BAR_RGB
        put_text(band, (6, 5), label, size=16, rgb=(255, 255, 255))
        pad = np.full((im.shape[0], width - im.shape[1], 3), 255, np.uint8)
        blocks += [band, np.concatenate([im, pad], axis=1)]
    return write_jpeg(np.ascontiguousarray(np.concatenate(blocks, axis=0)[:, :, ::-1]), target)


def pick_dial_pictures(context: dict, pictures: Path | None, out: Path | None, seed: int) -> dict[str, list[Shown]]:
    """With the severity dial chosen: per dial shift and method of ``DIAL_PICTURE_METHODS``, the
    same target-val sample through the dial, one row per severity (the main world's from the main
    run), from each evaluation's first picture (seed ``seed``): what the camera sees and what the
    network predicts as night (rain) deepens. With ``out`` the strip is written there as
    ``picture-dial-<shift>-<method>-<seed>.jpg``; without it nothing is drawn (no single file)."""
    from dualcross.tables import DIAL_FACTORS, severity_tag
    dial = context.get("dial")
    if not dial:
        return {}
    entries = []
    for shift in dial["shifts"]:
        factor = DIAL_FACTORS[shift][0]
        main = dial["main"][shift]
        for method in (m for m in DIAL_PICTURE_METHODS if m in dial["methods"]):
            what = f"{method_label(method)}, seed {seed}, {SHIFT_NAMES.get(shift, shift)}"
            if out is None or pictures is None:
                entries.append(Shown("picture", "severity_dial", None, f"{what}: no dial strip, the report was run "
                                     "without `--pictures` or a figures folder."))
                continue
            runs = [(sev, f"{shift}-{method}-{seed}" + ("" if sev == main else f"-{severity_tag(shift, sev)}"))
                    for sev in sorted(set(dial["severities"]) | {main})]
            first = {}
            for sev, run in runs:
                folder = Path(pictures) / run / "pictures"
                files = sorted(folder.glob("*.png")) if folder.is_dir() else []
                if files:
                    first[sev] = files[0]
            # one sample through every row: the main run's first, else the lowest severity's
            name = (first.get(main) or next(iter(first.values()), None))
            rows = [(sev, f"{factor} severity {sev:g}" + (" (the main world)" if sev == main else "") + f": {run}",
                     first[sev].parent / name.name) for sev, run in runs
                    if name is not None and sev in first and (first[sev].parent / name.name).is_file()]
            if len(rows) < 2:
                missing = [f"evaluate@{run}" for sev, run in runs if sev not in first]
                why = (f"`{repro_command(missing)}` makes them" if missing else
                       "their first pictures are of different samples")
                entries.append(Shown("picture", "severity_dial", None, f"{what}: no dial strip yet, fewer than two "
                                     f"of its severities have the sample's picture ({why})."))
                continue
            path = dial_strip([(label, f) for _, label, f in rows],
                              Path(out) / f"picture-dial-{shift}-{method}-{seed}.jpg")
            shown_sevs = ", ".join(f"{sev:g}" for sev, _, _ in rows)
            not_yet = [f"{sev:g}" for sev, _ in runs if sev not in {r[0] for r in rows}]
            entries.append(Shown("picture", "severity_dial", path,
                                 f"{what}: target-val sample `{name.stem}` through the dial, one row per {factor} "
                                 f"severity ({shown_sevs}, top to bottom), each the picture of that severity's "
                                 "evaluation: the cameras the network sees, its BEV prediction and the ground truth."
                                 + (f" Not evaluated yet: severity {', '.join(not_yet)}." if not_yet else "")))
    return {"severity_dial": entries}


def pick_detection_pictures(context: dict, pictures: Path | None, out: Path | None, seed: int) -> dict[str, list[Shown]]:
    """Per chosen detection table ("det:<table>"): the first BEV box picture of each of its rows
    that ran (seed ``seed``), from ``<pictures>/det/<key>/pictures`` (stage evaluate_det)."""
    from dualcross.tables import DETECTION_TABLES, det_key
    shown: dict[str, list[Shown]] = {}
    for table in context.get("det_tables", ()):
        spec = DETECTION_TABLES[table]
        entries = []
        for row in spec.rows.values():
            key = det_key(spec.shift, row, seed)
            folder = None if pictures is None else Path(pictures) / "det" / key / "pictures"
            files = sorted(folder.glob("*.png")) if folder is not None and folder.is_dir() else []
            if not files:
                entries.append(Shown("picture", table, None, f"`{key}`: no pictures yet, "
                                     f"`{repro_command([f'evaluate_det@{key}'])}` makes them."))
                continue
            shown_path = files[0] if out is None else jpeg_copy(files[0], Path(out) / f"picture-det-{key}-0.jpg")
            entries.append(Shown("picture", table, shown_path, f"`{key}`: ground-truth (green) and predicted (red) "
                                 f"boxes of sample `{files[0].stem}` (`det/{key}/pictures/{files[0].name}`)."))
        shown[f"det:{table}"] = entries
    return shown
