# The DAG: synthetic world -> split -> depth-GT cache -> contact sheets (-> teacher -> student ->
# evaluate -> report, added with the model stages). Paths live here; hyperparameters in params.yaml.
# Each stage depends on the library code it runs and on exactly the params it reads; profile
# overrides are tracked per section (profiles.<profile>.<section>).
vars:
  - params.yaml

stages:
  world:
    cmd: python -m stages.world --params params.yaml --out data/world
    deps:
      - stages/world.py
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
