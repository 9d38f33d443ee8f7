# dualcross parameters: the only place hyperparameters live. Loaded strictly by dualcross.config
# (unknown, missing or mistyped keys fail naming the key); check an edit with
#   python -m dualcross.config params.yaml
#
# `profile` picks one entry of `profiles` (bottom); its values override the sections above.

profile: default          # smoke | default | paper
seed: 0

# Student loss weights (paper Sec. 4): L = L_GT + lambda_T L_T + lambda_dp L_dp + lambda_D1 L_D1 + lambda_D2 L_D2
lambda_T: 1.0
lambda_dp: 0.05
lambda_D1: 0.1
lambda_D2: 0.01

# The domain shifts to build (and later train and evaluate).
shifts: [day2night, dry2rain, boston2singapore, nuscenes2lyft, lyft2nuscenes]

# Where data comes from. `synthetic` generates the world (stage `world`); `nuscenes` / `lyft`
# read real data from the roots below and the `world` stage writes only a pointer manifest.
source:
  dataset: synthetic
  nuscenes_root: ""
  nuscenes_version: v1.0-trainval
  lyft_root: ""
  lyft_json: train_data

world:
  seed: 7
  scenes:                 # the profile sets the counts
    - {dataset: nuscenes, location: boston-seaport, night: false, rain: false, count: 16}
    - {dataset: nuscenes, location: boston-seaport, night: false, rain: true, count: 6}
    - {dataset: nuscenes, location: singapore-onenorth, night: false, rain: false, count: 8}
    - {dataset: nuscenes, location: singapore-onenorth, night: true, rain: false, count: 6}
    - {dataset: nuscenes, location: singapore-queenstown, night: false, rain: false, count: 6}
    - {dataset: nuscenes, location: singapore-queenstown, night: true, rain: false, count: 5}
    - {dataset: nuscenes, location: singapore-hollandvillage, night: false, rain: true, count: 5}
    - {dataset: nuscenes, location: singapore-hollandvillage, night: true, rain: true, count: 2}
    - {dataset: lyft, location: Palo Alto, night: false, rain: false, count: 16}
  samples_per_scene: 8
  sweeps_per_keyframe: 4
  image_scale: 0.22       # 1600x900 -> 352x198 (nuScenes-like), 1920x1080 -> 422x238 (Lyft-like)
  lidar_azimuth_step_deg: 0.6
  map_size_m: 500.0
  illumination: {severity: 1.0}   # night: darkness, noise, lights
  weather: {severity: 1.0}        # rain: camera streaks/blur/reflections; LiDAR dropout/noise/near returns
  city: {severity: 1.0}           # Singapore-like style distance from Boston-like
  rig: {severity: 1.0}            # Lyft-like rig distance from nuScenes-like

split:
  hold_out_source_val: true     # the paper trains on the whole source domain (false)

grid:
  xbound: [-50.0, 50.0, 0.5]
  ybound: [-50.0, 50.0, 0.5]
  zbound: [-10.0, 10.0, 20.0]
  dbound: [4.0, 45.0, 1.0]
  stride: 8

labels:
  classes: [vehicle, road, lane]
  road_layers: [road_segment, lane]       # as the official code; drivable_area is the alternative
  lane_layers: [road_divider, lane_divider]

depth_gt:
  nsweeps: 3
  min_distance: 2.2

data:
  final_dim: [128, 352]
  augment:
    resize_lim: [0.91, 1.07]
    bot_pct_lim: [0.0, 0.22]
    rot_lim_deg: 5.4
    flip: true
    color_jitter: [0.2, 0.2, 0.2, 0.1]
    ncams_train: 5
  depth_distribution: count
  fov_match: true

profiles:
  smoke:
    world:
      scenes:
        - {dataset: nuscenes, location: boston-seaport, night: false, rain: false, count: 2}
        - {dataset: nuscenes, location: boston-seaport, night: false, rain: true, count: 1}
        - {dataset: nuscenes, location: singapore-onenorth, night: false, rain: false, count: 1}
        - {dataset: nuscenes, location: singapore-onenorth, night: true, rain: false, count: 1}
        - {dataset: nuscenes, location: singapore-queenstown, night: true, rain: true, count: 1}
        - {dataset: lyft, location: Palo Alto, night: false, rain: false, count: 2}
      samples_per_scene: 2
      sweeps_per_keyframe: 2
      image_scale: 0.08
      lidar_azimuth_step_deg: 1.5
      map_size_m: 300.0
    grid:
      xbound: [-24.0, 24.0, 1.0]
      ybound: [-24.0, 24.0, 1.0]
      dbound: [4.0, 36.0, 2.0]
    data:
      final_dim: [32, 96]
  default:
    data:
      final_dim: [64, 176]
  paper:
    world:
      image_scale: 0.22
