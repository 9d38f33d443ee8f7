"""Stage `world`: generate the synthetic world, or point at real data (source.dataset).

``--only night --severity 0.25`` (stage ``world_severity@night0.25``, table severity_dial) writes
the scenes of the night domain only, with ``world.illumination.severity`` 0.25 (rain:
``world.weather.severity``): the same scenes as the whole world's, rendered at another severity."""
from __future__ import annotations

import argparse
import json
import shutil
from pathlib import Path

from dualcross.config import load
from dualcross.data.sources import real_manifest, synthetic_manifest, write_manifest
from dualcross.world.generate import generate


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--params", default="params.yaml")
    ap.add_argument("--out", required=True, help="output folder (the world or the real-data manifest)")
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--only", choices=("night", "rain"), default=None,
                    help="only the scenes of this domain (a severity world of the dial)")
    ap.add_argument("--severity", type=float, default=None,
                    help="with --only: world.illumination (night) / world.weather (rain) severity")
    args = ap.parse_args(argv)
    params = load(args.params)
    world = params.world
    if (args.only is None) != (args.severity is None):
        raise SystemExit("world: --only and --severity go together (a severity world of the dial)")
    if args.only is not None:
        import dataclasses

        from dualcross.config import Severity
        if params.source.dataset != "synthetic":
            raise SystemExit("world: a severity world needs the synthetic world (source.dataset: synthetic)")
        if args.severity < 0:
            raise SystemExit(f"world: --severity must be >= 0, got {args.severity}")
        factor = "illumination" if args.only == "night" else "weather"
        world = dataclasses.replace(world, **{factor: Severity(args.severity)})
    out = Path(args.out)
    if out.exists():
        shutil.rmtree(out)
    if params.source.dataset == "synthetic":
        summary = generate(world, out, workers=args.workers, only=args.only)
        write_manifest(out, synthetic_manifest(out))
        print(json.dumps(summary, indent=2))
    else:
        write_manifest(out, real_manifest(params.source))
        print(f"world: real data, manifest written to {out}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
