"""Checkpoints: model, optimizer, step, RNG states and params, written atomically.

A checkpoint is one ``torch.save`` file written to ``<path>.tmp`` and moved over ``path`` with
``os.replace``, so a run killed while writing leaves the previous checkpoint intact. It loads with
``weights_only=True``: RNG states are stored as tensors and plain lists.

``fingerprint`` identifies what the run trains on (params that affect training, data, teacher);
a run resumes only from a checkpoint with the same fingerprint, so a stale checkpoint (a DVC
output kept with ``persist``) is never continued under changed params or data.
"""
from __future__ import annotations

import hashlib
import json
import os
import random
import sys
from pathlib import Path
from typing import Any

import numpy as np
import torch
from torch import nn

FORMAT = 1


def rng_states() -> dict[str, Any]:
    np_state = np.random.get_state()
    py_state = random.getstate()
    return {"torch": torch.get_rng_state(),
            "numpy": {"key": torch.from_numpy(np_state[1].astype(np.int64)), "pos": int(np_state[2]),
                      "has_gauss": int(np_state[3]), "gauss": float(np_state[4])},
            "python": [py_state[0], list(py_state[1]), py_state[2]]}


def set_rng_states(states: dict[str, Any]) -> None:
    torch.set_rng_state(states["torch"])
    n = states["numpy"]
    np.random.set_state(("MT19937", n["key"].numpy().astype(np.uint32), n["pos"], n["has_gauss"], n["gauss"]))
    version, internal, gauss = states["python"]
    random.setstate((version, tuple(internal), gauss))


def interned_keys(value: Any) -> Any:
    """``value`` with every string key of its dicts (and of the dicts in its lists) interned; the
    other values are the same objects.

    A checkpoint's bytes are an output hash, so a run stopped and resumed has to write the bytes an
    uninterrupted run writes. pickle writes a string once and refers back to it wherever the same
    object occurs again. In an uninterrupted run the optimizer state's keys (``"step"``,
    ``"exp_avg"``, ``"lr"``, ...) are the interned literals of torch's code, the same objects as the
    checkpoint's own ``"step"`` and the params' ``"lr"``; after a resume they are the strings
    unpickled from the checkpoint, other objects, so pickle wrote them again (a few hundred bytes
    more). Interning gives them back the literals' identity; in an uninterrupted run every key is
    a literal already, so no string changes and the bytes stay what they were (the dicts and lists
    are rebuilt, but none of them occurs twice in a checkpoint, so pickle's references are the same)."""
    if isinstance(value, dict):
        return {sys.intern(k) if type(k) is str else k: interned_keys(v) for k, v in value.items()}
    if isinstance(value, list):
        return [interned_keys(v) for v in value]
    return value


def save_checkpoint(path: Path, model: nn.Module, optimizer: torch.optim.Optimizer, step: int,
                    params: dict, fingerprint: str, extra: dict | None = None) -> None:
    """Write the checkpoint atomically (module docstring). ``params`` is the resolved params as
    a plain dict (``dataclasses.asdict``), ``extra`` any small plain-data state of the loop."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    state = {"format": FORMAT, "step": step, "model": model.state_dict(),
             "optimizer": interned_keys(optimizer.state_dict()), "rng": rng_states(), "params": params,
             "fingerprint": fingerprint, "extra": extra or {}}
    tmp = path.with_name(path.name + ".tmp")
    torch.save(state, tmp)
    os.replace(tmp, path)


def load_checkpoint(path: Path) -> dict[str, Any]:
    state = torch.load(Path(path), map_location="cpu", weights_only=True)
    if state.get("format") != FORMAT:
        raise ValueError(f"{path}: checkpoint format {state.get('format')!r}, expected {FORMAT}")
    return state


def restore(state: dict[str, Any], model: nn.Module, optimizer: torch.optim.Optimizer | None) -> int:
    """Load model (strict), optimizer and RNG states; returns the step to continue from."""
    model.load_state_dict(state["model"], strict=True)
    if optimizer is not None:
        optimizer.load_state_dict(state["optimizer"])
    set_rng_states(state["rng"])
    return int(state["step"])


def fingerprint(*parts: Any) -> str:
    """A short hash of JSON-able parts (params dicts, data signatures, a teacher's fingerprint)."""
    text = json.dumps(parts, sort_keys=True, default=str)
    return hashlib.sha256(text.encode()).hexdigest()[:16]
