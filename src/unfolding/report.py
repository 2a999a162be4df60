"""Seed 003's Tables 1 and 2 from closed-loop attempts, with 95 % Wilson intervals."""
from __future__ import annotations

import csv
import io
import json
from collections import Counter
from pathlib import Path

import numpy as np

from clothsim.dataset import read_jsonl, save_figure_atomic, write_png_atomic, write_text_atomic
from clothsim.states import STATE_NAMES
from edgenet.evaluation import wilson


def fmt_rate(k: int, n: int) -> str:
    p, lo, hi = wilson(k, n)
    if n == 0:
        return "   -   "
    return f"{100 * p:5.1f} % [{100 * lo:4.1f}, {100 * hi:5.1f}] ({k}/{n})"


def ending(r: dict) -> str:
    """How an attempt that did not unfold ended: a simulation error, the Env's stop (the step limit
    or a dropped towel; failed_endings() tells them apart by world.env.max_steps), or the policy's own
    "done" and which part of the ground-truth success check that stop failed. A "done" with a hand
    on no corner is the verify step passing a cloth held off its corner: the two can spread the
    cloth as fully as two corners would."""
    if r["unfolded"]:
        return "unfolded"
    if r["error"]:
        return "error"
    if not r["declared_done"]:
        return "undeclared"
    if min(r["held_corners"]) < 0:
        return "done_off_corner"
    if not r["adjacent_corners"]:
        return "done_not_adjacent"
    return "done_short_coverage"


DONE_ENDINGS = {"done_off_corner": "done off a corner", "done_not_adjacent": "done, corners not adjacent",
                "done_short_coverage": "done, coverage short"}


def endings(rs: list) -> dict:
    """summarise()'s entries for one cloth and method: each class's count, and the actions of the
    attempts the Env stopped (failed_endings() splits them at world.env.max_steps)."""
    ends = [ending(r) for r in rs]
    return {"endings": {e: ends.count(e) for e in ("error", *DONE_ENDINGS)},
            "undeclared_actions": [r["actions"] for r, e in zip(rs, ends) if e == "undeclared"]}


def summarise(results: list) -> dict:
    """Per (cloth, method): attempts, unfolding, correct-in-all-steps, per-step accuracy, actions,
    the Table 1 outcome matrix and the corner-state confusion over judged lateral points."""
    groups: dict = {}
    for r in results:
        groups.setdefault((r["cloth"], r["method"]), []).append(r)
    out = {}
    for (cloth, method), rs in sorted(groups.items()):
        rs = sorted(rs, key=lambda r: r["seed"])
        n = len(rs)
        unf = sum(r["unfolded"] for r in rs)
        allok = sum(r["correct_all_steps"] for r in rs)
        st_n = sum(r["classified_steps"] for r in rs)
        st_k = sum(r["correct_steps"] for r in rs)
        conf = np.zeros((len(STATE_NAMES),) * 2, int)
        # the lateral point whose reading chose the step's action, and the other one
        acted, other = [0, 0], [0, 0]
        for r in rs:
            for s in r["steps"]:
                for side in s.get("judged", []):
                    conf[s["true"][side], s["pred"][side]] += 1
                    if s.get("side") is not None:
                        c = acted if side == s["side"] else other
                        c[0] += int(s["pred"][side] == s["true"][side])
                        c[1] += 1
        # each attempt's first classified step: its frame comes before any grasp, rotation or
        # shake (at most the Waits of a still-moving cloth precede it), so what the planner does
        # after that look cannot move this rate; the per-step rate above counts later steps too,
        # and a shorter attempt drops some
        first = [next((s["correct"] for s in r["steps"] if s.get("correct") is not None), None) for r in rs]
        first = [f for f in first if f is not None]
        # judged steps by the Waits just before their frame: a frame after max_waits Waits is read
        # whether or not the cloth had settled, so a turn that leaves the towel swinging longer
        # shows here
        by_waits: dict = {}
        for r in rs:
            w = 0
            for s in r["steps"]:
                if s["action"] == "wait":
                    w += 1
                    continue
                if s.get("correct") is not None:
                    k = by_waits.setdefault(str(w), [0, 0])
                    k[0] += int(bool(s["correct"]))
                    k[1] += 1
                w = 0
        hidden = [r for r in rs if r["hidden_seen"]]
        # records from before wall_s was kept have none; the mean is over those that do
        ws = [r["wall_s"] for r in rs if r.get("wall_s") is not None]
        matrix = {"both_ok": sum(r["correct_all_steps"] and r["unfolded"] for r in rs),
                  "classif_x_unfold_ok": sum((not r["correct_all_steps"]) and r["unfolded"] for r in rs),
                  "classif_ok_unfold_x": sum(r["correct_all_steps"] and not r["unfolded"] for r in rs),
                  "both_x": sum((not r["correct_all_steps"]) and not r["unfolded"] for r in rs)}
        out[f"{cloth}/{method}"] = {
            "cloth": cloth, "method": method, "attempts": n, "unfolded": unf, "unfolding": wilson(unf, n),
            "correct_all_steps": allok, "classification": wilson(allok, n),
            "steps_judged": st_n, "steps_correct": st_k, "step_accuracy": wilson(st_k, st_n),
            "points_judged": int(conf.sum()), "points_correct": int(np.trace(conf)),
            "point_accuracy": wilson(int(np.trace(conf)), int(conf.sum())),
            "first_correct": int(sum(first)), "first_judged": len(first),
            "steps_by_waits": {w: by_waits[w] for w in sorted(by_waits, key=int)},
            "acted_correct": acted[0], "acted_judged": acted[1],
            "other_correct": other[0], "other_judged": other[1],
            "actions_mean": float(np.mean([r["actions"] for r in rs])) if rs else float("nan"),
            "actions_max": int(max(r["actions"] for r in rs)) if rs else 0,
            "wall_s_mean": float(np.mean(ws)) if ws else None, "wall_s_attempts": len(ws),
            "hidden_attempts": len(hidden), "hidden_unfolded": sum(r["unfolded"] for r in hidden),
            "declared_done": sum(r["declared_done"] for r in rs),
            "errors": sum(bool(r["error"]) for r in rs),
            "grasp_failures": sum(1 for r in rs for s in r["steps"] if s["action"] in ("grasp", "follow_edge") and s.get("ok") is False),
            **endings(rs),
            "matrix": matrix, "confusion": conf.tolist(), "seeds": [r["seed"] for r in rs]}
    return out


def tables(summary: dict, cfg) -> str:
    red = " (REDUCED-SIZE RUN: few attempts, briefly trained models; not the protocol)" if cfg["episodes"]["reduced"] else ""
    L = [f"Closed-loop unfolding in simulation{red}", "rates with 95 % Wilson intervals", ""]
    p1 = cfg["paper_table1"]
    L.append("Table 1: outcomes on the training towel (corner classification correct in all steps x unfolded)")
    L.append(f"{'method':>8} | {'classif O, unfold O':>20} | {'X, O':>8} | {'O, X':>8} | {'X, X':>8} | step accuracy")
    for k, s in summary.items():
        if s["cloth"] != "train":
            continue
        n, m = s["attempts"], s["matrix"]
        pct = lambda v: f"{100 * v / n:5.1f} %" if n else "  -  "
        L.append(f"{s['method']:>8} | {pct(m['both_ok']):>20} | {pct(m['classif_x_unfold_ok']):>8} | "
                 f"{pct(m['classif_ok_unfold_x']):>8} | {pct(m['both_x']):>8} | "
                 f"{fmt_rate(s['steps_correct'], s['steps_judged'])}")
    L.append(f"{'paper':>8} | {p1['both_ok']:>18} % | {p1['classif_x_unfold_ok']:>6} % | {p1['classif_ok_unfold_x']:>6} % | "
             f"{p1['both_x']:>6} % | {p1['step_accuracy']} %")
    L.append("")
    L.append("Table 2: per cloth (a-d unseen in training): corner classification correct in all steps, unfolding")
    L.append(f"{'cloth':>5} {'method':>7} | {'corner classification (attempts)':>36} | {'per step':>36} | "
             f"{'unfolding':>36} | actions | hidden (unfolded/seen) | paper classif / unfold")
    p2 = cfg["paper_table2"]
    for k, s in summary.items():
        pp = p2.get(s["cloth"])
        # a planner that classifies no corners (hough) has no classification to report
        n_cls = s["attempts"] if s["steps_judged"] else 0
        L.append(f"{s['cloth']:>5} {s['method']:>7} | {fmt_rate(s['correct_all_steps'], n_cls):>36} | "
                 f"{fmt_rate(s['steps_correct'], s['steps_judged']):>36} | {fmt_rate(s['unfolded'], s['attempts']):>36} | "
                 f"{s['actions_mean']:5.1f}   | {s['hidden_unfolded']:>3}/{s['hidden_attempts']:<3}"
                 f"                | " + (f"{pp['classification']} % / {pp['unfolding']} %" if pp else "-"))
    L.append("")
    L.append("per lateral point (a step above is correct only when both judged points are):")
    for k, s in summary.items():
        L.append(f"  {k}: {fmt_rate(s['points_correct'], s['points_judged'])}")
    L.append("")
    L.append("each attempt's first classified step (before the robot moves the cloth; what it does next cannot move this):")
    for k, s in summary.items():
        L.append(f"  {k}: {fmt_rate(s['first_correct'], s['first_judged'])}")
    L.append("")
    L.append("per step, by the Waits just before the frame (after policy.wait.max_waits of them the frame is "
             "read whether or not the cloth had settled):")
    for k, s in summary.items():
        L.append(f"  {k}: " + ", ".join(f"{w} Wait{'' if w == '1' else 's'} {fmt_rate(c, n)}"
                                        for w, (c, n) in s["steps_by_waits"].items()))
    L.append("")
    L.append("per step, the lateral point whose reading chose the action, and the other one:")
    for k, s in summary.items():
        L.append(f"  {k}: acted on {fmt_rate(s['acted_correct'], s['acted_judged'])}, "
                 f"other {fmt_rate(s['other_correct'], s['other_judged'])}")
    L.append("")
    L.append("corner-state confusion over judged lateral points (rows true, columns predicted: "
             + ", ".join(f"{i}={n}" for i, n in enumerate(STATE_NAMES)) + ")")
    for k, s in summary.items():
        L.append(f"  {k}: " + " ".join(str(row) for row in s["confusion"]))
    L.append("")
    timed = {k: s for k, s in summary.items() if s.get("wall_s_mean") is not None}
    if timed:
        L.append("wall time per attempt in its worker (s; attempts timed / all):")
        for k, s in timed.items():
            L.append(f"  {k}: {s['wall_s_mean']:.1f} ({s['wall_s_attempts']}/{s['attempts']})")
        L.append("")
    L.append("simulated robot: IK is not modelled (reach limit off): 0 IK failures by construction; "
             "grasp failures (no cloth within the grasp radius) per cloth/method: "
             + ", ".join(f"{k} {s['grasp_failures']}" for k, s in summary.items()))
    L.append("")
    L.append(failed_endings(summary, cfg))
    return "\n".join(L)


def failed_endings(summary: dict, cfg) -> str:
    """The attempts that did not unfold, by how they ended: a "done" that the ground truth refuses is
    the policy's verify step (or its grasp) at fault, a step limit its planning, a drop the robot."""
    max_steps = int(cfg["world"]["env"]["max_steps"])
    L = ["attempts that did not unfold, by how they ended (done: the policy stopped, and the ground truth "
         "found a hand on no corner (world.success.corner_tol), two corners that are not adjacent, or "
         f"adjacent ones under world.success.min_coverage; step limit: world.env.max_steps = {max_steps} "
         "actions; dropped: no gripper held the towel):"]
    for k, s in summary.items():
        und = s["undeclared_actions"]
        parts = {"step limit": sum(a >= max_steps for a in und), "dropped": sum(a < max_steps for a in und),
                 **{DONE_ENDINGS[e]: s["endings"][e] for e in DONE_ENDINGS}, "simulation error": s["endings"]["error"]}
        failed = s["attempts"] - s["unfolded"]
        L.append(f"  {k}: {failed} of {s['attempts']}" + ("" if not failed else ": " + "; ".join(
            f"{name} {n}" for name, n in parts.items() if n)))
    return "\n".join(L)


def write(summary: dict, results: list, cfg, out: Path) -> str:
    out.mkdir(parents=True, exist_ok=True)
    text = tables(summary, cfg)
    write_text_atomic(out / "tables12.txt", text + "\n")
    write_text_atomic(out / "tables12.json", json.dumps(summary, indent=1))
    buf = io.StringIO(newline="")
    w = csv.writer(buf)
    w.writerow(["cloth", "method", "seed", "unfolded", "coverage", "held_corners", "correct_all_steps",
                "classified_steps", "correct_steps", "actions", "declared_done", "error", "action_sequence"])
    for r in sorted(results, key=lambda r: (r["cloth"], r["method"], r["seed"])):
        w.writerow([r["cloth"], r["method"], r["seed"], int(r["unfolded"]), f"{r['coverage']:.3f}",
                    " ".join(map(str, r["held_corners"])), int(r["correct_all_steps"]), r["classified_steps"],
                    r["correct_steps"], r["actions"], int(r["declared_done"]), r["error"] or "",
                    " ".join(s["action"] for s in r["steps"])])
    write_text_atomic(out / "attempts.csv", buf.getvalue())
    plot(summary, cfg, out / "unfolding_success.png")
    return text


def plot(summary: dict, cfg, path: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    cloths = list(dict.fromkeys(s["cloth"] for s in summary.values()))
    methods = list(dict.fromkeys(s["method"] for s in summary.values()))
    fig, axes = plt.subplots(1, 2, figsize=(11, 3.8))
    for ax, key, title in ((axes[0], "unfolding", "unfolding success"), (axes[1], "step_accuracy", "corner classification per step")):
        w = 0.8 / max(len(methods), 1)
        for i, m in enumerate(methods):
            xs, ys, lo, hi = [], [], [], []
            for j, c in enumerate(cloths):
                s = summary.get(f"{c}/{m}")
                if s is None or s["attempts"] == 0:
                    continue
                p, a, b = s[key]
                xs.append(j + (i - (len(methods) - 1) / 2) * w)
                ys.append(100 * p)
                lo.append(100 * (p - a))
                hi.append(100 * (b - p))
            ax.bar(xs, ys, w, yerr=[lo, hi], capsize=3, label=m)
        if key == "unfolding":
            pp = cfg["paper_table2"]
            ax.scatter([j for j, c in enumerate(cloths) if c in pp], [pp[c]["unfolding"] for c in cloths if c in pp],
                       marker="_", s=300, c="k", label="paper", zorder=5)
        ax.set_xticks(range(len(cloths)), cloths)
        ax.set_ylim(0, 105)
        ax.set_ylabel("%")
        ax.set_title(title + " (95 % Wilson)")
    axes[0].legend(fontsize=8, loc="lower left")
    fig.tight_layout()
    save_figure_atomic(fig, path, dpi=110)
    plt.close(fig)


def strip(results: list, path: Path, max_frames: int = 10) -> None:
    """One row of frames per recorded attempt, the chosen action written on each frame."""
    import cv2

    rows = []
    for r in results:
        fr = r.get("frames")
        if not fr:
            continue
        fr = list(fr[:max_frames]) + [np.zeros_like(fr[0])] * max(0, max_frames - len(fr))
        row = np.hstack(fr)
        label = f"{r['cloth']} seed {r['seed']} ({r['method']}): {'unfolded' if r['unfolded'] else 'NOT unfolded'}"
        cv2.putText(row, label, (4, 14), cv2.FONT_HERSHEY_SIMPLEX, 0.45, (255, 255, 255), 1)
        rows.append(row)
    if rows:
        path.parent.mkdir(parents=True, exist_ok=True)
        write_png_atomic(path, np.vstack(rows))


def load_attempts(paths, fingerprints=None) -> tuple[list, list]:
    """The attempts of one or more attempts.jsonl files, one per (cloth, method, seed): a cache
    keeps the lines of runs made under other code, config or models beside the new ones, and a
    seed run twice must not count twice. The last line of a key wins (the newest run; files in
    the order given). With fingerprints, only lines made under one of them are kept. Returns
    (results, notes), the notes saying what was dropped and which fingerprints the tables mix."""
    keep = set(fingerprints) if fingerprints else None
    by_key: dict = {}
    notes, replaced, dropped = [], 0, 0
    for path in paths:
        path = Path(path)
        if not path.is_file():
            raise FileNotFoundError(f"{path} does not exist (run evaluate.py with out={path.parent} first)")
        for r in read_jsonl(path):      # a cut last line (an interrupted run) is dropped
            if not isinstance(r, dict) or not {"cloth", "method", "seed"} <= r.keys():
                raise ValueError(f"{path}: a line without cloth, method and seed is not an attempt record: "
                                 f"{json.dumps(r)[:80]}")
            if keep is not None and r.get("fingerprint") not in keep:
                dropped += 1
                continue
            key = (r["cloth"], r["method"], r["seed"])
            replaced += key in by_key
            by_key[key] = r
    if dropped:
        notes.append(f"{dropped} attempt(s) made under other fingerprints than {sorted(keep)} dropped")
    if replaced:
        notes.append(f"{replaced} attempt(s) run again later: only the last line of each seed counts")
    groups: dict = {}
    for (cloth, method, _), r in by_key.items():
        groups.setdefault(f"{cloth}/{method}", Counter())[r.get("fingerprint")] += 1
    for k, fp in sorted(groups.items()):
        if len(fp) > 1:
            notes.append(f"{k} mixes {len(fp)} fingerprints (code, config or models): "
                         + ", ".join(f"{f} x{n}" for f, n in fp.most_common()))
    return list(by_key.values()), notes


def main(argv=None) -> None:
    """python -m unfolding.report OUT [OUT ...] [--to DIR]: Tables 1-2 from OUT/attempts.jsonl
    (e.g. of a run that is still going, or was stopped; several OUTs are merged, one attempt per
    cloth, method and seed), with the paper's numbers from configs/evaluate.yaml."""
    import argparse
    import sys

    from omegaconf import OmegaConf

    from clothsim.configs import compose

    ap = argparse.ArgumentParser(description=main.__doc__)
    ap.add_argument("out", type=Path, nargs="+", help="evaluate.py out folder(s) holding attempts.jsonl")
    ap.add_argument("--to", type=Path, default=None,
                    help="where the tables, csv and png go (default: the single OUT; needed with several)")
    ap.add_argument("--fingerprint", action="append", default=None,
                    help="keep only attempts made under this fingerprint (repeatable)")
    a = ap.parse_args(argv)
    if a.to is None and len(a.out) > 1:
        ap.error("several OUT folders: say where the tables go with --to DIR")
    try:
        results, notes = load_attempts([o / "attempts.jsonl" for o in a.out], a.fingerprint)
    except (FileNotFoundError, ValueError) as e:
        raise SystemExit(str(e))
    for n in notes:
        print(f"note: {n}", file=sys.stderr)
    if not results:
        raise SystemExit("no attempts to report" + (f" ({'; '.join(notes)})" if notes else ""))
    cfg = OmegaConf.to_container(compose("evaluate", []), resolve=True)
    print(write(summarise(results), results, cfg, a.to or a.out[0]))


if __name__ == "__main__":
    main()
