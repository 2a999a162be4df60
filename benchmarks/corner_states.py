"""Joint left x right ground-truth corner-state tables over many initial positions, per cloth.

For each initial position (seeded), the state is read from the default camera view twice: right
after the plain initial-position procedure ("without") and after the free hand's randomised shape
change ("with"). Results are appended as JSON lines (resumable), then tabulated. The rows live in
benchmarks/results/corner_states/ (tracked in git): a run can stop anywhere and the next one, on
any machine, goes on from the rows already there; `--report-only` re-tabulates them.

    python benchmarks/corner_states.py --cloths train a b c d --n 500 --workers 2
"""
from __future__ import annotations

import argparse
import json
import multiprocessing as mp
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]


def one(args):
    cfg, i, seed0 = args
    cloth = cfg["cloth"]["name"]
    from clothsim.generate import config_seed, make_configuration
    from clothsim.scene import SimulationError

    t = time.perf_counter()
    for attempt in range(cfg["max_retries"] + 1):
        seed = config_seed(seed0, i, attempt)
        try:
            world, rec, rng = make_configuration(cfg, seed, shape_change=False)
        except SimulationError:
            continue
        try:
            def read():
                gt = world.ground_truth(world.view_pose(0.0))
                strain = world.scene.edge_strain()
                return gt, float(np.percentile(strain, 95)), float(strain.max())
            gt0, p95, smax = read()
            face = world.face_shown()
            try:
                mode = world.shape_change(rng)
            except SimulationError:
                continue
            gt1, _, _ = read()
        finally:
            world.close()
        return {"cloth": cloth, "i": i, "seed": seed, "held_corner": gt0["held_corner"],
                "without": [gt0["left"]["state"], gt0["right"]["state"]],
                "with": [gt1["left"]["state"], gt1["right"]["state"]], "mode": mode,
                "carried": world.shape_info["corners"], "regrasp_offset": world.info["regrasp_offset"],
                "face": face,
                "ref_corner_without": [gt0["left"]["corner"], gt0["right"]["corner"]],
                "ref_corner_with": [gt1["left"]["corner"], gt1["right"]["corner"]],
                "g_without": [gt0["left"]["g"], gt0["right"]["g"]], "g_with": [gt1["left"]["g"], gt1["right"]["g"]],
                "strain_p95": p95, "strain_max": smax, "settled": rec["settled"],
                "seconds": time.perf_counter() - t}
    return {"cloth": cloth, "i": i, "failed": True}


def table(rows, key):
    from clothsim.states import STATE_NAMES
    M = np.zeros((5, 5), int)
    for r in rows:
        M[r[key][0], r[key][1]] += 1
    n = max(1, M.sum())
    short = ["real", "back", "fwd-vis", "fwd-hid", "unknown"]
    lines = ["left \\ right " + " ".join(f"{s:>8}" for s in short) + "   total  left%"]
    for a in range(5):
        lines.append(f"{short[a]:>12} " + " ".join(f"{M[a, b]:8d}" for b in range(5))
                     + f"  {M[a].sum():6d} {100 * M[a].sum() / n:5.1f}")
    lines.append(f"{'total':>12} " + " ".join(f"{M[:, b].sum():8d}" for b in range(5)))
    lines.append(f"{'right%':>12} " + " ".join(f"{100 * M[:, b].sum() / n:8.1f}" for b in range(5)))
    return "\n".join(lines), M


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--cloths", nargs="+", default=["train", "a", "b", "c", "d"])
    ap.add_argument("--n", type=int, default=500)
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--seed", type=int, default=1000)
    ap.add_argument("--out", default=str(ROOT / "benchmarks" / "results" / "corner_states"))
    ap.add_argument("--report-only", action="store_true")
    ap.add_argument("--override", nargs="*", default=[], help="Hydra overrides, e.g. world.shape_change.probability=1")
    a = ap.parse_args()
    out = Path(a.out)
    out.mkdir(parents=True, exist_ok=True)
    from tqdm import tqdm

    from clothsim.dataset import read_jsonl, write_json_atomic
    for cloth in a.cloths:
        f = out / f"{cloth}.jsonl"
        done = {r["i"] for r in read_jsonl(f, repair=not a.report_only)}
        from omegaconf import OmegaConf
        from clothsim.configs import compose
        cfg = OmegaConf.to_container(compose("generate", [f"cloth={cloth}", *a.override]), resolve=True)
        # rows are only resumed under the configuration that made them (world, cloth, seed)
        made = {"world": cfg["world"], "cloth": cfg["cloth"], "seed": a.seed, "max_retries": cfg["max_retries"]}
        cf = out / f"{cloth}.config.json"
        if cf.exists() and json.loads(cf.read_text()) != json.loads(json.dumps(made)):
            raise SystemExit(f"{f} was made under another world/cloth configuration ({cf}); "
                             f"use another --out or delete both files")
        if not cf.exists() and not a.report_only:
            write_json_atomic(cf, made)
        todo = [(cfg, i, a.seed) for i in range(a.n) if i not in done]
        if todo and not a.report_only:
            with mp.get_context("spawn").Pool(a.workers) as pool, f.open("a") as fh:
                for r in tqdm(pool.imap_unordered(one, todo), total=len(todo), desc=cloth):
                    fh.write(json.dumps(r) + "\n")
                    fh.flush()
    for cloth in a.cloths:
        f = out / f"{cloth}.jsonl"
        if not f.exists():
            continue
        rows = read_jsonl(f)
        ok = [r for r in rows if not r.get("failed")]
        print(f"\n=== cloth {cloth}: {len(ok)} initial positions ({len(rows) - len(ok)} failed after retries); "
              f"held point is a corner in {100 * np.mean([r['held_corner'] >= 0 for r in ok]):.1f} %; "
              f"edge strain p95 {np.median([r['strain_p95'] for r in ok]) * 100:.2f} % (median), "
              f"max {np.max([r['strain_max'] for r in ok]) * 100:.1f} %; "
              f"{np.mean([r['seconds'] for r in ok]):.1f} s per position")
        for key in ("without", "with"):
            t, M = table(ok, key)
            print(f"-- {key} shape changes --\n{t}")
        modes = {}
        for r in ok:
            modes[r["mode"]] = modes.get(r["mode"], 0) + 1
        print("shape changes:", modes)
        # where each mode leaves hidden forward folds, per image side (the target is per side)
        from clothsim.states import FORWARD_HIDDEN
        hid = {m: [sum(r["with"][k] == FORWARD_HIDDEN for r in ok if r["mode"] == m) for k in (0, 1)] for m in modes}
        print("forward hidden after each shape change (left, right):", hid)


if __name__ == "__main__":
    sys.exit(main())
