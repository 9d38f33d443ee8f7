"""Stage `report`: from the evaluations of the configured shifts, methods and seeds, writes

* <out>/results.json: per-seed and aggregate records (dualcross.report.results);
* <out>/tables.md: the paper's tables with our mean ± 95 % interval beside the paper's;
* <out>/claims.md, <out>/claims.json: each claim of the paper, the comparisons that test it, its verdict;
* <out>/figures/: loss-<shift>.png (training curves from --curves) and iou-<shift>.png (target-val
  IoU bars with the paper's numbers) per configured shift (dualcross.report.figures);
* <out>/index.html: the results page, self-contained and offline: header with digests, every
  table, the claims, the figures and prediction pictures from --pictures (dualcross.report.page);
* --headline (e.g. metrics/headline.json): target-val IoU % per shift, method and class, the mean
  over classes and per shift gain_dualcross_vs_lss, for `dvc exp show` (results.py's docstring).

An evaluation whose metrics file is missing is left out: its cells say "not run yet" and how to
run it. Then prints where everything is.
"""
from __future__ import annotations

import argparse
from pathlib import Path

from dualcross.config import load
from dualcross.report.results import params_digest, write_report


def mlflow_hint(experiment: str) -> str:
    """The MLflow UI command, with the experiment's URL where dualcross.tracking can give it."""
    try:
        from dualcross import tracking
        command = getattr(tracking, "UI_COMMAND", "mlflow ui --backend-store-uri sqlite:///mlflow.db")
        url = tracking.ui_url(experiment)
    except Exception:           # ui_url not there yet, or the store cannot be read
        return "mlflow ui"
    return f"{command}, then open {url}"


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--params", default="params.yaml")
    ap.add_argument("--runs", default=None, help="runs.yaml (the evaluations are those of params' tables; "
                    "dvc.yaml passes it so that the report re-runs when the run list changes)")
    ap.add_argument("--eval", required=True, help="folder of evaluation metrics (<shift>-<method>-<seed>.json)")
    ap.add_argument("--out", required=True, help="folder of results.json, tables.md, claims.*, figures/, index.html")
    ap.add_argument("--headline", default=None, help="where to write the headline metrics JSON "
                    "(e.g. metrics/headline.json); not written without it")
    ap.add_argument("--curves", default=None, help="folder of the students' loss CSVs (plots/student); "
                    "without it the loss figures are skipped")
    ap.add_argument("--pictures", default=None, help="folder of the evaluation folders "
                    "(data/eval/<shift>-<method>-<seed>/pictures/); without it the page shows no pictures")
    args = ap.parse_args(argv)
    params = load(args.params)
    from dualcross.stage_params import stage_params
    from dualcross.tables import runs
    all_runs = runs(list(params.tables), list(params.shifts), list(params.methods), list(params.seeds),
                    params.depth_gt.nsweeps)
    evaluations = all_runs["evaluate"]
    files = [Path(args.eval) / f"{key}.json" for key in evaluations]
    from dualcross.report.results import det_method
    from dualcross.tables import DETECTION_TABLES, PROFILE_ENCODER
    det_files = {Path(args.eval) / "det" / f"{key}.json": det_method(e["method"], e["encoder"],
                                                                     e["encoder"] == PROFILE_ENCODER)
                 for key, e in all_runs["evaluate_det"].items()}
    configured = sorted({(e["shift"], e["method"]) for e in evaluations.values()})
    from dualcross.tables import TABLES, expand
    nsweeps = params.depth_gt.nsweeps
    aliases = {key: f"{e['method']}@sweeps{e['sweeps']}" for key, e in evaluations.items() if e["sweeps"] != nsweeps}
    from dualcross.tables import severity_tag
    aliases.update({key: f"{e['method']}@{severity_tag(e['shift'], e['severity'])}" for key, e in evaluations.items()
                    if e.get("severity") is not None})
    density = None
    if "lidar_density" in expand(list(params.tables)):
        t = TABLES["lidar_density"]
        density = {"shift": t.shifts[0], "methods": list(t.methods), "sweeps": list(t.sweeps), "default": nsweeps}
    dial = None
    if "severity_dial" in expand(list(params.tables)):
        t = TABLES["severity_dial"]
        dial = {"shifts": list(t.shifts), "methods": list(t.methods), "severities": list(t.severities),
                "main": {"day2night": params.world.illumination.severity, "dry2rain": params.world.weather.severity}}
    context = {"shifts": list(params.shifts), "methods": list(params.methods), "seeds": list(params.seeds),
               "configured": configured, "tables": list(params.tables), "density": density, "dial": dial,
               "det_tables": [t for t in expand(list(params.tables)) if t in DETECTION_TABLES],
               "profile": params.profile, "dataset": params.source.dataset,
               "params_digest": params_digest(stage_params(params)["report"])}
    out = Path(args.out)
    report = write_report(files, out, context, headline_path=None if args.headline is None else Path(args.headline),
                          curves=None if args.curves is None else Path(args.curves),
                          pictures=None if args.pictures is None else Path(args.pictures), aliases=aliases,
                          det_files=det_files)
    total = len(files) + len(det_files)
    found = total - len(report.missing)
    lines = [f"report: {len(report.records)} records from {found} of {total} evaluations"]
    if report.missing:
        names = ", ".join(f.stem for f in report.missing[:3]) + (", ..." if len(report.missing) > 3 else "")
        lines.append(f"  not run yet: {len(report.missing)} evaluations ({names}); their cells say how to run them")
    lines += [f"  tables:   {out / 'tables.md'}",
              f"  page:     {out / 'index.html'}   (open file://{(out / 'index.html').resolve()})",
              f"  claims:   {out / 'claims.md'}   ({out / 'claims.json'})",
              f"  figures:  {out / 'figures'}/   ({len(report.figures)} figures"
              + (f"; {len(report.notes)} skipped, see the page" if report.notes else "") + ")"]
    if args.headline is not None:
        lines.append(f"  headline: {args.headline}")
    lines += [f"  pictures: {Path(args.pictures) if args.pictures else Path('data/eval')}"
              "/<shift>-<method>-<seed>/pictures/",
              f"  MLflow:   {mlflow_hint(params.tracking.experiment)}"]
    print("\n".join(lines))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
