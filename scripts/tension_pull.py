"""How much does pulling the spread towel taut add to its coverage? (policy.tension)

A scripted spread with perfect grasps, outside the policy: from the initial position of each seed
the free hand grasps a corner adjacent to the held one (the mesh says where: scripted, like the
initial-position procedure), moves level with the presenting hand as the policy's spread does, and
Unfolds; then it pulls outward in --step increments. After each pull it prints the ground-truth
coverage and the frame's silhouette area below the hands (what policy.tension measures), both over
the cloth's flat area, and what the configured tension rule would end on:
    python scripts/tension_pull.py --cloth train --seeds 300000-300007 [--pulls 6] [--step 0.01]
"""
import argparse

import unfolding  # noqa: F401  (import-order guard: edgenet before mujoco)
import numpy as np
from omegaconf import OmegaConf

from attempt_records import seeds
from clothsim.configs import compose
from clothsim.env import TowelEnv
from edgenet.pipeline import z_ee_from
from unfolding.policy import FoldingPolicy, keep_pulling, metric_area


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--cloth", default="train")
    ap.add_argument("--seeds", default="300000-300007", help="e.g. 300000-300007 or 1,5,7")
    ap.add_argument("--pulls", type=int, default=6, help="pulls after Unfold")
    ap.add_argument("--step", type=float, default=0.01, help="m per pull")
    a = ap.parse_args()
    ecfg = OmegaConf.to_container(compose("evaluate", []), resolve=True)
    pc, gamma = ecfg["policy"], ecfg["world"]["labels"]["gamma"]
    t = pc["tension"]
    ratio = round(float(t["step"]) / a.step)
    if abs(ratio * a.step - float(t["step"])) > 1e-9:
        raise SystemExit(f"--step {a.step} must divide policy.tension.step {t['step']}")
    env = TowelEnv(compose("generate", [f"cloth={a.cloth}"]))
    pol = FoldingPolicy(pc, gamma)
    print(f"cloth {a.cloth}: coverage / silhouette area (over the flat area) after Unfold and each "
          f"{100 * a.step:.0f} cm pull; the rule (step {t['step']} m, min_gain {t['min_gain']}, max_pulls "
          f"{t['max_pulls']}) ends at the marked column")
    for seed in seeds(a.seeds):
        obs, _ = env.reset(seed=seed)
        w = env.world
        sc, rb = w.scene, w.robot
        hc = env.outcome()["held_corners"][0]
        if hc < 0:
            print(f"{seed}: the initial position holds no corner")
            continue
        rb.grasp_vertex(1, int(sc.corners[(hc + 1) % 4]))
        h, f, across = pol._across(obs)
        target = h + across * max(float(np.linalg.norm(rb.pos(1) - h)), float(pc["spread"]["min_distance"]))
        target[2] = h[2]
        rb.move(1, target[None])
        rb.unfold()
        flat = sc.cloth.width * sc.cloth.height
        cov, area = [], []
        for k in range(a.pulls + 1):
            if k:
                rb.move(1, (rb.pos(1) + across * a.step)[None])
            obs = env._obs()
            mask, _, _ = pol.below_hands(obs, z_ee_from(obs["extrinsics"], obs["gripper_poses"][0]))
            cov.append(env.outcome()["coverage"])
            area.append(metric_area(obs["depth"], obs["intrinsics"], mask) / flat if mask is not None else 0.0)
        out = env.outcome()
        # the rule on every ratio-th column (its step), as policy._tension runs it
        k, pulls, last = 0, 0, None
        while k + ratio < len(area) and keep_pulling(area[k], last, pulls, t):
            last, pulls, k = area[k], pulls + 1, k + ratio
        cells = [f"{'*' if i == k else ' '}{c:.3f}/{s:.3f}" for i, (c, s) in enumerate(zip(cov, area))]
        ok = "adjacent corners" if out["adjacent_corners"] else f"held {out['held_corners']} (no adjacent pair)"
        print(f"{seed}: {ok}: " + " ".join(cells), flush=True)


if __name__ == "__main__":
    main()
