"""Run a stage module on as many processes as params ask for: what dvc.yaml's training and
evaluation commands go through.

    python -m stages.launch --params params.yaml --section train -- stages.student --shift ... 

* ``train.devices`` x ``train.nodes`` (``--section train``) or ``eval.devices`` (``--section
  eval``) equal to 1: the module runs in this process, exactly as ``python -m <module>``.
* Several devices on one node: ``torchrun --standalone --nproc-per-node <devices> -m <module>``.
* Several nodes: inside a SLURM allocation (``SLURM_JOB_ID`` set, ``SLURM_JOB_NUM_NODES`` >=
  nodes), ``srun`` starts one torchrun per node with a c10d rendezvous on the first node of the
  allocation (``MASTER_PORT``, default 29500), so ``dvc repro`` on the allocation's first node
  trains on all of them. Elsewhere the rendezvous is ``DUALCROSS_RDZV_ENDPOINT`` (host:port):
  this node starts its torchrun and the launcher prints the command to start on the other nodes.

``--dry`` prints the command instead of running it.
"""
from __future__ import annotations

import argparse
import os
import runpy
import shlex
import shutil
import subprocess
import sys

from dualcross.config import ConfigError, load


def processes(params, section: str) -> tuple[int, int]:
    """(devices per node, nodes) that params ask ``section`` (train | eval) to run on."""
    if section == "train":
        return params.train.devices, params.train.nodes
    if section == "eval":
        return params.eval.devices, 1
    raise ValueError(f"--section must be train or eval, got {section!r}")


def _torchrun() -> list[str]:
    exe = shutil.which("torchrun")
    return [exe] if exe else [sys.executable, "-m", "torch.distributed.run"]


def command(devices: int, nodes: int, module: str, args: list[str], env: dict) -> tuple[list[str], str | None]:
    """(the command to run here, the command for the other nodes or None)."""
    if devices * nodes == 1:
        return [sys.executable, "-m", module, *args], None
    if nodes == 1:
        return [*_torchrun(), "--standalone", f"--nproc-per-node={devices}", "-m", module, *args], None
    job = env.get("SLURM_JOB_ID")
    if job and int(env.get("SLURM_JOB_NUM_NODES", env.get("SLURM_NNODES", "1"))) >= nodes:
        head = subprocess.run(["scontrol", "show", "hostnames", env.get("SLURM_JOB_NODELIST", "")],
                              capture_output=True, text=True, check=True).stdout.split()[0]
        endpoint = f"{head}:{env.get('MASTER_PORT', '29500')}"
        run = [*_torchrun(), f"--nnodes={nodes}", f"--nproc-per-node={devices}", "--rdzv-backend=c10d",
               f"--rdzv-endpoint={endpoint}", f"--rdzv-id={job}", "-m", module, *args]
        return ["srun", f"--nodes={nodes}", "--ntasks-per-node=1", *run], None
    endpoint = env.get("DUALCROSS_RDZV_ENDPOINT")
    if not endpoint:
        raise SystemExit(f"train.nodes = {nodes}: run inside a SLURM allocation of {nodes} nodes, or set "
                         f"DUALCROSS_RDZV_ENDPOINT=host:port (a node every node reaches) and start the printed "
                         f"command on each other node")
    run = [*_torchrun(), f"--nnodes={nodes}", f"--nproc-per-node={devices}", "--rdzv-backend=c10d",
           f"--rdzv-endpoint={endpoint}", f"--rdzv-id={env.get('DUALCROSS_RDZV_ID', 'dualcross')}",
           "-m", module, *args]
    return run, shlex.join(run)


def main(argv: list[str] | None = None) -> int:
    argv = sys.argv[1:] if argv is None else argv
    if "--" not in argv:
        raise SystemExit("usage: python -m stages.launch --params P --section train|eval -- <module> [args]")
    split = argv.index("--")
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--params", default="params.yaml")
    ap.add_argument("--section", choices=("train", "eval"), required=True)
    ap.add_argument("--dry", action="store_true", help="print the command and exit")
    args = ap.parse_args(argv[:split])
    module, *rest = argv[split + 1:]
    try:
        devices, nodes = processes(load(args.params), args.section)
    except ConfigError as err:
        raise SystemExit("\n".join(err.problems)) from err
    cmd, others = command(devices, nodes, module, rest, dict(os.environ))
    if args.dry:
        print(shlex.join(cmd))
        return 0
    if others:
        print(f"start this on each of the other {nodes - 1} node(s):\n  {others}", flush=True)
    if devices * nodes == 1:                       # in this process: no second interpreter
        sys.argv = [module, *rest]
        runpy.run_module(module, run_name="__main__", alter_sys=True)
        return 0
    return subprocess.run(cmd).returncode


if __name__ == "__main__":
    raise SystemExit(main())
