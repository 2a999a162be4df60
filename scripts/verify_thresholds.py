"""How well would other after-Unfold check thresholds (policy.verify) have judged the spreads that
attempts actually reached? Reads attempts.jsonl files from evaluate.py's episodes stage; every
verify step is one sample: the values the check measured on the frame (fill, outline physical
share, overhang) and whether the mesh was unfolded at that moment (the Unfold step's outcome).

A false accept ends an attempt as a failure; a false reject costs a restart (more actions).
Choose thresholds on training-towel attempts only (episodes.cloths=[train], seeds disjoint from
the protocol's), never on cloths a-d.

  python scripts/verify_thresholds.py outputs/reproduce/train_check/attempts.jsonl \
      --fill 0.85 0.88 0.9 0.92 0.94 --physical 0 0.5 0.7
"""
from __future__ import annotations

import argparse
import itertools
import re
import sys

import unfolding  # noqa: F401  (import-order guard)
from attempt_records import missing, records
from unfolding.policy import span_symmetry, spread_ok

NOTE = re.compile(r"fill ([\d.]+).*physical ([\d.]+).*overhang (-?[\d.]+)/(-?[\d.]+)")


def samples(paths, cloths=None, fingerprint=None) -> list[dict]:
    """One dict per verify step: method, cloth, seed, fill, physical, overhang (max of both
    hands, px), unfolded, coverage, held. Steps recorded before checks were stored are read
    from the step's note."""
    out = []
    for r in records(paths, cloths, fingerprint):
        before = None
        for s in r["steps"]:
            if s["phase"] == "verify" and before is not None:
                c = s.get("checks")
                if c is None:
                    m = NOTE.search(s.get("note", ""))
                    if not m:
                        continue
                    f, ph, o0, o1 = map(float, m.groups())
                    c = {"fill": f, "physical": ph, "overhang_px": [o0, o1]}
                if not c:        # no cloth below the grippers: nothing measured
                    continue
                out.append({"cloth": r.get("cloth"), "method": r["method"], "seed": r["seed"],
                            "fill": c["fill"], "physical": c["physical"], "symmetry": c.get("symmetry", float("nan")),
                            "span_m": c.get("span_m", float("nan")),
                            "overhang": max(c["overhang_px"]), "unfolded": bool(before["unfolded"]),
                            "coverage": before["coverage"], "held": before["held_corners"]})
            before = s.get("after")
    return out


def judge(rows, min_fill, min_physical, max_overhang, min_symmetry=0.0, taper=None, span_ref=None):
    """False accepts and false rejects under policy.verify's rule (policy.spread_ok); taper:
    (min_fill, min_symmetry) of its taper branch or None; span_ref: policy.verify.span_ref_m. A step
    recorded before symmetry (or the hands' span) was measured fails any symmetry threshold > 0."""
    tp = None if taper is None else {"min_fill": taper[0], "min_symmetry": taper[1]}
    sym = [r["symmetry"] if span_ref is None else
           (span_symmetry(r["symmetry"], r["span_m"], span_ref) if r["span_m"] == r["span_m"] else float("nan"))
           for r in rows]
    v = {"min_fill": min_fill, "min_symmetry": min_symmetry if min_symmetry > 0 else None, "taper": tp,
         "min_physical": min_physical, "max_overhang_px": max_overhang}
    acc = [spread_ok(r["fill"], sy, r["physical"], r["overhang"], v) for r, sy in zip(rows, sym)]
    fa = sum(a and not r["unfolded"] for a, r in zip(acc, rows))
    fr = sum((not a) and r["unfolded"] for a, r in zip(acc, rows))
    return fa, fr


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("attempts", nargs="+", help="attempts.jsonl files")
    ap.add_argument("--cloths", nargs="*", default=["train"], help="cloths to read (default: train only)")
    ap.add_argument("--fill", nargs="*", type=float, default=[0.85, 0.88, 0.9, 0.91, 0.92, 0.93, 0.94])
    ap.add_argument("--physical", nargs="*", type=float, default=[0.0, 0.5, 0.7])
    ap.add_argument("--overhang", nargs="*", type=float, default=[10.0])
    ap.add_argument("--symmetry", nargs="*", type=float, default=[0.0], help="min_symmetry values (0 = off)")
    ap.add_argument("--taper", nargs="*", type=float, default=[],
                    help="taper branches as pairs: min_fill min_symmetry [min_fill min_symmetry ...] "
                         "(each tried with every other setting; none = no taper branch)")
    ap.add_argument("--span-ref", nargs="*", type=float, default=[],
                    help="policy.verify.span_ref_m values to try besides raw IoU (steps need checks.span_m)")
    ap.add_argument("--fingerprint", help="only the attempts of this run (attempts.jsonl's fingerprint)")
    ap.add_argument("--list", action="store_true", help="print every sample")
    a = ap.parse_args(argv)
    if err := missing(a.attempts):
        print(err, file=sys.stderr)
        return 2
    rows = samples(a.attempts, set(a.cloths) if a.cloths else None, a.fingerprint)
    if not rows:
        held = sorted({str(r.get("cloth")) for r in records(a.attempts)})
        print(f"error: no verify steps of cloths {a.cloths or 'all'} in " + ", ".join(a.attempts)
              + (f"; the files hold attempts of cloths {held} (--cloths picks them)" if held else ""), file=sys.stderr)
        return 2
    pos = sum(r["unfolded"] for r in rows)
    print(f"{len(rows)} verify steps ({pos} unfolded, {len(rows) - pos} not) from cloths {a.cloths or 'all'}, "
          f"methods {sorted({r['method'] for r in rows})}")
    if a.list:
        for r in sorted(rows, key=lambda r: (r["unfolded"], r["fill"])):
            print(f"  {r['cloth']:>5} {r['method']:>6} {r['seed']} fill {r['fill']:.3f} sym {r['symmetry']:.3f} "
                  f"phys {r['physical']:.2f} "
                  f"over {r['overhang']:5.1f}  unfolded {int(r['unfolded'])} cov {r['coverage']:.3f} held {r['held']}")
    if any(s > 0 for s in a.symmetry) and (n := sum(r["symmetry"] != r["symmetry"] for r in rows)):
        print(f"note: {n} steps were recorded before symmetry was measured; min_sym > 0 rejects them")
    if len(a.taper) % 2:
        print("error: --taper takes pairs (min_fill min_symmetry)", file=sys.stderr)
        return 2
    tapers = [None] + [tuple(a.taper[i:i + 2]) for i in range(0, len(a.taper), 2)]
    if a.span_ref and (n := sum(r["span_m"] != r["span_m"] for r in rows)):
        print(f"note: {n} steps were recorded before the hands' span was measured; span_ref rejects them")
    print(f"{'min_fill':>8} {'min_phys':>8} {'max_over':>8} {'min_sym':>8} {'taper':>11} {'span_ref':>8} "
          f"{'false accept':>12} {'false reject':>12}")
    for f, ph, o, sy, tp, sr in itertools.product(a.fill, a.physical, a.overhang, a.symmetry, tapers,
                                                  [None] + list(a.span_ref)):
        fa, fr = judge(rows, f, ph, o, sy, tp, sr)
        tps = "-" if tp is None else f"{tp[0]:.2f}/{tp[1]:.2f}"
        srs = "-" if sr is None else f"{sr:.2f}"
        print(f"{f:8.2f} {ph:8.2f} {o:8.1f} {sy:8.2f} {tps:>11} {srs:>8} {fa:6d} / {len(rows) - pos:<4d} "
              f"{fr:6d} / {pos:<4d}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
