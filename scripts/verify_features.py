"""Score after-Unfold checks on labelled spreads (scripts/verify_spreads.py's .npz files).

Each spread's silhouette below the hands is measured as policy.verify does (fill of the
minimum-area rectangle, overhang past each hand) and by the mirror symmetry about the
perpendicular bisector of the two hands (verify.min_symmetry): a towel held by two adjacent
corners hangs as its own mirror image whatever its sag, taper or stretch; a hand short of its
corner breaks that. For every rule in the grid it prints false accepts and false rejects per file.
Choose on cloth=train files only.

    python scripts/verify_features.py outputs/verify_spreads/train.npz [--fill 0.8 0.85 0.9 0.92] \
        [--symmetry 0 0.85 0.9 0.93]
"""
import argparse
import itertools

import unfolding  # noqa: F401  (import-order guard)
import numpy as np
from omegaconf import OmegaConf

from clothsim.configs import compose
from unfolding.policy import overhang_px, rect_fill, span_symmetry, symmetry
from verify_thresholds import judge


def load(path):
    z = np.load(path)
    cols = str(z["columns"]).split()
    rows = []
    for i, m in enumerate(z["meta"]):
        r = dict(zip(cols, m.tolist()))
        r["file"], r["i"], r["unfolded"] = path, i, bool(r["unfolded"])
        if f"mask{i}" in z:
            y0, x0 = z[f"origin{i}"]
            crop = z[f"mask{i}"]
            g = z[f"grippers{i}"].astype(float)
            r["mask"], r["gu"], r["gv"] = crop, g[:, 0] - x0, g[:, 1] - y0
        else:
            r["mask"] = None
        # the hands' span in metres (files written before it was stored have none)
        r["span_m"] = float(np.linalg.norm(np.diff(z[f"hands{i}"], axis=0))) if f"hands{i}" in z else float("nan")
        rows.append(r)
    return str(z["cloth"]), rows


def measure(r, corner_rows, span_ref=None):
    if r["mask"] is None:
        return {"fill": 0.0, "symmetry": 0.0, "raw_symmetry": 0.0, "overhang": np.inf, "physical": 1.0}
    m = r["mask"].astype(bool)
    # pad so that mirrored pixels (and the grippers, above the crop) stay in the frame
    p = int(max(m.shape) + 10)
    big = np.zeros((m.shape[0] + 2 * p, m.shape[1] + 2 * p), bool)
    big[p:p + m.shape[0], p:p + m.shape[1]] = m
    gu, gv = r["gu"] + p, r["gv"] + p
    raw = symmetry(big, gu, gv)
    if span_ref is not None and not np.isfinite(r["span_m"]):
        raise SystemExit(f"error: {r['file']} stores no hand positions (written before span_m); "
                         f"re-run scripts/verify_spreads.py or leave out --span-ref")
    return {"fill": rect_fill(big), "raw_symmetry": raw, "symmetry": span_symmetry(raw, r["span_m"], span_ref),
            "overhang": max(overhang_px(big, gu, gv, corner_rows)), "physical": 1.0}


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("files", nargs="+")
    ap.add_argument("--fill", type=float, nargs="+", default=[0.8, 0.85, 0.88, 0.9, 0.92])
    ap.add_argument("--symmetry", type=float, nargs="+", default=[0.0, 0.85, 0.88, 0.9, 0.92, 0.94])
    ap.add_argument("--overhang", type=float, nargs="+", default=[10.0])
    ap.add_argument("--taper", nargs="*", type=float, default=[],
                    help="taper branches as pairs: min_fill min_symmetry [...] (none = no taper branch)")
    ap.add_argument("--span-ref", type=float, default=None,
                    help="score the symmetry at this hand span (m), as policy.verify.span_ref_m does (default: raw IoU)")
    ap.add_argument("--pool", action="store_true", help="score all files' spreads as one set")
    ap.add_argument("--show", action="store_true", help="print every spread's values")
    a = ap.parse_args()
    v = OmegaConf.to_container(compose("evaluate", []), resolve=True)["policy"]["verify"]
    data = []
    for f in a.files:
        cloth, rows = load(f)
        for r in rows:
            r.update(measure(r, int(v["corner_rows_px"]), a.span_ref))
        data.append((f, cloth, rows))
        if a.show:
            for r in rows:
                print(f"{cloth} {int(r['seed'])} {int(r['offset']):+d} unfolded {int(r['unfolded'])} cov "
                      f"{r['coverage']:.3f} fill {r['fill']:.3f} sym {r['symmetry']:.3f} (IoU {r['raw_symmetry']:.3f}, "
                      f"span {r['span_m']:.3f} m) over {r['overhang']:.0f}")
    if a.pool:
        data = [(" + ".join(f for f, _, _ in data), ",".join(sorted({c for _, c, _ in data})),
                 [r for _, _, rows in data for r in rows])]
    for f, cloth, rows in data:
        pos = [r for r in rows if r["unfolded"]]
        neg = [r for r in rows if not r["unfolded"]]
        print(f"\n{f} ({cloth}): {len(pos)} unfolded spreads, {len(neg)} not")
        for q, name in ((0.0, "min"), (0.1, "p10"), (0.5, "median"), (0.9, "p90"), (1.0, "max")):
            cells = []
            for key in ("fill", "symmetry"):
                for lab, rr in (("unf", pos), ("not", neg)):
                    cells.append(f"{key} {lab} {np.quantile([r[key] for r in rr], q):.3f}" if rr else f"{key} {lab} -")
            print(f"  {name:6s} " + "  ".join(cells))
        tapers = [None] + [tuple(a.taper[i:i + 2]) for i in range(0, len(a.taper) - 1, 2)]
        print("  min_fill min_symmetry max_overhang taper: false accepts / false rejects")
        for fl, sy, ov, tp in itertools.product(a.fill, a.symmetry, a.overhang, tapers):
            fa, fr = judge(rows, fl, 0.0, ov, sy, tp)
            tps = "-" if tp is None else f"{tp[0]:.2f}/{tp[1]:.2f}"
            print(f"  {fl:.2f} {sy:.2f} {ov:4.0f} {tps:>9}: {fa:3d} / {fr:3d}")


if __name__ == "__main__":
    main()
