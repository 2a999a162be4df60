"""Inference-time variants of the own edge model on test sets (diagnostic: nothing here is a
default, and nothing may be chosen from cloths a-d).

For each dataset it prints the own model's accuracy on the exact labels; per class on the
silhouette's outline (edge pixels within 2 px of the background) and inside it; with the frame's
cloth box zoomed so that the silhouette is --ref-height px tall (scale-normalised inference: the
model ran on the zoomed box, with the relief scaled as in training, and each edge pixel takes the
probability of the nearest zoomed edge pixel); and averaged with the local detector
(w * own + (1 - w) * local).

    python scripts/edge_variants.py data/test_b_s1000 data/test_d_s1000 --ref-height 317
    python scripts/edge_variants.py data/paper_train_s0 --height-only     # the training towel's heights
"""
from __future__ import annotations

import argparse

import cv2
import numpy as np

import unfolding  # noqa: F401  (import-order guard)
from edgenet.datamodule import input_edges, scale_relief
from edgenet.frames import NONPHYSICAL, PHYSICAL, load_frames
from edgenet.preprocess import cloth_box, crop, edges, normalise
from edgenet.runtime import OnnxPerception


def height(x, background) -> int:
    rr = np.nonzero((x != background).any(1))[0]
    return int(rr.max() - rr.min() + 1)


def zoomed_own(pipe, depth, z_ee, s: float):
    """Own P(physical) per V_d pixel (np.nonzero order) with the cloth box zoomed s times."""
    pp = pipe.pp
    vd = edges(depth, z_ee, pp)
    x = normalise(depth, z_ee, pp)
    box = cloth_box(x, pp)
    rows, cols = np.nonzero(vd)
    xb = crop(x, box, pp.background).astype(np.float32)
    H, W = xb.shape
    xs = scale_relief(cv2.resize(xb, (round(W * s), round(H * s)), interpolation=cv2.INTER_NEAREST), s,
                      pp.background)
    vs = input_edges(xs, pp)
    p = pipe._own(xs, vs.astype(np.float32))
    _, idx = cv2.distanceTransformWithLabels((~vs).astype(np.uint8), cv2.DIST_L2, 3, labelType=cv2.DIST_LABEL_PIXEL)
    lut = np.zeros(int(idx.max()) + 1, np.float32)
    lut[idx[vs]] = p[vs]
    rs = np.clip(np.round((rows - box[0] + 0.5) * s - 0.5).astype(int), 0, xs.shape[0] - 1)
    cs = np.clip(np.round((cols - box[2] + 0.5) * s - 0.5).astype(int), 0, xs.shape[1] - 1)
    return lut[idx[rs, cs]]


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("datasets", nargs="+")
    ap.add_argument("--own", default="outputs/runs/edge_unet_scale/model.onnx")
    ap.add_argument("--local", default="outputs/runs/local_patch_scale/model.onnx")
    ap.add_argument("--ref-height", type=float, default=317.0, help="px: the training towel's median silhouette height")
    ap.add_argument("--zoom-range", type=float, nargs=2, default=[0.8, 1.67], help="clamp of the zoom")
    ap.add_argument("--weights", type=float, nargs="+", default=[0.8, 0.6, 0.5], help="own weights of the average")
    ap.add_argument("--height-only", action="store_true", help="print the silhouette heights and stop")
    a = ap.parse_args()
    pipe = OnnxPerception(own=a.own, local=a.local, beta=1.0, threshold=0.5)
    pp = pipe.pp
    for ds in a.datasets:
        fr = load_frames(ds, pp, progress=False)
        if a.height_only:
            hs = [height(fr.x[i], pp.background) for i in range(len(fr))]
            print(f"{ds}: silhouette height median {np.median(hs):.0f} px, p10 {np.percentile(hs, 10):.0f}, "
                  f"p90 {np.percentile(hs, 90):.0f} ({len(hs)} frames)")
            continue
        lab, own, loc, zoom, outer = [], [], [], [], []
        for i in range(len(fr)):
            depth, z = fr.depth_mm[i].astype(np.float32) / 1000.0, float(fr.z_ee[i])
            vd, p = pipe.probabilities(depth, z, ["own", "local"])
            r, c = np.nonzero(vd)
            s = float(np.clip(a.ref_height / height(fr.x[i], pp.background), *a.zoom_range))
            pz = zoomed_own(pipe, depth, z, s)
            bg = cv2.dilate((fr.x[i] == pp.background).astype(np.uint8), np.ones((5, 5), np.uint8)) > 0
            k = fr.exact[i][r, c] > 0
            for lst, v in ((lab, fr.exact[i][r, c]), (own, p["own"]), (loc, p["local"]), (zoom, pz), (outer, bg[r, c])):
                lst.append(v[k])
        lab, own, loc, zoom, outer = map(np.concatenate, (lab, own, loc, zoom, outer))
        acc = lambda prob, m=slice(None): 100 * float((np.where(prob[m] > 0.5, PHYSICAL, NONPHYSICAL) == lab[m]).mean())
        parts = []
        for name, m in (("outline", outer), ("inside", ~outer)):
            for cls, cn in ((PHYSICAL, "physical"), (NONPHYSICAL, "fold")):
                sel = m & (lab == cls)
                if sel.any():
                    parts.append(f"{name} {cn} {acc(own, sel):.1f} % of {100 * sel.mean():.0f} % px")
        print(f"{ds}: own {acc(own):.2f} %; zoom-normalised {acc(zoom):.2f} %; "
              + ", ".join(f"w {w}: {acc(w * own + (1 - w) * loc):.2f} %" for w in a.weights))
        print("  recall " + "; ".join(parts))


if __name__ == "__main__":
    main()
