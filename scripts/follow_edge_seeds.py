"""Training-towel seeds on which the selector, reading the corners right, would Follow-Edge.

A change to the Follow-Edge has to be chosen on the training towel, but its attempts seldom make
one: the selector follows an edge only when a lateral point is folded forward with its corner
hidden and the other point offers nothing better (not a real corner, not a visible one), a few
per cent of initial positions. This scans Env resets (the initial position and its shape change,
as an attempt starts) and writes one JSON line per seed with the ground-truth lateral states and
whether the frame is such a case, so that tension_pull.py / grasp_miss.py-style runs can take the
cases directly (`--follow-edge` with `--seeds`). Resumes: seeds already in --out are skipped.

    python scripts/follow_edge_seeds.py --seeds 300000-300199 --out docs/follow_edge_seeds_train.jsonl
"""
from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

import unfolding  # noqa: F401  (import-order guard: edgenet before mujoco)
from omegaconf import OmegaConf

from attempt_records import seeds
from clothsim.configs import compose
from clothsim.dataset import read_jsonl
from clothsim.env import TowelEnv
from clothsim.states import BACKWARD, FORWARD_HIDDEN, STATE_NAMES, UNKNOWN


def follows(left: int, right: int) -> bool:
    """The selector's choice read from the true states: a hidden forward fold on one side and
    nothing it ranks higher (real corner, forward visible) on the other."""
    other = {FORWARD_HIDDEN, BACKWARD, UNKNOWN}
    return (left == FORWARD_HIDDEN and right in other) or (right == FORWARD_HIDDEN and left in other)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--cloth", default="train")
    ap.add_argument("--seeds", default="300000-300199")
    ap.add_argument("--out", required=True)
    ap.add_argument("overrides", nargs="*", help="evaluate config overrides")
    a = ap.parse_args(argv)
    cfg = OmegaConf.to_container(compose("evaluate", a.overrides), resolve=True)
    if a.cloth not in cfg["episode_cloths"]:
        print(f"--cloth must be one of {sorted(cfg['episode_cloths'])}, got {a.cloth!r}", file=sys.stderr)
        return 2
    out = Path(a.out)
    # repair: a run killed mid-line leaves a cut last line; it is cut off so appends start afresh
    done = {r["seed"] for r in read_jsonl(out, repair=True) if r.get("cloth") == a.cloth}
    env = TowelEnv({"world": cfg["world"], "camera": cfg["camera"], "cloth": cfg["episode_cloths"][a.cloth]})
    n = 0
    with out.open("a") as f:
        for s in seeds(a.seeds):
            if s in done:
                continue
            t = time.perf_counter()
            _, info = env.reset(seed=s)
            gt = info["ground_truth"]
            lt, rt = int(gt["left"]["state"]), int(gt["right"]["state"])
            rec = {"cloth": a.cloth, "seed": s, "left": STATE_NAMES[lt], "right": STATE_NAMES[rt],
                   "follow_edge": follows(lt, rt), "seconds": round(time.perf_counter() - t, 1)}
            f.write(json.dumps(rec) + "\n")
            f.flush()
            n += rec["follow_edge"]
            print(json.dumps(rec), flush=True)
    print(f"{n} new follow-edge seed(s)", file=sys.stderr)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
