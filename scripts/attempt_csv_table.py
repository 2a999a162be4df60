"""Table 2's main columns from attempt CSVs (evaluate.py's attempts.csv, docs/attempts_*.csv),
for when the runs behind a table are merged from records and reruns of some of their seeds.

Later files replace earlier rows of the same (cloth, method, seed), as `python -m unfolding.report`
does with attempts.jsonl: reruns go last. Prints, per cloth and method: unfolded with its 95 %
Wilson interval, corner classification per step, attempts correct in all steps, actions per
attempt, and the seeds not unfolded; --out writes the merged rows; --seeds keeps only those seeds
(e.g. a protocol's seed ranges scored apart).

    python scripts/attempt_csv_table.py docs/attempts_release_wait_p100_b.csv outputs/reproduce/instead_b_fe/attempts.csv
    python scripts/attempt_csv_table.py docs/attempts_fresh60_abcd.csv --seeds 100020-100059
"""
from __future__ import annotations

import argparse
import csv
import sys
from pathlib import Path

from attempt_records import seed_option
from edgenet.evaluation import wilson

NEEDED = ("cloth", "method", "seed", "unfolded", "classified_steps", "correct_steps", "correct_all_steps", "actions")


def merge(paths) -> list[dict]:
    rows: dict = {}
    for p in paths:
        with open(p, newline="") as f:
            r = csv.DictReader(f)
            missing = [k for k in NEEDED if k not in (r.fieldnames or [])]
            if missing:
                raise ValueError(f"{p}: not an attempts CSV (missing columns {missing})")
            for row in r:
                rows[(row["cloth"], row["method"], int(row["seed"]))] = row
    return [rows[k] for k in sorted(rows)]


def table(rows: list[dict]) -> str:
    pct = lambda k, n: f"{100 * k / n:5.1f} %" if n else "  -  "
    lines = ["cloth method | unfolded [95 % interval]  | per step            | all steps correct | actions / attempt | not unfolded"]
    for cloth, method in sorted({(r["cloth"], r["method"]) for r in rows}):
        g = [r for r in rows if (r["cloth"], r["method"]) == (cloth, method)]
        n, unf = len(g), sum(int(r["unfolded"]) for r in g)
        _, lo, hi = wilson(unf, n)
        cs, ok = sum(int(r["classified_steps"]) for r in g), sum(int(r["correct_steps"]) for r in g)
        allok = sum(int(r["correct_all_steps"]) for r in g)
        acts = sum(int(r["actions"]) for r in g) / n
        fails = " ".join(r["seed"] for r in g if not int(r["unfolded"])) or "-"
        lines.append(f"{cloth:5} {method:6} | {unf:3}/{n:<3} [{100 * lo:4.1f}, {100 * hi:5.1f}] | {pct(ok, cs)} ({ok}/{cs}) "
                     f"| {allok}/{n} | {acts:.1f} | {fails}")
    return "\n".join(lines)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("csv", nargs="+", help="attempt CSVs, reruns last")
    ap.add_argument("--out", default=None, help="write the merged rows here")
    ap.add_argument("--seeds", default=None, help="keep only these seeds, e.g. 100020-100059 or 1,5,7")
    a = ap.parse_args(argv)
    try:
        keep = seed_option(a.seeds)
        rows = merge(a.csv)
    except (OSError, ValueError) as e:
        print(f"error: {e}", file=sys.stderr)
        return 2
    if keep is not None:
        rows = [r for r in rows if int(r["seed"]) in keep]
    if not rows:
        print(f"error: no attempts left (--seeds {a.seeds})" if keep is not None else "error: the CSVs hold no attempts",
              file=sys.stderr)
        return 2
    if a.out:
        tmp = Path(a.out).with_suffix(".tmp")
        with open(tmp, "w", newline="") as f:
            w = csv.DictWriter(f, fieldnames=list(rows[0]))
            w.writeheader()
            w.writerows(rows)
        tmp.replace(a.out)
    print(table(rows))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
