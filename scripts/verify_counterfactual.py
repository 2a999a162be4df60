"""What another after-Unfold rule would have made of recorded attempts, exactly where it can be known.

An attempt's actions are the same under two rules up to the first verify step where they disagree.
Where the other rule accepts there, the attempt would have ended at that step, with the mesh state
recorded before it (unfolded or not); where it rejects a spread the recorded rule accepted, the
attempt would have gone on and its outcome is unknown. So the other rule's success count is known
to within the "unknown" attempts. Diagnostic only: choose rules on the training towel.

    python scripts/verify_counterfactual.py outputs/reproduce/p100_span_cd/attempts.jsonl \
        --min-symmetry 0.78 --taper 0.85 0.90          # the raw-IoU rule before span_ref_m
"""
from __future__ import annotations

import argparse
import collections
import sys

import unfolding  # noqa: F401  (import-order guard)
from attempt_records import missing, records
from unfolding.policy import span_symmetry, spread_ok


def accepts(checks: dict, a) -> bool:
    """The other rule on one recorded verify step (policy.verify's rule with a's thresholds)."""
    if a.span_ref is not None and "span_m" not in checks:
        raise SystemExit("error: --span-ref needs the hands' span, and a verify step was recorded before "
                         "checks.span_m existed (re-run those attempts)")
    sym = span_symmetry(checks["symmetry"], checks.get("span_m", float("nan")), a.span_ref)
    v = {"min_fill": a.min_fill, "min_symmetry": a.min_symmetry, "min_physical": a.min_physical,
         "max_overhang_px": a.max_overhang,
         "taper": None if a.taper is None else {"min_fill": a.taper[0], "min_symmetry": a.taper[1]}}
    return spread_ok(checks["fill"], sym, checks["physical"], max(checks["overhang_px"]), v)


def outcome(r: dict, a) -> str:
    """'same' | 'accepts: unfolded' | 'accepts: not unfolded' | 'rejects: unknown'."""
    steps = r["steps"]
    for i, s in enumerate(steps):
        if s["phase"] != "verify" or not s.get("checks") or i == 0:
            continue
        recorded = s["action"] != "release"
        if accepts(s["checks"], a) != recorded:
            if recorded:
                return "rejects: unknown"
            return "accepts: unfolded" if steps[i - 1]["after"]["unfolded"] else "accepts: not unfolded"
    return "same"


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("attempts", nargs="+", help="attempts.jsonl files")
    ap.add_argument("--cloths", nargs="*", default=None, help="cloths to read (default: all)")
    ap.add_argument("--min-fill", type=float, default=0.92)
    ap.add_argument("--min-symmetry", type=float, default=0.78)
    ap.add_argument("--taper", type=float, nargs=2, default=[0.85, 0.90], metavar=("MIN_FILL", "MIN_SYMMETRY"))
    ap.add_argument("--no-taper", dest="taper", action="store_const", const=None)
    ap.add_argument("--min-physical", type=float, default=0.0)
    ap.add_argument("--max-overhang", type=float, default=10.0)
    ap.add_argument("--span-ref", type=float, default=None, help="policy.verify.span_ref_m of the other rule")
    a = ap.parse_args(argv)
    if err := missing(a.attempts):
        print(err, file=sys.stderr)
        return 2
    by = collections.defaultdict(collections.Counter)
    for r in records(a.attempts, set(a.cloths) if a.cloths else None):
        by[r.get("cloth")][(outcome(r, a), bool(r["unfolded"]))] += 1
    if not by:
        print("error: no attempts in " + ", ".join(a.attempts), file=sys.stderr)
        return 2
    print(f"{'cloth':>5} {'attempts':>8} {'recorded':>8} {'other rule':>14}   (same / accepts unfolded / accepts not / unknown)")
    for cloth in sorted(by):
        c = by[cloth]
        n, rec = sum(c.values()), sum(v for (o, u), v in c.items() if u)
        same = sum(v for (o, u), v in c.items() if o == "same")
        acc_u = sum(v for (o, u), v in c.items() if o == "accepts: unfolded")
        acc_n = sum(v for (o, u), v in c.items() if o == "accepts: not unfolded")
        unk = sum(v for (o, u), v in c.items() if o == "rejects: unknown")
        lo = sum(v for (o, u), v in c.items() if o == "same" and u) + acc_u
        hi = lo + unk
        known = f"{lo}" if unk == 0 else f"{lo}-{hi}"
        print(f"{cloth:>5} {n:8d} {rec:8d} {known:>14}   ({same} / {acc_u} / {acc_n} / {unk})")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
