"""The `tables` param: the union of the chosen tables' runs, each once; the teachers the chosen
students need; runs.yaml kept in step with params.yaml (sync, the params stage's check, exp-run's
-S edits); dvc.yaml's stages are exactly the runs."""
from __future__ import annotations

import shutil
import subprocess
import sys

import pytest
import yaml

from dualcross.tables import (DETECTION_FILE, DETECTION_KINDS, MATRIX_KINDS, TablesError, _sets, apply_overrides,
                              check, expand, generated_files, key_shift_seed, render, repro_command, runs,
                              runs_of_params, stage_address, sync)
from tests.conftest import REPO


def _copy_pipelines(root, *names):
    """The repository's hand-written dvc.yaml files (the root's and detection's), the templates of
    the generated ones (pipelines/<kind>/stage.yaml) and ``names`` into ``root``."""
    for path in [REPO / "dvc.yaml", REPO / DETECTION_FILE, *sorted((REPO / "pipelines").glob("*/stage.yaml"))]:
        (root / path.relative_to(REPO)).parent.mkdir(parents=True, exist_ok=True)
        shutil.copy(path, root / path.relative_to(REPO))
    for name in names:
        shutil.copy(REPO / name, root / name)

SHIFTS = ["day2night", "dry2rain", "boston2singapore", "nuscenes2lyft"]
METHODS = ["lss", "lss_dp", "wide_aug", "vanilla_da", "progressive_da", "depth_supv_da", "input_fusion_teacher",
           "dualcross", "bn_adapt", "target_supervised", "lidar_teacher_on_target"]


def test_main_is_every_method_on_every_shift_and_seed_with_the_stage_names_of_the_matrix():
    r = runs(["main"], SHIFTS, METHODS, [0, 1, 2])
    assert list(r["student"]) == [f"{s}-{m}-{k}" for s in SHIFTS for m in METHODS for k in (0, 1, 2)]
    assert r["evaluate"].keys() == r["student"].keys()
    assert set(r["teacher"]) == {f"{s}-{t}-{k}" for s in SHIFTS for t in ("lidar_teacher", "input_fusion")
                                 for k in (0, 1, 2)}
    assert r["student"]["day2night-dualcross-1"]["teacher"] == "data/teacher/day2night-lidar_teacher-1"
    assert r["student"]["dry2rain-input_fusion_teacher-0"]["teacher"] == "data/teacher/dry2rain-input_fusion-0"
    assert r["student"]["nuscenes2lyft-lidar_teacher_on_target-2"]["teacher"] == \
        "data/teacher/nuscenes2lyft-lidar_teacher-2"
    assert r["student"]["day2night-lss-0"]["teacher"] == "data/splits/day2night.json"


def test_only_the_teachers_the_chosen_students_need_are_trained():
    r = runs(["main"], ["day2night"], ["lss", "vanilla_da"], [0])
    assert r["teacher"] == {}
    r = runs(["main"], ["day2night"], ["lss", "dualcross"], [0, 1])
    assert list(r["teacher"]) == ["day2night-lidar_teacher-0", "day2night-lidar_teacher-1"]


def test_tables_share_runs_and_nothing_is_trained_twice():
    main = runs(["main"], SHIFTS, METHODS, [0, 1, 2])
    both = runs(["main", "ablation_modules", "naive_lidar_supervision", "mixed_domain"], SHIFTS, METHODS, [0, 1, 2])
    assert both == main                                    # the ablations' rows are main runs here
    alone = runs(["ablation_modules"], SHIFTS, METHODS, [0, 1, 2])
    assert {k.rsplit("-", 1)[0] for k in alone["student"]} == {
        f"day2night-{m}" for m in ("lss", "lss_dp", "wide_aug", "vanilla_da", "depth_supv_da", "dualcross")}
    assert list(alone["teacher"]) == [f"day2night-lidar_teacher-{k}" for k in (0, 1, 2)]
    pairs = ({("day2night", m) for m in ("oft", "lss", "lss_dp", "wide_aug", "vanilla_da", "depth_supv_da", "dualcross",
                                         "dualcross_dp_majority", "dualcross_dp_random", "dualcross_dp_softmax",
                                         "dualcross_soft_label", "dualcross_no_dp", "dualcross_no_da", "dualcross_d1",
                                         "monolayout")}
             | {("dry2rain", m) for m in ("vanilla_da", "dualcross_no_dp", "dualcross", "dualcross_no_da", "dualcross_d1")}
             | {("nuscenes2lyft", m) for m in ("dualcross_no_scale_fov", "dualcross_no_fov", "dualcross")}
             | {("lyft2nuscenes", m) for m in ("lss", "monolayout", "oft")}
             | {("day2night", m) for m in ("input_fusion_teacher", "lidar_teacher_on_target")}
             | {("day2night", m) for m in ("frozen_depth_lss", "frozen_depth_da", "frozen_depth_dualcross")}
             | {(s, m) for s in ("boston2singapore", "dry2rain", "nuscenes2lyft") for m in ("lss", "lss_dp", "dualcross")}
             | {("boston2singapore", m) for m in ("lss", "vanilla_da", "progressive_da", "dualcross")}
             | {("dry2rain", m) for m in ("lss", "vanilla_da", "dualcross")})       # the severity dial's main runs
    main_runs = {k for k in runs(["all"], ["day2night"], ["lss"], [0])["student"]
                 if "-sweeps" not in k and not k.split("-")[-1].startswith(("night", "rain"))}
    assert {k.rsplit("-", 1)[0] for k in main_runs} == {f"{s}-{m}" for s, m in pairs}


def test_lyft2nuscenes_gets_the_baselines_rows_when_both_tables_are_chosen():
    """The Lyft→nuScenes table has MonoLayout and OFT rows: `baselines` covers that shift when
    its table is chosen, so `all` fills every cell of it without a `shifts` edit, and it is the
    same run list as that shift put in `shifts`."""
    def pairs(r):
        return {k.rsplit("-", 1)[0] for k in r["student"]}
    assert not any(k.startswith("lyft2nuscenes") for k in pairs(runs(["main", "baselines"], SHIFTS, METHODS, [0])))
    assert {"lyft2nuscenes-monolayout", "lyft2nuscenes-oft"} <= pairs(runs(["baselines", "lyft2nuscenes"], SHIFTS,
                                                                             METHODS, [0]))
    assert not any(k.startswith("lyft2nuscenes-mono") for k in pairs(runs(["lyft2nuscenes"], SHIFTS, METHODS, [0])))
    chosen = ["main", "baselines", "lyft2nuscenes", "ablation_modules"]
    assert runs(chosen, SHIFTS, METHODS, [0, 1]) == runs(chosen, SHIFTS + ["lyft2nuscenes"], METHODS, [0, 1])


def test_unknown_and_planned_tables_are_refused_by_the_params_check(tmp_path):
    from dualcross.config import ConfigError, load
    assert expand(["all"]) == ["main", "baselines", "lyft2nuscenes", "ablation_modules", "naive_lidar_supervision",
                               "mixed_domain", "depth_supervision", "teacher_supervision", "different_domain_gaps",
                               "scale_fov", "complexity", "separate_tasks", "lidar_density", "severity_dial",
                               "detection_msds", "detection_ms"]
    raw = yaml.safe_load((REPO / "params.yaml").read_text())
    raw["tables"] = ["main", "mian"]
    path = tmp_path / "params.yaml"
    path.write_text(yaml.safe_dump(raw))
    with pytest.raises(ConfigError) as err:
        load(path)
    assert any("tables: 'mian' is not a table; known: all, main" in p for p in err.value.problems)


def test_a_stale_runs_file_is_refused_with_the_command_that_syncs_it(tmp_path):
    raw = yaml.safe_load((REPO / "params.yaml").read_text())
    _copy_pipelines(tmp_path)
    params, runs_file = tmp_path / "params.yaml", tmp_path / "runs.yaml"
    params.write_text(yaml.safe_dump(raw))
    with pytest.raises(TablesError, match="is missing: run `python -m dualcross.tables sync`"):
        check(raw, runs_file)
    assert sync(params, runs_file) is True and sync(params, runs_file) is False
    check(raw, runs_file)
    raw["seeds"] = [0]
    with pytest.raises(TablesError, match="does not match params.yaml's tables, shifts, methods, seeds.*exp-run"):
        check(raw, runs_file)


def test_generated_dvc_yaml_files_follow_the_runs_and_the_templates_and_stale_ones_are_refused(tmp_path):
    """sync writes one dvc.yaml per stage kind, shift and seed (and removes those no longer
    chosen); the params stage's check refuses a generated file that an edit of a template or a
    hand edit left behind, and a missing template is named."""
    raw = yaml.safe_load((REPO / "params.yaml").read_text())
    _copy_pipelines(tmp_path)
    params, runs_file = tmp_path / "params.yaml", tmp_path / "runs.yaml"
    raw["seeds"] = [0, 1]
    params.write_text(yaml.safe_dump(raw))
    sync(params, runs_file)
    made = {p.relative_to(tmp_path).as_posix() for p in generated_files(tmp_path)}
    assert made == {f"pipelines/{k}/{s}-{seed}/dvc.yaml" for k in MATRIX_KINDS for s in raw["shifts"] for seed in (0, 1)}
    tree = yaml.safe_load((tmp_path / "pipelines/student/day2night-1/dvc.yaml").read_text())
    assert sorted(tree["stages"]["student"]["foreach"]) == sorted(f"day2night-{m}-1" for m in raw["methods"])
    template = yaml.safe_load((tmp_path / "pipelines/student/stage.yaml").read_text())
    assert tree["stages"]["student"]["do"] == template["stages"]["student"]["do"]
    assert tree["stages"]["student"]["do"]["wdir"] == "../../.."

    raw["seeds"] = [0]                                       # seed 1's files go
    params.write_text(yaml.safe_dump(raw))
    assert sync(params, runs_file) is True
    assert not (tmp_path / "pipelines/student/day2night-1/dvc.yaml").exists()
    assert (tmp_path / "pipelines/student/day2night-0/dvc.yaml").is_file()
    check(raw, runs_file)

    template_file = tmp_path / "pipelines/evaluate/stage.yaml"
    template_file.write_text(template_file.read_text().replace("- dualcross/viz.py\n", ""))
    with pytest.raises(TablesError, match=r"generated dvc.yaml files pipelines/evaluate/.*/dvc.yaml do not match"):
        check(raw, runs_file)
    sync(params, runs_file)
    check(raw, runs_file)
    template_file.unlink()
    with pytest.raises(TablesError, match="pipelines/evaluate/stage.yaml is missing"):
        check(raw, runs_file)


def test_exp_run_applies_the_set_params_as_dvc_does():
    raw = yaml.safe_load((REPO / "params.yaml").read_text())
    args = ["-S", "tables=[ablation_modules]", "--set-param=seeds=[0]", "-Slambda_T=0.5", "--queue",
            "-S", "params.yaml:profiles.default.train.lr=1e-3", "-S", "other.yaml:x=1"]
    assert _sets(args) == ["tables=[ablation_modules]", "seeds=[0]", "lambda_T=0.5",
                           "params.yaml:profiles.default.train.lr=1e-3", "other.yaml:x=1"]
    out = apply_overrides(raw, _sets(args))
    assert out["tables"] == ["ablation_modules"] and out["seeds"] == [0] and out["lambda_T"] == 0.5
    assert out["profiles"]["default"]["train"]["lr"] == 1e-3 and "x" not in out
    assert raw["seeds"] == [0, 1, 2]                         # the loaded tree is not touched
    assert len(runs_of_params(out)["student"]) == 6


def test_dvc_yaml_stages_are_exactly_the_runs_of_the_committed_runs_file(tmp_path):
    raw = yaml.safe_load((REPO / "params.yaml").read_text())
    assert (REPO / "runs.yaml").read_text() == render(runs_of_params(raw)), "run python -m dualcross.tables sync"
    root = tmp_path / "repo"
    root.mkdir()
    _copy_pipelines(root, "params.yaml")
    raw["tables"], raw["seeds"] = ["ablation_modules"], [0, 1]
    (root / "params.yaml").write_text(yaml.safe_dump(raw))
    sync(root / "params.yaml", root / "runs.yaml")
    subprocess.run(["git", "init", "-q"], cwd=root, check=True)
    subprocess.run([sys.executable, "-m", "dvc", "init", "-q"], cwd=root, check=True)
    addresses = subprocess.run([sys.executable, "-m", "dvc", "stage", "list", "--all", "--name-only"], cwd=root,
                               check=True, capture_output=True, text=True).stdout.split()
    out = [s.rpartition(":")[2] for s in addresses]
    assert sorted(addresses) == sorted(stage_address(s) for s in out)     # what the report's commands say
    want = runs_of_params(raw)
    assert sorted(s for s in out if "@" in s) == sorted(
        [f"teacher@{k}" for k in want["teacher"]] + [f"student@{k}" for k in want["student"]]
        + [f"evaluate@{k}" for k in want["evaluate"]])
    assert len(want["student"]) == 12 and len(want["teacher"]) == 2


def test_the_density_table_adds_a_cache_teachers_and_runs_per_sweep_count_sharing_the_default():
    r = runs(["lidar_density"], SHIFTS, METHODS, [0], default_sweeps=3)
    assert r["cache"] == {f"sweeps{k}": {"nsweeps": k, "out": f"data/cache-sweeps{k}"} for k in (1, 2, 4, 5)}
    methods = ("dualcross", "input_fusion_teacher", "depth_supv_da", "lidar_teacher_on_target")
    assert set(r["student"]) == ({f"day2night-{m}-0" for m in methods}
                                 | {f"day2night-{m}-0-sweeps{k}" for m in methods for k in (1, 2, 4, 5)})
    run = r["student"]["day2night-dualcross-0-sweeps1"]
    assert run["cache"] == "data/cache-sweeps1" and run["teacher"] == "data/teacher/day2night-lidar_teacher-0-sweeps1"
    assert r["student"]["day2night-dualcross-0"]["cache"] == "data/cache"           # 3 sweeps: the main run
    assert r["evaluate"]["day2night-depth_supv_da-0-sweeps5"]["sweeps"] == 5
    assert set(r["teacher"]) == {f"day2night-{t}-0{s}" for t in ("lidar_teacher", "input_fusion")
                                 for s in ("", "-sweeps1", "-sweeps2", "-sweeps4", "-sweeps5")}
    assert runs(["main"], SHIFTS, METHODS, [0])["cache"] == {}


def test_dvc_yaml_has_a_density_cache_stage_only_when_the_table_is_chosen(tmp_path):
    raw = yaml.safe_load((REPO / "params.yaml").read_text())
    root = tmp_path / "repo"
    root.mkdir()
    _copy_pipelines(root, "params.yaml")
    subprocess.run(["git", "init", "-q"], cwd=root, check=True)
    subprocess.run([sys.executable, "-m", "dvc", "init", "-q"], cwd=root, check=True)

    raw["world"]["sweeps_per_keyframe"] = 4                 # what lidar_density asks for (the params check)

    def stages(tables):
        (root / "params.yaml").write_text(yaml.safe_dump({**raw, "tables": tables, "seeds": [0]}))
        sync(root / "params.yaml", root / "runs.yaml")
        return [s.rpartition(":")[2] for s in subprocess.run(
            [sys.executable, "-m", "dvc", "stage", "list", "--all", "--name-only"], cwd=root, check=True,
            capture_output=True, text=True).stdout.split()]
    assert not [s for s in stages(["main"]) if s.startswith("depth_gt_sweeps")]
    listed = stages(["lidar_density"])
    assert sorted(s for s in listed if s.startswith("depth_gt_sweeps")) == [
        f"depth_gt_sweeps@sweeps{k}" for k in (1, 2, 4, 5)]
    assert "student@day2night-dualcross-0-sweeps4" in listed and "teacher@day2night-input_fusion-0-sweeps1" in listed


def test_exp_run_updates_runs_yaml_and_queues_the_experiment_with_it(tmp_path):
    """`python -m dualcross.tables exp-run --queue -S ...` in a repository: DVC queues an
    experiment whose params and runs.yaml agree, and the workspace keeps its own params, runs.yaml
    and generated dvc.yaml files (nothing is trained)."""
    root = tmp_path / "repo"
    root.mkdir()
    _copy_pipelines(root, "params.yaml", "runs.yaml")
    sync(root / "params.yaml", root / "runs.yaml")           # the generated dvc.yaml files, as committed
    env = {**__import__("os").environ, "PYTHONPATH": str(REPO), "DVC_NO_ANALYTICS": "1"}

    def run(*cmd):
        out = subprocess.run(list(cmd), cwd=root, env=env, capture_output=True, text=True)
        assert out.returncode == 0, out.stdout[-2000:] + out.stderr[-2000:]
        return out.stdout + out.stderr
    run("git", "init", "-q")
    run(sys.executable, "-m", "dvc", "init", "-q")
    run("git", "add", "-A")
    run("git", "-c", "user.name=t", "-c", "user.email=t@t", "commit", "-qm", "base")
    generated = {p: p.read_text() for p in generated_files(root)}
    assert generated
    out = run(sys.executable, "-m", "dualcross.tables", "exp-run", "--queue", "-S", "tables=[ablation_modules]",
              "-S", "seeds=[0]")
    assert "runs.yaml: updated; tables ablation_modules: 1 teacher, 6 student and 6 evaluation runs" in out
    assert "Queued experiment" in out
    status = run(sys.executable, "-m", "dvc", "queue", "status")
    assert "Queued" in status
    # the queued experiment carries the new run list; the workspace keeps its own params and list
    assert (root / "runs.yaml").read_text() == (REPO / "runs.yaml").read_text()
    assert {p: p.read_text() for p in generated_files(root)} == generated
    rev = run("git", "for-each-ref", "--format=%(objectname)", "refs/exps").split()[-1]
    queued = yaml.safe_load(run("git", "show", f"{rev}:runs.yaml"))["runs"]
    assert sorted(queued["student"]) == sorted(f"day2night-{m}-0" for m in (
        "lss", "lss_dp", "wide_aug", "vanilla_da", "depth_supv_da", "dualcross"))
    assert yaml.safe_load(run("git", "show", f"{rev}:params.yaml"))["tables"] == ["ablation_modules"]
    files = run("git", "ls-tree", "-r", "--name-only", rev, "pipelines").split()    # its generated files too
    assert sorted(f for f in files if f.endswith("/dvc.yaml") and "detection" not in f) == [
        f"pipelines/{k}/day2night-0/dvc.yaml" for k in ("evaluate", "student", "teacher")]
    queued_file = yaml.safe_load(run("git", "show", f"{rev}:pipelines/student/day2night-0/dvc.yaml"))
    assert sorted(queued_file["stages"]["student"]["foreach"]) == sorted(queued["student"])

    # a shift not in the committed files: its new generated files go into the experiment, not the workspace
    out = run(sys.executable, "-m", "dualcross.tables", "exp-run", "--queue", "-S", "tables=[lyft2nuscenes]",
              "-S", "seeds=[0]")
    rev = run("git", "for-each-ref", "--format=%(objectname)", "refs/exps").split()[-1]
    files = run("git", "ls-tree", "-r", "--name-only", rev, "pipelines").split()
    assert "pipelines/student/lyft2nuscenes-0/dvc.yaml" in files and "pipelines/student/day2night-0/dvc.yaml" not in files
    assert {p: p.read_text() for p in generated_files(root)} == generated
    assert "lyft2nuscenes" not in run("git", "status", "--porcelain")


def test_each_stage_kind_is_in_the_dvc_yaml_that_stage_address_names_and_runs_from_the_root():
    """The matrix stages are in the generated pipelines/<kind>/<shift>-<seed>/dvc.yaml (one lock
    each) and detection's in pipelines/detection/dvc.yaml; every stage there runs from the
    repository root, so that its paths mean what they mean in the root dvc.yaml. Those files are
    what the committed runs.yaml and templates give."""
    raw = yaml.safe_load((REPO / "params.yaml").read_text())
    check(raw, REPO / "runs.yaml")
    for path in generated_files(REPO):
        tree = yaml.safe_load(path.read_text())
        (kind, stage), = tree["stages"].items()
        assert path.parent.parent.name == kind and stage["do"]["wdir"] == "../../..", path
        for key in stage["foreach"]:
            assert stage_address(f"{kind}@{key}") == f"{path.relative_to(REPO).as_posix()}:{kind}@{key}"
    detection = yaml.safe_load((REPO / DETECTION_FILE).read_text())
    assert set(detection["stages"]) == set(DETECTION_KINDS) and detection["vars"] == ["../../runs.yaml"]
    assert all(stage["do"]["wdir"] == "../.." for stage in detection["stages"].values())
    assert not (set(MATRIX_KINDS) | set(DETECTION_KINDS)) & set(yaml.safe_load((REPO / "dvc.yaml").read_text())["stages"])
    assert stage_address("evaluate@day2night-lss-0") == "pipelines/evaluate/day2night-0/dvc.yaml:evaluate@day2night-lss-0"
    assert stage_address("teacher@day2night-lidar_teacher-2-sweeps1") == \
        "pipelines/teacher/day2night-2/dvc.yaml:teacher@day2night-lidar_teacher-2-sweeps1"
    assert stage_address("evaluate@dry2rain-dualcross_d1-1-rain0.25").startswith("pipelines/evaluate/dry2rain-1/")
    assert stage_address("report") == "report" and stage_address("depth_gt_sweeps@sweeps1") == "depth_gt_sweeps@sweeps1"
    assert key_shift_seed("day2night-dualcross_d1-0-night0.25") == ("day2night", "0")
    assert stage_address("evaluate@*-night*") == "evaluate@*-night*"          # no one file: the runner's
    assert repro_command(["evaluate@day2night-lss-<seed>"]) == "python -m dualcross.runner 'evaluate@day2night-lss-<seed>'"
    assert repro_command(["evaluate@day2night-lss-0", "evaluate@day2night-lss-1"]) == (
        "dvc repro pipelines/evaluate/day2night-0/dvc.yaml:evaluate@day2night-lss-0 "
        "pipelines/evaluate/day2night-1/dvc.yaml:evaluate@day2night-lss-1")
    assert repro_command(["evaluate@day2night-*"]) == "python -m dualcross.runner 'evaluate@day2night-*'"




def test_show_counts_any_choice_without_editing_params_and_says_what_a_choice_needs(tmp_path, capsys):
    from dualcross.tables import main
    params = tmp_path / "params.yaml"
    shutil.copy(REPO / "params.yaml", params)
    before = params.read_bytes()
    assert main(["show", "--params", str(params), "--tables", "depth_supervision,main"]) == 0
    out = capsys.readouterr().out
    raw = yaml.safe_load(before)
    both = runs(["depth_supervision", "main"], raw["shifts"], raw["methods"], raw["seeds"], 3)
    assert f"{len(both['teacher'])} teacher, {len(both['student'])} student" in out
    assert "depth_supervision" in out and "also needs" not in out
    # lidar_density needs 4 sweeps a key frame: the default world writes them, so it needs nothing more...
    assert main(["show", "--params", str(params), "--tables", "lidar_density"]) == 0
    assert "also needs" not in capsys.readouterr().out
    # ...and a world with fewer has it counted all the same, with what it needs
    fewer = tmp_path / "fewer.yaml"
    text = before.decode()
    assert text.count("\n  sweeps_per_keyframe: 4 ") == 1
    fewer.write_text(text.replace("\n  sweeps_per_keyframe: 4 ", "\n  sweeps_per_keyframe: 2 "))
    assert main(["show", "--params", str(fewer), "--tables", "lidar_density"]) == 0
    assert "also needs: tables: lidar_density" in capsys.readouterr().out
    assert main(["show", "--params", str(params), "--tables", "bogus"]) == 1
    assert "'bogus' is not a table" in capsys.readouterr().err
    with pytest.raises(SystemExit):
        main(["sync", "--params", str(params), "--tables", "all"])
    assert params.read_bytes() == before
