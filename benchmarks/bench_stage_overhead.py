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
  file the stage is in, pure Python whatever the parser), for three layouts: the one of this
  repository (a lock per matrix stage kind, shift and seed, pipelines/<kind>/<shift>-<seed>/, plus
  the root's and detection's), a lock per stage kind (pipelines/teacher, student, evaluate,
  detection: the layout before), and one lock holding every entry (the layout before that), at
  the default's size and at the size ``tables: all`` gives (a kind's entries repeated under other
  names up to each file's count of runs, from dualcross.tables; 786 stages in all, params
  included). Per layout it prints the largest files' update seconds and the sum over every stage
  of a run: each stage pays the update of its own file, at the file's full size (a re-run, or a
  fresh clone of a committed lock).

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


def kind_of(lock: str) -> str:
    """The stage kind whose entries a lock file holds: ``root``, or ``<kind>`` of pipelines/<kind>/..."""
    parts = Path(lock).parts
    return parts[1] if parts[0] == "pipelines" else "root"


def counts_of(tables: list[str]) -> dict[str, int]:
    """{lock file of this repository's layout: how many stages ``tables`` put in it} (params.yaml
    with those tables, and the world's sweeps lidar_density asks for): the matrix stages
    by the file of their kind, shift and seed (dualcross.tables), and a stage per item of each
    ``foreach: ${runs.<key>}`` of the root's and detection's dvc.yaml, one for a stage without."""
    import yaml
    from dualcross.tables import DETECTION_FILE, MATRIX_KINDS, matrix_file, runs_of_params
    raw = yaml.safe_load((REPO / "params.yaml").read_text())
    raw["tables"], raw["world"]["sweeps_per_keyframe"] = tables, max(4, raw["world"]["sweeps_per_keyframe"])
    runs = runs_of_params(raw)
    counts: dict[str, int] = {}
    for path in (REPO / "dvc.yaml", REPO / DETECTION_FILE):
        lock = str(path.relative_to(REPO).with_name("dvc.lock"))
        for stage in yaml.safe_load(path.read_text())["stages"].values():
            key = stage.get("foreach", "").removeprefix("${runs.").removesuffix("}")
            counts[lock] = counts.get(lock, 0) + (len(runs[key]) if key else 1)
    for kind in MATRIX_KINDS:
        for item in runs[kind].values():
            lock = str(Path(matrix_file(kind, item["shift"], item["seed"])).with_name("dvc.lock"))
            counts[lock] = counts.get(lock, 0) + 1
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
    the wdir that pointed back at the root; the generated files' runs of one kind merged into one
    foreach), every lock entry in its dvc.lock."""
    import yaml
    root = yaml.safe_load((clone / "dvc.yaml").read_text())
    texts = [(clone / "dvc.lock").read_text()] if (clone / "dvc.lock").is_file() else []
    for sub in sorted((clone / "pipelines").rglob("dvc.yaml")):
        for name, stage in yaml.safe_load(sub.read_text())["stages"].items():
            stage["do"].pop("wdir", None)
            there = root["stages"].get(name)
            if there is not None and isinstance(there.get("foreach"), dict):
                there["foreach"].update(stage["foreach"])
            else:
                root["stages"][name] = stage
    for lock in sorted((clone / "pipelines").rglob("dvc.lock")):
        texts.append(lock.read_text())
    for path in [*(clone / "pipelines").rglob("dvc.yaml"), *(clone / "pipelines").rglob("dvc.lock")]:
        path.unlink()                   # the templates stay: the params stage depends on them
    # that layout had no generated dvc.yaml for the params stage to check against runs.yaml
    params = root["stages"]["params"]
    params["cmd"] = params["cmd"].replace(" --runs runs.yaml", "")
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

    by_kind: dict[str, list[str]] = {}
    for file, text in texts.items():
        by_kind.setdefault(kind_of(file), []).append(text)
    sample = {kind: merged_lock(ts) for kind, ts in by_kind.items()}      # the entries a kind's files scale from
    counts_main = counts_of(list(yaml.safe_load((REPO / "params.yaml").read_text())["tables"]))
    counts_all = counts_of(["all"])
    for label, counts in ((f"the default ({sum(counts_main.values())} stages)",
                           {f: n for f, n in counts_main.items() if n and kind_of(f) in sample}),
                          (f"tables: all ({sum(n for f, n in counts_all.items() if kind_of(f) in sample)} of its "
                           f"{sum(counts_all.values())} stages)",
                           {f: n for f, n in counts_all.items() if n and kind_of(f) in sample})):
        kinds: dict[str, int] = {}
        for f, n in counts.items():
            kinds[kind_of(f)] = kinds.get(kind_of(f), 0) + n
        stages = sum(counts.values())
        layouts = {
            "a lock per stage kind, shift and seed (now)":
                {f: (scaled_lock(sample[kind_of(f)], n), n) for f, n in counts.items()},
            "a lock per stage kind (before)": {k: (scaled_lock(sample[k], n), n) for k, n in kinds.items()},
            "one dvc.lock (before that)": {"one": (scaled_lock(lock, stages), stages)},
        }
        print(f"lock updates, {label}:")
        sums = {}
        for name, locks in layouts.items():
            each, sums[name] = layout_seconds(locks, args.repeats)
            biggest = sorted(each, key=lambda f: -locks[f][1])[:3]
            print(f"  {name}: {len(locks)} file(s), largest " + ", ".join(
                f"{f} {locks[f][1]} entries {each[f]:.2f} s" for f in biggest)
                + f"; {sums[name] / 60:5.1f} min over the run")
        now = next(iter(sums.values()))
        print("    ratio to now: " + ", ".join(f"{name} {value / max(now, 1e-9):4.1f}x"
                                               for name, value in list(sums.items())[1:]))
    missing = sorted({kind_of(f) for f, n in counts_all.items() if n and kind_of(f) not in sample})
    if missing:
        print(f"  (tables: all also fills the locks of {', '.join(missing)}, which this checkout has no entries of "
              "to scale: not counted)")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
