"""Experiment tracking: the only module that imports mlflow (lazily, inside functions).

* **Store.** ``MLFLOW_TRACKING_URI`` when set (a team server, or an absolute sqlite URI);
  otherwise ``sqlite:///<repo root>/mlflow.db``, an absolute URI. The repo root is ``DVC_ROOT``
  (set by DVC for stage commands) or the nearest folder above the working directory holding
  ``dvc.yaml`` or ``.git``; a queued / temp experiment's workspace ``<repo>/.dvc/tmp/exps/<tmp>``
  maps back to ``<repo>``, so its runs land in the main store and are not deleted with the temp
  copy (runs logged there were lost with the copy). Artifacts of a sqlite store go to ``mlruns/`` beside its database.
* **Experiment.** One per project: ``tracking.experiment`` in params.
* **One run per stage execution**, named ``<stage>/<shift>/<method>``, with the params flattened
  (``train.lr``, ``lambda_T``, ...), the per-step loss parts and learning rate, the final metrics,
  tags (git SHA + dirty flag, DVC stage, DVC experiment name and baseline revision when set,
  stage, shift, method, profile, seed) and artifacts (metrics JSON, pictures; the checkpoint as a
  path tag unless ``tracking.log_checkpoint``).
* **Unreachable store:** :func:`start_run` opens the experiment before any training and raises
  :class:`TrackingError` saying what to do. Later failures (a server that goes away mid-run)
  only warn: the losses are in the CSV file either way, and hours of training are never lost.
* **Resume.** A training run keeps its MLflow run id in a small sidecar file beside its run
  folder. A training that resumes from a checkpoint reopens that run (status back to RUNNING,
  tagged ``resumed_from_step``), so one training is one MLflow run with the whole curve; a run
  left RUNNING by a killed training that is not resumed is marked KILLED.
* ``DUALCROSS_TRACKING=off`` skips MLflow entirely (the CSV is still written).

The per-step values also go to a CSV file (``step`` first), which the stage declares as a DVC
plot; a resumed run keeps the rows up to its resume step.
"""
from __future__ import annotations

import contextlib
import csv
import json
import os
import subprocess
import time
import warnings
from pathlib import Path
from typing import Any, Mapping

PARAM_VALUE_LIMIT = 6000        # MLflow 3's maximum param value length
BATCH = 100                     # MLflow's log_batch limit of params / tags per call


class TrackingError(RuntimeError):
    """The tracking store cannot be used; raised before training starts."""


# --------------------------------------------------------------------------------------------
# Where and what
# --------------------------------------------------------------------------------------------

def store_root(start: Path | None = None) -> Path:
    """The repository whose ``mlflow.db`` is the default store (module docstring)."""
    env = os.environ.get("DVC_ROOT")
    here = Path(env) if env else Path(start or Path.cwd())
    here = here.resolve()
    if not env:
        for folder in (here, *here.parents):
            if (folder / "dvc.yaml").is_file() or (folder / ".git").exists():
                here = folder
                break
    parts = here.parts
    for i in range(len(parts) - 3):
        if parts[i:i + 3] == (".dvc", "tmp", "exps"):
            return Path(*parts[:i])
    return here


def repo_relative(path: Path) -> str:
    """``path`` relative to the repository root (tags never hold absolute paths)."""
    path = Path(path).resolve()
    code = Path(os.environ.get("DVC_ROOT") or store_root()).resolve()
    try:
        return str(path.relative_to(code))
    except ValueError:
        return os.path.relpath(path, code)


def tracking_uri() -> str:
    uri = os.environ.get("MLFLOW_TRACKING_URI", "").strip()
    return uri or f"sqlite:///{store_root() / 'mlflow.db'}"


def flatten(tree: Any, prefix: str = "") -> dict[str, Any]:
    """Nested dicts -> {"a.b.c": leaf}; lists stay leaves (a list of scenes is one param)."""
    if isinstance(tree, Mapping):
        out: dict[str, Any] = {}
        for key, value in tree.items():
            out.update(flatten(value, f"{prefix}{key}."))
        return out
    return {prefix[:-1]: tree}


def git_state(root: Path) -> dict[str, str]:
    """{"git_sha", "git_dirty"} of the checkout at ``root`` ("unknown" outside git)."""
    def git(*args: str) -> str:
        return subprocess.run(["git", *args], cwd=root, capture_output=True, text=True, timeout=20,
                              check=True).stdout.strip()
    try:
        return {"git_sha": git("rev-parse", "HEAD"),
                "git_dirty": str(bool(git("status", "--porcelain", "--untracked-files=no"))).lower()}
    except (OSError, subprocess.SubprocessError):
        return {"git_sha": "unknown", "git_dirty": "unknown"}


def run_tags(stage: str, shift: str, method: str, profile: str, seed: int) -> dict[str, str]:
    """The tags every run carries (the MLflow UI filters on them)."""
    # The code that runs: a queued experiment's temp checkout (DVC_ROOT), not the store's repo.
    code = Path(os.environ.get("DVC_ROOT") or Path.cwd())
    tags = {"stage": stage, "shift": shift, "method": method, "profile": profile, "seed": str(seed),
            **git_state(code)}
    for env, tag in (("DVC_STAGE", "dvc_stage"), ("DVC_EXP_NAME", "dvc_exp_name"),
                     ("DVC_EXP_BASELINE_REV", "dvc_exp_baseline_rev")):
        if os.environ.get(env):
            tags[tag] = os.environ[env]
    tags["mlflow.source.git.commit"] = tags["git_sha"]
    return tags


# --------------------------------------------------------------------------------------------
# The per-step CSV
# --------------------------------------------------------------------------------------------

class StepCsv:
    """Rows of per-step values; the columns are fixed by the first row written."""

    def __init__(self, path: Path) -> None:
        self.path = Path(path)
        self.columns: list[str] | None = None

    def resume(self, step: int) -> None:
        """Keep the rows up to ``step`` of an earlier (interrupted) run, or start a new file."""
        rows: list[dict[str, str]] = []
        if step > 0 and self.path.is_file():
            with self.path.open(newline="") as f:
                reader = csv.DictReader(f)
                self.columns = list(reader.fieldnames or []) or None
                rows = [r for r in reader if int(r["step"]) <= step]
        self.path.parent.mkdir(parents=True, exist_ok=True)
        with self.path.open("w", newline="") as f:
            if self.columns:
                writer = csv.DictWriter(f, self.columns)
                writer.writeheader()
                writer.writerows(rows)

    def write(self, step: int, values: Mapping[str, float]) -> None:
        row = {"step": step, **values}
        new = self.columns is None
        if new:
            self.columns = list(row)
        with self.path.open("a", newline="") as f:
            writer = csv.DictWriter(f, self.columns, extrasaction="ignore")
            if new:
                writer.writeheader()
            writer.writerow({k: (f"{v:.6g}" if isinstance(v, float) else v) for k, v in row.items()})


# --------------------------------------------------------------------------------------------
# Runs
# --------------------------------------------------------------------------------------------

def _mlflow():
    os.environ.setdefault("MLFLOW_DISABLE_TELEMETRY", "true")
    import mlflow  # the one place; ~1.5 s, so never at module import
    return mlflow


class Run:
    """One tracked stage execution. Use as a context manager: the run ends FINISHED, or FAILED
    when the block raises. Logging after the start warns instead of raising."""

    def __init__(self, client, run_id: str | None, csv_path: Path | None, name: str) -> None:
        self.client, self.run_id, self.name = client, run_id, name
        self.csv = StepCsv(csv_path) if csv_path is not None else None
        self._warned = False

    # -- the loop's StepLogger
    def resume(self, step: int) -> None:
        if self.csv is not None:
            self.csv.resume(step)
        if step:
            self.set_tags({"resumed_from_step": str(step)})

    def log_step(self, step: int, values: Mapping[str, float]) -> None:
        if self.csv is not None:
            self.csv.write(step, values)
        self.log_metrics(values, step)

    # -- everything else
    def log_metrics(self, values: Mapping[str, Any], step: int | None = None) -> None:
        """Numeric leaves of ``values`` (nested dicts are flattened; None and strings skipped)."""
        flat = {k: float(v) for k, v in flatten(dict(values)).items()
                if isinstance(v, (int, float)) and not isinstance(v, bool)}
        if not flat or self.run_id is None:
            return
        from mlflow.entities import Metric
        now = int(time.time() * 1000)
        metrics = [Metric(k, v, now, step or 0) for k, v in flat.items()]
        self._safely(lambda: [self.client.log_batch(self.run_id, metrics=metrics[i:i + 1000])
                              for i in range(0, len(metrics), 1000)])

    def log_params(self, params: Mapping[str, Any]) -> None:
        if self.run_id is None:
            return
        from mlflow.entities import Param
        flat = flatten(dict(params))
        items = [Param(k, json.dumps(v) if isinstance(v, (list, tuple)) else str(v))
                 for k, v in sorted(flat.items())]
        items = [Param(p.key, p.value[:PARAM_VALUE_LIMIT]) for p in items]
        self._safely(lambda: [self.client.log_batch(self.run_id, params=items[i:i + BATCH])
                              for i in range(0, len(items), BATCH)])

    def set_tags(self, tags: Mapping[str, str]) -> None:
        if self.run_id is None:
            return
        from mlflow.entities import RunTag
        items = [RunTag(k, str(v)) for k, v in tags.items()]
        self._safely(lambda: [self.client.log_batch(self.run_id, tags=items[i:i + BATCH])
                              for i in range(0, len(items), BATCH)])

    def log_artifact(self, path: Path, folder: str | None = None) -> None:
        path = Path(path)
        if self.run_id is None or not path.exists():
            return
        if path.is_dir():
            self._safely(lambda: self.client.log_artifacts(self.run_id, str(path), folder))
        else:
            self._safely(lambda: self.client.log_artifact(self.run_id, str(path), folder))

    def finish(self, status: str = "FINISHED") -> None:
        if self.run_id is not None:
            self._safely(lambda: self.client.set_terminated(self.run_id, status))
            self.run_id = None

    def __enter__(self) -> "Run":
        return self

    def __exit__(self, kind, value, traceback) -> None:
        self.finish("FAILED" if kind is not None else "FINISHED")

    def _safely(self, call) -> None:
        try:
            call()
        except Exception as err:  # never lose a run to the tracking store (module docstring)
            if not self._warned:
                warnings.warn(f"MLflow logging failed for run {self.name!r} ({err}); continuing, "
                              f"the per-step values are still written to the CSV file", stacklevel=3)
                self._warned = True


def _sqlite_path(uri: str) -> Path | None:
    """The database file of a ``sqlite:///`` URI; None for any other store."""
    return Path(uri[len("sqlite:///"):]) if uri.startswith("sqlite:///") else None


def artifact_location(uri: str) -> str | None:
    """``<folder of the database>/mlruns`` for a sqlite store (absolute, so that it does not
    depend on the working directory of the run that creates the experiment); None (the
    server's choice) otherwise."""
    database = _sqlite_path(uri)
    return None if database is None else (database.resolve().parent / "mlruns").as_uri()


def _experiment_id(client, name: str, uri: str) -> str:
    experiment = client.get_experiment_by_name(name)
    if experiment is not None:
        return experiment.experiment_id
    location = artifact_location(uri)
    try:
        return client.create_experiment(name, artifact_location=location)
    except Exception:
        experiment = client.get_experiment_by_name(name)   # created by a concurrent worker
        if experiment is None:
            raise
        return experiment.experiment_id


@contextlib.contextmanager
def _store_lock(uri: str):
    """An exclusive lock beside a sqlite store (``<db>.lock``) while a run opens it: the first
    use of a new database creates its tables, and two queue workers doing that at once fail
    ("table _alembic_tmp_tags already exists", seen with ``dvc queue start -j 2``). Logging into
    an existing database from several processes works and is not locked."""
    database = _sqlite_path(uri)
    if database is None:
        yield
        return
    import fcntl
    database.parent.mkdir(parents=True, exist_ok=True)
    with open(f"{database}.lock", "a") as handle:
        fcntl.flock(handle, fcntl.LOCK_EX)
        try:
            yield
        finally:
            fcntl.flock(handle, fcntl.LOCK_UN)


def _read_sidecar(path: Path | None) -> dict:
    if path is None or not Path(path).is_file():
        return {}
    try:
        return json.loads(Path(path).read_text())
    except ValueError:
        return {}


def _reopen(client, sidecar: dict, uri: str, fingerprint: str | None, resume_from: int) -> str | None:
    """The run id to continue when a training resumes under the same store and fingerprint;
    otherwise marks a run the sidecar left RUNNING as KILLED and returns None."""
    run_id = sidecar.get("run_id")
    if not run_id or sidecar.get("uri") != uri:
        return None
    try:
        status = client.get_run(run_id).info.status
    except Exception:
        return None
    if resume_from > 0 and sidecar.get("fingerprint") == fingerprint:
        client.update_run(run_id, status="RUNNING")
        return run_id
    if status == "RUNNING":
        client.set_terminated(run_id, "KILLED")
    return None


def start_run(*, experiment: str, stage: str, name: str, tags: Mapping[str, str],
              params: Mapping[str, Any] | None = None, csv_path: Path | None = None,
              sidecar: Path | None = None, resume_from: int = 0, fingerprint: str | None = None) -> Run:
    """Open the store and the experiment, then start a run; raises TrackingError (before any
    training) when the store cannot be used. With ``sidecar`` (a training), a training resumed
    from step ``resume_from`` > 0 with the same ``fingerprint`` continues the run the sidecar
    names (module docstring), and the sidecar is rewritten with the run's id."""
    if os.environ.get("DUALCROSS_TRACKING", "").lower() in ("off", "0", "false"):
        return Run(None, None, csv_path, name)
    explicit = bool(os.environ.get("MLFLOW_TRACKING_URI", "").strip())
    uri = tracking_uri()
    # Fail fast on an unreachable server instead of mlflow's minutes of retries.
    os.environ.setdefault("MLFLOW_HTTP_REQUEST_MAX_RETRIES", "2")
    os.environ.setdefault("MLFLOW_HTTP_REQUEST_TIMEOUT", "15")
    mlflow = _mlflow()
    previous = _read_sidecar(sidecar)
    try:
        with _store_lock(uri):
            client = mlflow.MlflowClient(tracking_uri=uri)
            experiment_id = _experiment_id(client, experiment, uri)
            run_id = _reopen(client, previous, uri, fingerprint, resume_from) if sidecar else None
            if run_id is None:
                extra = {"previous_run_id": previous["run_id"]} if previous.get("run_id") and resume_from else {}
                run_id = client.create_run(experiment_id, run_name=name,
                                           tags={"stage": stage, **tags, **extra}).info.run_id
                fresh = True
            else:
                fresh = False
    except Exception as err:
        hint = ("check the server or unset MLFLOW_TRACKING_URI to use the local store"
                if explicit else "check that the repo root is writable")
        raise TrackingError(f"MLflow tracking store {uri} cannot be used ({type(err).__name__}: {err}); "
                            f"{hint}, or set DUALCROSS_TRACKING=off to train without MLflow") from err
    if sidecar is not None:
        Path(sidecar).parent.mkdir(parents=True, exist_ok=True)
        Path(sidecar).write_text(json.dumps({"run_id": run_id, "uri": uri, "fingerprint": fingerprint}) + "\n")
    tracked = Run(client, run_id, csv_path, name)
    if fresh and params:
        tracked.log_params(params)
    elif not fresh:
        tracked.set_tags({**tags, "resumed_from_step": str(resume_from)})
    return tracked


def search_runs(experiment: str, uri: str | None = None) -> list[dict]:
    """Every run of an experiment as {"name", "tags", "params", "metrics"} (for tests and tools)."""
    client = _mlflow().MlflowClient(tracking_uri=uri or tracking_uri())
    found = client.get_experiment_by_name(experiment)
    if found is None:
        return []
    return [{"name": r.info.run_name, "tags": dict(r.data.tags), "params": dict(r.data.params),
             "metrics": dict(r.data.metrics)}
            for r in client.search_runs([found.experiment_id], max_results=5000)]
