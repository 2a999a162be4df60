"""Cloth above the free hand on scripted spreads: a lead for telling a hand 2 vertices off its
corner (a "done" off a corner in the closed loop) from a hand on it, chosen on the training towel.

Each spread is scripts/verify_spreads.py's (the free hand on the corner adjacent to the held one,
or --offsets border steps from it along either hem, then Unfold and the tension pulls). Its frame
is measured as scripts/done_off_corner.py measures a closed-loop frame: `above` counts the
depth band's cloth pixels above the line through the hands, within --window columns of the hand
but outside the gripper body's columns. One CSV row per spread: the ground truth (each hand's
material distance from its held patch to the nearest corner, unfolded) and `above` per hand.

    python scripts/above_hands.py --cloth train --seeds 300000-300019 --offsets 0 1 2 -1 -2 --csv out.csv
"""
from __future__ import annotations

import argparse
import csv
import os
import time

import unfolding  # noqa: F401  (import-order guard: edgenet before mujoco)
from omegaconf import OmegaConf

from attempt_records import seeds
from clothsim.configs import compose
from clothsim.env import TowelEnv
from done_off_corner import hand_features
from unfolding.policy import FoldingPolicy
from verify_spreads import spreads


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--cloth", default="train")
    ap.add_argument("--seeds", default="300000-300019")
    ap.add_argument("--offsets", type=int, nargs="+", default=[0, 1, 2, -1, -2])
    ap.add_argument("--window", type=int, default=15)
    ap.add_argument("--gripper-half", type=float, default=0.02)
    ap.add_argument("--csv", required=True)
    a = ap.parse_args(argv)
    ecfg = OmegaConf.to_container(compose("evaluate", []), resolve=True)
    pc, gamma = ecfg["policy"], ecfg["world"]["labels"]["gamma"]
    env = TowelEnv(compose("generate", [f"cloth={a.cloth}"]))
    pol = FoldingPolicy(pc, gamma)
    tol = float(ecfg["world"]["success"]["corner_tol"])
    fields = ["cloth", "seed", "offset", "unfolded", "coverage", "accepted", "mat0", "mat1", "above0", "above1",
              "patch0", "patch1"]
    os.makedirs(os.path.dirname(os.path.abspath(a.csv)), exist_ok=True)
    new = not os.path.exists(a.csv)
    t0 = time.time()
    with open(a.csv, "a", newline="") as fh:
        w = csv.DictWriter(fh, fields)
        if new:
            w.writeheader()
        for seed, off, r in spreads(env, pol, pc, seeds(a.seeds), a.offsets):
            obs = env._obs()
            feats, _ = hand_features(obs, pol, env.world.scene, env.world.robot.held, a.window, a.gripper_half)
            row = {"cloth": a.cloth, "seed": seed, "offset": off, "unfolded": int(r["unfolded"]),
                   "coverage": round(float(r["coverage"]), 3), "accepted": int(r["accepted"]),
                   **{f"{k}{h}": f[{"mat": "mat_m", "above": "above", "patch": "patch"}[k]]
                      for h, f in enumerate(feats) for k in ("mat", "above", "patch")}}
            w.writerow(row)
            fh.flush()
            print(f"{seed} {off:+d}: free hand {row['mat1']:.3f} m from a corner "
                  f"({'on' if row['mat1'] <= tol else 'off'}), above {row['above0']}/{row['above1']}, "
                  f"accepted {row['accepted']} ({time.time() - t0:.0f} s)", flush=True)
    print(f"rows appended to {a.csv}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
