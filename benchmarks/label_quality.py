"""Painted-hem labels (seed 003's procedure) against the exact mesh labelling, on a dataset.

    python benchmarks/label_quality.py data/paper_train_s0

Precision and recall of the physical class over V_d pixels, pooled over all frames, with the
per-frame distribution; also the share of each class.
"""
from __future__ import annotations

import sys

import numpy as np

from clothsim.dataset import Dataset
from clothsim.labels import precision_recall


def main(root: str) -> None:
    ds = Dataset(root)
    tp = pp = ap = 0
    per_p, per_r, counts = [], [], np.zeros(3, int)
    for i in range(len(ds)):
        c = ds.configuration(i)
        for lab, ex in zip(c["labels"], c["labels_exact"]):
            t, p, a = precision_recall(lab == 1, ex == 1)
            tp, pp, ap = tp + t, pp + p, ap + a
            if p and a:
                per_p.append(t / p)
                per_r.append(t / a)
            counts += np.bincount(lab.ravel(), minlength=3)[:3]
    frames = sum(len(ds.configuration(i)["labels"]) for i in range(len(ds)))
    print(f"dataset {root}: {len(ds)} configurations, {frames} frames")
    print(f"physical class, painted vs exact: precision {100 * tp / max(pp, 1):.2f} %, "
          f"recall {100 * tp / max(ap, 1):.2f} % (pooled over {ap} exact physical pixels)")
    if per_p:
        print(f"per frame: precision median {100 * np.median(per_p):.1f} % (p5 {100 * np.percentile(per_p, 5):.1f} %), "
              f"recall median {100 * np.median(per_r):.1f} % (p5 {100 * np.percentile(per_r, 5):.1f} %)")
    e = counts[1:].sum()
    print(f"V_d pixels: {e} ({counts[1] / max(e, 1) * 100:.1f} % physical, {counts[2] / max(e, 1) * 100:.1f} % non-physical); "
          f"edge share of all pixels {e / counts.sum() * 100:.2f} %")


if __name__ == "__main__":
    main(sys.argv[1] if len(sys.argv) > 1 else "data/paper_train_s0")
