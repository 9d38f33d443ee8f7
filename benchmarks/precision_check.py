"""Check: does bf16 autocast move the numbers by more than the seed interval?

    python -m benchmarks.precision_check                  # after `dvc repro`; about 30 minutes
    python -m benchmarks.precision_check --methods lss --seeds 0 1

The pipeline's default (`train.precision: auto`, `eval.precision: auto`) trains and evaluates
with bf16 autocast on a CPU with AMX / AVX512-BF16. This script retrains one shift's chain in
fp32, with the same params otherwise, into a scratch folder (the LiDAR teacher and each method,
one run per seed, ``--jobs`` at a time with 1 thread each), evaluates it in fp32, and sets the
result beside the pipeline's own bf16 metrics (``metrics/eval/<shift>-<method>-<seed>.json``):

* per seed and class: bf16 target-val IoU, fp32 target-val IoU, their difference;
* per method and class: the mean difference over seeds with its 95 % interval (paired Student t)
  and the half-width of the 95 % seed interval of the bf16 runs themselves.

The verdict per cell is "within" when |mean difference| is below the bf16 seed half-width.
Nothing here writes into the pipeline's outputs: the fp32 runs go to ``--work`` (default
``.precision_check/``, ignored by git) and log to an MLflow store inside it; a second call
with the same params reuses the runs it finds there.
"""
from __future__ import annotations

import argparse
import concurrent.futures as cf
import json
import math
import os
import shutil
import statistics
import subprocess
import sys
from pathlib import Path

import yaml
from scipy import stats

REPO = Path(__file__).resolve().parents[1]
CLASSES = ("vehicle", "road", "lane")


def fp32_params(work: Path) -> Path:
    """The pipeline's params with fp32 training and evaluation; a work folder made from other
    params is emptied (its runs would not be this check's)."""
    params = yaml.safe_load((REPO / "params.yaml").read_text())
    params["train"]["precision"] = "fp32"
    params["eval"]["precision"] = "fp32"
    text = yaml.safe_dump(params, sort_keys=False)
    out = work / "params.yaml"
    if out.is_file() and out.read_text() != text:
        shutil.rmtree(work)
        work.mkdir(parents=True)
    out.write_text(text)
    return out


def run(cmd: list[str], log: Path, env: dict) -> None:
    with log.open("w") as f:
        done = subprocess.run(cmd, cwd=REPO, stdout=f, stderr=subprocess.STDOUT, env=env)
    if done.returncode:
        tail = log.read_text().splitlines()[-20:]
        raise SystemExit(f"precision_check: {' '.join(cmd[2:4])} failed (log {log}):\n" + "\n".join(tail))


def chain(shift: str, method: str, seed: int, work: Path, params: Path, env: dict) -> dict:
    """Train (teacher first where the method needs it; the caller orders it) and evaluate fp32."""
    py = [sys.executable, "-m"]
    common = ["--params", str(params), "--splits", "data/splits", "--cache", "data/cache", "--shift", shift,
              "--seed", str(seed)]
    name = f"{shift}-{method}-{seed}"
    metrics = work / "metrics" / f"{name}.json"
    if metrics.is_file():                              # done by an earlier call with the same params
        return json.loads(metrics.read_text())
    if method == "lidar_teacher":
        run(py + ["stages.teacher", *common, "--method", "lidar_teacher", "--out", str(work / "teacher" / name)],
            work / f"teacher-{name}.log", env)
        return {}
    run(py + ["stages.student", *common, "--method", method, "--teachers", str(work / "teacher"),
              "--out", str(work / "student" / name)], work / f"student-{name}.log", env)
    run(py + ["stages.evaluate", "--params", str(params), "--splits", "data/splits", "--cache", "data/cache",
              "--model", str(work / "student" / name), "--out", str(work / "eval" / name),
              "--metrics", str(metrics)], work / f"evaluate-{name}.log", env)
    return json.loads(metrics.read_text())


def iou(metrics: dict) -> dict:
    return {c: metrics["target_val"]["iou"].get(c) for c in CLASSES}


def half_width(values: list[float]) -> float:
    if len(values) < 2:
        return math.nan
    return stats.t.ppf(0.975, len(values) - 1) * statistics.stdev(values) / math.sqrt(len(values))


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--shift", default="day2night")
    ap.add_argument("--methods", nargs="+", default=["lss", "dualcross"])
    ap.add_argument("--seeds", nargs="+", type=int, default=[0, 1, 2])
    ap.add_argument("--jobs", type=int, default=os.cpu_count() or 1)
    ap.add_argument("--work", default=str(REPO / ".precision_check"))
    args = ap.parse_args(argv)

    bf16 = {}
    for method in args.methods:
        for seed in args.seeds:
            path = REPO / "metrics" / "eval" / f"{args.shift}-{method}-{seed}.json"
            if not path.is_file():
                raise SystemExit(f"precision_check: {path.relative_to(REPO)} is missing: run `dvc repro` first "
                                 f"(the bf16 side is the pipeline's own run)")
            bf16[method, seed] = iou(json.loads(path.read_text()))

    work = Path(args.work).resolve()
    work.mkdir(parents=True, exist_ok=True)
    params = fp32_params(work)
    env = dict(os.environ, MLFLOW_TRACKING_URI=f"sqlite:///{work / 'mlflow.db'}", MLFLOW_DISABLE_TELEMETRY="true")
    fp32 = {}
    with cf.ThreadPoolExecutor(args.jobs) as pool:
        teachers = [pool.submit(chain, args.shift, "lidar_teacher", s, work, params, env) for s in args.seeds]
        for t in teachers:
            t.result()
        jobs = {pool.submit(chain, args.shift, m, s, work, params, env): (m, s)
                for m in args.methods for s in args.seeds}
        for job, key in jobs.items():
            fp32[key] = iou(job.result())
            print(f"precision_check: {args.shift}-{key[0]}-{key[1]} fp32 done", flush=True)

    print(f"\n{args.shift}: target-val IoU (%), bf16 (the pipeline's run) against fp32 (this run)\n")
    print(f"{'method':<12}{'seed':>5}  " + "  ".join(f"{c + ' bf16/fp32/diff':>24}" for c in CLASSES))
    for method in args.methods:
        for seed in args.seeds:
            cells = []
            for c in CLASSES:
                b, f = bf16[method, seed][c], fp32[method, seed][c]
                cells.append(f"{100 * b:7.2f} {100 * f:7.2f} {100 * (f - b):+7.2f}")
            print(f"{method:<12}{seed:>5}  " + "  ".join(f"{c:>24}" for c in cells))
    print(f"\n{'method':<12}{'class':<9}{'mean fp32-bf16':>16}{'95% CI':>10}{'bf16 seed ±':>13}  verdict")
    for method in args.methods:
        for c in CLASSES:
            diffs = [100 * (fp32[method, s][c] - bf16[method, s][c]) for s in args.seeds]
            seed_hw = half_width([100 * bf16[method, s][c] for s in args.seeds])
            mean = statistics.fmean(diffs)
            verdict = "within" if abs(mean) < seed_hw else "OUTSIDE"
            print(f"{method:<12}{c:<9}{mean:>+16.2f}{half_width(diffs):>10.2f}{seed_hw:>13.2f}  {verdict}")
    print(f"\nn = {len(args.seeds)} seeds; fp32 runs in {work.relative_to(REPO) if work.is_relative_to(REPO) else work}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
