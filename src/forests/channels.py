"""Seed 000's two feature channels: C1 bilateral-filtered depth, C2 mean curvature H (Eq. 1).

Both take a depth frame in metres with 0 = missing. Every parameter is keyword-only and has no
default here: the values live in configs/model/forest_*.yaml (`model.channels`) and are stored
with each trained model, so that training and inference filter the same way.
"""
from __future__ import annotations

import cv2
import numpy as np

from clothsim.edges import check_depth  # noqa: F401  (the towel models check frames with it too)


def _kernel_size(k, name: str) -> int:
    k = int(k)
    if k < 1:
        raise ValueError(f"{name} must be a positive kernel size, got {k}")
    return k


def depth_channel(depth: np.ndarray, *, bilateral_d: int, sigma_color: float, sigma_space: float) -> np.ndarray:
    """C1: depth smoothed by a bilateral filter (edge-preserving, so folds stay sharp).

    sigma_color is in metres: missing pixels (0) are metres away from the cloth and get no weight,
    and they stay 0 afterwards.
    """
    check_depth(depth)
    d = _kernel_size(bilateral_d, "bilateral_d")
    if sigma_color <= 0 or sigma_space <= 0:
        raise ValueError(f"sigma_color and sigma_space must be > 0, got {sigma_color}, {sigma_space}")
    z = np.ascontiguousarray(depth, dtype=np.float32)
    out = cv2.bilateralFilter(z, d, float(sigma_color), float(sigma_space))
    out[z == 0] = 0.0
    return out


def average_depth(depth: np.ndarray, *, blur: int) -> np.ndarray:
    """Box-filtered depth that ignores missing pixels (normalised convolution), 0 where none."""
    k = _kernel_size(blur, "blur")
    z = np.ascontiguousarray(depth, dtype=np.float32)
    m = (z > 0).astype(np.float32)
    num = cv2.blur(z * m, (k, k), borderType=cv2.BORDER_REPLICATE)
    den = cv2.blur(m, (k, k), borderType=cv2.BORDER_REPLICATE)
    return np.where(den > 1e-6, num / np.maximum(den, 1e-6), 0.0).astype(np.float32)


def mean_curvature(depth: np.ndarray, *, blur: int, focal: float) -> np.ndarray:
    """C2: mean curvature H of seed 000 Eq. 1, in 1/m, of the surface z = f(x, y) seen by the camera.

    The depth is first average-filtered (seed 000); derivatives are numpy central differences
    converted to metric ones with the local pixel pitch z/focal, then
        E = 1 + fx^2, F = fx fy, G = 1 + fy^2, (L, M, N) = (fxx, fxy, fyy) / sqrt(1 + fx^2 + fy^2)
        H = (E N + G L - 2 F M) / (2 (E G - F^2)).
    Sign: H > 0 where the surface bulges toward the camera (+1/R at the front of a sphere of
    radius R), H < 0 in a hollow, 0 on a plane. 0 at missing pixels.
    """
    check_depth(depth)
    if not focal > 0:
        raise ValueError(f"focal must be a positive focal length in pixels, got {focal}")
    z = average_depth(depth, blur=blur).astype(np.float64)
    valid = z > 0
    # metres per pixel at each pixel (pinhole camera, small-angle): z / f
    inv_pitch = np.where(valid, float(focal) / np.where(valid, z, 1.0), 0.0)
    zy, zx = np.gradient(z)
    fx, fy = zx * inv_pitch, zy * inv_pitch
    fxy_, fxx = np.gradient(fx)
    fyy, fyx = np.gradient(fy)
    fxx, fyy = fxx * inv_pitch, fyy * inv_pitch
    fxy = 0.5 * (fxy_ + fyx) * inv_pitch
    E, F, G = 1 + fx * fx, fx * fy, 1 + fy * fy
    w = np.sqrt(1 + fx * fx + fy * fy)
    L, M, N = fxx / w, fxy / w, fyy / w
    H = (E * N + G * L - 2 * F * M) / (2 * (E * G - F * F))
    # central differences reach one (then two) pixels: no value where a neighbour is missing
    ok = valid.copy()
    ok[1:-1, 1:-1] &= valid[:-2, 1:-1] & valid[2:, 1:-1] & valid[1:-1, :-2] & valid[1:-1, 2:]
    return np.where(ok & np.isfinite(H), H, 0.0).astype(np.float32)


def compute_channels(depth: np.ndarray, *, bilateral_d: int, sigma_color: float, sigma_space: float,
                     blur: int, focal: float) -> tuple[np.ndarray, np.ndarray]:
    """(C1 depth, C2 mean curvature), both float32 (H, W); 0 marks missing pixels in C1."""
    return (depth_channel(depth, bilateral_d=bilateral_d, sigma_color=sigma_color, sigma_space=sigma_space),
            mean_curvature(depth, blur=blur, focal=focal))


def reference_depth(depth_ch: np.ndarray, *, window: int) -> np.ndarray:
    """Depth used to scale per-pixel offsets (Shotton et al.): the pixel's own depth, or where it is
    missing (Canny marks both sides of a silhouette) the mean valid depth of a window around it,
    or the frame's median valid depth. Never 0 on a frame with any valid pixel."""
    z = np.asarray(depth_ch, np.float32)
    out = np.where(z > 0, z, average_depth(z, blur=window))
    if (out <= 0).any():
        valid = z[z > 0]
        out = np.where(out > 0, out, float(np.median(valid)) if valid.size else 1.0)
    return out.astype(np.float32)
