"""How far each judged lateral point of a run sits from the state rule's tolerances, from the step
records' `ref` (reference corner, g, diag_m): are the classifier's misses at the rule's boundaries
(a tip a few cm past corner_tol, a fold just short of max_fold) or far from them?

For each lateral point of an analysed step whose true state is known, the margin is its distance
(m, material) to the nearest boundary the rule tested it against: |diag_m - corner_tol| (the
corner diagonal to the held one), |g - corner_tol| (the reference corner: real or folded) and
|max_fold * diagonal - g| (a fold reaching too far is unknown). Points are binned by margin and
by whether the policy acted on them.

    python scripts/rule_margins.py outputs/reproduce/base_s100090_100119/attempts.jsonl [--cloths a b c d]
"""
from __future__ import annotations

import sys
from collections import Counter

import numpy as np

from attempt_records import run_from_args

BINS = (0.02, 0.05, 0.10)        # m: bin edges of the margin (the last bin is open)


def margins(ref: dict, tol: float, fold_m: float) -> float | None:
    """The smallest distance (m) from one point's ref to the rule's boundaries, or None without any."""
    out = []
    if ref.get("diag_m") is not None:
        out.append(abs(ref["diag_m"] - tol))
    if ref.get("g") is not None:
        out += [abs(ref["g"] - tol), abs(fold_m - ref["g"])]
    return min(out) if out else None


def points(recs, states_cfg: dict, cloths_cfg: dict) -> list[dict]:
    """One row per judged lateral point of every analysed step: cloth, true, pred, margin, acted."""
    tol, max_fold = float(states_cfg["corner_tol"]), float(states_cfg["max_fold"])
    rows = []
    for r in recs:
        c = cloths_cfg[r["cloth"]]
        fold_m = max_fold * float(np.hypot(c["width"], c["height"]))
        for st in r.get("steps", []):
            if "ref" not in st:
                continue
            for s in st["judged"]:
                rows.append({"cloth": r["cloth"], "true": st["true"][s], "pred": st["pred"][s],
                             "margin": margins(st["ref"][s], tol, fold_m), "acted": st.get("side") == s})
    return rows


def bin_name(m: float | None) -> str:
    if m is None:
        return "none"
    lo = 0.0
    for hi in BINS:
        if m < hi:
            return f"{lo * 100:.0f}-{hi * 100:.0f} cm"
        lo = hi
    return f">= {lo * 100:.0f} cm"


def table(rows: list[dict], names) -> str:
    order = [bin_name(b - 1e-9) for b in BINS] + [bin_name(BINS[-1]), "none"]
    lines = ["margin to the rule's nearest boundary | points | right | acted on: right | other: right | commonest misses (true -> read)"]
    for b in order:
        sel = [p for p in rows if bin_name(p["margin"]) == b]
        if not sel:
            continue
        rate = lambda ps: f"{sum(p['true'] == p['pred'] for p in ps)}/{len(ps)}" if ps else "-"
        miss = Counter((names[p["true"]], names[p["pred"]]) for p in sel if p["true"] != p["pred"])
        top = ", ".join(f"{t} -> {q} {n}" for (t, q), n in miss.most_common(3))
        right = sum(p["true"] == p["pred"] for p in sel)
        lines.append(f"{b} | {len(sel)} | {right}/{len(sel)} ({100 * right / len(sel):.1f} %) | "
                     f"{rate([p for p in sel if p['acted']])} | {rate([p for p in sel if not p['acted']])} | {top}")
    return "\n".join(lines)


def main(argv=None) -> int:
    recs = run_from_args(__doc__, argv)
    if recs is None:
        return 2
    from omegaconf import OmegaConf

    from clothsim.configs import compose
    from clothsim.states import STATE_NAMES

    cfg = OmegaConf.to_container(compose("evaluate", []), resolve=True)
    rows = points(recs, cfg["world"]["states"], cfg["episode_cloths"])
    if not rows:
        print("error: no analysed step with `ref` in these records (made before the twenty-third session?)",
              file=sys.stderr)
        return 1
    st = cfg["world"]["states"]
    print(f"# {len(recs)} attempts, {len(rows)} judged lateral points; corner_tol {st['corner_tol']} m, "
          f"max_fold {st['max_fold']} of the diagonal")
    for cloth in sorted({p["cloth"] for p in rows}):
        print(f"\n## cloth {cloth}\n" + table([p for p in rows if p["cloth"] == cloth], STATE_NAMES))
    print("\n## all cloths\n" + table(rows, STATE_NAMES))
    return 0


if __name__ == "__main__":
    sys.exit(main())
