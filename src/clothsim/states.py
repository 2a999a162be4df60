"""Ground-truth state of the lateral (leftmost / rightmost) points, from the mesh. Scoring only.

The rule (tolerances in world/towel.yaml `states`):
  1. The lateral point is the vertex with the smallest (left) / largest (right) image column.
  2. Its reference corner c is the nearer, in material (flat-cloth) distance g, of the cloth's
     corners other than the held one and the one diagonally opposite it.
  3. g <= corner_tol: REAL_CORNER.
  4. g > max_fold * diagonal, or the held point is not a corner: UNKNOWN.
  5. The flap (vertices nearer c than 0.8 g) is folded when its mean normal makes more than
     fold_angle degrees with the mean normal of the sheet just beyond the fold (distance g..g+5 cm);
     not folded: UNKNOWN (a hem with no corner at the lateral point).
  6. Folded: the fold is FORWARD when at least flap_visible_min of the flap's vertices are visible
     (the flap lies on the camera's side), else BACKWARD; a forward fold is VISIBLE or HIDDEN by
     the visibility of corner c itself.
"""
from __future__ import annotations

import numpy as np

from .camera import project
from .labels import visible

REAL_CORNER, BACKWARD, FORWARD_VISIBLE, FORWARD_HIDDEN, UNKNOWN = range(5)
STATE_NAMES = ("real_corner", "folded_backward", "forward_visible", "forward_hidden", "unknown")


def vertex_normals(verts: np.ndarray, index: np.ndarray) -> np.ndarray:
    grid = verts[index]  # (nx, ny, 3)
    du = np.gradient(grid, axis=0)
    dv = np.gradient(grid, axis=1)
    n = np.cross(du, dv)
    n /= np.linalg.norm(n, axis=-1, keepdims=True) + 1e-12
    out = np.zeros_like(verts)
    out[index.ravel()] = n.reshape(-1, 3)
    return out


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
    vis_tol = cfg["visibility_tol"]
    vis = visible(uv, z, depth_true, vis_tol)
    hc = held_corner(scene, held_by_holder, cfg["held_corner_tol"])
    normals = vertex_normals(verts, scene.index)
    diag = float(np.hypot(scene.cloth.width, scene.cloth.height))
    out = {}
    for side, v in (("left", int(np.argmin(uv[:, 0]))), ("right", int(np.argmax(uv[:, 0])))):
        rec = {"vertex": v, "pixel": uv[v].tolist(), "corner": -1, "g": float("nan")}
        if hc < 0:
            rec["state"] = UNKNOWN
            out[side] = rec
            continue
        cands = [(hc + 1) % 4, (hc + 3) % 4]
        mat = scene.uv
        gs = [float(np.linalg.norm(mat[scene.corners[c]] - mat[v])) for c in cands]
        c = cands[int(np.argmin(gs))]
        g = min(gs)
        cv = scene.corners[c]
        rec.update(corner=int(c), g=g)
        if g <= cfg["corner_tol"]:
            state = REAL_CORNER
        elif g > cfg["max_fold"] * diag:
            state = UNKNOWN
        else:
            dist = np.linalg.norm(mat - mat[cv], axis=1)
            flap = dist < 0.8 * g
            main = (dist >= g) & (dist <= g + 0.05)
            nf, nm = normals[flap].mean(0), normals[main].mean(0)
            cosang = float(nf @ nm / (np.linalg.norm(nf) * np.linalg.norm(nm) + 1e-12))
            if cosang > np.cos(np.radians(cfg["fold_angle"])):
                state = UNKNOWN
            elif vis[flap].mean() >= cfg["flap_visible_min"]:
                state = FORWARD_VISIBLE if vis[cv] else FORWARD_HIDDEN
            else:
                state = BACKWARD
        rec["state"] = state
        out[side] = rec
    out["held_corner"] = hc
    out["corner_pixels"] = uv[scene.corners].tolist()
    out["corner_visible"] = vis[scene.corners].tolist()
    return out
