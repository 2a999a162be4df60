"""Test-time zoom for the own edge model (tried, not adopted): read the cloth's box magnified s
times, its depth relief about Z_EE scaled by s and V_d re-run on the zoomed input (as the scale
augmentation trained it: a cloth s times the size), and carry each frame V_d pixel's P(physical)
back from the nearest zoomed edge pixel. Unfolding cloths b and d are 0.6 times the training
towel, so s ~ 1.7 shows them at the towel's scale; "mean" averages P over the listed zooms.
Scored on the training towel's validation frames (as evaluate.py chooses beta) and on test sets.

    python scripts/zoom_tta.py --zoom 1.25 1.5 1.67 --test data/test30_b_s1000 [models.own=...]
"""
from __future__ import annotations

import argparse
import sys

import numpy as np

import unfolding  # noqa: F401  (import-order guard: edgenet before mujoco)
from edgenet.evaluation import frame_probabilities, score_methods, script_pipeline, validation_frames


def zoomed_own(pipe, s: float):
    """f(depth, V_d) -> P(physical) per V_d pixel (np.nonzero order), the own net read at zoom s."""
    import cv2

    from edgenet.datamodule import input_edges, scale_relief
    from edgenet.preprocess import cloth_box, crop, normalise

    pp = pipe.pp

    def f(depth, vd, z_ee):
        x = normalise(depth, z_ee, pp)
        box = cloth_box(x, pp)
        rows, cols = np.nonzero(vd)
        xb = crop(x, box, pp.background).astype(np.float32)
        H, W = xb.shape
        h2, w2 = int(round(H * s)), int(round(W * s))
        xz = scale_relief(cv2.resize(xb, (w2, h2), interpolation=cv2.INTER_NEAREST), s, pp.background)
        vz = input_edges(xz, pp)
        if not vz.any():
            return np.full(len(rows), 0.5, np.float32)
        P = pipe._own(xz, vz.astype(np.float32))
        _, idx = cv2.distanceTransformWithLabels((~vz).astype(np.uint8), cv2.DIST_L2, 3,
                                                 labelType=cv2.DIST_LABEL_PIXEL)
        lut = np.zeros(int(idx.max()) + 1, np.float32)
        lut[idx[vz]] = P[vz]
        rz = np.clip(np.rint((rows - box[0] + 0.5) * s - 0.5).astype(int), 0, h2 - 1)
        cz = np.clip(np.rint((cols - box[2] + 0.5) * s - 0.5).astype(int), 0, w2 - 1)
        return lut[idx[rz, cz]]

    return f


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--zoom", type=float, nargs="+", default=[1.25, 1.5, 1.67])
    ap.add_argument("--test", action="append", default=[], help="a test set (repeat); the validation frames always")
    ap.add_argument("--configurations", type=int, default=None, help="only the first n configurations of each test set")
    ap.add_argument("overrides", nargs="*", help="evaluate-config overrides (models.own=..., threads=...)")
    args = ap.parse_args(argv)
    if any(not 0.2 <= s <= 5 for s in args.zoom):
        ap.error(f"--zoom: factors in [0.2, 5] expected, got {args.zoom}")
    cfg, pipe, _ = script_pipeline(["models.local=null", "models.global=null"] + list(args.overrides))
    from edgenet.frames import load_frames

    sets = [("validation (training towel)", validation_frames(cfg, pipe.pp))]
    for d in args.test:
        fr = load_frames(d, pipe.pp)
        if args.configurations is not None:
            fr = fr.subset(np.flatnonzero(fr.config < args.configurations))
        sets.append((d, fr))
    for name, fr in sets:
        # frame_probabilities' extra functions see (depth, V_d); Z_EE goes in through the frame index
        cur = {"z": 0.0}
        zs = iter(fr.z_ee)
        funcs = {f"x{s:g}": zoomed_own(pipe, s) for s in args.zoom}
        extra = {k: (lambda f: (lambda depth, vd: f(depth, vd, cur["z"])))(f) for k, f in funcs.items()}

        class Tap:      # sets Z_EE for the extra functions, then runs the pipeline as it is
            pp = pipe.pp

            def probabilities(self, depth, z_ee, methods):
                cur["z"] = float(next(zs))
                assert abs(cur["z"] - z_ee) < 1e-9
                return pipe.probabilities(depth, z_ee, methods)

        per_frame = frame_probabilities(Tap(), fr, ("own",), desc=name, extra=extra)
        per_frame = [(ex, lab, dict(p, mean=np.mean([p["own"]] + [p[k] for k in funcs], 0))) for ex, lab, p in per_frame]
        r = score_methods(per_frame, cfg.threshold, truth="exact")
        print(f"{name}: {len(fr)} frames, % of edge pixels right (exact labels): own (x1) {100 * r['own']['accuracy']:.2f}  "
              + "  ".join(f"{k} {100 * r[k]['accuracy']:.2f}" for k in list(funcs) + ["mean"]))
        sys.stdout.flush()
    return 0


if __name__ == "__main__":
    sys.exit(main())
