"""Are the corner-state classifier's misreadings tied to the hanging shape or to the view?

For each configuration of a dataset (its views turn one hanging shape about the vertical), each
lateral point of each view is judged right or wrong (the learned classifier on the own edge model's
edges, as in scripts/lateral_accuracy.py). If a misreading were a matter of the view, the view
turned by one step would be misread no more often than any lateral point; if it is tied to the shape,
far more often. This bears on whether a second look after a small Rotate would give the classifier
independent evidence (the views are 360/V degrees apart; the lateral point of the next view is not
always the same part of the cloth).

    python scripts/view_agreement.py data/heldout_train_s2 [--own models/own.onnx] [--state-model models/corner_state.onnx]
    python scripts/view_agreement.py data/heldout_train_s2 --second-look 0.8 --lags 3 6 9

--second-look MIN_P replays policy.look_again offline: in a view where no lateral point has a confident
reading to act on (a real, forward-visible or forward-hidden corner with P >= MIN_P) but one has an
unsure one, the policy turns the cloth and reads again (up to max_rotations looks). Per turn (lag), it
prints how often the reading finally acted on is right, against acting on the first view's unsure
reading. It ranks readings as the policy's rank=confidence does, less its tie-break on the distance from
the held corner (the p decides ties here), and a view turned in the dataset stands for the Rotate.
"""
from __future__ import annotations

import argparse
import sys

import numpy as np

import unfolding  # noqa: F401  (import before clothsim)
from clothsim.dataset import Dataset
from unfolding.policy import ACTIONABLE   # the patterns that lead to a grasp, by priority


def conditional_rates(wrong: np.ndarray, lag: int) -> tuple:
    """(P(wrong), P(wrong at view v + lag | wrong at v), pairs with v wrong) over (configurations,
    sides, views) booleans, the views taken circularly (they span the full turn)."""
    nxt = np.roll(wrong, -lag, axis=-1)
    k = wrong.sum()
    return float(wrong.mean()), float((wrong & nxt).sum() / k) if k else float("nan"), int(k)




def acted_reading(pred: np.ndarray, p: np.ndarray, min_p: float):
    """(side index, unsure) of the reading the selector acts on in one view, or None when neither
    lateral point has a reading to act on: confident readings first, then the priority, then p."""
    sides = [s for s in range(len(pred)) if int(pred[s]) in ACTIONABLE]
    if not sides:
        return None
    s = min(sides, key=lambda s: (p[s] < min_p, ACTIONABLE.index(int(pred[s])), -p[s]))
    return s, bool(p[s] < min_p)


def second_look(pred: np.ndarray, p: np.ndarray, wrong: np.ndarray, min_p: float, lag: int,
                looks: int) -> dict:
    """Replay of look_again over (configurations, sides, views) arrays of predicted class, its P and
    misread flags. Counts over the views whose acted-on reading is unsure: 'first' the first view's
    reading misread; 'acted' a reading acted on after at most `looks` turns by lag views (the last
    view's unsure reading when none was sure), 'right' those read right, 'none' turns that end on a
    view with nothing to act on (the policy then Rotates or Shakes on), 'sure' those acted on sure,
    'first_right_acted' the acted views whose first reading was right (the paired comparison)."""
    n_cfg, _, V = pred.shape
    out = dict(triggered=0, first_wrong=0, acted=0, right=0, none=0, sure=0, first_right_acted=0)
    for i in range(n_cfg):
        for v in range(V):
            r = acted_reading(pred[i, :, v], p[i, :, v], min_p)
            if r is None or not r[1]:
                continue
            out["triggered"] += 1
            out["first_wrong"] += int(wrong[i, r[0], v])
            u, got = v, None
            for _ in range(looks):
                u = (u + lag) % V
                got = acted_reading(pred[i, :, u], p[i, :, u], min_p)
                if got is None or not got[1]:
                    break
            if got is None:
                out["none"] += 1
                continue
            out["acted"] += 1
            out["first_right_acted"] += int(not wrong[i, r[0], v])
            out["sure"] += int(not got[1])
            out["right"] += int(not wrong[i, got[0], u])
    return out


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("dataset")
    ap.add_argument("--own", default="models/own.onnx")
    ap.add_argument("--state-model", default="models/corner_state.onnx")
    ap.add_argument("--lags", type=int, nargs="+", default=[1, 2, 3])
    ap.add_argument("--second-look", type=float, default=None, metavar="MIN_P",
                    help="replay policy.look_again.min_p offline for each lag (see above)")
    ap.add_argument("--looks", type=int, default=None,
                    help="turns before acting anyway (default: the policy's max_rotations)")
    a = ap.parse_args()
    if a.second_look is not None and not 0 < a.second_look <= 1:
        ap.error(f"--second-look must be a probability in (0, 1], got {a.second_look}")
    from unfolding.statenet import CornerStateModel
    from unfolding.views import ViewReader

    views = ViewReader(own=a.own)
    cfg = views.cfg
    sm = CornerStateModel(a.state_model)
    ds = Dataset(a.dataset)
    rows, preds, probs = [], [], []
    for i in range(len(ds)):
        c = ds.configuration(i)
        per_side = {"left": [], "right": []}
        pred_side = {"left": [], "right": []}
        p_side = {"left": [], "right": []}
        for v in range(c["depth"].shape[0]):
            pr = sm.probabilities(*views.read(c, v))
            for s in per_side:
                pred = int(np.argmax(pr[s])) if s in pr else 4
                per_side[s].append(pred != int(c[f"{s}_state"][v]))
                pred_side[s].append(pred)
                p_side[s].append(float(pr[s][pred]) if s in pr else 1.0)
        rows.append([per_side["left"], per_side["right"]])
        preds.append([pred_side["left"], pred_side["right"]])
        probs.append([p_side["left"], p_side["right"]])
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
    if a.second_look is not None:
        looks = a.looks if a.looks is not None else int(cfg["policy"]["max_rotations"])
        pred, prob = np.array(preds, int), np.array(probs, float)
        print(f"  second look (look_again.min_p {a.second_look:g}, up to {looks} turns):")
        for lag in a.lags:
            o = second_look(pred, prob, wrong, a.second_look, lag, looks)
            t = o["triggered"]
            if not t:
                print("    no view has an unsure reading to act on and no sure one")
                break
            print(f"    turned {lag * 360 / V:g} deg: of {t} views acted on unsure, the first reading right "
                  f"{100 * (t - o['first_wrong']) / t:.1f} %; after the turns {o['acted']} acted on, right "
                  f"{100 * o['right'] / max(o['acted'], 1):.1f} % against {100 * o['first_right_acted'] / max(o['acted'], 1):.1f} % "
                  f"for their first readings ({o['sure']} sure), {o['none']} with nothing to act on")


if __name__ == "__main__":
    sys.exit(main())
