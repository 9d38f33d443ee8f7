"""A training run from params: what the ``teacher`` and ``student`` stages call.

A run folder holds:

* ``checkpoint.pt``: model (network + discriminators), optimizer, step, RNG states, params;
* ``run.json``: method, kind, network role, shift, phases, steps, fingerprint, the teacher's run
  folder (relative), profile, seed, dataset, classes; written when training ends;
* ``losses.csv``: the logged loss parts, lr and GRL coefficient per step (a DVC plot);
* ``train_metrics.json``: the last logged window, steps, wall time and seconds per step.

``oracle`` trains nothing: its folder holds only ``run.json`` pointing at the LiDAR teacher's
checkpoint, so that every method's folder can be evaluated the same way.
"""
from __future__ import annotations

import dataclasses
import hashlib
import json
import os
from pathlib import Path

import torch

from dualcross.config import Params, from_dict
from dualcross.model.factory import build_network
from dualcross.model.network import LiftSplatNet
from dualcross.train.checkpoint import files_signature, fingerprint, load_checkpoint
from dualcross.train.data import dataset_of, load_manifest, make_dataset, source_focal
from dualcross.train.loop import Phase, RunSetup, train
from dualcross.train.methods import Method, get_method
from dualcross.train.objective import LossWeights, TrainedModel, build_heads

CHECKPOINT, RUN_INFO, LOSSES, TRAIN_METRICS = "checkpoint.pt", "run.json", "losses.csv", "train_metrics.json"
CACHE_FILES = ("index.json", "labels.npz", "points.npy", "offsets.npy")
UNTRAINED_KEYS = ("eval", "tracking", "methods", "shifts", "profiles", "profile")


def read_run_info(run_dir: Path) -> dict:
    path = Path(run_dir) / RUN_INFO
    if not path.is_file():
        raise FileNotFoundError(f"{path} is missing: {run_dir} is not a finished training run")
    return json.loads(path.read_text())


def checkpoint_of(run_dir: Path, info: dict) -> Path:
    """The checkpoint a run folder stands for (oracle: the LiDAR teacher's)."""
    return (Path(run_dir) / info.get("checkpoint", CHECKPOINT)).resolve()


def _overlay(current, stored):
    """``current`` (a plain params tree) with every value ``stored`` has for the same key."""
    if isinstance(current, dict) and isinstance(stored, dict):
        return {k: _overlay(v, stored[k]) if k in stored else v for k, v in current.items()}
    return stored


def stored_params(raw: dict, current: Params | None, source: str) -> Params:
    """The params a checkpoint was trained with. With ``current``, keys the params schema gained
    since take their current value and keys it lost are dropped, so an older checkpoint stays
    loadable; without it the stored params must match the schema exactly."""
    if current is not None:
        raw = _overlay(dataclasses.asdict(current), raw)
    return from_dict(raw, source)


def load_network(run_dir: Path, cache_geometry: bool = False,
                 current: Params | None = None) -> tuple[LiftSplatNet, Params, dict]:
    """The trained network of a run folder, built with the params it was trained with
    (``current`` fills keys the schema gained since, see stored_params)."""
    info = read_run_info(run_dir)
    state = load_checkpoint(checkpoint_of(run_dir, info))
    params = stored_params(state["params"], current, f"{run_dir} checkpoint params")
    network = build_network(params.model, params.grid, params.data.final_dim, len(params.labels.classes),
                            info["network"], cache_geometry=cache_geometry)
    weights = {k[len("network."):]: v for k, v in state["model"].items() if k.startswith("network.")}
    network.load_state_dict(weights, strict=True)
    return network, params, info


def _load_teacher(method: Method, teacher_dir: Path | None, params: Params) -> tuple[LiftSplatNet | None, dict | None]:
    if method.teacher is None:
        return None, None
    if teacher_dir is None:
        raise ValueError(f"method {method.name!r} distils from a {method.teacher!r} run: pass --teacher")
    teacher, teacher_params, info = load_network(teacher_dir, current=params)
    if info["method"] != method.teacher:
        raise ValueError(f"method {method.name!r} needs a {method.teacher!r} teacher, but {teacher_dir} "
                         f"holds a {info['method']!r} run")
    same = (teacher_params.model.bev_decoder, teacher_params.model.heads, teacher_params.grid,
            teacher_params.labels.classes) == (params.model.bev_decoder, params.model.heads, params.grid,
                                               params.labels.classes)
    if not same:
        raise ValueError(f"the teacher in {teacher_dir} was trained with another BEV decoder, heads, grid or "
                         f"classes than params; retrain it (dvc repro teacher)")
    return teacher, info


def _phases(method: Method, manifest: dict, params: Params, cache_root: Path, focal) -> list[Phase]:
    """One phase per target training set: the shift's phases then the full target when the method
    is progressive and the shift has phases, else the full target only."""
    if method.kind == "teacher":
        return [Phase("source", params.train.teacher_steps, None)]
    named = list(manifest.get("phases", {}).items()) if method.progressive else []
    targets = [(name, parts["target_train"]) for name, parts in named]
    targets.append((manifest["target"], manifest["target_train"]))
    if len(targets) > 1:
        steps = list(params.train.phase_steps)
        if len(steps) != len(targets):
            raise ValueError(f"train.phase_steps has {len(steps)} entries but shift {manifest['shift']} has "
                             f"{len(targets)} target phases ({[t[0] for t in targets]})")
    else:
        steps = [params.train.student_steps]
    uses_target = method.uses_target
    return [Phase(name, n, make_dataset(cache_root, name, scenes, params, train=True, label=1,
                                        wide_aug=method.wide_aug, focal=focal) if uses_target else None)
            for (name, scenes), n in zip(targets, steps)]


def run_fingerprint(params: Params, method: Method, manifest: dict, cache_root: Path,
                    teacher_info: dict | None, weights: dict[str, float]) -> str:
    trained = {k: v for k, v in dataclasses.asdict(params).items() if k not in UNTRAINED_KEYS}
    folders = {dataset_of(manifest["source"]), dataset_of(manifest["target"])}
    data = [files_signature([Path(cache_root) / f / name for name in CACHE_FILES]) for f in sorted(folders)]
    teacher = None if teacher_info is None else (teacher_info["fingerprint"], teacher_info["steps"])
    return fingerprint(method.name, trained, manifest, data, teacher, weights)


def prepare(params: Params, method_name: str, shift: str, splits_dir: Path, cache_root: Path,
            out_dir: Path, teacher_dir: Path | None = None,
            weights: dict[str, float] | None = None) -> tuple[RunSetup, dict]:
    """The RunSetup of a method on a shift, and the run info to write when it ends. ``weights``
    (from an objective file) replace ``method.weights(params)``; they must switch on the same terms."""
    method = get_method(method_name)
    if method.kind == "evaluate_only":
        raise ValueError(f"method {method.name!r} is not trained; see write_pointer_run")
    manifest = load_manifest(splits_dir, shift)
    expected = method.weights(params)
    if weights is not None and {k for k, v in weights.items() if v} != {k for k, v in expected.items() if v}:
        raise ValueError(f"objective weights {weights} do not switch on the terms of {method.name!r} ({expected})")
    weights = dict(weights if weights is not None else expected)
    loss_weights = LossWeights.from_dict(weights)
    teacher, teacher_info = _load_teacher(method, teacher_dir, params)
    torch.manual_seed(params.seed)
    network = build_network(params.model, params.grid, params.data.final_dim, len(params.labels.classes),
                            method.network)
    model = TrainedModel(network, build_heads(network, params.model, loss_weights))
    focal = source_focal(cache_root, manifest, params)
    source = make_dataset(cache_root, manifest["source"], manifest["source_train"], params, train=True,
                          label=0, wide_aug=method.wide_aug, with_paint=method.needs_paint)
    phases = _phases(method, manifest, params, cache_root, focal)
    batch_size = params.train.teacher_batch_size if method.kind == "teacher" else params.train.student_batch_size
    out_dir = Path(out_dir)
    run_fp = run_fingerprint(params, method, manifest, cache_root, teacher_info, weights)
    setup = RunSetup(model=model, teacher=teacher, weights=loss_weights, source=source, phases=phases,
                     batch_size=batch_size, train=params.train, seed=params.seed,
                     checkpoint=out_dir / CHECKPOINT, params=dataclasses.asdict(params),
                     fingerprint=run_fp, desc=f"{method.name} {shift}")
    info = {"method": method.name, "kind": method.kind, "network": method.network, "shift": shift,
            "source": manifest["source"], "target": manifest["target"],
            "phases": [{"name": p.name, "steps": p.steps} for p in phases],
            "steps": sum(p.steps for p in phases), "fingerprint": run_fp,
            "teacher": os.path.relpath(Path(teacher_dir).resolve(), out_dir.resolve()) if teacher_dir else None,
            "weights": weights, "profile": params.profile, "seed": params.seed,
            "dataset": params.source.dataset, "classes": list(params.labels.classes)}
    return setup, info


def write_pointer_run(method_name: str, shift: str, teacher_dir: Path, out_dir: Path, params: Params) -> dict:
    """The run folder of an evaluate-only method (oracle): run.json pointing at the checkpoint
    of the run it evaluates."""
    method = get_method(method_name)
    teacher = read_run_info(teacher_dir)
    if teacher["method"] != method.evaluates or teacher["shift"] != shift:
        raise ValueError(f"{method.name!r} evaluates a {method.evaluates!r} run of {shift}; {teacher_dir} holds "
                         f"{teacher['method']!r} of {teacher['shift']}")
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    checkpoint = checkpoint_of(teacher_dir, teacher)
    # The checkpoint's hash: a retrained teacher changes this file, so DVC re-evaluates the oracle.
    digest = hashlib.sha256(checkpoint.read_bytes()).hexdigest()
    info = {**teacher, "method": method.name, "kind": method.kind, "evaluates": method.evaluates,
            "checkpoint": os.path.relpath(checkpoint, out_dir.resolve()), "checkpoint_sha256": digest,
            "profile": params.profile, "seed": params.seed}
    write_json(out_dir / RUN_INFO, info)
    return info


def write_json(path: Path, value) -> None:
    """Write JSON atomically (tmp + os.replace)."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(path.name + ".tmp")
    tmp.write_text(json.dumps(value, indent=1, sort_keys=False) + "\n")
    os.replace(tmp, path)


def read_objective(path: Path, method_name: str) -> dict[str, float]:
    """The weights of an objective file ``{"method": name, "weights": {"GT": 1, "T": ...}}``
    (stage ``objective``)."""
    objective = json.loads(Path(path).read_text())
    if objective.get("method") != method_name:
        raise ValueError(f"{path} is the objective of {objective.get('method')!r}, not of {method_name!r}")
    return {k: float(v) for k, v in objective["weights"].items()}


def execute(params: Params, method_name: str, shift: str, splits_dir: Path, cache_root: Path, out_dir: Path,
            teacher_dir: Path | None, stage: str, resume: bool = True, stop_after: int | None = None,
            weights: dict[str, float] | None = None, losses: Path | None = None,
            train_metrics: Path | None = None) -> dict:
    """Train (or, for oracle, point at) a method's run folder, tracked as one MLflow run; returns
    the run info. The tracking store is opened before any data or model is built. ``losses`` and
    ``train_metrics`` default to ``<out>/losses.csv`` and ``<out>/train_metrics.json``."""
    from dualcross import tracking
    method = get_method(method_name)
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    losses = Path(losses) if losses else out_dir / LOSSES
    train_metrics = Path(train_metrics) if train_metrics else out_dir / TRAIN_METRICS
    if method.kind == "evaluate_only":
        if teacher_dir is None:
            raise ValueError(f"{method.name!r} needs --teacher, the {method.evaluates!r} run folder")
        return write_pointer_run(method.name, shift, Path(teacher_dir), out_dir, params)
    flat = {k: v for k, v in dataclasses.asdict(params).items() if k != "profiles"}
    tags = tracking.run_tags(stage, shift, method.name, params.profile, params.seed)
    with tracking.start_run(experiment=params.tracking.experiment, stage=stage, name=f"{stage}/{shift}/{method.name}",
                            tags=tags, params=flat, csv_path=losses) as run:
        setup, info = prepare(params, method.name, shift, splits_dir, cache_root, out_dir, teacher_dir, weights)
        (out_dir / RUN_INFO).unlink(missing_ok=True)       # a finished run is marked only at its end
        run.set_tags({"checkpoint": str(setup.checkpoint.resolve()), "fingerprint": setup.fingerprint})
        result = train(setup, run, stop_after=stop_after, resume=resume)
        metrics = {"steps": result.steps, "resumed_from": result.resumed_from, "wall_s": result.wall_s,
                   "s_per_step": result.s_per_step, "final": result.final}
        write_json(train_metrics, metrics)
        run.log_metrics({"final": result.final, "s_per_step": result.s_per_step})
        run.log_artifact(train_metrics)
        run.log_artifact(losses)
        if params.tracking.log_checkpoint:
            run.log_artifact(setup.checkpoint)
        if result.steps == info["steps"]:
            write_json(out_dir / RUN_INFO, info)
    return info
