# The exact `paper` profile (params.yaml `profiles.paper`), every value with its source.
# It is kept here, and params.yaml's `profiles.paper` stays empty, until the next full re-run of
# the default pipeline: every checkpoint stores the whole params tree, every profile included,
# so filling the block in params.yaml changes every checkpoint's bytes and re-trains everything.
# tests/test_paper_profile.py puts this block into a copy of params.yaml.
profiles:
  paper:
    lambda_T: 1.0                 # paper Sec. 4 Implementation Details
    lambda_dp: 0.05               # paper Sec. 4 Implementation Details
    lambda_D1: 0.1                # paper Sec. 4; D1 on the BEV decoder feature, D2 on the image encoder's
    lambda_D2: 0.01               # neck: paper Sec. 3.3 and the official code's weights (Sec. 4's text swaps
                                  # the two places; there is no param for it). L_GT's weight is 1 in every
                                  # method (paper Sec. 3.4 Eq.; the official README's gt_lambda 0.1 is no param)
    world: {}                     # the synthetic world is not the paper's: the top level's values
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
                                  # official code); here on every method of both cross-dataset shifts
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
