"""The learned and the geometric corner-state readings of a closed-loop run, side by side, from the
step records' `probs` and `geometric` (pattern: learned; records made since the twenty-fourth
session): per true state, how often each reading is right and how often one is right where the
other is wrong; and the learned reading's accuracy by its probability. Rules that combine the two
or act on the probability can be weighed on a training-towel run this way, without replays.

    python scripts/step_readings.py outputs/reproduce/train_s300000_39/attempts.jsonl [--cloths train]
"""
from __future__ import annotations

import sys

from attempt_records import run_from_args

P_BINS = (0.5, 0.7, 0.8, 0.9)    # edges of the learned reading's probability bins (the first is open below)


def points(recs) -> list[dict]:
    """One row per judged lateral point of every analysed step with probabilities."""
    rows = []
    for r in recs:
        for st in r.get("steps", []):
            if "probs" not in st:
                continue
            for s in st["judged"]:
                p = st["probs"][s]
                rows.append({"cloth": r["cloth"], "true": st["true"][s], "pred": st["pred"][s],
                             "geometric": st["geometric"][s], "p": p[st["pred"][s]], "acted": st.get("side") == s})
    return rows


def by_state(rows, names) -> str:
    lines = ["true state | points | learned right | geometric right | learned only | geometric only | neither"]

    def row(name, sel):
        lr = [p["pred"] == p["true"] for p in sel]
        gr = [p["geometric"] == p["true"] for p in sel]
        n = len(sel)
        lines.append(f"{name} | {n} | {sum(lr)} ({100 * sum(lr) / n:.1f} %) | {sum(gr)} ({100 * sum(gr) / n:.1f} %) | "
                     f"{sum(a and not b for a, b in zip(lr, gr))} | {sum(b and not a for a, b in zip(lr, gr))} | "
                     f"{sum(not a and not b for a, b in zip(lr, gr))}")

    for k, name in enumerate(names):
        sel = [p for p in rows if p["true"] == k]
        if sel:
            row(name, sel)
    row("all", rows)
    return "\n".join(lines)


def by_p(rows) -> str:
    lines = ["learned P(read state) | points | learned right | geometric right | acted on: points, learned right"]
    edges = (0.0,) + P_BINS + (1.01,)
    for lo, hi in zip(edges[:-1], edges[1:]):
        sel = [p for p in rows if lo <= p["p"] < hi]
        if not sel:
            continue
        lr = sum(p["pred"] == p["true"] for p in sel)
        gr = sum(p["geometric"] == p["true"] for p in sel)
        act = [p for p in sel if p["acted"]]
        name = f"< {hi:.1f}" if lo == 0.0 else (f">= {lo:.1f}" if hi > 1 else f"{lo:.1f}-{hi:.1f}")
        lines.append(f"{name} | {len(sel)} | {lr} ({100 * lr / len(sel):.1f} %) | {gr} ({100 * gr / len(sel):.1f} %) | "
                     f"{len(act)}, {sum(p['pred'] == p['true'] for p in act)}")
    return "\n".join(lines)


def main(argv=None) -> int:
    recs = run_from_args(__doc__, argv)
    if recs is None:
        return 2
    from clothsim.states import STATE_NAMES

    rows = points(recs)
    if not rows:
        print("error: no analysed step with `probs` in these records (the geometric pattern, or made before "
              "the twenty-fourth session)", file=sys.stderr)
        return 1
    print(f"# {len(recs)} attempts, {len(rows)} judged lateral points with the learned and the geometric reading")
    for cloth in sorted({p["cloth"] for p in rows}):
        sel = [p for p in rows if p["cloth"] == cloth]
        print(f"\n## cloth {cloth}\n" + by_state(sel, STATE_NAMES) + "\n\n" + by_p(sel))
    return 0


if __name__ == "__main__":
    sys.exit(main())
