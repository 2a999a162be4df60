"""Does the policy's lowest-point regrasp hang the towel from a corner? From each seed's initial hang
(the Env's reset), the policy regrasps at once (FoldingPolicy._regrasp_start, then its regrasp
phases); the mesh then says whether the new holder holds a corner. It also prints how far the
silhouette's lowest row is from the frame's bottom and where the diagonal corner projects.
Scoring only: the mesh never steers.

  python scripts/regrasp_probe.py c 200000 4                          # the default policy (lift_m 0.08)
  python scripts/regrasp_probe.py c 200000 4 policy.regrasp.lift_m=0  # no lift
"""
import sys
import unfolding  # noqa
import numpy as np
from omegaconf import OmegaConf
from clothsim.configs import compose
from clothsim.env import TowelEnv
from clothsim.camera import project
from unfolding.controller import OracleController
from unfolding.corners import silhouette, lowest_point
from unfolding.policy import z_ee_from

def main():
    if len(sys.argv) < 4:
        print(__doc__, file=sys.stderr)
        return 2
    cloth, s0, n = sys.argv[1], int(sys.argv[2]), int(sys.argv[3])
    over = sys.argv[4:]
    cfg = OmegaConf.to_container(compose("evaluate", over), resolve=True)
    cfg["threads"] = 1
    env = TowelEnv({"world": cfg["world"], "camera": cfg["camera"], "cloth": cfg["episode_cloths"][cloth]}, oracle_labels=True)
    ctl = OracleController.from_config(cfg, "oracle")
    ok = 0
    for seed in range(s0, s0 + n):
        obs, info = env.reset(seed=seed)
        ctl.reset()
        pol = ctl.policy
        pol.present = obs["gripper_poses"][pol.holder][:3].astype(float).copy()
        z = z_ee_from(obs["extrinsics"], obs["gripper_poses"][pol.holder])
        mask = silhouette(obs["depth"], z, pol.gamma, 2)
        low = lowest_point(mask)
        gt = info["ground_truth"]
        hc0 = gt["outcome"]["held_corners"]
        K, T = obs["intrinsics"].astype(float), obs["extrinsics"].astype(float)
        verts, corners = np.asarray(gt["vertices"]), np.asarray(gt["corners"])
        cpx = project(verts[corners], K, T)[0]
        hold = [h for h in hc0 if h >= 0][0]
        diag = (hold + 2) % 4
        lowest_v = int(np.argmin(verts[:, 2]))
        dec = pol._regrasp_start(obs, {"mask": mask}, int(cfg["policy"]["path_points"]), "probe")
        tgt = np.asarray(dec.action["target"], float)
        d_t = float(np.linalg.norm(tgt - verts[corners[diag]]))
        msgs = []
        while True:
            obs, r, term, trunc, info = env.step(dec.action)
            msgs.append(info.get("message", ""))
            if pol.phase == "analyse":
                break
            dec = pol.act(obs, ctl.edges(obs, labels=info["oracle_labels"]))
        hc = info["ground_truth"]["outcome"]["held_corners"]
        got = any(h >= 0 for h in hc)
        ok += got
        print(f"{cloth} {seed} held0 {hc0} diag {diag} low_px {low} diag_px {np.round(cpx[diag]).astype(int).tolist()} "
              f"mask_bottom {mask.shape[0]-1 - low[1]} lowest_vertex_is_corner {lowest_v in corners.tolist()} "
              f"first target to the diagonal corner {d_t:.3f} m -> held {hc} {'OK' if got else 'MISS'} | {msgs[0][:60]}", flush=True)
    print(f"{cloth}: {ok}/{n} regrasps hold a corner")
    return 0

if __name__ == "__main__":
    sys.exit(main())
