"""A contact sheet PNG of random dataset frames: depth, painted hem, labels, V_d."""
from __future__ import annotations

from pathlib import Path

import cv2
import numpy as np

from .dataset import Dataset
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


def contact_sheet(root, samples: int = 8, seed: int = 0, out=None) -> Path:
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
        st = f"L:{STATE_NAMES[c['left_state'][v]]} R:{STATE_NAMES[c['right_state'][v]]}"
        rows.append(np.hstack([_tile(depth_image(d), f"cfg {i} view {v} depth"),
                               _tile(paint.copy(), "painted hem (labels only)"),
                               _tile(colour_labels(lab), st),
                               _tile(vd, "V_d (Canny)")]))
    sheet = np.vstack(rows)
    out = Path(out) if out else Path(root) / "contact_sheet.png"
    cv2.imwrite(str(out), cv2.cvtColor(sheet, cv2.COLOR_RGB2BGR))
    return out
