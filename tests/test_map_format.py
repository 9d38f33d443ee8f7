"""The synthetic map files load through nuscenes-devkit 1.2.0 and lyft-dataset-sdk 0.0.8.

A 200 m x 200 m boston-seaport canvas: road A runs east-west (centre y = 120, two lanes each way,
y in [113, 127]), road B north-south (centre x = 80, one lane each way, x in [76.5, 83.5]), and
they cross in an intersection. Right-hand traffic: eastbound lanes are the southern ones.
Every check is in the global frame (x east, y north, metres).
"""
from __future__ import annotations

import json
import math
import re
import warnings
from pathlib import Path

import numpy as np
import pytest
import shapely
from shapely.geometry import LineString, Polygon, box
from shapely.ops import unary_union

from dualcross.world.map_format import (LaneRecord, MapGeometry, RoadSegmentRecord, map_png_name,
                                        rasterize_drivable, write_map_expansion, write_map_png)

A_Y, B_X, LANE_W = 120.0, 80.0, 3.5
A_LO, A_HI = A_Y - 2 * LANE_W, A_Y + 2 * LANE_W          # 113, 127
B_LO, B_HI = B_X - LANE_W, B_X + LANE_W                  # 76.5, 83.5


def _lane(start, end, left_painted: bool, right_painted: bool) -> LaneRecord:
    """A straight lane whose centreline runs start -> end; dividers where the sides are painted."""
    centre = LineString([start, end])
    left, right = centre.offset_curve(LANE_W / 2), centre.offset_curve(-LANE_W / 2)
    polygon = Polygon([*left.coords, *right.coords[::-1]])
    return LaneRecord(polygon=polygon, centreline=centre,
                      left_divider=left if left_painted else None,
                      right_divider=right if right_painted else None)


def _arm_lanes(x0: float, x1: float) -> list[LaneRecord]:
    """Road A between x0 and x1: [outer EB, inner EB, inner WB, outer WB]."""
    return [_lane((x0, A_LO + 1.75), (x1, A_LO + 1.75), True, False),
            _lane((x0, A_Y - 1.75), (x1, A_Y - 1.75), True, True),
            _lane((x1, A_Y + 1.75), (x0, A_Y + 1.75), True, True),
            _lane((x1, A_HI - 1.75), (x0, A_HI - 1.75), True, False)]


def build_geometry() -> MapGeometry:
    west, east = _arm_lanes(0.0, B_LO), _arm_lanes(B_HI, 200.0)
    south = [_lane((B_X + 1.75, 0.0), (B_X + 1.75, A_LO), True, False),      # 8 northbound
             _lane((B_X - 1.75, A_LO), (B_X - 1.75, 0.0), True, False)]      # 9 southbound
    north = [_lane((B_X + 1.75, A_HI), (B_X + 1.75, 200.0), True, False),    # 10
             _lane((B_X - 1.75, 200.0), (B_X - 1.75, A_HI), True, False)]    # 11
    lanes = west + east + south + north
    # Connectors 12 (inner EB straight through) and 13 (NB straight through).
    eb = _lane((B_LO, A_Y - 1.75), (B_HI, A_Y - 1.75), False, False)
    nb = _lane((B_X + 1.75, A_LO), (B_X + 1.75, A_HI), False, False)
    links = {1: ((), (12,)), 5: ((12,), ()), 8: ((), (13,)), 10: ((13,), ())}
    lanes = [LaneRecord(**{**lane.__dict__, "incoming": links.get(i, ((), ()))[0],
                           "outgoing": links.get(i, ((), ()))[1]}) for i, lane in enumerate(lanes)]
    connectors = [LaneRecord(**{**eb.__dict__, "incoming": (1,), "outgoing": (5,)}),
                  LaneRecord(**{**nb.__dict__, "incoming": (8,), "outgoing": (10,)})]
    segments = [RoadSegmentRecord(box(0, A_LO, B_LO, A_HI)), RoadSegmentRecord(box(B_HI, A_LO, 200, A_HI)),
                RoadSegmentRecord(box(B_LO, 0, B_HI, A_LO)), RoadSegmentRecord(box(B_LO, A_HI, B_HI, 200)),
                RoadSegmentRecord(box(B_LO, A_LO, B_HI, A_HI), is_intersection=True)]
    blocks = [box(0, A_LO, B_LO, A_Y), box(0, A_Y, B_LO, A_HI), box(B_HI, A_LO, 200, A_Y),
              box(B_HI, A_Y, 200, A_HI), box(B_X, 0, B_HI, A_LO), box(B_LO, 0, B_X, A_LO),
              box(B_X, A_HI, B_HI, 200), box(B_LO, A_HI, B_X, 200)]
    return MapGeometry(
        location="boston-seaport", canvas_edge=(200.0, 200.0),
        drivable_area=[unary_union([s.polygon for s in segments])], road_segment=segments,
        road_block=blocks, lane=lanes, lane_connector=connectors,
        ped_crossing=[box(B_LO, 106, B_HI, 111)], stop_line=[box(B_X, 104.5, B_HI, 105.5)],
        walkway=[box(0, 110, B_LO - 2, A_LO)], carpark_area=[box(20, 150, 60, 180)],
        road_divider=[LineString([(0, A_Y), (B_LO, A_Y)]), LineString([(B_HI, A_Y), (200, A_Y)]),
                      LineString([(B_X, 0), (B_X, A_LO)]), LineString([(B_X, A_HI), (B_X, 200)])],
        lane_divider=[LineString([(0, y), (B_LO, y)]) for y in (A_Y - LANE_W, A_Y + LANE_W)]
        + [LineString([(B_HI, y), (200, y)]) for y in (A_Y - LANE_W, A_Y + LANE_W)])


@pytest.fixture(scope="module")
def world(tmp_path_factory):
    """(dataroot, geometry, map-expansion json dict) with both map files written."""
    root = tmp_path_factory.mktemp("nuscenes")
    geometry = build_geometry()
    expansion = write_map_expansion(geometry, root)
    write_map_png(geometry, root)
    return root, geometry, json.loads(expansion.read_text())


@pytest.fixture(scope="module")
def nusc_map(world):
    from nuscenes.map_expansion.map_api import NuScenesMap
    with warnings.catch_warnings():
        warnings.simplefilter("error", DeprecationWarning)
        return NuScenesMap(dataroot=str(world[0]), map_name="boston-seaport")


def test_expansion_is_complete_and_consistent(world):
    root, geometry, js = world
    assert js["version"] == "1.3" and js["canvas_edge"] == [200.0, 200.0]
    ids = {layer: {r["token"] for r in js[layer]} for layer in (
        "node", "line", "polygon", "drivable_area", "road_segment", "road_block", "lane", "ped_crossing",
        "walkway", "stop_line", "carpark_area", "road_divider", "lane_divider", "traffic_light",
        "lane_connector")}
    for layer, tokens in ids.items():
        assert all(re.fullmatch("[0-9a-f]{32}", t) for t in tokens), layer
        assert len(tokens) == len(js[layer]), f"{layer} tokens are not unique"
    assert len(js["lane"]) == 12 and len(js["lane_connector"]) == 2 and len(js["road_block"]) == 8
    for poly in js["polygon"]:
        assert set(poly["exterior_node_tokens"]) <= ids["node"] and len(poly["exterior_node_tokens"]) >= 3
    for layer in ("road_segment", "road_block", "lane", "ped_crossing", "walkway", "stop_line",
                  "carpark_area"):
        assert all(r["polygon_token"] in ids["polygon"] for r in js[layer]), layer
    assert all(r["drivable_area_token"] in ids["drivable_area"] for r in js["road_segment"])
    assert all(r["road_segment_token"] in ids["road_segment"] for r in js["road_block"] + js["road_divider"])
    assert [r["is_intersection"] for r in js["road_segment"]] == [False] * 4 + [True]
    lane_tokens = [r["token"] for r in js["lane"] + js["lane_connector"]]
    assert set(js["arcline_path_3"]) == set(js["connectivity"]) == set(lane_tokens)
    assert js["connectivity"][lane_tokens[1]] == {"incoming": [], "outgoing": [lane_tokens[12]]}
    stop = js["stop_line"][0]
    assert stop["stop_line_type"] == "PED_CROSSING"
    assert stop["ped_crossing_tokens"] == [js["ped_crossing"][0]["token"]]
    assert stop["road_block_token"] == js["road_block"][4]["token"]                    # northbound block
    assert js["ped_crossing"][0]["road_segment_token"] == js["road_segment"][2]["token"]
    assert js["carpark_area"][0]["orientation"] == pytest.approx(0.0, abs=1e-9) or \
        abs(js["carpark_area"][0]["orientation"]) == pytest.approx(math.pi)            # long side runs east
    inner_eb, outer_eb = js["lane"][1], js["lane"][0]
    assert {s["segment_type"] for s in inner_eb["left_lane_divider_segments"]} == {"DOUBLE_SOLID_YELLOW"}
    assert {s["segment_type"] for s in inner_eb["right_lane_divider_segments"]} == {"SINGLE_DASHED_WHITE"}
    assert outer_eb["right_lane_divider_segments"] == []                                # kerb
    # Writing is deterministic, byte for byte.
    again = write_map_expansion(geometry, root / "again")
    assert again.read_bytes() == (root / "maps/expansion/boston-seaport.json").read_bytes()


def test_edge_lines_and_next_roads(world, nusc_map):
    _, _, js = world
    lane = nusc_map.get("lane", js["lane"][1]["token"])                     # inner EB, x 0 -> 76.5
    polygon_nodes = set(lane["exterior_node_tokens"])
    for key, x in (("from_edge_line_token", 0.0), ("to_edge_line_token", B_LO)):
        edge = nusc_map.get("line", lane[key])
        assert set(edge["node_tokens"]) <= polygon_nodes
        line = nusc_map.extract_line(lane[key])
        assert line.length == pytest.approx(LANE_W) and line.centroid.x == pytest.approx(x)
    block = nusc_map.get("road_block", js["road_block"][4]["token"])     # northbound, y 0 -> 113
    assert nusc_map.extract_line(block["to_edge_line_token"]).centroid.y == pytest.approx(A_LO)
    # The shared node graph lets the devkit walk from a lane or block into the intersection.
    intersection = [js["road_segment"][4]["token"]]
    assert nusc_map.get_next_roads(40.0, 118.0)["road_segment"] == intersection       # eastbound lane
    assert nusc_map.get_next_roads(81.75, 50.0)["road_segment"] == intersection       # northbound lane
    assert nusc_map.get_next_roads(40.0, 125.0) == {"road_segment": [], "road_block": [], "lane": []}


def test_layers_on_point(world, nusc_map):
    _, _, js = world
    on_road = nusc_map.layers_on_point(40.0, 118.0)
    assert on_road["road_segment"] == js["road_segment"][0]["token"]
    assert on_road["lane"] == js["lane"][1]["token"] and on_road["road_block"] == js["road_block"][0]["token"]
    assert on_road["drivable_area"] == js["drivable_area"][0]["token"] and on_road["walkway"] == ""
    assert nusc_map.layers_on_point(80.0, 120.0)["road_segment"] == js["road_segment"][4]["token"]
    assert nusc_map.layers_on_point(40.0, 111.5)["walkway"] == js["walkway"][0]["token"]
    assert nusc_map.layers_on_point(40.0, 165.0)["carpark_area"] == js["carpark_area"][0]["token"]
    assert set(nusc_map.layers_on_point(40.0, 60.0).values()) == {""}


def test_records_in_patch(world, nusc_map):
    _, _, js = world
    # x in [30, 50] holds no end point of road A's lines: found through the densified nodes.
    found = nusc_map.get_records_in_patch((30.0, 100.0, 50.0, 140.0), mode="intersect")
    assert found["road_segment"] == [js["road_segment"][0]["token"]]
    assert found["lane"] == [r["token"] for r in js["lane"][:4]]
    assert found["road_divider"] == [js["road_divider"][0]["token"]]
    assert found["lane_divider"] == [r["token"] for r in js["lane_divider"][:2]]
    assert found["walkway"] == [js["walkway"][0]["token"]] and found["carpark_area"] == []


def _patch_pixel_to_global(patch_box, angle_deg, canvas, rows, cols):
    """The orientation documented in map_format: pixel [row, col] centre -> global (x, y)."""
    cx, cy, h, w = patch_box
    lx, ly = cols * w / canvas[1] - w / 2, rows * h / canvas[0] - h / 2
    a = math.radians(angle_deg)
    return cx + math.cos(a) * lx - math.sin(a) * ly, cy + math.sin(a) * lx + math.cos(a) * ly


@pytest.mark.parametrize("patch_box, angle", [((60.0, 110.0, 40.0, 60.0), 0.0),
                                              ((61.3, 109.7, 40.0, 60.0), 90.0),
                                              ((75.0, 115.0, 50.0, 30.0), 30.0)])
def test_map_mask_orientation(world, nusc_map, patch_box, angle):
    _, geometry, _ = world
    canvas = (80, 120) if angle != 30.0 else (100, 60)
    masks = nusc_map.get_map_mask(patch_box, angle, ["road_segment", "lane", "road_divider", "lane_divider"],
                                  canvas)
    assert masks.shape == (4, *canvas) and masks.dtype == np.uint8
    truth = {0: unary_union([s.polygon for s in geometry.road_segment]),
             1: unary_union([lane.polygon for lane in geometry.lane])}
    pixel_m = max(patch_box[2] / canvas[0], patch_box[3] / canvas[1])
    rows, cols = np.mgrid[0:canvas[0], 0:canvas[1]]                       # (H, W) each
    xs, ys = _patch_pixel_to_global(patch_box, angle, canvas, rows, cols)   # (H, W) global m
    centres = shapely.points(xs, ys)
    for layer, region in truth.items():
        clear = shapely.distance(region.boundary, centres) > 1.5 * pixel_m    # skip pixels on an edge
        assert clear.mean() > 0.7
        assert np.array_equal(masks[layer][clear] == 1, shapely.contains_xy(region, xs, ys)[clear])
    assert masks[0].any() and not masks[0].all()
    # Divider lines are drawn (2 px wide, from coordinates truncated toward row/col 0) where the
    # transform puts them.
    for layer, lines in ((2, geometry.road_divider), (3, geometry.lane_divider)):
        dist = shapely.distance(unary_union(lines), centres)
        near, far = dist < 0.5 * pixel_m, dist > 3 * pixel_m
        assert near.any() and masks[layer][near].mean() > 0.9 and not masks[layer][far].any()


def test_lane_functions(world, nusc_map):
    from nuscenes.map_expansion.arcline_path_utils import length_of_lane
    _, _, js = world
    inner_eb, connector = js["lane"][1]["token"], js["lane_connector"][0]["token"]
    assert nusc_map.get_closest_lane(40.0, 118.5, radius=3) == inner_eb
    assert nusc_map.get_closest_lane(40.0, 114.0, radius=3) == js["lane"][0]["token"]
    assert nusc_map.get_closest_lane(80.0, A_Y - 1.75, radius=3) == connector
    assert length_of_lane(nusc_map.get_arcline_path(inner_eb)) == pytest.approx(B_LO)
    poses = np.array(nusc_map.discretize_lanes([inner_eb, connector], 0.5)[inner_eb])   # (N, 3) x, y, yaw
    assert poses[0, :2] == pytest.approx([0.0, A_Y - 1.75])
    assert poses[-1, :2] == pytest.approx([B_LO, A_Y - 1.75])
    assert np.all(np.diff(poses[:, 0]) > 0) and np.allclose(poses[:, 1], A_Y - 1.75)
    assert np.allclose(poses[:, 2], 0.0)                                                # heading east
    westbound = np.array(nusc_map.discretize_lanes([js["lane"][2]["token"]], 1.0)[js["lane"][2]["token"]])
    assert np.allclose(np.abs(westbound[:, 2]), math.pi)
    assert nusc_map.get_outgoing_lane_ids(inner_eb) == [connector]
    assert nusc_map.get_incoming_lane_ids(connector) == [inner_eb]
    assert len(nusc_map.discretize_centerlines(1.0)) == 14


ROAD_POINTS = [(40.0, 120.0), (80.0, 50.0), (150.0, 118.0), (80.0, 190.0), (80.0, 120.0)]
OFF_POINTS = [(40.0, 80.0), (150.0, 160.0), (120.0, 40.0), (40.0, 165.0), (5.0, 5.0)]


def test_png_through_nuscenes_map_mask(world):
    from nuscenes.map_expansion.bitmap import BitMap
    from nuscenes.utils.map_mask import MapMask
    root, geometry, _ = world
    mask = MapMask(str(root / map_png_name("boston-seaport")), resolution=0.1)
    raster = mask.mask()
    assert raster.shape == (2000, 2000) and raster.dtype == np.uint8
    assert np.array_equal(raster, rasterize_drivable(geometry, 0.1))
    xs, ys = np.array(ROAD_POINTS + OFF_POINTS).T
    assert mask.is_on_mask(xs, ys).tolist() == [True] * len(ROAD_POINTS) + [False] * len(OFF_POINTS)
    # Row 0 is north: global (x, y) sits at [row, col] = [H - y / 0.1, x / 0.1].
    px, py = mask.to_pixel_coords(40.0, 120.0)
    assert (px[0], py[0]) == (400, 800) and raster[800, 400] == 255 and raster[2000 - 800, 400] == 0
    # Dense agreement with the vector drivable area away from its edges.
    gx, gy = np.mgrid[0.5:200:0.7, 0.5:200:0.7].reshape(2, -1)              # (2, N) global m
    area = geometry.drivable_area[0]
    keep = shapely.distance(area.boundary, shapely.points(gx, gy)) > 0.1
    assert np.array_equal(mask.is_on_mask(gx, gy)[keep], shapely.contains_xy(area, gx, gy)[keep])
    assert BitMap(str(root), "boston-seaport", "semantic_prior").image.shape == (2000, 2000)


def test_png_through_lyft_map_mask(world):
    from lyft_dataset_sdk.utils.map_mask import MapMask
    root, _, _ = world
    mask = MapMask(Path(root) / map_png_name("boston-seaport"), resolution=0.1)
    xs, ys = np.array(ROAD_POINTS + OFF_POINTS).T
    assert mask.is_on_mask(xs, ys).tolist() == [True] * len(ROAD_POINTS) + [False] * len(OFF_POINTS)


def test_rasterize_keeps_holes_and_islands():
    ring = box(20, 20, 80, 80).difference(box(35, 35, 65, 65))             # a roundabout
    island = box(45, 45, 55, 55)                                             # drivable, inside the hole
    geometry = MapGeometry(location="singapore-onenorth", canvas_edge=(100.0, 100.0),
                           drivable_area=[ring, island], road_segment=[], road_block=[], lane=[])
    raster = rasterize_drivable(geometry, 0.5)                               # (200, 200), row 0 north
    at = lambda x, y: raster[round(200 - y / 0.5), round(x / 0.5)]          # noqa: E731
    assert raster.shape == (200, 200)
    assert (at(25, 50), at(40, 50), at(50, 50), at(10, 50), at(50, 90)) == (255, 0, 255, 0, 0)
    assert at(50, 25) == 255 and at(50, 75) == 255


def test_geometry_is_validated():
    good = build_geometry()
    with pytest.raises(ValueError, match="location"):
        MapGeometry(**{**good.__dict__, "location": "pittsburgh"})
    with pytest.raises(ValueError, match="walkway"):
        MapGeometry(**{**good.__dict__, "walkway": [box(190, 190, 210, 199)]})
    bad_lane = LaneRecord(**{**good.lane[0].__dict__, "outgoing": (99,)})
    with pytest.raises(ValueError, match="lane 0"):
        MapGeometry(**{**good.__dict__, "lane": [bad_lane, *good.lane[1:]]})
    bowtie = Polygon([(0, 0), (2, 2), (2, 0), (0, 2)])                      # self-intersecting
    with pytest.raises(ValueError, match="drivable_area"):
        MapGeometry(**{**good.__dict__, "drivable_area": [bowtie]})


@pytest.mark.parametrize("cy, first_row", [(110.4, 13), (110.6, 12)])
def test_map_mask_pixel_centres(nusc_map, cy, first_row):
    """1 m/px: row r is centred on y = cy - 10 + r; road A starts at y = 113 (vertices rounded)."""
    column = nusc_map.get_map_mask((40.0, cy, 20.0, 20.0), 0.0, ["road_segment"], (20, 20))[0][:, 5]
    assert column.tolist() == [0] * first_row + [1] * (20 - first_row)


def test_block_without_lanes_and_empty_layers(tmp_path):
    from nuscenes.map_expansion.map_api import NuScenesMap
    block = Polygon([(10, 10), (50, 12), (50, 20), (10, 18)])                # long axis ~east
    geometry = MapGeometry(location="singapore-queenstown", canvas_edge=(60.0, 30.0),
                           drivable_area=[block], road_segment=[RoadSegmentRecord(block)],
                           road_block=[block], lane=[])
    write_map_expansion(geometry, tmp_path)
    nusc_map = NuScenesMap(dataroot=str(tmp_path), map_name="singapore-queenstown")
    record = nusc_map.road_block[0]
    ends = sorted(nusc_map.extract_line(record[key]).centroid.x
                  for key in ("from_edge_line_token", "to_edge_line_token"))
    assert ends == pytest.approx([10.0, 50.0], abs=0.1)
    assert nusc_map.get_closest_lane(30.0, 15.0) == "" and nusc_map.lane == []
