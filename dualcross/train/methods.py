"""The training methods: named entries of one table, not flags (STYLE.md practice 4).

A method says which network role it trains (``dualcross.model.factory.ROLES``), which frozen
teacher it distils from, which loss terms beyond L_GT it uses (their weights are the top-level
``lambda_*`` params; every other term has weight 0 and is never computed), whether it uses the
wide scale augmentation and whether it adapts progressively when the shift has target phases.

The entries follow the paper's tables (Sec. 4 "Baselines", Table "ablation_modules"): the DA
baselines are cumulative, Vanilla DA = Wide-range Aug. + adversarial discriminators (11.2 in both
tables), Depth-Supv DA adds L_dp, DualCross adds the LiDAR-Teacher's L_T. The Input-fusion
Teacher baseline is DualCross with its teacher replaced by the input-fusion network. ``oracle`` is
not trained: it is the LiDAR teacher evaluated on the target. Ablation variants and the
MonoLayout/OFT baselines slot in as new rows (a new ``network`` role for the latter).

Torch-free: the config validator imports this table.
"""
from __future__ import annotations

from dataclasses import dataclass
from typing import Literal

TERMS = ("T", "dp", "D1", "D2", "adv", "sf", "of", "or")
"""Loss terms beyond L_GT; the weight of term X is the top-level param ``lambda_X``. ``sf``, ``of``
and ``or`` are MonoDistill's three distillation terms (detection only, dualcross.detection.distill)."""


@dataclass(frozen=True)
class Method:
    name: str
    kind: Literal["teacher", "student", "evaluate_only"]
    network: Literal["student", "lidar_teacher", "input_fusion", "oft", "monolayout", "frozen_depth"]  # its role
    terms: frozenset[str] = frozenset()      # subset of TERMS
    teacher: str | None = None               # the teacher method whose run it distils from
    wide_aug: bool = False                   # params.wide_aug.resize_lim instead of data.augment's
    progressive: bool = False                # walk the shift's target phases (boston2singapore)
    evaluates: str | None = None             # evaluate_only: the method whose run is evaluated
    target_forward: bool = False             # a target batch through the network every step even
                                             # without a domain term (bn_adapt)
    trains_on: Literal["source", "target"] = "source"   # whose labelled train split L_GT uses
    depth_target: str | None = None          # the L_dp target distribution when not data.depth_distribution
                                             # (the depth-GT ablation; the teacher keeps its input)
    distill: Literal["feature", "logits"] = "feature"   # L_T on the BEV feature or on the BEV logits
    fov_match: bool | None = None            # False: no FoV matching on cross-dataset shifts for this
                                             # method (training and evaluation); None: data.fov_match
    detection_only: bool = False             # a detection baseline (stages train_det / evaluate_det only)
    depth_net: str | None = None             # the teacher-stage method whose trained depth the network lifts
                                             # with, frozen (network "frozen_depth": the separate-tasks table)
    seg_loss: bool = True                    # False: no L_GT (depth_net, trained for depth alone)
    description: str = ""

    @property
    def uses_target(self) -> bool:
        """Whether a step needs a target batch: the domain discriminators look at it, and
        bn_adapt passes it through the network for its BatchNorm statistics."""
        return bool(self.terms & {"D1", "D2"}) or self.target_forward

    @property
    def needs_paint(self) -> bool:
        """Whether source batches need the LiDAR paint channels (input-fusion network/teacher)."""
        return self.network == "input_fusion" or self.teacher == "input_fusion"

    def weights(self, params) -> dict[str, float]:
        """{"GT": 1, "T": lambda_T or 0, ...}: the paper's weight 1 on L_GT (the official README
        used 0.1), the top-level lambda of every term the method uses, 0 for the others. A
        teacher-stage method reads no lambda: its terms weigh 1 (depth_net's L_dp is its only
        loss, and Adam does not see a constant factor on the only loss)."""
        def weight(term: str) -> float:
            return 1.0 if self.kind == "teacher" else float(getattr(params, f"lambda_{term}"))
        return {"GT": 1.0 if self.seg_loss else 0.0, **{t: weight(t) if t in self.terms else 0.0 for t in TERMS}}

    def param_keys(self) -> list[str]:
        """The dotted params keys a training stage of this method reads (for dvc.yaml ``params``);
        profile overrides of those sections are ``profiles.<profile>.<section>``."""
        if self.kind == "evaluate_only":
            return ["profile"]                               # only tags: it points at a teacher run
        keys = ["profile", "model", "train", "data", "grid", "labels.classes", "source.dataset",
                "tracking"]
        if self.kind != "teacher":
            keys += [f"lambda_{t}" for t in TERMS if t in self.terms]
        return keys + (["wide_aug"] if self.wide_aug else [])


_DA = frozenset({"D1", "D2"})
METHODS: dict[str, Method] = {m.name: m for m in (
    Method("lidar_teacher", "teacher", "lidar_teacher", wide_aug=True,
           description="LiDAR-Teacher: camera features lifted with the LiDAR depth distribution; "
                       "source only, L_GT only. Wide augmentation, because it distils on the "
                       "students' (wide-augmented) source batches."),
    Method("input_fusion", "teacher", "input_fusion", wide_aug=True,
           description="Input-fusion teacher: LiDAR (x, y, z) painted into the pixels as three more "
                       "input channels; source only, L_GT only."),
    Method("depth_net", "teacher", "student", frozenset({"dp"}), wide_aug=True, seg_loss=False,
           description="Depth network: the camera student's encoder trained for depth alone (L_dp against the "
                       "LiDAR distribution, no L_GT) on source; the frozen depth of the separate-tasks table's "
                       "segmentation rows. Wide augmentation, as the students it serves."),
    Method("lss", "student", "student", description="LSS, source only, the data.augment scales."),
    Method("oft", "student", "oft",
           description="OFT (Roddick et al. 2018): image features averaged over each voxel's image footprint "
                       "(integral image), every camera, height collapsed; source only (dualcross.model.oft)."),
    Method("monolayout", "student", "monolayout", frozenset({"adv"}),
           description="MonoLayout (Mani et al. 2020): a learned top-down layout per camera, put into the ego "
                       "grid with the extrinsics, and its adversarial layout prior L_adv; source only "
                       "(dualcross.model.monolayout)."),
    Method("lss_dp", "student", "student", frozenset({"dp"}),
           description="LSS + L_dp: naive LiDAR depth supervision, source only, no alignment "
                       "(the paper's Table 'LiDAR supervision' row; the data.augment scales, as LSS)."),
    Method("wide_aug", "student", "student", wide_aug=True,
           description="LSS with the wide random-scale range (params.wide_aug)."),
    Method("vanilla_da", "student", "student", _DA, wide_aug=True,
           description="DA-Faster-style adversarial alignment: D1 (BEV) and D2 (image), no LiDAR."),
    Method("progressive_da", "student", "student", _DA, wide_aug=True, progressive=True,
           description="Vanilla DA walking the target phases on mixed shifts (Singapore-day, then all "
                       "Singapore; train.phase_steps); equal to vanilla_da where a shift has no phases."),
    Method("depth_supv_da", "student", "student", _DA | {"dp"}, wide_aug=True,
           description="Vanilla DA + LiDAR depth supervision L_dp."),
    Method("input_fusion_teacher", "student", "student", _DA | {"dp", "T"}, teacher="input_fusion",
           wide_aug=True, description="DualCross with the input-fusion teacher."),
    Method("dualcross", "student", "student", _DA | {"dp", "T"}, teacher="lidar_teacher",
           wide_aug=True, progressive=True,
           description="DualCross: L_GT + L_T + L_dp + L_D1 + L_D2, progressive on mixed shifts."),
    # The depth-GT ablation (paper appendix, depth supervision table): DualCross with another L_dp
    # target; the LiDAR teacher (and its input on the student's batches) keeps data.depth_distribution.
    *(Method(f"dualcross_dp_{kind}", "student", "student", _DA | {"dp", "T"}, teacher="lidar_teacher",
             wide_aug=True, progressive=True, depth_target=kind,
             description=f"DualCross with the {label} as L_dp target (the teacher's input unchanged)")
      for kind, label in (("majority", "majority-voted depth bin"), ("random", "bin of a randomly selected point"),
                          ("softmax", "softmax of the point numbers"))),
    # The teacher-signal ablation: soft labels (the teacher's BEV probabilities) instead of features.
    Method("dualcross_soft_label", "student", "student", _DA | {"dp", "T"}, teacher="lidar_teacher",
           wide_aug=True, progressive=True, distill="logits",
           description="DualCross distilling the teacher's BEV logits (soft labels: BCE against its "
                       "probabilities) instead of its BEV feature"),
    # The alignment-place and supervision ablation (paper appendix, different domain gaps): DualCross
    # without L_dp, without any domain alignment, and with the final-layer (BEV, D1) alignment only.
    Method("dualcross_no_dp", "student", "student", _DA | {"T"}, teacher="lidar_teacher", wide_aug=True,
           progressive=True, description="DualCross without L_dp: teacher feature supervision + D1 + D2"),
    Method("dualcross_no_da", "student", "student", frozenset({"T", "dp"}), teacher="lidar_teacher",
           wide_aug=True, progressive=True, description="DualCross without domain alignment: L_T + L_dp"),
    Method("dualcross_d1", "student", "student", frozenset({"T", "dp", "D1"}), teacher="lidar_teacher",
           wide_aug=True, progressive=True,
           description="DualCross with the final-layer (BEV feature, D1) alignment only, no D2"),
    # The scale ablation (paper appendix, nuScenes -> Lyft): DualCross without the wide scaling
    # augmentation and FoV matching, and with the scaling augmentation but no FoV matching.
    Method("dualcross_no_scale_fov", "student", "student", _DA | {"dp", "T"}, teacher="lidar_teacher",
           progressive=True, fov_match=False,
           description="DualCross without scaling augmentation (data.augment's scales) and without FoV matching"),
    Method("dualcross_no_fov", "student", "student", _DA | {"dp", "T"}, teacher="lidar_teacher", wide_aug=True,
           progressive=True, fov_match=False, description="DualCross with scaling augmentation, without FoV matching"),
    # The detection tables' MonoDistill (Chong et al. 2022), extended to six cameras as the DualCross
    # paper did: the camera detector distils the LiDAR teacher detector's BEV feature and responses.
    Method("monodistill", "student", "student", frozenset({"sf", "of", "or"}), teacher="lidar_teacher",
           detection_only=True,
           description="MonoDistill: the camera detector distils the LiDAR-input detector (the LiDAR teacher "
                       "with the detection head) by scene-level affinity (L_sf), object-level feature (L_of) "
                       "and object-level response (L_or) distillation on the BEV feature; source only"),
    # The separate-tasks table's segmentation column (paper appendix): the depth is a pretrained
    # depth network's (depth_net), frozen, so only what the network does after depth differs
    # between the rows. All three use the wide augmentation (so they differ only in the named
    # terms) and none is progressive (the table is day->night, which has no target phases).
    Method("frozen_depth_lss", "student", "frozen_depth", depth_net="depth_net", wide_aug=True,
           description="Separate tasks, direct inference: source-only segmentation on the frozen depth of "
                       "depth_net (its own encoder gives only the context features)"),
    Method("frozen_depth_da", "student", "frozen_depth", _DA, depth_net="depth_net", wide_aug=True,
           description="Separate tasks, adversarial learning: frozen_depth_lss + D1 + D2"),
    Method("frozen_depth_dualcross", "student", "frozen_depth", _DA | {"T"}, teacher="lidar_teacher",
           depth_net="depth_net", wide_aug=True,
           description="Separate tasks, LiDAR-teacher supervision + adversarial learning: frozen_depth_da + L_T "
                       "(the teacher's BEV feature); no L_dp, the depth being frozen"),
    Method("bn_adapt", "student", "student", wide_aug=True, target_forward=True,
           description="Control: Wide-range Aug. + target batches through the network in train mode "
                       "(BatchNorm statistics adapt), no domain loss."),
    Method("target_supervised", "student", "student", trains_on="target",
           description="Control: the camera student (LSS recipe) trained on the target's labelled "
                       "train split; the camera-only upper bound."),
    Method("lidar_teacher_on_target", "evaluate_only", "lidar_teacher", evaluates="lidar_teacher",
           description="The source-trained LiDAR teacher evaluated on the target with target LiDAR "
                       "(the paper's 'oracle'); not an upper bound for camera students."),
)}


def get_method(name: str) -> Method:
    """The method called ``name``; raises ValueError naming the known ones."""
    try:
        return METHODS[name]
    except KeyError:
        raise ValueError(f"unknown method {name!r}; known methods: {', '.join(sorted(METHODS))}") from None


def main() -> int:
    """Print every method's params keys (what dvc.yaml's ``params:`` of its stage lists)."""
    for method in METHODS.values():
        print(f"{method.name:22s} {method.kind:14s} {' '.join(method.param_keys())}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
