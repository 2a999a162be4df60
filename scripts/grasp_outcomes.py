"""Where do the free hand's grasps land? For every Grasp / Follow-Edge that the corner analysis
chose, the mesh says afterwards whether the free hand holds a corner (within
world.success.corner_tol), holds cloth off every corner, or found no cloth. Grouped by cloth,
action and the lateral point's true state, for steps whose state was read right, so that the
grasp's aim is judged apart from the corner classification. The regrasps' grasps of the lowest
point (the corner diagonal to the held one) are rows of their own: "regrasp", or
"regrasp_lifted" when the presenting hand first lifted the towel (policy.regrasp.lift_m).

  python scripts/grasp_outcomes.py outputs/reproduce/p20/attempts.jsonl
"""
from __future__ import annotations

import argparse
import collections
import sys

from attempt_records import grasp_result, missing, records, with_free_hand
from clothsim.states import STATE_NAMES


def outcomes(paths, all_steps: bool = False) -> dict:
    out = collections.defaultdict(collections.Counter)
    for r in records(paths):
        lifted = False
        for free, s in with_free_hand(r["steps"]):
            if s["phase"] == "regrasp" and s["action"] == "move" and "frame's bottom" in (s.get("note") or ""):
                lifted = True
            if s["phase"] == "regrasp" and s["action"] == "grasp" and "after" in s:
                out[(r.get("cloth"), "regrasp_lifted" if lifted else "regrasp", "lowest point")][grasp_result(s, free)] += 1
                lifted = False
            if s["phase"] != "analyse" or s["action"] not in ("grasp", "follow_edge") or "after" not in s:
                continue
            side = s.get("side")
            t, pr = s.get("true", {}).get(side), s.get("pred", {}).get(side)
            if t is None or (t != pr and not all_steps):
                continue
            out[(r.get("cloth"), s["action"], STATE_NAMES[t])][grasp_result(s, free)] += 1
    return out


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("attempts", nargs="+", help="attempts.jsonl files")
    ap.add_argument("--all", action="store_true", help="also steps whose state was read wrong")
    a = ap.parse_args(argv)
    if err := missing(a.attempts):
        print(err, file=sys.stderr)
        return 2
    res = outcomes(a.attempts, a.all)
    print(f"{'cloth':>6} {'action':>12} {'true state':>16} {'n':>4} {'corner':>7} {'off':>5} {'none':>5} {'corner %':>8}")
    for (cloth, act, st), c in sorted(res.items()):
        n = sum(c.values())
        print(f"{cloth:>6} {act:>12} {st:>16} {n:4d} {c['corner']:7d} {c['off corner']:5d} {c['no cloth']:5d} "
              f"{100 * c['corner'] / n:8.1f}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
