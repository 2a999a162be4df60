"""Every edge model on the training towel's validation frames zoomed by s: a chooser for cloths of
another size that reads the training towel only.

Cloth c is 1.2x the training towel and b, d 0.6x. Each validation frame (the beta curve's, as
scripts/validation_accuracy.py) is made into the frame of a cloth s times the size at the same
distance: the depth relief about Z_EE scaled by s (as datamodule.relief does in training) and the
image zoomed by s about the cloth's box centre (nearest neighbour, cut back to the frame). V_d is
recomputed from the new frame as inference computes it, and each of its pixels takes the exact
label of the nearest zoomed labelled pixel within world.labels.exact_radius (0 = unscored).
Nothing here reads cloths a-d.

  python scripts/scale_shift_validation.py models.local=outputs/runs/local_patch_scale/model.onnx \\
      models.global=outputs/runs/global_fcn/model.onnx models.own=outputs/runs/edge_unet_scale/model.onnx \\
      [--scales 0.6 1.0 1.2]
"""
from __future__ import annotations

import argparse
import sys

import unfolding  # noqa: F401  (import-order guard: edgenet before mujoco)
import cv2
import numpy as np
from tqdm import tqdm

from edgenet.datamodule import carry_labels
from edgenet.evaluation import script_pipeline, validation_frames
from edgenet.frames import PHYSICAL
from edgenet.pipeline import fuse
from edgenet.preprocess import cloth_box, edges


def zoom_frame(depth: np.ndarray, exact: np.ndarray, z: float, s: float, pp, radius: float):
    """(depth', labels' on V_d(depth')) of a cloth s times the size (see the module's docstring)."""
    band = (depth > 0) & (np.abs(depth - z) <= pp.gamma)
    d = np.where(band, z + s * (depth - z), 0.0).astype(np.float32)
    x = np.where(band, 0.0, pp.background).astype(np.float32)
    r0, r1, c0, c1 = cloth_box(x, pp)
    cy, cx = (r0 + r1) / 2.0, (c0 + c1) / 2.0
    H, W = depth.shape
    M = np.float32([[s, 0, cx - s * cx], [0, s, cy - s * cy]])      # zoom by s about (cx, cy)
    d = cv2.warpAffine(d, M, (W, H), flags=cv2.INTER_NEAREST, borderValue=0.0)
    lab = cv2.warpAffine(exact, M, (W, H), flags=cv2.INTER_NEAREST, borderValue=0)
    vd = edges(d, z, pp)
    return d, vd, carry_labels(vd, lab, radius)


def main(argv: list[str]) -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--scales", type=float, nargs="+", default=[0.6, 1.0, 1.2])
    ap.add_argument("overrides", nargs="*", help="evaluate config overrides (models.*, validation.*)")
    a = ap.parse_args(argv)
    if any(not 0.2 <= s <= 3.0 for s in a.scales):
        sys.exit(f"--scales must lie in [0.2, 3], got {a.scales}")
    cfg, pipe, methods = script_pipeline(a.overrides)
    radius = float(cfg.world.labels.exact_radius)
    val = validation_frames(cfg, pipe.pp)
    print(f"{cfg.validation.dataset_dir}: {len(val)} validation frames zoomed by s; % of scored edge pixels "
          f"right (exact labels), fused at beta {cfg.beta}")
    for s in a.scales:
        right, total = {}, 0
        for i in tqdm(range(len(val)), desc=f"s = {s}", leave=False):
            z = float(val.z_ee[i])
            d, vd, lab = zoom_frame(val.depth_mm[i].astype(np.float32) / 1000.0, val.exact[i], z, s, pipe.pp, radius)
            if not vd.any():
                continue
            vd2, p = pipe.probabilities(d, z, methods)
            if "local" in p and "global" in p:
                p["fused"] = fuse(p["local"], p["global"], cfg.beta)
            r, c = np.nonzero(vd2)
            t = lab[r, c]
            keep = t > 0
            total += int(keep.sum())
            for m, v in p.items():
                right[m] = right.get(m, 0) + int(((v[keep] > cfg.threshold) == (t[keep] == PHYSICAL)).sum())
        print(f"  s = {s:4.2f} ({total} px)  " + "  ".join(f"{m} {100 * k / max(total, 1):.2f}" for m, k in right.items()),
              flush=True)


if __name__ == "__main__":
    main(sys.argv[1:])
