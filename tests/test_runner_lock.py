"""The runner drops dvc.lock entries of stages that left the pipeline (DVC keeps them, and every
entry slows each later stage's lock update), moves the entry of a stage that moved to another
dvc.yaml into that file's lock (so that it does not run again), and nothing is lost when a
dropped stage comes back."""
from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import yaml

REPO = Path(__file__).resolve().parents[1]
STAGE = """
  {name}:
    cmd: python -c "open('{name}.txt', 'w').write(open('src.txt').read() + '{name}')"
    deps: [src.txt]
    outs: [{name}.txt]
"""


def runner(repo: Path, env: dict, *args: str) -> str:
    done = subprocess.run([sys.executable, "-m", "dualcross.runner", "-j", "1", "--root", str(repo), *args],
                          cwd=REPO, env=env, capture_output=True, text=True, timeout=300)
    assert done.returncode == 0, done.stdout + done.stderr
    return done.stdout


def lock_stages(repo: Path) -> dict:
    return yaml.safe_load((repo / "dvc.lock").read_text())["stages"]


def test_entries_of_stages_that_left_the_pipeline_are_dropped_and_come_back_from_the_run_cache(tiny_dvc_repo):
    repo, env = tiny_dvc_repo.path, tiny_dvc_repo.env
    both = "stages:" + STAGE.format(name="a") + STAGE.format(name="b")
    (repo / "dvc.yaml").write_text(both)
    (repo / "src.txt").write_text("src:")        # a stage without deps never uses DVC's run cache
    runner(repo, env)
    assert set(lock_stages(repo)) == {"a", "b"}
    entry_a = lock_stages(repo)["a"]

    # b leaves the pipeline (a table no longer chosen): DVC alone keeps its entry for good
    (repo / "dvc.yaml").write_text("stages:" + STAGE.format(name="a"))
    subprocess.run([sys.executable, "-m", "dvc", "repro", "-q"], cwd=repo, env=env, check=True, capture_output=True)
    assert set(lock_stages(repo)) == {"a", "b"}
    out = runner(repo, env, "--dry")
    assert "would drop the entries of 1 stage(s) no longer in the pipeline: b" in out
    assert set(lock_stages(repo)) == {"a", "b"}                      # --dry changes nothing
    out = runner(repo, env)
    assert "dropped the entries of 1 stage(s) no longer in the pipeline: b" in out
    assert lock_stages(repo) == {"a": entry_a}
    assert "would drop" not in runner(repo, env, "--dry") and "dropped" not in runner(repo, env)

    # b comes back: DVC's run cache restores it instead of running it again (an evaluation; a
    # training's persist outputs are outside the run cache and it starts from its checkpoint)
    (repo / "b.txt").unlink()
    (repo / "dvc.yaml").write_text(both)
    done = subprocess.run([sys.executable, "-m", "dvc", "repro", "b"], cwd=repo, env=env, capture_output=True,
                          text=True, check=True)
    assert "is cached - skipping run" in done.stdout + done.stderr
    assert (repo / "b.txt").read_text() == "src:b" and set(lock_stages(repo)) == {"a", "b"}


def test_stages_of_a_second_dvc_yaml_run_by_name_lock_in_their_own_file_and_a_moved_stage_keeps_its_entry(
        tiny_dvc_repo):
    """The layout of this repository: a stage kind in ``pipelines/<kind>/...dvc.yaml`` (wdir: the
    root) with a lock of its own. The runner addresses it with its file and names it without.
    When a stage moves from one dvc.yaml to another (the root's into pipelines/kind, then into the
    file of its shift and seed, as a new layout does) its lock entry moves with it, unchanged: DVC
    finds it up to date and it does not run again; a lock file left empty is removed."""
    repo, env = tiny_dvc_repo.path, tiny_dvc_repo.env
    (repo / "src.txt").write_text("src:")
    b_in_root = "stages:" + STAGE.format(name="a") + STAGE.format(name="b")
    (repo / "dvc.yaml").write_text(b_in_root)
    runner(repo, env)
    assert set(lock_stages(repo)) == {"a", "b"}
    entry_b = lock_stages(repo)["b"]

    (repo / "dvc.yaml").write_text("stages:" + STAGE.format(name="a"))
    (repo / "pipelines" / "kind").mkdir(parents=True)
    moved = STAGE.format(name="b").replace("    cmd:", "    wdir: ../..\n    cmd:")
    (repo / "pipelines" / "kind" / "dvc.yaml").write_text("stages:" + moved)
    out = runner(repo, env, "--dry")
    assert "would move the entries of 1 stage(s) now in another dvc.yaml to its lock file: b" in out
    assert not (repo / "pipelines" / "kind" / "dvc.lock").exists()   # --dry changes nothing
    out = runner(repo, env)
    assert "moved the entries of 1 stage(s) now in another dvc.yaml to its lock file: b" in out
    assert "runner: b done" not in out and "up to date" in out, out
    assert set(lock_stages(repo)) == {"a"}
    sub = yaml.safe_load((repo / "pipelines" / "kind" / "dvc.lock").read_text())["stages"]
    assert sub == {"b": entry_b} and (repo / "b.txt").read_text() == "src:b"
    status = subprocess.run([sys.executable, "-m", "dvc", "status"], cwd=repo, env=env, capture_output=True,
                            text=True, check=True).stdout
    assert "up to date" in status, status

    # one level further down (pipelines/<kind>/<shift>-<seed>/dvc.yaml): the entry moves again and
    # the old lock, now empty, goes
    (repo / "pipelines" / "kind" / "dvc.yaml").unlink()
    (repo / "pipelines" / "kind" / "x-0").mkdir()
    (repo / "pipelines" / "kind" / "x-0" / "dvc.yaml").write_text(
        "stages:" + moved.replace("wdir: ../..", "wdir: ../../.."))
    out = runner(repo, env)
    assert "moved the entries of 1 stage(s)" in out and "runner: b done" not in out, out
    assert not (repo / "pipelines" / "kind" / "dvc.lock").exists()
    assert yaml.safe_load((repo / "pipelines" / "kind" / "x-0" / "dvc.lock").read_text())["stages"] == {"b": entry_b}
    (repo / "pipelines" / "kind" / "dvc.yaml").write_text("stages:" + moved)    # back to one level, for below
    (repo / "pipelines" / "kind" / "x-0" / "dvc.yaml").unlink()
    runner(repo, env)

    # a root stage below b: it starts when b, in the other lock, comes out changed
    below = STAGE.format(name="c").replace("deps: [src.txt]", "deps: [src.txt, b.txt]")
    (repo / "dvc.yaml").write_text("stages:" + STAGE.format(name="a") + below)
    runner(repo, env)

    # a change upstream re-runs all three, each named without its file, each in its own lock
    (repo / "src.txt").write_text("new:")
    out = runner(repo, env, "--dry")
    assert "pipelines/kind/dvc.yaml:b" in out.splitlines() and "c" in out.splitlines()
    out = runner(repo, env, "pipelines/kind/dvc.yaml")           # a dvc.yaml alone: its stages
    assert "runner: b done" in out and "runner: c done" not in out, out
    (repo / "src.txt").write_text("newer:")
    out = runner(repo, env)
    assert "runner: a done" in out and "runner: b done" in out and "runner: c done" in out, out
    assert (repo / "b.txt").read_text() == "newer:b"
    status = subprocess.run([sys.executable, "-m", "dvc", "status"], cwd=repo, env=env, capture_output=True,
                            text=True, check=True).stdout
    assert "up to date" in status, status


def test_the_runner_given_a_stage_runs_it_and_what_it_needs_and_nothing_else(tiny_dvc_repo):
    repo, env = tiny_dvc_repo.path, tiny_dvc_repo.env
    (repo / "src.txt").write_text("src:")
    chained = STAGE.format(name="c").replace("deps: [src.txt]", "deps: [src.txt, a.txt]")
    (repo / "dvc.yaml").write_text("stages:" + STAGE.format(name="a") + STAGE.format(name="b") + chained)
    out = runner(repo, env, "c")
    assert "runner: a done" in out and "runner: c done" in out and "runner: b done" not in out, out
    assert not (repo / "b.txt").exists() and set(lock_stages(repo)) == {"a", "c"}
    assert "up to date for c" in runner(repo, env, "c")
    done = subprocess.run([sys.executable, "-m", "dualcross.runner", "--root", str(repo), "d*"], cwd=REPO,
                          env=env, capture_output=True, text=True, timeout=300)
    assert done.returncode == 1 and "no stage of the pipeline matches 'd*'" in done.stderr


def test_prune_lock_takes_the_newest_copy_of_a_moved_entry_and_keeps_the_root_lock(tmp_path):
    """Two old files hold an entry of a stage that now lives in a third: the deepest (the newest
    layout) is moved, both old copies go, the emptied old file is removed but the root's lock
    stays; --dry changes nothing and names the same stages."""
    from dualcross.runner import prune_lock

    def entry(md5):
        return {"cmd": "x", "outs": [{"path": "b.txt", "hash": "md5", "md5": md5, "size": 1}]}

    def write(rel, stages):
        (tmp_path / rel).parent.mkdir(parents=True, exist_ok=True)
        (tmp_path / rel).write_text(yaml.safe_dump({"schema": "2.0", "stages": stages}))
    write("dvc.lock", {"b": entry("old")})
    write("pipelines/kind/dvc.lock", {"b": entry("newer"), "gone": entry("g")})
    layout = {"dvc.lock": {"a"}, "pipelines/kind/x-0/dvc.lock": {"b"}}
    before = {p: p.read_text() for p in tmp_path.rglob("dvc.lock")}
    assert prune_lock(tmp_path, layout, dry=True) == (["b"], ["gone"])
    assert {p: p.read_text() for p in tmp_path.rglob("dvc.lock")} == before
    assert prune_lock(tmp_path, layout) == (["b"], ["gone"])
    moved = yaml.safe_load((tmp_path / "pipelines/kind/x-0/dvc.lock").read_text())
    assert moved["stages"] == {"b": entry("newer")} and moved["schema"] == "2.0"
    assert not (tmp_path / "pipelines/kind/dvc.lock").exists()
    assert yaml.safe_load((tmp_path / "dvc.lock").read_text())["stages"] == {}
    assert prune_lock(tmp_path, layout) == ([], [])                # nothing left to do
