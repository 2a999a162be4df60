"""The per-frame pipeline shared by the torch models and the ONNX runtime (torch-free): V_d, the
cloth's box, and which network sees what, then Eq. 5's fusion."""
from __future__ import annotations

from dataclasses import dataclass
import numpy as np

from .preprocess import Preprocess, cloth_box, crop, edges, normalise

METHODS = ("local", "global", "fused", "own")


def fuse(p_local: np.ndarray, p_global: np.ndarray, beta: float) -> np.ndarray:
    """Seed 003 Eq. 5: Y = beta * Y_local + (1 - beta) * Y_global."""
    if not 0.0 <= beta <= 1.0:
        raise ValueError(f"beta must lie in [0, 1], got {beta}")
    return beta * p_local + (1.0 - beta) * p_global


@dataclass
class EdgeResult:
    vd: np.ndarray          # (H, W) bool edge set
    rows: np.ndarray        # edge pixel coordinates
    cols: np.ndarray
    prob: np.ndarray        # P(physical) per edge pixel
    physical: np.ndarray    # bool per edge pixel (prob > threshold)

    def label_map(self) -> np.ndarray:
        """(H, W) uint8: 0 not an edge, 1 physical, 2 non-physical (the datasets' coding)."""
        m = np.zeros(self.vd.shape, np.uint8)
        m[self.rows, self.cols] = np.where(self.physical, 1, 2)
        return m


def check_fusion(beta, threshold) -> tuple[float, float]:
    """(beta, threshold) as floats, or an error that names the bad one: both are probabilities."""
    out = []
    for name, v in (("beta", beta), ("threshold", threshold)):
        try:
            f = float(v)
        except (TypeError, ValueError):
            raise TypeError(f"{name} must be a number in [0, 1], got {v!r}") from None
        if not 0.0 <= f <= 1.0:      # NaN fails too
            raise ValueError(f"{name} must lie in [0, 1], got {v!r}")
        out.append(f)
    return out[0], out[1]


class EdgePipeline:
    """Subclasses supply the three networks as functions:
    _local(x, rows, cols) -> P per pixel; _global(x_box) -> P map; _own(x_box, vd_box) -> P map."""

    # beta (Eq. 5) and the physical threshold come from the caller's config (evaluate.yaml:
    # beta, threshold); no default here, so that no copy of the paper's value can drift
    pp: Preprocess
    beta: float
    threshold: float
    available: tuple = ()

    def _local(self, x, rows, cols): raise NotImplementedError
    def _global(self, xb): raise NotImplementedError
    def _own(self, xb, vb): raise NotImplementedError

    def _need(self, name):
        if name not in self.available:
            raise ValueError(f"no {name} network loaded (have: {list(self.available) or 'none'})")

    def probabilities(self, depth: np.ndarray, z_ee: float, methods=METHODS) -> tuple[np.ndarray, dict]:
        """(V_d, {method: P(physical) per edge pixel, in np.nonzero(V_d) order})."""
        methods = tuple(methods)
        bad = set(methods) - set(METHODS)
        if bad:
            raise ValueError(f"unknown methods {sorted(bad)}; expected some of {METHODS}")
        vd = edges(depth, z_ee, self.pp)
        x = normalise(depth, z_ee, self.pp)
        box = cloth_box(x, self.pp)          # raises on an empty cloth
        rows, cols = np.nonzero(vd)
        if not len(rows):
            return vd, {m: np.zeros(0, np.float32) for m in methods}
        xb = crop(x, box, self.pp.background)
        rb, cb = rows - box[0], cols - box[2]
        out = {}
        if "local" in methods or "fused" in methods:
            self._need("local")
            out["local"] = np.asarray(self._local(x, rows, cols), np.float32)
        if "global" in methods or "fused" in methods:
            self._need("global")
            out["global"] = np.asarray(self._global(xb), np.float32)[rb, cb]
        if "fused" in methods:
            out["fused"] = fuse(out["local"], out["global"], self.beta)
        if "own" in methods:
            self._need("own")
            vb = crop(vd.astype(np.float32), box, 0.0)
            out["own"] = np.asarray(self._own(xb, vb), np.float32)[rb, cb]
        return vd, {m: out[m] for m in methods}

    def predict(self, depth: np.ndarray, z_ee: float, method: str = "own") -> EdgeResult:
        vd, p = self.probabilities(depth, z_ee, (method,))
        rows, cols = np.nonzero(vd)
        return EdgeResult(vd, rows, cols, p[method], p[method] > self.threshold)


def z_ee_from(T_wc: np.ndarray, gripper_position: np.ndarray) -> float:
    """Z_EE: depth of the holding gripper in the camera frame, from calibration (T_wc camera-to-
    world, OpenCV axes) and the gripper's world position."""
    T = np.asarray(T_wc, float)
    if T.shape != (4, 4):
        raise ValueError(f"extrinsics must be a 4x4 camera-to-world matrix, got shape {T.shape}")
    g = np.asarray(gripper_position, float).reshape(-1)
    if g.size < 3 or not np.isfinite(g[:3]).all():
        raise ValueError(f"gripper_position must hold a finite x, y, z, got {gripper_position!r}")
    return float((g[:3] - T[:3, 3]) @ T[:3, 2])
