# The evaluations of the chosen tables, one per <shift>-<method>-<seed>: target-val and
# source-val IoU of a trained model, its pictures and its metrics file.
#
# A template, not a dvc.yaml: `python -m dualcross.tables sync` (the runner does it) writes
# pipelines/evaluate/<shift>-<seed>/dvc.yaml from it, this stage with the runs of one shift and
# seed filled in as its foreach, so that each has a small dvc.lock of its own (the repository's
# dvc.yaml says why). Every stage runs from the repository root (wdir), so its paths read as in
# the root dvc.yaml. Edit the stage here, never in a generated file.
stages:
  evaluate:
    foreach: {}                    # the runs, filled in per shift and seed
    do:
      wdir: ../../..
      cmd: >-
        python -m stages.launch --params params.yaml --section eval -- stages.evaluate --params params.yaml --splits data/splits --cache ${item.cache}
        --model ${item.model} --target-cache ${item.target_cache}
        --out data/eval/${key}
        --metrics metrics/eval/${key}.json
      deps:
        - data/params/evaluate.json
        - stages/evaluate.py
        - stages/launch.py
        - dualcross/distributed.py
        - dualcross/stage_params.py
        - dualcross/config.py
        - dualcross/geometry.py
        - dualcross/runtime.py
        - dualcross/evaluate.py
        - dualcross/train
        - dualcross/losses.py       # imported by dualcross/train (the objective)
        - dualcross/tracking.py
        - dualcross/model
        - dualcross/data
        - dualcross/viz.py
        - data/splits/${item.shift}.json
        - ${item.cache}
        - ${item.model}               # the run it evaluates (the dial: a shared main run, or its own)
        - ${item.target_dep}          # the severity dial's target cache (or its split file again)
        - dualcross/serving.py
      outs:
        - data/eval/${key}/pictures
        # the whole breakdown (near/mid/far, samples, depth CEE); the DVC metric is the report's
        # metrics/headline.json, so that `dvc exp show` has a few dozen metric columns, not 3,756
        - metrics/eval/${key}.json:
            cache: false
