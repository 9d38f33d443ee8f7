"""Experiment tracking: the only module that imports mlflow (lazily, inside functions).

* **Store.** ``MLFLOW_TRACKING_URI`` when set (a team server, or an absolute sqlite URI);
  otherwise ``sqlite:///<repo root>/mlflow.db``, an absolute URI. The repo root is ``DVC_ROOT``
  (set by DVC for stage commands) or the nearest folder above the working directory holding
  ``dvc.yaml`` or ``.git``; a queued / temp experiment's workspace ``<repo>/.dvc/tmp/exps/<tmp>``
  maps back to ``<repo>``, so its runs land in the main store and are not deleted with the temp
  copy (runs logged there were lost with the copy). Artifacts of a sqlite store go to ``mlruns/`` beside its database.
* **Experiment.** One per project: ``tracking.experiment`` in params, tagged as a model-training
  experiment (``mlflow.experimentKind``), so that the MLflow 3 UI opens on its runs list rather
  than on its GenAI trace page; :func:`ui_url` is the address of that list.
* **One run per stage execution**, named ``<stage>/<shift>/<method>``, with the params flattened
  (``train.lr``, ``lambda_T``, ...), what the method is (:func:`method_params`: its description,
  source and target domain, the effective weight of every loss term and whether it is on), the
  per-step loss parts and learning rate, the metrics (IoU in %, the report's unit), tags (git SHA
  + dirty flag, DVC stage, DVC experiment name and baseline revision when set, stage, shift,
  method, profile, seed) and artifacts (metrics JSON, pictures; the checkpoint as a
  repo-relative path tag unless ``tracking.log_checkpoint``). An evaluation also logs the
  network as an MLflow model and registers it (:meth:`Run.log_model`).
* **Unreachable store:** :func:`start_run` opens the experiment before any training and raises
  :class:`TrackingError` saying what to do. Later failures (a server that goes away mid-run)
  only warn: the losses are in the CSV file either way, and hours of training are never lost.
* **Resume.** A training run keeps its MLflow run id in a small sidecar file beside its run
  folder (not inside it: the run folder is a DVC output, and a random id would make its hash
  differ between two identical runs). A training that resumes from a checkpoint reopens that run
  (status back to RUNNING, tagged ``resumed_from_step``), so one training is one MLflow run with
  the whole curve; a run left RUNNING by a killed training that is not resumed is marked KILLED.
* ``DUALCROSS_TRACKING=off`` skips MLflow entirely (the CSV is still written).

The per-step values also go to a CSV file (``step`` first), which the stage declares as a DVC
plot; a resumed run keeps the rows up to its resume step. Nothing else here reaches a DVC
output, so a change to the MLflow side of this module leaves every output as it was (checked
by re-running a training and comparing its output hashes before ``dvc commit``).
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
UI_HOST = "http://127.0.0.1:5000"
UI_COMMAND = "mlflow ui --backend-store-uri sqlite:///mlflow.db --host 127.0.0.1 --port 5000 --workers 1"
# MLflow 3's experiment kinds: "custom_model_development" is the UI's "Model training" workflow.
EXPERIMENT_TAGS = {"mlflow.experimentKind": "custom_model_development",
                   "mlflow.note.content": "DualCross reproduction: one run per teacher / student / "
                                          "evaluate stage execution (dvc.yaml)."}
# Git-tracked paths the pipeline itself rewrites while it runs (DVC's lock file and the metrics,
# curves and reports it versions in git): a run's ``git_dirty`` ignores them, else every run of a
# `dvc repro` would say dirty from the second stage on.
PIPELINE_WRITES = ("dvc.lock", "pipelines/*/dvc.lock", "pipelines/*/*/dvc.lock", "metrics", "plots", "reports")
# Params sections a run does not log: the DAG's lists, the profiles table, and the global
# lambda_* (a run logs its method's effective weights instead, :func:`loss_weight_params`).
NOT_LOGGED = ("profiles", "seeds", "methods", "shifts", "lambda_T", "lambda_dp", "lambda_D1", "lambda_D2")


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
    """{"git_sha", "git_dirty", "git_dirty_paths"} of the checkout at ``root`` ("unknown" outside
    git). Dirty: a tracked file differs from the commit, as ``git status`` sees it, leaving out
    the files the pipeline itself writes (:data:`PIPELINE_WRITES`); the paths are listed (up to
    ten) so that a dirty run says why."""
    def git(*args: str) -> str:
        return subprocess.run(["git", *args], cwd=root, capture_output=True, text=True, timeout=20,
                              check=True).stdout.rstrip()
    try:
        sha = git("rev-parse", "HEAD")
        status = git("status", "--porcelain", "--untracked-files=no", "--", ".",
                     *(f":(exclude){path}" for path in PIPELINE_WRITES))
    except (OSError, subprocess.SubprocessError):
        return {"git_sha": "unknown", "git_dirty": "unknown", "git_dirty_paths": ""}
    paths = [line[3:] for line in status.splitlines() if line.strip()]
    return {"git_sha": sha, "git_dirty": str(bool(paths)).lower(),
            "git_dirty_paths": " ".join(paths[:10]) + (f" (+{len(paths) - 10} more)" if len(paths) > 10 else "")}


def method_params(method: str, shift: str) -> dict[str, Any]:
    """What a run's method is, as params the MLflow UI can diff: its description, the shift's
    source and target domains, and for every loss term its effective weight (``lambda_*`` for a
    term the method uses, 0 for one it does not) and whether it is on. The weights are those of
    the method's objective file (data/params/objective/<method>.json) when the stage has it."""
    from dualcross.data.splits import SHIFTS
    from dualcross.train.methods import METHODS, TERMS
    out: dict[str, Any] = {}
    if shift in SHIFTS:
        out.update({"shift.source": SHIFTS[shift].source, "shift.target": SHIFTS[shift].target})
    known = METHODS.get(method)
    if known is not None:
        out["method.description"] = known.description
        out["method.kind"] = known.kind
        out["method.network"] = known.network
        out["method.teacher"] = known.teacher or "none"
        out["method.wide_aug"] = known.wide_aug
        out["method.trains_on"] = known.trains_on
        for term in TERMS:
            out[f"method.uses_L_{term}"] = term in known.terms
    return out


# The packages whose versions change output bytes (the world's JPEGs and PNGs, its numpy geometry,
# the training's kernels): a run records them, so two runs that disagree can be told apart.
BYTE_PACKAGES = ("torch", "numpy", "opencv-python-headless", "pillow", "nuscenes-devkit", "lyft-dataset-sdk")


def cpu_model() -> str:
    """The CPU's model name with family / model / stepping (Linux; "unknown" elsewhere): the ISA
    flags alone do not tell two CPUs of one machine kind apart, and their kernels can round apart."""
    try:
        text = Path("/proc/cpuinfo").read_text()
    except OSError:
        return "unknown"
    fields = {}
    for line in text.splitlines():
        key, _, value = line.partition(":")
        key = key.strip()
        if not key and fields:
            break                        # the first processor's block is enough
        fields.setdefault(key, value.strip())
    name = fields.get("model name", "unknown")
    ids = "/".join(fields.get(k, "?") for k in ("cpu family", "model", "stepping"))
    return f"{name} (family/model/stepping {ids})"


def environment_tags() -> dict[str, str]:
    """``env.<package>`` for each of :data:`BYTE_PACKAGES` installed, and ``env.cpu``."""
    from importlib import metadata
    tags = {"env.cpu": cpu_model()}
    for name in BYTE_PACKAGES:
        try:
            tags[f"env.{name}"] = metadata.version(name)
        except metadata.PackageNotFoundError:
            tags[f"env.{name}"] = "not installed"
    return tags


def run_tags(stage: str, shift: str, method: str, profile: str, seed: int) -> dict[str, str]:
    """The tags every run carries (the MLflow UI filters on them), with the package versions and
    CPU that the bytes of its outputs depend on (:func:`environment_tags`)."""
    # The code that runs: a queued experiment's temp checkout (DVC_ROOT), not the store's repo.
    code = Path(os.environ.get("DVC_ROOT") or Path.cwd())
    tags = {"stage": stage, "shift": shift, "method": method, "profile": profile, "seed": str(seed),
            **git_state(code), **environment_tags()}
    for env, tag in (("DVC_STAGE", "dvc_stage"), ("DVC_EXP_NAME", "dvc_exp_name"),
                     ("DVC_EXP_BASELINE_REV", "dvc_exp_baseline_rev")):
        if os.environ.get(env):
            tags[tag] = os.environ[env]
    if "dvc_stage" in tags:             # DVC's address of a stage of pipelines/ has its dvc.yaml
        tags["dvc_stage"] = tags["dvc_stage"].rpartition(":")[2]      # first: the stage name, as in the runner
    tags["mlflow.source.git.commit"] = tags["git_sha"]
    description = method_params(method, shift).get("method.description")
    if description:
        tags["mlflow.note.content"] = f"{stage} of {method} on {shift}, seed {seed}: {description}"
    return tags


def loss_weight_params(weights: Mapping[str, float]) -> dict[str, float]:
    """{"loss_weight.L_GT": 1.0, "loss_weight.L_T": 0.0, ...}: a method's effective weights."""
    return {f"loss_weight.L_{term}": float(value) for term, value in sorted(weights.items())}


def percent(metrics: Mapping[str, Any]) -> dict[str, Any]:
    """An evaluation's metrics with every IoU (a key starting with ``iou``) in %, as the report
    gives them; the other values (depth CEE, sample counts) as they are."""
    out: dict[str, Any] = {}
    for key, value in metrics.items():
        if isinstance(value, Mapping):
            inner = percent(value)
            out[key] = ({k: (None if v is None else 100.0 * v) for k, v in inner.items()}
                        if key.startswith("iou") else inner)
        elif key.startswith("iou") and isinstance(value, (int, float)) and not isinstance(value, bool):
            out[key] = 100.0 * value
        else:
            out[key] = value
    return out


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

    def __init__(self, client, run_id: str | None, csv_path: Path | None, name: str, uri: str | None = None) -> None:
        self.client, self.run_id, self.name, self.uri = client, run_id, name, uri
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

    def log_model(self, module, example: Mapping[str, Any], registered_name: str,
                  aliases: tuple[str, ...] = (), description: str = "") -> str | None:
        """Log ``module`` (a :class:`dualcross.serving.BevSegmenter`: its forward takes the tensors
        of ``example`` by name and returns the logits) as this run's MLflow model ``model``, with
        a signature and the input example, and register it as a new version of
        ``registered_name``; ``aliases`` then point at that version (``latest`` needs none:
        ``models:/<name>/latest`` is MLflow's own, and MLflow reserves it as an alias). The model
        is a ``python_function`` model loaded by dualcross.serving (whose docstring says why not
        the ``pytorch`` flavor), so MLflow's check of the input example when it logs the model
        runs the network through the serving path. Returns the version, or None when tracking is
        off or the store failed (a warning says so)."""
        if self.run_id is None:
            return None
        result: list[str] = []

        def call() -> None:
            import tempfile

            import numpy as np
            import torch

            from dualcross.serving import save_network
            mlflow = _mlflow()
            from mlflow.models import ModelSignature
            from mlflow.types import Schema, TensorSpec
            inputs = {k: np.asarray(v) for k, v in example.items()}
            with torch.inference_mode():
                output = module(**{k: torch.from_numpy(v) for k, v in inputs.items()})
            signature = ModelSignature(
                inputs=Schema([TensorSpec(v.dtype, (-1, *v.shape[1:]), k) for k, v in inputs.items()]),
                outputs=Schema([TensorSpec(np.dtype(np.float32), (-1, *output.shape[1:]), "logits")]))
            mlflow.set_tracking_uri(self.uri)
            with tempfile.TemporaryDirectory() as folder, mlflow.start_run(run_id=self.run_id):
                info = mlflow.pyfunc.log_model(
                    name="model", loader_module="dualcross.serving", data_path=str(save_network(module, Path(folder))),
                    signature=signature, input_example=inputs,
                    registered_model_name=registered_name, await_registration_for=0,
                    # explicit, so that MLflow does not load the model in a subprocess to infer them
                    pip_requirements=[f"torch=={torch.__version__.split('+')[0]}", "dualcross"])
            version = str(info.registered_model_version)
            for alias in aliases:
                self.client.set_registered_model_alias(registered_name, alias, version)
            if description:
                self.client.update_model_version(registered_name, version, description=description)
            self.client.set_tag(self.run_id, "registered_model", f"models:/{registered_name}/{version}")
            result.append(version)
        self._safely(call)
        return result[0] if result else None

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
    """The experiment's id, created if needed, with :data:`EXPERIMENT_TAGS` (an experiment made
    before they existed gets the kind tag, its other tags are left as they are)."""
    experiment = client.get_experiment_by_name(name)
    if experiment is None:
        location = artifact_location(uri)
        try:
            return client.create_experiment(name, artifact_location=location, tags=EXPERIMENT_TAGS)
        except Exception:
            experiment = client.get_experiment_by_name(name)   # created by a concurrent worker
            if experiment is None:
                raise
    kind = "mlflow.experimentKind"
    if experiment.tags.get(kind) != EXPERIMENT_TAGS[kind]:
        client.set_experiment_tag(experiment.experiment_id, kind, EXPERIMENT_TAGS[kind])
    return experiment.experiment_id


def ui_url(experiment: str, uri: str | None = None) -> str:
    """Where the MLflow UI shows the experiment's runs list: the server itself for an http(s)
    store, else ``mlflow ui``'s default address (:data:`UI_COMMAND`). ``?workflowType=
    machine_learning`` opens the runs list directly (MLflow 3 otherwise may open on its GenAI
    page). Without a store or experiment yet, the experiments list."""
    uri = uri or tracking_uri()
    base = uri.rstrip("/") if uri.startswith(("http://", "https://")) else UI_HOST
    database = _sqlite_path(uri)
    found = None
    if database is None or database.is_file():
        try:
            found = _mlflow().MlflowClient(tracking_uri=uri).get_experiment_by_name(experiment)
        except Exception:
            found = None
    if found is None:
        return f"{base}/#/experiments"
    return f"{base}/#/experiments/{found.experiment_id}?workflowType=machine_learning"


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
        return Run(None, None, csv_path, name, None)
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
    tracked = Run(client, run_id, csv_path, name, uri)
    if fresh:
        tracked.log_params({**method_params(tags.get("method", ""), tags.get("shift", "")), **(params or {})})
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
