# 3D detection (tables detection_msds, detection_ms): the stages exist only when a detection
# table is chosen (runs.yaml's det_labels / train_det / evaluate_det are empty otherwise).
#
# One dvc.yaml (and dvc.lock) per stage kind: the repository's dvc.yaml says why. Every stage
# runs from the repository root (wdir), so its paths read as in the root dvc.yaml; its runs come
# from runs.yaml (python -m dualcross.tables sync).
vars:
  - ../../runs.yaml

stages:
  det_labels:
    foreach: ${runs.det_labels}     # nuscenes: the boxes of every sample the manifests use
    do:
      wdir: ../..
      cmd: python -m stages.det_labels --params params.yaml --world data/world --splits data/splits --out ${item.out}
      deps:
        - stages/det_labels.py
        - dualcross/detection/labels.py
        - dualcross/detection/classes.py
        - dualcross/detection/model.py
        - dualcross/data/devkit.py
        - dualcross/data/sources.py
        - dualcross/geometry.py
        - data/world
        - data/splits
      outs:
        - ${item.out}

  train_det:
    foreach: ${runs.train_det}      # <shift>-<method>[-<encoder>]-<seed>: LiDAR teacher detectors, camera detectors
    do:
      wdir: ../..
      cmd: >-
        python -m stages.launch --params params.yaml --section train -- stages.train_det --params params.yaml --splits data/splits --cache data/cache
        --det-labels data/det_labels --shift ${item.shift} --method ${item.method} --seed ${item.seed}
        --encoder ${item.encoder} --teacher ${item.teacher} --objective ${item.objective}
        --out data/det/train/${key}
        --losses plots/det/${key}.csv
      deps:
        - data/params/train_det.json
        - ${item.objective}
        - stages/train_det.py
        - stages/common.py
        - stages/launch.py
        - dualcross/distributed.py
        - dualcross/stage_params.py
        - dualcross/config.py
        - dualcross/geometry.py
        - dualcross/runtime.py
        - dualcross/train
        - dualcross/model
        - dualcross/detection
        - dualcross/losses.py
        - dualcross/data
        - dualcross/tracking.py
        - data/splits/${item.shift}.json
        - data/cache
        - data/det_labels
        - ${item.teacher}             # the teacher detector it reads (or its split file again)
      outs:
        - data/det/train/${key}:
            persist: true
        - plots/det/${key}.csv:
            cache: false

  evaluate_det:
    foreach: ${runs.evaluate_det}   # the camera detectors, scored by the devkit's DetectionEval
    do:
      wdir: ../..
      cmd: >-
        python -m stages.evaluate_det --params params.yaml --splits data/splits --cache data/cache --world data/world
        --det-labels data/det_labels --model data/det/train/${key} --out data/eval/det/${key}
        --metrics metrics/eval/det/${key}.json
      deps:
        - data/params/evaluate_det.json
        - stages/evaluate_det.py
        - dualcross/stage_params.py
        - dualcross/config.py
        - dualcross/geometry.py
        - dualcross/runtime.py
        - dualcross/evaluate.py
        - dualcross/train
        - dualcross/losses.py       # imported by dualcross/train (the objective)
        - dualcross/tracking.py
        - dualcross/model
        - dualcross/detection
        - dualcross/data
        - data/splits/${item.shift}.json
        - data/cache
        - data/world
        - data/det_labels
        - data/det/train/${key}
      outs:
        - data/eval/det/${key}            # submission, devkit summary, pictures (the report reads data/eval)
        - metrics/eval/det/${key}.json:   # mAP, NDS, TP errors, per-class AP (report: the detection tables)
            cache: false
