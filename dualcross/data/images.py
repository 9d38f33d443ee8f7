"""Reading sensor files strictly: a damaged camera image or LiDAR sweep is an error naming it.

Used once per file by the ``depth_gt`` stage, which decodes every image into the training cache,
so a run never meets a bad file hours in (and a missing one never only when a camera is drawn).

* **Images**: libjpeg decodes a truncated or partly corrupt JPEG without failing; it only prints
  a nameless warning ("Corrupt JPEG data: ...", "Premature end of JPEG file") to the process's
  stderr. :func:`read_image` decodes with OpenCV while capturing file descriptor 2 and treats any
  such message as an error; it also checks the size the sample_data record states.
* **LiDAR**: a ``.pcd.bin`` holds float32 records of 5 values (x, y, z, intensity, ring); a file
  whose size is not a whole number of records was cut, and an empty one has no points. The
  devkits read either without a word (a cut file loses its tail).
"""
from __future__ import annotations

import contextlib
import os
import tempfile
from pathlib import Path

import cv2
import numpy as np

from dualcross.data.devkit import DataError

LIDAR_RECORD_BYTES = 5 * 4        # float32 x, y, z, intensity, ring (nuScenes and Lyft)
_LIBJPEG_WORDS = ("corrupt", "premature", "jpeg", "bogus", "invalid", "warning")


@contextlib.contextmanager
def _captured_stderr():
    """Redirect file descriptor 2 (C libraries' stderr) into a temporary file; yields a callable
    that returns what was written."""
    saved = os.dup(2)
    with tempfile.TemporaryFile(mode="w+b") as sink:
        os.dup2(sink.fileno(), 2)
        try:
            def read() -> str:
                sink.seek(0)
                return sink.read().decode(errors="replace")
            yield read
        finally:
            os.dup2(saved, 2)
            os.close(saved)


def read_image(path: Path, width: int | None = None, height: int | None = None) -> np.ndarray:
    """The (H, W, 3) uint8 RGB image at ``path``; DataError naming the file when it is missing,
    empty, undecodable, decoded with libjpeg warnings, or not ``width`` x ``height``."""
    path = Path(path)
    if not path.is_file():
        raise DataError(f"image {path} is missing")
    data = np.fromfile(path, np.uint8)
    if data.size == 0:
        raise DataError(f"image {path} is empty (0 bytes)")
    with _captured_stderr() as printed:
        img = cv2.imdecode(data, cv2.IMREAD_COLOR)
        messages = printed().strip()
    if img is None:
        raise DataError(f"image {path} cannot be decoded ({data.size} bytes; not an image, or damaged)")
    if messages and any(word in messages.lower() for word in _LIBJPEG_WORDS):
        raise DataError(f"image {path} is damaged: the decoder reported {messages.splitlines()[0]!r}")
    if path.suffix.lower() in (".jpg", ".jpeg") and not (data[0] == 0xFF and data[1] == 0xD8
                                                          and data[-2] == 0xFF and data[-1] == 0xD9):
        raise DataError(f"image {path} is truncated (no JPEG end-of-image marker)")
    if width is not None and height is not None and img.shape[:2] != (height, width):
        raise DataError(f"image {path} is {img.shape[1]}x{img.shape[0]}, its sample_data record says "
                        f"{width}x{height}")
    return np.ascontiguousarray(img[..., ::-1])


def check_lidar_file(path: Path) -> int:
    """The number of points in a LiDAR file; DataError naming it when missing, empty or cut."""
    path = Path(path)
    if not path.is_file():
        raise DataError(f"LiDAR file {path} is missing")
    size = path.stat().st_size
    if size == 0:
        raise DataError(f"LiDAR file {path} is empty (0 bytes, no points)")
    if size % LIDAR_RECORD_BYTES:
        raise DataError(f"LiDAR file {path} is cut inside a record: {size} bytes is not a multiple of "
                        f"{LIDAR_RECORD_BYTES} (5 float32 per point)")
    return size // LIDAR_RECORD_BYTES


def resize_for_cache(img: np.ndarray, scale: float) -> np.ndarray:
    """The image stored in the cache: ``scale`` times its native size (area filter), or itself."""
    if scale >= 1.0:
        return img
    h, w = img.shape[:2]
    size = (max(1, int(round(w * scale))), max(1, int(round(h * scale))))
    return cv2.resize(img, size, interpolation=cv2.INTER_AREA)
