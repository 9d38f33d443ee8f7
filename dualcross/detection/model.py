"""A BEV network with the detection head, and the detection labels a training run reads.

:class:`DetectionNet` wraps the BEV network of any role (camera student, LiDAR teacher, input
fusion; dualcross.model.factory) and puts a :class:`~dualcross.detection.centerhead.CenterHead` on
its BEV feature (``NetOutput.bev_feature``, the decoder's ``up1`` feature at half the grid's
resolution: the feature L_T distils and D1 sees). The teacher-student and domain terms therefore
apply unchanged: ``forward`` returns the wrapped network's NetOutput with ``det`` set. The
segmentation logits are still computed by the decoder's last layer, but no loss reads them in a
detection run (on several processes DDP is told to expect unused parameters).

The head's grid (:func:`detection_grid`) is the BEV grid with twice its cell size, the grid of
the BEV feature; box centres are encoded on it.

:class:`BoxTable` holds the ground-truth boxes of every sample in its ego frame (stage
``det_labels``, dualcross.detection.labels.sample_labels) and encodes a batch's training targets
from its sample tokens. Image augmentation does not move the BEV frame (it changes only each
camera's post-transform), so the boxes need no augmentation.
"""
from __future__ import annotations

import json
from pathlib import Path

import numpy as np
from torch import nn

from dualcross.config import GridConfig
from dualcross.data.batch import Batch
from dualcross.detection.centerhead import CenterHead, Targets, encode
from dualcross.geometry import BevGrid
from dualcross.model.network import NetOutput

LABELS_FILE = "{dataset}.json"


def detection_grid(grid: GridConfig) -> BevGrid:
    """The grid of the BEV feature: the BEV grid's bounds with twice its x / y cell size."""
    nx, ny = (int(round((b[1] - b[0]) / b[2])) for b in (grid.xbound, grid.ybound))
    if nx % 2 or ny % 2:
        raise ValueError(f"grid: the detection head works on the BEV feature at half the grid's resolution, "
                         f"which needs an even number of cells; grid.xbound / ybound give {nx} x {ny}")
    return BevGrid((grid.xbound[0], grid.xbound[1], 2 * grid.xbound[2]),
                   (grid.ybound[0], grid.ybound[1], 2 * grid.ybound[2]), tuple(grid.zbound))


class DetectionNet(nn.Module):
    """A BEV network plus the centre-heatmap head on its BEV feature (module docstring)."""

    def __init__(self, network: nn.Module, num_classes: int, head_channels: int, box_weight: float) -> None:
        super().__init__()
        self.network = network
        self.head = CenterHead(network.bev_feature_channels, num_classes, head_channels)
        self.box_weight = float(box_weight)           # L_GT = focal + box_weight * box L1

    def forward(self, batch: Batch) -> NetOutput:
        output = self.network(batch)
        output.det = self.head(output.bev_feature)
        return output

    # what the training method sizes its discriminators with (as LiftSplatNet)
    @property
    def bev_feature_channels(self) -> int:
        return self.network.bev_feature_channels

    @property
    def image_feature_channels(self) -> int:
        return self.network.image_feature_channels

    @property
    def num_classes(self) -> int:
        return self.network.num_classes


class BoxTable:
    """Ground-truth boxes per sample token (ego frame) and their training targets."""

    def __init__(self, boxes: dict[str, dict], classes: list[str], grid: BevGrid, min_radius: int,
                 max_objects: int, source: str = "detection labels") -> None:
        self.boxes, self.classes, self.grid = boxes, list(classes), grid
        self.min_radius, self.max_objects, self.source = min_radius, max_objects, source

    @classmethod
    def load(cls, folder: Path, dataset: str, classes: list[str], grid: BevGrid, min_radius: int,
             max_objects: int) -> "BoxTable":
        path = Path(folder) / LABELS_FILE.format(dataset=dataset)
        if not path.is_file():
            raise FileNotFoundError(f"{path} is missing: the det_labels stage writes it "
                                    "(dvc repro pipelines/detection/dvc.yaml:det_labels)")
        raw = json.loads(path.read_text())
        return cls(raw["samples"], classes, grid, min_radius, max_objects, str(path))

    def sample(self, token: str) -> dict:
        if token not in self.boxes:
            raise KeyError(f"sample {token} has no entry in {self.source}; re-run the det_labels stage")
        b = self.boxes[token]
        return {"centre": np.asarray(b["centre"], float).reshape(-1, 3),
                "size": np.asarray(b["size"], float).reshape(-1, 3),
                "yaw": np.asarray(b["yaw"], float),
                "velocity": np.asarray([[np.nan if v is None else v for v in row] for row in b["velocity"]],
                                       float).reshape(-1, 2),
                "names": list(b["names"])}

    def targets(self, tokens: list[str]) -> Targets:
        return encode([self.sample(t) for t in tokens], self.classes, self.grid, self.min_radius, self.max_objects)


def labels_record(labels) -> dict:
    """A DetectionLabels as the JSON record of the det_labels stage (NaN velocity as null)."""
    return {"centre": np.round(labels.centre, 4).tolist(), "size": np.round(labels.size, 4).tolist(),
            "yaw": np.round(labels.yaw, 6).tolist(),
            "velocity": [[None if not np.isfinite(v) else round(float(v), 4) for v in row]
                         for row in labels.velocity],
            "names": list(labels.names), "num_pts": [int(n) for n in labels.num_pts]}


def attach_targets(batches, table: BoxTable):
    """The batches of a stream with their detection targets (``Batch.boxes``)."""
    import dataclasses
    for batch in batches:
        yield dataclasses.replace(batch, boxes=table.targets(batch.tokens))
