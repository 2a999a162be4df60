"""Every loaded edge model read on each frame and on its mirror image, P(physical) averaged, against
the plain reading: the training towel's validation frames (as scripts/validation_accuracy.py) and
the Table 3 test frames of cloths a-d. The paper's models are never flip-averaged in evaluate.py;
this reports what the same averaging would give them beside the own model's export
(scripts/export_own_average.py --flip).

  python scripts/mirror_average.py models.local=outputs/runs/local_patch_scale/model.onnx \
      models.own=outputs/runs/edge_unet_scale/model.onnx [threads=2]

The mirrored frame's V_d is computed on the mirrored frame (Canny is not exactly mirror-symmetric);
the average is taken on the pixels of V_d that it shares, the rest keep the plain reading.
"""
from __future__ import annotations

import sys

import numpy as np

import unfolding  # noqa: F401  (import-order guard: edgenet before mujoco)
from edgenet.evaluation import ensure_test_dataset, frame_probabilities, score_methods, script_pipeline, validation_frames
from edgenet.frames import load_frames


class Mirrored:
    """A pipeline whose probabilities average the frame's and its mirror image's."""

    def __init__(self, pipe):
        self.pipe = pipe

    def probabilities(self, depth, z_ee, methods):
        vd, p = self.pipe.probabilities(depth, z_ee, methods)
        vdm, pm = self.pipe.probabilities(np.ascontiguousarray(depth[:, ::-1]), z_ee, methods)
        W = vd.shape[1]
        idx = -np.ones(vd.shape, int)
        rm, cm = np.nonzero(vdm)
        idx[rm, W - 1 - cm] = np.arange(len(rm))
        j = idx[np.nonzero(vd)]
        ok = j >= 0
        out = {}
        for m, q in p.items():
            q = q.copy()
            q[ok] = 0.5 * (q[ok] + pm[m][j[ok]])
            out[m] = q
        return vd, out


def main(overrides: list[str]) -> None:
    cfg, pipe, methods = script_pipeline(overrides)
    sets = [("validation", validation_frames(cfg, pipe.pp))]
    sets += [(k, load_frames(ensure_test_dataset(cfg, k), pipe.pp, progress=False)) for k in cfg.cloths]
    print(f"% of edge pixels right (beta {cfg.beta}); validation: painted / exact labels, cloths: exact labels")
    for tag, p in (("plain", pipe), ("mirror-averaged", Mirrored(pipe))):
        print(tag)
        for name, fr in sets:
            pf = frame_probabilities(p, fr, methods, desc=name)
            truths = ("labels", "exact") if name == "validation" else ("exact",)
            res = [score_methods(pf, cfg.threshold, beta=cfg.beta, truth=t) for t in truths]
            print(f"  {name:10s} " + "  ".join(f"{m} " + " / ".join(f"{100 * r[m]['accuracy']:.2f}" for r in res)
                                           for m in res[0]), flush=True)


if __name__ == "__main__":
    main(sys.argv[1:])
