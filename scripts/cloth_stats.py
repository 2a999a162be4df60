"""What a cloth looks like to the edge classifiers: per dataset, the silhouette's size in pixels,
the depth relief about Z_EE, and the share of physical pixels in V_d (exact labels).

    python scripts/cloth_stats.py data/paper_train_s0 data/test_a_s1000 data/test_b_s1000 ...

Used to tell how far an unseen cloth lies from the training towel in the two quantities the
scale augmentation varies (image size, relief)."""
from __future__ import annotations

import argparse

import numpy as np

from edgenet.frames import NONPHYSICAL, PHYSICAL, load_frames
from edgenet.preprocess import Preprocess


def stats(root: str, max_configurations: int | None) -> dict:
    pp = Preprocess()
    fr = load_frames(root, pp, max_configurations, progress=False)
    h, w, rel, phys, nvd = [], [], [], [], []
    for x, ex in zip(fr.x.astype(np.float32), fr.exact):
        band = x != pp.background
        rows, cols = np.nonzero(band)
        h.append(rows.max() - rows.min() + 1)
        w.append(cols.max() - cols.min() + 1)
        rel.append(float(np.std(x[band])) * pp.gamma * 1000.0)       # mm
        n_p, n_n = int((ex == PHYSICAL).sum()), int((ex == NONPHYSICAL).sum())
        phys.append(n_p / max(n_p + n_n, 1))
        nvd.append(n_p + n_n)
    med = lambda a: float(np.median(a))
    return {"frames": len(fr), "height_px": med(h), "width_px": med(w), "relief_mm": med(rel),
            "physical_share": med(phys), "vd_px": med(nvd)}


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("datasets", nargs="+")
    ap.add_argument("--configurations", type=int, default=None, help="read only the first n configurations")
    a = ap.parse_args()
    rows = {d: stats(d, a.configurations) for d in a.datasets}
    ref = next(iter(rows.values()))
    print(f"{'dataset':28s} frames  height px  width px  relief mm (std about Z_EE)  physical share  V_d px"
          "   (ratios to the first row)")
    for d, s in rows.items():
        print(f"{d:28s} {s['frames']:6d}  {s['height_px']:5.0f} ({s['height_px'] / ref['height_px']:.2f})"
              f"  {s['width_px']:4.0f} ({s['width_px'] / ref['width_px']:.2f})"
              f"  {s['relief_mm']:6.1f} ({s['relief_mm'] / ref['relief_mm']:.2f})                  "
              f"  {s['physical_share']:.2f}           {s['vd_px']:5.0f} ({s['vd_px'] / ref['vd_px']:.2f})")


if __name__ == "__main__":
    main()
