"""Pictures a person would rather look at than read: contact sheets and BEV maps.

BEV pictures put ego x (forward) up and ego y (left) to the left, as a driver sees the road; the
ego car is drawn red with a white arrow pointing forward. Every BEV picture has a legend strip
under its panels (class swatches, the ego car, the class set of the dataset) and a title per
panel. Only the classes the sample has labels for are drawn (``valid``, the cache's per-sample
``bev_valid``): a Lyft sample has no map layers, so its road and lane are neither drawn nor scored.

Text is drawn with matplotlib's bundled DejaVu Sans (Pillow), so the same inputs give the same
pixels: no clock, no randomness.
"""
from __future__ import annotations

import functools
from pathlib import Path

import cv2
import matplotlib
import numpy as np
from PIL import Image, ImageDraw, ImageFont

CLASS_RGB = {"vehicle": (30, 110, 255), "road": (120, 120, 120), "lane": (40, 200, 40)}
EGO_RGB = (220, 20, 20)
TEXT_RGB = (20, 20, 40)          # legend text; anti-aliased on white it never equals a class colour
BAR_RGB = (32, 32, 32)           # header and title rows
DATASET_NAMES = {"nuscenes": "nuScenes", "lyft": "Lyft"}
DRAW_ORDER = ("road", "lane", "vehicle")     # later on top
LIDAR_MAX_DEPTH = 50.0           # m; the far end of the depth colours of points_on_image
FONT = Path(matplotlib.get_data_path()) / "fonts" / "ttf" / "DejaVuSans.ttf"


# --------------------------------------------------------------------------------------------
# Text, legend and title rows
# --------------------------------------------------------------------------------------------

@functools.lru_cache(maxsize=8)
def _font(size: int) -> ImageFont.FreeTypeFont:
    return ImageFont.truetype(str(FONT), size)


def text_width(text: str, size: int = 12) -> int:
    return int(np.ceil(_font(size).getlength(text)))


def put_text(img: np.ndarray, xy: tuple[int, int], text: str, size: int = 12, rgb=TEXT_RGB) -> None:
    """Draw ``text`` on the RGB uint8 image in place, top-left corner at ``xy``."""
    pil = Image.fromarray(img)
    ImageDraw.Draw(pil).text(xy, text, font=_font(size), fill=tuple(rgb))
    img[...] = np.asarray(pil)


def _wrap(text: str, width: int, size: int) -> list[str]:
    lines, line = [], ""
    for word in text.split(" "):
        trial = f"{line} {word}" if line else word
        if line and text_width(trial, size) > width:
            lines.append(line)
            line = word
        else:
            line = trial
    return lines + [line]


def text_bar(width: int, lines: list[str], size: int = 13, rgb=(255, 255, 255), bg=BAR_RGB) -> np.ndarray:
    """A dark strip with one line of text per entry of ``lines`` (the header of a sheet)."""
    step = size + 7
    bar = np.full((step * len(lines) + 4, width, 3), bg, np.uint8)
    for i, line in enumerate(lines):
        put_text(bar, (6, 3 + i * step), line, size, rgb)
    return bar


def ego_icon(img: np.ndarray, top: int, left: int, bottom: int, right: int) -> None:
    """The ego car in the box rows [top, bottom), cols [left, right): red, a white arrow forward (up)."""
    img[top:bottom, left:right] = EGO_RGB
    h, w = bottom - top, right - left
    if h >= 6 and w >= 4:
        cx = (left + right - 1) / 2
        half = max(1.0, w / 2 - 2)
        tri = np.array([[cx, top + 1], [cx - half, top + 1 + min(h / 2, 2 * half)],
                        [cx + half, top + 1 + min(h / 2, 2 * half)]])
        cv2.fillPoly(img, [np.round(tri).astype(np.int32)], (255, 255, 255))


def legend_strip(width: int, classes: list[str], notes: list[str] = (), size: int = 12,
                 depth_m: float | None = None) -> np.ndarray:
    """White strip: a swatch and name per class of ``classes``, the ego car with the orientation,
    optionally the LiDAR depth colours up to ``depth_m``, then one (wrapped) line per note."""
    step, pad, sw = size + 9, 8, size
    img = np.full((step, width, 3), 255, np.uint8)
    x, y = pad, (step - sw) // 2
    for name in classes:
        img[y:y + sw, x:x + sw] = TEXT_RGB
        img[y + 1:y + sw - 1, x + 1:x + sw - 1] = CLASS_RGB[name]
        put_text(img, (x + sw + 4, y - 2), name, size)
        x += sw + 4 + text_width(name, size) + 14
    ego_icon(img, y - 2, x + 1, y + sw + 2, x + 1 + max(10, sw * 5 // 6))
    label = "ego car (forward \u2191, left \u2190)"
    put_text(img, (x + sw + 4, y - 2), label, size)
    x += sw + 4 + text_width(label, size) + 14
    if depth_m is not None:
        put_text(img, (x, y - 2), "LiDAR depth: near", size)
        x += text_width("LiDAR depth: near", size) + 4
        cmap = matplotlib.colormaps["turbo"]
        ramp = np.array([cmap(1.0 - t)[:3] for t in np.linspace(0, 1, 80)]) * 255
        img[y:y + sw, x:x + 80] = np.round(ramp).astype(np.uint8)[None]
        put_text(img, (x + 84, y - 2), f"far ({depth_m:g} m)", size)
    rows = [img]
    for note in notes:
        for line in _wrap(note, width - 2 * pad, size):
            row = np.full((step, width, 3), 255, np.uint8)
            put_text(row, (pad, (step - sw) // 2 - 2), line, size)
            rows.append(row)
    out = np.concatenate(rows, 0)
    out[0] = (200, 200, 200)                                              # a line over the strip
    return np.concatenate([out, np.full((3, width, 3), 255, np.uint8)], 0)


def titled_row(blocks: list[tuple[np.ndarray, str]], size: int = 12, gap: int = 2) -> np.ndarray:
    """Blocks of equal height side by side, ``gap`` dark columns apart, each with its title in a
    dark row above it (so no title covers a map)."""
    h = blocks[0][0].shape[0]
    sep = np.full((h, gap, 3), BAR_RGB, np.uint8)
    parts, titles = [], []
    for i, (img, title) in enumerate(blocks):
        if i:
            parts.append(sep)
        parts.append(img)
        bar = np.full((size + 8, img.shape[1] + (gap if i else 0), 3), BAR_RGB, np.uint8)
        put_text(bar, (4 + (gap if i else 0), 2), title, size, (255, 255, 255))
        titles.append(bar)
    return np.concatenate([np.concatenate(titles, 1), np.concatenate(parts, 1)], 0)


# --------------------------------------------------------------------------------------------
# Classes of a sample, per-sample IoU
# --------------------------------------------------------------------------------------------

def shown_classes(classes: list[str], valid=None) -> list[str]:
    """The classes of ``classes`` the sample has labels for (``valid`` (K,) bool; None: all)."""
    return [c for k, c in enumerate(classes) if valid is None or bool(valid[k])]


def class_set_note(dataset: str, classes: list[str], valid=None) -> str:
    """What the picture holds, e.g. "nuScenes classes: vehicle, road, lane" or, for labels
    without map layers, "Lyft: vehicles only (no map layers)"."""
    name = DATASET_NAMES.get(dataset, dataset)
    prefix = f"{name}: " if name else ""
    shown = shown_classes(classes, valid)
    missing = [c for c in classes if c not in shown]
    if not missing:
        return f"{name + ' ' if name else ''}classes: {', '.join(shown)}"
    if shown == ["vehicle"]:
        return f"{prefix}vehicles only (no map layers): {' and '.join(missing)} not labelled, so not drawn"
    return f"{prefix}{', '.join(shown)} ({', '.join(missing)} not labelled, so not drawn)"


def sample_iou(pred: np.ndarray, gt: np.ndarray, classes: list[str], valid=None) -> dict[str, float | None]:
    """Per-class IoU of one sample, prediction (K, X, Y) vs ground truth (K, X, Y), both thresholded
    at 0.5; fractions in [0, 1]. None for a class absent from both (empty union) or not labelled
    (``valid`` False), never 1 or a division by zero."""
    p, g = np.asarray(pred) > 0.5, np.asarray(gt) > 0.5
    out = {}
    for k, name in enumerate(classes):
        union = int((p[k] | g[k]).sum())
        labelled = valid is None or bool(valid[k])
        out[name] = int((p[k] & g[k]).sum()) / union if labelled and union else None
    return out


def iou_text(iou: dict[str, float | None], unlabelled: list[str] = ()) -> str:
    """"IoU of this sample, prediction vs ground truth (%): vehicle 12.3 · road 65.0 · lane n/a"
    and a note on n/a and on the ``unlabelled`` classes (not scored)."""
    parts = [f"{c} {'n/a' if v is None else f'{100 * v:.1f}'}" for c, v in iou.items()]
    notes = (["n/a: the class is in neither"] if any(v is None for v in iou.values()) else []) + \
        ([f"{', '.join(unlabelled)}: not labelled, not scored"] if unlabelled else [])
    return "IoU of this sample, prediction vs ground truth (%): " + " \u00b7 ".join(parts) + \
        (f"   ({'; '.join(notes)})" if notes else "")


def extent_note(shape: tuple[int, ...], cell_m: float) -> str:
    x, y = shape[-2:]
    return f"BEV {x * cell_m:g} m x {y * cell_m:g} m around the ego car, {cell_m:g} m cells; white: no class"


# --------------------------------------------------------------------------------------------
# BEV pictures and contact sheets
# --------------------------------------------------------------------------------------------

def bev_picture(labels: np.ndarray, classes: list[str], scale: int = 2, cell_m: float = 0.5,
                shown: list[str] | None = None, size: int | None = None) -> np.ndarray:
    """(K, X, Y) {0,1} -> RGB uint8 picture, +x (forward) up and +y (left) left, the ego car red
    with a forward arrow. ``shown``: the classes drawn (default all); ``size``: the picture's side
    in pixels (default ``scale`` px a cell)."""
    k, x, y = labels.shape
    shown = classes if shown is None else shown
    img = np.full((x, y, 3), 255, np.uint8)
    for name in DRAW_ORDER:
        if name in classes and name in shown:
            img[labels[classes.index(name)] > 0.5] = CLASS_RGB[name]
    img = np.ascontiguousarray(np.rot90(img, 2))            # row 0 = far ahead (+x), col 0 = far left (+y)
    h, w = (size, size) if size else (x * scale, y * scale)
    if (h, w) != (x, y):
        img = cv2.resize(img, (w, h), interpolation=cv2.INTER_NEAREST)
    fr, fc = h / x, w / y
    cx, cy = x // 2, y // 2
    hl, hw = max(1, int(round(2.3 / cell_m))), max(1, int(round(0.95 / cell_m)))
    ego_icon(img, int(round((cx - hl) * fr)), int(round((cy - hw) * fc)),
             int(round((cx + hl) * fr)), int(round((cy + hw) * fc)))
    return img


def points_on_image(img: np.ndarray, uvd: np.ndarray, max_depth: float = LIDAR_MAX_DEPTH, radius: int = 1,
                    height: int = 360) -> np.ndarray:
    """The image resized to ``height`` with LiDAR points (P, 3) (native u, v, depth) drawn on it,
    coloured by depth (turbo: near red, far blue)."""
    s = height / img.shape[0]
    out = cv2.resize(img, (int(round(img.shape[1] * s)), height), interpolation=cv2.INTER_LINEAR)
    uvd = np.concatenate([(uvd[:, :2] + 0.5) * s - 0.5, uvd[:, 2:]], 1)
    cmap = matplotlib.colormaps["turbo"]
    order = np.argsort(-uvd[:, 2])
    for u, v, d in uvd[order]:
        r, g, b, _ = cmap(1.0 - min(d / max_depth, 1.0))
        cv2.circle(out, (int(u), int(v)), radius, (int(r * 255), int(g * 255), int(b * 255)), -1)
    return out


def _camera_grid(images: list[np.ndarray], titles: list[str], height: int) -> np.ndarray:
    """Camera tiles ``height`` px high with their channel titles, in rows of three (as given)."""
    tiles = []
    for img, title in zip(images, titles):
        t = cv2.resize(img, (int(img.shape[1] * height / img.shape[0]), height))
        cv2.putText(t, title, (4, 14), cv2.FONT_HERSHEY_SIMPLEX, 0.4, (255, 255, 0), 1, cv2.LINE_AA)
        tiles.append(t)
    w = max(t.shape[1] for t in tiles)
    tiles = [cv2.copyMakeBorder(t, 0, 0, 0, w - t.shape[1], cv2.BORDER_CONSTANT) for t in tiles]
    tiles += [np.zeros_like(tiles[0])] * (-len(tiles) % 3)
    return np.concatenate([np.concatenate(tiles[i:i + 3], 1) for i in range(0, len(tiles), 3)], 0)


def contact_sheet(images: list[np.ndarray], titles: list[str], labels: np.ndarray, classes: list[str],
                  header: str, cell_m: float = 0.5, valid=None, dataset: str = "") -> np.ndarray:
    """Six camera tiles in two rows (front row, back row) plus the BEV labels (K, X, Y) of the
    sample on the right, a header on top and the legend under them."""
    grid = _camera_grid(images, titles, 180)
    shown = shown_classes(classes, valid)
    bev = bev_picture(labels, classes, cell_m=cell_m, shown=shown, size=grid.shape[0])
    body = titled_row([(grid, "cameras, LiDAR points coloured by depth"), (bev, "BEV labels (ground truth)")])
    legend = legend_strip(body.shape[1], shown, [class_set_note(dataset, classes, valid),
                                                 extent_note(labels.shape, cell_m)], depth_m=LIDAR_MAX_DEPTH)
    return np.concatenate([text_bar(body.shape[1], [header]), body, legend], 0)


def save_rgb(path: Path, img: np.ndarray):
    path.parent.mkdir(parents=True, exist_ok=True)
    cv2.imwrite(str(path), np.ascontiguousarray(img[..., ::-1]))


# --------------------------------------------------------------------------------------------
# Prediction pictures (model issue): cameras + predicted BEV + ground truth, as the paper's Fig. 3
# --------------------------------------------------------------------------------------------

def denormalise(image: np.ndarray) -> np.ndarray:
    """(3, H, W) ImageNet-normalised float -> (H, W, 3) uint8 RGB."""
    mean = np.array([0.485, 0.456, 0.406], np.float32)[:, None, None]
    std = np.array([0.229, 0.224, 0.225], np.float32)[:, None, None]
    return np.clip((image * std + mean) * 255.0, 0, 255).astype(np.uint8).transpose(1, 2, 0)


def prediction_notes(dataset: str, classes: list[str], valid, shape, cell_m: float) -> list[str]:
    """The legend lines of a prediction sheet under its swatches."""
    return ["Both panels: a cell takes its class's colour where the class is present "
            "(prediction: network probability > 0.5; ground truth: the labels); road under lane under vehicle.",
            f"{class_set_note(dataset, classes, valid)}.  {extent_note(shape, cell_m)}"]


def prediction_sheet(cameras: list[np.ndarray], titles: list[str], pred: np.ndarray, gt: np.ndarray,
                     classes: list[str], header: str, height: int = 120, valid=None, dataset: str = "",
                     cell_m: float = 0.5) -> np.ndarray:
    """Cameras in two rows of three (as given) on the left; the predicted BEV (K, X, Y) and the
    ground truth side by side on the right, each as tall as the camera block; the header with the
    sample's per-class IoU on top, the legend under them. ``valid`` (K,): the classes labelled for
    this sample (the others are neither drawn nor scored); ``dataset``: the cache's dataset kind.
    RGB uint8."""
    grid = _camera_grid(cameras, titles, height)
    shown = shown_classes(classes, valid)
    side = grid.shape[0]
    panels = [(bev_picture(labels, classes, cell_m=cell_m, shown=shown, size=side), name)
              for name, labels in (("prediction (p > 0.5)", pred), ("ground truth", gt))]
    body = titled_row([(grid, "cameras (network input)"), *panels])
    iou = {c: v for c, v in sample_iou(pred, gt, classes, valid).items() if c in shown}
    top = text_bar(body.shape[1], [header, iou_text(iou, [c for c in classes if c not in shown])])
    legend = legend_strip(body.shape[1], shown, prediction_notes(dataset, classes, valid, gt.shape, cell_m))
    return np.concatenate([top, body, legend], 0)
