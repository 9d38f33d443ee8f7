# Numbers published in "DualCross: Cross-Modality Cross-Domain Adaptation for Monocular BEV
# Perception" (Man, Gui, Wang, IROS 2023), transcribed once from the LaTeX source
# (the paper's LaTeX). Loaded by dualcross/report/paper.py; checked against the LaTeX by
# tests/test_paper_tables.py.
#
# Layout
#   metrics:          metric id -> unit and direction. IoU / mAP / NDS values are in %.
#   tables:           one entry per printed (sub-)table, `id` unique.
#     latex_label     the \label{...} of the LaTeX table environment holding it.
#     latex_part      only where one environment holds two sub-tables without their own label:
#                     1-based index of the minipage, left to right.
#     shift           domain shift id, or null when the columns differ in shift (then per column).
#     split           what the numbers were measured on: target_val (the held-out target-domain
#                     validation scenes, appendix A) or null when the paper does not say.
#     flag_columns    check-mark columns, in printed order (DA/CM, ablation switches, ...).
#     columns         value columns, in printed order: id, label (as printed), metric, class
#                     (vehicle/road/lane or null), shift (only where the table-level shift is null),
#                     diff_of (for a printed difference column: the column it is a difference of).
#     rows            in printed order:
#       method        stable id (unique within the table), label as printed (\ourwork -> DualCross),
#       values        {column id: number as printed, or null where the cell is blank},
#       flags         {flag column id: true (check mark) / false (x mark or blank)},
#       bold          column ids whose number is printed in bold,
#       marks         {flag or column id: superscript mark printed next to it, e.g. "*"},
#       group         printed row group (multirow / double-rule block), where the table has groups,
#       note          anything else worth knowing about the row.
#   not_transcribed:  result figures/tables whose numbers are not in the LaTeX.
#   facts:            numbers the text gives outside the tables; `printed` is the literal in
#                     `quote`, and `quote` is verbatim LaTeX.

metrics:
  iou:       {unit: "%", higher_is_better: true,  description: "BEV segmentation intersection-over-union"}
  iou_diff:  {unit: "% points", higher_is_better: true, description: "printed IoU difference to a reference row"}
  mAP:       {unit: "%", higher_is_better: true,  description: "nuScenes detection mean average precision"}
  NDS:       {unit: "%", higher_is_better: true,  description: "nuScenes detection score"}
  params_M:  {unit: "M", higher_is_better: false, description: "number of model parameters, millions"}
  fps:       {unit: "FPS", higher_is_better: true, description: "inference frames per second (V100 GPU per the text)"}
  cee:       {unit: "", higher_is_better: false, description: "depth cross-entropy error against the LiDAR depth-distribution GT"}

tables:

  # ------------------------------------------------------------------------------------------
  # Main paper
  # ------------------------------------------------------------------------------------------

  - id: day2night
    latex_label: tab:d2n-d2r
    latex_part: 1
    caption: "Day -> Night BEV segmentation, IoU (left half of Table tab:d2n-d2r)"
    shift: day2night
    split: target_val
    flag_columns:
      - {id: da, label: DA}
      - {id: cm, label: CM}
    columns:
      - {id: vehicle, label: Vehicle, metric: iou, class: vehicle}
      - {id: road,    label: Road,    metric: iou, class: road}
      - {id: lane,    label: Lane,    metric: iou, class: lane}
    rows:
      - {method: monolayout,           label: "MonoLayout",           flags: {da: false, cm: false}, values: {vehicle: 5.9,  road: 37.7, lane: 5.9}}
      - {method: oft,                  label: "OFT",                  flags: {da: false, cm: false}, values: {vehicle: 6.6,  road: 40.5, lane: 6.0}}
      - {method: lss,                  label: "LSS",                  flags: {da: false, cm: false}, values: {vehicle: 6.7,  road: 41.2, lane: 7.1}}
      - {method: wide_aug,             label: "Wide-range Aug.",      flags: {da: true,  cm: false}, values: {vehicle: 10.3, road: 46.0, lane: 10.4}}
      - {method: vanilla_da,           label: "Vanilla DA",           flags: {da: true,  cm: false}, values: {vehicle: 11.2, road: 48.8, lane: 11.1}}
      - {method: depth_supv_da,        label: "Depth-Supv DA",        flags: {da: true,  cm: true},  values: {vehicle: 15.7, road: 50.5, lane: 14.2}}
      - {method: input_fusion_teacher, label: "Input-fusion Teacher", flags: {da: true,  cm: true},  values: {vehicle: 14.9, road: 48.8, lane: 13.1}}
      - {method: dualcross,            label: "DualCross (ours)",     flags: {da: true,  cm: true},  values: {vehicle: 17.0, road: 51.8, lane: 16.9}, bold: [vehicle, road, lane]}

  - id: dry2rain
    latex_label: tab:d2n-d2r
    latex_part: 2
    caption: "Dry -> Rain BEV segmentation, IoU (right half of Table tab:d2n-d2r)"
    shift: dry2rain
    split: target_val
    flag_columns:
      - {id: da, label: DA}
      - {id: cm, label: CM}
    columns:
      - {id: vehicle, label: Vehicle, metric: iou, class: vehicle}
      - {id: road,    label: Road,    metric: iou, class: road}
      - {id: lane,    label: Lane,    metric: iou, class: lane}
    rows:
      - {method: monolayout,           label: "MonoLayout",           flags: {da: false, cm: false}, values: {vehicle: 20.6, road: 68.7, lane: 13.1}}
      - {method: oft,                  label: "OFT",                  flags: {da: false, cm: false}, values: {vehicle: 24.1, road: 79.8, lane: 16.2},
         note: "OFT road 79.8 is far above every other row (DualCross, printed in bold as best, has 71.9); transcribed as printed, most likely a typo in the paper."}
      - {method: lss,                  label: "LSS",                  flags: {da: false, cm: false}, values: {vehicle: 27.8, road: 71.0, lane: 16.8}}
      - {method: wide_aug,             label: "Wide-range Aug.",      flags: {da: true,  cm: false}, values: {vehicle: 28.2, road: 71.2, lane: 17.2}}
      - {method: vanilla_da,           label: "Vanilla DA",           flags: {da: true,  cm: false}, values: {vehicle: 29.1, road: 70.8, lane: 18.3}}
      - {method: depth_supv_da,        label: "Depth-Supv DA",        flags: {da: true,  cm: true},  values: {vehicle: 29.6, road: 71.8, lane: 19.1}, bold: [vehicle],
         note: "vehicle 29.6 ties DualCross and is printed in bold as well."}
      - {method: input_fusion_teacher, label: "Input-fusion Teacher", flags: {da: true,  cm: true},  values: {vehicle: 29.5, road: 71.0, lane: 18.8}}
      - {method: dualcross,            label: "DualCross (ours)",     flags: {da: true,  cm: true},  values: {vehicle: 29.6, road: 71.9, lane: 19.5}, bold: [vehicle, road, lane]}

  - id: boston2singapore
    latex_label: tab:b2s
    caption: "City-to-city shift (Boston -> Singapore), IoU"
    shift: boston2singapore
    split: target_val
    note: >-
      Same numbers as mixed_domain (Direct Inference = LSS, Vanilla DA, DualCross): the
      Singapore target contains day and night scenes, so this is the mixed city + lighting shift
      (the DualCross row presumably uses the progressive schedule, 100K city-wise + 150K
      full-target steps; the paper does not say so explicitly).
      The text says "for two inter-city transfer settings" but only Boston -> Singapore is printed.
    flag_columns:
      - {id: da, label: DA}
      - {id: cm, label: CM}
    columns:
      - {id: vehicle, label: Vehicle, metric: iou, class: vehicle}
      - {id: road,    label: Road,    metric: iou, class: road}
      - {id: lane,    label: Lane,    metric: iou, class: lane}
    rows:
      - {method: monolayout,           label: "MonoLayout",           flags: {da: false, cm: false}, values: {vehicle: 14.2, road: 35.9, lane: 7.5}}
      - {method: oft,                  label: "OFT",                  flags: {da: false, cm: false}, values: {vehicle: 16.8, road: 37.9, lane: 9.6}}
      - {method: lss,                  label: "LSS",                  flags: {da: false, cm: false}, values: {vehicle: 17.6, road: 38.2, lane: 10.6}}
      - {method: wide_aug,             label: "Wide-range Aug.",      flags: {da: true,  cm: false}, values: {vehicle: 17.9, road: 40.5, lane: 12.4}}
      - {method: vanilla_da,           label: "Vanilla DA",           flags: {da: true,  cm: false}, values: {vehicle: 13.0, road: 31.4, lane: 9.1}}
      - {method: depth_supv_da,        label: "Depth-Supv DA",        flags: {da: true,  cm: true},  values: {vehicle: 19.0, road: 42.8, lane: 14.9}}
      - {method: input_fusion_teacher, label: "Input-fusion Teacher", flags: {da: true,  cm: true},  values: {vehicle: 18.6, road: 42.7, lane: 14.1}}
      - {method: dualcross,            label: "DualCross (ours)",     flags: {da: true,  cm: true},  values: {vehicle: 20.5, road: 43.1, lane: 15.6}, bold: [vehicle, road, lane]}

  - id: nuscenes2lyft
    latex_label: tab:n2l
    caption: "Dataset-to-dataset shift (nuScenes -> Lyft), vehicle IoU"
    shift: nuscenes2lyft
    split: target_val
    note: "Lyft has no road / lane-marking HD-map layers, so only the vehicle class is reported."
    flag_columns:
      - {id: da, label: DA}
      - {id: cm, label: CM}
    columns:
      - {id: vehicle, label: Vehicle, metric: iou, class: vehicle}
    rows:
      - {method: monolayout,           label: "MonoLayout",           flags: {da: false, cm: false}, values: {vehicle: 11.8}}
      - {method: oft,                  label: "OFT",                  flags: {da: false, cm: false}, values: {vehicle: 16.5}}
      - {method: lss,                  label: "LSS",                  flags: {da: false, cm: false}, values: {vehicle: 19.9}}
      - method: wide_aug
        label: "Wide-range Aug."
        flags: {da: true, cm: false}
        values: {vehicle: 21.9}
        marks: {da: "*"}
        note: >-
          The DA check mark is printed as \cmark$^*$, but the paper defines no footnote for the
          asterisk (the same row is a plain \cmark in every other table). Most plausible reading:
          wide-range scaling augmentation only implicitly adapts ("potentially includes the target
          domain scale"), which matters most for the nuScenes/Lyft camera difference.
      - {method: vanilla_da,           label: "Vanilla DA",           flags: {da: true,  cm: false}, values: {vehicle: 22.5}}
      - {method: depth_supv_da,        label: "Depth-Supv DA",        flags: {da: true,  cm: true},  values: {vehicle: 23.4}}
      - {method: input_fusion_teacher, label: "Input-fusion Teacher", flags: {da: true,  cm: true},  values: {vehicle: 22.8}}
      - {method: dualcross,            label: "DualCross (ours)",     flags: {da: true,  cm: true},  values: {vehicle: 24.4}, bold: [vehicle]}

  - id: ablation_modules
    latex_label: tab:ablation_modules
    caption: "Component ablation, vehicle IoU, Day -> Night (WA wide augmentation, AD adversarial discriminators, LS LiDAR supervision, LT LiDAR-Teacher)"
    shift: day2night
    split: target_val
    note: >-
      Row labels are not printed (rows are identified by their check marks); `label` is built
      from the switches. The rows coincide with day2night vehicle: baseline = LSS 6.7,
      baseline_wa = Wide-range Aug. 10.3, baseline_wa_ad = Vanilla DA 11.2,
      baseline_wa_ad_ls = Depth-Supv DA 15.7, baseline_wa_ad_ls_lt = DualCross 17.0.
    flag_columns:
      - {id: baseline, label: Baseline}
      - {id: wa, label: WA}
      - {id: ad, label: AD}
      - {id: ls, label: LS}
      - {id: lt, label: LT}
    columns:
      - {id: vehicle,      label: Results, metric: iou,      class: vehicle}
      - {id: vehicle_diff, label: diff,    metric: iou_diff, class: vehicle, diff_of: vehicle}
    rows:
      - {method: baseline,             label: "Baseline",                  flags: {baseline: true, wa: false, ad: false, ls: false, lt: false}, values: {vehicle: 6.7,  vehicle_diff: 0}}
      - {method: baseline_ls,          label: "Baseline + LS",             flags: {baseline: true, wa: false, ad: false, ls: true,  lt: false}, values: {vehicle: 6.4,  vehicle_diff: -0.3}}
      - {method: baseline_wa,          label: "Baseline + WA",             flags: {baseline: true, wa: true,  ad: false, ls: false, lt: false}, values: {vehicle: 10.3, vehicle_diff: 3.6}}
      - {method: baseline_wa_ad,       label: "Baseline + WA + AD",        flags: {baseline: true, wa: true,  ad: true,  ls: false, lt: false}, values: {vehicle: 11.2, vehicle_diff: 4.5}}
      - {method: baseline_wa_ad_ls,    label: "Baseline + WA + AD + LS",   flags: {baseline: true, wa: true,  ad: true,  ls: true,  lt: false}, values: {vehicle: 15.7, vehicle_diff: 9.0}}
      - {method: baseline_wa_ad_ls_lt, label: "Baseline + WA + AD + LS + LT", flags: {baseline: true, wa: true, ad: true, ls: true, lt: true}, values: {vehicle: 17.0, vehicle_diff: 10.3}, bold: [vehicle]}

  - id: mixed_domain
    latex_label: tab:ablation_domain_mixed
    caption: "Mixed domain gap (Boston -> Singapore mixed with day -> night), IoU; progressive learning"
    shift: boston2singapore
    split: target_val
    note: >-
      The target (Singapore) holds day and night scenes. Progressive DA = adaptation on city-wise
      (day) data for 100K steps, then on the full target for another 150K steps. Direct Inference,
      Vanilla DA and DualCross equal the LSS, Vanilla DA and DualCross rows of boston2singapore.
    columns:
      - {id: vehicle, label: Vehicle, metric: iou, class: vehicle}
      - {id: road,    label: Road,    metric: iou, class: road}
      - {id: lane,    label: Lane,    metric: iou, class: lane}
    rows:
      - {method: direct_inference, label: "Direct Inference", values: {vehicle: 17.6, road: 38.2, lane: 10.6}}
      - {method: vanilla_da,       label: "Vanilla DA",       values: {vehicle: 13.0, road: 31.4, lane: 9.1}}
      - {method: progressive_da,   label: "Progressive DA",   values: {vehicle: 18.8, road: 41.5, lane: 13.2}}
      - {method: dualcross,        label: "DualCross (ours)", values: {vehicle: 20.5, road: 43.1, lane: 15.6}, bold: [vehicle, road, lane]}

  - id: complexity
    latex_label: tab:complexity
    caption: "Model size and inference speed"
    shift: null
    split: null
    note: "The text says FPS is measured on a V100 GPU."
    columns:
      - {id: params_M, label: "#Params (M)",            metric: params_M, class: null}
      - {id: fps,      label: "Frame-per-Second (FPS)", metric: fps,      class: null}
    rows:
      - {method: oft,       label: "OFT",              values: {params_M: 22, fps: 25}}
      - {method: lss,       label: "LSS",              values: {params_M: 14, fps: 35}}
      - {method: dualcross, label: "DualCross (Ours)", values: {params_M: 15, fps: 33}, note: "only the label is bold, not the numbers"}

  # ------------------------------------------------------------------------------------------
  # Appendix
  # ------------------------------------------------------------------------------------------

  - id: depth_supervision
    latex_label: tab:depth-supervision
    latex_part: 1
    caption: "Depth ground-truth signal from point clouds, Day -> Night, IoU (upper block of Table tab:depth-supervision)"
    shift: day2night
    split: target_val
    note: >-
      latex_part 1 is the first multirow block ("Depth Ground Truth Signal (From Point Clouds)").
      No LiDAR equals day2night Vanilla DA; Point Number Distribution is the full DualCross.
    columns:
      - {id: vehicle, label: Vehicle, metric: iou, class: vehicle}
      - {id: road,    label: Road,    metric: iou, class: road}
      - {id: lane,    label: Lane,    metric: iou, class: lane}
    rows:
      - {method: no_lidar,                  label: "No LiDAR",                          group: depth_gt_signal, values: {vehicle: 11.2, road: 48.8, lane: 11.1}}
      - {method: majority_voting,           label: "Majority Voting",                   group: depth_gt_signal, values: {vehicle: 14.1, road: 50.0, lane: 13.7}}
      - {method: random_selection,          label: "Random Selection",                  group: depth_gt_signal, values: {vehicle: 13.8, road: 49.5, lane: 12.6}}
      - {method: softmax_distribution,      label: "Softmax Point Number Distribution", group: depth_gt_signal, values: {vehicle: 13.1, road: 49.9, lane: 11.9}}
      - {method: point_number_distribution, label: "Point Number Distribution (Ours)",  group: depth_gt_signal, values: {vehicle: 17.0, road: 51.8, lane: 16.9}, bold: [vehicle, road, lane]}

  - id: teacher_supervision
    latex_label: tab:depth-supervision
    latex_part: 2
    caption: "LiDAR-Teacher supervision signal, Day -> Night, IoU (lower block of Table tab:depth-supervision)"
    shift: day2night
    split: target_val
    note: >-
      latex_part 2 is the second multirow block ("LiDAR-Teacher Supervision").
      No LiDAR-Teacher equals day2night Depth-Supv DA; Feature Supervision is the full DualCross.
    columns:
      - {id: vehicle, label: Vehicle, metric: iou, class: vehicle}
      - {id: road,    label: Road,    metric: iou, class: road}
      - {id: lane,    label: Lane,    metric: iou, class: lane}
    rows:
      - {method: no_lidar_teacher,    label: "No LiDAR-Teacher",           group: teacher_supervision, values: {vehicle: 15.7, road: 50.5, lane: 14.2}}
      - {method: soft_label,          label: "Soft-label Supervision",     group: teacher_supervision, values: {vehicle: 15.2, road: 50.7, lane: 13.9}}
      - {method: feature_supervision, label: "Feature Supervision (Ours)", group: teacher_supervision, values: {vehicle: 17.0, road: 51.8, lane: 16.9}, bold: [vehicle, road, lane]}

  - id: lyft2nuscenes
    latex_label: tab:supp-l2n
    caption: "Dataset-to-dataset shift (Lyft -> nuScenes), vehicle IoU"
    shift: lyft2nuscenes
    split: target_val
    flag_columns:
      - {id: da, label: DA}
      - {id: cm, label: CM}
    columns:
      - {id: vehicle, label: Vehicle, metric: iou, class: vehicle}
    rows:
      - {method: monolayout,           label: "MonoLayout",           flags: {da: false, cm: false}, values: {vehicle: 7.1}}
      - {method: oft,                  label: "OFT",                  flags: {da: false, cm: false}, values: {vehicle: 11.9}}
      - {method: lss,                  label: "LSS",                  flags: {da: false, cm: false}, values: {vehicle: 13.8}}
      - {method: wide_aug,             label: "Wide-range Aug.",      flags: {da: true,  cm: false}, values: {vehicle: 14.6}}
      - {method: vanilla_da,           label: "Vanilla DA",           flags: {da: true,  cm: false}, values: {vehicle: 15.1}}
      - {method: depth_supv_da,        label: "Depth-Supv DA",        flags: {da: true,  cm: true},  values: {vehicle: 16.5}}
      - {method: input_fusion_teacher, label: "Input-fusion Teacher", flags: {da: true,  cm: true},  values: {vehicle: 15.1}}
      - {method: dualcross,            label: "DualCross (ours)",     flags: {da: true,  cm: true},  values: {vehicle: 19.2}, bold: [vehicle]}

  - id: different_domain_gaps
    latex_label: tab:ablation_different_type
    caption: "Effect of designs on Day -> Night vs Dry -> Rain (IoU; printed differences to the first row of each block)"
    shift: null
    split: target_val
    note: >-
      The class is not stated; the numbers match the vehicle columns of day2night / dry2rain
      (17.0 and 29.6 = DualCross vehicle), so class = vehicle. Each *_diff is relative to the
      first row of its block (image_only_baseline resp. no_domain_alignment); those first rows
      print no difference (null). Both the supervision block's last row and the alignment
      block's last row are the full model, yet their Dry -> Rain numbers differ (29.6 vs 29.3);
      the Dry -> Rain baselines (28.3, 28.1) match no row of dry2rain. Transcribed as printed.
    columns:
      - {id: day2night,      label: "Day -> Night", metric: iou,      class: vehicle, shift: day2night}
      - {id: day2night_diff, label: "",             metric: iou_diff, class: vehicle, shift: day2night, diff_of: day2night}
      - {id: dry2rain,       label: "Dry -> Rain",  metric: iou,      class: vehicle, shift: dry2rain}
      - {id: dry2rain_diff,  label: "",             metric: iou_diff, class: vehicle, shift: dry2rain,  diff_of: dry2rain}
    rows:
      - {method: image_only_baseline,         label: "Image-only Baseline",                        group: supervision, values: {day2night: 11.2, day2night_diff: null, dry2rain: 28.3, dry2rain_diff: null}}
      - {method: lidar_teacher_feature,       label: "LiDAR Teacher Feature Supervision",          group: supervision, values: {day2night: 14.9, day2night_diff: 3.7,  dry2rain: 29.5, dry2rain_diff: 1.2}, bold: [dry2rain_diff]}
      - {method: lidar_teacher_feature_depth, label: "LiDAR Teacher Feature + Depth Supervision",  group: supervision, values: {day2night: 17.0, day2night_diff: 5.8,  dry2rain: 29.6, dry2rain_diff: 1.3}, bold: [day2night_diff, dry2rain_diff],
         note: "both Dry -> Rain differences of this block (+1.2 and +1.3) are printed in bold"}
      - {method: no_domain_alignment,         label: "Without Domain Alignment",                   group: alignment,   values: {day2night: 7.1,  day2night_diff: null, dry2rain: 28.1, dry2rain_diff: null}}
      - {method: align_final,                 label: "Feature Alignment at Final layer",           group: alignment,   values: {day2night: 12.2, day2night_diff: 5.1,  dry2rain: 29.6, dry2rain_diff: 1.5}, bold: [dry2rain_diff]}
      - {method: align_mid_final,             label: "Feature Alignment at Mid + Final layer",     group: alignment,   values: {day2night: 17.0, day2night_diff: 9.9,  dry2rain: 29.3, dry2rain_diff: 1.2}, bold: [day2night_diff]}

  - id: detection_msds
    latex_label: tab:detection-msds
    caption: "3D object detection under modality shift + domain shift (Singapore -> Boston)"
    shift: singapore2boston
    split: target_val
    note: "Note the direction: Singapore -> Boston, the reverse of the BEV-segmentation city shift."
    columns:
      - {id: mAP, label: "mAP", metric: mAP, class: null}
      - {id: NDS, label: "NDS", metric: NDS, class: null}
    rows:
      - {method: lss,           label: "LSS",           values: {mAP: 16.0, NDS: 20.3}}
      - {method: monodistill,   label: "MonoDistill",   values: {mAP: 16.5, NDS: 21.9}}
      - {method: depth_supv_da, label: "Depth-Supv DA", values: {mAP: 19.1, NDS: 23.5}}
      - {method: dualcross,     label: "DualCross",     values: {mAP: 22.5, NDS: 26.1}, bold: [mAP, NDS]}

  - id: detection_ms
    latex_label: tab:detection-ms
    caption: "3D object detection under modality shift only (no domain shift)"
    shift: null
    split: null
    note: >-
      No domain shift; the dataset/split is not stated (presumably nuScenes val). The text adds
      that DualCross runs 42 ms per frame vs 80 ms for MonoDistill.
    columns:
      - {id: mAP, label: "mAP", metric: mAP, class: null}
      - {id: NDS, label: "NDS", metric: NDS, class: null}
    rows:
      - {method: set2set,                label: "Set2Set",                values: {mAP: 33.1, NDS: 41.0}}
      - {method: monodistill,            label: "MonoDistill",            values: {mAP: 34.3, NDS: 41.2}}
      - {method: dualcross_efficientnet, label: "DualCross-EfficientNet", values: {mAP: 34.5, NDS: 41.5}}
      - {method: dualcross_resnet50,     label: "DualCross-ResNet50",     values: {mAP: 35.2, NDS: 42.4}, bold: [mAP, NDS]}

  - id: scale_fov
    latex_label: tab:supp-scale
    caption: "Scaling augmentation and FoV matching, nuScenes -> Lyft, vehicle IoU"
    shift: nuscenes2lyft
    split: target_val
    note: "Check marks are \\checkmark; unchecked cells are blank. with_both equals nuscenes2lyft DualCross."
    flag_columns:
      - {id: scaling_aug, label: "Scaling Aug."}
      - {id: match_fov,   label: "Match FoV"}
    columns:
      - {id: vehicle, label: "Vehicle IoU", metric: iou, class: vehicle}
    rows:
      - {method: none,        label: "None",              flags: {scaling_aug: false, match_fov: false}, values: {vehicle: 23.5}}
      - {method: scaling_aug, label: "with scaling aug.", flags: {scaling_aug: true,  match_fov: false}, values: {vehicle: 23.8}}
      - {method: with_both,   label: "with both",         flags: {scaling_aug: true,  match_fov: true},  values: {vehicle: 24.4}}

  - id: separate_tasks
    latex_label: tab:supp-separate
    caption: "Depth estimation (CEE) and semantic segmentation (vehicle IoU) alone, Day -> Night"
    shift: day2night
    split: target_val
    note: >-
      Depth: cross-entropy error against the LiDAR depth-distribution GT, lower is better; the
      "LiDAR-Teacher supervision" there is L_dp. Segmentation: vehicle IoU with a frozen pretrained
      depth model; there it is L_T. Text: depth improves by 44.9 %, segmentation by 16.7 % (relative).
    columns:
      - {id: depth_cee, label: "Depth Estimation (CEE)",      metric: cee, class: null}
      - {id: seg_iou,   label: "Semantic Segmentation (IoU)", metric: iou, class: vehicle}
    rows:
      - {method: direct_inference,     label: "Direct Inference",               values: {depth_cee: 2.56, seg_iou: 27.5}}
      - {method: adversarial_learning, label: "Adversarial Learning (AL)",      values: {depth_cee: 1.97, seg_iou: 31.8}}
      - {method: lidar_teacher_al,     label: "Lidar-Teacher Supervision + AL", values: {depth_cee: 1.41, seg_iou: 32.1}, bold: [depth_cee, seg_iou]}

  - id: naive_lidar_supervision
    latex_label: tab:supp-lidar-supp-other
    caption: "Naive LiDAR supervision under other shifts (IoU; printed differences to the LSS baseline)"
    shift: null
    split: target_val
    note: >-
      The class is not stated; the DualCross numbers equal the vehicle IoU of boston2singapore,
      dry2rain and nuscenes2lyft, so class = vehicle. The LSS baseline numbers here (17.5, 27.9,
      20.6) differ from the LSS rows of the main tables (17.6, 27.8, 19.9), and two printed
      differences do not match their numbers (20.3 - 20.6 = -0.3 but -0.2 is printed; 24.4 - 20.6
      = +3.8 but +3.9 is printed). Transcribed as printed.
    columns:
      - {id: boston2singapore,      label: "Boston -> Singapore", metric: iou,      class: vehicle, shift: boston2singapore}
      - {id: boston2singapore_diff, label: "",                    metric: iou_diff, class: vehicle, shift: boston2singapore, diff_of: boston2singapore}
      - {id: dry2rain,              label: "Dry -> Rain",         metric: iou,      class: vehicle, shift: dry2rain}
      - {id: dry2rain_diff,         label: "",                    metric: iou_diff, class: vehicle, shift: dry2rain,         diff_of: dry2rain}
      - {id: nuscenes2lyft,         label: "nuScenes -> Lyft",    metric: iou,      class: vehicle, shift: nuscenes2lyft}
      - {id: nuscenes2lyft_diff,    label: "",                    metric: iou_diff, class: vehicle, shift: nuscenes2lyft,    diff_of: nuscenes2lyft}
    rows:
      - {method: lss,                label: "LSS Baseline",                       values: {boston2singapore: 17.5, boston2singapore_diff: null, dry2rain: 27.9, dry2rain_diff: null, nuscenes2lyft: 20.6, nuscenes2lyft_diff: null}}
      - {method: naive_lidar_supv,   label: "Baseline + naïve LiDAR supervision", values: {boston2singapore: 17.5, boston2singapore_diff: -0.0, dry2rain: 28.2, dry2rain_diff: 0.3,  nuscenes2lyft: 20.3, nuscenes2lyft_diff: -0.2}}
      - {method: dualcross,          label: "DualCross (Full Model)",             values: {boston2singapore: 20.5, boston2singapore_diff: 3.0,  dry2rain: 29.6, dry2rain_diff: 1.7,  nuscenes2lyft: 24.4, nuscenes2lyft_diff: 3.9},
         bold: [boston2singapore, boston2singapore_diff, dry2rain, dry2rain_diff, nuscenes2lyft, nuscenes2lyft_diff]}

not_transcribed:
  - latex_label: fig:ablation-lidar-sweep
    what: "DualCross / Input-Fusion Teacher / Depth-Supv / LiDAR oracle vs number of LiDAR sweeps (1 to 5)"
    reason: >-
      The numbers exist only in the figure image (\includegraphics); the LaTeX has no values, so
      the oracle and per-sweep results cannot be transcribed.
  - latex_label: fig:main_results
    what: "qualitative Day -> Night BEV predictions"
    reason: "qualitative figure, no numbers"
  - latex_label: fig:supp_failure
    what: "qualitative failure cases"
    reason: "qualitative figure, no numbers"
  - latex_label: fig:teaser
    what: "teaser illustration"
    reason: "no numbers"
  - latex_label: fig:main
    what: "architecture overview"
    reason: "no numbers"

facts:
  # ---- model / complexity
  - {id: dualcross_params, value: 15, unit: M, printed: "15M", section: "Computational Complexity",
     quote: "Our total number of parameters is 15M"}
  - {id: dualcross_fps, value: 33, unit: FPS, printed: "33", section: "Computational Complexity",
     quote: "our inference time is 33 Frame-per-Second (FPS) on a V100 GPU", note: "on one V100"}
  - {id: training_hours, value: 20, unit: hours, printed: "20", section: "Computational Complexity",
     quote: "The training time for our model is around 20 hours on 4$\\times$V100 GPUs.", note: "on 4 x V100"}
  - {id: training_gpus, value: 4, unit: V100 GPUs, printed: "4", section: "Computational Complexity",
     quote: "The training time for our model is around 20 hours on 4$\\times$V100 GPUs."}
  - {id: detection_ms_per_frame_dualcross, value: 42, unit: ms, printed: "42ms", section: "appendix 3D Detection",
     quote: "our model still runs 42ms per frame during inference, faster than MonoDistill which runs 80ms per frame"}
  - {id: detection_ms_per_frame_monodistill, value: 80, unit: ms, printed: "80ms", section: "appendix 3D Detection",
     quote: "our model still runs 42ms per frame during inference, faster than MonoDistill which runs 80ms per frame"}
  - {id: detection_ms_resnet50_gain, value: 1, unit: "% (mAP and NDS, vs MonoDistill)", printed: "1\\%", section: "appendix 3D Detection",
     quote: "we can achieve more than 1\\% improvement in mAP and NDS metrics",
     note: "table detection_ms shows +0.9 mAP (35.2 vs 34.3) and +1.2 NDS (42.4 vs 41.2)"}
  # ---- training schedule and optimisation
  - {id: teacher_steps, value: 50000, unit: steps, printed: "$50$K", section: "Implementation Details",
     quote: "for $50$K steps for the teacher model, and $200$K for the student model"}
  - {id: student_steps, value: 200000, unit: steps, printed: "$200$K", section: "Implementation Details",
     quote: "for $50$K steps for the teacher model, and $200$K for the student model"}
  - {id: progressive_city_steps, value: 100000, unit: steps, printed: "$100K$", section: "Dealing with Mixed Domain Shift",
     quote: "we first perform adaptation with city-wise data for $100K$ steps, and then train the model on the full target domain dataset for another $150K$ steps"}
  - {id: progressive_full_target_steps, value: 150000, unit: steps, printed: "$150K$", section: "Dealing with Mixed Domain Shift",
     quote: "we first perform adaptation with city-wise data for $100K$ steps, and then train the model on the full target domain dataset for another $150K$ steps"}
  - {id: learning_rate, value: 0.001, unit: "", printed: "$0.001$", section: "Implementation Details",
     quote: "Adam~\\cite{kb14adam} optimizer with learning rate $0.001$ and weight decay 1$e$-7", note: "Adam"}
  - {id: weight_decay, value: 1.0e-7, unit: "", printed: "1$e$-7", section: "Implementation Details",
     quote: "Adam~\\cite{kb14adam} optimizer with learning rate $0.001$ and weight decay 1$e$-7"}
  - {id: lambda_t, value: 1.0, unit: "", printed: "\\lambda_{\\mathrm{T}}=1.0", section: "Implementation Details",
     quote: "$\\lambda_{\\mathrm{T}}=1.0, \\lambda_\\mathrm{dp}=0.05, \\lambda_\\mathrm{D_1}=0.1, \\lambda_\\mathrm{D_2}=0.01$"}
  - {id: lambda_dp, value: 0.05, unit: "", printed: "\\lambda_\\mathrm{dp}=0.05", section: "Implementation Details",
     quote: "$\\lambda_{\\mathrm{T}}=1.0, \\lambda_\\mathrm{dp}=0.05, \\lambda_\\mathrm{D_1}=0.1, \\lambda_\\mathrm{D_2}=0.01$"}
  - {id: lambda_d1, value: 0.1, unit: "", printed: "\\lambda_\\mathrm{D_1}=0.1", section: "Implementation Details",
     quote: "$\\lambda_{\\mathrm{T}}=1.0, \\lambda_\\mathrm{dp}=0.05, \\lambda_\\mathrm{D_1}=0.1, \\lambda_\\mathrm{D_2}=0.01$",
     note: "The same paragraph says D_1 sits on EfficientNet (image encoder) and D_2 on ResNet (BEV decoder), while Sec. Cross-Domain Adaptation says D_1 is at the BEV decoder and D_2 at the image encoder; which lambda belongs to which layer is therefore ambiguous."}
  - {id: lambda_d2, value: 0.01, unit: "", printed: "\\lambda_\\mathrm{D_2}=0.01", section: "Implementation Details",
     quote: "$\\lambda_{\\mathrm{T}}=1.0, \\lambda_\\mathrm{dp}=0.05, \\lambda_\\mathrm{D_1}=0.1, \\lambda_\\mathrm{D_2}=0.01$"}
  # ---- input / output geometry
  - {id: image_downsample, value: 8, unit: x, printed: "$8\\times$", section: "Implementation Details",
     quote: "from the $8\\times$ down-sampled feature map"}
  - {id: input_height, value: 128, unit: px, printed: "128", section: "Implementation Details",
     quote: "we resize and crop input images to size $128 \\times 352$"}
  - {id: input_width, value: 352, unit: px, printed: "352", section: "Implementation Details",
     quote: "we resize and crop input images to size $128 \\times 352$"}
  - {id: bev_range_m, value: 100, unit: m, printed: "100", section: "Implementation Details",
     quote: "we consider a $100 \\text { meters} \\times 100 \\text { meters}$ range centered at the ego-vehicle"}
  - {id: bev_grid_m, value: 0.5, unit: m, printed: "0.5", section: "Implementation Details",
     quote: "with the grid size set to be $0.5 \\text { meters} \\times 0.5 \\text { meters}$"}
  - {id: depth_bin_m, value: 1.0, unit: m, printed: "1.0", section: "Implementation Details",
     quote: "The depth bin is set to be $1.0 \\text { meter}$ between $4.0 \\text { meters}$ and $45.0 \\text{ meters}$ range."}
  - {id: depth_min_m, value: 4.0, unit: m, printed: "4.0", section: "Implementation Details",
     quote: "The depth bin is set to be $1.0 \\text { meter}$ between $4.0 \\text { meters}$ and $45.0 \\text{ meters}$ range."}
  - {id: depth_max_m, value: 45.0, unit: m, printed: "45.0", section: "Implementation Details",
     quote: "The depth bin is set to be $1.0 \\text { meter}$ between $4.0 \\text { meters}$ and $45.0 \\text{ meters}$ range."}
  - {id: lidar_sweeps_max, value: 5, unit: sweeps, printed: "5", section: "LiDAR Density & Comparison with Oracle Model",
     quote: "grouping continuous scans of LiDAR point clouds (from 1 to 5) into a single unit"}
  # ---- numbers quoted from tables in the text
  - {id: naive_lidar_drop_day2night, value: -0.3, unit: "IoU points", printed: "0.3", section: "Analysis and Ablation Study",
     quote: "the result decreases by 0.3", note: "ablation_modules baseline_ls"}
  - {id: depth_cee_relative_gain, value: 44.9, unit: "%", printed: "44.9", section: "appendix Ablation in Semantic Segmentation and Depth Prediction",
     quote: "our method significantly improves the depth estimation metrics by 44.9\\%",
     note: "separate_tasks: (2.56 - 1.41) / 2.56 = 44.9 %"}
  - {id: seg_iou_relative_gain, value: 16.7, unit: "%", printed: "16.7", section: "appendix Ablation in Semantic Segmentation and Depth Prediction",
     quote: "improves the baseline method by 16.7\\%",
     note: "separate_tasks: (32.1 - 27.5) / 27.5 = 16.7 %"}
  # ---- dataset splits (appendix A)
  - {id: boston_scenes, value: 467, unit: scenes, printed: "467", section: "appendix Dataset Details",
     quote: "The Boston part of data has 467 scenes in total, which is separated into 350 scenes for training and 117 scenes for validation."}
  - {id: boston_train_scenes, value: 350, unit: scenes, printed: "350", section: "appendix Dataset Details",
     quote: "The Boston part of data has 467 scenes in total, which is separated into 350 scenes for training and 117 scenes for validation."}
  - {id: boston_val_scenes, value: 117, unit: scenes, printed: "117", section: "appendix Dataset Details",
     quote: "The Boston part of data has 467 scenes in total, which is separated into 350 scenes for training and 117 scenes for validation."}
  - {id: singapore_scenes, value: 383, unit: scenes, printed: "383", section: "appendix Dataset Details",
     quote: "the Singapore part of data has 383 scenes in total, which is separated into 287 scenes for training and 96 scenes for validation."}
  - {id: singapore_train_scenes, value: 287, unit: scenes, printed: "287", section: "appendix Dataset Details",
     quote: "the Singapore part of data has 383 scenes in total, which is separated into 287 scenes for training and 96 scenes for validation."}
  - {id: singapore_val_scenes, value: 96, unit: scenes, printed: "96", section: "appendix Dataset Details",
     quote: "the Singapore part of data has 383 scenes in total, which is separated into 287 scenes for training and 96 scenes for validation."}
  - {id: day_train_scenes, value: 751, unit: scenes, printed: "751", section: "appendix Dataset Details",
     quote: "The day split has 751 scenes which are all used for training."}
  - {id: night_scenes, value: 99, unit: scenes, printed: "99", section: "appendix Dataset Details",
     quote: "the night part has 99 scenes in total, which is separated into 74 scenes for training and 25 scenes for validation."}
  - {id: night_train_scenes, value: 74, unit: scenes, printed: "74", section: "appendix Dataset Details",
     quote: "the night part has 99 scenes in total, which is separated into 74 scenes for training and 25 scenes for validation."}
  - {id: night_val_scenes, value: 25, unit: scenes, printed: "25", section: "appendix Dataset Details",
     quote: "the night part has 99 scenes in total, which is separated into 74 scenes for training and 25 scenes for validation."}
  - {id: dry_train_scenes, value: 685, unit: scenes, printed: "685", section: "appendix Dataset Details",
     quote: "The dry split has 685 scenes which are all used for training."}
  - {id: rain_scenes, value: 165, unit: scenes, printed: "165", section: "appendix Dataset Details",
     quote: "the rain part of data has 165 scenes in total, which is separated into 124 scenes for training and 41 scenes for validation."}
  - {id: rain_train_scenes, value: 124, unit: scenes, printed: "124", section: "appendix Dataset Details",
     quote: "the rain part of data has 165 scenes in total, which is separated into 124 scenes for training and 41 scenes for validation."}
  - {id: rain_val_scenes, value: 41, unit: scenes, printed: "41", section: "appendix Dataset Details",
     quote: "the rain part of data has 165 scenes in total, which is separated into 124 scenes for training and 41 scenes for validation."}
  - {id: nuscenes_train_scenes, value: 700, unit: scenes, printed: "700", section: "appendix Dataset Details",
     quote: "we use the original train and validation split, which has 700 scenes and 150 scenes, respectively."}
  - {id: nuscenes_val_scenes, value: 150, unit: scenes, printed: "150", section: "appendix Dataset Details",
     quote: "we use the original train and validation split, which has 700 scenes and 150 scenes, respectively."}
  - {id: lyft_train_scenes, value: 132, unit: scenes, printed: "132", section: "appendix Dataset Details",
     quote: "The Lyft dataset does not have an original split, so we sub-sample 132 scenes for training and 48 scenes for validation."}
  - {id: lyft_val_scenes, value: 48, unit: scenes, printed: "48", section: "appendix Dataset Details",
     quote: "The Lyft dataset does not have an original split, so we sub-sample 132 scenes for training and 48 scenes for validation."}
  - {id: nuscenes_cameras, value: 6, unit: cameras, printed: "six", section: "Datasets and Domain Settings",
     quote: "We use all six cameras provided by the nuScenes dataset."}
