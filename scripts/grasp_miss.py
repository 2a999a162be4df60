"""Why does a grasp land off the corner? For every Grasp that the corner analysis chose (analyse
phase, lateral point's state read right), in closed-loop attempts, the mesh before the grasp says
where the nearest free corner adjacent to the held one is, and this splits the aim's error into
  img   : the target pixel's distance to that corner's pixel (px, and m at the corner's depth)
  ray   : the target's offset from the corner vertex along the camera's viewing ray (m, + = behind)
  near  : the material distance (m) of the vertex nearest to the target (what the gripper takes)
          to that corner, and whether the grasp then held a corner;
  moved : how far (m) that corner moved between the frame and the gripper's arrival (the cloth
          still swinging).
So a miss with a small img but a large near is a depth (layer) error, a large img an image aim
error. Scoring only: the mesh never steers.
With --follow-edge, each Follow-Edge that the analysis chose is scored too: the material distance
(m) of the slide's pinches to the nearest free corner adjacent to the held one (first pinch,
closest, last) and what the hand holds after the slide.
With --depth-rules, each grasp is also replayed in thought with other depth rules for the target
(policy.grasp.depth_percentile : depth_window_px): the world's own vertex pick on the cloth as it
hangs before the grasp, scored as the world scores a held corner (the gripper does not touch the
cloth on its way, so the pick is what the grasp would take). With --shifts, each grasp is replayed
in thought the same way with its target moved outward (horizontally across the camera's view,
toward the lateral point's side of the image) and up by the given metres.

  python scripts/grasp_miss.py --cloth b --seeds 100000-100019 [--method oracle|own] [--csv out.csv]
  python scripts/grasp_miss.py --cloth train --seeds 300000-300029 --depth-rules 25:3,10:3,0:3,25:1
  python scripts/grasp_miss.py --cloth train --seeds 300000-300029 --shifts 0.01:0,0.02:0,0.01:0.01
"""
from __future__ import annotations

import argparse
import csv

import unfolding  # noqa: F401  (import-order guard: edgenet before mujoco)
import numpy as np

from attempt_records import episode_setup, seeds
from clothsim.camera import project
from clothsim.states import STATE_NAMES
from clothsim.robot import Robot
from unfolding.episodes import run_attempt

_AT_PICK: dict = {}
_pick = Robot._pick_vertices


def _recording_pick(self, point):
    """The world's pick, recording where the vertices are when the gripper arrives."""
    _AT_PICK["verts"] = self.scene.verts.copy()
    return _pick(self, point)


_SLIDE: list = []
_attach = Robot._attach


def _recording_attach(self, arm, verts):
    """The world's attach, recording each pinch of a slide (Follow-Edge re-pinches as it goes)."""
    _SLIDE.append(np.asarray(verts, int).copy())
    return _attach(self, arm, verts)


def follow_row(env, dec, gt, info_after, cloth: str, seed: int) -> dict:
    """A Follow-Edge's pinches against the nearest free corner adjacent to the held one."""
    free = int(np.asarray(dec.action["arm"]).item())
    uv, corners = env.world.scene.uv, np.asarray(gt["corners"])
    hc = gt["outcome"]["held_corners"][1 - free]
    cand = [(hc + 1) % 4, (hc + 3) % 4] if hc >= 0 else list(range(4))
    d = [min(float(np.linalg.norm(uv[v] - uv[corners[k]], axis=1).min()) for k in cand) for v in _SLIDE if len(v)]
    h = info_after.get("ground_truth", {}).get("outcome", {}).get("held_corners", [-1, -1])[free]
    return {"cloth": cloth, "seed": seed, "true": STATE_NAMES[int(gt[dec.side]["state"])],
            "pred": STATE_NAMES[int(dec.analysis[dec.side].state)], "pinches": len(d),
            "first_m": round(d[0], 4) if d else None, "closest_m": round(min(d), 4) if d else None,
            "last_m": round(d[-1], 4) if d else None, "held_corner": h >= 0 if info_after["ok"] else None,
            "message": info_after["message"], "note": dec.note}


def would_hold(env, target) -> bool:
    """Whether a grasp at target would hold a corner: the world's own vertex pick on the cloth as it
    hangs, scored as the world scores a held corner."""
    from clothsim.scoring import held_corners

    patch = env.world.robot._pick_vertices(target)
    tol = env.cfg["world"]["success"]["corner_tol"]
    return bool(len(patch)) and held_corners(env.world.scene, [patch], tol)[0] >= 0


def replay(env, ctl, dec, obs, rules) -> dict:
    """{rule: held a corner} for the grasp dec, had its target's depth come from each rule."""
    g = ctl.policy.cfg["grasp"]
    keep = dict(g)
    out = {}
    try:
        for pct, win in rules:
            g["depth_percentile"], g["depth_window_px"] = pct, win
            out[f"{pct:g}:{win}"] = would_hold(env, ctl.policy.to_world(dec.pixels[0], obs, dec.analysis["mask"]))
    finally:
        g.clear()
        g.update(keep)
    return out


def shifted(env, obs, dec, shifts) -> dict:
    """{"out:up": held a corner} for the grasp dec, had its target moved outward and up (m)."""
    ex = obs["extrinsics"][:3, 0].astype(float).copy()
    ex[2] = 0
    ex /= np.linalg.norm(ex)
    out_dir = ex if dec.side == "right" else -ex     # image right is the camera's +x
    base = np.asarray(dec.action["target"], float)
    res = {}
    for o, u in shifts:
        res[f"{o:g}:{u:g}"] = would_hold(env, base + o * out_dir + np.array([0.0, 0.0, u]))
    return res


def grasp_rows(env, ctl, seed: int, cloth: str, rules=(), follows=None, shifts=()) -> list[dict]:
    """Grasp rows of one attempt (run_attempt's loop, observed); with a list `follows`, Follow-Edge
    rows are appended to it."""
    rows = []

    def observe(obs, info, dec):
        gt = info["ground_truth"]
        row = None
        if dec.phase == "analyse" and dec.name == "grasp" and dec.analysis is not None and dec.side:
            free = int(np.asarray(dec.action["arm"]).item())
            t, p = int(gt[dec.side]["state"]), int(dec.analysis[dec.side].state)
            sc = env.world.scene
            verts, corners = np.asarray(gt["vertices"]), np.asarray(gt["corners"])
            hc = gt["outcome"]["held_corners"][1 - free]
            cand = [(hc + 1) % 4, (hc + 3) % 4] if hc >= 0 else list(range(4))
            target = np.asarray(dec.action["target"], float)
            K, T = obs["intrinsics"].astype(float), obs["extrinsics"].astype(float)
            k = min(cand, key=lambda j: np.linalg.norm(verts[corners[j]] - target))
            cv = verts[corners[k]]
            cpx = project(cv[None], K, T)[0][0]
            tpx = np.asarray(dec.pixels[0], float) if dec.pixels else project(target[None], K, T)[0][0]
            ray = cv - T[:3, 3]
            ray /= np.linalg.norm(ray)
            near = int(np.argmin(np.linalg.norm(verts - target, axis=1)))
            mat = float(np.linalg.norm(sc.uv[near] - sc.uv[corners[k]]))
            zc = float((cv - T[:3, 3]) @ T[:3, 2])
            img = float(np.linalg.norm(tpx - cpx))
            row = {"cloth": cloth, "seed": seed, "true": STATE_NAMES[t], "pred": STATE_NAMES[p],
                   "img_px": round(img, 1), "img_m": round(img * zc / K[0, 0], 4),
                   "ray_m": round(float((target - cv) @ ray), 4),
                   "d3_m": round(float(np.linalg.norm(target - cv)), 4),
                   "near_mat_m": round(mat, 4), "note": dec.note, "message": ""}
            if rules:
                row.update({f"rule {k}": v for k, v in replay(env, ctl, dec, obs, rules).items()})
            if shifts:
                # the unshifted pick first: the baseline every shift is read against
                row.update({f"shift {k}": v for k, v in shifted(env, obs, dec, [(0.0, 0.0), *shifts]).items()})
        _AT_PICK.clear()
        _SLIDE.clear()
        follow = follows is not None and dec.phase == "analyse" and dec.name == "follow_edge" and dec.side

        def after(info_after):
            if follow:
                follows.append(follow_row(env, dec, gt, info_after, cloth, seed))
            if row is None:
                return
            if "verts" in _AT_PICK:
                row["moved_m"] = round(float(np.linalg.norm(_AT_PICK["verts"][corners[k]] - cv)), 4)
            h = info_after.get("ground_truth", {}).get("outcome", {}).get("held_corners", [-1, -1])[free]
            row["held_corner"] = h >= 0 if info_after["ok"] else None
            row["message"] = info_after["message"]
            held = np.asarray(info_after.get("ground_truth", {}).get("held", [[], []])[free], int)
            if info_after["ok"] and len(held):
                uv = env.world.scene.uv
                row["patch_mat_m"] = round(float(np.linalg.norm(uv[held] - uv[held[0]], axis=1).max()), 4)
            rows.append(row)
        return after

    run_attempt(env, ctl, seed, observer=observe)
    return rows


def _pairs(ap, text: str, option: str, expected: str, first, second) -> list[tuple]:
    """An option's comma-separated a:b items, each cast; a bad item is a usage error naming the option."""
    out = []
    for item in (x for x in text.split(",") if x):
        try:
            a, b = item.split(":")
            out.append((first(a), second(b)))
        except ValueError:
            ap.error(f"{option}: expected {expected}, got {item!r}")
    return out


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--cloth", default="b")
    ap.add_argument("--seeds", default="100000-100019")
    ap.add_argument("--method", default="oracle")
    ap.add_argument("--csv", default=None)
    ap.add_argument("--depth-rules", default="", help="percentile:window_px,... to replay each grasp with")
    ap.add_argument("--follow-edge", action="store_true", help="also score each Follow-Edge's slide")
    ap.add_argument("--shifts", default="", help="out_m:up_m,... target shifts to replay each grasp with")
    ap.add_argument("overrides", nargs="*", help="evaluate config overrides, e.g. policy.grasp.push_in=0.0")
    a = ap.parse_args(argv)
    rules = _pairs(ap, a.depth_rules, "--depth-rules", "percentile:window_px items such as 25:3,0:1", float, int)
    shifts = _pairs(ap, a.shifts, "--shifts", "out_m:up_m items such as 0.01:0,0.02:0.01", float, float)
    setup = episode_setup(a.cloth, a.method, a.overrides)
    if setup is None:
        return 2
    cfg, env, ctl = setup
    Robot._pick_vertices = _recording_pick
    Robot._attach = _recording_attach
    follows = [] if a.follow_edge else None
    rows = []
    for s in seeds(a.seeds):
        r = grasp_rows(env, ctl, s, a.cloth, rules, follows, shifts)
        rows += r
        for x in r:
            print(f"{s} {x['true']:>16} pred {x['pred']:>16} img {x['img_px']:5.1f}px {x['img_m']:.3f}m "
                  f"ray {x['ray_m']:+.3f} d3 {x['d3_m']:.3f} near {x['near_mat_m']:.3f} held {x['held_corner']} patch {x.get('patch_mat_m', -1):.3f} "
                  f"moved {x.get('moved_m', -1):.3f}"
                  + "".join(f" {k} {v}" for k, v in x.items() if k.startswith(("rule ", "shift "))),
                  flush=True)
    ok = [x for x in rows if x["true"] == x["pred"] and x["held_corner"] is not None]
    for st in sorted({x["true"] for x in ok}):
        g = [x for x in ok if x["true"] == st]
        hit = [x for x in g if x["held_corner"]]
        miss = [x for x in g if not x["held_corner"]]
        med = lambda v: float(np.median(v)) if v else float("nan")  # noqa: E731
        print(f"{st}: {len(g)} grasps, {len(hit)} on a corner; misses: median img {med([x['img_m'] for x in miss]):.3f} m, "
              f"ray {med([x['ray_m'] for x in miss]):+.3f} m, near {med([x['near_mat_m'] for x in miss]):.3f} m; "
              f"hits: img {med([x['img_m'] for x in hit]):.3f} m, ray {med([x['ray_m'] for x in hit]):+.3f} m")
    for k in [k for k in (rows[0] if rows else {}) if k.startswith("rule ")]:
        for st in sorted({x["true"] for x in ok}):
            g = [x for x in ok if x["true"] == st]
            print(f"{k}: {st}: {sum(x[k] for x in g)} of {len(g)} would hold a corner")
    for k in [k for k in (rows[0] if rows else {}) if k.startswith("shift ")]:
        for st in sorted({x["true"] for x in rows}):
            g = [x for x in rows if x["true"] == st and x["held_corner"] is not None]
            print(f"{k}: every grasp of a true {st}: {sum(x[k] for x in g)} of {len(g)} would hold a corner "
                  f"(in the loop {sum(bool(x['held_corner']) for x in g)})")
    for x in follows or []:
        print(f"follow-edge {x['seed']} {x['true']:>16} pred {x['pred']:>16} pinches {x['pinches']:2d} "
              f"first {x['first_m']} closest {x['closest_m']} last {x['last_m']} m held corner {x['held_corner']}")
    if follows:
        right = [x for x in follows if x["true"] == x["pred"]]
        print(f"follow-edge: {len(follows)} slides ({len(right)} on a state read right), "
              f"{sum(bool(x['held_corner']) for x in follows)} ended holding a corner "
              f"({sum(bool(x['held_corner']) for x in right)} of those read right); median closest "
              f"{float(np.median([x['closest_m'] for x in follows if x['closest_m'] is not None])):.3f} m")
    if a.csv:
        with open(a.csv, "w", newline="") as f:
            w = csv.DictWriter(f, fieldnames=list(rows[0]) if rows else ["cloth"])
            w.writeheader()
            w.writerows(rows)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
