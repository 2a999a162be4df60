"""How far a corner-state model's confidence can be trusted: on a training-towel dataset's lateral
points (own edges), the accuracy of the points whose largest class probability reaches each
threshold, and the share of points kept. A policy that looks again (Rotate, Wait) instead of
acting on an unsure reading would trade actions for accuracy along this curve.

    python scripts/state_confidence.py data/heldout_train_s2 --state-model outputs/runs/corner_state_s1/model.onnx
"""
from __future__ import annotations

import argparse
import sys

import numpy as np

import unfolding  # noqa: F401  (import before clothsim)
from clothsim.dataset import Dataset

THRESHOLDS = (0.0, 0.5, 0.6, 0.7, 0.8, 0.9, 0.95)


def coverage(prob: np.ndarray, true: np.ndarray, thresholds=THRESHOLDS) -> list[tuple[float, float, float | None]]:
    """[(threshold, share kept, accuracy of the kept or None)] for (n, k) probabilities and n labels."""
    prob, true = np.asarray(prob, float), np.asarray(true, int)
    if prob.ndim != 2 or len(prob) != len(true):
        raise ValueError(f"prob must be (n, k) for n labels, got {prob.shape} and {true.shape}")
    top, pred = prob.max(1), prob.argmax(1)
    out = []
    for t in thresholds:
        k = top >= t
        out.append((float(t), float(k.mean()) if len(k) else 0.0, float((pred[k] == true[k]).mean()) if k.any() else None))
    return out


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("dataset")
    ap.add_argument("--state-model", required=True, help="corner-state ONNX (train.py model=corner_state)")
    ap.add_argument("--own", default="models/own.onnx", help="the own edge model's ONNX")
    a = ap.parse_args(argv)
    from unfolding.statenet import CornerStateModel
    from unfolding.views import ViewReader

    try:
        ds = Dataset(a.dataset)
        sm = CornerStateModel(a.state_model)
        views = ViewReader(own=a.own)
    except (OSError, ValueError) as e:
        print(f"error: {e}", file=sys.stderr)
        return 2
    probs, true = [], []
    for i in range(len(ds)):
        c = ds.configuration(i)
        for v in range(c["depth"].shape[0]):
            pr = sm.probabilities(*views.read(c, v))
            for side in ("left", "right"):
                if side in pr:
                    probs.append(pr[side])
                    true.append(int(c[f"{side}_state"][v]))
    print(f"{a.dataset}: {len(true)} lateral points, {a.state_model}, own edges ({a.own})")
    for t, kept, acc in coverage(np.array(probs), np.array(true)):
        print(f"  largest probability >= {t:.2f}: {100 * kept:5.1f} % of points kept, "
              + (f"{100 * acc:5.1f} % of them right" if acc is not None else "none kept"))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
