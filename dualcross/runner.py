"""Run the DVC pipeline with independent stages in parallel: ``python -m dualcross.runner -j 2``.

``dvc repro`` runs one stage at a time. On 2 cores, two 1-thread trainings at once train more
steps per hour than one 2-thread training (benchmarks/bench_step.py), and results are
bit-identical at a fixed thread count (dualcross.runtime), so this runner keeps ``jobs`` stages
running at once. It does not replace DVC's bookkeeping, it drives it:

0. When params.yaml changed, the ``params`` stage (a few seconds: it validates the file and
   writes what each stage kind reads) runs first, before anything is planned, so that ``dvc
   status`` then sees exactly which stages read a changed value (``-S lambda_T=0.5``: only the
   students with a teacher term) and the time estimate counts only those.
1. ``dvc status`` gives the stages that are out of date; with every stage downstream of them
   (their outputs will change) they are the stages to run, in DVC's own DAG order, regrouped
   chain by chain (:func:`chain_order`: seed 0 of the first shift, teachers to evaluations, then
   the next shift), so that a long run has whole shifts' results early and the report of a
   stopped run is filled shift by shift instead of holding every teacher and no evaluation.
2. A stage starts when every stage it depends on has finished, as
   ``dvc --wait-for-lock repro --single-item <stage>`` (a stage of ``pipelines/`` with its file,
   ``pipelines/student/day2night-0/dvc.yaml:student@...``; the runner's own messages, logs and
   timings use the stage name alone, which is unique across the files): DVC itself checks the stage, removes its
   outputs, runs it, caches the outputs and writes its entry of its lock file. DVC releases its
   repository lock while a stage's command runs and takes per-path read/write locks, so
   independent stages run side by side; ``--wait-for-lock`` makes the short lock-holding parts
   queue instead of failing. When a stage's outputs come out with the hashes they had before (its
   ``dvc.lock`` entry), a stage downstream that is not out of date itself and whose upstream
   stages all came out unchanged is not started at all: DVC would only confirm it is up to date
   (a few seconds of DVC start-up per stage, minutes over a whole matrix).
3. Each stage's output goes to ``.dvc/tmp/runner/<stage>.log``; a failure stops new stages from
   starting, lets the running ones finish, prints the failed stage's log tail and exits non-zero.
   Everything finished stays finished: the next run starts from there.
4. Ctrl-C or SIGTERM stops the run cleanly: every running stage (DVC and its command, started in
   a process group of its own) gets SIGINT, as a terminal's Ctrl-C would give it, and is killed
   if it has not stopped within ``STOP_GRACE_S``; the runner then says what finished, what it
   stopped and how to resume, and exits 130. A stage is never left running on its own after the
   runner has gone (which a signal to the runner alone would otherwise do).

Stage names (or shell patterns of them) after the options limit a run to those stages and what
they depend on, as ``dvc repro <targets>`` does: ``python -m dualcross.runner -j 2
'evaluate@day2night-*'``.

The caching, the lock files and the MLflow records are exactly those of ``dvc repro`` (a second
run, or a plain ``dvc repro``, finds nothing to do).
"""
from __future__ import annotations

import argparse
import os
import re
import signal
import subprocess
import sys
import time
from dataclasses import dataclass
from pathlib import Path

LOG_DIR = Path(".dvc") / "tmp" / "runner"
# The lock files of the pipeline: the root's, detection's, and one per matrix stage kind, shift and
# seed (dvc.yaml says why); pipelines/<kind>/dvc.lock is where the matrix stages were before.
LOCK_GLOBS = ("dvc.lock", "pipelines/*/dvc.lock", "pipelines/*/*/dvc.lock")
STOP_GRACE_S = 60.0         # after SIGINT, how long a stopping stage may take before it is killed


def _dvc(*args: str, capture: bool = True) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "dvc", *args], capture_output=capture, text=True)


@dataclass
class Pipeline:
    """The stages of every dvc.yaml of the repository, by stage name."""
    order: list[str]                 # DVC's topological order
    upstream: dict[str, set[str]]    # stage -> the stages it depends on
    address: dict[str, str]          # stage -> what ``dvc repro`` takes (a root stage: its name)
    lock: dict[str, str]             # stage -> its lock file, relative to the root

    def by_lock(self) -> dict[str, set[str]]:
        files: dict[str, set[str]] = {}
        for stage, lock in self.lock.items():
            files.setdefault(lock, set()).add(stage)
        return files


def pipeline_graph(root: Path) -> Pipeline:
    """Every stage of the repository's dvc.yaml files, with DVC's dependency graph."""
    from dvc.repo import Repo
    with Repo(str(root)) as repo:
        graph = repo.index.graph
        import networkx as nx
        def name(s) -> str:              # a stage of a .dvc file (dvc add / import) has no name
            return getattr(s, "name", None) or s.addressing
        address, lock = {}, {}
        for s in graph.nodes:
            if name(s) in address:
                raise RuntimeError(f"runner: stage name {name(s)!r} is in two dvc.yaml files ({address[name(s)]}, "
                                   f"{s.addressing}); the runner names stages without their file")
            address[name(s)] = s.addressing
            lock[name(s)] = os.path.relpath(os.path.join(os.path.dirname(s.dvcfile.path), "dvc.lock"), root)
        order = [name(s) for s in reversed(list(nx.topological_sort(graph)))]
        upstream = {name(s): {name(d) for d in graph.successors(s)} for s in graph.nodes}
    return Pipeline(order, upstream, address, lock)


def stale_stages(root: Path, pipeline: Pipeline) -> set[str]:
    """Stages DVC reports as changed (deps, outs, params or command), by name."""
    from dvc.repo import Repo
    name = {addr: stage for stage, addr in pipeline.address.items()}
    with Repo(str(root)) as repo:
        return {name.get(addr, addr) for addr in repo.status()}


def to_run(order: list[str], upstream: dict[str, set[str]], stale: set[str]) -> list[str]:
    """The stale stages and every stage downstream of one, in topological order."""
    chosen: set[str] = set()
    for stage in order:
        if stage in stale or upstream[stage] & chosen:
            chosen.add(stage)
    return [s for s in order if s in chosen]


def with_upstream(order: list[str], upstream: dict[str, set[str]], patterns: list[str],
                  address: dict[str, str] | None = None) -> set[str]:
    """The stages that match one of ``patterns`` and every stage they depend on, what ``dvc repro
    <targets>`` would consider. A pattern is shell-style and matches a stage name
    (``evaluate@day2night-*``) or a DVC address (``pipelines/evaluate/day2night-0/dvc.yaml:evaluate@*``,
    ``address``: {stage: its address}); a dvc.yaml path alone means all of its stages.
    ValueError naming a pattern that matches no stage."""
    from fnmatch import fnmatchcase
    address = address or {}
    chosen: set[str] = set()
    for pattern in patterns:
        found = {s for s in order if fnmatchcase(s, pattern) or fnmatchcase(address.get(s, s), pattern)
                 or address.get(s, s).startswith(pattern.rstrip("/") + ":")}
        if not found:
            raise ValueError(f"no stage of the pipeline matches {pattern!r} (stage names look like "
                             f"'student@day2night-dualcross-0', 'evaluate@day2night-*', 'report')")
        chosen |= found
    todo = list(chosen)
    while todo:
        for up in upstream[todo.pop()]:
            if up not in chosen:
                chosen.add(up)
                todo.append(up)
    return chosen


def chain_order(todo: list[str]) -> list[str]:
    """``todo`` (in DAG order) regrouped by matrix chain: the stages before the first matrix
    stage, then every ``<kind>@<shift>-<method>-<seed>`` grouped by (seed, shift) in the order the
    chains first appear, then the rest (report). Within a group the DAG order is kept, and a stage
    still starts only when its upstream stages are done, so the order is always valid."""
    from dualcross.tables import key_shift_seed

    def chain(stage: str) -> tuple[str, str] | None:
        name = stage.split("@", 1)
        if len(name) < 2:
            return None
        try:
            shift, seed = key_shift_seed(name[1])     # a key with a suffix (-sweeps2, -night0.25) too
        except ValueError:
            return None
        return seed, shift
    first = next((i for i, s in enumerate(todo) if chain(s)), len(todo))
    chains: dict[tuple[str, str], int] = {}
    for stage in todo:
        key = chain(stage)
        if key and key not in chains:
            chains[key] = len(chains)
    seeds = sorted({k[0] for k in chains}, key=int)
    shifts = list(dict.fromkeys(k[1] for k in chains))

    def key(item: tuple[int, str]) -> tuple:
        index, stage = item
        c = chain(stage)
        if c is None:
            return (0 if index < first else 2, 0, 0, index)
        return (1, seeds.index(c[0]), shifts.index(c[1]), index)
    return [stage for _, stage in sorted(enumerate(todo), key=key)]


def lock_files(root: Path) -> list[Path]:
    """The lock files that exist: the root's, then one per stage kind (``LOCK_GLOBS``)."""
    return [path for pattern in LOCK_GLOBS for path in sorted(root.glob(pattern)) if path.is_file()]


def lock_entries_of(text: str) -> dict[str, tuple]:
    """{stage: its outputs' (path, hash) pairs, sorted} of a lock file's text."""
    import yaml
    stages = (yaml.load(text, Loader=getattr(yaml, "CSafeLoader", yaml.SafeLoader)) or {}).get("stages", {})
    return {name: tuple(sorted((o["path"], o.get("md5")) for o in entry.get("outs", [])))
            for name, entry in stages.items()}


def _lock_entries(path: Path) -> dict[str, tuple]:
    """:func:`lock_entries_of` one lock file. Read while other DVC processes may write the file:
    a partial read is retried."""
    import yaml
    for attempt in range(20):
        try:
            return lock_entries_of(path.read_text() if path.is_file() else "")
        except (yaml.YAMLError, AttributeError, KeyError, TypeError):
            time.sleep(0.2 * (attempt + 1))
    raise RuntimeError(f"runner: cannot read {path} (it stayed malformed for several seconds)")


def lock_outputs(root: Path, locks: list[str] | None = None) -> dict[str, tuple]:
    """{stage: its outputs' (path, hash) pairs} from the lock files (``locks``, relative to the
    root; default every one there is), {} before the first run."""
    found: dict[str, tuple] = {}
    for path in ([root / lock for lock in locks] if locks is not None else lock_files(root)):
        found.update(_lock_entries(path))
    return found


def prune_lock(root: Path, stages: dict[str, set[str]], dry: bool = False) -> tuple[list[str], list[str]]:
    """Tidy the lock files for the pipeline as it is, and return (the stages whose entry moved,
    the stages whose entry was dropped). The entry of a stage that is now in another dvc.yaml (one
    moved by a new layout, or to the file of its shift and seed) moves to that file's lock, unless
    that lock has one for it already; when several old files hold one, the deepest (the newest
    layout) wins. The entries of stages no longer in the pipeline (a table, shift, method or seed
    chosen before), and old copies of entries that moved, are dropped; a lock file left with no
    entry is removed. ``stages``: {lock file relative to the root: the stages of its dvc.yaml}.

    A moved entry is the stage's record as it was (command, dependencies and outputs, each path
    relative to the root where every stage runs), so DVC finds the stage up to date in its new file
    and nothing re-runs. The new files are written before the old ones lose the entries, so an
    interruption leaves a copy too many (dropped the next time), never one too few. DVC keeps
    entries of gone stages for good (treeverse/dvc#5293), and since it rewrites the whole lock
    after every stage while holding its repository lock (benchmarks/bench_stage_overhead.py),
    each one slows every later stage. Git keeps the old lock; a stage that comes back with the
    same inputs is restored from DVC's run cache without running (an evaluation), or, for a
    training (persist outputs, which the run cache leaves out), starts from the checkpoint still
    in its folder. ``dry``: only say which."""
    from dvc.utils.serialize import modify_yaml   # DVC's own lock writer: its format, unchanged
    home = {stage: lock for lock, names in stages.items() for stage in names}
    files = lock_files(root)
    present = {path: _lock_entries(path) for path in files}
    gone = {path: sorted(n for n in entries if n not in stages.get(path.relative_to(root).as_posix(), set()))
            for path, entries in present.items()}
    source: dict[str, Path] = {}                  # stage -> the file its moving entry comes from
    for path in sorted(files, key=lambda f: len(f.relative_to(root).parts)):     # deepest last: it wins
        for name in gone[path]:
            target = home.get(name)
            if target is not None and name not in present.get(root / target, {}):
                source[name] = path
    moved = sorted(source)
    dropped = sorted({n for names in gone.values() for n in names} - set(source))
    if dry:
        return moved, dropped
    from dvc.utils.serialize._yaml import parse_yaml_for_update
    by_target: dict[str, dict[str, Path]] = {}
    for name, path in source.items():
        by_target.setdefault(home[name], {})[name] = path
    # each old file parsed once (a round-trip parse of a big lock takes seconds), not once per target
    raw = {path: parse_yaml_for_update(path.read_text(), str(path)) for path in set(source.values())}
    for target, entries in by_target.items():
        (root / target).parent.mkdir(parents=True, exist_ok=True)
        with modify_yaml(str(root / target)) as data:
            data.setdefault("schema", "2.0")
            data.setdefault("stages", {})
            for name, path in entries.items():
                data["stages"][name] = raw[path]["stages"][name]
    for path in files:
        if not gone[path]:
            continue
        with modify_yaml(str(path)) as data:
            for name in gone[path]:
                data["stages"].pop(name, None)
            empty = not data["stages"]
        if empty and path != root / "dvc.lock":
            path.unlink()
    return moved, dropped


def needs_start(stage: str, stale: set[str], upstream: dict[str, set[str]], inside: set[str],
                changed: dict[str, bool]) -> bool:
    """Whether a stage whose upstream stages have finished must be handed to DVC: it is out of
    date itself, or one of the stages of this run it depends on came out changed."""
    return stage in stale or any(changed.get(u, True) for u in upstream[stage] & inside)


def _log_name(stage: str) -> str:
    return stage.replace("@", "__").replace("/", "_") + ".log"


def _repro(address: str, log, env: dict) -> subprocess.Popen:
    """DVC checking and running one stage (its DVC address), its output into ``log``, in a process
    group of its own (so that :func:`stop_stages` reaches DVC and the stage's command together)."""
    return subprocess.Popen([sys.executable, "-m", "dvc", "--wait-for-lock", "repro", "--single-item", address],
                            stdout=log, stderr=subprocess.STDOUT, env=env, start_new_session=True)


def stop_stages(procs: list[subprocess.Popen], grace_s: float = STOP_GRACE_S) -> list[int]:
    """SIGINT to each running stage's process group (DVC, then its command, stop as on Ctrl-C), then
    SIGKILL to the groups still alive after ``grace_s``; the exit codes."""
    def signal_group(proc: subprocess.Popen, sig: int) -> None:
        try:
            os.killpg(proc.pid, sig)
        except ProcessLookupError:
            pass                                     # already gone
    for proc in procs:
        if proc.poll() is None:
            signal_group(proc, signal.SIGINT)
    deadline = time.monotonic() + grace_s
    for proc in procs:
        try:
            proc.wait(timeout=max(0.0, deadline - time.monotonic()))
        except subprocess.TimeoutExpired:
            signal_group(proc, signal.SIGKILL)
            proc.wait()
    return [proc.returncode for proc in procs]


class _Stop(Exception):
    """SIGTERM, raised in the main loop as Ctrl-C is."""


def _raise_stop(signum, frame):
    raise _Stop()


def _log_tail(stage: str, lines: int = 25) -> str:
    tail = (LOG_DIR / _log_name(stage)).read_text(errors="replace").strip().splitlines()[-lines:]
    return "\n  ".join(tail)


# --------------------------------------------------------------------------------------------
# How long a run will take: the durations of earlier stage runs on this machine
# --------------------------------------------------------------------------------------------

DURATIONS = LOG_DIR / "durations.json"
STEPS_LINE = re.compile(r": (\d+) steps in (\d+) s \(")
TRAIN_BAR = re.compile(r"\| *(\d+)/(\d+) \[[^\]]*(?:step/s|s/step)")      # a training's tqdm bar


def measured_seconds(log: str, took: float) -> float | None:
    """How long a stage takes, from one run of it (its log and wall time): the wall time, except
    for a training that did not train all its steps in this run, which says nothing (None). Such
    a training resumed from a checkpoint: a finished one (the stage re-ran for a dependency that
    does not change the result, or moved to another dvc.yaml: a few seconds) or that of a stopped
    run (part of the steps)."""
    bars = TRAIN_BAR.findall(log)
    if not bars:
        return took
    trained = STEPS_LINE.search(log)
    return took if trained and int(trained.group(1)) == int(bars[-1][1]) else None


def stage_kind(stage: str) -> str:
    """``student@day2night-dualcross-0`` -> ``student:dualcross`` (shift and seed dropped: a
    method's stages take about as long on every shift); a stage without a matrix is its own kind."""
    name, _, item = stage.partition("@")
    parts = item.split("-")
    return f"{name}:{'-'.join(parts[1:-1])}" if len(parts) >= 3 else stage


def read_durations(log_dir: Path) -> dict[str, float]:
    """{stage: seconds} of earlier runs: what the runner recorded, and for a training without a
    record the "N steps in X s" line its log ends with."""
    import json
    found: dict[str, float] = {}
    if log_dir.is_dir():
        for log in sorted(log_dir.glob("*.log")):
            text = log.read_text(errors="replace")
            match = STEPS_LINE.search(text)
            if match and measured_seconds(text, 0.0) is not None:      # all its steps, in this log
                found[log.stem.replace("__", "@", 1)] = float(match.group(2))
    recorded = log_dir / DURATIONS.name
    if recorded.is_file():
        try:
            found.update({k: float(v) for k, v in json.loads(recorded.read_text()).items()})
        except ValueError:
            pass                                 # a damaged record: the logs still count
    return found


def record_duration(log_dir: Path, stage: str, seconds: float) -> None:
    import json
    path = log_dir / DURATIONS.name
    try:
        known = json.loads(path.read_text()) if path.is_file() else {}
    except ValueError:
        known = {}
    known[stage] = round(seconds, 1)
    tmp = path.with_suffix(".tmp")
    tmp.write_text(json.dumps(known, indent=0, sort_keys=True))
    os.replace(tmp, path)


def estimate(todo: list[str], jobs: int,
             durations: dict[str, float]) -> tuple[float | None, int, list[str]]:
    """(about how many seconds the estimable stages of ``todo`` take at ``jobs`` stages at once,
    how many of them have a measurement of their own or of their kind, the stages with nothing to
    go on). A stage without either counts as the median of its stage's measurements (any student,
    any evaluation: a method not run before on this machine). A stage whose stage name has never
    run here (the first run on a new machine) is not guessed from other stages: a 15 s ``params``
    stage says nothing about a 5 min training. Seconds are None when no stage is estimable."""
    by_kind: dict[str, list[float]] = {}
    by_stage: dict[str, list[float]] = {}
    for stage, seconds in durations.items():
        by_kind.setdefault(stage_kind(stage), []).append(seconds)
        by_stage.setdefault(stage.split("@")[0], []).append(seconds)

    def median(values: list[float]) -> float:
        return sorted(values)[len(values) // 2]
    total, measured, unknown = 0.0, 0, []
    for stage in todo:
        if stage in durations:
            total, measured = total + durations[stage], measured + 1
        elif stage_kind(stage) in by_kind:
            total, measured = total + median(by_kind[stage_kind(stage)]), measured + 1
        elif stage.split("@")[0] in by_stage:
            total += median(by_stage[stage.split("@")[0]])
        else:
            unknown.append(stage)
    if len(unknown) == len(todo):
        return None, 0, unknown
    return total / max(1, jobs), measured, unknown


def _kinds(stages: list[str]) -> str:
    """"2 student, 2 evaluate, 1 report": how many stages of each kind, in order of appearance."""
    from collections import Counter
    return ", ".join(f"{n} {k}" for k, n in Counter(s.split("@")[0] for s in stages).items())


def plan_lines(todo: list[str], stale: set[str], jobs: int, durations: dict[str, float]) -> list[str]:
    """What the runner prints before it starts: the stages to check or run; those out of date
    themselves (they will run) with about how long they take; and the stages below them, which
    run only if a stage they depend on comes out changed (a retrained model does; a re-run that
    gives the same bytes does not), with the most they would add."""
    own = [s for s in todo if s in stale]
    below = [s for s in todo if s not in stale]
    lines = [f"runner: {len(todo)} stages to check or run, {jobs} at a time: {_kinds(todo)}"]
    seconds, measured, unknown = estimate(own, jobs, durations)
    if seconds is None:
        lines.append(f"runner: {len(own)} out of date themselves ({_kinds(own)}); no earlier timings of these "
                     "stages on this machine yet to estimate the time from")
    else:
        line = (f"runner: {len(own)} out of date themselves ({_kinds(own)}): about {seconds / 60:.0f} min "
                f"at {jobs} at a time, from the durations of earlier runs on this machine ({measured} of "
                f"{len(own)} measured, by stage or by method")
        if unknown:
            line += f"; not counted: {len(unknown)} ({_kinds(unknown)}), never run on this machine"
        lines.append(line + ")")
    if below:
        extra, _, unknown = estimate(below, jobs, durations)
        lines.append(f"runner: the other {len(below)} ({_kinds(below)}) run only if a stage they depend on comes "
                     "out changed" + (f": up to about {extra / 60:.0f} min more" if extra is not None else "")
                     + (f" (not counting {len(unknown)} never run here)" if unknown and extra is not None else ""))
    return lines


def _run_params_first(root: Path, env: dict) -> bool:
    """Run the ``params`` stage alone (step 0 of the module docstring); False when it failed (its
    log tail is printed: a params.yaml error names the key)."""
    LOG_DIR.mkdir(parents=True, exist_ok=True)
    print("runner: params.yaml changed: running the params stage first, so that the plan below sees which "
          "stages read a changed value")
    start = time.perf_counter()
    with open(LOG_DIR / _log_name("params"), "w") as log:
        proc = _repro("params", log, env)
        try:
            code = proc.wait()
        except KeyboardInterrupt:
            stop_stages([proc])
            raise
    text = (LOG_DIR / _log_name("params")).read_text(errors="replace")
    if code != 0:
        print(f"runner: the params stage failed; the end of its log:\n  {_log_tail('params')}", file=sys.stderr)
        return False
    took = time.perf_counter() - start
    if "Running stage 'params'" in text:
        record_duration(LOG_DIR, "params", took)
        print(f"runner: params done in {took:.0f} s")
    return True


def run(root: Path, jobs: int, dry: bool = False, targets: list[str] | None = None) -> int:
    from tqdm import tqdm
    os.chdir(root)
    if (root / "params.yaml").is_file():         # the run list of the chosen tables (dualcross.tables)
        from dualcross.tables import TablesError, read_params_tree, runs_of_params, summary, sync
        try:
            raw = read_params_tree(root / "params.yaml")
            changed = sync(root / "params.yaml", root / "runs.yaml", raw)
            print(f"runner: runs.yaml and the generated dvc.yaml files {'updated' if changed else 'up to date'}: "
                  f"{summary(runs_of_params(raw), raw['tables'])}")
        except (TablesError, KeyError) as err:
            print(f"runner: params.yaml: {err}", file=sys.stderr)
            return 1
    env = {**os.environ, "DVC_NO_ANALYTICS": "1", "MLFLOW_DISABLE_TELEMETRY": "true"}
    pipeline = pipeline_graph(root)
    order, upstream, address = pipeline.order, pipeline.upstream, pipeline.address
    try:
        scope = with_upstream(order, upstream, targets, address) if targets else set(order)
    except ValueError as err:
        print(f"runner: {err}", file=sys.stderr)
        return 1
    moved, dropped = prune_lock(root, pipeline.by_lock(), dry)

    def shown(names: list[str]) -> str:
        return ", ".join(names[:5]) + (f", … ({len(names) - 5} more)" if len(names) > 5 else "")
    if moved:
        print(f"runner: lock files: {'would move' if dry else 'moved'} the entries of {len(moved)} stage(s) now in "
              f"another dvc.yaml to its lock file: {shown(moved)}")
    if dropped:
        print(f"runner: lock files: {'would drop' if dry else 'dropped'} the entries of {len(dropped)} stage(s) no "
              f"longer in the pipeline: {shown(dropped)} (DVC keeps them, and every entry slows each later stage's "
              "lock update)")
    stale = stale_stages(root, pipeline)
    if "params" in stale and "params" in upstream:
        if not _run_params_first(root, env):
            return 1
        stale = stale_stages(root, pipeline)
    todo = chain_order([s for s in to_run(order, upstream, stale) if s in scope])
    if not todo:
        print("runner: data and pipelines are up to date" + (" for " + " ".join(targets) if targets else ""))
        print(where_to_look(root))
        return 0
    print("\n".join(plan_lines(todo, stale, jobs, read_durations(root / LOG_DIR))))
    if dry:
        print("\n".join(address[stage] for stage in todo))
        return 0
    LOG_DIR.mkdir(parents=True, exist_ok=True)
    pending = list(todo)
    running: dict[str, tuple[subprocess.Popen, float, object]] = {}
    done: set[str] = set()
    changed: dict[str, bool] = {}                      # finished stage -> outputs changed
    unstarted = 0
    locks = sorted(set(pipeline.lock.values()))
    before = lock_outputs(root, locks)
    failed: list[str] = []
    inside = set(todo)
    bar = tqdm(total=len(todo), desc="runner", unit="stage", dynamic_ncols=True)
    began = time.perf_counter()
    previous_term = signal.signal(signal.SIGTERM, _raise_stop)
    try:
        while pending or running:
            if not failed:
                for stage in list(pending):
                    if len(running) >= jobs:
                        break
                    if (upstream[stage] & inside) <= done:
                        if not needs_start(stage, stale, upstream, inside, changed):
                            pending.remove(stage)      # its inputs are what they were: up to date
                            done.add(stage)
                            changed[stage] = False
                            unstarted += 1
                            bar.update(1)
                            continue
                        log = open(LOG_DIR / _log_name(stage), "w")
                        proc = _repro(address[stage], log, env)
                        running[stage] = (proc, time.perf_counter(), log)
                        pending.remove(stage)
            elif not running:
                break
            time.sleep(0.5)
            for stage, (proc, start, log) in list(running.items()):
                if proc.poll() is None:
                    continue
                log.close()
                del running[stage]
                bar.update(1)
                took = time.perf_counter() - start
                text = (LOG_DIR / _log_name(stage)).read_text(errors="replace")
                ran = f"Running stage '{address[stage]}'" in text
                if proc.returncode != 0:
                    failed.append(stage)
                    bar.write(f"runner: {stage} FAILED after {took:.0f} s; log: {LOG_DIR / _log_name(stage)}")
                else:
                    done.add(stage)
                    changed[stage] = lock_outputs(root, [pipeline.lock[stage]]).get(stage) != before.get(stage)
                    if ran:
                        bar.write(f"runner: {stage} done in {took:.0f} s")
                        if measured_seconds(text, took) is not None:
                            record_duration(LOG_DIR, stage, took)
    except (KeyboardInterrupt, _Stop):
        bar.close()
        stopping = sorted(running)
        print(f"\nrunner: interrupted; stopping {len(stopping)} running stage(s): {', '.join(stopping) or 'none'}",
              file=sys.stderr)
        stop_stages([proc for proc, _, _ in running.values()])
        for _, _, log in running.values():
            log.close()
        print(f"runner: stopped after {time.perf_counter() - began:.0f} s: {len(done)} stage(s) finished, "
              f"{len(stopping)} stopped, {len(pending)} not started. Run the same command again to go on: "
              "finished stages stay finished and a stopped training resumes from its last checkpoint",
              file=sys.stderr)
        return 130
    finally:
        signal.signal(signal.SIGTERM, previous_term)
    bar.close()
    wall = time.perf_counter() - began
    if failed:
        for stage in failed:
            print(f"\nrunner: stage {stage} failed; the end of its log:\n  {_log_tail(stage)}", file=sys.stderr)
        print(f"runner: {len(failed)} stage(s) failed, {len(done)} finished, {len(pending)} not started "
              f"({wall:.0f} s); fix the cause and run again: finished stages stay finished", file=sys.stderr)
        return 1
    print(f"runner: {len(done)} stages checked or run in {wall:.0f} s ({wall / 60:.1f} min)"
          + (f"; {unstarted} not started: their inputs came out unchanged" if unstarted else ""))
    print(where_to_look(root))
    return 0


def where_to_look(root: Path) -> str:
    """What a finished run produced and where (printed at the end of a run; the report stage
    prints the same into its log)."""
    lines = ["", "Results:"]
    for path, what in (("reports/index.html", "the results page: tables, claims, curves, IoU bars, pictures (offline)"),
                       ("reports/tables.md", "the paper's tables, this pipeline's mean ± 95 % interval beside them"),
                       ("reports/claims.md", "each claim of the paper and its verdict"),
                       ("reports/figures", "loss curves and IoU bars per shift (dvc plots show)"),
                       ("metrics/headline.json", "target-val mean IoU per shift and method (dvc exp show)"),
                       ("reports/results.json", "every number, per seed and aggregated"),
                       ("data/eval", "prediction pictures per run (<shift>-<method>-<seed>/pictures/*.png)"),
                       ("reports/world/contact_sheets", "one picture per domain of the synthetic world")):
        if (root / path).exists():
            lines.append(f"  {path:30s} {what}")
    try:
        from dualcross import tracking
        from dualcross.config import load
        url = tracking.ui_url(load(root / "params.yaml").tracking.experiment)
        command = tracking.UI_COMMAND
    except Exception:                  # the store cannot be read: the command still works
        url, command = "http://127.0.0.1:5000", "mlflow ui --backend-store-uri sqlite:///mlflow.db"
    lines += [f"  MLflow: {command}",
              f"          then open {url}",
              "  Commit metrics/, plots/, reports/ and the lock files (dvc.lock, pipelines/**/dvc.lock) with the "
              "experiment: `dvc exp show` compares them."]
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("-j", "--jobs", type=int, default=max(1, os.cpu_count() or 1),
                    help="stages at once (default: the CPU count, for 1-thread stages)")
    ap.add_argument("--dry", action="store_true",
                    help="print the plan and list the stages that would run; run nothing but the params stage "
                         "(when params.yaml changed: it only validates the file and writes what each stage reads)")
    ap.add_argument("--root", default=".", help="the repository (default: the working directory)")
    ap.add_argument("targets", nargs="*", metavar="STAGE",
                    help="only these stages and what they depend on, by name or shell pattern, as in "
                         "'evaluate@day2night-*' (quote it); a DVC address with its dvc.yaml, or a dvc.yaml "
                         "alone (all its stages), also works (default: the whole pipeline)")
    args = ap.parse_args(argv)
    if signal.getsignal(signal.SIGINT) is signal.SIG_IGN:
        # Started as `... &` from a script: the shell ignores SIGINT for it, and its stages would
        # inherit that, so SIGINT would neither stop the runner nor reach a stage (only the SIGKILL
        # after STOP_GRACE_S would). A handler, unlike SIG_IGN, is not passed on to the stages.
        signal.signal(signal.SIGINT, signal.default_int_handler)
    try:
        return run(Path(args.root).resolve(), max(1, args.jobs), args.dry, args.targets)
    except KeyboardInterrupt:                    # before the main loop (which reports its own)
        print("\nrunner: interrupted before any stage but params started; nothing else ran", file=sys.stderr)
        return 130


if __name__ == "__main__":
    raise SystemExit(main())
