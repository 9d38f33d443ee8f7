# dualcross parameters: the only place hyperparameters live. Loaded strictly by dualcross.config
# (unknown, missing or mistyped keys fail naming the key); check an edit with
#   python -m dualcross.config params.yaml
#
# `profile` picks one entry of `profiles` (bottom); its values override the sections above.

profile: default          # smoke | default | paper
# Training seeds: each is an axis of the teacher, student and evaluate stages (model init, batch
# order, augmentation), and the report gives mean +- 95% interval over them. One seed: seeds=[0].
seeds: [0, 1, 2]

# Student loss weights (paper Sec. 4): L = L_GT + lambda_T L_T + lambda_dp L_dp + lambda_D1 L_D1 + lambda_D2 L_D2
lambda_T: 1.0
lambda_dp: 0.05
lambda_D1: 0.1
lambda_D2: 0.01
# The MonoLayout baseline's adversarial layout prior L_adv (not a DualCross term; our choice, not
# stated by the DualCross paper): discriminator of BEV layouts behind the gradient reversal.
lambda_adv: 0.01
# The MonoDistill baseline of the detection tables (Chong et al. 2022, extended to six cameras on the
# BEV feature as the DualCross paper did; dualcross.detection.distill): scene-level affinity
# distillation L_sf, object-level feature distillation L_of and object-level response distillation
# L_or from the LiDAR teacher detector. Weights 1: our choice, not a value of either paper.
lambda_sf: 1.0
lambda_of: 1.0
lambda_or: 1.0

# The domain shifts to build (and later train and evaluate).
shifts: [day2night, dry2rain, boston2singapore, nuscenes2lyft]   # also: lyft2nuscenes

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
  # Scenes per domain group: `train` driven in each map's training region, `val` in its held-out
  # region (val_region), so that no val drive covers a street a training drive covered. Val
  # counts give every shift >= 200 target-val and >= 200 source-val samples (8 per scene):
  # night 25 scenes, rain 25, Singapore 39, Boston 27, day 41, dry 41, Lyft 25.
  scenes:
    - {dataset: nuscenes, location: boston-seaport, night: false, rain: false, train: 24, val: 18}
    - {dataset: nuscenes, location: boston-seaport, night: false, rain: true, train: 10, val: 9}
    - {dataset: nuscenes, location: singapore-onenorth, night: false, rain: false, train: 10, val: 3}
    - {dataset: nuscenes, location: singapore-onenorth, night: true, rain: false, train: 9, val: 9}
    - {dataset: nuscenes, location: singapore-queenstown, night: false, rain: false, train: 8, val: 3}
    - {dataset: nuscenes, location: singapore-queenstown, night: true, rain: false, train: 8, val: 8}
    - {dataset: nuscenes, location: singapore-hollandvillage, night: false, rain: true, train: 8, val: 8}
    - {dataset: nuscenes, location: singapore-hollandvillage, night: true, rain: true, train: 4, val: 8}
    - {dataset: lyft, location: Palo Alto, night: false, rain: false, train: 24, val: 25}
  samples_per_scene: 8
  sweeps_per_keyframe: 4    # depth_gt.nsweeps 3 needs 2; table lidar_density (1-5 sweeps) needs 4
  image_scale: 0.22       # 1600x900 -> 352x198 (nuScenes-like), 1920x1080 -> 422x238 (Lyft-like)
  lidar_azimuth_step_deg: 1.0
  map_size_m: 600.0
  # Drives of val scenes keep their ego x beyond val_region * map_size_m + region_margin_m, those
  # of train scenes below val_region * map_size_m - region_margin_m. A margin >= the BEV grid's
  # half extent times sqrt(2) (the corner of the window, which turns with the ego: 35.4 m at the
  # default profile's grid, 70.8 m at the paper's) keeps every labelled window of the two apart.
  val_region: 0.55
  region_margin_m: 50.0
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
  require_map: true             # a nuScenes dataset without the map expansion is an error (false: vehicles only)

depth_gt:
  nsweeps: 3
  min_distance: 2.2
  image_scale: 0.3              # images cached decoded at 0.3 x 1600x900 (the widest aug scale is 0.29)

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
  fov_match: true               # a method can opt out (dualcross.train.methods: the scale ablation)

# ---- model, training, evaluation, methods, tracking (stages teacher / student / evaluate) ------
# Top level = the paper's setting (Sec. 4 Implementation Details); profiles override below.

model:
  encoder: efficientnet_b0      # efficientnet_b0 (paper) | resnet50 (detection table) | small (CPU)
  encoder_weights: ""           # local torchvision state-dict file of ImageNet weights ('' = random init)
  stochastic_depth: 0.2         # EfficientNet drop-connect in training (the official efficientnet_pytorch's)
  neck_channels: 512            # stride-8 fused feature, the D2 input
  context_channels: 64          # C, lifted along the depth bins
  bev_decoder: resnet18         # resnet18 (LSS/DualCross) | lean
  pooling: mean                 # the paper's text; the official code sums (cumsum trick)
  heads: joint                  # joint: one network, K logits | per_class: K networks (official code)
  discriminator_hidden: 64      # GAP + FC(C -> hidden) + ReLU + FC(hidden -> 1)

train:
  teacher_steps: 50000
  student_steps: 200000
  phase_steps: [100000, 150000]   # progressive (boston2singapore): Singapore-day, then all Singapore
  teacher_batch_size: 8
  student_batch_size: 4           # per domain: 4 source + 4 target samples a step
  lr: 1.0e-3                      # Adam
  weight_decay: 1.0e-7
  grad_clip: 5.0
  pos_weight: [2.13, 2.13, 2.13]  # BCE positive weight of L_GT per class (labels.classes order);
                                  # LSS's vehicle value, which the official code uses for every class
  lr_schedule: {name: constant, warmup_steps: 0, final_ratio: 0.0, step_every: 1, gamma: 1.0}
  grl: {coefficient: 1.0, schedule: constant}   # the official constant lambda = 1; `dann` ramps it
  alternate: false                # true: official source step, then target step (two optimizer steps)
  log_every: 10
  checkpoint_every: 10000
  num_workers: 4                  # DataLoader workers per domain (the batches do not depend on it)
  device: auto                    # auto (CUDA if torch sees a GPU) | cpu | cuda
  threads: 1                      # torch threads per training; results are bit-identical at a fixed
                                  # count (the runner trains `cores / threads` runs at once)
  precision: auto                 # fp32 | bf16 | auto (bf16 where the CPU has AMX/AVX512-BF16, or CUDA)
  max_loss_ratio: 100.0           # diverged: the loss above 100x its first logged window
  devices: 1                      # processes per node (GPUs); > 1 runs the stage with torchrun DDP
  nodes: 1                        # machines (README "Several GPUs"); the global batch is the batch size above
  sync_batchnorm: true            # on several processes, BatchNorm statistics of the global batch

eval:
  batch_size: 4
  ranges_m: [15.0, 30.0]          # near < 15 m <= mid < 30 m <= far, max(|x|, |y|) (official square masks)
  pictures: 6
  fps_iterations: 20
  precision: auto                 # as train.precision
  device: auto
  threads: 1
  num_workers: 2
  devices: 1                      # processes (one node): samples sharded, IoU sums reduced

# The methods to train and evaluate on every shift and seed (dualcross.train.methods). Controls:
# bn_adapt (target batches through the network, no domain loss) and target_supervised (the camera
# student trained on target labels, the upper bound); lidar_teacher_on_target = the source LiDAR
# teacher evaluated with target LiDAR. The teachers (lidar_teacher, input_fusion) are trained per seed.
# Every method weighs L_GT by 1 (the paper's Eq.; the official README used gt_lambda 0.1) and the
# other terms by the top-level lambda_* when it uses them (0, not computed, when it does not).
# The ablation tables' own methods (lss_dp, progressive_da, dualcross_dp_*, dualcross_soft_label, oft)
# come with their table (`tables` below), so the default run stays what one session can train.
methods: [lss, wide_aug, vanilla_da, depth_supv_da, input_fusion_teacher, dualcross, bn_adapt,
          target_supervised, lidar_teacher_on_target]

# What `dvc repro` builds (dualcross/tables.py): `main` (every method above on every shift), any of
# the other tables, or `all`; `python -m dualcross.tables show --tables all` lists every table and
# its runs. Runs the tables share are trained once. An edit of tables, seeds, shifts or methods goes through
# `python -m dualcross.tables exp-run -S ...` (it updates runs.yaml, then runs `dvc exp run`).
tables: [main]

# Wide-range Aug. (wide_aug and every DA method): random scales relative to the fit scale. The
# paper does not record its range; this one is log-symmetric (x0.75 .. x1.33) around 1.
wide_aug:
  resize_lim: [0.75, 1.33]

# 3D detection (tables detection_msds, detection_ms; stages train_det / evaluate_det): a CenterPoint-style
# centre-heatmap head on the BEV feature of any network role (dualcross.detection.centerhead), scored
# by the nuScenes devkit's DetectionEval. Training steps, batch sizes and optimiser are train's.
detection:
  classes: [car, truck, bus, trailer, construction_vehicle, pedestrian, motorcycle, bicycle, traffic_cone,
            barrier]              # the ten nuScenes detection classes (mAP and NDS average over all ten)
  head_channels: 64
  min_radius: 2                   # CenterPoint's
  max_objects: 128
  box_weight: 0.25                # CenterPoint's
  max_boxes: 200
  score_threshold: 0.05
  eval_config: detection_cvpr_2019

tracking:
  experiment: dualcross
  log_checkpoint: false           # true copies checkpoint.pt into MLflow (else only its path is tagged)

profiles:
  smoke:
    world:
      scenes:
        - {dataset: nuscenes, location: boston-seaport, night: false, rain: false, train: 1, val: 1}
        - {dataset: nuscenes, location: boston-seaport, night: false, rain: true, train: 1, val: 0}
        - {dataset: nuscenes, location: singapore-onenorth, night: false, rain: false, train: 1, val: 1}
        - {dataset: nuscenes, location: singapore-onenorth, night: true, rain: false, train: 1, val: 1}
        - {dataset: nuscenes, location: singapore-queenstown, night: true, rain: true, train: 1, val: 1}
        - {dataset: lyft, location: Palo Alto, night: false, rain: false, train: 1, val: 1}
      samples_per_scene: 2
      sweeps_per_keyframe: 2
      image_scale: 0.08
      lidar_azimuth_step_deg: 1.5
      map_size_m: 300.0
      region_margin_m: 34.0     # >= 24 m * sqrt(2), the smoke grid's window corner
    depth_gt: {image_scale: 1.0}
    grid:
      xbound: [-24.0, 24.0, 1.0]
      ybound: [-24.0, 24.0, 1.0]
      dbound: [4.0, 36.0, 2.0]
    data:
      final_dim: [32, 96]
    model: {encoder: small, stochastic_depth: 0.0, neck_channels: 32, context_channels: 16,
            bev_decoder: lean, discriminator_hidden: 16}
    train: {teacher_steps: 4, student_steps: 4, phase_steps: [2, 2], teacher_batch_size: 2,
            student_batch_size: 2, log_every: 1, checkpoint_every: 2, num_workers: 0}
    eval: {batch_size: 2, pictures: 1, fps_iterations: 2, num_workers: 0}
  default:
    world:
      image_scale: 0.11     # 176x99 / 211x119: the network input (64x176) needs no more, 4x faster
    depth_gt: {image_scale: 1.0}   # the world is rendered at the network's scale already
    grid:
      xbound: [-25.0, 25.0, 0.5]
      ybound: [-25.0, 25.0, 0.5]
      dbound: [4.0, 36.0, 2.0]    # 16 bins; the grid's corners are 35 m away
    data:
      final_dim: [64, 176]
    # CPU scale, measured on this 2-core machine (64x176 input, 5 of 6 cameras):
    # * The grid keeps the paper's 0.5 m cells over the central 50x50 m (100x100 cells). At 100 m
    #   and 1 m cells, camera-only students stayed at vehicle IoU ~0 after 300-900 steps (most of
    #   the vehicle area was beyond 30 m, where a 64x176 image gives a car a few pixels) while the
    #   LiDAR teacher reached ~20; 1 m lanes were a single cell wide.
    # * The small trunk + lean decoder (encoders.py, bev_decoder.py); the ResNet-18 decoder is
    #   ~4.7x slower a step and EfficientNet-B0 8x slower per image than the small trunk.
    # * Sum pooling (the official code's), lr 3e-3 with a cosine decay and positive BCE weights
    #   10 / 2.13 / 5 were chosen on day2night *source val* with LSS (the README lists the runs);
    #   vehicles are 4% of the cells, and at 2.13 or 5 the camera students' vehicle probabilities
    #   stayed below 0.5. Source-val IoU keeps rising with the samples seen (4x the samples: about
    #   +3 vehicle, +4 road, +2 lane points; 8x, 1200 steps of batch 8: 23.7 / 76.5 / 45.1, the
    #   README's tuning table); 300 steps of batch 4 is what the 2-hour budget of three seeds
    #   affords (benchmarks/bench_step.py measures the step).
    model: {encoder: small, stochastic_depth: 0.0, neck_channels: 128, context_channels: 32,
            bev_decoder: lean, pooling: sum, discriminator_hidden: 32}
    train: {teacher_steps: 300, student_steps: 300, phase_steps: [120, 180], teacher_batch_size: 4,
            student_batch_size: 4, lr: 3.0e-3, pos_weight: [10.0, 2.13, 5.0], log_every: 10,
            checkpoint_every: 100, num_workers: 0,
            lr_schedule: {name: cosine, warmup_steps: 30, final_ratio: 0.05, step_every: 1, gamma: 1.0}}
    eval: {batch_size: 4, ranges_m: [10.0, 20.0], pictures: 4, fps_iterations: 10, num_workers: 0}
  # The paper's setting for real nuScenes / Lyft, every value with its source (section or file of
  # the official code). Where paper and code disagree, the paper's text wins and the comment names
  # the one param that gives the code's choice. `python -m dualcross.config params.yaml` lists what
  # the chosen profile departs from the paper (dualcross/paper_settings.py) and why. A checkpoint
  # stores only its stage's values (dualcross/stage_params.py), so editing this block re-trains
  # nothing of another profile.
  paper:
    lambda_T: 1.0                 # paper Sec. 4 Implementation Details
    lambda_dp: 0.05               # paper Sec. 4 Implementation Details
    lambda_D1: 0.1                # paper Sec. 4; D1 on the BEV decoder feature, D2 on the image encoder's
    lambda_D2: 0.01               # neck: paper Sec. 3.3 and the official code's weights (Sec. 4's text swaps
                                  # the two places; there is no param for it). L_GT's weight is 1 in every
                                  # method (paper Sec. 3.4 Eq.; the official README's gt_lambda 0.1 is no param)
    world: {region_margin_m: 71.0}  # not the paper's world: the top level's, but for the train/val margin the
                                    # paper's 100 m grid needs on the synthetic world (>= 50 m * sqrt(2))
    split:
      hold_out_source_val: false  # paper appendix A: the whole source trains (751 day, 685 dry scenes; the
                                  # 700 official nuScenes train scenes); official code src/utils/splits.py
    grid:
      xbound: [-50.0, 50.0, 0.5]  # paper Sec. 4: 100 m x 100 m around the ego, 0.5 m cells
      ybound: [-50.0, 50.0, 0.5]  # paper Sec. 4
      zbound: [-10.0, 10.0, 20.0] # official code train.py (one z bin, as LSS)
      dbound: [4.0, 45.0, 1.0]    # paper Sec. 4: 1 m bins from 4 m to 45 m
      stride: 8                   # paper Sec. 4: the 8x down-sampled feature map (official code up_scale 4)
    labels:
      classes: [vehicle, road, lane]              # paper Sec. 4 (its result tables)
      road_layers: [road_segment, lane]           # official code src/data.py (drivable_area: the alternative)
      lane_layers: [road_divider, lane_divider]   # official code src/data.py
    depth_gt:
      nsweeps: 3                  # official code train.py (the paper ablates 1-5 sweeps)
      min_distance: 2.2           # official code src/tools.py (remove_close)
    data:
      final_dim: [128, 352]       # paper Sec. 4
      augment:                    # kinds: paper Sec. 4 (flip, crop, rotation, jitter); ranges: official code
        resize_lim: [0.9091, 1.0682]   # official README (rand_resize): (0.20, 0.235) of 1600x900 / fit scale 0.22
        bot_pct_lim: [0.0, 0.22]  # official code src/data.py
        rot_lim_deg: 5.4          # official code src/data.py
        flip: true                # paper Sec. 4; official code rand_flip
        color_jitter: [0.2, 0.2, 0.2, 0.1]   # paper Sec. 4; the values: official code train.py
        ncams_train: 5            # official code train.py (5 of the 6 cameras, LSS's camera dropout)
      depth_distribution: count   # paper Sec. 3.2 and appendix B (the official code's `+=` gives `uniform`)
      fov_match: true             # paper appendix B "Solving Scale Problem" (nuScenes->Lyft; not in the
                                  # official code); on every method of both cross-dataset shifts but the
                                  # scale ablation's variants (a method's fov_match: False)
    model:
      encoder: efficientnet_b0    # paper Sec. 4
      encoder_weights: weights/efficientnet_b0.pth   # paper Sec. 4: ImageNet-pretrained; a local
                                  # torchvision state dict (the params stage says how to make it);
                                  # `random`: a random init on purpose
      stochastic_depth: 0.2       # official code src/models.py (efficientnet_pytorch's drop-connect default)
      neck_channels: 512          # official code src/models.py (Up2)
      context_channels: 64        # official code src/models.py (camC)
      bev_decoder: resnet18       # paper Sec. 4
      pooling: mean               # paper Sec. 4 (the official code sums: model.pooling: sum)
      heads: joint                # paper Sec. 3.4 (one map of C classes; the official code trains one model per
                                  # class: model.heads: per_class)
      discriminator_hidden: 64    # GAP + 2 FC: paper Sec. 4; the width: official code src/models.py
    train:
      teacher_steps: 50000        # paper Sec. 4
      student_steps: 200000       # paper Sec. 4
      phase_steps: [100000, 150000]   # paper Sec. 4.2 "Dealing with Mixed Domain Shift"
      teacher_batch_size: 8       # official README
      student_batch_size: 4       # official README (4 source + 4 target)
      lr: 1.0e-3                  # paper Sec. 4 (Adam)
      weight_decay: 1.0e-7        # paper Sec. 4
      grad_clip: 5.0              # official code train.py
      pos_weight: [2.13, 2.13, 2.13]   # official code src/tools.py (LSS's vehicle value, for every class)
      lr_schedule: {name: constant, warmup_steps: 0}   # official code train.py: no schedule, no warm-up
      grl: {coefficient: 1.0, schedule: constant}      # official code src/models.py (lambda = 1)
      alternate: false            # paper Sec. 3.4: one objective a step (the official code alternates a source
                                  # and a target optimizer step: train.alternate: true)
      log_every: 10               # official code train.py
      checkpoint_every: 10000     # official code train.py (val_step)
      precision: fp32             # official code train.py: no AMP (train.precision: auto for bf16)
    eval:
      batch_size: 4               # not stated by the paper; our choice (IoU does not depend on it)
      ranges_m: [15.0, 30.0]      # official code src/explore.py (square near / mid / far masks)
      pictures: 6                 # not stated by the paper; our choice
      fps_iterations: 20          # not stated by the paper; our choice
      precision: fp32             # official code: no AMP
    wide_aug:
      resize_lim: [0.75, 1.33]    # not recorded by the paper or the official code; our guess (the top level's)
