"""Does a Follow-Edge reach the hidden corner? A probe on lateral points that are truly folded
forward with the corner hidden (ground truth picks the cases; the policy's own code plans the
slide from the frame: corners.locate's followed hem, FoldingPolicy.follow_path).

For each case the Env is reset to the seed, the free hand slides along the planned path, and the
mesh scores the slide: the material distance (m) from each pinch to the nearest free corner
adjacent to the held one (first, closest, last pinch) and whether the hand holds a corner after
it (world.success.corner_tol from the patch's centre; `adjacent`: one adjacent to the held
corner, which an Unfold needs). It also says where the hidden corner was in the frame: its image
distance from the visible hem's end (px) and how far it lay behind the frame's depth at its pixel
(m, + = behind the visible surface, i.e. occluded). With --finish, the policy then goes on from the slide as in an
attempt (spread, Unfold, check, ...) and the attempt's outcome is scored too. `natural` marks
the cases where the selector, reading the states right, would slide on that side itself (the
scan's flag); the others are forced.

Scoring only: the mesh never steers. Cases come from scripts/follow_edge_seeds.py's scan; with
--state forward_visible the slide is made on visible forward folds instead, as after the corner
classifier misread one as hidden (b's commonest confusion).

  python scripts/follow_edge_probe.py --scan docs/follow_edge_seeds_train.jsonl models=release
  python scripts/follow_edge_probe.py --cases 300046:left,300152:left policy.follow.extension_px=24
  python scripts/follow_edge_probe.py --cases 300046:left,300152:left,300167:left,300193:right --png docs/follow_edge_probe_train.png
"""
from __future__ import annotations

import argparse
import json
import os

import unfolding  # noqa: F401  (import-order guard: edgenet before mujoco)
import numpy as np

from attempt_records import episode_setup
from clothsim.camera import project
from clothsim.dataset import read_jsonl
from clothsim.robot import Robot
from clothsim.states import FORWARD_HIDDEN, STATE_NAMES
from edgenet.pipeline import z_ee_from
from unfolding.corners import analyse
from unfolding.episodes import draw
from unfolding.policy import Decision, _action

_SLIDE: list = []
_attach = Robot._attach


def _recording_attach(self, arm, verts):
    """The world's attach, recording each pinch of the slide."""
    _SLIDE.append(np.asarray(verts, int).copy())
    return _attach(self, arm, verts)


def cases_from(scan: str | None, given: str | None, cloth: str, state: str = STATE_NAMES[FORWARD_HIDDEN],
               limit: int | None = None) -> list[tuple[int, str]]:
    """[(seed, side)]: --cases as given, else the scan's lateral points in the true `state`."""
    if given:
        out = []
        for c in given.split(","):
            s, side = c.split(":")
            if side not in ("left", "right"):
                raise SystemExit(f"--cases: side must be left or right, got {side!r} in {c!r}")
            out.append((int(s), side))
        return out
    if state not in STATE_NAMES:
        raise SystemExit(f"--state must be one of {list(STATE_NAMES)}, got {state!r}")
    rows = read_jsonl(scan)
    out = [(r["seed"], side) for r in rows if r.get("cloth") == cloth
           for side in ("left", "right") if r[side] == state]
    return out[:limit] if limit else out


def picture(obs, dec, edges, cpx, cfg: dict, row: dict) -> np.ndarray:
    """The frame with the planned slide (magenta) and the hidden corner (cyan ring)."""
    import cv2

    img = draw(obs, dec, edges, gamma=float(cfg["world"]["labels"]["gamma"]), threshold=float(cfg["threshold"]),
               size=240, marks=[(cpx, (0, 255, 255))])
    cv2.putText(img, f"{row['seed']} {row['side']}", (4, 14), cv2.FONT_HERSHEY_SIMPLEX, 0.45, (255, 255, 0), 1)
    return img


def probe(env, ctl, seed: int, side: str, finish: bool, pictures: list | None = None, cfg: dict | None = None) -> dict:
    """One case's row; with a list `pictures` (and the evaluate config cfg) its picture is appended."""
    oracle = ctl.method == "oracle"
    obs, info = env.reset(seed=seed)
    ctl.reset()
    pol = ctl.policy
    gt = info["ground_truth"]
    row = {"seed": seed, "side": side, "true": STATE_NAMES[int(gt[side]["state"])]}
    edges = ctl.edges(obs, **({"labels": info["oracle_labels"]} if oracle else {}))
    z_ee = z_ee_from(obs["extrinsics"], obs["gripper_poses"][pol.holder])
    gpx = pol._gripper_pixels(obs)[pol.holder]
    a = analyse(obs["depth"], z_ee, pol.gamma, *edges, pol.cfg["corners"], held_px=gpx)
    _, path, where = pol.target(a, a[side], FORWARD_HIDDEN)
    if not path:
        row.update(planned=False, note=where)
        return row
    n_path = int(pol.cfg["path_points"])
    pts, world = pol.follow_path(path, obs, a["mask"], int(pol.cfg["grasp"]["inward_px"]), n_path)
    # where the hidden corner is: the adjacent free corner nearest to the planned slide's end
    free = pol.free
    verts, corners, uv = np.asarray(gt["vertices"]), np.asarray(gt["corners"]), env.world.scene.uv
    hc = gt["outcome"]["held_corners"][pol.holder]
    cand = [(hc + 1) % 4, (hc + 3) % 4] if hc >= 0 else list(range(4))
    k = min(cand, key=lambda j: np.linalg.norm(verts[corners[j]] - world[-1]))
    cv = verts[corners[k]]
    K, T = obs["intrinsics"].astype(float), obs["extrinsics"].astype(float)
    cpx = project(cv[None], K, T)[0][0]
    c, r = int(round(cpx[0])), int(round(cpx[1]))
    H, W = obs["depth"].shape
    zc = float((cv - T[:3, 3]) @ T[:3, 2])
    zf = float(obs["depth"][r, c]) if 0 <= r < H and 0 <= c < W else float("nan")
    end = np.asarray(path[-1], float)
    row.update(planned=True, visible_end_px=round(float(np.linalg.norm(cpx - end)), 1),
               slide_end_px=round(float(np.linalg.norm(cpx - np.asarray(pts[-1], float))), 1),
               slide_end_m=round(float(np.linalg.norm(world[-1] - cv)), 4),
               behind_m=round(zc - zf, 4) if zf > 0 else None)
    _SLIDE.clear()
    dec = Decision(_action("follow_edge", free, n_path, path=world), "follow_edge", "analyse", a, side, pts, where)
    if pictures is not None:
        pictures.append(picture(obs, dec, edges, cpx, cfg, row))
    pol.phase = "follow_check"
    pol.acted_side = side
    obs, _, term, trunc, info = env.step(dec.action)
    d = [min(float(np.linalg.norm(uv[v] - uv[corners[j]], axis=1).min()) for j in cand) for v in _SLIDE if len(v)]
    h = info.get("ground_truth", {}).get("outcome", {}).get("held_corners", [-1, -1])[free]
    row.update(pinches=len(d), first_m=round(d[0], 4) if d else None, closest_m=round(min(d), 4) if d else None,
               last_m=round(d[-1], 4) if d else None, held_corner=bool(info["ok"] and h >= 0),
               adjacent=bool(info["ok"] and h in cand and hc >= 0), message=info["message"])
    if finish:
        n, seen = 1, None
        while not (term or trunc):      # the Env truncates at world.env.max_steps
            dec = pol.act(obs, ctl.edges(obs, **({"labels": info["oracle_labels"]} if oracle else {})))
            if dec.action is None:
                break
            if seen is None and dec.phase == "analyse" and dec.analysis is not None:
                g = info["ground_truth"]     # the first frame analysed after the slide
                seen = {s: STATE_NAMES[int(g[s]["state"])] for s in ("left", "right")}
                seen["action"] = dec.name
            obs, _, term, trunc, info = env.step(dec.action)
            n += 1
        row["next_frame"] = seen
        out = env.outcome()
        row.update(actions=n, unfolded=bool(out.get("unfolded")), coverage=out.get("coverage"))
    return row


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--cloth", default="train")
    ap.add_argument("--scan", default="docs/follow_edge_seeds_train.jsonl", help="follow_edge_seeds.py output")
    ap.add_argument("--cases", default=None, help="seed:side,... instead of the scan's hidden lateral points")
    ap.add_argument("--state", default=STATE_NAMES[FORWARD_HIDDEN],
                    help="the scan's lateral points in this true state (forward_visible: a hidden misreading)")
    ap.add_argument("--limit", type=int, default=None, help="at most this many cases")
    ap.add_argument("--method", default="own")
    ap.add_argument("--finish", action="store_true", help="go on from the slide as an attempt does")
    ap.add_argument("--out", default=None, help="JSON lines, one per case")
    ap.add_argument("--png", default=None, help="a contact sheet of the planned slides and the hidden corners")
    ap.add_argument("overrides", nargs="*", help="evaluate config overrides, e.g. policy.follow.extension_px=24")
    a = ap.parse_args(argv)
    cases = cases_from(a.scan, a.cases, a.cloth, a.state, a.limit)     # bad --cases fail before the Env starts
    setup = episode_setup(a.cloth, a.method, a.overrides)
    if setup is None:
        return 2
    cfg, env, ctl = setup
    Robot._attach = _recording_attach
    rows, pictures = [], ([] if a.png else None)
    f = open(a.out, "a") if a.out else None
    # natural: the selector, reading the states right, would Follow-Edge on this frame (the scan's flag)
    natural = {r["seed"]: r.get("follow_edge") for r in read_jsonl(a.scan) if r.get("cloth") == a.cloth} \
        if a.scan and os.path.exists(a.scan) else {}
    for seed, side in cases:
        row = probe(env, ctl, seed, side, a.finish, pictures, cfg)
        row["natural"] = bool(natural.get(seed)) and row["true"] == STATE_NAMES[FORWARD_HIDDEN]
        rows.append(row)
        print(json.dumps(row), flush=True)
        if f:
            f.write(json.dumps(row) + "\n")
            f.flush()
    if pictures:
        import cv2

        cols = min(4, len(pictures))
        pictures += [np.zeros_like(pictures[0])] * (-len(pictures) % cols)
        sheet = np.vstack([np.hstack(pictures[i:i + cols]) for i in range(0, len(pictures), cols)])
        tmp = a.png + ".tmp.png"
        cv2.imwrite(tmp, cv2.cvtColor(sheet, cv2.COLOR_RGB2BGR))
        os.replace(tmp, a.png)
    done = [r for r in rows if r.get("planned")]
    nat = [r for r in done if r.get("natural")]
    if nat and a.finish:
        print(f"natural cases: {len(nat)}, unfolded {sum(r['unfolded'] for r in nat)}, "
              f"actions {sum(r['actions'] for r in nat)} in all")
    if done:
        med = lambda k: float(np.median([r[k] for r in done if r.get(k) is not None]))  # noqa: E731
        print(f"{len(done)} of {len(rows)} slides planned; {sum(r['held_corner'] for r in done)} ended holding a corner "
              f"({sum(r['adjacent'] for r in done)} adjacent to the held one); "
              f"median closest {med('closest_m'):.3f} m, last {med('last_m'):.3f} m; hidden corner "
              f"{med('visible_end_px'):.1f} px from the hem's visible end, {med('behind_m'):+.3f} m behind the surface"
              + (f"; unfolded {sum(r['unfolded'] for r in done)}, actions {np.mean([r['actions'] for r in done]):.1f}"
                 if a.finish else ""))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
