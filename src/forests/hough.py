"""Hough forest of seed 000 §IV (Gall et al.): is a point visible, and where is it.

Training samples are (I, c, p): an image with its frame (bbox mode: the cloth's bounding box),
c = 1 when the point is visible, and p = (row, col) of the point normalised to the bounding box
(unused when c = 0). Each node draws at random whether it minimises the class entropy or the
offset spread D (Eq. 4) and records the choice (`objective`); leaves keep P(c) and the positions
of their visible training samples.

Inference: every tree's leaf votes with its stored positions, each weighted by the leaf's
P(visible) (and 1 / (votes at the leaf x trees)), into a Hough image in output pixels; the image
is Gaussian-filtered and its maximum is the point. P(visible) is the mean leaf P(c = 1).
"""
from __future__ import annotations

import cv2
import numpy as np

from .forest import Forest
from .tree import HOUGH, SPREADS


class HoughForest(Forest):
    task = HOUGH
    ARRAYS = Forest.ARRAYS + ("objective", "vote_start", "vote_count", "votes")

    def __init__(self, arrays: dict, hyper: dict):
        super().__init__(arrays, hyper)
        if self.hyper["n_classes"] != 2:
            raise ValueError(f"a Hough forest has 2 classes (hidden, visible), got n_classes={self.hyper['n_classes']}")
        self.hyper.update(self._task_hyper({k: hyper[k] for k in ("spread", "regression_p") if k in hyper}))

    @classmethod
    def _task_hyper(cls, kw):
        kw = dict(kw)
        kw.pop("positions", None)  # an input, not a hyperparameter
        spread = kw.pop("spread", None)
        rp = kw.pop("regression_p", None)
        if kw:
            raise TypeError(f"unexpected arguments for a Hough forest: {sorted(kw)}")
        if spread not in SPREADS:
            raise ValueError(f"spread must be one of {SPREADS}, got {spread!r}")
        if rp is None or not 0.0 <= float(rp) <= 1.0:
            raise ValueError(f"regression_p (probability that a node minimises the offset spread) must be in [0, 1], "
                             f"got {rp!r}")
        return {"spread": spread, "regression_p": float(rp)}

    @classmethod
    def _task_inputs(cls, kw, y):
        pos = kw.get("positions")
        if pos is None:
            raise ValueError("a Hough forest needs positions: (n, 2) point positions normalised to the bbox")
        pos = np.ascontiguousarray(pos, np.float32)
        if pos.shape != (y.size, 2):
            raise ValueError(f"positions must be (n, 2) = ({y.size}, 2), got {pos.shape}")
        if not np.isfinite(pos[y == 1]).all():
            raise ValueError("positions of visible samples (label 1) must be finite")
        pos = np.where(np.isfinite(pos), pos, 0).astype(np.float32)
        return {"positions": pos, "spread": kw["spread"], "regression_p": float(kw["regression_p"])}

    @classmethod
    def fit(cls, X, img, frames, visible, *, positions, spread: str, regression_p: float, **kw) -> "HoughForest":
        """Train on visibility labels (0/1) and normalised positions; see Forest.fit for the rest."""
        return super().fit(X, img, frames, np.asarray(visible).astype(np.int64), n_classes=2,
                           positions=positions, spread=spread, regression_p=regression_p, **kw)

    def votes(self, X, img, frames):
        """Per sample: P(visible) (n,), and a list of (positions (m, 2) normalised, weights (m,))."""
        leaves = self.leaves(X, img, frames)
        a = self.arrays
        pv = a["value"][leaves, 1]  # (n, trees)
        out = []
        nt = leaves.shape[1]
        for i in range(leaves.shape[0]):
            lf = leaves[i]
            cnt = a["vote_count"][lf]
            sel = np.concatenate([np.arange(s, s + c) for s, c in zip(a["vote_start"][lf], cnt)]) \
                if cnt.sum() else np.zeros(0, np.int64)
            w = np.repeat(pv[i] / np.maximum(cnt, 1) / nt, cnt).astype(np.float32)
            out.append((a["votes"][sel.astype(np.int64)], w))
        return pv.mean(1).astype(np.float32), out

    def predict(self, X, img, frames, *, bboxes, shape, sigma: float, return_maps: bool = True):
        """(P(visible) (n,), point (n, 2) (row, col) in output pixels, vote maps (n, H, W) or None).

        bboxes (n, 4): (row0, col0, height, width) of each sample's box in the output image of
        `shape` (H, W), where normalised positions are mapped. A sample whose leaves hold no vote
        gets the point (nan, nan) and an empty map."""
        p, vs = self.votes(X, img, frames)
        b = np.asarray(bboxes, np.float64).reshape(-1, 4)
        if b.shape[0] != len(vs):
            raise ValueError(f"need one bbox per sample: {len(vs)} samples, {b.shape[0]} boxes")
        H, W = (int(shape[0]), int(shape[1]))
        pts = np.full((len(vs), 2), np.nan, np.float32)
        maps = np.zeros((len(vs), H, W), np.float32) if return_maps else None
        for i, (pos, w) in enumerate(vs):
            m = vote_map(pos, w, b[i], (H, W), sigma=sigma)
            if m.max() > 0:
                r, c = np.unravel_index(int(np.argmax(m)), m.shape)
                pts[i] = (r, c)
            if return_maps:
                maps[i] = m
        return p, pts, maps


def vote_map(pos, weights, bbox, shape, *, sigma: float) -> np.ndarray:
    """Accumulate normalised votes into a (H, W) Hough image through bbox, then Gaussian-filter it."""
    if not float(sigma) > 0:
        raise ValueError(f"sigma (Gaussian filter of the Hough image, pixels) must be > 0, got {sigma!r}")
    H, W = shape
    m = np.zeros((H, W), np.float32)
    if len(pos):
        r = np.rint(bbox[0] + pos[:, 0] * bbox[2]).astype(np.int64)
        c = np.rint(bbox[1] + pos[:, 1] * bbox[3]).astype(np.int64)
        ok = (r >= 0) & (r < H) & (c >= 0) & (c < W)
        np.add.at(m, (r[ok], c[ok]), np.asarray(weights, np.float32)[ok])
    return cv2.GaussianBlur(m, (0, 0), float(sigma))
