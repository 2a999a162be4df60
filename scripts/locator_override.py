"""Would grasping the corner locator's peak beat the pattern's action when the locator is sure?

A Rotate (folded backward), a Follow-Edge (forward, hidden) or a Shake (unknown) is the selector's
answer to "no free corner to grasp at this lateral point". The corner locator answers the same
question from the same window: P(a free corner adjacent to the held one shows in it) and where.
Unfolding needs the two held points to be adjacent corners, so any free adjacent corner in view
will do, the lateral point's own or the other one. This script collects, per lateral point of
dataset frames (own edges, as in the loop), the true state, the planner's learned reading
(policy.read_state), the locator's P(present) and whether the target it would give
(policy.locator_target: the peak moved onto the cloth, not the lowest point or the held corner) lies
within world.success.corner_tol of a free corner adjacent to the held one, in the image at the
hanging depth (as scripts/grasp_aim.py measures). It prints that hit rate by reading and
P(present) band, beside the grasps the selector already makes on the locator's peak (real corner,
forward visible). Choose on the training towel only; test cloths are reported, never chosen by.

    python scripts/locator_override.py data/heldout_train_s2 --cache /tmp/override_{name}.npz

With --records, closed-loop runs instead (evaluate.py's attempts.jsonl with
policy.locator.override_p set): each grasp the override made, the lateral point's true and read
state, what the free hand held after it (a corner, cloth off every corner, or no cloth; the hands
swap roles at a regrasp) and whether the attempt unfolded.

    python scripts/locator_override.py --records outputs/reproduce/over95_s100120_100149/attempts.jsonl
"""
from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np

import unfolding  # noqa: F401  (import before clothsim)
from clothsim.dataset import Dataset
from clothsim.states import BACKWARD, FORWARD_HIDDEN, FORWARD_VISIBLE, REAL_CORNER, UNKNOWN

FIELDS = ("true", "read", "present", "aimed", "hit", "config")


def collect(root, views, policy, sm, loc, tol: float, every: int = 1) -> dict:
    """{field: array} over the lateral points of every every-th view (FIELDS; aimed: the locator's
    target was taken; hit: it lies within tol metres of a free adjacent corner in view)."""
    from tqdm import tqdm

    from unfolding.policy import read_state

    ds = Dataset(root)
    min_p = policy.cfg["follow"].get("min_p")
    out = {k: [] for k in FIELDS}
    for i in tqdm(range(len(ds)), desc=Path(root).name, unit="cfg"):
        c = ds.configuration(i)
        held = int(c["held_corner"])
        for v in range(0, c["depth"].shape[0], every):
            K = c["intrinsics"][v].astype(float)
            view = views.read(c, v)
            z, an = view.z_ee, view.analysis
            pr, lo = sm.probabilities(*view), loc.locations(*view)
            free = [k for k in ((held + 1) % 4, (held + 3) % 4) if held >= 0 and c["corner_visible"][v][k]]
            for s in ("left", "right"):
                if s not in pr or s not in lo:
                    continue
                corner = policy.locator_target(an, lo[s])[0] if "geometry" in an else None
                aimed = corner is not None
                hit = False
                if aimed and free:
                    d = min(float(np.hypot(*(np.asarray(corner, float) - c["corner_pixels"][v][k]))) for k in free)
                    hit = d * z / K[0, 0] <= tol
                out["true"].append(int(c[f"{s}_state"][v]))
                out["read"].append(read_state(pr[s], min_p)[0])
                out["present"].append(float(lo[s][1]))
                out["aimed"].append(aimed)
                out["hit"].append(hit)
                out["config"].append(i)
    return {k: np.asarray(v) for k, v in out.items()}


def table(d: dict, bands) -> list[str]:
    """Rows: for each reading, the points whose P(present) is at least each band, how many of them
    the locator aims at and how many of those aims hit a free adjacent corner."""
    lines = [f"{'reading':>16} {'P(present) >=':>13} {'points':>6} {'aimed':>5} {'hit':>4} {'hit / aimed':>11}   "
             f"true states of the aimed (R B V H U)"]
    groups = [("real_corner", [REAL_CORNER]), ("forward_visible", [FORWARD_VISIBLE]),
              ("folded_backward", [BACKWARD]), ("forward_hidden", [FORWARD_HIDDEN]), ("unknown", [UNKNOWN]),
              ("not_a_grasp", [BACKWARD, FORWARD_HIDDEN, UNKNOWN])]
    for name, states in groups:
        sel = np.isin(d["read"], states)
        for b in bands:
            m = sel & (d["present"] >= b)
            a = m & d["aimed"]
            h = int((a & d["hit"]).sum())
            ts = np.bincount(d["true"][a], minlength=5).tolist()
            rate = f"{100 * h / a.sum():10.1f}%" if a.any() else f"{'-':>11}"
            lines.append(f"{name:>16} {b:13.2f} {int(m.sum()):6d} {int(a.sum()):5d} {h:4d} {rate}   {ts}")
    return lines


def override_grasps(paths) -> list[tuple]:
    """(cloth, seed, true state, read state, held, unfolded) of each grasp locator.override_p made
    in the attempts of paths (held: corner / off corner / no cloth, the free hand after it)."""
    from attempt_records import grasp_result, records, with_free_hand
    from clothsim.states import STATE_NAMES

    out = []
    for r in records(paths):
        for free, s in with_free_hand(r["steps"]):
            if s["phase"] != "analyse" or s["action"] != "grasp" or "locator.override_p" not in (s.get("note") or ""):
                continue
            side = s["side"]
            name = lambda k: STATE_NAMES[s[k][side]] if side in s.get(k, {}) else "-"
            held = grasp_result(s, free) if "after" in s else "-"
            out.append((r.get("cloth"), r["seed"], name("true"), name("pred"), held, bool(r["unfolded"])))
    return out


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("datasets", nargs="+", help="dataset folders (or, with --records, attempts.jsonl files)")
    ap.add_argument("--records", action="store_true", help="list the override's grasps in closed-loop attempts")
    ap.add_argument("--every", type=int, default=1, help="use every n-th view")
    ap.add_argument("--bands", default="0.5,0.8,0.9,0.95,0.99", help="P(present) floors to tabulate")
    ap.add_argument("--cache", default=None, help="npz per dataset ({name} = its folder name), reused when present")
    ap.add_argument("overrides", nargs="*", default=["models=release"], help="evaluate config overrides")
    a = ap.parse_args(argv)
    if a.records:
        from attempt_records import missing

        if err := missing(a.datasets):
            print(err, file=sys.stderr)
            return 2
        rows = override_grasps(a.datasets)
        print(f"{'cloth':>6} {'seed':>7} {'true state':>16} {'read':>16} {'free hand holds':>15} unfolded")
        for row in rows:
            print(f"{row[0]:>6} {row[1]:7d} {row[2]:>16} {row[3]:>16} {row[4]:>15} {row[5]}")
        held = sum(r[4] == "corner" for r in rows)
        print(f"{len(rows)} override grasps in {len({r[:2] for r in rows})} attempts; {held} held a corner")
        return 0
    from unfolding.policy import FoldingPolicy
    from unfolding.statenet import CornerLocatorModel, CornerStateModel
    from unfolding.views import ViewReader

    bands = [float(b) for b in a.bands.split(",")]
    views = ViewReader(overrides=a.overrides)
    cfg = views.cfg
    tol = float(cfg["world"]["success"]["corner_tol"])
    policy = FoldingPolicy(cfg["policy"], views.gamma)
    sm = loc = None
    for root in a.datasets:
        if not (Path(root) / "manifest.json").exists():
            raise SystemExit(f"error: {root} is not a dataset (no manifest.json); generate one with "
                             f"python -m clothsim.generate ... out={root}")
        cache = Path(a.cache.replace("{name}", Path(root).name)) if a.cache else None
        if cache is not None and cache.exists():
            z = np.load(cache)
            d = {k: z[k] for k in FIELDS}
        else:
            if sm is None:
                views.load_own(cfg["models"]["own"])
                sm = CornerStateModel(cfg["models"]["corner_state"])
                loc = CornerLocatorModel(cfg["models"]["corner_locator"])
            d = collect(root, views, policy, sm, loc, tol, a.every)
            if cache is not None:
                tmp = cache.with_suffix(".tmp.npz")
                np.savez(tmp, **d)
                tmp.replace(cache)
        print(f"\n== {root}: {len(d['true'])} lateral points, {len(np.unique(d['config']))} configurations "
              f"(own edges; hit = within {tol:g} m of a free corner adjacent to the held one)")
        print("\n".join(table(d, bands)))
    return 0


if __name__ == "__main__":
    sys.exit(main())
