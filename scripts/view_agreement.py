"""Are the corner-state classifier's misreadings tied to the hanging shape or to the view?

For each configuration of a dataset (its views turn one hanging shape about the vertical), each
lateral point of each view is judged right or wrong (the learned classifier on the own edge model's
edges, as in scripts/lateral_accuracy.py). If a misreading were a matter of the view, the view
turned by one step would be misread no more often than any lateral point; if it is tied to the shape,
far more often. This bears on whether a second look after a small Rotate would give the classifier
independent evidence (the views are 360/V degrees apart; the lateral point of the next view is not
always the same part of the cloth).

    python scripts/view_agreement.py data/heldout_train_s2 [--own models/own.onnx] [--state-model models/corner_state.onnx]
"""
from __future__ import annotations

import argparse
import sys

import numpy as np

import unfolding  # noqa: F401  (import before clothsim)
from clothsim.dataset import Dataset
from unfolding.corners import analyse


def conditional_rates(wrong: np.ndarray, lag: int) -> tuple:
    """(P(wrong), P(wrong at view v + lag | wrong at v), pairs with v wrong) over (configurations,
    sides, views) booleans, the views taken circularly (they span the full turn)."""
    nxt = np.roll(wrong, -lag, axis=-1)
    k = wrong.sum()
    return float(wrong.mean()), float((wrong & nxt).sum() / k) if k else float("nan"), int(k)


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("dataset")
    ap.add_argument("--own", default="models/own.onnx")
    ap.add_argument("--state-model", default="models/corner_state.onnx")
    ap.add_argument("--lags", type=int, nargs="+", default=[1, 2, 3])
    a = ap.parse_args()
    from omegaconf import OmegaConf

    from clothsim.camera import project
    from clothsim.configs import compose
    from edgenet.runtime import OnnxPerception
    from unfolding.statenet import CornerStateModel
    cfg = OmegaConf.to_container(compose("evaluate", []), resolve=True)
    ccfg, gamma = cfg["policy"]["corners"], cfg["world"]["labels"]["gamma"]
    perc = OnnxPerception(own=a.own, beta=cfg["beta"], threshold=cfg["threshold"])
    sm = CornerStateModel(a.state_model)
    ds = Dataset(a.dataset)
    rows = []
    for i in range(len(ds)):
        c = ds.configuration(i)
        per_side = {"left": [], "right": []}
        for v in range(c["depth"].shape[0]):
            depth, z = c["depth"][v], float(c["z_ee"][v])
            r = perc.predict(depth, z, "own")
            hp = project(c["gripper_poses"][v][None, 0, :3].astype(float), c["intrinsics"][v].astype(float),
                         c["extrinsics"][v].astype(float))[0][0]
            an = analyse(depth, z, gamma, r.rows, r.cols, r.prob, ccfg, held_px=hp)
            pr = sm.probabilities(depth, z, r.rows, r.cols, r.prob, an)
            for s in per_side:
                pred = int(np.argmax(pr[s])) if s in pr else 4
                per_side[s].append(pred != int(c[f"{s}_state"][v]))
        rows.append([per_side["left"], per_side["right"]])
    wrong = np.array(rows, bool)          # (configurations, 2, views)
    V = wrong.shape[-1]
    print(f"{a.dataset}: {wrong.shape[0]} configurations x {V} views ({360 / V:g} deg apart), "
          f"{wrong.size} lateral points, {100 * wrong.mean():.1f} % misread")
    for lag in a.lags:
        p, q, k = conditional_rates(wrong, lag)
        print(f"  view turned {lag * 360 / V:g} deg: misread {100 * q:.1f} % of the time after a misreading "
              f"({k} misreadings), against {100 * p:.1f} % overall")
    per_cfg = wrong.mean((1, 2))
    print("  misread share per configuration: " + " ".join(f"{100 * x:.0f}" for x in np.sort(per_cfg)[::-1]))


if __name__ == "__main__":
    sys.exit(main())
