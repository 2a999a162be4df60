"""Seed 003's corner analysis on one frame: the cloth's silhouette, its leftmost and rightmost
perimeter points, the edges that leave each point and their classes, and the folding pattern.

Inputs are what a robot has: a depth frame, Z_EE, and per-pixel edge classes (from the edge
classifier, or ground truth in the named oracle mode). The state codes are clothsim.states' codes,
so the analysis can be scored against the mesh's ground truth."""
from __future__ import annotations

import heapq
from dataclasses import dataclass, field

import cv2
import numpy as np

from clothsim.states import BACKWARD, FORWARD_HIDDEN, FORWARD_VISIBLE, REAL_CORNER, STATE_NAMES, UNKNOWN

PHYSICAL, NONPHYSICAL = 1, 2  # edge label coding of the datasets and EdgeResult.label_map()


@dataclass
class Branch:
    pixels: np.ndarray        # (n, 2) row, col of the edge pixels of this branch near the point
    p_physical: float         # mean P(physical) over them
    physical: bool
    on_contour: float         # fraction of its pixels on the silhouette's outline


@dataclass
class Lateral:
    side: str
    pixel: tuple              # (col, row) of the lateral perimeter point
    state: int = UNKNOWN
    branches: list = field(default_factory=list)
    corner: tuple | None = None   # (col, row): the real corner to grasp (real / forward visible)
    path: list | None = None      # [(col, row), ...]: the physical edge to follow (forward hidden)
    reason: str = ""
    p: float | None = None        # the learned corner-state classifier's P(state) (pattern: learned)
    probs: list | None = None     # (pattern: learned) its probabilities of the 5 states, for the records
    geometric: int | None = None  # (pattern: learned) the geometric pattern's state it replaced
    present: float | None = None  # (pattern: learned, with the corner locator) its P(a free corner in the window)
    grab: tuple | None = None     # (locator.override_p) (col, row): a free corner the locator is sure of, to
    grab_p: float | None = None   # grasp instead of the pattern's action; and the locator's P(present) there

    @property
    def state_name(self) -> str:
        return STATE_NAMES[self.state]


def label_edges(labels: np.ndarray):
    """(rows, cols, P(physical)) of an edge label map (0 none, PHYSICAL, NONPHYSICAL; P is 0 or 1):
    labels fed to analyse as an edge classifier's output would be."""
    rows, cols = np.nonzero(labels)
    return rows, cols, (labels[rows, cols] == PHYSICAL).astype(np.float32)


def silhouette(depth: np.ndarray, z_ee: float, gamma: float, close_px: int) -> np.ndarray:
    """The cloth: the largest connected part of the depth band Z_EE +- gamma, small holes closed."""
    band = ((depth > 0) & (np.abs(depth - z_ee) <= gamma)).astype(np.uint8)
    if close_px > 0:
        k = cv2.getStructuringElement(cv2.MORPH_ELLIPSE, (2 * close_px + 1, 2 * close_px + 1))
        band = cv2.morphologyEx(band, cv2.MORPH_CLOSE, k)
    n, lab, stats, _ = cv2.connectedComponentsWithStats(band, connectivity=8)
    if n <= 1:
        return np.zeros(depth.shape, bool)
    big = 1 + int(np.argmax(stats[1:, cv2.CC_STAT_AREA]))
    return lab == big


def outline(mask: np.ndarray) -> np.ndarray:
    """(n, 2) col, row of the outer contour of a mask, in order."""
    cs, _ = cv2.findContours(mask.astype(np.uint8), cv2.RETR_EXTERNAL, cv2.CHAIN_APPROX_NONE)
    if not cs:
        return np.zeros((0, 2), int)
    return max(cs, key=len)[:, 0, :]


def outline_band(contour: np.ndarray, shape, width: int) -> np.ndarray:
    """Boolean mask of the pixels within a band of `width` px along a closed outline."""
    band = np.zeros(shape, np.uint8)
    cv2.polylines(band, [contour.reshape(-1, 1, 2).astype(np.int32)], True, 1, int(width))
    return band.astype(bool)


def lateral_pixels(contour: np.ndarray, tie_px: float) -> dict:
    """Leftmost and rightmost contour points; where several share the extreme column (within
    tie_px), the middle one of them."""
    out = {}
    for side, sign in (("left", 1), ("right", -1)):
        u = sign * contour[:, 0]
        ties = contour[u <= u.min() + tie_px]
        ties = ties[np.argsort(ties[:, 1])]
        out[side] = tuple(int(v) for v in ties[len(ties) // 2])
    return out


def _branches(point, rows, cols, prob, contour_mask, cfg) -> list[Branch]:
    """The edges that leave the point: runs of edge pixels met walking once round a circle of
    ring_px about it (Canny's lines thickened by link_px so that a diagonal line is not missed).
    A branch's pixels are the edge pixels within ring_width_px of the circle in its angular span."""
    c0, r0 = point
    R = float(cfg["ring_px"])
    w = float(cfg["ring_width_px"])
    d = np.hypot(rows - r0, cols - c0)
    near = d <= R + w + cfg["link_px"] + 1
    if not near.any():
        return []
    rr, cc, pp, dd = rows[near], cols[near], prob[near], d[near]
    S = int(np.ceil(R + w)) + cfg["link_px"] + 2
    img = np.zeros((2 * S + 1, 2 * S + 1), np.uint8)
    img[rr - r0 + S, cc - c0 + S] = 1
    if cfg["link_px"] > 0:
        img = cv2.dilate(img, np.ones((2 * cfg["link_px"] + 1,) * 2, np.uint8))
    n = int(np.ceil(2 * np.pi * R * 2))
    th = np.arange(n) * 2 * np.pi / n
    hit = img[np.rint(S + R * np.sin(th)).astype(int), np.rint(S + R * np.cos(th)).astype(int)] > 0
    if not hit.any():
        return []
    if hit.all():
        return []   # the point sits inside a blob of edges: no pattern
    k0 = int(np.argmin(hit))                # start the walk on a gap
    hit, th = np.roll(hit, -k0), np.roll(th, -k0)
    runs, k = [], 0
    while k < n:
        if hit[k]:
            j = k
            while j + 1 < n and hit[j + 1]:
                j += 1
            runs.append((th[k], th[j]))
            k = j + 1
        else:
            k += 1
    ang = np.arctan2(rr - r0, cc - c0) % (2 * np.pi)
    band = np.abs(dd - R) <= w
    out = []
    pad = float(cfg["branch_pad_px"]) / R
    for a, b in runs:
        a, b = a % (2 * np.pi), b % (2 * np.pi)
        if a <= b:
            m = band & (ang >= a - pad) & (ang <= b + pad)
        else:
            m = band & ((ang >= a - pad) | (ang <= b + pad))
        if m.sum() < cfg["min_px"]:
            continue
        p = float(pp[m].mean())
        out.append(Branch(np.stack([rr[m], cc[m]], 1), p, p > cfg["threshold"],
                          float(contour_mask[rr[m], cc[m]].mean())))
    return out


def _trace(start: Branch, point, phys_mask: np.ndarray, contour_mask: np.ndarray, cfg) -> list:
    """Follow the physical edge from a branch into the cloth: the shortest-path tree over physical
    edge pixels (8-connected, gaps up to link_px) from the branch, away from the lateral point,
    then the path to the farthest pixel reached, as (col, row) points from the lateral point on."""
    H, W = phys_mask.shape
    c0, r0 = point
    keep = phys_mask.copy()
    rr, cc = np.ogrid[:H, :W]
    keep &= (rr - r0) ** 2 + (cc - c0) ** 2 > cfg["inner_px"] ** 2
    if cfg["link_px"] > 0:
        k = np.ones((2 * cfg["link_px"] + 1,) * 2, np.uint8)
        reach = cv2.dilate(keep.astype(np.uint8), k).astype(bool)
    else:
        reach = keep
    lab = cv2.connectedComponents(reach.astype(np.uint8), connectivity=8)[1]
    seeds = lab[start.pixels[:, 0], start.pixels[:, 1]]
    seeds = seeds[seeds > 0]
    if not len(seeds):
        return []
    comp = keep & (lab == np.bincount(seeds).argmax())
    pts = np.argwhere(comp)
    if len(pts) < cfg["min_len_px"]:
        return []
    # geodesic distances from the lateral point over the component's pixels (Dijkstra on the grid)
    idx = -np.ones((H, W), int)
    idx[pts[:, 0], pts[:, 1]] = np.arange(len(pts))
    dist = np.full(len(pts), np.inf)
    parent = -np.ones(len(pts), int)
    heap = []
    for i in np.flatnonzero(np.hypot(pts[:, 0] - r0, pts[:, 1] - c0) <= cfg["inner_px"] + cfg["reach_px"] + 1):
        dist[i] = np.hypot(pts[i, 0] - r0, pts[i, 1] - c0)
        heapq.heappush(heap, (dist[i], i))
    L = cfg["link_px"] + 1
    offs = [(a, b) for a in range(-L, L + 1) for b in range(-L, L + 1) if (a or b)]
    while heap:
        dcur, i = heapq.heappop(heap)
        if dcur > dist[i]:
            continue
        r, c = pts[i]
        for a, b in offs:
            y, x = r + a, c + b
            if 0 <= y < H and 0 <= x < W and idx[y, x] >= 0:
                j = idx[y, x]
                nd = dcur + np.hypot(a, b)
                if nd < dist[j]:
                    dist[j], parent[j] = nd, i
                    heapq.heappush(heap, (nd, j))
    ok = np.isfinite(dist)
    if not ok.any():
        return []
    end = int(np.flatnonzero(ok)[np.argmax(dist[ok])])
    path = []
    while end >= 0:
        path.append((int(pts[end, 1]), int(pts[end, 0])))
        end = parent[end]
    return [tuple(point)] + path[::-1]


def _first_turn(path: list, cfg):
    """Index in path of the first vertex of its simplified polyline that turns by more than
    corner_angle_deg (a corner of the hem), or None when the edge runs on without a corner."""
    if len(path) < 3:
        return None
    poly = cv2.approxPolyDP(np.asarray(path, np.int32).reshape(-1, 1, 2), cfg["simplify_px"], False)[:, 0, :]
    for k in range(1, len(poly) - 1):
        a, b = poly[k] - poly[k - 1], poly[k + 1] - poly[k]
        if np.linalg.norm(a) < cfg["min_segment_px"] or np.linalg.norm(b) < cfg["min_segment_px"]:
            continue
        cosang = float(a @ b / (np.linalg.norm(a) * np.linalg.norm(b)))
        if np.degrees(np.arccos(np.clip(cosang, -1, 1))) >= cfg["corner_angle_deg"]:
            return tuple(int(v) for v in poly[k])
    return None


def lowest_point(mask: np.ndarray) -> tuple:
    """(col, row) of the silhouette's lowest pixel (the middle one of a flat bottom). A towel
    hanging from one corner hangs along its diagonal, so this is the corner diagonal to the held
    one: measured on data/paper_train_s0 (160 frames), within 2.1 px of it in 99 % of frames, and
    an adjacent corner was never within 12 px of it (scripts/lowest_point.py)."""
    rr, cc = np.nonzero(mask)
    low = cc[rr == rr.max()]
    return int(np.median(low)), int(rr.max())


def _near(p, q, r: float) -> bool:
    return q is not None and float(np.hypot(p[0] - q[0], p[1] - q[1])) <= r


def analyse(depth: np.ndarray, z_ee: float, gamma: float, vd_rows, vd_cols, prob, cfg,
            held_px=None) -> dict:
    """Folding pattern of one frame: {"left": Lateral, "right": Lateral, "mask": silhouette}.

    A lateral point with two edges leaving it, both physical, is a real corner (where they meet at
    less than straight_deg; a straight run of hem is followed down to its corner, which is then a
    visible forward fold's corner: the extreme point is a bulge of the sheet); two edges with
    one (or both) non-physical, a pseudo corner folded backward; three or more, folded forward.
    For a forward fold the physical edge that runs into the cloth is followed: where it turns (a
    hem corner) or simply ends, the real corner is visible there; where it ends against a
    non-physical edge (it runs under a fold), the corner is hidden and that edge is the path for
    Follow-Edge. Anything else is unknown.

    Two corners are never the one to grasp: the lowest point of the silhouette (the corner
    diagonal to the held one) and the held corner at held_px (the presenting gripper's pixel).
    A hem whose first turn is one of them is followed the other way from the lateral point."""
    mask = silhouette(depth, z_ee, gamma, int(cfg["close_px"]))
    out = {"mask": mask}
    if mask.sum() < cfg["min_cloth_px"]:
        for side in ("left", "right"):
            out[side] = Lateral(side, (-1, -1), UNKNOWN, reason="no cloth in the depth band")
        return out
    contour = outline(mask)
    cmask = outline_band(contour, mask.shape, cfg["contour_px"])
    rows, cols = np.asarray(vd_rows), np.asarray(vd_cols)
    prob = np.asarray(prob, np.float32)
    low = lowest_point(mask)
    R = float(cfg["diagonal_px"])

    def excluded(p) -> str:
        if _near(p, low, R):
            return "the lowest point (the corner diagonal to the held one)"
        if _near(p, held_px, R):
            return "the held corner"
        return ""

    phys = np.zeros(mask.shape, bool)
    phys[rows[prob > cfg["threshold"]], cols[prob > cfg["threshold"]]] = True
    nonphys = np.zeros(mask.shape, bool)
    nonphys[rows[prob <= cfg["threshold"]], cols[prob <= cfg["threshold"]]] = True
    out["geometry"] = {"phys": phys, "nonphys": nonphys, "contour_mask": cmask, "excluded": excluded}
    for side, px in lateral_pixels(contour, cfg["tie_px"]).items():
        br = _branches(px, rows, cols, prob, cmask, cfg)
        lat = Lateral(side, px, branches=br)
        out[side] = lat
        n = len(br)
        if n == 2:
            if all(b.physical for b in br):
                dirs = [(b.pixels[:, ::-1] - np.asarray(px)).mean(0) for b in br]
                dirs = [d / (np.linalg.norm(d) + 1e-9) for d in dirs]
                angle = float(np.degrees(np.arccos(np.clip(dirs[0] @ dirs[1], -1, 1))))
                if angle < cfg["straight_deg"]:
                    bad = excluded(px)
                    if bad:
                        lat.reason = f"two physical edges at {angle:.0f} deg, but at {bad}"
                    else:
                        lat.state, lat.corner, lat.reason = REAL_CORNER, px, f"two physical edges at {angle:.0f} deg"
                    continue
                # the point lies on a straight run of hem: its corner is further along that hem,
                # down it first; a hem that leads to an excluded corner is followed the other way
                order = sorted(range(2), key=lambda k: -dirs[k][1])
                why = "without a corner"
                for k in order:
                    path = _trace(br[k], px, phys, cmask, cfg)
                    turn = _first_turn(path, cfg) if len(path) >= 2 else None
                    if turn is None:
                        continue
                    bad = excluded(turn)
                    if bad:
                        why = "leading to " + bad
                        continue
                    lat.state, lat.corner = FORWARD_VISIBLE, turn
                    lat.path = path[: path.index(turn) + 1]
                    lat.reason = f"straight physical edge ({angle:.0f} deg), corner further along the hem"
                    break
                else:
                    lat.reason = f"straight physical edge ({angle:.0f} deg) {why}"
            else:
                lat.state, lat.reason = BACKWARD, "two edges, not both physical"
        elif n >= 3:
            inner = min(br, key=lambda b: b.on_contour)
            if not inner.physical:
                lat.reason = f"{n} edges, the inner one non-physical"
                continue
            path = _trace(inner, px, phys, cmask, cfg)
            if len(path) < 2:
                lat.reason = f"{n} edges, the inner physical edge could not be followed"
                continue
            turn = _first_turn(path, cfg)
            end = path[-1]
            r0, r1 = max(end[1] - cfg["junction_px"], 0), end[1] + cfg["junction_px"] + 1
            c0, c1 = max(end[0] - cfg["junction_px"], 0), end[0] + cfg["junction_px"] + 1
            under = bool(nonphys[r0:r1, c0:c1].any())
            bad = excluded(turn if turn is not None else end)
            if bad and (turn is not None or not under):
                lat.reason = f"{n} edges, the inner hem leads to {bad}"
            elif turn is not None:
                lat.state, lat.corner, lat.reason = FORWARD_VISIBLE, turn, f"{n} edges, inner hem turns at a corner"
                lat.path = path[: path.index(turn) + 1]
            elif not under:
                lat.state, lat.corner, lat.path = FORWARD_VISIBLE, end, path
                lat.reason = f"{n} edges, inner hem ends in the open: the corner"
            else:
                lat.state, lat.path = FORWARD_HIDDEN, path
                lat.reason = f"{n} edges, inner hem runs under a non-physical edge"
        else:
            lat.reason = f"{n} edge(s) leave the point"
    return out


def locate(analysis: dict, lat: Lateral, state: int, cfg) -> tuple:
    """Where to act on lateral point `lat` when its state comes from elsewhere (the learned
    corner-state classifier, statenet): (corner (col, row) | None, path [(col, row), ...] | None,
    note). Reuses what analyse found when it agrees; otherwise follows the lateral point's
    physical edges (innermost first) to the first hem corner, or to where the hem ends."""
    g = analysis.get("geometry")
    if g is None or lat.pixel[0] < 0:
        return None, None, "no cloth"
    px, excluded = lat.pixel, g["excluded"]
    if state == REAL_CORNER:
        bad = excluded(px)
        return (None, None, f"at {bad}") if bad else (px, None, "the lateral point")
    if state not in (FORWARD_VISIBLE, FORWARD_HIDDEN):
        return None, None, ""
    if lat.state == state and (lat.corner is not None or state == FORWARD_HIDDEN) and (lat.path or lat.corner):
        return lat.corner, lat.path, "as the geometric analysis"
    for b in sorted((b for b in lat.branches if b.physical), key=lambda b: b.on_contour):
        path = _trace(b, px, g["phys"], g["contour_mask"], cfg)
        if len(path) < 2:
            continue
        turn = _first_turn(path, cfg)
        end = turn if turn is not None else path[-1]
        if state == FORWARD_HIDDEN:
            return None, path, "the physical edge leaving the point"
        if not excluded(end):
            return end, path[: path.index(end) + 1], ("the hem's first corner" if turn is not None
                                                     else "where the hem ends")
    return None, None, "no physical edge to follow from the point"
