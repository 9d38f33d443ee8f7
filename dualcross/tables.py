"""What ``dvc repro`` builds: the union of the runs of the chosen tables (param ``tables``).

Each table of the report names the trainings and evaluations it needs. A run is identified by
its stage key ``<shift>-<method>-<seed>`` (teachers: ``<shift>-<teacher>-<seed>``), so two tables
that need the same run share it: the component ablation's rows *are* the main table's day→night
runs, and nothing is trained twice.

==========================  =========================================================================
table                       runs
==========================  =========================================================================
main                        every method of ``methods`` on every shift of ``shifts`` (the shift tables,
                            the domain-gap blocks, the claims)
baselines                   monolayout, oft on every shift of ``shifts`` (their rows of the shift tables),
                            and on lyft2nuscenes when that table is chosen too
lyft2nuscenes               lyft2nuscenes: every method of ``methods`` (outside the default ``shifts``: the
                            default run stays what one session on a 2-core machine trains); with
                            ``baselines`` also MonoLayout and OFT, the rows of its table
ablation_modules            day2night: lss, lss_dp, wide_aug, vanilla_da, depth_supv_da, dualcross
naive_lidar_supervision     boston2singapore, dry2rain, nuscenes2lyft: lss, lss_dp, dualcross
mixed_domain                boston2singapore: lss, vanilla_da, progressive_da, dualcross
depth_supervision           day2night: vanilla_da, dualcross_dp_{majority,random,softmax}, dualcross
teacher_supervision         day2night: depth_supv_da, dualcross_soft_label, dualcross
different_domain_gaps       day2night, dry2rain: vanilla_da, dualcross_no_dp, dualcross, dualcross_no_da,
                            dualcross_d1
scale_fov                   nuscenes2lyft: dualcross_no_scale_fov, dualcross_no_fov, dualcross
complexity                  day2night: oft, lss, dualcross (parameters; FPS is a benchmark's timing)
separate_tasks              day2night: lss, vanilla_da, depth_supv_da (the depth CEE column), and
                            frozen_depth_lss, frozen_depth_da, frozen_depth_dualcross (the segmentation
                            column: lifted with the frozen depth of a depth_net teacher-stage run)
severity_dial               day2night, dry2rain: lss, vanilla_da, dualcross with the target domain (night, rain)
                            rendered at severities 0, 0.25, 0.5, 0.75 (and the main world's): a world of the
                            target's scenes and a cache per severity (``world_severity@night0.25``,
                            ``depth_gt_severity@night0.25``), DA students per severity (``...-night0.25``),
                            every method evaluated on every severity (teachers, source-only students shared)
lidar_density               day2night: dualcross, input_fusion_teacher, depth_supv_da, lidar_teacher_on_target
                            with the LiDAR of 1-5 aggregated sweeps: a training cache per sweep count
                            (stage ``depth_gt_sweeps@sweeps<k>``, nuScenes only), its own teachers, and
                            run keys ``<shift>-<method>-<seed>-sweeps<k>``; the count of
                            ``depth_gt.nsweeps`` is the main runs themselves
detection_msds              3D detection, singapore2boston: lss, monodistill, depth_supv_da, dualcross
                            (stages ``det_labels``, ``train_det``, ``evaluate_det``)
detection_ms                3D detection without a domain shift (nuscenes_trainval): monodistill and
                            dualcross_no_da with EfficientNet-B0, dualcross_no_da with ResNet-50
==========================  =========================================================================

**Detection runs** (DETECTION_TABLES) are their own stages: ``train_det@<shift>-<method>[-<encoder>]-<seed>``
trains the LiDAR teacher detector (``<shift>-lidar_teacher-<seed>``) and the camera detectors,
``evaluate_det@...`` scores each camera detector with the devkit, and ``det_labels@nuscenes`` writes
the boxes they train on. ``<encoder>`` appears in a key when a row replaces ``model.encoder``.

Every table runs every seed of ``seeds``. Teachers are the ones the chosen students need (a
distilling method's teacher; the LiDAR teacher that ``lidar_teacher_on_target`` evaluates). Tables
of the paper that need runs not built yet are listed in ``PLANNED`` with what they need; asking
for one is an error that says so.

**Why files.** DVC cannot compute stages at parse time (no interpolation in ``vars``, no nested
lookups, no conditional stages), so the run lists live in ``runs.yaml`` (which the root's and
detection's dvc.yaml read through ``vars``) and in the generated
``pipelines/<kind>/<shift>-<seed>/dvc.yaml`` of the teacher, student and evaluate stages (the
template's stage with the runs of one shift and seed as its foreach: one small dvc.lock each, see
:data:`MATRIX_KINDS`). ``python -m dualcross.tables sync`` writes them from params.yaml and the
templates; the runner syncs before it starts; the ``params`` stage refuses stale ones, naming the
command. Because DVC
parses dvc.yaml before ``-S`` edits reach any stage, an edit of ``tables``, ``seeds``, ``shifts``
or ``methods`` goes through ``python -m dualcross.tables exp-run -S ...``, a drop-in for ``dvc exp
run`` that updates runs.yaml first; every other ``-S`` works with plain ``dvc exp run``.
"""
from __future__ import annotations

import argparse
import subprocess
import sys
from dataclasses import dataclass
from pathlib import Path

import yaml

from dualcross.train.methods import METHODS

RUNS_FILE = "runs.yaml"
HEADER = ("# Generated by `python -m dualcross.tables sync` from params.yaml (tables, shifts, methods,\n"
          "# seeds): the runs of the chosen tables. The root's and detection's dvc.yaml read it (vars); the\n"
          "# teacher, student and evaluate runs are also written into pipelines/<kind>/<shift>-<seed>/dvc.yaml.\n"
          "# Do not edit; dualcross/tables.py says why these are files.\n")
AXES = ("tables", "shifts", "methods", "seeds")
# The stage kinds of the matrix. Each is a template (pipelines/<kind>/stage.yaml, hand-written)
# that sync writes out as one dvc.yaml per shift and seed, pipelines/<kind>/<shift>-<seed>/dvc.yaml,
# with that shift's and seed's runs filled in as its foreach: DVC keeps one dvc.lock per dvc.yaml
# and rewrites the whole of it after every stage, holding its repository lock, so that the time of
# that rewrite (which grows with the file) is paid on a small lock (the root dvc.yaml says more).
MATRIX_KINDS = ("teacher", "student", "evaluate")
# The detection stages stay in one hand-written dvc.yaml (a few dozen stages at most).
DETECTION_FILE = "pipelines/detection/dvc.yaml"
DETECTION_KINDS = ("det_labels", "train_det", "evaluate_det")
PIPELINE_HEADER = ("# Generated by `python -m dualcross.tables sync` (the runner does it) from pipelines/{kind}/stage.yaml\n"
                   "# and runs.yaml: the {kind} stages of {shift}, seed {seed}. Do not edit; edit stage.yaml.\n")
_PATTERN = set("*?[")


def key_shift_seed(key: str) -> tuple[str, str]:
    """(shift, seed) of a matrix stage key ``<shift>-<method>-<seed>[-<suffix>]``: the shift is the
    first part, the seed the first part after it that is a number."""
    parts = key.split("-")
    seed = next((p for p in parts[1:] if p.isdigit()), None)
    if len(parts) < 3 or seed is None:
        raise ValueError(f"{key!r} is not a stage key <shift>-<method>-<seed>")
    return parts[0], seed


def matrix_file(kind: str, shift: str, seed) -> str:
    """The generated dvc.yaml of one stage kind, shift and seed."""
    return f"pipelines/{kind}/{shift}-{seed}/dvc.yaml"


def _addressable(stage: str) -> bool:
    """Whether the dvc.yaml of ``stage`` follows from its name: not a pattern, and for a matrix
    stage a key with a shift and a seed."""
    if _PATTERN & set(stage):
        return False
    name, _, key = stage.partition("@")
    if name not in MATRIX_KINDS:
        return True
    try:
        key_shift_seed(key)
    except ValueError:
        return False
    return True


def stage_address(stage: str) -> str:
    """What ``dvc repro`` takes for a stage name: ``evaluate@day2night-lss-0`` ->
    ``pipelines/evaluate/day2night-0/dvc.yaml:evaluate@day2night-lss-0``; a stage of the root
    dvc.yaml unchanged, and so is a name whose file does not follow from it (a pattern, which may
    span several files, or a matrix name without a shift and seed): :func:`repro_command` gives
    the runner's command for those."""
    name, _, key = stage.partition("@")
    if not _addressable(stage):
        return stage
    if name in DETECTION_KINDS:
        return f"{DETECTION_FILE}:{stage}"
    return stage if name not in MATRIX_KINDS else f"{matrix_file(name, *key_shift_seed(key))}:{stage}"


def repro_command(stages: list[str]) -> str:
    """The command that builds ``stages`` (and what they need): ``dvc repro <address> ...`` for
    stage names, ``python -m dualcross.runner '<name>' ...`` when the file of one is not known
    from its name (a pattern: the runner matches stage names across every dvc.yaml)."""
    if not all(_addressable(s) for s in stages):
        return "python -m dualcross.runner " + " ".join(f"'{s}'" for s in stages)
    return "dvc repro " + " ".join(stage_address(s) for s in stages)


@dataclass(frozen=True)
class TableRuns:
    """The runs of one table: methods per shift (None: the params' ``shifts`` / ``methods``);
    ``sweeps``: also with caches of that many aggregated LiDAR sweeps (the density figure)."""

    shifts: tuple[str, ...] | None
    methods: tuple[str, ...] | None
    description: str
    sweeps: tuple[int, ...] = ()
    severities: tuple[float, ...] = ()     # the severity dial: the target domain at these severities


TABLES: dict[str, TableRuns] = {
    "main": TableRuns(None, None, "the shift tables: every method of `methods` on every shift of `shifts`"),
    "baselines": TableRuns(None, ("monolayout", "oft"),
                           "the shift tables' other BEV baselines (MonoLayout, OFT) on every shift of `shifts`"),
    "lyft2nuscenes": TableRuns(("lyft2nuscenes",), None, "Lyft→nuScenes (appendix): every method of `methods`"),
    "ablation_modules": TableRuns(("day2night",), ("lss", "lss_dp", "wide_aug", "vanilla_da", "depth_supv_da",
                                                   "dualcross"), "component ablation, day→night"),
    "naive_lidar_supervision": TableRuns(("boston2singapore", "dry2rain", "nuscenes2lyft"),
                                         ("lss", "lss_dp", "dualcross"), "naive LiDAR supervision on the other shifts"),
    "mixed_domain": TableRuns(("boston2singapore",), ("lss", "vanilla_da", "progressive_da", "dualcross"),
                              "mixed domain gap, Boston→Singapore"),
    "depth_supervision": TableRuns(("day2night",), ("vanilla_da", "dualcross_dp_majority", "dualcross_dp_random",
                                                    "dualcross_dp_softmax", "dualcross"),
                                   "depth-GT signal for L_dp, day→night"),
    "teacher_supervision": TableRuns(("day2night",), ("depth_supv_da", "dualcross_soft_label", "dualcross"),
                                     "LiDAR-teacher signal: none, soft labels, features; day→night"),
    "different_domain_gaps": TableRuns(("day2night", "dry2rain"), ("vanilla_da", "dualcross_no_dp", "dualcross",
                                                                   "dualcross_no_da", "dualcross_d1"),
                                       "supervision and alignment place, day→night against dry→rain"),
    "scale_fov": TableRuns(("nuscenes2lyft",), ("dualcross_no_scale_fov", "dualcross_no_fov", "dualcross"),
                           "scaling augmentation and FoV matching, nuScenes→Lyft"),
    "complexity": TableRuns(("day2night",), ("oft", "lss", "dualcross"),
                            "parameter counts (FPS: python -m benchmarks.complexity, a timing)"),
    "separate_tasks": TableRuns(("day2night",), ("lss", "vanilla_da", "depth_supv_da", "frozen_depth_lss",
                                                 "frozen_depth_da", "frozen_depth_dualcross"),
                                "depth CEE of the DA steps, and segmentation on a frozen pretrained depth network"),
    "lidar_density": TableRuns(("day2night",), ("dualcross", "input_fusion_teacher", "depth_supv_da",
                                                "lidar_teacher_on_target"),
                               "target-val IoU against 1-5 aggregated LiDAR sweeps (a figure)", sweeps=(1, 2, 3, 4, 5)),
    "severity_dial": TableRuns(("day2night", "dry2rain"), ("lss", "vanilla_da", "dualcross"),
                               "target-val IoU against the severity of night and of rain (a figure)",
                               severities=(0.0, 0.25, 0.5, 0.75)),
}
# the severity dial's factor of a shift: (target domain, world param)
DIAL_FACTORS = {"day2night": ("night", "illumination"), "dry2rain": ("rain", "weather")}


def severity_tag(shift: str, severity: float) -> str:
    """``night0.25``: the suffix of a severity world, cache and run of the dial."""
    return f"{DIAL_FACTORS[shift][0]}{severity:g}"
PROFILE_ENCODER = "profile"
"""A detection row's ``encoder`` when it keeps ``model.encoder`` (the stage's --encoder value)."""


@dataclass(frozen=True)
class DetRow:
    """One camera-detector row of a detection table: a method (dualcross.train.methods) trained
    with the detection head, on ``model.encoder`` or on another trunk."""

    method: str
    encoder: str = PROFILE_ENCODER


@dataclass(frozen=True)
class DetectionTable:
    """A detection table: its shift and its rows ({paper row id: DetRow}); ``not_run``: rows of the
    paper that are not built, with the reason the report prints."""

    shift: str
    rows: dict[str, DetRow]
    description: str
    not_run: dict[str, str] | None = None


DETECTION_TABLES: dict[str, DetectionTable] = {
    "detection_msds": DetectionTable(
        "singapore2boston",
        {"lss": DetRow("lss"), "monodistill": DetRow("monodistill"), "depth_supv_da": DetRow("depth_supv_da"),
         "dualcross": DetRow("dualcross")},
        "3D detection under modality + domain shift, Singapore→Boston (mAP, NDS)"),
    # No domain shift, so DualCross has no domain to align: its rows are the LiDAR-teacher
    # distillation with L_dp (dualcross_no_da). MonoDistill runs on the EfficientNet-B0 trunk, so
    # that the first two rows differ only in how they use the LiDAR teacher.
    "detection_ms": DetectionTable(
        "nuscenes_trainval",
        {"monodistill": DetRow("monodistill", "efficientnet_b0"),
         "dualcross_efficientnet": DetRow("dualcross_no_da", "efficientnet_b0"),
         "dualcross_resnet50": DetRow("dualcross_no_da", "resnet50")},
        "3D detection under modality shift only, nuScenes train→val (mAP, NDS)",
        not_run={"set2set": "Set2Set is another detector architecture, a set-to-set transformer, not a training "
                            "method of this framework's BEV networks; its paper number stands alone"}),
}


def det_key(shift: str, row: DetRow, seed: int) -> str:
    """The stage key of a detection run: ``<shift>-<method>[-<encoder>]-<seed>``."""
    middle = row.method if row.encoder == PROFILE_ENCODER else f"{row.method}-{row.encoder}"
    return f"{shift}-{middle}-{seed}"


# tables of the paper whose runs are not built yet, and what they need
PLANNED: dict[str, str] = {}


class TablesError(ValueError):
    """A bad ``tables`` value or a stale runs file; the message says what to do."""


def expand(tables: list[str]) -> list[str]:
    """``tables`` with ``all`` replaced by every buildable table; an unknown or planned id is an error."""
    out: list[str] = []
    for t in tables:
        names = [*TABLES, *DETECTION_TABLES] if t == "all" else [t]
        for name in names:
            if name in PLANNED:
                raise TablesError(f"tables: {name!r} is not built yet: it needs {PLANNED[name]}")
            if name not in TABLES and name not in DETECTION_TABLES:
                planned = f" (not built yet: {', '.join(PLANNED)})" if PLANNED else ""
                raise TablesError(f"tables: {name!r} is not a table; known: all, "
                                  f"{', '.join([*TABLES, *DETECTION_TABLES])}{planned}")
            if name not in out:
                out.append(name)
    return out


def _teacher_of(method: str) -> str | None:
    m = METHODS[method]
    return m.teacher or m.evaluates


TEACHER_KINDS = ("lidar_teacher", "input_fusion", "depth_net")
"""The teacher-stage methods, in the order their stages are listed."""


def _teachers_of(method: str) -> tuple[str, ...]:
    """Every teacher-stage run a student reads: the teacher it distils from (or evaluates) and the
    depth network it lifts with."""
    return tuple(t for t in (_teacher_of(method), METHODS[method].depth_net) if t)


def runs(tables: list[str], shifts: list[str], methods: list[str], seeds: list[int],
         default_sweeps: int = 3) -> dict[str, dict]:
    """{"cache" | "teacher" | "student" | "evaluate": {stage key: item}} for dvc.yaml's foreach:
    the union of the chosen tables' runs, each once, in a stable order (shift, method, seed, then
    the density runs). ``default_sweeps`` is ``depth_gt.nsweeps``: a density run with that count
    is the main run itself."""
    pairs: dict[tuple[str, str, int], None] = {}       # (shift, method, sweeps; 0 = the main cache)
    chosen = expand(tables)
    # the tables that cover ``shifts`` (main, baselines) also cover Lyft→nuScenes when its table is
    # chosen: its table has MonoLayout and OFT rows, and `all` fills them without a `shifts` edit
    # (for main that adds nothing: the lyft2nuscenes table already runs every method of ``methods``)
    covered = list(dict.fromkeys(list(shifts) + (list(TABLES["lyft2nuscenes"].shifts)
                                                 if "lyft2nuscenes" in chosen else [])))
    for name in chosen:
        if name in DETECTION_TABLES:
            continue
        t = TABLES[name]
        for sweeps in (t.sweeps or (0,)):
            for shift in (t.shifts if t.shifts is not None else covered):
                for method in (t.methods if t.methods is not None else methods):
                    if method not in METHODS or METHODS[method].kind == "teacher" or METHODS[method].detection_only:
                        raise TablesError(f"table {name!r}: {method!r} is not a segmentation student method of "
                                          f"dualcross.train.methods")
                    pairs[(shift, method, 0 if sweeps == default_sweeps else sweeps)] = None
    shift_order = list(dict.fromkeys(list(shifts) + [s for s, _, _ in pairs]))
    method_order = list(dict.fromkeys(list(methods) + [m for _, m, _ in pairs]))
    ordered = sorted(pairs, key=lambda p: (p[2], shift_order.index(p[0]), method_order.index(p[1])))

    def suffix(sweeps: int) -> str:
        return "" if sweeps == 0 else f"-sweeps{sweeps}"

    def run_dep(shift: str, needed: str | None, seed: int, sweeps: int) -> str:
        """A teacher-stage run a student reads; a student without one repeats its split file."""
        return f"data/teacher/{shift}-{needed}-{seed}{suffix(sweeps)}" if needed else f"data/splits/{shift}.json"

    def cache(sweeps: int) -> str:
        return "data/cache" if sweeps == 0 else f"data/cache-sweeps{sweeps}"
    caches = {f"sweeps{k}": {"nsweeps": k, "out": cache(k)} for k in sorted({k for _, _, k in ordered if k})}
    teacher: dict[str, dict] = {}
    student: dict[str, dict] = {}
    evaluate: dict[str, dict] = {}
    for sweeps in sorted({k for _, _, k in ordered}):
        for shift in shift_order:                   # teachers in shift order, LiDAR teacher first
            for kind in TEACHER_KINDS:
                for seed in seeds:
                    if any(s == shift and kind in _teachers_of(m) and k == sweeps for s, m, k in ordered):
                        teacher[f"{shift}-{kind}-{seed}{suffix(sweeps)}"] = {
                            "shift": shift, "kind": kind, "seed": seed, "cache": cache(sweeps)}
    for shift, method, sweeps in ordered:
        for seed in seeds:
            key = f"{shift}-{method}-{seed}{suffix(sweeps)}"
            split = f"data/splits/{shift}.json"
            # its teacher, and the depth network a frozen_depth student lifts with
            dep, depth_dep = (run_dep(shift, needed, seed, sweeps) for needed in (_teacher_of(method),
                                                                                   METHODS[method].depth_net))
            # target_cache: where the target images come from (the main runs: the cache itself, and
            # the split file stands in as its dependency)
            student[key] = {"shift": shift, "method": method, "seed": seed, "teacher": dep, "depth_net": depth_dep,
                            "cache": cache(sweeps), "target_cache": cache(sweeps), "target_dep": split}
            evaluate[key] = {"shift": shift, "method": method, "seed": seed, "cache": cache(sweeps),
                             "sweeps": sweeps or default_sweeps, "severity": None, "model": f"data/student/{key}",
                             "target_cache": cache(sweeps), "target_dep": split}
    worlds, dial_caches = _severity_runs([TABLES[t] for t in chosen if t in TABLES], seeds, student, evaluate)
    return {"cache": caches, "teacher": teacher, "student": student, "evaluate": evaluate,
            "world_severity": worlds, "cache_severity": dial_caches,
            **detection_runs([t for t in chosen if t in DETECTION_TABLES], seeds)}


def _severity_runs(tables: list[TableRuns], seeds: list[int], student: dict, evaluate: dict) -> tuple[dict, dict]:
    """The severity dial's worlds, caches, students and evaluations (added to ``student`` and
    ``evaluate``): per shift and severity, a world of the target domain's scenes at that severity
    and its cache; a student of every method that reads target images (``uses_target``), trained
    with the target from that cache; and an evaluation of every method on that cache's target
    val, of its severity student or, for a source-only method, of its main run (shared). The main
    world's severity is the main runs themselves."""
    worlds: dict[str, dict] = {}
    caches: dict[str, dict] = {}
    for t in tables:
        for severity in t.severities:
            for shift in t.shifts:
                tag = severity_tag(shift, severity)
                domain = DIAL_FACTORS[shift][0]
                worlds[tag] = {"only": domain, "severity": severity, "out": f"data/world-{tag}"}
                caches[tag] = {"world": f"data/world-{tag}", "out": f"data/cache-{tag}"}
                for method in t.methods:
                    for seed in seeds:
                        main = f"{shift}-{method}-{seed}"
                        key = f"{main}-{tag}"
                        target = f"data/cache-{tag}"
                        if METHODS[method].uses_target:
                            student[key] = {**student[main], "target_cache": target, "target_dep": target}
                            model = f"data/student/{key}"
                        else:
                            model = f"data/student/{main}"
                        evaluate[key] = {**evaluate[main], "severity": severity, "model": model,
                                         "target_cache": target, "target_dep": target}
    return worlds, caches


def detection_runs(tables: list[str], seeds: list[int]) -> dict[str, dict]:
    """{"det_labels" | "train_det" | "evaluate_det": {stage key: item}} of the chosen detection
    tables: per shift and seed the LiDAR teacher detector (when a row distils from it), then every
    row's camera detector, each once."""
    train: dict[str, dict] = {}
    evaluate: dict[str, dict] = {}
    for name in tables:
        t = DETECTION_TABLES[name]
        for row in t.rows.values():
            method = METHODS.get(row.method)
            if method is None or method.kind != "student" or method.trains_on != "source":
                raise TablesError(f"table {name!r}: {row.method!r} is not a source-trained student method")
    for name in tables:
        t = DETECTION_TABLES[name]
        for seed in seeds:
            if any(METHODS[r.method].teacher for r in t.rows.values()):
                key = f"{t.shift}-lidar_teacher-{seed}"
                train[key] = {"shift": t.shift, "method": "lidar_teacher", "seed": seed, "encoder": PROFILE_ENCODER,
                              "teacher": f"data/splits/{t.shift}.json", "objective": "data/params/train_det.json"}
    for name in tables:
        t = DETECTION_TABLES[name]
        for row in t.rows.values():
            for seed in seeds:
                key = det_key(t.shift, row, seed)
                needed = METHODS[row.method].teacher
                teacher = f"data/det/train/{t.shift}-{needed}-{seed}" if needed else f"data/splits/{t.shift}.json"
                train[key] = {"shift": t.shift, "method": row.method, "seed": seed, "encoder": row.encoder,
                              "teacher": teacher, "objective": f"data/params/objective/{row.method}.json"}
                evaluate[key] = {"shift": t.shift, "method": row.method, "seed": seed, "encoder": row.encoder}
    labels = {"nuscenes": {"out": "data/det_labels"}} if train else {}
    return {"det_labels": labels, "train_det": train, "evaluate_det": evaluate}


def _default_sweeps(raw: dict) -> int:
    """depth_gt.nsweeps of a params tree's profile; a params problem is a :class:`TablesError`."""
    from dualcross.config import ConfigError, resolve
    try:
        return resolve(raw, "params").depth_gt.nsweeps
    except ConfigError as err:
        raise TablesError("params: " + "; ".join(err.problems)) from None


def runs_of_params(raw: dict) -> dict[str, dict]:
    """The runs of a params tree (params.yaml as loaded; its profile gives depth_gt.nsweeps)."""
    return runs(list(raw["tables"]), list(raw["shifts"]), list(raw["methods"]), [int(s) for s in raw["seeds"]],
                _default_sweeps(raw))


def render(all_runs: dict[str, dict]) -> str:
    return HEADER + yaml.safe_dump({"runs": all_runs}, sort_keys=False, width=120)


def render_pipelines(all_runs: dict[str, dict], root: Path) -> dict[str, str]:
    """{path relative to ``root``: text} of every generated dvc.yaml (:data:`MATRIX_KINDS`): per
    kind, shift and seed with runs, the template's stage with those runs as its foreach."""
    out: dict[str, str] = {}
    for kind in MATRIX_KINDS:
        template_path = Path(root) / "pipelines" / kind / "stage.yaml"
        if not template_path.is_file():
            raise TablesError(f"{template_path} is missing: the template of the {kind} stages")
        try:
            do = yaml.safe_load(template_path.read_text())["stages"][kind]["do"]
        except (yaml.YAMLError, KeyError, TypeError) as err:
            raise TablesError(f"{template_path}: expected stages: {kind}: do: (the stage), got an error "
                              f"({type(err).__name__}: {err})") from None
        groups: dict[tuple[str, str], dict] = {}
        for key, item in all_runs[kind].items():
            groups.setdefault((item["shift"], str(item["seed"])), {})[key] = item
        for (shift, seed), items in groups.items():
            tree = {"stages": {kind: {"foreach": items, "do": do}}}
            out[matrix_file(kind, shift, seed)] = (PIPELINE_HEADER.format(kind=kind, shift=shift, seed=seed)
                                                   + yaml.safe_dump(tree, sort_keys=False, width=120))
    return out


def generated_files(root: Path) -> list[Path]:
    """The generated dvc.yaml files there are now under ``root``."""
    return sorted(p for kind in MATRIX_KINDS for p in (Path(root) / "pipelines" / kind).glob("*/dvc.yaml"))


def read_params_tree(params_path: Path) -> dict:
    """params.yaml as a tree, read as DVC reads it (YAML 1.2 floats)."""
    from dualcross.config import Yaml12Loader
    return yaml.load(Path(params_path).read_text(), Loader=Yaml12Loader)


def sync(params_path: Path, runs_path: Path, raw: dict | None = None) -> bool:
    """Write runs.yaml and the generated dvc.yaml files beside it (:func:`render_pipelines`, and
    remove those of a shift and seed no longer chosen; their dvc.lock stays, for the runner to
    move or drop its entries); True when anything changed."""
    all_runs = runs_of_params(read_params_tree(params_path) if raw is None else raw)
    runs_path = Path(runs_path)
    root = runs_path.parent
    files = {runs_path: render(all_runs), **{root / k: v for k, v in render_pipelines(all_runs, root).items()}}
    changed = False
    for path, text in files.items():
        if not (path.is_file() and path.read_text() == text):
            path.parent.mkdir(parents=True, exist_ok=True)
            path.write_text(text)
            changed = True
    for path in generated_files(root):
        if path not in files:
            path.unlink()
            changed = True
    return changed


def check(raw: dict, runs_path: Path) -> None:
    """TablesError unless runs.yaml and the generated dvc.yaml files are what the params (and the
    templates) give (the ``params`` stage calls it)."""
    runs_path = Path(runs_path)
    all_runs = runs_of_params(raw)
    want = render(all_runs)
    hint = (f"run `python -m dualcross.tables sync` (the runner does it itself); an experiment that edits "
            f"{', '.join(AXES)} runs as `python -m dualcross.tables exp-run -S ...` in place of `dvc exp run -S ...`")
    if not runs_path.is_file() or runs_path.read_text() != want:
        state = "is missing" if not runs_path.is_file() else "does not match params.yaml's " + ", ".join(AXES)
        raise TablesError(f"{runs_path} {state}: {hint}")
    root = runs_path.parent
    files = render_pipelines(all_runs, root)
    stale = sorted([k for k, v in files.items() if not ((root / k).is_file() and (root / k).read_text() == v)]
                   + [p.relative_to(root).as_posix() for p in generated_files(root)
                      if p.relative_to(root).as_posix() not in files])
    if stale:
        shown = ", ".join(stale[:4]) + (f" (+{len(stale) - 4} more)" if len(stale) > 4 else "")
        raise TablesError(f"the generated dvc.yaml files {shown} do not match runs.yaml and "
                          f"pipelines/<kind>/stage.yaml: {hint}")


def summary(all_runs: dict[str, dict], tables: list[str]) -> str:
    caches = f", {len(all_runs['cache'])} extra LiDAR caches" if all_runs["cache"] else ""
    det = (f"; detection: {len(all_runs['train_det'])} training and {len(all_runs['evaluate_det'])} evaluation runs"
           if all_runs.get("train_det") else "")
    if all_runs.get("world_severity"):
        caches += f", {len(all_runs['world_severity'])} severity worlds and caches"
    return (f"tables {', '.join(expand(tables))}: {len(all_runs['teacher'])} teacher, "
            f"{len(all_runs['student'])} student and {len(all_runs['evaluate'])} evaluation runs{caches}{det}")


def _set(tree: dict, dotted: str, value) -> None:
    node = tree
    *parents, leaf = dotted.split(".")
    for part in parents:
        node = node.setdefault(part, {})
    node[leaf] = value


def apply_overrides(raw: dict, sets: list[str]) -> dict:
    """``raw`` with DVC's ``-S key=value`` edits of params.yaml applied (value parsed as YAML, as DVC
    does; a ``file:`` prefix other than params.yaml is left to DVC)."""
    from dualcross.config import Yaml12Loader
    out = yaml.safe_load(yaml.safe_dump(raw))
    for item in sets:
        if "=" not in item:
            raise TablesError(f"-S {item!r}: expected key=value")
        key, value = item.split("=", 1)
        if ":" in key:
            path, key = key.split(":", 1)
            if Path(path).name != "params.yaml":
                continue
        _set(out, key.lstrip("+"), yaml.load(value, Loader=Yaml12Loader))
    return out


def _sets(args: list[str]) -> list[str]:
    out, it = [], iter(range(len(args)))
    for i in it:
        a = args[i]
        if a in ("-S", "--set-param") and i + 1 < len(args):
            out.append(args[i + 1])
            next(it, None)
        elif a.startswith("--set-param="):
            out.append(a.split("=", 1)[1])
        elif a.startswith("-S") and len(a) > 2:
            out.append(a[2:])
    return out


def main(argv: list[str] | None = None) -> int:
    argv = sys.argv[1:] if argv is None else argv
    if argv[:1] == ["exp-run"]:                     # everything after it goes to `dvc exp run`
        rest = argv[1:]
        raw = apply_overrides(read_params_tree(Path("params.yaml")), _sets(rest))
        before = {p: p.read_text() for p in [Path(RUNS_FILE), *generated_files(Path("."))] if p.is_file()}
        try:
            changed = sync(Path("params.yaml"), Path(RUNS_FILE), raw)
        except TablesError as err:
            raise SystemExit(str(err)) from None
        print(f"{RUNS_FILE}: {'updated' if changed else 'unchanged'}; {summary(runs_of_params(raw), raw['tables'])}")
        # DVC puts only git-tracked files into an experiment: a generated dvc.yaml git does not
        # track yet (a shift or seed not chosen in the commit) is staged as intended-to-add, as DVC
        # asks for new files, and unstaged again below for a queued or temp experiment
        untracked = subprocess.run(["git", "ls-files", "--others", "--exclude-standard", "--", "pipelines"],
                                   capture_output=True, text=True).stdout.split()
        new = sorted(set(untracked) & {p.as_posix() for p in generated_files(Path("."))})
        if new:
            subprocess.run(["git", "add", "--intent-to-add", "--", *new], check=False, capture_output=True)
        code = subprocess.run([sys.executable, "-m", "dvc", "exp", "run", *rest]).returncode
        if Path(RUNS_FILE) in before and any(a in ("--queue", "--temp") for a in rest):
            # the experiment took its copy; the workspace keeps the params.yaml it had, its run list
            # and its generated dvc.yaml files
            if new:
                subprocess.run(["git", "reset", "-q", "--", *new], check=False, capture_output=True)
            for path in generated_files(Path(".")):
                if path not in before:
                    path.unlink()
            for path, text in before.items():
                path.parent.mkdir(parents=True, exist_ok=True)
                path.write_text(text)
        return code
    ap = argparse.ArgumentParser(prog="python -m dualcross.tables", description=__doc__,
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("command", choices=("sync", "show", "check"),
                    help="sync: write runs.yaml and the generated pipelines/<kind>/<shift>-<seed>/dvc.yaml; show: the runs per table; check: exit 1 when runs.yaml is stale "
                         "(exp-run [dvc exp run args]: sync with the -S edits applied, then dvc exp run)")
    ap.add_argument("--params", default="params.yaml")
    ap.add_argument("--runs", default=RUNS_FILE)
    ap.add_argument("--tables", nargs="+", metavar="TABLE",
                    help="show only: these tables instead of params.yaml's (e.g. --tables all); "
                         "params.yaml is not changed")
    args = ap.parse_args(argv)
    raw = read_params_tree(Path(args.params))
    if args.tables is not None and args.command != "show":
        ap.error("--tables goes with show only: sync and check read params.yaml's tables")
    try:
        if args.command == "sync":
            changed = sync(Path(args.params), Path(args.runs), raw)
            print(f"{args.runs} and the generated pipelines/<kind>/<shift>-<seed>/dvc.yaml: "
                  f"{'updated' if changed else 'unchanged'}; {summary(runs_of_params(raw), raw['tables'])}")
        elif args.command == "check":
            check(raw, Path(args.runs))
            print(f"{args.runs}: up to date; {summary(runs_of_params(raw), raw['tables'])}")
        else:
            needs = ""
            nsweeps = _default_sweeps(raw)   # params.yaml's own choice must be valid
            if args.tables is not None:
                chosen = [t for arg in args.tables for t in arg.split(",") if t]
                expand(chosen)
                try:
                    runs_of_params({**raw, "tables": chosen})
                except TablesError as err:
                    # a choice that needs other params as well (lidar_density: 4 sweeps a key
                    # frame): its runs are counted all the same, and the last line says what it needs
                    needs = str(err).removeprefix("params: ")
                raw = {**raw, "tables": chosen}

            def runs_of(tables: list[str]) -> dict[str, dict]:
                return runs(tables, list(raw["shifts"]), list(raw["methods"]), [int(s) for s in raw["seeds"]],
                            nsweeps)
            for name in expand(raw["tables"]):
                one = runs_of([name])
                if name in DETECTION_TABLES:
                    print(f"{name:26s} {DETECTION_TABLES[name].description}: {len(one['train_det'])} detection "
                          f"trainings, {len(one['evaluate_det'])} evaluations")
                    continue
                print(f"{name:26s} {TABLES[name].description}: {len(one['student'])} students, "
                      f"{len(one['teacher'])} teachers")
            print(summary(runs_of(list(raw["tables"])), raw["tables"]) + " (each run once)")
            for name, what in PLANNED.items():
                print(f"{name:26s} not built yet: needs {what}")
            if needs:
                print(f"to build this choice, params.yaml also needs: {needs}")
    except TablesError as err:
        print(err, file=sys.stderr)
        return 1
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
