"""Ego-frame boxes -> a nuScenes detection submission (the devkit's result format).

A submission is ``{"meta": {...}, "results": {sample_token: [box, ...]}}`` with every box in the
global frame: ``translation`` (m), ``size`` (w, l, h), ``rotation`` (quaternion w, x, y, z),
``velocity`` (vx, vy, m/s), ``detection_name``, ``detection_score`` (a float) and
``attribute_name``. Boxes are predicted in the sample ego frame (the ego pose of the key-frame
LIDAR_TOP sample_data, dualcross.geometry); ``global_T_ego`` of that pose takes them to the
global frame.

When no attribute is predicted, a box gets DEFAULT_ATTRIBUTE of its class (the usual choice of
nuScenes camera detectors: cars, trucks, trailers and construction vehicles parked, buses and
pedestrians moving, two-wheelers without rider). A velocity that is not finite is written as 0
(the devkit's ground truth has NaN where it cannot estimate one, and then ignores the error), so
the file is strict JSON.
"""
from __future__ import annotations

import json
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from pyquaternion import Quaternion

from dualcross.detection.labels import DETECTION_CLASSES, DetectionLabels
from dualcross.geometry import yaw_quaternion

DEFAULT_ATTRIBUTE = {"car": "vehicle.parked", "truck": "vehicle.parked", "bus": "vehicle.moving",
                     "trailer": "vehicle.parked", "construction_vehicle": "vehicle.parked",
                     "pedestrian": "pedestrian.moving", "motorcycle": "cycle.without_rider",
                     "bicycle": "cycle.without_rider", "traffic_cone": "", "barrier": ""}
CAMERA_META = {"use_camera": True, "use_lidar": False, "use_radar": False, "use_map": False,
               "use_external": False}


@dataclass
class EgoBox:
    """One detected box in the sample ego frame."""
    centre: tuple[float, float, float]
    size: tuple[float, float, float]          # w, l, h
    yaw: float
    velocity: tuple[float, float]
    name: str
    score: float
    attribute: str | None = None              # None: DEFAULT_ATTRIBUTE of the class


def boxes_of_labels(labels: DetectionLabels, score: float = 1.0, attributes: bool = True) -> list[EgoBox]:
    """Labels as detections (the ground truth as a submission), with their own attributes or not."""
    return [EgoBox(tuple(labels.centre[i]), tuple(labels.size[i]), float(labels.yaw[i]),
                   tuple(labels.velocity[i]), labels.names[i], score,
                   labels.attributes[i] if attributes else None) for i in range(len(labels))]


def to_global(box: EgoBox, sample_token: str, global_T_ego: np.ndarray) -> dict:
    """A submission record of one ego-frame box."""
    if box.name not in DETECTION_CLASSES:
        raise ValueError(f"{box.name!r} is not a nuScenes detection class ({', '.join(DETECTION_CLASSES)})")
    rot = Quaternion(matrix=global_T_ego[:3, :3])
    centre = global_T_ego[:3, :3] @ np.asarray(box.centre, float) + global_T_ego[:3, 3]
    velocity = global_T_ego[:3, :3] @ np.array([box.velocity[0], box.velocity[1], 0.0], float)
    if not np.all(np.isfinite(velocity)):
        velocity = np.zeros(3)
    q = rot * yaw_quaternion(box.yaw)
    return {"sample_token": sample_token,
            "translation": [float(x) for x in centre],
            "size": [float(x) for x in box.size],
            "rotation": [float(x) for x in q.elements],
            "velocity": [float(velocity[0]), float(velocity[1])],
            "detection_name": box.name,
            "detection_score": float(box.score),
            "attribute_name": DEFAULT_ATTRIBUTE[box.name] if box.attribute is None else box.attribute}


def make_submission(boxes: dict[str, list[EgoBox]], poses: dict[str, np.ndarray],
                    meta: dict | None = None) -> dict:
    """The submission of ego-frame boxes per sample token; ``poses[token]`` is the sample's
    ``global_T_ego`` (DriveData.global_T_ego). A sample without boxes gets an empty list: the
    devkit wants every evaluated sample in the results."""
    results = {tok: [to_global(b, tok, poses[tok]) for b in items] for tok, items in boxes.items()}
    return {"meta": dict(CAMERA_META if meta is None else meta), "results": results}


def write_submission(submission: dict, path: Path) -> Path:
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(json.dumps(submission, allow_nan=False))
    return path
