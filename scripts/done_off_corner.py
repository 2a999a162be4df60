"""What a spread looks like when the policy says "done" with a hand off its corner. Each listed
attempt is replayed with the evaluate config, and its last frame (the one policy.verify accepted
or the step limit left) is measured near each hand:
  mat_m   : material distance (m) from the hand's held patch to the nearest corner (ground
            truth; world.success.corner_tol decides a held corner)
  above   : cloth pixels (the depth band's silhouette) above the line through the hands, within
            --window px columns of the hand but outside the gripper body's columns: a corner held
            below it would stick up there
  reach   : how far (px) the silhouette below the hands reaches outward past the hand (the
            overhang the verify rule bounds) and how far its top corner (outermost point within
            verify.corner_rows_px rows below the hand) lies from the hand's pixel
and a picture of the depth around each hand (hand green, the cloth's corners red) is written, so
that a check can be looked for before one is chosen. The frame is rendered again after the
attempt (a fresh noise draw of the same cloth). Scoring only: the mesh never steers.

    python scripts/done_off_corner.py --cloth c --method oracle --seeds 200030,200039 --out outputs/done_off_corner
"""
from __future__ import annotations

import argparse
import csv
import os

import unfolding  # noqa: F401  (import-order guard: edgenet before mujoco)
import cv2
import numpy as np

from attempt_records import episode_setup, seeds
from clothsim.camera import project
from edgenet.pipeline import z_ee_from
from unfolding.corners import silhouette
from unfolding.episodes import run_attempt
from unfolding.policy import hands_line


def hand_features(obs, pol, scene, held, window: int, gripper_half_m: float) -> tuple[list[dict], np.ndarray]:
    """Per hand: the measures above; and the full silhouette."""
    K, T = obs["intrinsics"].astype(float), obs["extrinsics"].astype(float)
    z_ee = z_ee_from(obs["extrinsics"], obs["gripper_poses"][pol.holder])
    full = silhouette(obs["depth"], z_ee, pol.gamma, int(pol.cfg["corners"]["close_px"]))
    below, gu, gv = pol.below_hands(obs, z_ee)
    rows = int(pol.cfg["verify"]["corner_rows_px"])
    H, W = full.shape
    line = hands_line(gu, gv, W)
    above_mask = full & (np.arange(H)[:, None] < line[None, :] - float(pol.cfg["verify"]["gripper_margin_px"]))
    out = []
    for k in (0, 1):
        other = 1 - k
        outward = 1.0 if gu[k] >= gu[other] else -1.0
        c0, c1 = int(max(gu[k] - window, 0)), int(min(gu[k] + window + 1, W))
        # the gripper's own body stands above its held point in the depth band: leave out its
        # columns (gripper_half_m, the widest part of the scene's gripper geometry)
        zk = float((obs["gripper_poses"][k, :3] - T[:3, 3]) @ T[:3, 2])
        body = gripper_half_m * float(K[0, 0]) / zk + 2
        cols = np.abs(np.arange(c0, c1) - gu[k]) > body
        above = int(above_mask[:, c0:c1][:, cols].sum())
        h = np.asarray(held[k], int)
        mat = (float(np.linalg.norm(scene.uv[scene.corners] - scene.uv[h].mean(0), axis=1).min())
               if len(h) else float("nan"))
        reach, top = float("nan"), float("nan")
        if below is not None:
            r0 = int(round(gv[k]))
            band = below[max(r0, 0):max(r0 + rows, 0)]
            ys, xs = np.nonzero(band)
            if len(xs):
                i = int(np.argmax(outward * xs))
                reach = float(outward * (xs[i] - gu[k]))
                top = float(np.hypot(xs[i] - gu[k], ys[i] + max(r0, 0) - gv[k]))
        out.append({"mat_m": round(mat, 4), "above": above, "reach_px": round(reach, 1), "top_px": round(top, 1),
                    "patch": int(len(h))})
    return out, full


def picture(obs, full, scene, half: int = 50) -> np.ndarray:
    """Depth around each hand, side by side (hand green, corners red, silhouette outline blue)."""
    d = obs["depth"].astype(np.float32)
    K, T = obs["intrinsics"].astype(float), obs["extrinsics"].astype(float)
    g = project(obs["gripper_poses"][:, :3].astype(float), K, T)[0]
    cpx = project(scene.verts[scene.corners], K, T)[0]
    valid = d[full]
    lo, hi = (float(np.percentile(valid, 2)), float(np.percentile(valid, 98))) if valid.size else (0.0, 1.0)
    img = np.clip((d - lo) / max(hi - lo, 1e-6), 0, 1)
    img = cv2.cvtColor((255 * (1 - img)).astype(np.uint8), cv2.COLOR_GRAY2BGR)
    img[d == 0] = 0
    cs, _ = cv2.findContours(full.astype(np.uint8), cv2.RETR_EXTERNAL, cv2.CHAIN_APPROX_NONE)
    cv2.drawContours(img, cs, -1, (255, 120, 0), 1)
    for c in cpx:
        if np.isfinite(c).all():
            cv2.circle(img, (int(round(c[0])), int(round(c[1]))), 3, (0, 0, 255), -1)
    for p in g:
        cv2.drawMarker(img, (int(round(p[0])), int(round(p[1]))), (0, 200, 0), cv2.MARKER_CROSS, 9, 1)
    pad = cv2.copyMakeBorder(img, half, half, half, half, cv2.BORDER_CONSTANT)
    tiles = [pad[int(round(p[1])):int(round(p[1])) + 2 * half, int(round(p[0])):int(round(p[0])) + 2 * half]
             for p in g]
    return cv2.resize(np.hstack(tiles), None, fx=2, fy=2, interpolation=cv2.INTER_NEAREST)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--cloth", default="c")
    ap.add_argument("--seeds", required=True, help="e.g. 200030,200039 or 200000-200009")
    ap.add_argument("--method", default="own")
    ap.add_argument("--window", type=int, default=15, help="px either side of a hand's column for `above`")
    ap.add_argument("--gripper-half", type=float, default=0.02,
                    help="m: half the gripper body's width (the scene's cylinder radius), left out of `above`")
    ap.add_argument("--out", default="outputs/done_off_corner")
    ap.add_argument("overrides", nargs="*", help="evaluate config overrides")
    a = ap.parse_args(argv)
    setup = episode_setup(a.cloth, a.method, a.overrides)
    if setup is None:
        return 2
    cfg, env, ctl = setup
    tol = float(cfg["world"]["success"]["corner_tol"])
    os.makedirs(a.out, exist_ok=True)
    path = os.path.join(a.out, f"{a.cloth}_{a.method}.csv")
    fields = ["cloth", "method", "seed", "declared_done", "unfolded", "coverage", "held_corners", "verify",
              *[f"{k}{h}" for h in (0, 1) for k in ("mat_m", "above", "reach_px", "top_px", "patch")]]
    new = not os.path.exists(path)
    with open(path, "a", newline="") as fh:
        w = csv.DictWriter(fh, fields)
        if new:
            w.writeheader()
        for seed in seeds(a.seeds):
            res = run_attempt(env, ctl, seed)
            obs = env._obs()
            pol, sc = ctl.policy, env.world.scene
            feats, full = hand_features(obs, pol, sc, env.world.robot.held, a.window, a.gripper_half)
            z_ee = z_ee_from(obs["extrinsics"], obs["gripper_poses"][pol.holder])
            ok, _, checks = pol.verify(obs, None, z_ee)
            row = {"cloth": a.cloth, "method": a.method, "seed": seed, "declared_done": res["declared_done"],
                   "unfolded": res["unfolded"], "coverage": round(res["coverage"], 3),
                   "held_corners": res["held_corners"], "verify": checks}
            for h, f in enumerate(feats):
                row.update({f"{k}{h}": v for k, v in f.items()})
            w.writerow(row)
            fh.flush()
            png = os.path.join(a.out, f"{a.cloth}_{a.method}_{seed}.png")
            cv2.imwrite(png, picture(obs, full, sc))
            off = [h for h, f in enumerate(feats) if not f["mat_m"] <= tol]
            print(f"{a.cloth} {a.method} {seed}: unfolded {res['unfolded']} done {res['declared_done']} "
                  f"held {res['held_corners']} coverage {res['coverage']:.3f} hands off a corner {off} | "
                  + " | ".join(f"hand {h}: mat {f['mat_m']:.3f} m, above {f['above']}, reach {f['reach_px']} px, "
                               f"top {f['top_px']} px, patch {f['patch']}" for h, f in enumerate(feats))
                  + f" -> {png}", flush=True)
    print(f"rows appended to {path}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
