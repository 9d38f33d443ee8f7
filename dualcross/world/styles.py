"""City and rig styles of the synthetic world, and how a knob's severity blends them.

A *style* is a bundle of numbers. The Singapore-like style is the Boston-like one moved by
``world.city.severity`` (0: identical looks, only the traffic side differs; 1: the calibrated
difference). The same holds for the Lyft-like rig versus the nuScenes-like rig (``world.rig``).
"""
from __future__ import annotations

from dataclasses import dataclass, fields, replace



@dataclass(frozen=True)
class CityStyle:
    left_hand_traffic: bool
    lane_width: float                 # m
    lanes_per_direction: tuple[int, ...]   # choices
    shoulder: float                   # m of parking strip on each side
    sidewalk: float                   # m
    block_spacing: tuple[float, float]     # m between parallel roads
    curve_amplitude: float            # m, max sinusoidal bend of a road
    road_divider_rgb: tuple[float, float, float]
    lane_divider_rgb: tuple[float, float, float]
    dash: tuple[float, float]         # lane-divider dash and gap length, m
    asphalt_rgb: tuple[float, float, float]
    sidewalk_rgb: tuple[float, float, float]
    ground_rgb: tuple[float, float, float]
    building_rgbs: tuple[tuple[float, float, float], ...]
    building_height: tuple[float, float]   # m
    building_gap: tuple[float, float]      # m between buildings along a street
    tree_spacing: float               # m between tree slots along a sidewalk
    tree_probability: float
    tree_size: tuple[float, float]    # canopy edge length, m
    vehicle_rgbs: tuple[tuple[float, float, float], ...]
    vehicle_mix: tuple[tuple[str, float], ...]   # (category, weight)
    vehicle_scale: float              # size multiplier of cars
    sky_rgb: tuple[float, float, float]
    haze: float                       # visibility falloff, 1/m


BOSTON = CityStyle(
    left_hand_traffic=False, lane_width=3.6, lanes_per_direction=(1, 1, 2), shoulder=2.4,
    sidewalk=3.0, block_spacing=(110.0, 150.0), curve_amplitude=12.0,
    road_divider_rgb=(0.85, 0.68, 0.10), lane_divider_rgb=(0.92, 0.92, 0.90), dash=(3.0, 6.0),
    asphalt_rgb=(0.30, 0.30, 0.31), sidewalk_rgb=(0.62, 0.60, 0.57), ground_rgb=(0.36, 0.40, 0.25),
    building_rgbs=((0.52, 0.26, 0.20), (0.60, 0.34, 0.25), (0.45, 0.40, 0.36), (0.35, 0.22, 0.18)),
    building_height=(9.0, 30.0), building_gap=(0.0, 3.0), tree_spacing=22.0, tree_probability=0.35,
    tree_size=(3.0, 4.5),
    vehicle_rgbs=((0.08, 0.08, 0.09), (0.85, 0.85, 0.86), (0.45, 0.46, 0.48), (0.20, 0.22, 0.35),
                  (0.50, 0.08, 0.08), (0.70, 0.70, 0.72)),
    vehicle_mix=(("vehicle.car", 0.70), ("vehicle.truck", 0.12), ("vehicle.bus.rigid", 0.04),
                 ("vehicle.trailer", 0.03), ("vehicle.motorcycle", 0.04), ("vehicle.bicycle", 0.04),
                 ("vehicle.construction", 0.03)),
    vehicle_scale=1.08, sky_rgb=(0.45, 0.62, 0.88), haze=0.004,
)

SINGAPORE = CityStyle(
    left_hand_traffic=True, lane_width=3.2, lanes_per_direction=(1, 2, 2, 3), shoulder=1.2,
    sidewalk=2.4, block_spacing=(130.0, 190.0), curve_amplitude=22.0,
    road_divider_rgb=(0.95, 0.95, 0.95), lane_divider_rgb=(0.95, 0.95, 0.95), dash=(2.0, 3.0),
    asphalt_rgb=(0.24, 0.24, 0.25), sidewalk_rgb=(0.70, 0.55, 0.50), ground_rgb=(0.22, 0.45, 0.18),
    building_rgbs=((0.92, 0.90, 0.84), (0.88, 0.84, 0.72), (0.78, 0.86, 0.88), (0.95, 0.85, 0.80)),
    building_height=(6.0, 55.0), building_gap=(4.0, 14.0), tree_spacing=9.0, tree_probability=0.9,
    tree_size=(4.5, 7.0),
    vehicle_rgbs=((0.95, 0.95, 0.96), (0.80, 0.81, 0.83), (0.95, 0.95, 0.96), (0.10, 0.10, 0.11),
                  (0.15, 0.35, 0.60), (0.75, 0.75, 0.70)),
    vehicle_mix=(("vehicle.car", 0.62), ("vehicle.truck", 0.08), ("vehicle.bus.rigid", 0.09),
                 ("vehicle.trailer", 0.01), ("vehicle.motorcycle", 0.14), ("vehicle.bicycle", 0.05),
                 ("vehicle.construction", 0.01)),
    vehicle_scale=0.95, sky_rgb=(0.66, 0.72, 0.80), haze=0.007,
)

# (length, width, height) ranges in metres per nuScenes category; the car range is scaled by city.
VEHICLE_SIZES = {
    "vehicle.car": ((4.0, 4.9), (1.75, 2.0), (1.45, 1.9)),
    "vehicle.truck": ((6.0, 9.0), (2.3, 2.6), (2.6, 3.4)),
    "vehicle.bus.rigid": ((10.5, 12.5), (2.5, 2.7), (3.0, 3.4)),
    "vehicle.trailer": ((8.0, 12.0), (2.4, 2.6), (3.0, 3.8)),
    "vehicle.motorcycle": ((1.9, 2.2), (0.7, 0.9), (1.3, 1.5)),
    "vehicle.bicycle": ((1.6, 1.8), (0.5, 0.6), (1.2, 1.5)),
    "vehicle.construction": ((5.5, 7.0), (2.4, 2.8), (2.8, 3.4)),
}


def _blend(a, b, w: float):
    """Move value a toward b by w (w may exceed 1 to exaggerate the difference)."""
    if isinstance(a, bool):
        return b
    if isinstance(a, (int, float)) and isinstance(b, (int, float)):
        out = a + (b - a) * w
        return type(a)(round(out)) if isinstance(a, int) else float(out)
    if isinstance(a, tuple) and isinstance(b, tuple) and len(a) == len(b) and a and \
            all(isinstance(x, (int, float)) and not isinstance(x, bool) for x in a + b):
        return tuple(float(x + (y - x) * w) for x, y in zip(a, b))
    if isinstance(a, tuple) and isinstance(b, tuple) and len(a) == len(b) and a and \
            all(isinstance(x, tuple) for x in a + b) and all(len(x) == len(y) for x, y in zip(a, b)):
        return tuple(_blend(x, y, w) for x, y in zip(a, b))
    return b if w >= 0.5 else a


def city_style(location: str, severity: float) -> CityStyle:
    """The style of a nuScenes location; Singapore maps move away from Boston by ``severity``."""
    if location.startswith("boston"):
        return BOSTON
    blended = {f.name: _blend(getattr(BOSTON, f.name), getattr(SINGAPORE, f.name), severity)
               for f in fields(CityStyle)}
    blended["left_hand_traffic"] = True          # a discrete fact of the city, not a look
    blended["vehicle_mix"] = SINGAPORE.vehicle_mix if severity >= 0.5 else BOSTON.vehicle_mix
    blended["lanes_per_direction"] = SINGAPORE.lanes_per_direction if severity >= 0.5 \
        else BOSTON.lanes_per_direction
    return replace(BOSTON, **blended)


# The Lyft-like dataset drives in a US city (Palo Alto) with right-hand traffic; its street style
# is Boston-like with wider roads and lighter buildings, so the dataset shift is mostly the rig.
LYFT_CITY = replace(
    BOSTON, lane_width=3.8, shoulder=2.8, sidewalk=2.0, block_spacing=(140.0, 200.0),
    building_rgbs=((0.85, 0.80, 0.70), (0.75, 0.70, 0.62), (0.65, 0.60, 0.55)),
    building_height=(5.0, 14.0), building_gap=(6.0, 16.0), tree_probability=0.55,
    asphalt_rgb=(0.36, 0.35, 0.34), ground_rgb=(0.50, 0.48, 0.30), sky_rgb=(0.55, 0.70, 0.92),
)
