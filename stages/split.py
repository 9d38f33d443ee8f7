"""Stage `split`: the per-shift scene manifests, by rules (dualcross.data.splits).

It writes the manifest of every shift the data can build, not only of the configured ``shifts``:
the ``depth_gt`` cache is built for the scenes of all manifests, so that editing ``shifts`` (or
``dvc exp run -S 'shifts=[day2night]'``) re-runs this stage in seconds with the same outputs and
nothing upstream of the teachers. A configured shift with an empty part is an error; another
shift the data cannot build is skipped with a note."""
from __future__ import annotations

import argparse
import json
from dataclasses import asdict
from pathlib import Path

from dualcross.config import load
from dualcross.data.devkit import official_nuscenes_split
from dualcross.data.sources import open_datasets
from dualcross.data.splits import SHIFTS, build_manifest, check_real_counts


def nuscenes_split_names(manifest) -> dict[str, list[str]]:
    """The manifest as nuScenes-style named splits (names that do not clash with the devkit's)."""
    out = {}
    for part in ("source_train", "source_val", "target_train", "target_val"):
        out[f"dualcross_{manifest.shift}_{part}"] = getattr(manifest, part)
    for phase, parts in manifest.phases.items():
        for part, names in parts.items():
            out[f"dualcross_{manifest.shift}_{phase}_{part}"] = names
    return out


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--params", default="params.yaml")
    ap.add_argument("--world", required=True)
    ap.add_argument("--out", required=True)
    args = ap.parse_args(argv)
    params = load(args.params)
    datasets = open_datasets(Path(args.world))
    scenes = [s for d in datasets.values() for s in d.scenes()]
    real = params.source.dataset != "synthetic"
    official = official_nuscenes_split() if real and "nuscenes" in datasets else None
    if real:
        problems = check_real_counts(scenes, official)
        if problems:
            raise SystemExit("split: the rules do not reproduce the paper's scene counts on this data:\n  "
                             + "\n  ".join(problems))
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    named, counts = {}, {}
    for name in SHIFTS:
        m = build_manifest(scenes, SHIFTS[name], params.split.hold_out_source_val, official, real)
        empty = [part for part in ("source_train", "target_train", "target_val") if not getattr(m, part)]
        if empty and name in params.shifts:
            part = empty[0]
            raise SystemExit(f"split: shift {name} has an empty {part}; the world needs scenes of "
                             f"domain {m.source if part.startswith('source') else m.target} (world.scenes)")
        if empty:
            print(f"split: shift {name} (not in shifts) has an empty {', '.join(empty)}; no manifest")
            continue
        (out / f"{name}.json").write_text(json.dumps(asdict(m), indent=1))
        named.update(nuscenes_split_names(m))
        counts[name] = {part: len(getattr(m, part)) for part in ("source_train", "source_val", "target_train", "target_val")}
    (out / "splits.json").write_text(json.dumps(named, indent=1))
    (out / "counts.json").write_text(json.dumps(counts, indent=1))
    print(json.dumps(counts, indent=1))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
