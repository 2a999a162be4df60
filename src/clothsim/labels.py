"""Edge labels: seed 003's painted-hem procedure, and an exact labelling from the mesh.

Class map values: BACKGROUND = 0, PHYSICAL = 1 (hem), NON_PHYSICAL = 2 (folds, V_d - Y_hat).
"""
from __future__ import annotations

import cv2
import numpy as np

from .camera import project

BACKGROUND, PHYSICAL, NON_PHYSICAL = 0, 1, 2


def disk(r: int) -> np.ndarray:
    return cv2.getStructuringElement(cv2.MORPH_ELLIPSE, (2 * int(r) + 1, 2 * int(r) + 1))


# HSV value below which a pixel is too dark to be paint: only the unlit gaps between layers
# (the renderer's paint is never this dark); not a paper number, so not a config key.
PAINT_MIN_VALUE = 40


def paint_mask(rgb: np.ndarray, cfg) -> np.ndarray:
    """Colour segmentation of the painted hem (the only use of colour in the project)."""
    hsv = cv2.cvtColor(rgb, cv2.COLOR_RGB2HSV)
    h0, h1 = cfg["paint_hue"]
    return (hsv[..., 0] >= h0) & (hsv[..., 0] <= h1) & (hsv[..., 1] >= cfg["paint_min_saturation"]) \
        & (hsv[..., 2] >= PAINT_MIN_VALUE)


def near(mask: np.ndarray, radius: int) -> np.ndarray:
    return cv2.dilate(mask.astype(np.uint8), disk(radius)) > 0


def class_map(vd: np.ndarray, physical: np.ndarray) -> np.ndarray:
    out = np.zeros(vd.shape, np.uint8)
    out[vd] = NON_PHYSICAL
    out[vd & physical] = PHYSICAL
    return out


def painted_labels(vd: np.ndarray, rgb: np.ndarray, cfg) -> tuple[np.ndarray, np.ndarray]:
    """(Y_hat, paint): V_d pixels within label_radius of painted pixels, and the paint mask."""
    paint = paint_mask(rgb, cfg)
    return vd & near(paint, cfg["label_radius"]), paint


def border_points(verts: np.ndarray, border: np.ndarray, spacing: float) -> np.ndarray:
    """Points every `spacing` metres along the closed mesh border (vertex loop `border`)."""
    a = verts[border]
    b = np.roll(a, -1, axis=0)
    n = np.maximum(1, np.ceil(np.linalg.norm(b - a, axis=1) / spacing).astype(int))
    return np.concatenate([a[i] + np.linspace(0, 1, n[i], endpoint=False)[:, None] * (b[i] - a[i])
                           for i in range(len(a))])


def visible(uv: np.ndarray, z: np.ndarray, depth_true: np.ndarray, tol: float) -> np.ndarray:
    """Points whose pixel shows nothing nearer than z - tol (background counts as nothing)."""
    h, w = depth_true.shape
    ui, vi = np.rint(uv[:, 0]).astype(int), np.rint(uv[:, 1]).astype(int)
    inside = (ui >= 0) & (ui < w) & (vi >= 0) & (vi < h) & (z > 0)
    out = np.zeros(len(z), bool)
    d = depth_true[vi[inside], ui[inside]]
    out[inside] = (d == 0) | (d >= z[inside] - tol)
    return out


def exact_hem_mask(verts, border, K, T_wc, depth_true, cfg, vis_tol) -> np.ndarray:
    """Pixels of the mesh border that the camera sees (projected, depth-tested)."""
    pts = border_points(verts, border, cfg["exact_sample"])
    uv, z = project(pts, K, T_wc)
    ok = visible(uv, z, depth_true, vis_tol)
    mask = np.zeros(depth_true.shape, np.uint8)
    ui, vi = np.rint(uv[ok, 0]).astype(int), np.rint(uv[ok, 1]).astype(int)
    mask[vi, ui] = 1
    return mask > 0


def exact_labels(vd, verts, border, K, T_wc, depth_true, cfg, vis_tol) -> np.ndarray:
    return vd & near(exact_hem_mask(verts, border, K, T_wc, depth_true, cfg, vis_tol), cfg["exact_radius"])


def precision_recall(pred: np.ndarray, truth: np.ndarray) -> tuple[int, int, int]:
    """Counts (true positives, predicted positives, actual positives) of the physical class."""
    return int((pred & truth).sum()), int(pred.sum()), int(truth.sum())


def hem_texture(size: int, width_m: float, cloth_w: float, cloth_h: float, cfg) -> np.ndarray:
    """RGB texture of the cloth with a painted band of width_m along all four borders."""
    tex = np.empty((size, size, 3), np.uint8)
    tex[:] = (np.asarray(cfg["cloth_rgb"]) * 255).astype(np.uint8)
    bu = max(1, int(round(width_m / cloth_w * size)))
    bv = max(1, int(round(width_m / cloth_h * size)))
    paint = (np.asarray(cfg["paint_rgb"]) * 255).astype(np.uint8)
    tex[:, :bu] = paint
    tex[:, -bu:] = paint
    tex[:bv, :] = paint
    tex[-bv:, :] = paint
    return tex
