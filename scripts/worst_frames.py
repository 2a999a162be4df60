"""The frames of a test set where an edge model errs most, drawn side by side: exact (mesh)
labels | painted labels | the model's classes | its errors (green physical, red non-physical).

    python scripts/worst_frames.py data/test_b_s1000 --own outputs/runs/edge_unet_scale/model.onnx \
        --n 4 --out docs/edges_b_worst.png

Prints the per-frame accuracy spread, so that a low mean can be told apart from a few frames
that are wrong along whole edges."""
from __future__ import annotations

import argparse

import cv2
import numpy as np

from edgenet.frames import NONPHYSICAL, PHYSICAL, load_frames
from edgenet.runtime import OnnxPerception


def _draw(gray, lbl, box):
    r0, r1, c0, c1 = box
    im = cv2.cvtColor(gray, cv2.COLOR_GRAY2BGR)
    im[lbl == PHYSICAL] = (0, 255, 0)
    im[lbl == NONPHYSICAL] = (0, 0, 255)
    return im[r0:r1, c0:c1]


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("dataset")
    ap.add_argument("--own", required=True, help="the own model's ONNX export")
    ap.add_argument("--n", type=int, default=4, help="worst frames drawn")
    ap.add_argument("--threshold", type=float, default=0.5)
    ap.add_argument("--out", required=True)
    a = ap.parse_args()
    pipe = OnnxPerception(own=a.own, beta=1.0, threshold=a.threshold)
    fr = load_frames(a.dataset, pipe.pp, progress=False)
    rows = []
    for i in range(len(fr)):
        vd, p = pipe.probabilities(fr.depth_mm[i].astype(np.float32) / 1000.0, float(fr.z_ee[i]), ["own"])
        r, c = np.nonzero(vd)
        pred = np.zeros_like(fr.exact[i])
        pred[r, c] = np.where(p["own"] > a.threshold, PHYSICAL, NONPHYSICAL)
        rows.append((float((pred[r, c] == fr.exact[i][r, c]).mean()), i, pred))
    acc = np.array([x[0] for x in rows])
    print(f"{a.dataset}: {len(acc)} frames, per-frame accuracy median {np.median(acc):.3f}, "
          f"p10 {np.percentile(acc, 10):.3f}, min {acc.min():.3f}; frames below 0.9: {(acc < 0.9).sum()}")
    tiles = []
    for acc_i, i, pred in sorted(rows, key=lambda t: t[0])[: a.n]:
        x = fr.x[i].astype(np.float32)
        band = x != pipe.pp.background
        rr, cc = np.nonzero(band)
        H, W = x.shape
        box = (max(rr.min() - 5, 0), min(rr.max() + 6, H), max(cc.min() - 20, 0), min(cc.max() + 21, W))
        gray = np.where(band, (x + 1) / 2 * 200 + 30, 0).astype(np.uint8)
        err = np.where((pred > 0) & (pred != fr.exact[i]), NONPHYSICAL, 0).astype(np.uint8)
        t = np.hstack([_draw(gray, m, box) for m in (fr.exact[i], fr.labels[i], pred, err)])
        t = cv2.resize(t, None, fx=2, fy=2, interpolation=cv2.INTER_NEAREST)
        cv2.putText(t, f"frame {i}, {100 * acc_i:.1f} %: exact | painted | model | errors", (5, 18),
                    cv2.FONT_HERSHEY_SIMPLEX, 0.5, (255, 255, 255), 1)
        tiles.append(t)
    w = max(t.shape[1] for t in tiles)
    sheet = np.vstack([np.pad(t, ((0, 0), (0, w - t.shape[1]), (0, 0))) for t in tiles])
    if not cv2.imwrite(a.out, sheet):
        raise SystemExit(f"could not write {a.out}")
    print(f"wrote {a.out}")


if __name__ == "__main__":
    main()
