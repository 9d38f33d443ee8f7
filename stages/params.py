"""Stage `params`: validate params.yaml and write what each stage reads (dualcross.stage_params).

It depends on the whole params.yaml file, so it runs on every change of it, first in the DAG:

* the file is validated strictly (unknown, missing, mistyped or non-finite keys, an unknown
  profile), the real-data roots and the trunk's weights file are checked, and every problem is
  printed on its own line, before any stage whose outputs DVC would delete runs; a typo such as
  ``-S +lamda_T=0.5`` fails the experiment instead of recording it;
* ``model.encoder_weights`` must name an existing file when set; the paper profile needs one
  (ImageNet weights, which the pipeline never downloads) unless it says ``random``
  (dualcross.paper_settings.weights_problems);
* ``--runs`` (runs.yaml, the runs dvc.yaml's stages are made of) and the generated
  pipelines/<kind>/<shift>-<seed>/dvc.yaml beside it must be what params.yaml's tables, shifts,
  methods and seeds and the templates pipelines/<kind>/stage.yaml give (dualcross.tables); a stale
  one stops the stage with the command that syncs it, before DVC runs a stage of the old run
  list. The generated files are no dependencies of this stage (they are not known before it
  runs), so a hand edit of one alone goes unnoticed by plain ``dvc repro``; the runner re-writes
  them before every run;
* it writes one resolved file per stage kind under ``--out``; each other stage depends on its
  file, which changes only when a value that stage reads changes.
"""
from __future__ import annotations

import argparse
import sys
from pathlib import Path

from dualcross.config import ConfigError, Params, load
from dualcross.paper_settings import weights_problems
from dualcross.stage_params import write_stage_params


def data_problems(params: Params) -> list[str]:
    """Problems with the real-data roots (none for the synthetic world)."""
    src = params.source
    if src.dataset == "synthetic":
        return []
    problems = []
    if src.nuscenes_root:
        tables = Path(src.nuscenes_root) / src.nuscenes_version
        if not tables.is_dir():
            problems.append(f"source.nuscenes_root / source.nuscenes_version: {tables} is not a folder "
                            f"(expected the nuScenes tables of version {src.nuscenes_version})")
    if src.lyft_root:
        tables = Path(src.lyft_root) / src.lyft_json
        if not tables.is_dir():
            problems.append(f"source.lyft_root / source.lyft_json: {tables} is not a folder "
                            f"(expected the Lyft tables)")
    return problems


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--params", default="params.yaml")
    ap.add_argument("--out", required=True, help="folder of the per-stage params files")
    ap.add_argument("--runs", default=None, help="runs.yaml to check against the params (dualcross.tables)")
    args = ap.parse_args(argv)
    try:
        params = load(args.params)
    except ConfigError as err:
        print(f"{args.params}: invalid parameters (nothing was run):", file=sys.stderr)
        for problem in err.problems:
            print(f"  {problem}", file=sys.stderr)
        return 1
    for what, problems in (("the data it names", data_problems(params)),
                           ("the trunk weights it needs", weights_problems(params))):
        if problems:
            print(f"{args.params}: {what} is not there (nothing was run):", file=sys.stderr)
            for problem in problems:
                print(f"  {problem}", file=sys.stderr)
            return 1
    if args.runs is not None:
        import yaml

        from dualcross.config import Yaml12Loader
        from dualcross.tables import TablesError, check
        try:
            check(yaml.load(Path(args.params).read_text(), Loader=Yaml12Loader), Path(args.runs))
        except TablesError as err:
            print(f"{args.params}: {err} (nothing was run)", file=sys.stderr)
            return 1
    written = write_stage_params(params, Path(args.out))
    print(f"params: {args.params} is valid (profile {params.profile}); {len(written)} stage files in {args.out}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
