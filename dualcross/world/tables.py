"""The 13 nuScenes v1.0 tables (the Lyft format uses the same tables), built record by record.

Tokens are deterministic 32-hex strings (md5 of a name), so one seed gives byte-identical tables.
"""
from __future__ import annotations

import hashlib
import json
from pathlib import Path

TABLES = ("category", "attribute", "visibility", "instance", "sensor", "calibrated_sensor", "ego_pose",
          "log", "scene", "sample", "sample_data", "sample_annotation", "map")

NUSCENES_CATEGORIES = (
    ("animal", "All animals, e.g. cats, rats, dogs, deer, birds."),
    ("human.pedestrian.adult", "Adult subcategory."),
    ("human.pedestrian.child", "Child subcategory."),
    ("human.pedestrian.construction_worker", "Construction worker"),
    ("human.pedestrian.personal_mobility", "A small electric or self-propelled vehicle."),
    ("human.pedestrian.police_officer", "Police officer."),
    ("human.pedestrian.stroller", "Strollers."),
    ("human.pedestrian.wheelchair", "Wheelchairs."),
    ("movable_object.barrier", "Temporary road barrier placed in the scene."),
    ("movable_object.debris", "Movable object that is left on the driveable surface."),
    ("movable_object.pushable_pullable", "Objects that a pedestrian may push or pull."),
    ("movable_object.trafficcone", "All types of traffic cone."),
    ("static_object.bicycle_rack", "Area or device intended to park or secure the bicycles."),
    ("vehicle.bicycle", "Human or electric powered 2-wheeled vehicle designed to travel at lower speeds."),
    ("vehicle.bus.bendy", "Bendy bus subcategory."),
    ("vehicle.bus.rigid", "Rigid bus subcategory."),
    ("vehicle.car", "Vehicle designed primarily for personal use."),
    ("vehicle.construction", "Vehicles primarily designed for construction."),
    ("vehicle.emergency.ambulance", "All types of ambulances."),
    ("vehicle.emergency.police", "All types of police vehicles."),
    ("vehicle.motorcycle", "Gasoline or electric powered 2-wheeled vehicle."),
    ("vehicle.trailer", "Any vehicle trailer."),
    ("vehicle.truck", "Vehicles primarily designed to haul cargo."),
)
# Lyft's categories and the nuScenes category each synthetic object maps to.
LYFT_CATEGORIES = ("car", "truck", "bus", "other_vehicle", "motorcycle", "bicycle", "emergency_vehicle",
                   "pedestrian", "animal")
NUSCENES_TO_LYFT = {"vehicle.car": "car", "vehicle.truck": "truck", "vehicle.bus.rigid": "bus",
                    "vehicle.trailer": "other_vehicle", "vehicle.construction": "other_vehicle",
                    "vehicle.motorcycle": "motorcycle", "vehicle.bicycle": "bicycle",
                    "human.pedestrian.adult": "pedestrian"}
NUSCENES_ATTRIBUTES = ("vehicle.moving", "vehicle.stopped", "vehicle.parked", "cycle.with_rider",
                       "cycle.without_rider", "pedestrian.sitting_lying_down", "pedestrian.standing",
                       "pedestrian.moving")
LYFT_ATTRIBUTES = ("object_action_driving_straight_forward", "object_action_parked", "object_action_stopped",
                   "object_action_walking", "object_action_standing")
VISIBILITY = (("1", "v0-40"), ("2", "v40-60"), ("3", "v60-80"), ("4", "v80-100"))


def token(*parts) -> str:
    return hashlib.md5("/".join(str(p) for p in parts).encode()).hexdigest()


def visibility_token(fraction: float) -> str:
    """nuScenes visibility bins of the fraction of an object visible in the cameras."""
    for (tok, _), upper in zip(VISIBILITY, (0.4, 0.6, 0.8, 1.01)):
        if fraction < upper:
            return tok
    return "4"


class TableBuilder:
    """Accumulates table records; ``write`` dumps one JSON list per table."""

    def __init__(self, dataset: str, namespace: str):
        self.dataset = dataset
        self.ns = namespace
        self.tables: dict[str, list[dict]] = {name: [] for name in TABLES}
        self.category_token: dict[str, str] = {}
        self.attribute_token: dict[str, str] = {}
        if dataset == "nuscenes":
            for name, desc in NUSCENES_CATEGORIES:
                self._category(name, desc)
            for name in NUSCENES_ATTRIBUTES:
                self._attribute(name)
        else:
            for name in LYFT_CATEGORIES:
                self._category(name, "")
            for name in LYFT_ATTRIBUTES:
                self._attribute(name)
        for tok, level in VISIBILITY:
            self.tables["visibility"].append({"token": tok, "level": level,
                                              "description": f"visibility of whole object is between {level[1:]}%"})
        self.sensor_token: dict[str, str] = {}

    def _category(self, name, desc):
        tok = token(self.ns, "category", name)
        self.category_token[name] = tok
        self.tables["category"].append({"token": tok, "name": name, "description": desc})

    def _attribute(self, name):
        tok = token(self.ns, "attribute", name)
        self.attribute_token[name] = tok
        self.tables["attribute"].append({"token": tok, "name": name, "description": name.replace("_", " ")})

    def sensor(self, channel: str, modality: str) -> str:
        if channel not in self.sensor_token:
            tok = token(self.ns, "sensor", channel)
            self.sensor_token[channel] = tok
            self.tables["sensor"].append({"token": tok, "channel": channel, "modality": modality})
        return self.sensor_token[channel]

    def category_of(self, nuscenes_category: str) -> str:
        name = nuscenes_category if self.dataset == "nuscenes" else NUSCENES_TO_LYFT[nuscenes_category]
        return self.category_token[name]

    def attribute_of(self, nuscenes_category: str, moving: bool, parked: bool) -> str:
        if self.dataset == "nuscenes":
            if nuscenes_category.startswith("human"):
                name = "pedestrian.moving" if moving else "pedestrian.standing"
            elif nuscenes_category in ("vehicle.bicycle", "vehicle.motorcycle"):
                name = "cycle.with_rider" if moving or not parked else "cycle.without_rider"
            else:
                name = "vehicle.moving" if moving else ("vehicle.parked" if parked else "vehicle.stopped")
        else:
            if nuscenes_category.startswith("human"):
                name = "object_action_walking" if moving else "object_action_standing"
            else:
                name = "object_action_driving_straight_forward" if moving else \
                    ("object_action_parked" if parked else "object_action_stopped")
        return self.attribute_token[name]

    def extend(self, records: dict[str, list[dict]]):
        for name, rows in records.items():
            self.tables[name].extend(rows)

    def write(self, folder: Path):
        folder.mkdir(parents=True, exist_ok=True)
        for name in TABLES:
            (folder / f"{name}.json").write_text(json.dumps(self.tables[name], indent=0))
