# The camera-student trainings of the chosen tables, one per <shift>-<method>-<seed>.
#
# A template, not a dvc.yaml: `python -m dualcross.tables sync` (the runner does it) writes
# pipelines/student/<shift>-<seed>/dvc.yaml from it, this stage with the runs of one shift and
# seed filled in as its foreach, so that each has a small dvc.lock of its own (the repository's
# dvc.yaml says why). Every stage runs from the repository root (wdir), so its paths read as in
# the root dvc.yaml. Edit the stage here, never in a generated file.
stages:
  student:
    foreach: {}                    # the runs, filled in per shift and seed
    do:
      wdir: ../../..
      cmd: >-
        python -m stages.launch --params params.yaml --section train -- stages.student --params params.yaml --splits data/splits --cache ${item.cache}
        --shift ${item.shift} --method ${item.method} --seed ${item.seed}
        --objective data/params/objective/${item.method}.json --teacher ${item.teacher}
        --depth-net ${item.depth_net} --target-cache ${item.target_cache}
        --out data/student/${key}
        --losses plots/student/${key}.csv
      deps:
        - data/params/student.json
        - data/params/objective/${item.method}.json
        - stages/student.py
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
        - ${item.teacher}             # the teacher run it reads (or its split file again)
        - ${item.depth_net}           # the frozen depth network it lifts with (or its split file again)
        - ${item.target_dep}          # the severity dial's target cache (or its split file again)
      outs:
        - data/student/${key}:
            persist: true
        - plots/student/${key}.csv:   # the loss curve (report figures)
            cache: false
