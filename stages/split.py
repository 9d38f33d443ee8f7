"""Stage `split`: the per-shift scene manifests, by rules (dualcross.data.splits).

It writes the manifest of every shift the data can build, not only of the configured ``shifts``:
the ``depth_gt`` cache is built for the scenes of all manifests, so that editing ``shifts`` (or
``dvc exp run -S 'shifts=[day2night]'``) re-runs this stage in seconds with the same outputs and
nothing upstream of the teachers. A configured shift with an empty part is an error; another
shift the data cannot build is skipped with a note.

Every manifest written is validated (dualcross.data.splits.validate_manifest): a scene in two of
source_train / source_val / target_train / target_val, or a progressive phase scene outside the
target part it is cut from, stops the stage naming the shift and the scenes. On the synthetic world
it also checks the drives' regions (dualcross.data.splits.region_problems): a training scene the
world drove in a map's held-out val region, on a map where the shift validates (what
``split.hold_out_source_val: false`` does there), stops it too."""
from __future__ import annotations

import argparse
import json
from dataclasses import asdict
from pathlib import Path

from dualcross.config import Params, load
from dualcross.data.devkit import official_nuscenes_split
from dualcross.data.sources import open_datasets
from dualcross.data.splits import (SHIFTS, Manifest, SceneInfo, build_manifest, check_real_counts,
                                   dataset_of_domain, region_problems, validate_manifest)
from dualcross.world.generate import WORLD_SPLIT


class SplitError(SystemExit):
    """The split stage refuses the data (the message says why)."""

    def __init__(self, message: str):
        super().__init__(f"split: {message}")


def nuscenes_split_names(manifest: Manifest) -> dict[str, list[str]]:
    """The manifest as nuScenes-style named splits (names that do not clash with the devkit's)."""
    out = {}
    for part in ("source_train", "source_val", "target_train", "target_val"):
        out[f"dualcross_{manifest.shift}_{part}"] = getattr(manifest, part)
    for phase, parts in manifest.phases.items():
        for part, names in parts.items():
            out[f"dualcross_{manifest.shift}_{phase}_{part}"] = names
    return out


def division_lists(params: Params, datasets: dict) -> dict[str, list[str]] | None:
    """The train/val lists of the data: the world's own split (synthetic), the devkit's official
    split of the nuScenes version (real), None for real Lyft only (block rule)."""
    if params.source.dataset == "synthetic":
        lists = {"train": [], "val": []}
        for kind, data in datasets.items():
            path = data.root / WORLD_SPLIT
            if not path.is_file():
                raise SplitError(f"{path} is missing; regenerate the world (dvc repro world)")
            try:
                split = json.loads(path.read_text())
                lists["train"] += split["train"]
                lists["val"] += split["val"]
            except (ValueError, KeyError, TypeError) as err:
                raise SplitError(f"{path}: expected {{\"train\": [...], \"val\": [...]}} ({err})") from err
        return lists
    if "nuscenes" in datasets:
        return official_nuscenes_split(datasets["nuscenes"].version)
    return None


def check_shift_data(params: Params, datasets: dict) -> None:
    """Every configured shift's datasets are present (real data can hold nuScenes or Lyft alone)."""
    for name in params.shifts:
        shift = SHIFTS[name]
        for domain in (shift.source, shift.target):
            kind = dataset_of_domain(domain)
            if kind not in datasets:
                root = "source.nuscenes_root" if kind == "nuscenes" else "source.lyft_root"
                raise SplitError(f"shift {name} needs the {kind} dataset ({domain}), which this run does not "
                                 f"read: set {root} in params.yaml, or remove {name} from `shifts`")


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--params", default="params.yaml")
    ap.add_argument("--world", required=True)
    ap.add_argument("--out", required=True)
    args = ap.parse_args(argv)
    params = load(args.params)
    datasets = open_datasets(Path(args.world))
    check_shift_data(params, datasets)
    scenes: list[SceneInfo] = [s for d in datasets.values() for s in d.scenes()]
    real = params.source.dataset != "synthetic"
    lists = division_lists(params, datasets)
    if real and "nuscenes" in datasets:
        version = datasets["nuscenes"].version
        if version == "v1.0-trainval":
            problems = check_real_counts(scenes, lists)
            if problems:
                raise SplitError("the rules do not reproduce the paper's scene counts on this data:\n  "
                                 + "\n  ".join(problems))
        else:
            print(f"split: nuScenes {version}: the paper's scene counts are those of v1.0-trainval; not checked")
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    named, counts = {}, {}
    locations = {s.name: s.location for s in scenes}
    for name in SHIFTS:
        try:
            m = build_manifest(scenes, SHIFTS[name], params.split.hold_out_source_val, lists, real)
        except ValueError as err:
            raise SplitError(f"shift {name}: {err}") from err
        needed = ("source_train", "source_val") if SHIFTS[name].same_domain else ("source_train", "target_train",
                                                                                   "target_val")
        empty = [part for part in needed if not getattr(m, part)]
        if empty and name in params.shifts:
            part = empty[0]
            raise SplitError(f"shift {name} has an empty {part}; the data needs scenes of domain "
                             f"{m.source if part.startswith('source') else m.target} (world.scenes)")
        if empty:
            print(f"split: shift {name} (not in shifts) has an empty {', '.join(empty)}; no manifest")
            continue
        problems = validate_manifest(m)
        if problems:
            raise SplitError("a manifest would leak scenes between its parts:\n  " + "\n  ".join(problems))
        if not real:
            problems = region_problems(m, lists, locations)
            if problems:
                hint = ("\n  split.hold_out_source_val: false trains on the source domain's val scenes, which the "
                        "synthetic world drives in the held-out region of maps the target's val scenes share; keep "
                        "it true on the synthetic world (false is the paper's setting for real data)"
                        if not params.split.hold_out_source_val else "")
                raise SplitError("a manifest would put training drives on the streets of its validation drives:\n  "
                                 + "\n  ".join(problems) + hint)
        (out / f"{name}.json").write_text(json.dumps(asdict(m), indent=1))
        named.update(nuscenes_split_names(m))
        counts[name] = {part: len(getattr(m, part)) for part in ("source_train", "source_val", "target_train", "target_val")}
    (out / "splits.json").write_text(json.dumps(named, indent=1))
    (out / "counts.json").write_text(json.dumps(counts, indent=1))
    print(json.dumps(counts, indent=1))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
