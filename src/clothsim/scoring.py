"""Ground-truth outcome of an unfolding attempt, from the mesh. Scoring only, never the policy.

Unfolded (seed 003: "the physical edges form a square"): the two grippers hold two adjacent
corners of the cloth (within corner_tol of material distance each), and the cloth, projected onto
the camera's image plane, covers at least min_coverage of its flat area."""
from __future__ import annotations

import cv2
import numpy as np


def held_corners(scene, held: list, tol: float) -> list[int]:
    """Corner index (0-3) held by each gripper, -1 where a gripper holds no corner."""
    out = []
    for h in held:
        h = np.asarray(h, int)
        if len(h) == 0:
            out.append(-1)
            continue
        d = np.linalg.norm(scene.uv[scene.corners] - scene.uv[h].mean(0), axis=1)
        k = int(np.argmin(d))
        out.append(k if d[k] <= tol else -1)
    return out


def coverage(scene, T_wc: np.ndarray, resolution: float) -> float:
    """Area of the union of the mesh's quads projected orthographically onto the camera's image
    plane (rasterised at `resolution` metres), over the flat cloth's area."""
    R, t = T_wc[:3, :3], T_wc[:3, 3]
    xy = ((scene.verts - t) @ R)[:, :2]
    lo = xy.min(0)
    pix = np.rint((xy - lo) / resolution).astype(np.int32)
    H, W = pix[:, 1].max() + 2, pix[:, 0].max() + 2
    img = np.zeros((H, W), np.uint8)
    I = scene.index
    quads = np.stack([I[:-1, :-1], I[1:, :-1], I[1:, 1:], I[:-1, 1:]], -1).reshape(-1, 4)
    cv2.fillPoly(img, list(pix[quads]), 1)
    flat = scene.cloth.width * scene.cloth.height
    return float(img.sum() * resolution ** 2 / flat)


def outcome(scene, held: list, T_wc: np.ndarray, cfg) -> dict:
    hc = held_corners(scene, held, cfg["corner_tol"])
    adjacent = hc[0] >= 0 and hc[1] >= 0 and (hc[0] - hc[1]) % 4 in (1, 3)
    cov = coverage(scene, T_wc, cfg["resolution"])
    return {"held_corners": hc, "adjacent_corners": bool(adjacent), "coverage": cov,
            "unfolded": bool(adjacent and cov >= cfg["min_coverage"])}
