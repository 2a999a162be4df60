"""Labelled spreads for the after-Unfold check (policy.verify): scripted grasps, outside the policy.

From the initial position of each seed the free hand grasps a hem vertex --offsets border steps
from the corner adjacent to the held one (0 = that corner: an unfolded spread; +-k = a hand k
vertices short of its corner along either hem), moves level with the presenting hand as the
policy's spread does, Unfolds and pulls taut with policy.tension's rule. The frame's silhouette
below the hands (what policy.verify measures), the grippers' pixels and the ground truth
(unfolded, coverage, held corners) of every spread are written to --out (.npz), so that other
checks can be scored offline (scripts/verify_features.py). Choose checks on cloth=train only.

    python scripts/verify_spreads.py --cloth train --seeds 300000-300019 --offsets 0 1 2 3 -1 -2 -3 \
        --out outputs/verify_spreads/train.npz
"""
import argparse
import os
import time

import unfolding  # noqa: F401  (import-order guard: edgenet before mujoco)
import numpy as np
from omegaconf import OmegaConf

from attempt_records import seeds
from clothsim.configs import compose
from clothsim.env import TowelEnv
from edgenet.pipeline import z_ee_from
from unfolding.policy import FoldingPolicy, keep_pulling, metric_area


def spread(env, pol, pc, seed: int, offset: int):
    """One scripted spread; None when the initial position holds no corner."""
    obs, _ = env.reset(seed=seed)
    sc, rb = env.world.scene, env.world.robot
    hc = env.outcome()["held_corners"][0]
    if hc < 0:
        return None
    border = list(sc.border)
    at = border.index(int(sc.corners[(hc + 1) % 4]))
    rb.grasp_vertex(1, int(border[(at + offset) % len(border)]))
    h, f, across = pol._across(obs)
    target = h + across * max(float(np.linalg.norm(rb.pos(1) - h)), float(pc["spread"]["min_distance"]))
    target[2] = h[2]
    rb.move(1, target[None])
    rb.unfold()
    t, pulls, last = pc["tension"], 0, None
    while True:
        obs = env._obs()
        z_ee = z_ee_from(obs["extrinsics"], obs["gripper_poses"][0])
        mask, gu, gv = pol.below_hands(obs, z_ee)
        if mask is None:
            break
        area = metric_area(obs["depth"], obs["intrinsics"], mask)
        if not keep_pulling(area, last, pulls, t):
            break
        last, pulls = area, pulls + 1
        rb.move(1, (rb.pos(1) + across * float(t["step"]))[None])
    done, why, checks = pol.verify(obs, None, z_ee)
    return {"mask": mask, "gu": gu, "gv": gv, "depth": obs["depth"], "pulls": pulls,
            "hands": obs["gripper_poses"][:, :3].astype(np.float32),
            "accepted": done, "checks": checks, **env.outcome()}


def spreads(env, pol, pc, seed_list, offsets):
    """(seed, offset, spread) for each seed and offset; a seed whose initial position holds no corner
    is reported and skipped."""
    for seed in seed_list:
        for off in offsets:
            r = spread(env, pol, pc, seed, off)
            if r is None:
                print(f"{seed}: the initial position holds no corner", flush=True)
                break
            yield seed, off, r


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--cloth", default="train")
    ap.add_argument("--seeds", default="300000-300019", help="e.g. 300000-300019 or 1,5,7")
    ap.add_argument("--offsets", type=int, nargs="+", default=[0, 1, 2, 3, -1, -2, -3])
    ap.add_argument("--out", required=True)
    a = ap.parse_args()
    ecfg = OmegaConf.to_container(compose("evaluate", []), resolve=True)
    pc, gamma = ecfg["policy"], ecfg["world"]["labels"]["gamma"]
    env = TowelEnv(compose("generate", [f"cloth={a.cloth}"]))
    pol = FoldingPolicy(pc, gamma)
    arrays, meta = {}, []
    t0 = time.time()
    for seed, off, r in spreads(env, pol, pc, seeds(a.seeds), a.offsets):
        i = len(meta)
        if r["mask"] is not None:
            ys, xs = np.nonzero(r["mask"])
            y0, x0 = ys.min(), xs.min()
            arrays[f"mask{i}"] = r["mask"][y0:ys.max() + 1, x0:xs.max() + 1]
            arrays[f"depth{i}"] = r["depth"][y0:ys.max() + 1, x0:xs.max() + 1].astype(np.float32)
            arrays[f"origin{i}"] = np.array([y0, x0])
        arrays[f"grippers{i}"] = np.stack([r["gu"], r["gv"]], 1)
        arrays[f"hands{i}"] = r["hands"]     # (2, 3) m, world frame: the hands' span is metric
        meta.append((seed, off, int(r["unfolded"]), float(r["coverage"]), *r["held_corners"],
                     int(r["accepted"]), r["checks"].get("fill", -1.0), r["pulls"]))
        print(f"{seed} offset {off:+d}: unfolded {int(r['unfolded'])} coverage {r['coverage']:.3f} held "
              f"{r['held_corners']} verify {'accept' if r['accepted'] else 'reject'} {r['checks']} "
              f"({time.time() - t0:.0f} s)", flush=True)
    arrays["meta"] = np.array(meta, float)
    os.makedirs(os.path.dirname(os.path.abspath(a.out)), exist_ok=True)
    tmp = a.out + ".tmp.npz"
    np.savez_compressed(tmp, cloth=a.cloth, columns="seed offset unfolded coverage held0 held1 accepted fill pulls",
                        **arrays)
    os.replace(tmp, a.out)
    print(f"{len(meta)} spreads -> {a.out}")


if __name__ == "__main__":
    main()
