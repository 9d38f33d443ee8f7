"""Benchmark: the fixed cost DVC adds to every stage, with ruamel.yaml's C parser and without.

    python -m benchmarks.bench_stage_overhead            # about 3 minutes
    python -m benchmarks.bench_stage_overhead --repeats 5

The default run has about 245 stages and the runner calls ``dvc repro --single-item`` once per
stage. Each call parses dvc.yaml, runs.yaml and dvc.lock (about 0.6 MB at the default's three seeds)
several times and rewrites dvc.lock, so a stage pays a fixed cost that grows with the pipeline.
ruamel.yaml parses "safe" YAML with its C extension (``ruamel.yaml.clib``, a dependency of this
project) when it is installed, else in pure Python. Measured side by side in one run, alternating:

* parsing dvc.lock with ``YAML(typ="safe")``, pure Python against the C parser;
* a whole ``dvc repro --single-item params --force`` in a clone of this repository (with this
  checkout's dvc.lock), DVC's parser forced to pure Python against the default, and the stage's
  command alone (``python -m stages.params``), so the part that is DVC's shows;
* the lock update DVC makes after every stage (a round-trip parse and dump of the whole lock,
  pure Python whatever the parser) at this lock's size and at the size ``tables: all`` gives
  (``--all-stages``, 785: the lock's entries repeated under other names).

It prints seconds (median of the repeats) and the ratios. DVC holds its repository lock while
it reads and rewrites dvc.lock, so these parts of two stages run at once queue behind each other.
"""
from __future__ import annotations

import argparse
import os
import shutil
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
# DVC with ruamel.yaml's pure-Python parser: what a venv without ruamel.yaml.clib does.
PURE_DVC = ("import ruamel.yaml.main as m; init = m.YAML.__init__\n"
            "def pure(self, *a, **k):\n    k['pure'] = True; init(self, *a, **k)\n"
            "m.YAML.__init__ = pure\n"
            "import sys; from dvc.cli import main; sys.exit(main(sys.argv[1:]))")
FAST_DVC = "import sys; from dvc.cli import main; sys.exit(main(sys.argv[1:]))"


def parse_seconds(text: str, pure: bool) -> float:
    from ruamel.yaml import YAML
    t0 = time.perf_counter()
    YAML(typ="safe", pure=pure).load(text)
    return time.perf_counter() - t0


def lock_update_seconds(text: str) -> float:
    """DVC's update of dvc.lock after a stage: round-trip parse, then dump (dvc.dvcfile.Lockfile)."""
    import io
    from dvc.utils.serialize._yaml import _dump, parse_yaml_for_update
    t0 = time.perf_counter()
    data = parse_yaml_for_update(text, "dvc.lock")
    _dump(data, io.StringIO())
    return time.perf_counter() - t0


def scaled_lock(text: str, stages: int) -> str:
    """dvc.lock with its stage entries repeated (renamed) up to ``stages`` entries."""
    import copy
    import yaml
    lock = yaml.safe_load(text)
    entries = list(lock["stages"].items())
    out, k = {}, 0
    while len(out) < stages:
        name, entry = entries[k % len(entries)]
        out[name if k < len(entries) else f"{name}-copy{k // len(entries)}"] = copy.deepcopy(entry)  # no aliases
        k += 1
    return yaml.safe_dump({"schema": lock.get("schema", "2.0"), "stages": out}, sort_keys=False)


def timed(cmd: list[str], cwd: Path) -> float:
    # DVC runs the stage's `python -m ...` from PATH: this interpreter's, as in the project's venv.
    env = {**os.environ, "PATH": f"{Path(sys.executable).parent}{os.pathsep}{os.environ.get('PATH', '')}"}
    t0 = time.perf_counter()
    done = subprocess.run(cmd, cwd=cwd, capture_output=True, text=True, env=env)
    if done.returncode:
        raise SystemExit(f"bench_stage_overhead: {' '.join(cmd[-6:])} failed:\n{(done.stdout + done.stderr)[-2000:]}")
    return time.perf_counter() - t0


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--all-stages", type=int, default=785, help="stages of `tables: all` (runner --dry)")
    args = ap.parse_args(argv)
    try:
        import _ruamel_yaml  # noqa: F401  (the C extension of ruamel.yaml.clib)
    except ImportError:
        raise SystemExit("bench_stage_overhead: ruamel.yaml.clib is not installed; run scripts/install.sh")
    lock = (REPO / "dvc.lock").read_text()
    print(f"dvc.lock: {len(lock) / 1e6:.2f} MB, {lock.count(chr(10))} lines; {args.repeats} repeats, alternating")

    pure, fast = [], []
    for _ in range(args.repeats):
        pure.append(parse_seconds(lock, pure=True))
        fast.append(parse_seconds(lock, pure=False))
    p, f = statistics.median(pure), statistics.median(fast)
    print(f"parse dvc.lock (safe):  pure Python {p:6.2f} s   C parser {f:6.2f} s   ratio {p / f:4.1f}x")

    with tempfile.TemporaryDirectory(prefix="dualcross-bench-") as tmp:
        clone = Path(tmp) / "repo"
        subprocess.run(["git", "clone", "--quiet", str(REPO), str(clone)], check=True)
        shutil.copy(REPO / "dvc.lock", clone / "dvc.lock")
        stage = [sys.executable, "-m", "stages.params", "--params", "params.yaml", "--runs", "runs.yaml",
                 "--out", "data/params"]
        repro = ["repro", "--single-item", "params", "--force", "--quiet"]
        timed([sys.executable, "-c", FAST_DVC, *repro], clone)          # warm the caches once
        runs: dict[str, list[float]] = {"pure": [], "c": [], "cmd": []}
        for _ in range(args.repeats):
            runs["pure"].append(timed([sys.executable, "-c", PURE_DVC, *repro], clone))
            runs["c"].append(timed([sys.executable, "-c", FAST_DVC, *repro], clone))
            runs["cmd"].append(timed(stage, clone))
    p, f, c = (statistics.median(runs[k]) for k in ("pure", "c", "cmd"))
    print(f"dvc repro params:       pure Python {p:6.2f} s   C parser {f:6.2f} s   ratio {p / f:4.1f}x")
    print(f"  the stage's command alone {c:.2f} s: DVC's part {p - c:.2f} s pure, {f - c:.2f} s with the C parser "
          f"({(p - f) / max(p - c, 1e-9):.0%} less)")
    print(f"  over 245 stages at 2 at a time: about {245 * (p - f) / 2 / 60:.0f} min less wall time")

    import yaml
    now = len(yaml.safe_load(lock)["stages"])
    big = scaled_lock(lock, args.all_stages)
    one = statistics.median(lock_update_seconds(lock) for _ in range(args.repeats))
    many = statistics.median(lock_update_seconds(big) for _ in range(args.repeats))
    print(f"lock update after a stage: {now} entries ({len(lock) / 1e6:.2f} MB) {one:5.2f} s;  "
          f"{args.all_stages} entries ({len(big) / 1e6:.2f} MB) {many:5.2f} s   ratio {many / one:4.1f}x")
    print(f"  queued behind DVC's repository lock: {now} stages x {one:.1f} s = {now * one / 60:.0f} min; "
          f"{args.all_stages} stages x {many:.1f} s = {args.all_stages * many / 3600:.1f} h")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
