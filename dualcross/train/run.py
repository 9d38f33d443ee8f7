"""A training run from params: what the ``teacher`` and ``student`` stages call.

A run folder (a DVC output kept with ``persist``, so a killed run resumes) holds:

* ``checkpoint.pt``: model (network + discriminators), optimizer, step, RNG states and the values
  of its stage file (dualcross.stage_params.trained_params), not the whole params tree;
* ``losses.csv``: the logged loss parts, lr and GRL coefficient per step, the whole curve (a
  resumed run keeps the rows up to its resume step and appends); the stage's DVC plot file is
  copied from it when training ends, so no row is lost when DVC re-runs the stage;
* ``run.json``: method, kind, network role, shift, phases, steps, fingerprint, the teacher's run
  folder (relative), profile, seed, dataset, classes; written when training ends;
* ``train_metrics.json``: the steps and the last logged window of the curve.

Nothing in it depends on the clock: timings are printed and logged to MLflow only. The MLflow
run id is kept beside the folder (``<folder>.mlflow.json``, not a DVC output: an id differs run
to run), so a resumed training continues the same MLflow run with the whole curve.

``lidar_teacher_on_target`` trains nothing: its folder holds only ``run.json`` pointing at the
LiDAR teacher's checkpoint, so that every method's folder can be evaluated the same way.
"""
from __future__ import annotations

import csv
import dataclasses
import hashlib
import json
import os
import random
import shutil
import time
from pathlib import Path

import numpy as np
import torch

from dualcross import distributed
from dualcross.config import Params, from_dict
from dualcross.data.cache import cache_digest
from dualcross.model.factory import build_network
from dualcross.model.network import LiftSplatNet
from dualcross.runtime import configure
from dualcross.stage_params import trained_params
from dualcross.train.checkpoint import fingerprint, load_checkpoint
from dualcross.train.data import dataset_of, load_manifest, make_dataset, source_focal
from dualcross.train.loop import Phase, RunSetup, train
from dualcross.train.methods import Method, get_method
from dualcross.train.objective import LossWeights, TrainedModel, build_heads

CHECKPOINT, RUN_INFO, LOSSES, TRAIN_METRICS = "checkpoint.pt", "run.json", "losses.csv", "train_metrics.json"


def read_run_info(run_dir: Path) -> dict:
    path = Path(run_dir) / RUN_INFO
    if not path.is_file():
        raise FileNotFoundError(f"{path} is missing: {run_dir} is not a finished training run")
    return json.loads(path.read_text())


def checkpoint_of(run_dir: Path, info: dict) -> Path:
    """The checkpoint a run folder stands for (lidar_teacher_on_target: the LiDAR teacher's)."""
    return (Path(run_dir) / info.get("checkpoint", CHECKPOINT)).resolve()


def _overlay(current, stored):
    """``current`` (a plain params tree) with every value ``stored`` has for the same key."""
    if isinstance(current, dict) and isinstance(stored, dict):
        return {k: _overlay(v, stored[k]) if k in stored else v for k, v in current.items()}
    return stored


def stored_params(raw: dict, current: Params | None, source: str) -> Params:
    """The params a checkpoint was trained with. A checkpoint stores the partial tree of its
    stage file (dualcross.stage_params.trained_params); with ``current``, every key it does not
    hold takes its current value (also keys the schema gained since) and keys the schema lost are
    dropped, so an older checkpoint stays loadable. Without ``current`` the stored tree must be a
    whole params tree matching the schema exactly."""
    if current is not None:
        raw = _overlay(dataclasses.asdict(current), raw)
    return from_dict(raw, source)


def make_network(params: Params, role: str, task: str = "segmentation", cache_geometry: bool = False):
    """The network a run trains: the role's BEV network, with the detection head on its BEV
    feature for a detection run (dualcross.detection.model.DetectionNet)."""
    network = build_network(params.model, params.grid, params.data.final_dim, len(params.labels.classes),
                            role, cache_geometry=cache_geometry)
    if task == "detection":
        from dualcross.detection.model import DetectionNet
        det = params.detection
        return DetectionNet(network, len(det.classes), det.head_channels, det.box_weight)
    if task != "segmentation":
        raise ValueError(f"task must be 'segmentation' or 'detection', got {task!r}")
    return network


def with_encoder(params: Params, encoder: str | None) -> Params:
    """``params`` with another camera trunk (a detection row's encoder, e.g. ResNet-50): stochastic
    depth only on EfficientNet, and, when the profile names an ImageNet weights file, the file of
    that trunk at the params stage's suggested place (weights/<encoder>.pth)."""
    if encoder is None or encoder == params.model.encoder:
        return params
    from dualcross.paper_settings import RANDOM_INIT, WEIGHTS_SUGGESTION
    weights = params.model.encoder_weights
    if weights not in ("", RANDOM_INIT):
        weights = WEIGHTS_SUGGESTION.format(encoder=encoder)
    model = dataclasses.replace(params.model, encoder=encoder, encoder_weights=weights,
                                stochastic_depth=params.model.stochastic_depth if encoder == "efficientnet_b0" else 0.0)
    return dataclasses.replace(params, model=model)


def load_network(run_dir: Path, cache_geometry: bool = False,
                 current: Params | None = None) -> tuple[LiftSplatNet, Params, dict]:
    """The trained network of a run folder, built with the params it was trained with
    (``current`` fills keys the schema gained since, see stored_params); a detection run's
    network has its detection head."""
    info = read_run_info(run_dir)
    state = load_checkpoint(checkpoint_of(run_dir, info))
    params = stored_params(state["params"], current, f"{run_dir} checkpoint params")
    network = make_network(params, info["network"], info.get("task", "segmentation"), cache_geometry)
    weights = {k[len("network."):]: v for k, v in state["model"].items() if k.startswith("network.")}
    network.load_state_dict(weights, strict=True)
    return network, params, info


def _load_run_of(method: Method, needed: str, run_dir: Path, params: Params, seed: int,
                 what: str) -> tuple[LiftSplatNet, Params, dict]:
    """The network, params and info of the ``needed`` run in ``run_dir`` that ``method`` reads
    (``what``: its teacher, its depth network); another method's run or another seed's is refused."""
    network, run_params, info = load_network(run_dir, current=params)
    if info["method"] != needed:
        raise ValueError(f"method {method.name!r} needs a {needed!r} run, but {run_dir} holds a "
                         f"{info['method']!r} run")
    if info["seed"] != seed:
        raise ValueError(f"the {what} in {run_dir} was trained with seed {info['seed']}, this run has "
                         f"seed {seed}: each seed reads its own {what}")
    return network, run_params, info


def _retrain(run_dir: Path) -> str:
    """The command that retrains the teacher-stage run in ``run_dir`` (its stage is teacher@<folder
    name>, addressed by dualcross.tables, which knows the dvc.yaml it is in)."""
    from dualcross.tables import stage_address
    stage = f"teacher@{Path(run_dir).name}"
    return f"dvc repro {stage_address(stage)}, or python -m dualcross.runner '{stage}'"


def _load_teacher(method: Method, teacher_dir: Path | None, params: Params,
                  seed: int, task: str = "segmentation") -> tuple[LiftSplatNet | None, dict | None]:
    if method.teacher is None:
        return None, None
    if teacher_dir is None:
        raise ValueError(f"method {method.name!r} distils from a {method.teacher!r} run: pass --teacher")
    teacher, teacher_params, info = _load_run_of(method, method.teacher, teacher_dir, params, seed, "teacher")
    if info.get("task", "segmentation") != task:
        raise ValueError(f"a {task} run distils from a {task} teacher; {teacher_dir} holds a "
                         f"{info.get('task', 'segmentation')} run (stage {'train_det' if task == 'detection' else 'teacher'})")
    same = (teacher_params.model.bev_decoder, teacher_params.model.heads, teacher_params.grid,
            teacher_params.labels.classes) == (params.model.bev_decoder, params.model.heads, params.grid,
                                               params.labels.classes)
    if not same:
        raise ValueError(f"the teacher in {teacher_dir} was trained with another BEV decoder, heads, grid or "
                         f"classes than params; retrain it ({_retrain(teacher_dir)})")
    return teacher, info


def _load_depth_net(method: Method, depth_dir: Path | None, params: Params, seed: int, network) -> dict | None:
    """Copy a depth_net run's camera encoders into a frozen_depth network's frozen depth encoders
    (member k's into member k); the run info of the depth network, None for other methods."""
    if method.depth_net is None:
        return None
    if depth_dir is None:
        raise ValueError(f"method {method.name!r} lifts with the frozen depth of a {method.depth_net!r} run: "
                         f"pass --depth-net")
    depth, depth_params, info = _load_run_of(method, method.depth_net, depth_dir, params, seed, "depth network")
    same = (depth_params.model, depth_params.grid.dbound, depth_params.data.final_dim) == \
        (params.model, params.grid.dbound, params.data.final_dim)
    if not same or len(depth.members) != len(network.members):
        raise ValueError(f"the depth network in {depth_dir} was trained with another model, grid.dbound or "
                         f"data.final_dim than params; retrain it ({_retrain(depth_dir)})")
    for member, source in zip(network.members, depth.members):
        member.depth_encoder.load_state_dict(source.encoder.state_dict(), strict=True)
    return info


def _phases(method: Method, manifest: dict, params: Params, cache_root: Path, focal, seed: int) -> list[Phase]:
    """One phase per target training set: the shift's phases then the full target when the method
    is progressive and the shift has phases, else the full target only."""
    if method.kind == "teacher" or method.trains_on == "target":
        steps = params.train.teacher_steps if method.kind == "teacher" else params.train.student_steps
        return [Phase("source" if method.kind == "teacher" else manifest["target"], steps, None)]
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
    return [Phase(name, n, make_dataset(cache_root, name, scenes, params, train=True, label=1, seed=seed,
                                        wide_aug=method.wide_aug, focal=focal) if uses_target else None)
            for (name, scenes), n in zip(targets, steps)]


def run_fingerprint(trained: dict, method: Method, manifest: dict, cache_root: Path, seed: int,
                    teacher_info: dict | None, weights: dict[str, float], boxes: Path | None = None,
                    target_cache: Path | None = None, depth_info: dict | None = None) -> str:
    """What a run trains on: its stage's params (``trained``, dualcross.stage_params.trained_params),
    seed, scenes, the cache's content digest, the detection labels (``boxes``, a detection run), its
    teacher and its frozen depth network. A checkpoint resumes only under the same fingerprint."""
    folders = {dataset_of(manifest["source"]), dataset_of(manifest["target"])}
    data = [cache_digest(Path(cache_root) / f) for f in sorted(folders)]
    if boxes is not None:
        data.append(hashlib.sha256(Path(boxes).read_bytes()).hexdigest())
    if target_cache is not None:            # the severity dial: target images of another world
        data.append(("target", cache_digest(Path(target_cache) / dataset_of(manifest["target"]))))
    if depth_info is not None:              # the frozen depth network (separate-tasks table)
        data.append(("depth_net", depth_info["fingerprint"], depth_info["steps"]))
    teacher = None if teacher_info is None else (teacher_info["fingerprint"], teacher_info["steps"])
    return fingerprint(method.name, seed, trained, manifest, data, teacher, weights)


def prepare(params: Params, method_name: str, shift: str, splits_dir: Path, cache_root: Path,
            out_dir: Path, teacher_dir: Path | None = None, weights: dict[str, float] | None = None,
            *, seed: int, dist: distributed.Dist = distributed.SINGLE, task: str = "segmentation",
            encoder: str | None = None, det_labels: Path | None = None,
            target_cache: Path | None = None, depth_dir: Path | None = None) -> tuple[RunSetup, dict]:
    """The RunSetup of a method on a shift with a training seed, and the run info to write when
    it ends. ``weights`` (from an objective file) replace ``method.weights(params)``; they must
    switch on the same terms. ``dist``: this process's place among several (dualcross.distributed).
    ``task`` "detection" trains the detection head on the BEV feature (L_GT from the boxes of the
    det_labels folder ``det_labels``); ``encoder`` replaces model.encoder (with_encoder).
    ``target_cache``: the cache the target batches come from when it is not ``cache_root`` (the
    severity dial: the target domain rendered at another severity). ``depth_dir``: the depth_net
    run a frozen_depth network lifts with."""
    method = get_method(method_name)
    if method.kind == "evaluate_only":
        raise ValueError(f"method {method.name!r} is not trained; see write_pointer_run")
    if method.detection_only and task != "detection":
        raise ValueError(f"method {method.name!r} is a detection baseline: it trains in stage train_det")
    if task == "detection" and method.kind != "teacher" and method.trains_on == "target":
        raise ValueError(f"method {method.name!r} trains on target labels; the detection stages train on source")
    params = with_encoder(params, encoder)
    manifest = load_manifest(splits_dir, shift)
    expected = method.weights(params)
    if weights is not None and {k for k, v in weights.items() if v} != {k for k, v in expected.items() if v}:
        raise ValueError(f"objective weights {weights} do not switch on the terms of {method.name!r} ({expected})")
    weights = dict(weights if weights is not None else expected)
    loss_weights = LossWeights.from_dict(weights)
    teacher, teacher_info = _load_teacher(method, teacher_dir, params, seed, task)
    runtime = configure(params.train.threads, params.train.precision, params.train.device,
                        dist.local_rank if dist.active else None)
    # Every random draw of training goes through torch's generator or the data's seeded ones;
    # NumPy's and Python's global generators are seeded too, because checkpoints store their
    # states and must be a pure function of the run (bit-identical files run to run).
    torch.manual_seed(seed)
    np.random.seed(seed)
    random.seed(seed)
    network = make_network(params, method.network, task)
    depth_info = _load_depth_net(method, None if depth_dir is None else Path(depth_dir), params, seed, network)
    model = TrainedModel(network, build_heads(network, params.model, loss_weights))
    boxes, boxes_file = None, None
    if task == "detection":
        from dualcross.detection.model import LABELS_FILE, BoxTable, detection_grid
        if det_labels is None:
            raise ValueError("a detection run needs the det_labels folder (--det-labels)")
        det = params.detection
        dataset = dataset_of(manifest["source"])
        boxes = BoxTable.load(Path(det_labels), dataset, list(det.classes), detection_grid(params.grid),
                              det.min_radius, det.max_objects)
        boxes_file = Path(det_labels) / LABELS_FILE.format(dataset=dataset)
    if dist.active and params.train.sync_batchnorm:
        distributed.convert_sync_batchnorm(model, runtime.device.type == "cuda")
    focal = source_focal(cache_root, manifest, params) if method.fov_match is not False else None
    if method.trains_on == "target":
        source = make_dataset(cache_root, manifest["target"], manifest["target_train"], params, train=True,
                              label=1, seed=seed, wide_aug=method.wide_aug, focal=focal)
    else:
        source = make_dataset(cache_root, manifest["source"], manifest["source_train"], params, train=True,
                              label=0, seed=seed, wide_aug=method.wide_aug, with_paint=method.needs_paint,
                              depth_target=method.depth_target)
    if target_cache is not None and Path(target_cache).resolve() == Path(cache_root).resolve():
        target_cache = None
    phases = _phases(method, manifest, params, cache_root if target_cache is None else Path(target_cache), focal,
                     seed)
    batch_size = params.train.teacher_batch_size if method.kind == "teacher" else params.train.student_batch_size
    out_dir = Path(out_dir)
    trained = trained_params(params, "train_det" if task == "detection"
                             else "teacher" if method.kind == "teacher" else "student")
    run_fp = run_fingerprint(trained, method, manifest, cache_root, seed, teacher_info, weights, boxes_file,
                             target_cache, depth_info)
    setup = RunSetup(model=model, teacher=teacher, weights=loss_weights, source=source, phases=phases,
                     batch_size=batch_size, train=params.train, seed=seed,
                     checkpoint=out_dir / CHECKPOINT, params=trained,
                     fingerprint=run_fp, desc=f"{method.name} {shift} seed {seed}",
                     autocast=runtime.autocast, target_forward=method.uses_target, device=runtime.device,
                     dist=dist, batch_key="train.teacher_batch_size" if method.kind == "teacher"
                     else "train.student_batch_size", distill=method.distill, boxes=boxes)
    info = {"method": method.name, "kind": method.kind, "network": method.network, "task": task,
            "encoder": params.model.encoder, "shift": shift,
            "source": manifest["source"], "target": manifest["target"], "trains_on": method.trains_on,
            "phases": [{"name": p.name, "steps": p.steps} for p in phases],
            "steps": sum(p.steps for p in phases), "fingerprint": run_fp,
            "teacher": os.path.relpath(Path(teacher_dir).resolve(), out_dir.resolve()) if teacher_dir else None,
            "weights": weights, "profile": params.profile, "seed": seed, "precision": runtime.precision,
            "device": runtime.device.type,
            "threads": runtime.threads, "processes": dist.world_size, "dataset": params.source.dataset,
            "classes": list(params.labels.classes)}
    if depth_info is not None:
        info["depth_net"] = os.path.relpath(Path(depth_dir).resolve(), out_dir.resolve())
    return setup, info


def write_pointer_run(method_name: str, shift: str, teacher_dir: Path, out_dir: Path, params: Params,
                      seed: int) -> dict:
    """The run folder of an evaluate-only method (lidar_teacher_on_target): run.json pointing at
    the checkpoint of the run it evaluates."""
    method = get_method(method_name)
    teacher = read_run_info(teacher_dir)
    if teacher["method"] != method.evaluates or teacher["shift"] != shift or teacher["seed"] != seed:
        raise ValueError(f"{method.name!r} evaluates a {method.evaluates!r} run of {shift}, seed {seed}; "
                         f"{teacher_dir} holds {teacher['method']!r} of {teacher['shift']}, seed {teacher['seed']}")
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    checkpoint = checkpoint_of(teacher_dir, teacher)
    # The checkpoint's hash: a retrained teacher changes this file, so DVC re-evaluates it.
    digest = hashlib.sha256(checkpoint.read_bytes()).hexdigest()
    info = {**teacher, "method": method.name, "kind": method.kind, "evaluates": method.evaluates,
            "checkpoint": os.path.relpath(checkpoint, out_dir.resolve()), "checkpoint_sha256": digest,
            "profile": params.profile, "seed": seed}
    write_json(out_dir / RUN_INFO, info)
    return info


def write_json(path: Path, value) -> None:
    """Write JSON atomically (tmp + os.replace). NaN and infinity are refused (not JSON)."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(path.name + ".tmp")
    tmp.write_text(json.dumps(value, indent=1, sort_keys=False, allow_nan=False) + "\n")
    os.replace(tmp, path)


def read_objective(path: Path, method_name: str) -> dict[str, float]:
    """The weights of an objective file ``{"method": name, "weights": {"GT": 1, "T": ...}}``
    (stage ``objective``)."""
    objective = json.loads(Path(path).read_text())
    if objective.get("method") != method_name:
        raise ValueError(f"{path} is the objective of {objective.get('method')!r}, not of {method_name!r}")
    return {k: float(v) for k, v in objective["weights"].items()}


def curve_summary(losses: Path) -> dict:
    """The last row of a run's loss curve (its final logged window) and the row count."""
    with Path(losses).open(newline="") as f:
        rows = list(csv.DictReader(f))
    if not rows:
        return {"logged_rows": 0, "final": {}}
    final = {k: (int(v) if k == "step" else float(v)) for k, v in rows[-1].items() if v != ""}
    return {"logged_rows": len(rows), "final": final}


def sidecar_path(out_dir: Path) -> Path:
    """Where a run folder's MLflow run id is kept: beside the folder, outside the DVC output."""
    out_dir = Path(out_dir)
    return out_dir.with_name(out_dir.name + ".mlflow.json")


def _resumable_step(setup: RunSetup) -> int:
    """The step a training would resume from (0: none), without loading the model."""
    if not setup.checkpoint.is_file():
        return 0
    state = load_checkpoint(setup.checkpoint)
    return int(state["step"]) if state["fingerprint"] == setup.fingerprint else 0


def execute(params: Params, method_name: str, shift: str, splits_dir: Path, cache_root: Path, out_dir: Path,
            teacher_dir: Path | None, stage: str, *, seed: int, resume: bool = True,
            stop_after: int | None = None, weights: dict[str, float] | None = None,
            losses: Path | None = None, train_metrics: Path | None = None, task: str = "segmentation",
            encoder: str | None = None, det_labels: Path | None = None, target_cache: Path | None = None,
            depth_dir: Path | None = None) -> dict:
    """Train (or, for an evaluate-only method, point at) a method's run folder, tracked as one
    MLflow run; returns the run info. The tracking store is opened before training. ``losses``
    (a plot file) and ``train_metrics`` are copies of the run folder's curve and summary."""
    method = get_method(method_name)
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    if method.kind == "evaluate_only":
        if not distributed.from_env().is_main:         # a pointer is written once
            return {}
        if teacher_dir is None:
            raise ValueError(f"{method.name!r} needs --teacher, the {method.evaluates!r} run folder")
        return write_pointer_run(method.name, shift, Path(teacher_dir), out_dir, params, seed)
    dist = distributed.setup(params.train.devices * params.train.nodes, params.train.device)
    try:
        setup, info = prepare(params, method.name, shift, splits_dir, cache_root, out_dir, teacher_dir, weights,
                              seed=seed, dist=dist, task=task, encoder=encoder, det_labels=det_labels,
                              target_cache=target_cache, depth_dir=depth_dir)
        if not dist.is_main:                    # rank 0 writes every file and the MLflow run
            train(setup, _NoLog(), stop_after=stop_after, resume=resume)
            distributed.barrier(dist)
            return info
        info = _execute_main(setup, info, params, method, shift, out_dir, stage, seed, resume, stop_after,
                             losses, train_metrics)
        distributed.barrier(dist)                 # the other ranks end when rank 0's files are written
    finally:
        distributed.teardown(dist)
    return info


class _NoLog:
    """The step logger of ranks other than 0."""

    def resume(self, step: int) -> None:
        pass

    def log_step(self, step: int, values: dict[str, float]) -> None:
        pass


def _execute_main(setup: RunSetup, info: dict, params: Params, method: Method, shift: str, out_dir: Path,
                  stage: str, seed: int, resume: bool, stop_after: int | None, losses: Path | None,
                  train_metrics: Path | None) -> dict:
    from dualcross import tracking
    start = _resumable_step(setup) if resume else 0
    # The DAG's lists and the global lambda_* are left out: a method's own weights are its
    # loss_weight.* params (an lss run logged lambda_T = 1 and looked like it distilled).
    flat = {k: v for k, v in dataclasses.asdict(params).items() if k not in tracking.NOT_LOGGED}
    tags = tracking.run_tags(stage, shift, method.name, params.profile, seed)
    tags.update({"fingerprint": setup.fingerprint, "checkpoint": tracking.repo_relative(setup.checkpoint),
                 "precision": info["precision"], "threads": str(info["threads"]),
                 "processes": str(info["processes"])})
    with tracking.start_run(experiment=params.tracking.experiment, stage=stage, name=f"{stage}/{shift}/{method.name}",
                            tags=tags, params={**flat, "seed": seed, **tracking.loss_weight_params(info["weights"])},
                            csv_path=out_dir / LOSSES, sidecar=sidecar_path(out_dir), resume_from=start,
                            fingerprint=setup.fingerprint) as run:
        (out_dir / RUN_INFO).unlink(missing_ok=True)       # a finished run is marked only at its end
        began = time.perf_counter()
        result = train(setup, run, stop_after=stop_after, resume=resume)
        wall = time.perf_counter() - began
        summary = {"steps": result.steps, **curve_summary(out_dir / LOSSES)}
        write_json(out_dir / TRAIN_METRICS, summary)
        if result.steps > result.resumed_from:
            per_step = wall / (result.steps - result.resumed_from)
            print(f"{setup.desc}: {result.steps - result.resumed_from} steps in {wall:.0f} s "
                  f"({per_step:.3f} s/step, {info['precision']}, {info['threads']} thread(s))")
            run.log_metrics({"s_per_step": per_step, "wall_s": wall})
        run.log_artifact(out_dir / TRAIN_METRICS)
        run.log_artifact(out_dir / LOSSES)
        if params.tracking.log_checkpoint:
            run.log_artifact(setup.checkpoint)
        if result.steps == info["steps"]:
            write_json(out_dir / RUN_INFO, info)
    for copy, original in ((losses, out_dir / LOSSES), (train_metrics, out_dir / TRAIN_METRICS)):
        if copy is not None and Path(copy).resolve() != original.resolve():
            Path(copy).parent.mkdir(parents=True, exist_ok=True)
            shutil.copyfile(original, copy)
    return info
