# The teacher trainings of the chosen tables: the LiDAR teacher (and the input-fusion and
# depth-network teachers) per <shift>-<kind>-<seed>.
#
# A template, not a dvc.yaml: `python -m dualcross.tables sync` (the runner does it) writes
# pipelines/teacher/<shift>-<seed>/dvc.yaml from it, this stage with the runs of one shift and
# seed filled in as its foreach, so that each has a small dvc.lock of its own (the repository's
# dvc.yaml says why). Every stage runs from the repository root (wdir), so its paths read as in
# the root dvc.yaml. Edit the stage here, never in a generated file.
stages:
  teacher:
    foreach: {}                    # the runs, filled in per shift and seed
    do:
      wdir: ../../..
      cmd: >-
        python -m stages.launch --params params.yaml --section train -- stages.teacher --params params.yaml --splits data/splits --cache ${item.cache}
        --shift ${item.shift} --method ${item.kind} --seed ${item.seed}
        --out data/teacher/${key}
        --losses plots/teacher/${key}.csv
      deps:
        - data/params/teacher.json
        - stages/teacher.py
        - stages/common.py
        - stages/launch.py
        - dualcross/distributed.py
        - dualcross/stage_params.py
        - dualcross/config.py
        - dualcross/geometry.py
        - dualcross/runtime.py
        - dualcross/train
        - dualcross/model
        - dualcross/losses.py
        - dualcross/data
        - dualcross/tracking.py
        - data/splits/${item.shift}.json
        - ${item.cache}
      outs:
        # persist: a killed `dvc repro` resumes from the checkpoint (which carries a fingerprint)
        - data/teacher/${key}:
            persist: true
        - plots/teacher/${key}.csv:   # the loss curve (report figures)
            cache: false
