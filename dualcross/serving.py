"""A trained network as a plain-tensor torch module, the form MLflow logs and serves.

``LiftSplatNet`` takes a :class:`dualcross.data.batch.Batch`; :class:`BevSegmenter` takes the
tensors a caller has (images and calibration, and the LiDAR inputs of the networks that need
them) by name and returns the BEV logits. The evaluation logs one per evaluated run as an MLflow
model (``dualcross.tracking.Run.log_model``) whose ``python_function`` flavor loads through this
module (:func:`_load_pyfunc`): ``mlflow.pyfunc.load_model("models:/dualcross-<shift>-<method>/latest")``
gives a model whose ``predict`` takes the named arrays of the signature (a dict) and returns the
logits as an array, in Python and behind ``mlflow models serve``; its ``get_raw_model()`` is the
torch module. Loading it needs the ``dualcross`` package installed (the module is pickled with
its classes).

MLflow's ``pytorch`` flavor is not used: its ``python_function`` interface passes one array or
DataFrame to the module, so a model of several named inputs fails MLflow's own check of the
input example when it is logged, and cannot be served.
"""
from __future__ import annotations

from pathlib import Path

import numpy as np
import torch
from torch import nn

from dualcross.data.batch import Batch


class BevSegmenter(nn.Module):
    """forward(images (B, N, 3, H, W) ImageNet-normalised, intrinsics (B, N, 3, 3) of the native
    image, ego_T_cam (B, N, 4, 4), post_rot (B, N, 3, 3), post_tran (B, N, 3)[, depth_gt
    (B, N, D, fH, fW) for the LiDAR teacher][, lidar_paint (B, N, 3, H, W) for the input-fusion
    network]) -> BEV logits (B, K, X, Y), [ix, iy] = [ego x, ego y]; sigmoid > 0.5 is the
    prediction of each class of ``classes``. Frames: dualcross.geometry."""

    def __init__(self, network: nn.Module, classes: list[str], needs: tuple[str, ...] = ()) -> None:
        super().__init__()
        self.network = network.eval()
        self.classes = list(classes)
        self.needs = tuple(needs)

    def forward(self, images: torch.Tensor, intrinsics: torch.Tensor, ego_T_cam: torch.Tensor,
                post_rot: torch.Tensor, post_tran: torch.Tensor, depth_gt: torch.Tensor | None = None,
                lidar_paint: torch.Tensor | None = None) -> torch.Tensor:
        for name, value in (("depth_gt", depth_gt), ("lidar_paint", lidar_paint)):
            if name in self.needs and value is None:
                raise ValueError(f"this network needs the {name} input")
        size, cams = images.shape[:2]
        empty = images.new_zeros((size, cams, 0, 0, 0))
        batch = Batch(images=images, intrinsics=intrinsics, ego_T_cam=ego_T_cam, post_rot=post_rot,
                      post_tran=post_tran, depth_gt=empty if depth_gt is None else depth_gt,
                      depth_valid=torch.zeros((size, cams, 0, 0), dtype=torch.bool),
                      bev=images.new_zeros((size, 0, 0, 0)), bev_valid=torch.zeros((size, 0), dtype=torch.bool),
                      domain=torch.zeros(size, dtype=torch.long), lidar_paint=lidar_paint, tokens=[""] * size)
        return self.network(batch).logits


def inputs_of(network_role: str) -> tuple[str, ...]:
    """The optional inputs a network role needs beyond the images and calibration."""
    return {"lidar_teacher": ("depth_gt",), "input_fusion": ("lidar_paint",)}.get(network_role, ())


def input_names(needs: tuple[str, ...]) -> tuple[str, ...]:
    """The named inputs of a BevSegmenter whose network needs ``needs`` (:func:`inputs_of`)."""
    return ("images", "intrinsics", "ego_T_cam", "post_rot", "post_tran", *needs)


def example_inputs(batch: Batch, needs: tuple[str, ...]) -> dict[str, np.ndarray]:
    """The first sample of ``batch`` as the named float32 arrays BevSegmenter takes."""
    return {name: getattr(batch, name)[:1].detach().float().cpu().numpy() for name in input_names(needs)}


NETWORK_FILE = "network.pt"          # the pickled BevSegmenter in the logged model's data folder


class PyfuncBevSegmenter:
    """MLflow's ``python_function`` interface of a logged :class:`BevSegmenter`."""

    def __init__(self, module: BevSegmenter) -> None:
        self.module = module.eval()

    def get_raw_model(self) -> BevSegmenter:
        return self.module

    def predict(self, data, params=None) -> np.ndarray:
        """``data``: {input name: array} as the model's signature names them (MLflow has checked
        names, dtypes and shapes against it) -> BEV logits (B, K, X, Y) float32."""
        if not isinstance(data, dict):
            raise TypeError(f"predict takes a dict of named arrays ({', '.join(input_names(self.module.needs))}), "
                            f"got {type(data).__name__}")
        with torch.inference_mode():
            logits = self.module(**{k: torch.as_tensor(np.asarray(v, dtype=np.float32)) for k, v in data.items()})
        return logits.float().numpy()


def save_network(module: BevSegmenter, folder: Path) -> Path:
    """Pickle ``module`` into ``folder`` as the data file :func:`_load_pyfunc` reads."""
    path = Path(folder) / NETWORK_FILE
    torch.save(module, path)
    return path


def _load_pyfunc(path: str, model_config=None) -> PyfuncBevSegmenter:
    """MLflow's loader hook (the model's ``loader_module`` is this module): ``path`` is the local
    copy of the data file the model was logged with; ``model_config`` (MLflow passes one when a
    caller gives it) configures nothing here."""
    module = torch.load(Path(path), map_location="cpu", weights_only=False)   # our own pickled classes
    return PyfuncBevSegmenter(module)
