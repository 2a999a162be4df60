"""Does a folded-back hem stay folded on a hanging cloth? Unfolding cloth b's misread folds lie
near its border (docs/hem_distance.txt), where its soft hem rolls back; a training shape change
that folds the towel's hem back would give the edge models such folds, if the fold held. This
tries it: each configuration hangs from a corner (the datasets' initial position, no corner shape
change); the free hand pinches a few border points (not corners, `--clear` m of material from the
held corner), lays each `width` in from the border over one face of the sheet (following that spot
as the sheet swings, so the fold forms), lets go and the cloth settles. A fold counts as formed /
kept when, before the release / after the settle, the pinched vertex lies within `--touch` m of a
vertex at least 2.5 cm away in the flat sheet (a layer of the fold); a flat hem's nearest such
vertex is its diagonal neighbour, about 2.8 cm on the training towel's 2 cm grid.
Scoring only; it changes no dataset. About 30 s per configuration per worker.

    python scripts/hem_fold_persistence.py --cloth train --cloth b --configurations 6
    python scripts/hem_fold_persistence.py --cloth train --set cloth.young=0.9e6 --set cloth.thickness=0.9e-3
"""
from __future__ import annotations

import argparse
import sys
from multiprocessing import get_context

import numpy as np

import unfolding  # noqa: F401  (import before clothsim)

FAR = 0.025   # m (flat sheet): a vertex this far from the pinched one belongs to another layer of a fold


def nearest_layer(scene, v: int) -> float:
    """Spatial distance (m) from vertex v to the nearest vertex at least FAR from it in the flat sheet."""
    md = np.linalg.norm(scene.uv - scene.uv[v], axis=1)
    sd = np.linalg.norm(scene.verts - scene.verts[v], axis=1)
    return float(np.min(np.where(md >= FAR, sd, np.inf)))


def fold_hem(world, v: int, width: float, side: float, gap: float, follow_s: float, tol: float) -> tuple[float, float]:
    """Fold the hem at border vertex v back by `width` (m) onto one face (side +1: the camera's);
    returns (nearest_layer before the release, after the settle)."""
    from clothsim.world import FREE, HOLDER

    sc, rb = world.scene, world.robot
    nx, ny = world.cloth.grid
    i, j = (int(a) for a in sc.ij[v])
    di, dj = (1 if i == 0 else -1 if i == nx - 1 else 0), (1 if j == 0 else -1 if j == ny - 1 else 0)
    cell = world.cloth.width / (nx - 1) if di else world.cloth.height / (ny - 1)
    m = min(2.0 * width / cell, float((nx - 1) if di else (ny - 1)) - 1.0)
    lo = int(np.floor(m))
    a, b = sc.index[i + di * lo, j + dj * lo], sc.index[i + di * (lo + 1), j + dj * (lo + 1)]
    k = {int(x): n for n, x in enumerate(sc.border)}[v]
    prev, nxt = int(sc.border[k - 1]), int(sc.border[(k + 1) % len(sc.border)])
    eye = world.view_pose(0.0)[:3, 3]

    def spot(height: float) -> np.ndarray:
        # 2 * width in from the border in the flat sheet, `height` off the chosen face, where it is now
        V = sc.verts
        target = V[a] + (m - lo) * (V[b] - V[a])
        n = np.cross(V[nxt] - V[prev], target - V[v])
        n /= np.linalg.norm(n) + 1e-12
        n = n if n @ (eye - V[v]) >= 0 else -n
        return target + side * n * height

    with world._scripted():          # the world's scripted moves: no settle after each
        if not rb.grasp_vertex(FREE, v).ok:
            return float("nan"), float("nan")
        mid = sc.gripper_mocap[FREE]
        step = rb.cfg["speed"] * sc.dt
        for height in (max(width, gap), gap):      # over the face, then down onto it
            for _ in range(int(follow_s / sc.dt)):
                d = spot(height) - sc.data.mocap_pos[mid]
                dist = float(np.linalg.norm(d))
                if dist < tol:
                    break
                sc.data.mocap_pos[mid] += d * min(1.0, step / dist)
                sc.step()
        before = nearest_layer(sc, v)
        rb.release(FREE)
        rb.move(FREE, [world.cfg["robot"]["home"][FREE]])
    sc.settle()
    if not rb.holding(HOLDER):
        raise RuntimeError(f"the holding gripper lost the cloth while the hem at vertex {v} was folded")
    return before, nearest_layer(sc, v)


def run(job):
    cfg, seed, args = job
    from clothsim.generate import make_configuration

    world, _, rng = make_configuration(cfg, seed, shape_change=False)
    rows = []
    try:
        sc = world.scene
        held = world.robot.held[0]
        anchor = sc.uv[held].mean(0)
        corners = set(int(c) for c in sc.corners)
        cand = [int(b) for b in sc.border if int(b) not in corners and np.linalg.norm(sc.uv[int(b)] - anchor) >= args.clear]
        for v in rng.choice(cand, size=min(args.folds, len(cand)), replace=False):
            width = float(rng.uniform(args.width[0], args.width[1]))
            side = 1.0 if rng.random() < 0.5 else -1.0
            before, after = fold_hem(world, int(v), width, side, args.gap, args.follow, args.tol)
            rows.append((seed, int(v), width, side, before, after))
    finally:
        world.close()
    return rows


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--cloth", action="append", help="cloth config (train, a-d); repeat for several")
    ap.add_argument("--configurations", type=int, default=6)
    ap.add_argument("--first-seed", type=int, default=900000, help="configurations' seeds: this and on")
    ap.add_argument("--folds", type=int, default=3, help="border points folded per configuration")
    ap.add_argument("--width", type=float, nargs=2, default=(0.01, 0.04), help="m: fold width range")
    ap.add_argument("--gap", type=float, default=0.01, help="m: height above the face the hem is laid at")
    ap.add_argument("--clear", type=float, default=0.1, help="m (flat sheet): no fold this close to the held corner")
    ap.add_argument("--follow", type=float, default=3.0, help="s: the hand follows the landing spot this long")
    ap.add_argument("--tol", type=float, default=0.005, help="m: ... or until this close")
    ap.add_argument("--touch", type=float, default=0.015, help="m: a fold layer this near counts as folded")
    ap.add_argument("--set", action="append", default=[], metavar="KEY=VALUE",
                    help="a generate-config override for every cloth, e.g. cloth.young=0.9e6")
    ap.add_argument("--workers", type=int, default=2)
    args = ap.parse_args(argv)
    if args.configurations < 1 or args.folds < 1 or not 0 < args.width[0] <= args.width[1]:
        ap.error("--configurations and --folds must be >= 1 and --width a range 0 < lo <= hi (m)")
    from omegaconf import OmegaConf

    from clothsim.configs import compose

    for cloth in args.cloth or ["train", "b"]:
        cfg = OmegaConf.to_container(compose("generate", [f"cloth={cloth}"] + args.set), resolve=True)
        jobs = [(cfg, args.first_seed + k, args) for k in range(args.configurations)]
        if args.workers > 1:
            with get_context("spawn").Pool(args.workers) as pool:
                rows = [r for part in pool.map(run, jobs) for r in part]
        else:
            rows = [r for j in jobs for r in run(j)]
        made = np.array([r[4] for r in rows]) < args.touch
        kept = np.array([r[5] for r in rows]) < args.touch
        print(f"cloth {' '.join([cloth] + args.set)}: {len(rows)} hem folds on {args.configurations} configurations "
              f"(width {args.width[0]}-{args.width[1]} m); formed before the release {made.sum()}, "
              f"kept after the settle {kept.sum()} (of those formed {(made & kept).sum()})")
        print("  nearest fold layer after the settle (m): " + " ".join(f"{r[5]:.3f}" for r in rows))
        sys.stdout.flush()
    return 0


if __name__ == "__main__":
    sys.exit(main())
