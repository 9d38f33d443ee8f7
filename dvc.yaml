# The DAG: params -> synthetic world -> split -> training cache (-> contact sheets) -> teacher ->
# student -> evaluate -> report, with the training seed as an axis of teacher, student and
# evaluate. Paths live here; hyperparameters in params.yaml.
#
# Dependencies are exact: the `params` stage validates params.yaml (it runs on any edit, first)
# and writes, per stage kind, the resolved values that kind reads (data/params/<kind>.json,
# dualcross/stage_params.py); every stage depends on its file and on the library code it runs.
# Training and evaluation go through `stages.launch`, which runs the stage in its own process or,
# when params ask for several devices (train.devices x train.nodes, eval.devices), under torchrun.
# The teacher, student and evaluate stages are the runs of the chosen tables (param `tables`),
# listed in runs.yaml (dualcross/tables.py); each student depends on the teacher runs it reads (its
# teacher; a frozen-depth student also its depth network).
#
# The stages of the matrix live in one dvc.yaml per stage kind, each with its own dvc.lock:
# pipelines/teacher, pipelines/student, pipelines/evaluate and pipelines/detection (this file keeps
# the data stages and the report). After every stage DVC re-reads and rewrites the whole lock file
# its stage is in, in pure Python and holding its repository lock, so that with one lock of a few
# hundred entries this alone took seconds per stage, queued behind one another
# (benchmarks/bench_stage_overhead.py); several smaller locks make each update cheaper. A stage
# there is addressed with its file, as DVC prints it: `dvc repro
# pipelines/evaluate/dvc.yaml:evaluate@day2night-lss-0`. `dvc repro` (no target) still builds
# everything, since the report depends on all of it.
#
# Metrics (metrics/, reports/) and training curves (plots/) live outside the git-ignored data/
# so that git versions them and `dvc exp show` / `dvc plots diff` compare revisions. No output
# holds a time, an mtime or an absolute path, so a fresh clone's `dvc repro` gives the same
# hashes as the committed dvc.lock.
vars:
  - params.yaml
  - runs.yaml       # the runs of the chosen tables (python -m dualcross.tables sync; dualcross/tables.py)

stages:
  params:
    cmd: python -m stages.params --params params.yaml --runs runs.yaml --out data/params
    deps:
      - params.yaml
      - runs.yaml
      - dualcross/tables.py
      - stages/params.py
      - dualcross/config.py
      - dualcross/model/spec.py
      - dualcross/stage_params.py
      - dualcross/train/methods.py
      - dualcross/data/splits.py
      - dualcross/paper_settings.py
    params:                        # shown by `dvc exp show`; the file dependency re-runs it on any edit
      - profile
      - seeds
      - shifts
      - methods
      - tables
      - lambda_T
      - lambda_dp
      - lambda_D1
      - lambda_D2
      - lambda_adv
    outs:
      - data/params

  world:
    cmd: python -m stages.world --params params.yaml --out data/world
    deps:
      - data/params/world.json
      - stages/world.py
      - dualcross/config.py
      - dualcross/world
      - dualcross/geometry.py
      - dualcross/data/sources.py
    outs:
      - data/world

  split:
    cmd: python -m stages.split --params params.yaml --world data/world --out data/splits
    deps:
      - data/params/split.json
      - stages/split.py
      - dualcross/config.py
      - dualcross/data/splits.py
      - dualcross/data/devkit.py
      - dualcross/data/sources.py
      - data/world
    outs:
      - data/splits

  depth_gt:
    cmd: python -m stages.depth_gt --params params.yaml --world data/world --splits data/splits --out data/cache
    deps:
      - data/params/depth_gt.json
      - stages/depth_gt.py
      - dualcross/config.py
      - dualcross/data/cache.py
      - dualcross/data/images.py
      - dualcross/data/labels.py
      - dualcross/data/devkit.py
      - dualcross/data/sources.py
      - dualcross/geometry.py
      - data/world
      - data/splits
    outs:
      - data/cache

  depth_gt_sweeps:                  # the LiDAR-density figure's caches (table lidar_density), nuScenes only
    foreach: ${runs.cache}
    do:
      cmd: >-
        python -m stages.depth_gt --params params.yaml --world data/world --splits data/splits
        --nsweeps ${item.nsweeps} --datasets nuscenes --out ${item.out}
      deps:
        - data/params/depth_gt.json
        - stages/depth_gt.py
        - dualcross/config.py
        - dualcross/data/cache.py
        - dualcross/data/images.py
        - dualcross/data/labels.py
        - dualcross/data/devkit.py
        - dualcross/data/sources.py
        - dualcross/geometry.py
        - data/world
        - data/splits
      outs:
        - ${item.out}

  # the severity dial (table severity_dial): the target domain's scenes rendered at another severity
  world_severity:
    foreach: ${runs.world_severity}  # night0.25: the night scenes at world.illumination.severity 0.25
    do:
      cmd: python -m stages.world --params params.yaml --only ${item.only} --severity ${item.severity} --out ${item.out}
      deps:
        - data/params/world.json
        - stages/world.py
        - dualcross/config.py
        - dualcross/world
        - dualcross/geometry.py
        - dualcross/data/sources.py
      outs:
        - ${item.out}

  depth_gt_severity:
    foreach: ${runs.cache_severity}
    do:
      cmd: >-
        python -m stages.depth_gt --params params.yaml --world ${item.world} --splits data/splits
        --datasets nuscenes --out ${item.out}
      deps:
        - data/params/depth_gt.json
        - stages/depth_gt.py
        - dualcross/config.py
        - dualcross/data/cache.py
        - dualcross/data/images.py
        - dualcross/data/labels.py
        - dualcross/data/devkit.py
        - dualcross/data/sources.py
        - dualcross/geometry.py
        - ${item.world}
        - data/splits
      outs:
        - ${item.out}

  sheets:
    cmd: python -m stages.sheets --params params.yaml --world data/world --cache data/cache --out reports/world
    deps:
      - data/params/sheets.json
      - stages/sheets.py
      - dualcross/config.py
      - dualcross/data/worldstats.py
      - dualcross/viz.py
      - data/world
      - data/cache
    outs:
      - reports/world/contact_sheets
      - reports/world/world_stats.json:    # not a DVC metric: 150 columns of world statistics
          cache: false

  report:
    cmd: >-
      python -m stages.report --params params.yaml --runs runs.yaml --eval metrics/eval --out reports
      --headline metrics/headline.json --curves plots/student --pictures data/eval
    deps:
      - data/params/report.json
      - runs.yaml
      - stages/report.py
      - dualcross/config.py
      - dualcross/stage_params.py
      - dualcross/report
      - dualcross/tables.py           # the run list's stages and files (the "not run yet" commands)
      - metrics/eval
      - plots/student
      - data/eval
    outs:
      - reports/tables.md:
          cache: false
      - reports/claims.md:
          cache: false
      - reports/claims.json:
          cache: false
      - reports/results.json:         # every number; the DVC metric is the headline below
          cache: false
      # the results page, self-contained (figures and pictures inline): about 3 MB, so DVC caches
      # it instead of git (`dvc pull` fetches it; docs/ holds screenshots)
      - reports/index.html
      - reports/figures:              # loss-<shift>.png, iou-<shift>.png, picture-<run>-<k>.jpg
          cache: false
    metrics:
      # target-val mean IoU % per shift and method (mean over seeds) and DualCross - LSS: the
      # columns `dvc exp show` compares (dualcross.report.results.headline)
      - metrics/headline.json:
          cache: false

# `dvc plots show` / `dvc plots diff`: pictures only (the report's matplotlib figures and a few
# prediction pictures), so the page renders offline; DVC's own charts load their library from
# the internet. The per-run loss CSVs stay in plots/ for other tools.
plots:
  - reports/figures
