"""Two closed-loop runs on the same seeds, compared paired: per cloth and pooled, the unfolding
counts with the seeds that differ (an exact two-sided sign test over them), corner
classification per step and actions per attempt, each with a 95 % interval of the difference that resamples seeds (within
each cloth, so a pooled row keeps the cloths' weights; one pooled row per method). The steps of one attempt follow each
other, so they are not independent: the attempt is the unit that is resampled.

    python scripts/compare_attempts.py docs/attempts_fresh60_abcd.csv docs/attempts_state_recipe_p60.csv
    python scripts/compare_attempts.py docs/attempts_fresh60_abcd.csv docs/attempts_state_recipe_p60.csv --seeds 100020-100059

Only the (cloth, method, seed) rows present in both files count; the first file is the baseline.
Below the table, per cloth and method, the attempts whose action sequence changed, each judged
better (failed -> unfolded, or both unfolded in fewer actions), worse (the reverse) or a tie, with
the one-sided exact sign test p that better outnumbers worse by chance (ties dropped): the rule the
pre-registrations in docs/locator_override_*prereg.txt judge by.
"""
from __future__ import annotations

import argparse
import sys
from math import comb

import numpy as np

from attempt_csv_table import merge
from attempt_records import seed_option


def sign_test(b: int, c: int) -> float:
    """Two-sided exact binomial p for b against c discordant pairs (McNemar's exact test)."""
    n = b + c
    if n == 0:
        return 1.0
    k = min(b, c)
    return min(1.0, 2 * sum(comb(n, i) for i in range(k + 1)) / 2 ** n)


def sign_test_greater(b: int, c: int) -> float:
    """One-sided exact binomial p of at least b successes in b + c fair trials (ties dropped)."""
    n = b + c
    return 1.0 if n == 0 else sum(comb(n, i) for i in range(b, n + 1)) / 2 ** n


def judge(base: dict, new: dict) -> str:
    """better / worse / tie for one seed's base and new attempt rows (new against base)."""
    ub, un = int(base["unfolded"]), int(new["unfolded"])
    if ub != un:
        return "better" if un else "worse"
    if ub and int(new["actions"]) != int(base["actions"]):
        return "better" if int(new["actions"]) < int(base["actions"]) else "worse"
    return "tie"


def changed(groups: dict) -> str:
    """Per (cloth, method): the attempts whose action sequence differs, judged by judge(); then, for a
    method seen on more than one cloth, the pooled counts and their sign test (the pre-registrations
    that judge several cloths at once judge by that line)."""
    lines, pooled = [], {}
    for (cloth, method), pairs in groups.items():
        got = {"better": [], "worse": [], "tie": []}
        for b, n in pairs:
            if b.get("action_sequence") != n.get("action_sequence"):
                got[judge(b, n)].append(f"{b['seed']} ({b['actions'] if int(b['unfolded']) else 'failed'}"
                                        f"->{n['actions'] if int(n['unfolded']) else 'failed'})")
        counts = [len(pairs)] + [len(got[key]) for key in ("better", "worse", "tie")]
        lines.append(_changed_line(f"{cloth} {method}", *counts))
        lines += [f"  {key:6}: {', '.join(v)}" for key, v in got.items() if v]
        pooled.setdefault(method, {})[cloth] = counts
    for method, per_cloth in pooled.items():
        if len(per_cloth) > 1:
            lines.append(_changed_line(f"{method}, pooled over {', '.join(per_cloth)}",
                                       *np.sum(list(per_cloth.values()), axis=0).tolist()))
    return "\n".join(lines)


def _changed_line(name: str, n: int, better: int, worse: int, tie: int) -> str:
    return (f"{name}: {better + worse + tie} of {n} attempts changed: better {better}, worse {worse}, ties {tie}; "
            f"one-sided sign test p {sign_test_greater(better, worse):.3f}")


def paired(base: list[dict], new: list[dict]) -> dict:
    """{(cloth, method): [(base row, new row), ...]} over the keys in both."""
    a = {(r["cloth"], r["method"], int(r["seed"])): r for r in base}
    b = {(r["cloth"], r["method"], int(r["seed"])): r for r in new}
    out: dict = {}
    for k in sorted(a.keys() & b.keys()):
        out.setdefault(k[:2], []).append((a[k], b[k]))
    return out


def _arrays(pairs):
    g = lambda i, key: np.array([int(p[i][key]) for p in pairs])
    one = np.ones(len(pairs), int)
    return (g(0, "unfolded"), g(1, "unfolded"), g(0, "correct_steps"), g(0, "classified_steps"),
            g(1, "correct_steps"), g(1, "classified_steps"), g(0, "actions"), one, g(1, "actions"), one)


STEPS, ACTIONS = (2, 3, 4, 5), (6, 7, 8, 9)     # _arrays' (base sum, base count, new sum, new count)


def rate_diff(arrs, cols, boot: int, seed: int, scale: float = 1.0) -> tuple[float, float, float]:
    """new - base of a pooled ratio of sums (cols of _arrays: STEPS, the per-step rate, or ACTIONS,
    the actions per attempt), times scale, with a 95 % interval that resamples each group's seeds."""
    def diff(idx):
        s_b, n_b, s_n, n_n = (sum(a[j][i].sum() for a, i in zip(arrs, idx)) for j in cols)
        return scale * (s_n / max(n_n, 1) - s_b / max(n_b, 1))

    d = diff([np.arange(len(a[0])) for a in arrs])
    if boot <= 0:
        return d, float("nan"), float("nan")
    rng = np.random.default_rng(seed)
    ds = [diff([rng.integers(0, len(a[0]), len(a[0])) for a in arrs]) for _ in range(boot)]
    lo, hi = np.percentile(ds, [2.5, 97.5])
    return d, float(lo), float(hi)


def step_diff(arrs, boot: int, seed: int) -> tuple[float, float, float]:
    """Per-step rate new - base (points), pooled over the groups' _arrays, with a 95 % interval
    that resamples each group's seeds."""
    return rate_diff(arrs, STEPS, boot, seed, 100.0)


def table(groups: dict, boot: int, seed: int) -> str:
    lines = ["cloth method  | seeds | unfolded base / new | only base / only new (sign test p) "
             "| per step base / new            | difference [95 % interval] "
             "| actions / attempt base / new | difference [95 % interval]"]

    def row(name, pair_lists):
        arr = [_arrays(p) for p in pair_lists]
        cat = [np.concatenate([a[j] for a in arr]) for j in range(10)]
        ua, ub = cat[0], cat[1]
        only_a, only_b = int(((ua == 1) & (ub == 0)).sum()), int(((ua == 0) & (ub == 1)).sum())
        pa, pb = cat[2].sum() / max(cat[3].sum(), 1), cat[4].sum() / max(cat[5].sum(), 1)
        d, lo, hi = step_diff(arr, boot, seed)
        da, alo, ahi = rate_diff(arr, ACTIONS, boot, seed)
        ci = lambda lo, hi, k=1: f"[{lo:+5.{k}f}, {hi:+5.{k}f}]" if boot > 0 else "(no interval: --bootstrap 0)"
        lines.append(f"{name:13} | {len(ua):5} | {ua.sum():4} / {ub.sum():<4}         | {only_a} / {only_b} "
                     f"(p {sign_test(only_a, only_b):.2f}) | {100 * pa:5.1f} % ({cat[2].sum()}/{cat[3].sum()}) / "
                     f"{100 * pb:5.1f} % ({cat[4].sum()}/{cat[5].sum()}) | {d:+5.1f} {ci(lo, hi)} "
                     f"| {cat[6].mean():5.2f} / {cat[8].mean():5.2f}                | {da:+5.2f} {ci(alo, ahi, 2)}")

    for (cloth, method), p in groups.items():
        row(f"{cloth:5} {method}", [p])
    for method in sorted({m for _, m in groups}):    # pooled over cloths, each method apart
        sel = [p for (_, m), p in groups.items() if m == method]
        if len(sel) > 1:
            row(f"pooled {method}", sel)
    return "\n".join(lines)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("base", help="the baseline run's attempt CSV")
    ap.add_argument("new", help="the other run's attempt CSV, on (some of) the same seeds")
    ap.add_argument("--bootstrap", type=int, default=2000, help="resamples for the interval (0: none)")
    ap.add_argument("--seed", type=int, default=0, help="the resampling's seed")
    ap.add_argument("--seeds", default=None, help="compare only these attempt seeds, e.g. 100020-100059 or 1,5,7")
    a = ap.parse_args(argv)
    try:
        keep = seed_option(a.seeds)
        base, new = merge([a.base]), merge([a.new])
    except (OSError, ValueError) as e:
        print(f"error: {e}", file=sys.stderr)
        return 2
    if keep is not None:
        base, new = ([r for r in rows if int(r["seed"]) in keep] for rows in (base, new))
    groups = paired(base, new)
    if not groups:
        print(f"error: {a.base} and {a.new} share no (cloth, method, seed)"
              + (f" among --seeds {a.seeds}" if keep is not None else ""), file=sys.stderr)
        return 2
    print(table(groups, a.bootstrap, a.seed))
    print()
    print(changed(groups))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
