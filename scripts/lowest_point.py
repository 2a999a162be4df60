"""Is the lowest point of a towel hanging from one corner the corner diagonal to the held one?

The planner (unfolding.corners.analyse) never grasps near the silhouette's lowest point; this
measures the rule on a generated dataset's ground truth:
    python scripts/lowest_point.py data/paper_train_s0 [--stride 2] [--views 8]
"""
import argparse

import unfolding  # noqa: F401  (import-order guard: edgenet before mujoco)
import numpy as np

from clothsim.dataset import Dataset
from unfolding.corners import lowest_point, silhouette


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("dataset")
    ap.add_argument("--stride", type=int, default=2, help="every n-th configuration")
    ap.add_argument("--views", type=int, default=8, help="views per configuration, evenly spaced")
    ap.add_argument("--gamma", type=float, default=0.35)
    ap.add_argument("--close-px", type=int, default=2)
    a = ap.parse_args()
    ds = Dataset(a.dataset)
    diag, adj = [], []
    for i in range(0, len(ds), a.stride):
        c = ds.configuration(i)
        V = c["depth"].shape[0]
        for v in np.unique(np.linspace(0, V - 1, min(a.views, V)).round().astype(int)):
            hc = int(np.atleast_1d(c["held_corner"]).reshape(-1)[min(v, np.size(c["held_corner"]) - 1)])
            if hc < 0:
                continue
            low = np.asarray(lowest_point(silhouette(c["depth"][v], float(c["z_ee"][v]), a.gamma, a.close_px)))
            cp = c["corner_pixels"][v]
            diag.append(np.linalg.norm(cp[(hc + 2) % 4] - low))
            adj.append(min(np.linalg.norm(cp[(hc + 1) % 4] - low), np.linalg.norm(cp[(hc + 3) % 4] - low)))
    diag, adj = np.array(diag), np.array(adj)
    print(f"{len(diag)} frames of {a.dataset} hanging from a corner")
    print("distance (px) of the lowest silhouette point to the diagonal corner, percentiles 50/90/99:",
          np.percentile(diag, [50, 90, 99]).round(1).tolist())
    print("... to the nearer adjacent corner, percentiles 1/5/50:", np.percentile(adj, [1, 5, 50]).round(1).tolist())
    for t in (5, 10, 12, 16):
        print(f"  within {t:2d} px: diagonal {100 * (diag <= t).mean():5.1f} %, adjacent {100 * (adj <= t).mean():5.1f} %")


if __name__ == "__main__":
    main()
