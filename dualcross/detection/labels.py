"""Detection labels: a sample's ground-truth boxes in the sample ego frame.

The boxes come from the same ``sample_annotation`` records as the BEV segmentation labels
(dualcross.data.labels), read through the devkit (``get_box``, ``box_velocity``) and moved into
the *sample ego frame*: the ego pose of the key-frame LIDAR_TOP sample_data, the pose the
devkit's detection evaluation measures distances from (``add_center_dist``).

Classes are the ten nuScenes detection classes. A nuScenes category is mapped with the devkit's
own ``category_to_detection_name`` (so ``vehicle.emergency.*``, ``human.pedestrian.stroller`` and
the like have no class, exactly as in the devkit's evaluation). A Lyft category is mapped with
LYFT_TO_DETECTION below; Lyft's ``other_vehicle`` lumps trailers, construction vehicles and
others, so it has no class.

Each box keeps ``num_pts`` (LiDAR + radar points, as the devkit sums them): the devkit drops
ground-truth boxes with no points from the evaluation, so ``evaluable`` says which boxes it scores.
"""
from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
from pyquaternion import Quaternion

from dualcross.data.devkit import DriveData
from dualcross.geometry import quaternion_yaw

from dualcross.detection.classes import DETECTION_CLASSES  # noqa: F401  (re-exported)
# Lyft category -> nuScenes detection class (None: not a detection class).
LYFT_TO_DETECTION = {"car": "car", "truck": "truck", "bus": "bus", "motorcycle": "motorcycle",
                     "bicycle": "bicycle", "pedestrian": "pedestrian", "other_vehicle": None,
                     "emergency_vehicle": None, "animal": None}


def detection_name(kind: str, category: str) -> str | None:
    """The nuScenes detection class of a category of dataset ``kind`` ('nuscenes' or 'lyft')."""
    if kind == "nuscenes":
        from nuscenes.eval.detection.utils import category_to_detection_name
        return category_to_detection_name(category)
    return LYFT_TO_DETECTION.get(category)


@dataclass
class DetectionLabels:
    """The detection boxes of one sample, in its ego frame (x forward, y left, z up)."""
    sample_token: str
    centre: np.ndarray                     # (N, 3) box centre, m
    size: np.ndarray                       # (N, 3) width, length, height (nuScenes order), m
    yaw: np.ndarray                        # (N,) heading about +z, rad
    velocity: np.ndarray                   # (N, 2) vx, vy, m/s; NaN where the devkit cannot estimate it
    names: list[str] = field(default_factory=list)         # detection class
    attributes: list[str] = field(default_factory=list)    # the annotation's attribute name ('' if none)
    num_pts: np.ndarray = None             # (N,) LiDAR + radar points in the box
    annotation_tokens: list[str] = field(default_factory=list)

    def __len__(self) -> int:
        return len(self.names)

    @property
    def evaluable(self) -> np.ndarray:
        """(N,) bool: boxes the devkit's evaluation keeps as ground truth (points > 0; its range
        filter is applied by the evaluation itself)."""
        return self.num_pts > 0

    def take(self, keep: np.ndarray) -> "DetectionLabels":
        idx = np.nonzero(np.asarray(keep, bool))[0]
        return DetectionLabels(self.sample_token, self.centre[idx], self.size[idx], self.yaw[idx],
                               self.velocity[idx], [self.names[i] for i in idx],
                               [self.attributes[i] for i in idx], self.num_pts[idx],
                               [self.annotation_tokens[i] for i in idx])


def sample_labels(data: DriveData, sample_token: str) -> DetectionLabels:
    """The detection boxes of a sample (every annotation with a detection class)."""
    db = data.db
    ego = data.global_T_ego(sample_token)
    translation, rotation = ego[:3, 3], Quaternion(matrix=ego[:3, :3])
    centre, size, yaw, velocity, names, attrs, pts, toks = [], [], [], [], [], [], [], []
    for tok in db.get("sample", sample_token)["anns"]:
        ann = db.get("sample_annotation", tok)
        name = detection_name(data.kind, ann["category_name"])
        if name is None:
            continue
        box = db.get_box(tok)
        box.translate(-translation)
        box.rotate(rotation.inverse)
        v_global = db.box_velocity(tok)
        v = np.full(3, np.nan) if np.isnan(v_global).any() else rotation.inverse.rotate(v_global)
        centre.append(box.center)
        size.append(box.wlh)
        yaw.append(quaternion_yaw(box.orientation))
        velocity.append(v[:2])
        names.append(name)
        attrs.append(db.get("attribute", ann["attribute_tokens"][0])["name"] if ann["attribute_tokens"] else "")
        pts.append(int(ann.get("num_lidar_pts", 0)) + int(ann.get("num_radar_pts", 0)))
        toks.append(tok)
    return DetectionLabels(sample_token, np.asarray(centre, float).reshape(-1, 3),
                           np.asarray(size, float).reshape(-1, 3), np.asarray(yaw, float),
                           np.asarray(velocity, float).reshape(-1, 2), names, attrs,
                           np.asarray(pts, int), toks)
