"""Ground-truth state of the lateral (leftmost / rightmost) points, from the mesh. Scoring only.

The rule (tolerances in world/towel.yaml `states`):
  1. The lateral point is the vertex with the smallest (left) / largest (right) image column.
  2. UNKNOWN when the held point is not a corner, or the lateral point lies within corner_tol
     (material distance) of the held corner or of the corner diagonally opposite it.
  3. Its reference corner c is the nearer, in material (flat-cloth) distance g, of the two other
     corners. g <= corner_tol: REAL_CORNER.
  4. c visible (nothing lies more than visibility_tol in front of it): FORWARD_VISIBLE (the corner
     shows inside the silhouette, on a flap folded toward the camera).
  5. c hidden: when the rest of the sheet (vertices at material distance >= g from c) passes
     BEHIND c, near its line of sight (within 1.5 grid spacings), c is tucked in front of the
     sheet under its own flap: FORWARD_HIDDEN. Otherwise the sheet hides c from in front: BACKWARD.
     (`behind_m`: how far behind c the nearest such layer lies. `ray_behind_m`: the same in depth, where the
     sheet's mesh triangles cross c's exact pixel ray; not used by the rule. scripts/hidden_turn.py
     reads both.)
  6. c outside the image, or g > max_fold * diagonal: UNKNOWN.
"""
from __future__ import annotations

import numpy as np

from .camera import project
from .labels import visible

REAL_CORNER, BACKWARD, FORWARD_VISIBLE, FORWARD_HIDDEN, UNKNOWN = range(5)
STATE_NAMES = ("real_corner", "folded_backward", "forward_visible", "forward_hidden", "unknown")
# Rule 5's line-of-sight radius, in grid spacings: wide enough that a ray through c meets at least
# one vertex of a sheet lying behind it, narrow enough not to reach round c's own flap. Part of the
# mesh discretisation, not a tolerance of the state definition (those are config).
LINE_OF_SIGHT_SPACINGS = 1.5


def ray_hits(uv: np.ndarray, z: np.ndarray, faces: np.ndarray, pixel) -> tuple[np.ndarray, np.ndarray]:
    """(face indices, depths) of the triangles whose image covers `pixel`: where the pixel's ray
    crosses the mesh (1/z interpolated over each projected triangle, as perspective requires)."""
    A, B, C = (uv[faces[:, k]] for k in range(3))
    e1, e2, q = B - A, C - A, np.asarray(pixel, float) - A
    den = e1[:, 0] * e2[:, 1] - e2[:, 0] * e1[:, 1]
    with np.errstate(divide="ignore", invalid="ignore"):
        l1 = (q[:, 0] * e2[:, 1] - e2[:, 0] * q[:, 1]) / den
        l2 = (e1[:, 0] * q[:, 1] - q[:, 0] * e1[:, 1]) / den
    l0 = 1.0 - l1 - l2
    ok = np.flatnonzero((np.abs(den) > 1e-12) & (l0 >= 0) & (l1 >= 0) & (l2 >= 0) & (z[faces] > 0).all(1))
    inv = l0[ok] / z[faces[ok, 0]] + l1[ok] / z[faces[ok, 1]] + l2[ok] / z[faces[ok, 2]]
    return ok, 1.0 / inv


def ray_layer_behind(scene, cv: int, g: float, uv, z, gap: float) -> float | None:
    """How far behind vertex cv (m, in camera depth z: the distance along the ray is this over the
    cosine of the ray's angle to the optical axis) the nearest triangle of the rest of the sheet
    (face centre at material distance >= g; rule 5 tests vertices) crosses cv's pixel ray, more
    than `gap` behind it; None without one.
    Triangles that contain cv are its own surface and are left out."""
    faces = scene.faces[~(scene.faces == cv).any(1)]
    idx, d = ray_hits(uv, z, faces, uv[cv])
    mat = np.linalg.norm(scene.uv[faces[idx]].mean(1) - scene.uv[cv], axis=1)
    behind = (mat >= g) & (d > z[cv] + gap)
    return float((d[behind] - z[cv]).min()) if behind.any() else None


def held_corner(scene, held: np.ndarray, tol: float) -> int:
    """Index (0-3) of the corner the gripper holds, or -1 when it does not hold a corner."""
    if len(held) == 0:
        return -1
    p = scene.uv[held].mean(0)
    d = np.linalg.norm(scene.uv[scene.corners] - p, axis=1)
    k = int(np.argmin(d))
    return k if d[k] <= tol else -1


def lateral_states(scene, held_by_holder: np.ndarray, K, T_wc, depth_true, cfg) -> dict:
    """State, vertex, pixel and reference corner of the left and right lateral points."""
    verts = scene.verts.copy()
    uv, z = project(verts, K, T_wc)
    vis = visible(uv, z, depth_true, cfg["visibility_tol"])
    hc = held_corner(scene, held_by_holder, cfg["held_corner_tol"])
    diag = float(np.hypot(scene.cloth.width, scene.cloth.height))
    mat = scene.uv
    h, w = depth_true.shape
    out = {}
    for side, v in (("left", int(np.argmin(uv[:, 0]))), ("right", int(np.argmax(uv[:, 0])))):
        rec = {"vertex": v, "pixel": uv[v].tolist(), "corner": -1, "g": float("nan"), "state": UNKNOWN}
        out[side] = rec
        if hc < 0:
            continue
        gd = lambda c: float(np.linalg.norm(mat[scene.corners[c]] - mat[v]))
        rec["diag_m"] = gd((hc + 2) % 4)   # to the corner diagonal to the held one (rule 2's other end)
        if min(gd(hc), rec["diag_m"]) <= cfg["corner_tol"]:
            continue
        cands = [(hc + 1) % 4, (hc + 3) % 4]
        gs = [gd(c) for c in cands]
        c = cands[int(np.argmin(gs))]
        g, cv = min(gs), scene.corners[c]
        rec.update(corner=int(c), g=g)
        cu, cvv = np.rint(uv[cv]).astype(int)
        if g <= cfg["corner_tol"]:
            rec["state"] = REAL_CORNER
        elif g > cfg["max_fold"] * diag or not (0 <= cu < w and 0 <= cvv < h):
            rec["state"] = UNKNOWN
        elif vis[cv]:
            rec["state"] = FORWARD_VISIBLE
        else:
            rest = np.linalg.norm(mat - mat[cv], axis=1) >= g
            r_px = K[0, 0] * LINE_OF_SIGHT_SPACINGS * max(scene.cloth.spacing) / z[cv]
            near_ray = rest & (np.linalg.norm(uv - uv[cv], axis=1) <= r_px)
            behind = near_ray & (z > z[cv] + cfg["layer_gap"])
            rec["state"] = FORWARD_HIDDEN if behind.any() else BACKWARD
            rec["behind_m"] = float((z[behind] - z[cv]).min()) if behind.any() else None   # the nearest such layer
            rec["ray_behind_m"] = ray_layer_behind(scene, cv, g, uv, z, cfg["layer_gap"])
    out["held_corner"] = hc
    out["corner_pixels"] = uv[scene.corners].tolist()
    out["corner_visible"] = vis[scene.corners].tolist()
    return out
