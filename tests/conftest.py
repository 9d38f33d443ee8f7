"""Shared fixtures. The tiny world is generated once per session (smoke profile, ~15 s)."""
from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import pytest
import yaml

REPO = Path(__file__).resolve().parents[1]
TMP_NEEDED_GB = 2.0     # the suite's peak under its temporary folder, measured: 1.8 GB (the end-to-end pipeline)


def _tmp_room(config) -> tuple[Path, float]:
    """The temporary folder the suite writes under, and its free GB."""
    import shutil
    import tempfile
    base = Path(config.option.basetemp or tempfile.gettempdir())
    while not base.exists():
        base = base.parent
    return base, shutil.disk_usage(base).free / 1e9


def pytest_report_header(config):
    base, free = _tmp_room(config)
    return f"temporary folder {base}: {free:.1f} GB free (the suite needs about {TMP_NEEDED_GB:.0f} GB)"


def pytest_sessionstart(session):
    """Say so when the temporary folder is too small (even with -q), so that a full disk reads as
    that and not as an OSError deep in a fixture."""
    base, free = _tmp_room(session.config)
    if free < TMP_NEEDED_GB:
        session.config.get_terminal_writer().line(
            f"WARNING: the temporary folder {base} has {free:.1f} GB free and the suite needs about "
            f"{TMP_NEEDED_GB:.0f} GB: expect 'No space left on device' (set TMPDIR or --basetemp elsewhere)",
            red=True)


def smoke_params(tmp: Path, **overrides) -> Path:
    """A copy of params.yaml with the smoke profile (and top-level overrides) under tmp."""
    raw = yaml.safe_load((REPO / "params.yaml").read_text())
    raw["profile"] = "smoke"
    raw.update(overrides)
    path = tmp / "params.yaml"
    path.write_text(yaml.safe_dump(raw, sort_keys=False))
    return path


@dataclass
class SmokeWorld:
    params: Path
    world: Path
    splits: Path
    cache: Path


@pytest.fixture(scope="session")
def smoke_world(tmp_path_factory) -> SmokeWorld:
    from stages import depth_gt, split, world
    tmp = tmp_path_factory.mktemp("smoke")
    params = smoke_params(tmp)
    w, s, c = tmp / "world", tmp / "splits", tmp / "cache"
    assert world.main(["--params", str(params), "--out", str(w)]) == 0
    assert split.main(["--params", str(params), "--world", str(w), "--out", str(s)]) == 0
    assert depth_gt.main(["--params", str(params), "--world", str(w), "--splits", str(s), "--out", str(c)]) == 0
    return SmokeWorld(params, w, s, c)


# --------------------------------------------------------------------------------------------
# Training fixtures (model issue): a trained smoke LiDAR teacher, shared by the training tests
# --------------------------------------------------------------------------------------------

@dataclass
class SmokeTeacher:
    shift: str
    run_dir: Path


@pytest.fixture(scope="session")
def smoke_teacher(smoke_world, tmp_path_factory) -> SmokeTeacher:
    """The LiDAR teacher of boston2singapore (the shift with progressive phases), smoke profile,
    trained without MLflow."""
    import os

    from dualcross.config import load
    from dualcross.train.run import execute
    out = tmp_path_factory.mktemp("teacher") / "boston2singapore"
    before = os.environ.get("DUALCROSS_TRACKING")
    os.environ["DUALCROSS_TRACKING"] = "off"
    try:
        execute(load(smoke_world.params), "lidar_teacher", "boston2singapore", smoke_world.splits,
                smoke_world.cache, out, None, stage="teacher", seed=0)
    finally:
        if before is None:
            os.environ.pop("DUALCROSS_TRACKING")
        else:
            os.environ["DUALCROSS_TRACKING"] = before
    return SmokeTeacher("boston2singapore", out)


@dataclass
class TinyDvcRepo:
    path: Path
    env: dict          # this interpreter's bin first on PATH (DVC runs `python ...`), git identity


@pytest.fixture
def tiny_dvc_repo(tmp_path) -> TinyDvcRepo:
    """An empty git + DVC repository for runner tests (write dvc.yaml into it)."""
    import os
    import shutil
    import subprocess
    import sys
    if shutil.which("git") is None:
        pytest.skip("needs git")
    repo = tmp_path / "repo"
    repo.mkdir()
    env = {**os.environ, "PATH": f"{Path(sys.executable).parent}{os.pathsep}{os.environ['PATH']}",
           "DVC_NO_ANALYTICS": "1", "GIT_AUTHOR_NAME": "t", "GIT_AUTHOR_EMAIL": "t@t",
           "GIT_COMMITTER_NAME": "t", "GIT_COMMITTER_EMAIL": "t@t"}
    for cmd in (["git", "init", "-q"], [sys.executable, "-m", "dvc", "init", "-q"]):
        subprocess.run(cmd, cwd=repo, env=env, check=True, capture_output=True)
    return TinyDvcRepo(repo, env)
