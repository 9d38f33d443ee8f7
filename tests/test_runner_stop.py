"""Stopping the runner: a signal to the runner stops every stage it started (DVC and the stage's
command), says what finished and what it stopped, and leaves no process behind."""
from __future__ import annotations

import os
import signal
import subprocess
import sys
import textwrap
import time
from pathlib import Path

import pytest

from dualcross.runner import STOP_GRACE_S, stop_stages

REPO = Path(__file__).resolve().parents[1]


def alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    try:                                    # a zombie is gone for our purpose
        return Path(f"/proc/{pid}/stat").read_text().split(") ")[-1][0] != "Z"
    except OSError:
        return False


def wait_for(predicate, timeout_s: float) -> bool:
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        if predicate():
            return True
        time.sleep(0.2)
    return False


def test_stop_stages_reaches_the_whole_group_and_kills_what_ignores_sigint(tmp_path):
    # A stage: a parent (DVC's place) running a child (the stage command's place).
    pidfile = tmp_path / "child.pid"
    polite = subprocess.Popen(
        [sys.executable, "-c", textwrap.dedent(f"""
            import subprocess, sys, time
            child = subprocess.Popen([sys.executable, "-c", "import time; time.sleep(120)"])
            open({str(pidfile)!r}, "w").write(str(child.pid))
            child.wait()
        """)], start_new_session=True)
    stubborn = subprocess.Popen(
        [sys.executable, "-c", "import signal, time; signal.signal(signal.SIGINT, signal.SIG_IGN); "
                               "print('ready', flush=True); time.sleep(120)"],
        start_new_session=True, stdout=subprocess.PIPE, text=True)
    assert wait_for(pidfile.is_file, 30) and stubborn.stdout.readline().strip() == "ready"
    child = int(pidfile.read_text())
    t0 = time.monotonic()
    codes = stop_stages([polite, stubborn], grace_s=3.0)
    assert codes[0] != 0 and codes[1] == -signal.SIGKILL
    assert time.monotonic() - t0 < 30
    assert wait_for(lambda: not alive(child), 10), "the stage's command outlived its stage"


def _ignore_sigint():
    signal.signal(signal.SIGINT, signal.SIG_IGN)


# SIGTERM; and SIGINT to a runner started as `... &` from a script, which the shell starts with
# SIGINT ignored (so would its stages be, unless the runner undoes it)
@pytest.mark.parametrize("sig, start", [(signal.SIGTERM, None), (signal.SIGINT, _ignore_sigint)],
                         ids=["sigterm", "sigint-background"])
def test_a_signal_to_the_runner_stops_its_stages_and_says_how_to_go_on(tiny_dvc_repo, sig, start):
    repo, env = tiny_dvc_repo.path, tiny_dvc_repo.env
    slow = "import os, sys, time; open(sys.argv[1] + '.pid', 'w').write(str(os.getpid())); time.sleep(120)"
    (repo / "slow.py").write_text(slow + "\nopen(sys.argv[1], 'w').write('done')\n")
    (repo / "dvc.yaml").write_text(textwrap.dedent("""
        stages:
          quick:
            cmd: python -c "open('quick.txt', 'w').write('q')"
            outs: [quick.txt]
          slow_a:
            cmd: python slow.py a.txt
            deps: [slow.py, quick.txt]
            outs: [a.txt]
          slow_b:
            cmd: python slow.py b.txt
            deps: [slow.py, quick.txt]
            outs: [b.txt]
    """))
    for cmd in (["git", "add", "-A"], ["git", "commit", "-qm", "init"]):
        subprocess.run(cmd, cwd=repo, env=env, check=True, capture_output=True)
    runner = subprocess.Popen([sys.executable, "-m", "dualcross.runner", "-j", "2", "--root", str(repo)],
                              cwd=REPO, env=env, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                              preexec_fn=start)
    pids = [repo / "a.txt.pid", repo / "b.txt.pid"]
    try:
        assert wait_for(lambda: all(p.is_file() for p in pids), 180), "the slow stages did not start"
    finally:
        time.sleep(0.5)
        runner.send_signal(sig)
        t0 = time.monotonic()
        out, err = runner.communicate(timeout=120)
    assert runner.returncode == 130, out + err
    assert time.monotonic() - t0 < STOP_GRACE_S / 2, "the stages were killed after the grace time, not stopped"
    assert "runner: quick done" in out
    assert "interrupted; stopping 2 running stage(s): slow_a, slow_b" in err
    assert "1 stage(s) finished, 2 stopped, 0 not started. Run the same command again" in err
    stage_pids = [int(p.read_text()) for p in pids]
    assert wait_for(lambda: not any(alive(pid) for pid in stage_pids), 10), "a stage outlived the runner"
    assert not (repo / "a.txt").exists() and not (repo / "b.txt").exists()
    lock = (repo / "dvc.lock").read_text()
    assert "quick:" in lock and "slow_a" not in lock and "slow_b" not in lock
