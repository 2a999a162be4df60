"""A contact sheet PNG of random dataset frames: depth, painted hem, labels, V_d."""
from __future__ import annotations

from pathlib import Path

import cv2
import numpy as np

from .dataset import Dataset, write_png_atomic
from .states import STATE_NAMES


def colour_labels(lab: np.ndarray) -> np.ndarray:
    out = np.zeros(lab.shape + (3,), np.uint8)
    out[lab == 1] = (40, 220, 40)   # physical: green (seed 003 Fig. 1)
    out[lab == 2] = (230, 40, 40)   # non-physical: red
    return out


def depth_image(d: np.ndarray) -> np.ndarray:
    valid = d > 0
    img = np.zeros(d.shape, np.uint8)
    if valid.any():
        lo, hi = np.percentile(d[valid], [1, 99])
        img[valid] = (255 - np.clip((d[valid] - lo) / max(hi - lo, 1e-3), 0, 1) * 200).astype(np.uint8)
    return cv2.applyColorMap(img, cv2.COLORMAP_VIRIDIS)[..., ::-1] * valid[..., None]


def _tile(img: np.ndarray, text: str) -> np.ndarray:
    img = np.ascontiguousarray(img)
    cv2.putText(img, text, (6, 18), cv2.FONT_HERSHEY_SIMPLEX, 0.5, (255, 255, 255), 1, cv2.LINE_AA)
    return img


def _crop_box(mask: np.ndarray, tile_h: int, aspect: float = 0.75):
    """A crop of the frame around mask (the edges) with a margin, at the tile's aspect ratio."""
    H, W = mask.shape
    ys, xs = np.nonzero(mask)
    if len(ys) == 0:
        return np.s_[:, :]
    h = min(H, int((ys.max() - ys.min()) * 1.2) + 20)
    w = min(W, max(int(h * aspect), int((xs.max() - xs.min()) * 1.2) + 20))
    h = min(H, max(h, int(w / aspect)))
    cy, cx = (ys.max() + ys.min()) // 2, (xs.max() + xs.min()) // 2
    y0 = int(np.clip(cy - h // 2, 0, H - h))
    x0 = int(np.clip(cx - w // 2, 0, W - w))
    return np.s_[y0:y0 + h, x0:x0 + w]


def contact_sheet(root, samples: int = 8, seed: int = 0, out=None, tile_h: int = 320) -> Path:
    """Rows of (depth, painted hem, labels, V_d), each cropped to the cloth; returns the PNG path."""
    tile_w = int(tile_h * 0.75)
    ds = Dataset(root)
    rng = np.random.default_rng(seed)
    frames = [(i, v) for i in range(len(ds)) for v in range(ds.manifest.get("views", 1))]
    pick = sorted(rng.choice(len(frames), size=min(samples, len(frames)), replace=False))
    rows, cache = [], {}
    for k in pick:
        i, v = frames[k]
        c = cache.setdefault(i, ds.configuration(i))
        d = c["depth"][v]
        paint = c["rgb"][v] if "rgb" in c else (c["paint"][v][..., None] * np.array([40, 220, 40], np.uint8))
        lab = c["labels"][v]
        vd = np.repeat(((lab > 0) * 255).astype(np.uint8)[..., None], 3, 2)
        st = f"L:{STATE_NAMES[c['left_state'][v]]}"
        st2 = f"R:{STATE_NAMES[c['right_state'][v]]}"
        crop = _crop_box(lab > 0, tile_h)
        tiles = [depth_image(d), paint, colour_labels(lab), vd]
        tiles = [cv2.resize(np.ascontiguousarray(t[crop]), (tile_w, tile_h), interpolation=cv2.INTER_NEAREST)
                 for t in tiles]
        names = [f"cfg {i} view {v}: depth", "painted hem (labels only)", st, "V_d (Canny)"]
        tiles = [_tile(t, n) for t, n in zip(tiles, names)]
        cv2.putText(tiles[2], st2, (6, 36), cv2.FONT_HERSHEY_SIMPLEX, 0.5, (255, 255, 255), 1, cv2.LINE_AA)
        rows.append(np.hstack(tiles))
    sheet = np.vstack(rows)
    out = Path(out) if out else Path(root) / "contact_sheet.png"
    write_png_atomic(out, sheet)
    return out
