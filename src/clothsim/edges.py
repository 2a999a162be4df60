"""Seed 003's depth preprocessing: keep Z_EE +- gamma, then Canny gives the edge set V_d.

Shared by label generation here and by the classifiers' training and inference (edgenet).
"""
from __future__ import annotations

import cv2
import numpy as np


def check_depth(depth, name: str = "depth") -> np.ndarray:
    """A depth frame must be a finite 2D float array in metres (0 = missing pixel)."""
    if not isinstance(depth, np.ndarray):
        raise TypeError(f"{name} must be a numpy array, got {type(depth).__name__}")
    if depth.ndim != 2:
        raise ValueError(f"{name} must be 2D (H, W), got shape {depth.shape}")
    if depth.dtype.kind != "f":
        raise TypeError(f"{name} must be float metres (float32/float64), got dtype {depth.dtype}")
    if not np.isfinite(depth).all():
        raise ValueError(f"{name} contains NaN or inf; missing pixels must be 0")
    if (depth < 0).any():
        raise ValueError(f"{name} contains negative depths")
    return depth


def depth_filter(depth: np.ndarray, z_ee: float, gamma: float) -> np.ndarray:
    """Zero every pixel outside Z_EE +- gamma (and the missing ones)."""
    check_depth(depth)
    keep = (depth > 0) & (np.abs(depth - z_ee) <= gamma)
    return np.where(keep, depth, 0.0).astype(np.float32)


def to_uint8(filtered: np.ndarray, z_ee: float, gamma: float) -> np.ndarray:
    """Map Z_EE - gamma .. Z_EE + gamma to 1..255 (0 = filtered out) for Canny."""
    img = np.clip((filtered - (z_ee - gamma)) / (2 * gamma) * 254.0 + 1.0, 1, 255)
    return np.where(filtered > 0, img, 0).astype(np.uint8)


def edge_set(depth: np.ndarray, z_ee: float, gamma: float, low: float, high: float,
             aperture: int = 3) -> np.ndarray:
    """V_d: boolean mask of Canny edges of the filtered depth frame."""
    f = depth_filter(depth, z_ee, gamma)
    return cv2.Canny(to_uint8(f, z_ee, gamma), float(low), float(high), apertureSize=int(aperture)) > 0
