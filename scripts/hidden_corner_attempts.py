"""Unfolding success on the attempts whose initial position shows a hidden corner, per planner.

Seed 003 says a search for the corner itself (seed 000's Hough forest) fails when the corner is
hidden under a fold; this compares the planners on the same seeded attempts. The initial frame's
true lateral states come from the first analysed step of any attempt with that cloth and seed
(every method starts from the same TowelEnv.reset(seed)):
    python scripts/hidden_corner_attempts.py outputs/reproduce/p20/attempts.jsonl outputs/reproduce/p20_hough/attempts.jsonl
"""
import json
import sys

import unfolding  # noqa: F401  (import-order guard: edgenet before mujoco)
from clothsim.states import FORWARD_HIDDEN
from edgenet.evaluation import wilson


def main(paths):
    rs = [json.loads(l) for p in paths for l in open(p) if l.strip()]
    first = {}
    for r in rs:
        for s in r["steps"]:
            if "true" in s:
                first.setdefault((r["cloth"], r["seed"]), s["true"])
                break
    hidden = {k for k, t in first.items() if FORWARD_HIDDEN in t.values()}
    methods = sorted({r["method"] for r in rs})
    print(f"{len(hidden)} of {len(first)} (cloth, seed) initial positions show a hidden corner")
    for m in methods:
        for label, keep in (("hidden at start", lambda k: k in hidden), ("all", lambda k: True)):
            sel = [r for r in rs if r["method"] == m and keep((r["cloth"], r["seed"]))]
            k = sum(r["unfolded"] for r in sel)
            p, lo, hi = wilson(k, len(sel))
            print(f"  {m:>7} {label:>16}: unfolded {k}/{len(sel)}" +
                  (f" = {100 * p:.0f} % [{100 * lo:.0f}, {100 * hi:.0f}]" if sel else ""))


if __name__ == "__main__":
    if len(sys.argv) < 2:
        sys.exit(__doc__)
    main(sys.argv[1:])
