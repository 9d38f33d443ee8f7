"""``python -m dualcross.reprocheck``: a fresh clone of HEAD re-runs stages and every output hash
is compared with the commit's lock files; a stage whose bytes depend on chance fails the check."""
from __future__ import annotations

import subprocess
import sys
from pathlib import Path

from dualcross.reprocheck import compare

PIPELINE = """stages:
  same:
    cmd: python -c "import json; open('same.txt', 'w').write(open('src.txt').read() * 2); json.dump(dict(x=1), open('m.json', 'w'))"
    deps: [src.txt]
    outs: [same.txt]
    metrics: [{m.json: {cache: false}}]
  chance:
    cmd: python -c "import os; open('chance.txt', 'w').write(open('same.txt').read() + os.urandom(8).hex())"
    deps: [same.txt]
    outs: [chance.txt]
"""


def check(repo: Path, env: dict, clone: Path, *targets: str) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "dualcross.reprocheck", "-j", "1", "--dir", str(clone), *targets],
                          cwd=repo, env=env, capture_output=True, text=True, timeout=300)


def test_compare_names_each_output_that_differs_and_missing_entries():
    committed = {"a": (("x.txt", "1"), ("y.txt", "2")), "b": (("z.txt", "3"),)}
    assert compare(committed, committed, ["a", "b"]) == []
    lines = compare(committed, {"a": (("x.txt", "1"), ("y.txt", "9"))}, ["a", "b", "c"])
    assert lines == ["a: y.txt: committed 2, fresh 9", "b: the fresh run wrote no lock entry",
                     "c: not in the commit's lock files (the results were committed without it)"]
    assert compare(committed, {"a": (("x.txt", "5"), ("y.txt", "2"))}, ["a", "b"], names=("run a", "run b")) == \
        ["a: x.txt: run a 1, run b 5", "b: run b wrote no lock entry"]
    assert compare({}, {}, ["c"], names=("run a", "run b")) == ["c: run a and run b wrote no lock entry"]


def test_a_deterministic_chain_reproduces_and_a_chance_output_is_named(tiny_dvc_repo, tmp_path):
    repo, env = tiny_dvc_repo.path, tiny_dvc_repo.env
    (repo / "dvc.yaml").write_text(PIPELINE)
    (repo / "src.txt").write_text("src:")
    subprocess.run([sys.executable, "-m", "dvc", "repro", "-q"], cwd=repo, env=env, check=True, capture_output=True)
    subprocess.run(["git", "add", "-A"], cwd=repo, env=env, check=True)
    subprocess.run(["git", "commit", "-q", "-m", "results"], cwd=repo, env=env, check=True)

    done = check(repo, env, tmp_path / "clone-same", "same")
    assert done.returncode == 0, done.stdout + done.stderr
    assert "reproduced: 1 stage(s), 2 output hash(es) equal" in done.stdout
    assert "deleted their 1 git-tracked output file(s)" in done.stdout      # m.json: it must be rewritten
    assert not (tmp_path / "clone-same").exists()                           # removed after a pass

    done = check(repo, env, tmp_path / "clone-chance", "chance")
    assert done.returncode == 1, done.stdout + done.stderr
    assert "NOT reproduced: 1 difference(s) in 2 stage(s)" in done.stdout
    assert "  chance: chance.txt: committed " in done.stdout and "same:" not in done.stdout.split("NOT")[1]
    assert (tmp_path / "clone-chance" / "dvc.yaml").is_file()               # kept for a look

    done = check(repo, env, tmp_path / "clone-chance", "chance")
    assert done.returncode == 2 and "exists" in done.stderr                 # never a stale clone


def test_a_git_tracked_output_that_changes_is_named(tiny_dvc_repo, tmp_path):
    """A metric file committed by hand after the run (not what the stage writes) fails the check."""
    repo, env = tiny_dvc_repo.path, tiny_dvc_repo.env
    (repo / "dvc.yaml").write_text(PIPELINE)
    (repo / "src.txt").write_text("src:")
    subprocess.run([sys.executable, "-m", "dvc", "repro", "-q", "same"], cwd=repo, env=env, check=True,
                   capture_output=True)
    (repo / "m.json").write_text('{"x": 2}')
    subprocess.run(["git", "add", "-A"], cwd=repo, env=env, check=True)
    subprocess.run(["git", "commit", "-q", "-m", "edited metric"], cwd=repo, env=env, check=True)
    done = check(repo, env, tmp_path / "clone", "same")
    assert done.returncode == 1, done.stdout + done.stderr
    assert "m.json: differs from the commit" in done.stdout


def test_forget_drops_only_the_chosen_entries_and_of_stages_reads_each_stage_from_its_own_lock(tmp_path):
    """A stage that did not run in the clone keeps no committed entry to pass by, and a stale
    entry of the same name left in another lock file is not read."""
    import yaml

    from dualcross.reprocheck import forget, of_stages
    (tmp_path / "pipelines" / "k").mkdir(parents=True)
    lock = {"schema": "2.0", "stages": {"a": {"cmd": "x", "outs": [{"path": "a.txt", "md5": "1"}]},
                                        "b": {"cmd": "y", "outs": [{"path": "b.txt", "md5": "2"}]}}}
    (tmp_path / "pipelines" / "k" / "dvc.lock").write_text(yaml.safe_dump(lock))
    forget(tmp_path, {"a": "pipelines/k/dvc.lock", "b": "pipelines/k/dvc.lock"}, ["a"])
    assert set(yaml.safe_load((tmp_path / "pipelines" / "k" / "dvc.lock").read_text())["stages"]) == {"b"}

    entries = {"dvc.lock": {"a": (("a.txt", "old"),)}, "pipelines/k/dvc.lock": {"a": (("a.txt", "1"),)}}
    assert of_stages(entries, {"a": "pipelines/k/dvc.lock"}, ["a"]) == {"a": (("a.txt", "1"),)}
    assert of_stages({"dvc.lock": entries["dvc.lock"]}, {"a": "pipelines/k/dvc.lock"}, ["a"]) == {}


def test_results_made_in_another_precision_stop_the_check_before_it_runs(tiny_dvc_repo, tmp_path):
    """Metrics committed from another precision than this machine's cannot come out the same: the
    check says so at once (naming the file) instead of after hours of training; --anyway goes on to run it."""
    import json
    import shutil
    from tests.conftest import REPO
    repo, env = tiny_dvc_repo.path, tiny_dvc_repo.env
    shutil.copy(REPO / "params.yaml", repo / "params.yaml")
    (repo / "dvc.yaml").write_text("""stages:
  evaluate:
    cmd: python -c "import json, os; os.makedirs('metrics/eval', exist_ok=True); json.dump(dict(precision='fp16'), open('metrics/eval/a.json', 'w'))"
    metrics: [{metrics/eval/a.json: {cache: false}}]
""")
    subprocess.run([sys.executable, "-m", "dvc", "repro", "-q"], cwd=repo, env=env, check=True, capture_output=True)
    assert json.loads((repo / "metrics/eval/a.json").read_text()) == {"precision": "fp16"}   # no machine runs fp16
    subprocess.run(["git", "add", "-A"], cwd=repo, env=env, check=True)
    subprocess.run(["git", "commit", "-q", "-m", "results"], cwd=repo, env=env, check=True)

    done = check(repo, env, tmp_path / "clone", "evaluate")
    assert done.returncode == 2, done.stdout + done.stderr
    assert "metrics/eval/a.json: made in fp16, this machine runs " in done.stderr and "--anyway" in done.stderr
    assert "numpy " in done.stderr                                          # the CPU's vector level is named
    assert not (tmp_path / "clone").exists()                                # nothing left to clean up

    done = subprocess.run([sys.executable, "-m", "dualcross.reprocheck", "-j", "1", "--anyway", "--dir",
                           str(tmp_path / "clone"), "evaluate"], cwd=repo, env=env, capture_output=True, text=True,
                          timeout=300)
    assert "1 stage(s) to reproduce" in done.stdout and "made in fp16" not in done.stderr   # it goes on to run


def test_twice_compares_two_fresh_runs_with_each_other(tiny_dvc_repo, tmp_path):
    """--twice needs no committed results of this machine kind: two clones run at once and must agree
    to the bit; a stage whose bytes depend on chance is named, and the clones are kept for a look."""
    repo, env = tiny_dvc_repo.path, tiny_dvc_repo.env
    (repo / "dvc.yaml").write_text(PIPELINE)
    (repo / "src.txt").write_text("src:")
    subprocess.run([sys.executable, "-m", "dvc", "repro", "-q", "same"], cwd=repo, env=env, check=True,
                   capture_output=True)
    subprocess.run(["git", "add", "-A"], cwd=repo, env=env, check=True)
    subprocess.run(["git", "commit", "-q", "-m", "results"], cwd=repo, env=env, check=True)

    def twice(name: str, *targets: str) -> subprocess.CompletedProcess:
        return subprocess.run([sys.executable, "-m", "dualcross.reprocheck", "-j", "2", "--twice", "--dir",
                               str(tmp_path / name), *targets], cwd=repo, env=env, capture_output=True, text=True,
                              timeout=300)

    done = twice("same", "same")
    assert done.returncode == 0, done.stdout + done.stderr
    assert "the two runs agree: 1 stage(s), 2 output hash(es)" in done.stdout
    assert "1 of the 1 stage(s) also match commit" in done.stdout
    assert not (tmp_path / "same-a").exists() and not (tmp_path / "same-b").exists()

    done = twice("chance", "chance")          # `chance` was never committed: nothing to compare it with but itself
    assert done.returncode == 1, done.stdout + done.stderr
    assert "NOT deterministic: 1 difference(s) between the two runs of 2 stage(s)" in done.stdout
    assert "  chance: chance.txt: run a " in done.stdout
    assert (tmp_path / "chance-a" / "dvc.yaml").is_file() and (tmp_path / "chance-b" / "reprocheck-run.log").is_file()


def test_differing_files_counts_a_file_missing_from_both_trees(tmp_path):
    from dualcross.reprocheck import differing_files
    for side, text in (("a", "1"), ("b", "1")):
        (tmp_path / side).mkdir()
        (tmp_path / side / "same.txt").write_text(text)
    (tmp_path / "a" / "other.txt").write_text("x")
    (tmp_path / "b" / "other.txt").write_text("y")
    (tmp_path / "a" / "only-a.txt").write_text("x")
    assert differing_files(tmp_path / "a", tmp_path / "b", ["same.txt", "other.txt", "only-a.txt", "gone.txt"]) == \
        ["gone.txt", "only-a.txt", "other.txt"]
