"""What each DVC stage reads of the params: the resolved values, one small file per stage kind.

The ``params`` stage (stages/params.py) validates the whole ``params.yaml`` and writes these
files; every other stage depends on its file instead of on params.yaml sections. That makes the
dependencies exact:

* a profile's overrides are resolved first, so ``profiles.default.train.teacher_steps`` reaches
  the teachers and not the students (DVC's own ``params:`` can only depend on a whole profile
  section);
* a loss weight reaches only the students whose method uses its term (``objective/<method>``: the
  method's effective weights, 0 for the terms it does not use);
* tracking settings (the MLflow experiment name, whether checkpoints are copied) reach no stage
  output, so changing them re-trains nothing.

Each file is a pure function of params.yaml (sorted keys, no clock), so a stage re-runs only
when a value it reads changed. ``python -m dualcross.stage_params`` prints which params each
stage kind reads.
"""
from __future__ import annotations

import dataclasses
import hashlib
import json
from pathlib import Path

from dualcross.config import Params
from dualcross.train.methods import METHODS

TEACHER_ONLY = ("teacher_steps", "teacher_batch_size")
STUDENT_ONLY = ("student_steps", "student_batch_size", "phase_steps", "grl", "alternate")


def _pick(tree: dict, keys: list[str]) -> dict:
    """{dotted key: value} of ``tree`` for ``keys`` ('a' or 'a.b')."""
    out = {}
    for key in keys:
        value = tree
        for part in key.split("."):
            value = value[part]
        out[key] = value
    return out


def stage_params(params: Params) -> dict[str, dict]:
    """{file name (without .json): the values that stage kind reads}."""
    p = dataclasses.asdict(params)
    train = p["train"]
    training = ["profile", "model", "data", "grid", "labels.classes", "source.dataset", "wide_aug"]
    out = {
        "world": _pick(p, ["source", "world"] if params.source.dataset == "synthetic" else ["source"]),
        "split": _pick(p, ["source", "shifts", "split"]),
        "depth_gt": _pick(p, ["grid.xbound", "grid.ybound", "grid.zbound", "labels", "depth_gt"]),
        "sheets": _pick(p, ["labels.classes", "grid.xbound"]),
        "teacher": {**_pick(p, training),
                    "train": {k: v for k, v in train.items() if k not in STUDENT_ONLY}},
        "student": {**_pick(p, training),
                    "train": {k: v for k, v in train.items() if k not in TEACHER_ONLY}},
        "evaluate": _pick(p, ["eval"]),
        # detection (stages train_det, evaluate_det): teachers and students in one stage kind
        "train_det": {**_pick(p, training + ["detection"]), "train": dict(train)},
        "evaluate_det": _pick(p, ["eval", "detection"]),
        "report": _pick(p, ["profile", "shifts", "methods", "seeds", "tables", "source.dataset"]),
    }
    weights = params.model.encoder_weights
    if weights not in ("", "random") and Path(weights).is_file():
        # The trunk's weights file is read by training but is not a DVC dependency of its own:
        # its hash here makes a new file re-run the trainings (and only when it changes).
        digest = hashlib.sha256(Path(weights).read_bytes()).hexdigest()
        for kind in ("teacher", "student", "train_det"):
            out[kind]["encoder_weights_sha256"] = digest
    for name, method in METHODS.items():
        if method.kind != "teacher":
            out[f"objective/{name}"] = {"method": name, "weights": method.weights(params)}
    return out


def nest(values: dict) -> dict:
    """A stage file's values as a partial params tree: {'labels.classes': x} -> {'labels': {'classes': x}}."""
    tree: dict = {}
    for key, value in values.items():
        node = tree
        *parents, leaf = key.split(".")
        for part in parents:
            node = node.setdefault(part, {})
        node[leaf] = value
    return tree


def trained_params(params: Params, kind: str) -> dict:
    """What a training run of ``kind`` (teacher | student) stores in its checkpoint and hashes into
    its fingerprint: exactly the values of its stage file (data/params/<kind>.json), as a partial
    params tree. An edit of any other param (another profile, the DAG's lists, a loss weight the
    method does not use, tracking) leaves the checkpoint's bytes unchanged."""
    if kind not in ("teacher", "student", "train_det"):
        raise ValueError(f"kind must be 'teacher', 'student' or 'train_det', got {kind!r}")
    return nest(stage_params(params)[kind])


def write_stage_params(params: Params, out: Path) -> list[Path]:
    """Write every file of stage_params under ``out``; returns their paths."""
    written = []
    for name, values in stage_params(params).items():
        path = Path(out) / f"{name}.json"
        path.parent.mkdir(parents=True, exist_ok=True)
        path.write_text(json.dumps(values, indent=1, sort_keys=True, allow_nan=False) + "\n")
        written.append(path)
    return written


def main() -> int:
    from dualcross.config import load
    for name, values in stage_params(load("params.yaml")).items():
        print(f"{name:28s} {' '.join(sorted(values))}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
