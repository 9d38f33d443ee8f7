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
  checkout's lock files), DVC's parser forced to pure Python against the default; the same in a
  second clone rewritten to the layout before (every stage in one dvc.yaml, every entry in one
  dvc.lock, which the ``params`` stage then rewrites); and the stage's command alone (``python -m
  stages.params``), so the part that is DVC's shows;
* the lock update DVC makes after every stage (a round-trip parse and dump of the whole lock
  file the stage is in, pure Python whatever the parser), for the layout of this repository (a
  lock per stage kind: the root's, pipelines/teacher, student, evaluate, detection) against one
  lock holding every entry (the layout before), at the default's size and at the size
  ``tables: all`` gives (each kind's entries repeated under other names up to that kind's count
  of runs, from dualcross.tables; 786 stages in all, params included). Per layout it prints the update's seconds
  for each file and the sum over every stage of a run: each stage pays the update of its own
  file, at the file's full size (a re-run, or a fresh clone of a committed lock).

It prints seconds (median of the repeats) and the ratios. DVC holds its repository lock while
it reads and rewrites a lock file, so these parts of two stages run at once queue behind each other.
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


def lock_texts() -> dict[str, str]:
    """{lock file: its text} of this checkout (LOCK_GLOBS of the runner), the root's first."""
    from dualcross.runner import lock_files
    return {str(path.relative_to(REPO)): path.read_text() for path in lock_files(REPO)}


def kind_counts_of_all() -> dict[str, int]:
    """{lock file: how many stages ``tables: all`` puts in it} (params.yaml with tables: all, and
    the world's sweeps that table asks for): a stage per item of each ``foreach: ${runs.<key>}``
    of each dvc.yaml, one for a stage without a foreach."""
    import yaml
    from dualcross.tables import runs_of_params
    raw = yaml.safe_load((REPO / "params.yaml").read_text())
    raw["tables"], raw["world"]["sweeps_per_keyframe"] = ["all"], max(4, raw["world"]["sweeps_per_keyframe"])
    runs = runs_of_params(raw)
    counts: dict[str, int] = {}
    for path in [REPO / "dvc.yaml", *sorted((REPO / "pipelines").glob("*/dvc.yaml"))]:
        lock = str(path.relative_to(REPO).with_name("dvc.lock"))
        for stage in yaml.safe_load(path.read_text())["stages"].values():
            key = stage.get("foreach", "").removeprefix("${runs.").removesuffix("}")
            counts[lock] = counts.get(lock, 0) + (len(runs[key]) if key else 1)
    return counts


def merged_lock(texts: list[str]) -> str:
    import yaml
    stages: dict = {}
    for text in texts:
        stages.update(yaml.safe_load(text)["stages"])
    return yaml.safe_dump({"schema": "2.0", "stages": stages}, sort_keys=False)


def layout_seconds(locks: dict[str, tuple[str, int]], repeats: int) -> tuple[dict[str, float], float]:
    """({lock file: seconds of one update}, the sum over every stage of its file's update);
    ``locks``: {file: (its text, how many stages update it)}."""
    each = {file: statistics.median(lock_update_seconds(text) for _ in range(repeats))
            for file, (text, _) in locks.items()}
    return each, sum(each[file] * n for file, (_, n) in locks.items())


def one_file_layout(clone: Path) -> None:
    """Rewrite a clone to the layout before pipelines/: every stage in the root dvc.yaml (without
    the wdir that pointed back at the root), every lock entry in its dvc.lock."""
    import yaml
    root = yaml.safe_load((clone / "dvc.yaml").read_text())
    texts = [(clone / "dvc.lock").read_text()] if (clone / "dvc.lock").is_file() else []
    for sub in sorted((clone / "pipelines").glob("*/dvc.yaml")):
        for name, stage in yaml.safe_load(sub.read_text())["stages"].items():
            stage["do"].pop("wdir", None)
            root["stages"][name] = stage
        if (sub.parent / "dvc.lock").is_file():
            texts.append((sub.parent / "dvc.lock").read_text())
    shutil.rmtree(clone / "pipelines")
    (clone / "dvc.yaml").write_text(yaml.safe_dump(root, sort_keys=False, width=200))
    if texts:
        (clone / "dvc.lock").write_text(merged_lock(texts))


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
    args = ap.parse_args(argv)
    try:
        import _ruamel_yaml  # noqa: F401  (the C extension of ruamel.yaml.clib)
    except ImportError:
        raise SystemExit("bench_stage_overhead: ruamel.yaml.clib is not installed; run scripts/install.sh")
    texts = lock_texts()
    lock = merged_lock(list(texts.values()))           # every entry in one file: the layout before
    print(f"lock files: {', '.join(texts)}; every entry in one: {len(lock) / 1e6:.2f} MB, "
          f"{lock.count(chr(10))} lines; {args.repeats} repeats, alternating")

    pure, fast = [], []
    for _ in range(args.repeats):
        pure.append(parse_seconds(lock, pure=True))
        fast.append(parse_seconds(lock, pure=False))
    p, f = statistics.median(pure), statistics.median(fast)
    print(f"parse dvc.lock (safe):  pure Python {p:6.2f} s   C parser {f:6.2f} s   ratio {p / f:4.1f}x")

    with tempfile.TemporaryDirectory(prefix="dualcross-bench-") as tmp:
        clones = {}
        for name in ("split", "one"):
            clone = clones[name] = Path(tmp) / name
            subprocess.run(["git", "clone", "--quiet", str(REPO), str(clone)], check=True)
            for file in texts:                   # this checkout's locks (a clone has the committed ones)
                shutil.copy(REPO / file, clone / file)
        one_file_layout(clones["one"])
        stage = [sys.executable, "-m", "stages.params", "--params", "params.yaml", "--runs", "runs.yaml",
                 "--out", "data/params"]
        repro = ["repro", "--single-item", "params", "--force", "--quiet"]
        for clone in clones.values():
            timed([sys.executable, "-c", FAST_DVC, *repro], clone)      # warm the caches once
        runs: dict[str, list[float]] = {"pure": [], "c": [], "one": [], "cmd": []}
        for _ in range(args.repeats):
            runs["pure"].append(timed([sys.executable, "-c", PURE_DVC, *repro], clones["split"]))
            runs["c"].append(timed([sys.executable, "-c", FAST_DVC, *repro], clones["split"]))
            runs["one"].append(timed([sys.executable, "-c", FAST_DVC, *repro], clones["one"]))
            runs["cmd"].append(timed(stage, clones["split"]))
    p, f, o, c = (statistics.median(runs[k]) for k in ("pure", "c", "one", "cmd"))
    print(f"dvc repro params:       pure Python {p:6.2f} s   C parser {f:6.2f} s   ratio {p / f:4.1f}x")
    print(f"  the stage's command alone {c:.2f} s: DVC's part {p - c:.2f} s pure, {f - c:.2f} s with the C parser "
          f"({(p - f) / max(p - c, 1e-9):.0%} less)")
    print(f"  every stage in one dvc.yaml and one dvc.lock (the layout before): {o:6.2f} s, DVC's part {o - c:.2f} s; "
          f"ratio {(o - c) / max(f - c, 1e-9):4.1f}x")

    import yaml

    def entries(text: str) -> int:
        return len(yaml.safe_load(text)["stages"])
    counts_all = kind_counts_of_all()
    total_all = sum(counts_all.values())
    for label, split in (
            ("default (this checkout's locks)", {f: (text, entries(text)) for f, text in texts.items()}),
            (f"tables: all ({sum(n for f, n in counts_all.items() if f in texts)} of its {total_all} stages)",
             {f: (scaled_lock(texts[f], n), n) for f, n in counts_all.items() if n and f in texts})):
        stages = sum(n for _, n in split.values())
        single = {"one dvc.lock": (scaled_lock(lock, stages), stages)}
        split_each, split_sum = layout_seconds(split, args.repeats)
        single_each, single_sum = layout_seconds(single, args.repeats)
        print(f"lock updates, {label}:")
        print(f"  one lock, {stages} entries: {single_each['one dvc.lock']:5.2f} s per stage, "
              f"{single_sum / 60:5.1f} min over the run")
        print("  a lock per stage kind: " + ", ".join(
            f"{f} {split[f][1]} entries {s:.2f} s" for f, s in split_each.items()))
        print(f"    {split_sum / 60:5.1f} min over the run   ratio {single_sum / max(split_sum, 1e-9):4.1f}x less")
    missing = sorted(f for f, n in counts_all.items() if n and f not in texts)
    if missing:
        print(f"  (tables: all also fills {', '.join(missing)}, which this checkout has no entries of to scale: "
              "not counted)")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
