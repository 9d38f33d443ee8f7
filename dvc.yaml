# The DAG: synthetic world -> split -> depth-GT cache (-> contact sheets) -> teacher -> student ->
# evaluate -> report. Paths live here; hyperparameters in params.yaml. Metrics (metrics/, reports/)
# and training curves (plots/) live outside the git-ignored data/ so that git versions them and
# `dvc exp show` / `dvc plots diff` can compare revisions.
# Each stage depends on the library code it runs and on exactly the params it reads; profile
# overrides are tracked per section (profiles.<profile>.<section>).
vars:
  - params.yaml

stages:
  world:
    cmd: python -m stages.world --params params.yaml --out data/world
    deps:
      - stages/world.py
      - dualcross/config.py
      - dualcross/world
      - dualcross/data/sources.py
    params:
      - source
      - world
      - profiles.${profile}.world
    outs:
      - data/world

  split:
    cmd: python -m stages.split --params params.yaml --world data/world --out data/splits
    deps:
      - stages/split.py
      - dualcross/config.py
      - dualcross/data/splits.py
      - dualcross/data/devkit.py
      - dualcross/data/sources.py
      - data/world
    params:
      - shifts
      - split
      - source.dataset
    outs:
      - data/splits

  depth_gt:
    cmd: python -m stages.depth_gt --params params.yaml --world data/world --splits data/splits --out data/cache
    deps:
      - stages/depth_gt.py
      - dualcross/config.py
      - dualcross/data/cache.py
      - dualcross/data/labels.py
      - dualcross/data/devkit.py
      - dualcross/geometry.py
      - data/world
      - data/splits
    params:
      - grid.xbound
      - grid.ybound
      - labels
      - depth_gt
      - profiles.${profile}.grid
    outs:
      - data/cache

  sheets:
    cmd: python -m stages.sheets --params params.yaml --world data/world --cache data/cache --out reports/world
    deps:
      - stages/sheets.py
      - dualcross/config.py
      - dualcross/data/worldstats.py
      - dualcross/viz.py
      - data/world
      - data/cache
    params:
      - labels.classes
    outs:
      - reports/world/contact_sheets
    metrics:
      - reports/world/world_stats.json:
          cache: false

  objective:
    foreach: ${methods}
    do:
      cmd: python -m stages.objective --params params.yaml --method ${item} --out data/objective/${item}.json
      deps:
        - stages/objective.py
        - dualcross/config.py
        - dualcross/train/methods.py
      params:
        - lambda_T
        - lambda_dp
        - lambda_D1
        - lambda_D2
      outs:
        - data/objective/${item}.json:
            cache: false

  teacher:
    matrix:
      shift: ${shifts}
      kind: [lidar_teacher, input_fusion]
    cmd: >-
      python -m stages.teacher --params params.yaml --splits data/splits --cache data/cache
      --shift ${item.shift} --method ${item.kind} --out data/teacher/${item.shift}-${item.kind}
      --losses plots/teacher/${item.shift}-${item.kind}.csv
    deps:
      - stages/teacher.py
      - stages/__init__.py
      - dualcross/config.py
      - dualcross/geometry.py
      - dualcross/train
      - dualcross/model
      - dualcross/losses.py
      - dualcross/data
      - dualcross/tracking.py
      - data/splits/${item.shift}.json
      - data/cache
    params:
      - seed
      - model
      - train
      - data
      - grid
      - labels.classes
      - source.dataset
      - tracking
      - wide_aug
      - profiles.${profile}.model
      - profiles.${profile}.train
      - profiles.${profile}.data
      - profiles.${profile}.grid
    outs:
      # persist: a killed `dvc repro` resumes from the checkpoint (which carries a params fingerprint)
      - data/teacher/${item.shift}-${item.kind}:
          persist: true
    plots:
      - plots/teacher/${item.shift}-${item.kind}.csv:
          cache: false
          x: step
          y: loss

  student:
    matrix:
      shift: ${shifts}
      method: ${methods}
    cmd: >-
      python -m stages.student --params params.yaml --splits data/splits --cache data/cache
      --shift ${item.shift} --method ${item.method} --objective data/objective/${item.method}.json
      --teachers data/teacher --out data/student/${item.shift}-${item.method}
      --losses plots/student/${item.shift}-${item.method}.csv
    deps:
      - stages/student.py
      - stages/__init__.py
      - dualcross/config.py
      - dualcross/geometry.py
      - dualcross/train
      - dualcross/model
      - dualcross/losses.py
      - dualcross/data
      - dualcross/tracking.py
      - data/splits/${item.shift}.json
      - data/cache
      - data/objective/${item.method}.json
      - data/teacher/${item.shift}-lidar_teacher
      - data/teacher/${item.shift}-input_fusion
    params:
      - seed
      - model
      - train
      - data
      - grid
      - labels.classes
      - source.dataset
      - tracking
      - wide_aug
      - profiles.${profile}.model
      - profiles.${profile}.train
      - profiles.${profile}.data
      - profiles.${profile}.grid
    outs:
      - data/student/${item.shift}-${item.method}:
          persist: true
    plots:
      - plots/student/${item.shift}-${item.method}.csv:
          cache: false
          x: step
          y: loss

  evaluate:
    matrix:
      shift: ${shifts}
      method: ${methods}
    cmd: >-
      python -m stages.evaluate --params params.yaml --splits data/splits --cache data/cache
      --model data/student/${item.shift}-${item.method} --out data/eval/${item.shift}-${item.method}
      --metrics metrics/eval/${item.shift}-${item.method}.json
    deps:
      - stages/evaluate.py
      - dualcross/config.py
      - dualcross/geometry.py
      - dualcross/evaluate.py
      - dualcross/train
      - dualcross/tracking.py
      - dualcross/model
      - dualcross/data
      - dualcross/viz.py
      - data/splits/${item.shift}.json
      - data/cache
      - data/student/${item.shift}-${item.method}
    params:
      - eval
      - tracking
      - profiles.${profile}.eval
    outs:
      - data/eval/${item.shift}-${item.method}/pictures
    metrics:
      - metrics/eval/${item.shift}-${item.method}.json:
          cache: false

  report:
    cmd: python -m stages.report --params params.yaml --eval metrics/eval --out reports
    deps:
      - stages/report.py
      - dualcross/config.py
      - dualcross/report
      - metrics/eval
    params:
      - shifts
      - methods
      - profile
    outs:
      - reports/tables.md:
          cache: false
    metrics:
      - reports/results.json:
          cache: false
