"""The dependency audit (tests/depaudit) on a tiny DVC repository: a stage that reads, writes and
imports exactly what it declares passes; one that reads an undeclared file, imports an
undeclared module, writes outside its outputs and declares a file it never reads is named for
each. tests/test_pipeline.py runs the same audit over every stage of the smoke pipeline."""
import subprocess
import sys
import textwrap

from tests.conftest import REPO
from tests.depaudit.check import problems

DVC_YAML = """\
stages:
  exact:
    cmd: python exact.py
    deps: [exact.py, helper.py, data/in.txt]
    outs: [out/exact.txt]
  sloppy:
    cmd: python sloppy.py
    deps: [sloppy.py, data/in.txt, data/unused.txt]
    outs: [out/sloppy.txt]
"""


def test_the_audit_names_every_undeclared_read_write_import_and_unused_dependency(tiny_dvc_repo, tmp_path):
    repo, audit = tiny_dvc_repo.path, tmp_path / "audit"
    audit.mkdir()
    (repo / "data").mkdir()
    for name in ("in.txt", "extra.txt", "unused.txt"):
        (repo / "data" / name).write_text(name)
    (repo / "helper.py").write_text("VALUE = 1\n")
    (repo / "exact.py").write_text(textwrap.dedent("""\
        import os, helper
        os.makedirs("out", exist_ok=True)
        open("out/exact.txt", "w").write(open("data/in.txt").read() + str(helper.VALUE))
        """))
    (repo / "sloppy.py").write_text(textwrap.dedent("""\
        import os, helper
        os.makedirs("out", exist_ok=True)
        text = open("data/in.txt").read() + open("data/extra.txt").read()
        open("out/sloppy.txt", "w").write(text)
        open("stray.txt", "w").write("not declared")
        """))
    (repo / "dvc.yaml").write_text(DVC_YAML)
    env = {**tiny_dvc_repo.env, "PYTHONPATH": str(REPO / "tests" / "depaudit"), "DUALCROSS_DEP_AUDIT": str(audit)}
    out = subprocess.run([sys.executable, "-m", "dvc", "repro"], cwd=repo, env=env, capture_output=True, text=True)
    assert out.returncode == 0, out.stdout + out.stderr
    assert sorted(problems(repo, audit)) == [
        "sloppy: depends on data/unused.txt but never reads it",
        "sloppy: imports helper.py, which is not one of its dependencies",
        "sloppy: reads data/extra.txt, which is not one of its dependencies",
        "sloppy: writes stray.txt, which is not one of its outputs",
    ]


def test_a_validation_only_import_stays_undeclared_only_while_nothing_else_imports_it(tmp_path):
    """config.py may import a registry to check the params without the stage depending on it; once
    another module of the stage imports it (inside a function, too), the stage must depend on it,
    unless that import is an allowed edge."""
    from tests.depaudit.check import validation_only
    (tmp_path / "dualcross").mkdir()
    (tmp_path / "dualcross" / "config.py").write_text("from dualcross import registry\n")
    (tmp_path / "dualcross" / "registry.py").write_text("NAMES = ()\n")
    (tmp_path / "dualcross" / "user.py").write_text("def f():\n    from . import registry\n")
    (tmp_path / "dualcross" / "other.py").write_text("import json\n")
    candidates = ("dualcross/registry.py",)
    config, registry, user, other = (f"dualcross/{n}.py" for n in ("config", "registry", "user", "other"))

    assert validation_only(tmp_path, {config, registry, other}, [config, other], candidates) == {registry}
    assert validation_only(tmp_path, {config, registry, user}, [config, user], candidates) == set()
    assert validation_only(tmp_path, {config, registry, user}, [config, user], candidates,
                           {(user, registry)}) == {registry}
    # without config.py among its dependencies a stage has no validation-only imports
    assert validation_only(tmp_path, {config, registry}, [other], candidates) == set()
