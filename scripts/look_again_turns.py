"""What follows each Rotate of a closed-loop run, from its step records: per cloth, the look-again
Rotates (policy.look_again.min_p: a step whose note says "< look_again.min_p") apart from the
planner's other Rotates (backward folds), with the Waits that follow them and how often the next
judged reading (past the Waits) is right. A second look replayed offline on settled dataset views
(scripts/view_agreement.py --second-look) can be set beside what the loop actually read.

    python scripts/look_again_turns.py outputs/reproduce/quarter_s100550_100579/attempts.jsonl [--cloths c]
"""
from __future__ import annotations

import sys

from attempt_records import run_from_args

LOOK_AGAIN = "< look_again.min_p"    # in the note of FoldingPolicy's look-again Rotate


def after_rotates(recs) -> dict:
    """{(cloth, kind): [rotates, waits after them, next readings judged, of them right]}, kind
    'look again' or 'other'. A Rotate whose attempt ends before another judged step counts in
    rotates and waits only."""
    out: dict = {}
    for r in recs:
        steps = r.get("steps", [])
        for i, s in enumerate(steps):
            if s["action"] != "rotate":
                continue
            kind = "look again" if LOOK_AGAIN in (s.get("note") or "") else "other"
            c = out.setdefault((r["cloth"], kind), [0, 0, 0, 0])
            c[0] += 1
            for t in steps[i + 1:]:
                if t["action"] == "wait":
                    c[1] += 1
                    continue
                if t.get("correct") is not None:
                    c[2] += 1
                    c[3] += int(bool(t["correct"]))
                break
    return out


def main(argv=None) -> int:
    recs = run_from_args(__doc__, argv)
    if recs is None:
        return 2
    rows = after_rotates(recs)
    if not rows:
        print("no Rotates in these attempts")
        return 0
    print("cloth kind       | Rotates | Waits after | next reading right")
    for (cloth, kind), (n, w, j, k) in sorted(rows.items()):
        right = f"{k}/{j} ({100 * k / j:.0f} %)" if j else "-"
        print(f"{cloth:5} {kind:10} | {n:7} | {w:11} | {right}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
