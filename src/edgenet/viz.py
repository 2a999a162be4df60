"""Pictures: predicted edges over the depth frame (green physical, red non-physical), with the
label's verdict (errors drawn as white)."""
from __future__ import annotations

import numpy as np

from clothsim.dataset import write_png_atomic

from .frames import PHYSICAL


def edge_panel(x: np.ndarray, vd: np.ndarray, prob: np.ndarray, labels: np.ndarray | None, pp,
               threshold: float, crop_to_cloth: bool = True) -> np.ndarray:
    """(H, W, 3) uint8 RGB: grey depth, edge pixels coloured by prediction; left half predicted,
    right half the labels, side by side."""
    grey = np.where(x == pp.background, 0, (1.0 - (x + 1) / 2) * 180 + 40).astype(np.uint8)
    base = np.repeat(grey[..., None], 3, 2)
    pred, lab = base.copy(), base.copy()
    r, c = np.nonzero(vd)
    phys = prob[r, c] > threshold
    pred[r[phys], c[phys]] = (0, 220, 0)
    pred[r[~phys], c[~phys]] = (230, 30, 30)
    if labels is not None:
        lp = labels[r, c] == PHYSICAL
        lab[r[lp], c[lp]] = (0, 220, 0)
        lab[r[~lp], c[~lp]] = (230, 30, 30)
        wrong = phys != lp
        pred[r[wrong], c[wrong]] = (255, 255, 255)
    keep = x != pp.background
    if crop_to_cloth and keep.any():
        rows, cols = np.flatnonzero(keep.any(1)), np.flatnonzero(keep.any(0))
        r0, r1 = max(0, rows[0] - 10), rows[-1] + 10
        c0, c1 = max(0, cols[0] - 10), cols[-1] + 10
        pred, lab = pred[r0:r1, c0:c1], lab[r0:r1, c0:c1]
    return np.ascontiguousarray(np.concatenate([pred, lab], 1))


def save_png(path, rgb: np.ndarray) -> None:
    write_png_atomic(path, rgb)
