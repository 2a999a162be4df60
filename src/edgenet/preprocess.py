"""Preprocessing shared by training and inference: the depth filter Z_EE +- gamma, the Canny edge
set V_d (both from clothsim.edges, the functions the world labels with) and the network input.

The network input is the filtered depth, centred on Z_EE and scaled by gamma, so every kept pixel
lies in [-1, 1]; filtered-out and missing pixels get `background` (default 1: as far as the band
reaches). This makes the input independent of the camera distance, which the robot changes."""
from __future__ import annotations

from dataclasses import asdict, dataclass

import numpy as np

from clothsim.edges import check_depth, depth_filter, edge_set


@dataclass(frozen=True)
class Preprocess:
    gamma: float = 0.35          # m: depth filter half-width around Z_EE (world.labels.gamma)
    canny_low: float = 30.0
    canny_high: float = 60.0
    canny_aperture: int = 3
    background: float = 1.0      # network input value of filtered-out / missing pixels
    crop_multiple: int = 32      # whole-image models see the cloth's box, padded to this multiple
    crop_margin: int = 8         # px around the cloth's box

    @classmethod
    def from_dict(cls, d) -> "Preprocess":
        d = dict(d)
        unknown = set(d) - set(cls.__dataclass_fields__)
        if unknown:
            raise KeyError(f"unknown preprocess keys {sorted(unknown)}; expected some of "
                           f"{sorted(cls.__dataclass_fields__)}")
        return cls(**d)

    def to_dict(self) -> dict:
        return asdict(self)


def check_z_ee(z_ee) -> float:
    z = float(z_ee)
    if not np.isfinite(z) or z <= 0:
        raise ValueError(f"z_ee (depth of the holding gripper in the camera frame) must be a positive "
                         f"finite distance in metres, got {z_ee!r}")
    return z


def edges(depth: np.ndarray, z_ee: float, pp: Preprocess) -> np.ndarray:
    """V_d as a boolean (H, W) mask."""
    return edge_set(check_depth(depth), check_z_ee(z_ee), pp.gamma, pp.canny_low, pp.canny_high,
                    pp.canny_aperture)


def normalise(depth: np.ndarray, z_ee: float, pp: Preprocess) -> np.ndarray:
    """Network input image (float32, H x W)."""
    z = check_z_ee(z_ee)
    f = depth_filter(check_depth(depth), z, pp.gamma)
    return np.where(f > 0, (f - z) / pp.gamma, pp.background).astype(np.float32)


def cloth_box(x: np.ndarray, pp: Preprocess) -> tuple[int, int, int, int]:
    """(r0, r1, c0, c1) of the kept pixels plus margin, grown to multiples of crop_multiple and
    clipped to the frame where it fits. Raises when no pixel is kept (no cloth in the band)."""
    keep = x != pp.background
    if not keep.any():
        raise ValueError("empty cloth: no depth pixel lies within Z_EE +- gamma "
                         f"(gamma = {pp.gamma} m); check z_ee and the frame")
    H, W = x.shape
    rows, cols = np.flatnonzero(keep.any(1)), np.flatnonzero(keep.any(0))
    out = []
    for lo, hi, n in ((rows[0], rows[-1] + 1, H), (cols[0], cols[-1] + 1, W)):
        lo, hi = max(0, lo - pp.crop_margin), min(n, hi + pp.crop_margin)
        m = pp.crop_multiple
        size = -(-(hi - lo) // m) * m
        lo = max(0, min(lo - (size - (hi - lo)) // 2, n - size))
        out += [lo, lo + size]
    return tuple(int(v) for v in out)


def crop(x: np.ndarray, box, pad_value: float) -> np.ndarray:
    """x[r0:r1, c0:c1], padded with pad_value where the box leaves the frame."""
    r0, r1, c0, c1 = box
    H, W = x.shape[:2]
    out = np.full((r1 - r0, c1 - c0) + x.shape[2:], pad_value, x.dtype)
    rr0, rr1, cc0, cc1 = max(r0, 0), min(r1, H), max(c0, 0), min(c1, W)
    out[rr0 - r0:rr1 - r0, cc0 - c0:cc1 - c0] = x[rr0:rr1, cc0:cc1]
    return out


def patches(x_padded: np.ndarray, rows: np.ndarray, cols: np.ndarray, size: int) -> np.ndarray:
    """(N, size, size) windows of x_padded with top-left corners (rows, cols). For an image padded
    by pad_for_patches, (rows, cols) are the original pixels and patch i covers original rows
    rows[i] - size//2 .. rows[i] + size - size//2 - 1 (seed 003's h(p))."""
    ar = np.arange(size)
    return x_padded[(rows[:, None] + ar)[:, :, None], (cols[:, None] + ar)[:, None, :]]


def pad_for_patches(x: np.ndarray, size: int, value: float) -> np.ndarray:
    h = size // 2
    return np.pad(x, ((h, size - h - 1), (h, size - h - 1)), constant_values=value)
