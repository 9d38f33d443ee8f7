"""Check that committed results reproduce to the bit: ``python -m dualcross.reprocheck 'evaluate@day2night-*-0'``.

The check a reader of the results would make, done for them:

1. clone the repository's HEAD afresh (``.dvc/tmp/reprocheck/<commit>`` unless ``--dir``), with
   an empty DVC cache and run-cache and its own MLflow store, so nothing can be restored instead
   of computed;
2. delete, in the clone, the git-tracked outputs of the chosen stages (metrics, curves), so that
   a stage that did not run cannot pass by its committed file;
3. run the chosen stages and everything they depend on there with the runner
   (``python -m dualcross.runner -j N <targets>``: world, split, depth-GT cache, teachers,
   students, evaluations);
4. compare every output hash each of those stages wrote into the clone's lock files with the
   commit's lock files, check ``dvc status`` of the clone is clean for them and that every
   git-tracked file in the clone is byte-identical to the commit.

It exits 0 when everything is identical and 1 listing each stage and output that differs. The
same commit gives the same bytes only on the same kind of machine (``precision: auto`` picks bf16
or fp32 from the CPU, and other CPUs round differently): the check prints the CPU's bf16 support
beside the result, and the commit's ``metrics/eval/*.json`` say which precision made them. When
those were made in another precision than this machine would use, the check stops before running
anything (``--anyway`` runs it regardless). The world's bytes depend on the CPU too, through the
vector code numpy's loops and OpenBLAS pick (printed beside the CPU's bf16 support).
The clone is removed after a passing check (``--keep`` keeps it) and kept after a failing one.

``--twice`` checks the same property on any machine, whatever made the committed results: it makes
two fresh clones (``<dir>-a``, ``<dir>-b``), prepares both as above and runs the chosen stages in
both at the same time (so each runs while the other loads the machine), then compares the two runs
with each other: every output hash of the chosen stages, every git-tracked file. It exits 0 when the
two agree to the bit, and prints, for information, how many of the stages also match the commit.
"""
from __future__ import annotations

import argparse
import hashlib
import os
import shutil
import signal
import subprocess
import sys
from dataclasses import dataclass
from pathlib import Path

from dualcross.runner import LOCK_GLOBS, lock_entries_of, lock_outputs, pipeline_graph, stale_stages, with_upstream

CLONE_DIR = Path(".dvc") / "tmp" / "reprocheck"
ENV_DROPPED_PREFIXES = ("DVC_", "MLFLOW_", "DUALCROSS_")
ENV_DROPPED = {"PYTHONPATH", "PYTHONSAFEPATH", "PYTHONHOME", "CUBLAS_WORKSPACE_CONFIG"}


def _git(root: Path, *args: str) -> str:
    return subprocess.run(["git", "-C", str(root), *args], check=True, capture_output=True,
                          text=True).stdout


def committed_outputs(root: Path, rev: str = "HEAD") -> dict[str, dict[str, tuple]]:
    """{lock file: {stage: its outputs' (path, hash) pairs}} of the lock files as committed at ``rev``."""
    from fnmatch import fnmatchcase
    return {path: lock_entries_of(_git(root, "show", f"{rev}:{path}"))
            for path in _git(root, "ls-tree", "-r", "--name-only", rev).splitlines()
            if any(fnmatchcase(path, pattern) for pattern in LOCK_GLOBS)}


def of_stages(entries: dict[str, dict[str, tuple]], lock_of: dict[str, str], stages: list[str]) -> dict[str, tuple]:
    """{stage: outputs} of ``stages``, each read from its own lock file only (``lock_of``: {stage:
    lock file}), so that a stale entry of the same name left in another lock file counts for nothing."""
    return {s: entries[lock_of[s]][s] for s in stages if s in entries.get(lock_of[s], {})}


def forget(clone: Path, lock_of: dict[str, str], stages: list[str]) -> None:
    """Drop the entries of ``stages`` from the clone's lock files, so that only a stage that really
    ran there has an entry to compare (and the runner never skips one as unchanged)."""
    from dvc.utils.serialize import modify_yaml   # DVC's own lock writer: its format, unchanged
    for lock in sorted({lock_of[s] for s in stages}):
        if (clone / lock).is_file():
            with modify_yaml(str(clone / lock)) as data:
                for stage in stages:
                    if lock_of[stage] == lock:
                        (data.get("stages") or {}).pop(stage, None)


def compare(committed: dict[str, tuple], fresh: dict[str, tuple], stages: list[str],
            names: tuple[str, str] = ("committed", "fresh")) -> list[str]:
    """One line per stage of ``stages`` whose outputs in ``fresh`` differ from ``committed``
    (a missing entry on either side is a difference too). ``names`` label the two sides: the
    commit and the fresh run, or the two runs of ``--twice`` (``("run a", "run b")``)."""
    absent = {"committed": "not in the commit's lock files (the results were committed without it)",
              "fresh": "the fresh run wrote no lock entry"}
    lines = []
    for stage in stages:
        gone = [name for name, side in zip(names, (committed, fresh)) if stage not in side]
        if gone:
            lines.append(f"{stage}: " + (absent[gone[0]] if gone[0] in absent
                                         else f"{' and '.join(gone)} wrote no lock entry"))
            continue
        old, new = dict(committed[stage]), dict(fresh[stage])
        for path in sorted(set(old) | set(new)):
            if old.get(path) != new.get(path):
                lines.append(f"{stage}: {path}: {names[0]} {old.get(path)}, {names[1]} {new.get(path)}")
    return lines


def differing_files(a: Path, b: Path, paths: list[str]) -> list[str]:
    """The files among ``paths`` (relative) whose bytes differ between the trees ``a`` and ``b``, or
    that are missing from either (a tracked output neither run wrote back counts too)."""
    def digest(path: Path) -> str | None:
        return hashlib.sha256(path.read_bytes()).hexdigest() if path.is_file() else None
    return [path for path in sorted(paths) if (d := digest(a / path)) is None or d != digest(b / path)]


def cpu_bf16() -> str:
    """Which native bf16 this CPU has, probed as ``precision: auto`` probes it (dualcross.runtime)."""
    import torch
    from dualcross.runtime import cpu_supports_bf16
    if not cpu_supports_bf16():
        return "no native bf16"
    return "AMX" if torch.cpu._is_amx_tile_supported() else "AVX512-BF16, no AMX"


def simd() -> str:
    """The vector code numpy and OpenBLAS chose on this CPU: the world's bytes depend on it (numpy's
    dispatched loops and OpenBLAS's kernel round differently), as training's depend on bf16."""
    try:
        from numpy._core._multiarray_umath import __cpu_features__ as features
    except ImportError:
        features = {}
    levels = [lvl for lvl in ("X86_V4", "X86_V3", "X86_V2") if features.get(lvl)]
    try:
        from threadpoolctl import threadpool_info
        blas = next((i.get("architecture") for i in threadpool_info() if i.get("internal_api") == "openblas"), None)
    except ImportError:
        blas = None
    return f"numpy {levels[0] if levels else 'baseline'}" + (f", OpenBLAS {blas}" if blas else "")


def precision_mismatch(root: Path, rev: str, clone: Path, paths: list[str]) -> list[str]:
    """The committed metrics files among ``paths`` made in another precision than this machine would
    use for the clone's params (``precision: auto`` is bf16 only on a CPU with native bf16): such
    results cannot come out the same here, whatever the code does."""
    import json
    import torch
    from dualcross import config
    from dualcross.runtime import resolve_precision
    made = {path: json.loads(_git(root, "show", f"{rev}:{path}")).get("precision")
            for path in paths if path.startswith("metrics/eval/") and path.endswith(".json")}
    if not any(made.values()):
        return []
    ev = config.load(clone / "params.yaml").eval
    # Not runtime.resolve_device: it claims a GPU when several are visible, and this only asks which kind.
    device = torch.device("cuda" if ev.device in ("auto", "cuda") and torch.cuda.is_available() else "cpu")
    here = resolve_precision(ev.precision, device)
    return [f"{path}: made in {p}, this machine runs {here}" for path, p in sorted(made.items()) if p and p != here]


@dataclass
class Prepared:
    """A fresh clone made ready by :func:`prepare`: its stages, their committed outputs."""
    clone: Path
    pipeline: object              # dualcross.runner.Pipeline of the clone
    stages: list[str]
    chain: set[str]
    committed: dict
    removed: int                  # git-tracked output files deleted in the clone


def prepare(root: Path, rev: str, clone: Path, targets: list[str]) -> Prepared | str:
    """Clone ``rev`` into ``clone`` with an empty DVC cache of its own, drop the lock entries of
    ``targets`` and everything upstream there and delete their git-tracked outputs (steps 1-2 of
    the module docstring). A message (str) instead when it cannot."""
    clone.parent.mkdir(parents=True, exist_ok=True)
    subprocess.run(["git", "clone", "--quiet", "--no-checkout", str(root), str(clone)], check=True)
    subprocess.run(["git", "-C", str(clone), "checkout", "--quiet", "--detach", rev], check=True)
    # Its own empty cache whatever the global, system or committed DVC config says (a shared cache
    # would let DVC check the data stages out of it instead of computing them). The runner never
    # pulls, so a configured remote is not read.
    (clone / ".dvc" / "config.local").write_text("[cache]\n    dir = cache\n")
    from dvc.repo import Repo
    with Repo(str(clone)) as repo:
        cache = Path(repo.cache.local.path).resolve()
    if not cache.is_relative_to(clone.resolve()) or (cache.exists() and any(cache.iterdir())):
        return f"the clone's DVC cache {cache} is not a new folder inside it"

    pipeline = pipeline_graph(clone)
    try:
        chain = with_upstream(pipeline.order, pipeline.upstream, targets, pipeline.address)
    except ValueError as err:
        return str(err)
    stages = [s for s in pipeline.order if s in chain]
    committed = of_stages(committed_outputs(root, rev), pipeline.lock, stages)
    forget(clone, pipeline.lock, stages)
    tracked = set(_git(clone, "ls-files").splitlines())
    removed = 0
    for stage in stages:
        for path, _ in committed.get(stage, ()):
            for file in [f for f in tracked if f == path or f.startswith(path.rstrip("/") + "/")]:
                (clone / file).unlink(missing_ok=True)
                removed += 1
    return Prepared(clone, pipeline, stages, chain, committed, removed)


def runner_command(jobs: int, targets: list[str]) -> tuple[list[str], dict]:
    """The runner's command line and environment for a clone: the caller's settings stay out, DVC's
    and MLflow's (the clone's own cache and store: a check adds no runs to the user's), this
    project's, and Python's import path (the clone's code runs)."""
    env = {k: v for k, v in os.environ.items()
           if not k.startswith(ENV_DROPPED_PREFIXES) and k not in ENV_DROPPED}
    env["PATH"] = os.path.dirname(sys.executable) + os.pathsep + os.environ.get("PATH", "")
    return [sys.executable, "-m", "dualcross.runner", "-j", str(max(1, jobs)), *targets], env


def fresh_problems(prep: Prepared) -> tuple[dict[str, tuple], list[str]]:
    """(the outputs the clone's run wrote for the chosen stages, the stages ``dvc status`` there
    does not call up to date, as lines)."""
    fresh = {lock: lock_outputs(prep.clone, [lock]) for lock in set(prep.pipeline.lock.values())}
    stale = sorted(stale_stages(prep.clone, pipeline_graph(prep.clone)) & prep.chain)
    return (of_stages(fresh, prep.pipeline.lock, prep.stages),
            [f"{stage}: dvc status says it is not up to date in {prep.clone.name}" for stage in stale])


def clone_exists(clone: Path) -> bool:
    """True, and says so, when ``clone`` is there already: a check never reuses a clone."""
    if clone.exists():
        print(f"reprocheck: {clone} exists; remove it (a fresh clone is the point) or pass --dir", file=sys.stderr)
    return clone.exists()


def twice(root: Path, rev: str, base: Path, args) -> int:
    """``--twice``: two fresh clones run the same stages side by side and are compared with each
    other (module docstring)."""
    clones = [base.with_name(base.name + "-a"), base.with_name(base.name + "-b")]
    if any(clone_exists(clone) for clone in clones):
        return 2
    preps = []
    for clone in clones:
        prep = prepare(root, rev, clone, args.targets)
        if isinstance(prep, str):
            print(f"reprocheck: {prep}", file=sys.stderr)
            for made in clones:             # nothing ran: leave no clone to stop the next check
                shutil.rmtree(made, ignore_errors=True)
            return 2
        preps.append(prep)
    a, b = preps
    cpu = f"{cpu_bf16()}; {simd()}"
    each = max(1, args.jobs // 2)
    log = b.clone / "reprocheck-run.log"
    print(f"reprocheck --twice: commit {rev[:12]}, {len(a.stages)} stage(s) run in two fresh clones at once, "
          f"{each} at a time in each ({os.path.relpath(a.clone, root)}, {os.path.relpath(b.clone, root)}; "
          f"CPU: {cpu}); the second clone's output goes to {os.path.relpath(log, root)}")
    cmd, env = runner_command(each, args.targets)
    with open(log, "w") as out:
        second = subprocess.Popen(cmd, cwd=b.clone, env=env, stdout=out, stderr=subprocess.STDOUT)
        try:
            rc_a = subprocess.run(cmd, cwd=a.clone, env=env).returncode
        except BaseException:               # stopped (Ctrl-C) or failed: the second runner stops too
            second.send_signal(signal.SIGINT)
            second.wait()
            raise
        rc_b = second.wait()
    failed = [f"{p.clone.name} (exit {rc})" for p, rc in ((a, rc_a), (b, rc_b)) if rc != 0]
    if failed:
        print(f"reprocheck: the run failed in {', '.join(failed)}; the clones are kept in "
              f"{os.path.relpath(base.parent, root)}", file=sys.stderr)
        return rc_a or rc_b

    (out_a, stale_a), (out_b, stale_b) = fresh_problems(a), fresh_problems(b)
    problems = compare(out_a, out_b, a.stages, names=("run a", "run b")) + stale_a + stale_b
    tracked = [p for p in _git(a.clone, "ls-files").splitlines() if not p.endswith("dvc.lock")]
    problems += [f"{path}: differs between the two runs" for path in differing_files(a.clone, b.clone, tracked)]
    outputs = sum(len(out_a.get(s, ())) for s in a.stages)
    as_committed = [s for s in a.stages if s in a.committed and a.committed[s] == out_a.get(s)]
    if problems:
        print(f"reprocheck: NOT deterministic: {len(problems)} difference(s) between the two runs of "
              f"{len(a.stages)} stage(s):")
        print("\n".join("  " + line for line in problems))
        print(f"reprocheck: the clones are kept in {os.path.relpath(base.parent, root)}")
        return 1
    print(f"reprocheck --twice: the two runs agree: {len(a.stages)} stage(s), {outputs} output hash(es) and every "
          f"git-tracked file identical (CPU: {cpu}); {len(as_committed)} of the {len(a.stages)} stage(s) also "
          f"match commit {rev[:12]}'s lock files (the committed results are those of the machine kind that made them)")
    if not args.keep:
        for clone in clones:
            shutil.rmtree(clone)
    return 0


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("targets", nargs="+", metavar="STAGE",
                    help="the stages to reproduce, as the runner takes them ('evaluate@day2night-*-0', quoted); "
                         "what they depend on runs too")
    ap.add_argument("-j", "--jobs", type=int, default=max(1, os.cpu_count() or 1),
                    help="stages at once (with --twice: in both clones together)")
    ap.add_argument("--dir", type=Path, default=None,
                    help=f"where to clone (default {CLONE_DIR}/<commit> in this repository; it must not exist; "
                         f"--twice adds -a and -b)")
    ap.add_argument("--keep", action="store_true", help="keep the clone after a passing check")
    ap.add_argument("--anyway", action="store_true",
                    help="run even when the committed metrics were made in another precision than this machine uses")
    ap.add_argument("--twice", action="store_true",
                    help="run the stages in two fresh clones at once and compare them with each other, not with "
                         "the commit: the check for a machine kind other than the one that made the results")
    args = ap.parse_args(argv)

    root = Path(_git(Path.cwd(), "rev-parse", "--show-toplevel").strip())
    rev = _git(root, "rev-parse", "HEAD").strip()
    clone = args.dir or root / CLONE_DIR / rev[:12]
    dirty = [line for line in _git(root, "status", "--porcelain", "--untracked-files=no").splitlines()]
    if dirty:
        print(f"reprocheck: note: the working tree differs from HEAD in {len(dirty)} tracked file(s); "
              f"the check is of the commit {rev[:12]}, not of them")
    if args.twice:
        return twice(root, rev, clone, args)
    if clone_exists(clone):
        return 2
    prep = prepare(root, rev, clone, args.targets)
    if isinstance(prep, str):
        print(f"reprocheck: {prep}", file=sys.stderr)
        return 2
    stages, committed = prep.stages, prep.committed
    cpu = f"{cpu_bf16()}; {simd()}"
    mismatch = precision_mismatch(root, rev, clone, [p for s in stages for p, _ in committed.get(s, ())])
    if mismatch and not args.anyway:
        print(f"reprocheck: {len(mismatch)} committed metrics file(s) of these stages were made in another precision "
              f"than this machine (CPU: {cpu}) uses, so they cannot be reproduced here; run the check on the "
              f"machine kind that made them (README, 'The committed results'), or pass --twice to check that two "
              f"fresh runs here agree, or --anyway to run it regardless:\n"
              + "\n".join("  " + line for line in mismatch[:5]) + ("\n  ..." if len(mismatch) > 5 else ""),
              file=sys.stderr)
        shutil.rmtree(clone)
        return 2
    print(f"reprocheck: commit {rev[:12]}, {len(stages)} stage(s) to reproduce in {os.path.relpath(clone, root)} "
          f"(CPU: {cpu}); deleted their {prep.removed} git-tracked output file(s) there first")

    cmd, env = runner_command(args.jobs, args.targets)
    rc = subprocess.run(cmd, cwd=clone, env=env).returncode
    if rc != 0:
        print(f"reprocheck: the run in the clone failed (exit {rc}); the clone is kept in "
              f"{os.path.relpath(clone, root)}", file=sys.stderr)
        return rc

    fresh, problems_stale = fresh_problems(prep)
    problems = compare(committed, fresh, stages) + problems_stale
    # The lock files are compared by hash above: DVC may rewrite an identical entry in another order.
    changed = [entry[3:] for entry in _git(clone, "status", "--porcelain", "-z", "--untracked-files=no").split("\0")
               if entry and not entry[3:].endswith("dvc.lock")]
    problems += [f"{path}: differs from the commit (git status in the clone)" for path in changed]
    outputs = sum(len(committed.get(s, ())) for s in stages)
    if problems:
        print(f"reprocheck: NOT reproduced: {len(problems)} difference(s) in {len(stages)} stage(s):")
        print("\n".join("  " + line for line in problems))
        print(f"reprocheck: the clone is kept in {os.path.relpath(clone, root)}")
        return 1
    print(f"reprocheck: reproduced: {len(stages)} stage(s), {outputs} output hash(es) equal to commit {rev[:12]}'s "
          f"lock files, dvc status clean, every git-tracked file byte-identical (CPU: {cpu})")
    if not args.keep:
        shutil.rmtree(clone)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
