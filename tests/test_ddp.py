"""Several processes on the CPU (gloo): the SyncBatchNorm against plain BatchNorm on the whole
batch, forward and backward; DDP with one rank bit-identical to the plain step; the stages under
torchrun with two processes against one process with the same global batch (training curve,
resume, sharded evaluation); the launcher's commands; GPU claims."""
from __future__ import annotations

import csv
import json
import os
import socket
import subprocess
import sys
from pathlib import Path

import pytest
import torch
import yaml

from dualcross import distributed
from tests.conftest import REPO

SHIFT = "boston2singapore"          # the shift with progressive phases: both target streams


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


# ------------------------------------------------------------------------------------------
# SyncBatchNorm on gloo, against BatchNorm2d on the concatenated batch
# ------------------------------------------------------------------------------------------

def _sync_bn_worker(rank: int, world: int, port: int, out: str) -> None:
    import torch.distributed as td
    os.environ.update(MASTER_ADDR="127.0.0.1", MASTER_PORT=str(port))
    td.init_process_group("gloo", rank=rank, world_size=world)
    torch.manual_seed(0)
    x = torch.randn(4, 3, 5, 6) * 3 + 1
    weights = torch.randn(4, 3, 5, 6)
    bn = torch.nn.BatchNorm2d(3)
    with torch.no_grad():
        bn.weight.copy_(torch.tensor([1.5, 0.5, 2.0]))
        bn.bias.copy_(torch.tensor([0.1, -0.2, 0.3]))
    sync = distributed.convert_sync_batchnorm(torch.nn.Sequential(bn), cuda=False)
    block = x[rank * 2:(rank + 1) * 2].clone().requires_grad_(True)
    y = sync(block)
    (y * weights[rank * 2:(rank + 1) * 2]).sum().backward()
    td.all_reduce(bn.weight.grad)
    td.all_reduce(bn.bias.grad)
    torch.save({"y": y.detach(), "dx": block.grad, "dw": bn.weight.grad, "db": bn.bias.grad,
                "mean": bn.running_mean, "var": bn.running_var, "type": type(sync[0]).__name__},
               Path(out) / f"rank{rank}.pt")
    td.barrier()            # neither rank tears gloo down while the other still uses it (a SIGABRT at exit)
    td.destroy_process_group()


def test_cpu_sync_batchnorm_equals_batchnorm_on_the_whole_batch_forward_and_backward(tmp_path):
    torch.multiprocessing.spawn(_sync_bn_worker, args=(2, free_port(), str(tmp_path)), nprocs=2)
    torch.manual_seed(0)
    x = (torch.randn(4, 3, 5, 6) * 3 + 1).requires_grad_(True)
    weights = torch.randn(4, 3, 5, 6)
    bn = torch.nn.BatchNorm2d(3)
    with torch.no_grad():
        bn.weight.copy_(torch.tensor([1.5, 0.5, 2.0]))
        bn.bias.copy_(torch.tensor([0.1, -0.2, 0.3]))
    y = bn(x)
    (y * weights).sum().backward()
    ranks = [torch.load(tmp_path / f"rank{r}.pt") for r in range(2)]
    assert ranks[0]["type"] == "CpuSyncBatchNorm"
    close = dict(rtol=1e-5, atol=1e-5)
    torch.testing.assert_close(torch.cat([r["y"] for r in ranks]), y.detach(), **close)
    torch.testing.assert_close(torch.cat([r["dx"] for r in ranks]), x.grad, **close)
    for r in ranks:                                    # the parameter gradients summed over ranks
        torch.testing.assert_close(r["dw"], bn.weight.grad, **close)
        torch.testing.assert_close(r["db"], bn.bias.grad, **close)
        torch.testing.assert_close(r["mean"], bn.running_mean, **close)
        torch.testing.assert_close(r["var"], bn.running_var, **close)


# ------------------------------------------------------------------------------------------
# DDP with one rank: the same bits as the plain step
# ------------------------------------------------------------------------------------------

def test_ddp_with_one_rank_is_bit_identical_to_the_plain_step(smoke_world, smoke_teacher, tmp_path, monkeypatch):
    import torch.distributed as td

    from dualcross.config import load
    from dualcross.train.data import stream
    from dualcross.train.loop import StepModule, train_step
    from dualcross.train.objective import freeze_teacher
    from dualcross.train.run import prepare
    params = load(smoke_world.params)

    def run(wrap: bool) -> dict:
        setup, _ = prepare(params, "dualcross", SHIFT, smoke_world.splits, smoke_world.cache, tmp_path / "run",
                           smoke_teacher.run_dir, seed=0)
        freeze_teacher(setup.teacher)
        module = StepModule(setup.model, setup.teacher, setup.weights, setup.train.pos_weight)
        if wrap:
            module = torch.nn.parallel.DistributedDataParallel(module)
        optimizer = torch.optim.Adam(setup.model.parameters(), lr=params.train.lr)
        source = stream(setup.source, setup.batch_size, 0, 0, 0)
        target = stream(setup.phases[0].target, setup.batch_size, 0, 0, 0)
        setup.model.train()
        history = [train_step(setup, optimizer, next(source), next(target), step, module) for step in range(3)]
        return {"history": history, "state": {k: v.clone() for k, v in setup.model.state_dict().items()}}

    plain = run(False)
    monkeypatch.setenv("MASTER_ADDR", "127.0.0.1")
    monkeypatch.setenv("MASTER_PORT", str(free_port()))
    td.init_process_group("gloo", rank=0, world_size=1)
    try:
        wrapped = run(True)
    finally:
        td.destroy_process_group()
    assert plain["history"] == wrapped["history"]
    assert all(torch.equal(plain["state"][k], wrapped["state"][k]) for k in plain["state"])


# ------------------------------------------------------------------------------------------
# The stages under torchrun: two processes against one, the same global batch
# ------------------------------------------------------------------------------------------

def ddp_params(tmp_path: Path, source: Path, devices: int, eval_devices: int = 1) -> Path:
    raw = yaml.safe_load(source.read_text())
    # fp32: the comparisons below are about the order of sums across processes. In bf16 a
    # convolution over a batch of 1 (a rank's share) and of 2 rounds differently (3e-4 relative
    # in L_GT at step 1 on an AVX512-BF16 CPU), which is the kernel's, not DDP's, difference.
    raw["profiles"]["smoke"]["train"].update(devices=devices, sync_batchnorm=True, checkpoint_every=100,
                                             precision="fp32")
    raw["profiles"]["smoke"]["eval"]["devices"] = eval_devices
    path = tmp_path / f"params-{devices}-{eval_devices}.yaml"
    path.write_text(yaml.safe_dump(raw, sort_keys=False))
    return path


def launch(section: str, params: Path, module: str, *args: str) -> subprocess.CompletedProcess:
    env = {**os.environ, "DUALCROSS_TRACKING": "off", "OMP_NUM_THREADS": "1", "PYTHONPATH": str(REPO)}
    cmd = [sys.executable, "-m", "stages.launch", "--params", str(params), "--section", section, "--",
           module, "--params", str(params), *args]
    proc = subprocess.run(cmd, cwd=REPO, env=env, capture_output=True, text=True, timeout=900)
    assert proc.returncode == 0, proc.stdout[-3000:] + proc.stderr[-3000:]
    return proc


def student_args(world, teacher: Path, out: Path, *extra: str) -> list[str]:
    return ["--splits", str(world.splits), "--cache", str(world.cache), "--shift", SHIFT, "--seed", "0",
            "--method", "dualcross", "--teacher", str(teacher), "--out", str(out), *extra]


def curve(run_dir: Path) -> list[dict[str, float]]:
    with open(run_dir / "losses.csv") as f:
        return [{k: float(v) for k, v in row.items() if v != ""} for row in csv.DictReader(f)]


@pytest.fixture(scope="module")
def ddp_runs(smoke_world, smoke_teacher, tmp_path_factory):
    """dualcross on boston2singapore (teacher, L_dp, D1, D2, two target phases), smoke profile
    with batch 2: one process; two processes; two processes killed after step 2 and resumed."""
    tmp = tmp_path_factory.mktemp("ddp")
    one, two = ddp_params(tmp, smoke_world.params, 1), ddp_params(tmp, smoke_world.params, 2)
    runs = {"one": tmp / "one", "two": tmp / "two", "resumed": tmp / "resumed"}
    launch("train", one, "stages.student", *student_args(smoke_world, smoke_teacher.run_dir, runs["one"]))
    launch("train", two, "stages.student", *student_args(smoke_world, smoke_teacher.run_dir, runs["two"]))
    launch("train", two, "stages.student", *student_args(smoke_world, smoke_teacher.run_dir, runs["resumed"],
                                                         "--stop-after", "2"))
    assert not (runs["resumed"] / "run.json").exists()
    launch("train", two, "stages.student", *student_args(smoke_world, smoke_teacher.run_dir, runs["resumed"]))
    return {**runs, "params_one": one, "params_two": two, "tmp": tmp}


def test_two_processes_follow_the_one_process_curve_with_the_same_global_batch(ddp_runs):
    one, two = curve(ddp_runs["one"]), curve(ddp_runs["two"])
    assert [r["step"] for r in one] == [r["step"] for r in two] == [1, 2, 3, 4]
    for key in ("L_GT", "L_T", "L_dp", "L_D1", "L_D2", "loss"):
        # step 1: the same weights and samples, the loss only summed in another order; L_dp is a
        # mean over each rank's LiDAR-covered cells, whose number differs by rank, so DDP's
        # mean of the ranks' means weighs cells slightly differently (dualcross.distributed)
        assert two[0][key] == pytest.approx(one[0][key], rel=1e-3 if key in ("L_dp", "loss") else 1e-5), key
        for a, b in zip(one, two):
            assert b[key] == pytest.approx(a[key], rel=2e-2, abs=1e-4), (key, a["step"])
    info = json.loads((ddp_runs["two"] / "run.json").read_text())
    assert info["processes"] == 2 and json.loads((ddp_runs["one"] / "run.json").read_text())["processes"] == 1


def test_a_resumed_ddp_run_equals_an_uninterrupted_one(ddp_runs):
    a = torch.load(ddp_runs["two"] / "checkpoint.pt", weights_only=False)
    b = torch.load(ddp_runs["resumed"] / "checkpoint.pt", weights_only=False)
    assert a["step"] == b["step"] == 4
    assert all(torch.equal(a["model"][k], b["model"][k]) for k in a["model"])
    assert (ddp_runs["two"] / "losses.csv").read_text() == (ddp_runs["resumed"] / "losses.csv").read_text()


def test_sharded_evaluation_gives_the_one_process_iou(ddp_runs, smoke_world):
    tmp = ddp_runs["tmp"]
    sharded = ddp_params(tmp, smoke_world.params, 1, eval_devices=2)
    for name, params in (("plain", ddp_runs["params_one"]), ("sharded", sharded)):
        launch("eval", params, "stages.evaluate", "--splits", str(smoke_world.splits), "--cache",
               str(smoke_world.cache), "--model", str(ddp_runs["two"]), "--out", str(tmp / f"eval-{name}"),
               "--metrics", str(tmp / f"{name}.json"))
    plain, sharded = (json.loads((tmp / f"{n}.json").read_text()) for n in ("plain", "sharded"))
    for split in ("target_val", "source_val"):
        assert sharded[split]["samples"] == plain[split]["samples"] > 1
        for key in ("iou", "iou_near", "iou_mid", "iou_far"):
            assert sharded[split][key] == plain[split][key], (split, key)   # sums of counts: exact
        assert sharded[split]["depth_cee"] == pytest.approx(plain[split]["depth_cee"], rel=1e-9)


class _Batch:
    """The part of dualcross.data.batch.Batch that evaluate_split reads."""

    def __init__(self, tokens: list[str], classes: int = 2, cells: int = 4) -> None:
        self.tokens, self.size = tokens, len(tokens)
        self.bev = torch.zeros(len(tokens), classes, cells, cells)
        self.bev_valid = torch.ones(len(tokens), classes, dtype=torch.bool)

    def to(self, device, non_blocking=False):
        return self


class _Net(torch.nn.Module):
    """Constant logits; NaN on the batch whose first token is ``nan_on``."""

    def __init__(self, nan_on: str | None) -> None:
        super().__init__()
        self.scale = torch.nn.Parameter(torch.ones(()))
        self.nan_on = nan_on

    def forward(self, batch):
        from types import SimpleNamespace
        logits = torch.full_like(batch.bev, -1.0) * self.scale
        if batch.tokens[0] == self.nan_on:
            logits[0, 0, 0, 0] = float("nan")
        return SimpleNamespace(logits=logits, depth_logits=None)


def _nan_eval_worker(rank: int, world: int, port: int, out: str) -> None:
    import datetime

    import torch.distributed as td

    from dualcross.config import GridConfig
    from dualcross.evaluate import evaluate_split
    os.environ.update(MASTER_ADDR="127.0.0.1", MASTER_PORT=str(port))
    # a short timeout: a rank left waiting in an all-reduce fails the test instead of hanging it
    # (before the fix rank 0 failed with gloo's "Connection reset by peer" once rank 1 had left)
    td.init_process_group("gloo", rank=rank, world_size=world, timeout=datetime.timedelta(seconds=20))
    dist = distributed.Dist(rank=rank, local_rank=rank, world_size=world)
    grid = GridConfig(xbound=(-2.0, 2.0, 1.0), ybound=(-2.0, 2.0, 1.0), zbound=(-1.0, 1.0, 2.0),
                      dbound=(1.0, 5.0, 1.0), stride=4)
    # rank 1 meets a NaN on its first batch; rank 0 has three clean batches to go through
    loader = [_Batch([f"r{rank}-b{i}"]) for i in range(3)]
    try:
        evaluate_split(_Net(nan_on="r1-b0"), loader, ["a", "b"], grid, (1.0, 2.0), dist=dist)
        outcome = "no error"
    except FloatingPointError as err:
        outcome = f"FloatingPointError: {err}"
    except Exception as err:                     # a gloo timeout, if the ranks did not stop together
        outcome = f"{type(err).__name__}: {err}"
    Path(out, f"rank{rank}.txt").write_text(outcome)
    td.destroy_process_group()


def test_a_non_finite_logit_on_one_rank_stops_every_rank_of_a_sharded_evaluation(tmp_path):
    torch.multiprocessing.spawn(_nan_eval_worker, args=(2, free_port(), str(tmp_path)), nprocs=2)
    zero, one = ((tmp_path / f"rank{r}.txt").read_text() for r in range(2))
    assert one.startswith("FloatingPointError") and "r1-b0" in one, one
    assert zero.startswith("FloatingPointError") and "another process" in zero, zero


# ------------------------------------------------------------------------------------------
# The launcher and the params it reads
# ------------------------------------------------------------------------------------------

def test_the_launcher_runs_one_process_in_place_and_several_under_torchrun(monkeypatch):
    from stages.launch import command
    cmd, others = command(1, 1, "stages.student", ["--seed", "0"], {})
    assert cmd[1:] == ["-m", "stages.student", "--seed", "0"] and others is None
    cmd, _ = command(4, 1, "stages.student", ["--seed", "0"], {})
    assert "--standalone" in cmd and "--nproc-per-node=4" in cmd and cmd[-3:] == ["stages.student", "--seed", "0"]
    with pytest.raises(SystemExit, match="DUALCROSS_RDZV_ENDPOINT"):
        command(4, 2, "stages.student", [], {})
    cmd, others = command(4, 2, "stages.student", [], {"DUALCROSS_RDZV_ENDPOINT": "head:29500"})
    assert "--nnodes=2" in cmd and "--rdzv-endpoint=head:29500" in cmd and others and "--nnodes=2" in others
    import stages.launch as launch_module

    class Hosts:
        stdout = "node7\nnode8\n"
    monkeypatch.setattr(launch_module.subprocess, "run", lambda *a, **k: Hosts())
    cmd, others = command(4, 2, "stages.student", [], {"SLURM_JOB_ID": "42", "SLURM_JOB_NUM_NODES": "2",
                                                        "SLURM_JOB_NODELIST": "node[7-8]"})
    assert cmd[:3] == ["srun", "--nodes=2", "--ntasks-per-node=1"] and "--rdzv-endpoint=node7:29500" in cmd
    assert "--rdzv-id=42" in cmd and others is None


def test_a_batch_that_does_not_split_over_the_processes_is_refused_naming_the_key(tmp_path):
    from dualcross.config import ConfigError, load
    raw = yaml.safe_load((REPO / "params.yaml").read_text())
    raw["profile"] = "smoke"
    raw["profiles"]["smoke"]["train"].update(devices=4, teacher_batch_size=4, student_batch_size=2)
    path = tmp_path / "params.yaml"
    path.write_text(yaml.safe_dump(raw))
    with pytest.raises(ConfigError) as err:
        load(path)
    assert any("train.student_batch_size: 2 does not split over train.devices x train.nodes = 4" in p
               for p in err.value.problems), err.value.problems
    assert not any("teacher_batch_size" in p for p in err.value.problems)


def test_a_stage_asked_for_two_processes_but_started_alone_says_how_to_start_it(monkeypatch):
    for key in ("WORLD_SIZE", "RANK", "LOCAL_RANK"):
        monkeypatch.delenv(key, raising=False)
    with pytest.raises(SystemExit, match="stages.launch"):
        distributed.setup(2, "cpu")
    monkeypatch.setenv("WORLD_SIZE", "4")
    with pytest.raises(SystemExit, match="torchrun started 4 processes, but train.devices x train.nodes = 2"):
        distributed.setup(2, "cpu")


# ------------------------------------------------------------------------------------------
# GPU claims: parallel stages each get their own GPU
# ------------------------------------------------------------------------------------------

CLAIM = """
import os, sys, time
from dualcross.runtime import claim_gpu
print(claim_gpu(["gpu-a", "gpu-b"], sys.argv[1], wait_s=0.2), flush=True)
while sys.argv[2] and not os.path.exists(sys.argv[2]):    # hold the claim until released
    time.sleep(0.05)
"""


def test_parallel_stages_claim_different_gpus_and_a_third_waits_for_a_free_one(tmp_path):
    env = {**os.environ, "PYTHONPATH": str(REPO)}

    release = tmp_path / "release"                      # no timing: the holders wait for this file

    def start(hold: bool) -> subprocess.Popen:
        return subprocess.Popen([sys.executable, "-c", CLAIM, str(tmp_path / "claims"), str(release) if hold else ""],
                                env=env, stdout=subprocess.PIPE, text=True)
    first, second = start(True), start(True)
    claimed = {int(first.stdout.readline()), int(second.stdout.readline())}
    assert claimed == {0, 1}
    third = start(False)
    assert "all 2 GPUs are claimed" in third.stdout.readline()   # it waits while both are held
    release.touch()
    out, _ = third.communicate(timeout=60)              # and takes one when its holder ends
    assert int(out.strip().splitlines()[-1]) in (0, 1)
    for proc in (first, second):
        proc.wait(timeout=60)
