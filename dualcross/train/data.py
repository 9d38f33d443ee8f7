"""The data of a run: split manifests, per-domain datasets, and step-indexed batch streams.

A domain's samples live in the ``depth_gt`` cache of its dataset: ``lyft`` -> ``<cache>/lyft``,
every other domain -> ``<cache>/nuscenes``.

Batches are a pure function of (seed, domain, step): :class:`StepBatches` draws epoch ``e``'s
order from ``default_rng([seed, domain, e])`` and the dataset draws each sample's augmentation from
(seed, domain, epoch, index), so a run restarted at step ``s`` sees exactly the batches an
uninterrupted run sees from ``s`` on, whatever the number of workers.
"""
from __future__ import annotations

import dataclasses
import json
import warnings
from functools import lru_cache
from pathlib import Path
from typing import Iterator

import numpy as np
import torch
from torch.utils.data import DataLoader, Dataset, Sampler

from dualcross.config import Params
from dualcross.data.batch import Batch
from dualcross.data.cache import Cache
from dualcross.data.dataset import DatasetOptions, DriveDataset, collate, reference_focal
from dualcross.data.splits import validate_manifest

SPLIT_PARTS = ("source_train", "source_val", "target_train", "target_val")


def dataset_of(domain: str) -> str:
    return "lyft" if domain == "lyft" else "nuscenes"


@lru_cache(maxsize=4)
def open_cache(folder: str) -> Cache:
    return Cache(Path(folder))


def load_manifest(splits_dir: Path, shift: str) -> dict:
    """The split manifest of a shift (stage ``split``): scene names per part and phase."""
    path = Path(splits_dir) / f"{shift}.json"
    if not path.is_file():
        raise FileNotFoundError(f"split manifest {path} is missing; is {shift!r} in params `shifts` "
                                f"and has the split stage run?")
    manifest = json.loads(path.read_text())
    # the split stage validated it when it wrote it; a manifest edited or copied in since is
    # checked again, so that nothing trains on a scene it is evaluated on
    problems = validate_manifest(manifest)
    if problems:
        raise ValueError(f"split manifest {path} leaks scenes between its parts (re-run the split stage):\n  "
                         + "\n  ".join(problems))
    return manifest


def make_dataset(cache_root: Path, domain: str, scenes: list[str], params: Params, *, train: bool,
                 label: int, seed: int, wide_aug: bool = False, with_paint: bool = False,
                 focal: dict | None = None, legacy_images: Path | None = None,
                 depth_target: str | None = None) -> DriveDataset:
    """The dataset of ``scenes`` of ``domain``; ``label`` is the domain label (0 source, 1 target),
    ``seed`` the training seed (augmentation draws), ``focal`` the source's fitted focal lengths
    for FoV matching (None: no matching), ``legacy_images`` see DatasetOptions."""
    cache = open_cache(str(Path(cache_root) / dataset_of(domain)))
    if list(cache.index.get("classes", [])) != list(params.labels.classes):
        # the labels' channels are in the cache's class order: another order would swap the IoUs
        raise ValueError(f"cache {cache.folder} holds labels of classes {cache.index.get('classes')}, params "
                         f"labels.classes are {list(params.labels.classes)}; re-run the depth_gt stage")
    ids = cache.scene_samples(set(scenes))
    if not ids:
        raise ValueError(f"no cached samples for the {len(scenes)} {domain} scenes in {cache.folder}")
    data = params.data
    if wide_aug:
        data = dataclasses.replace(data, augment=dataclasses.replace(
            data.augment, resize_lim=tuple(params.wide_aug.resize_lim)))
    options = DatasetOptions(train=train, domain=label, seed=seed, with_paint=with_paint,
                             reference_focal=focal, legacy_images=legacy_images, depth_target=depth_target)
    return DriveDataset(cache, ids, data, params.grid, options)


def source_focal(cache_root: Path, manifest: dict, params: Params) -> dict | None:
    """The source's focal lengths when the target comes from another dataset and
    ``data.fov_match`` is on (paper appendix "Solving Scale Problem"), else None."""
    if not params.data.fov_match or dataset_of(manifest["source"]) == dataset_of(manifest["target"]):
        return None
    cache = open_cache(str(Path(cache_root) / dataset_of(manifest["source"])))
    return reference_focal(cache, cache.scene_samples(set(manifest["source_train"])), params.data.final_dim)


class EpochIndexed(Dataset):
    """``dataset[(epoch, i)]`` = ``dataset[i]`` with the augmentation of that epoch, so that one
    persistent loader can cross epochs (workers hold copies; set_epoch would not reach them)."""

    def __init__(self, dataset: DriveDataset) -> None:
        self.dataset = dataset

    def __len__(self) -> int:
        return len(self.dataset)

    def __getitem__(self, key: tuple[int, int]) -> dict:
        epoch, index = key
        self.dataset.set_epoch(epoch)
        return self.dataset[index]


class StepBatches(Sampler):
    """Endless batches of (epoch, index) from step ``start`` on; drop_last within each epoch.
    ``block`` = [lo, hi) keeps that slice of every global batch (one rank's share, dualcross.
    distributed), so the ranks together see exactly the batches of one process.

    A batch size larger than the dataset is clamped to its size (with a warning)."""

    def __init__(self, size: int, batch_size: int, seed: int, domain: int, start: int = 0,
                 block: tuple[int, int] | None = None) -> None:
        if size < 1:
            raise ValueError("cannot draw batches from an empty dataset")
        if batch_size > size:
            warnings.warn(f"batch size {batch_size} > {size} samples: using {size}", stacklevel=2)
        self.size, self.batch_size = size, min(batch_size, size)
        self.seed, self.domain, self.start = seed, domain, start
        self.per_epoch = self.size // self.batch_size
        self.block = block

    def batch(self, step: int) -> list[tuple[int, int]]:
        epoch, k = divmod(step, self.per_epoch)
        order = np.random.default_rng([self.seed, self.domain, epoch]).permutation(self.size)
        batch = [(epoch, int(i)) for i in order[k * self.batch_size:(k + 1) * self.batch_size]]
        return batch if self.block is None else batch[self.block[0]:self.block[1]]

    def __iter__(self) -> Iterator[list[tuple[int, int]]]:
        step = self.start
        while True:
            yield self.batch(step)
            step += 1


def stream(dataset: DriveDataset, batch_size: int, seed: int, start: int, num_workers: int,
           device: torch.device | None = None, block: tuple[int, int] | None = None) -> Iterator[Batch]:
    """Endless training batches from step ``start`` on (see the module docstring), on ``device``
    (pinned memory and non-blocking copies for CUDA); ``block``: one rank's slice (StepBatches)."""
    sampler = StepBatches(len(dataset), batch_size, seed, dataset.opts.domain, start, block)
    # A private generator: the loader's base seed must not draw from (and shift) torch's global RNG.
    generator = torch.Generator().manual_seed(seed)
    cuda = device is not None and device.type == "cuda"
    loader = DataLoader(EpochIndexed(dataset), batch_sampler=sampler, collate_fn=collate,
                        num_workers=num_workers, generator=generator, pin_memory=cuda,
                        prefetch_factor=2 if num_workers else None)
    if not cuda:
        return iter(loader)
    return (batch.to(device, non_blocking=True) for batch in loader)


def eval_loader(dataset: DriveDataset, batch_size: int, num_workers: int = 0) -> DataLoader:
    """The split in order, every sample once (validation augmentation: fixed scale and crop)."""
    return DataLoader(dataset, batch_size=batch_size, shuffle=False, collate_fn=collate,
                      num_workers=num_workers)
