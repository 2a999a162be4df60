"""The towel models built on the forest library, as later systems call them.

ForestEdges   per-pixel physical / non-physical edge classifier on the edge set V_d (pixel offset
              mode, Shotton et al.): the forest counterpart of seed 003's CNNs.
HoughCorner   from a whole depth frame (bbox offset mode, seed 000 §IV), is the lateral real
              corner on a side visible, and where is it.

Both compute seed 000's channels with the parameters they were trained with (stored in the model
file) and read only the depth frame (plus V_d, or Z_EE for the cloth's depth band): what the
robot sees. The sample preparation functions here are shared by training (forests.training) and
inference, so the two cannot drift apart.
"""
from __future__ import annotations

import math
from pathlib import Path

import cv2
import numpy as np

from . import pixeltests as pt
from .channels import average_depth, check_depth, compute_channels
from .forest import Forest
from .hough import HoughForest
from .io import load_model, save_model

SIDES = ("left", "right")
CHANNEL_KEYS = ("bilateral_d", "sigma_color", "sigma_space", "blur", "focal")


def _channel_params(channels: dict) -> dict:
    missing = [k for k in CHANNEL_KEYS if k not in channels]
    if missing:
        raise ValueError(f"channel parameters missing: {missing} (config model.channels)")
    return {k: channels[k] for k in CHANNEL_KEYS}


def _filter_pad(ch: dict) -> int:
    """Pixels of context the channel filters need so that a crop computes what the full frame
    would inside it (bilateral radius, box radius + two central differences)."""
    return max(int(ch["bilateral_d"]) // 2, int(ch["blur"]) // 2 + 2) + 1


def crop_channels(depth: np.ndarray, box, ch: dict) -> np.ndarray:
    """(2, h, w) raw channels (C1, C2) of depth inside box = (r0, c0, r1, c1), exclusive ends,
    computed on the box grown by the filters' reach (clipped to the frame)."""
    H, W = depth.shape
    r0, c0, r1, c1 = box
    p = _filter_pad(ch)
    R0, C0, R1, C1 = max(0, r0 - p), max(0, c0 - p), min(H, r1 + p), min(W, c1 + p)
    d, c = compute_channels(np.ascontiguousarray(depth[R0:R1, C0:C1]), **ch)
    return np.stack([d[r0 - R0:r1 - R0, c0 - C0:c1 - C0], c[r0 - R0:r1 - R0, c0 - C0:c1 - C0]])


# --- forest_edges ---------------------------------------------------------------------------


def check_frame(depth, vd):
    check_depth(depth)
    if not isinstance(vd, np.ndarray) or vd.dtype != np.bool_:
        raise TypeError(f"vd must be a boolean numpy mask (V_d), got {getattr(vd, 'dtype', type(vd))}")
    if vd.shape != depth.shape:
        raise ValueError(f"vd has shape {vd.shape}, depth {depth.shape}: they must match")


def edge_samples(depth: np.ndarray, vd: np.ndarray, *, channels: dict, ref_window: int, max_offset: float,
                 outside_depth: float, outside_curvature: float):
    """Feature images and pixel-mode frames for the V_d pixels of one frame.

    Returns (X (1, 2, h, w), frames (n, 4), (rows, cols)) with the pixels in np.nonzero(vd) order.
    X covers the V_d bounding box grown by the farthest probe (max_offset / smallest reference
    depth), so every probe that stays inside the frame stays inside the crop: the result equals
    the full-frame computation, at a fraction of the cost and memory."""
    check_frame(depth, vd)
    ch = _channel_params(channels)
    rows, cols = np.nonzero(vd)
    if rows.size == 0:
        return np.zeros((1, 2, 1, 1), np.float32), np.zeros((0, 4), np.float32), (rows, cols)
    z = depth.astype(np.float32)
    ref = z[rows, cols]
    miss = ref <= 0
    if miss.any():  # Canny marks both sides of a silhouette: use the valid depth around them
        avg = average_depth(z, blur=ref_window)[rows[miss], cols[miss]]
        ref[miss] = avg
        if (ref <= 0).any():
            valid = z[z > 0]
            ref[ref <= 0] = float(np.median(valid)) if valid.size else 1.0
    H, W = depth.shape
    reach = int(math.ceil(float(max_offset) / float(ref.min()))) + 2
    box = (max(0, rows.min() - reach), max(0, cols.min() - reach),
           min(H, rows.max() + 1 + reach), min(W, cols.max() + 1 + reach))
    C = crop_channels(depth, box, ch)
    X = pt.feature_images(C[0], C[1], outside_depth=outside_depth, outside_curvature=outside_curvature)
    frames = pt.pixel_frames(rows - box[0], cols - box[1], ref)
    return X, frames, (rows, cols)


class ForestEdges:
    """P(physical edge) for the V_d pixels of a depth frame (classes: 0 non-physical, 1 physical)."""

    MODEL = "forest_edges"

    def __init__(self, forest: Forest, *, channels: dict, ref_window: int, info: dict | None = None):
        if forest.hyper["mode"] != "pixel" or forest.hyper["n_classes"] != 2:
            raise ValueError("forest_edges needs a 2-class forest of pixel-mode tests")
        self.forest = forest
        self.channels = _channel_params(channels)
        self.ref_window = int(ref_window)
        self.info = dict(info or {})

    def _kw(self) -> dict:
        h = self.forest.hyper
        return dict(channels=self.channels, ref_window=self.ref_window, max_offset=h["max_offset"],
                    outside_depth=h["outside_depth"], outside_curvature=h["outside_curvature"])

    def probabilities(self, depth: np.ndarray, vd: np.ndarray) -> np.ndarray:
        """P(physical) (n,) float32 for the pixels of vd, in np.nonzero(vd) order (row-major).

        depth: (H, W) float metres, 0 = missing; vd: (H, W) bool, the edge set V_d."""
        X, frames, _ = edge_samples(depth, vd, **self._kw())
        if len(frames) == 0:
            return np.zeros(0, np.float32)
        p = self.forest.predict_proba(X, np.zeros(len(frames), np.int32), frames)
        return np.ascontiguousarray(p[:, 1], np.float32)

    def save(self, path) -> Path:
        return save_model(path, self.forest, meta={"model": self.MODEL, "channels": self.channels,
                                                   "ref_window": self.ref_window, "info": self.info})

    @classmethod
    def load(cls, path) -> "ForestEdges":
        forest, meta = load_model(path, expect_class="Forest")
        if meta.get("model") != cls.MODEL:
            raise ValueError(f"{path} holds a {meta.get('model')!r} model, not {cls.MODEL!r}")
        return cls(forest, channels=meta["channels"], ref_window=meta["ref_window"], info=meta.get("info"))


# --- hough_corner ---------------------------------------------------------------------------


def lateral_corners(corner_pixels, held_corner: int, left_pixel, right_pixel):
    """(left corner, right corner) indices 0-3, or None when the held point is not a corner.

    The lateral real corners are the two corners next to the held one (clothsim.states: the
    reference corner of a lateral point is one of them). The dataset has no flat-cloth
    coordinates, so each side gets the one nearer in the image to its lateral point, assigning
    both at once (the pairing with the smaller summed distance), so the two sides never share one.
    corner_pixels (4, 2) and *_pixel (2,) are (x = column, y = row), as clothsim stores them."""
    hc = int(held_corner)
    if hc < 0:
        return None
    a, b = (hc + 1) % 4, (hc + 3) % 4
    cp = np.asarray(corner_pixels, np.float64)
    L, R = np.asarray(left_pixel, np.float64), np.asarray(right_pixel, np.float64)
    d = lambda c, p: float(np.linalg.norm(cp[c] - p))  # noqa: E731
    return (a, b) if d(a, L) + d(b, R) <= d(b, L) + d(a, R) else (b, a)


def corner_sample(depth: np.ndarray, z_ee: float, *, gamma: float, channels: dict, canonical: int | None,
                  outside_depth: float, outside_curvature: float):
    """Feature image (2, S, S) of the cloth (the depth band Z_EE +- gamma) and its bbox
    (row0, col0, height, width) in the frame, or (None, None) when no pixel is in the band.

    bbox mode normalises probe positions to the box (seed 000), so the box can be resampled to a
    canonical S x S grid (nearest neighbour: missing pixels are never blended) without changing
    what a test reads, up to the grid's resolution; canonical None keeps the box's pixels."""
    check_depth(depth)
    if not np.isfinite(z_ee):
        raise ValueError(f"z_ee must be a finite depth in metres, got {z_ee}")
    band = (depth > 0) & (np.abs(depth - float(z_ee)) <= float(gamma))
    if not band.any():
        return None, None
    rr, cc = np.nonzero(band)
    r0, r1, c0, c1 = int(rr.min()), int(rr.max()) + 1, int(cc.min()), int(cc.max()) + 1
    cloth = np.where(band, depth, 0).astype(np.float32)
    C = crop_channels(cloth, (r0, c0, r1, c1), _channel_params(channels))
    if canonical is not None:
        S = int(canonical)
        C = np.stack([cv2.resize(C[k], (S, S), interpolation=cv2.INTER_NEAREST) for k in range(2)])
    X = pt.feature_images(C[0], C[1], outside_depth=outside_depth, outside_curvature=outside_curvature)[0]
    return X, np.array([r0, c0, r1 - r0, c1 - c0], np.float32)


class HoughCorner:
    """Visibility and position of the lateral real corner on one side of the hanging towel.

    One Hough forest serves both sides: the right side is the left side of the mirrored frame
    (the camera's principal point is the image centre, so mirroring is a valid view). Training
    uses every frame twice, once per side, which doubles the data."""

    MODEL = "hough_corner"

    def __init__(self, forest: HoughForest, *, channels: dict, gamma: float, canonical: int | None,
                 sigma: float, info: dict | None = None):
        if forest.hyper["mode"] != "bbox":
            raise ValueError("hough_corner needs a Hough forest of bbox-mode tests")
        if not float(sigma) > 0:
            raise ValueError(f"sigma (Gaussian filter of the Hough image, px) must be > 0, got {sigma}")
        self.forest = forest
        self.channels = _channel_params(channels)
        self.gamma = float(gamma)
        self.canonical = None if canonical is None else int(canonical)
        self.sigma = float(sigma)
        self.info = dict(info or {})

    def sample(self, depth, z_ee):
        h = self.forest.hyper
        return corner_sample(depth, z_ee, gamma=self.gamma, channels=self.channels, canonical=self.canonical,
                             outside_depth=h["outside_depth"], outside_curvature=h["outside_curvature"])

    def predict(self, depth: np.ndarray, z_ee: float, side: str):
        """(P(visible), (row, col) in pixels as floats, vote map (H, W) float32) for `side`.

        depth: (H, W) float metres (0 = missing); z_ee: the holding gripper's depth (m). The
        point is the maximum of the Gaussian-filtered Hough image; (nan, nan) with P = 0 when no
        pixel lies in the cloth's depth band or no leaf holds a vote."""
        if side not in SIDES:
            raise ValueError(f"side must be one of {SIDES}, got {side!r}")
        check_depth(depth)
        H, W = depth.shape
        d = depth[:, ::-1] if side == "right" else depth
        X, box = self.sample(np.ascontiguousarray(d), z_ee)
        if X is None:
            return 0.0, (float("nan"), float("nan")), np.zeros((H, W), np.float32)
        S = X.shape[1:]
        p, pts, maps = self.forest.predict(X[None], np.zeros(1, np.int32),
                                           pt.bbox_frames([[0, 0, S[0], S[1]]]),
                                           bboxes=box[None], shape=(H, W), sigma=self.sigma)
        r, c = float(pts[0, 0]), float(pts[0, 1])
        vote = maps[0]
        if side == "right":
            c = W - 1 - c
            vote = np.ascontiguousarray(vote[:, ::-1])
        return float(p[0]), (r, c), vote

    def save(self, path) -> Path:
        return save_model(path, self.forest, meta={"model": self.MODEL, "channels": self.channels,
                                                   "gamma": self.gamma, "canonical": self.canonical,
                                                   "sigma": self.sigma, "mirror": True, "info": self.info})

    @classmethod
    def load(cls, path) -> "HoughCorner":
        forest, meta = load_model(path, expect_class="HoughForest")
        if meta.get("model") != cls.MODEL:
            raise ValueError(f"{path} holds a {meta.get('model')!r} model, not {cls.MODEL!r}")
        return cls(forest, channels=meta["channels"], gamma=meta["gamma"], canonical=meta["canonical"],
                   sigma=meta["sigma"], info=meta.get("info"))
