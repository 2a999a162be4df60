"""Closed-loop unfolding attempts: the controller drives the simulated robot (TowelEnv) from the
initial position until it declares the towel unfolded or the Env's step limit ends the attempt.
Ground truth scores each step's corner classification and the final outcome; it never steers.

Attempts run in spawned worker processes (OSMesa and onnxruntime do not survive a fork), one
thread each, with a progress bar; each attempt is seeded, so results do not depend on workers."""
from __future__ import annotations

import json
from pathlib import Path

import numpy as np

from clothsim.states import FORWARD_HIDDEN, STATE_NAMES, UNKNOWN
from edgenet.pipeline import z_ee_from


def step_record(decision, info) -> dict:
    """What the policy did on one frame, and (for analysis steps) whether its corner classes
    matched the mesh's ground truth on every lateral point whose true state is known."""
    rec = {"phase": decision.phase, "action": decision.name, "side": decision.side, "note": decision.note}
    if decision.checks is not None:
        rec["checks"] = decision.checks
    if decision.phase == "analyse" and decision.analysis is None and "ground_truth" in info:
        # a planner that classifies no corners (hough): the true states still say what it faced
        rec["true"] = {s: int(info["ground_truth"][s]["state"]) for s in ("left", "right")}
    if decision.analysis is not None:
        gt = info["ground_truth"]
        pred = {s: int(decision.analysis[s].state) for s in ("left", "right")}
        true = {s: int(gt[s]["state"]) for s in ("left", "right")}
        judged = [s for s in ("left", "right") if true[s] != UNKNOWN]
        num = lambda v: None if v is None or not np.isfinite(v) else round(float(v), 4)
        # where each point sits in the state rule: its reference corner, the material distance g to
        # it, and to the corner diagonal to the held one (m; null where the rule stopped earlier);
        # for a hidden corner, the layer of the sheet behind it on its exact ray (docs/hidden_turn.txt)
        ref = {s: {"corner": int(gt[s]["corner"]), "g": num(gt[s]["g"]), "diag_m": num(gt[s].get("diag_m")),
                   "ray_behind_m": num(gt[s].get("ray_behind_m"))}
               for s in ("left", "right")}
        rec.update(pred=pred, true=true, judged=judged, ref=ref,
                   correct=(all(pred[s] == true[s] for s in judged) if judged else None))
        if all(decision.analysis[s].probs is not None for s in ("left", "right")):
            # (pattern: learned) what rules on the classifier's output could be chosen from offline
            rec["probs"] = {s: decision.analysis[s].probs for s in ("left", "right")}
            rec["geometric"] = {s: int(decision.analysis[s].geometric) for s in ("left", "right")}
        if all(decision.analysis[s].present is not None for s in ("left", "right")):
            # (with the corner locator) its P(a free corner in each point's window): locator.override_p
            rec["present"] = {s: decision.analysis[s].present for s in ("left", "right")}
    return rec


def draw(obs, decision, edges, *, gamma: float, threshold: float, size: int = 200, marks=()) -> np.ndarray:
    """A small RGB picture of the frame: depth band Z_EE +- gamma, edges (physical when
    P > threshold), lateral states and the action; marks: ((col, row), (r, g, b)) extra pixels
    to ring (e.g. where ground truth puts a hidden corner, in scoring scripts)."""
    import cv2

    d = obs["depth"]
    z = z_ee_from(obs["extrinsics"], obs["gripper_poses"][0 if obs["grippers_closed"][0] else 1])
    img = np.zeros(d.shape + (3,), np.uint8)
    band = (d > 0) & (np.abs(d - z) < gamma)
    g = np.clip(255 - (d - z + gamma) / (2 * gamma) * 200, 40, 255).astype(np.uint8)
    img[band] = np.stack([g, g, g], -1)[band]
    if edges is not None:
        rows, cols, prob = edges
        img[rows, cols] = np.where((prob > threshold)[:, None], [[40, 220, 40]], [[230, 40, 40]])
    if decision.analysis is not None:
        for s in ("left", "right"):
            lat = decision.analysis[s]
            if lat.pixel[0] >= 0:
                cv2.circle(img, lat.pixel, 6, (255, 220, 0), 1)
                cv2.putText(img, STATE_NAMES[lat.state].replace("folded_", "").replace("forward_", "fwd_"),
                            (max(lat.pixel[0] - 40, 0), max(lat.pixel[1] - 10, 10)), cv2.FONT_HERSHEY_SIMPLEX,
                            0.4, (255, 255, 255), 1)
    for p in decision.pixels:
        cv2.drawMarker(img, tuple(int(v) for v in p), (255, 0, 255), cv2.MARKER_CROSS, 10, 2)
    if len(decision.pixels) > 1:
        cv2.polylines(img, [np.asarray(decision.pixels, np.int32).reshape(-1, 1, 2)], False, (255, 0, 255), 1)
    for p, color in marks:
        cv2.circle(img, tuple(int(round(v)) for v in p), 5, tuple(int(c) for c in color), 2)
    ys, xs = np.nonzero(band)
    if len(ys):
        cy, cx = int(np.median(ys)), int(np.median(xs))
        h = int(0.42 * d.shape[0])
        y0, x0 = max(cy - h, 0), max(cx - h, 0)
        img = img[y0:y0 + 2 * h, x0:x0 + 2 * h]
    img = cv2.resize(img, (size, size))
    cv2.putText(img, decision.name, (4, size - 6), cv2.FONT_HERSHEY_SIMPLEX, 0.5, (255, 255, 0), 1)
    return img


def run_attempt(env, controller, seed: int, record: bool = False, observer=None) -> dict:
    """One attempt from TowelEnv.reset(seed): returns steps, outcome and (record=True) frames.
    observer(obs, info, decision), when given, is called before each action is sent (scoring
    scripts read the mesh there); what it returns, when callable, is called with the step's info."""
    from .controller import check_observation

    oracle = getattr(controller, "method", "") == "oracle"
    obs, info = env.reset(seed=seed)
    controller.reset()
    steps, frames, done, error = [], [], False, None
    while True:
        kw = {"labels": info["oracle_labels"]} if oracle else {}
        check_observation(obs)
        edges = controller.edges(obs, **kw)
        decision = controller.policy.act(obs, edges)
        steps.append(step_record(decision, info))
        if record:
            frames.append(draw(obs, decision, edges, gamma=controller.policy.gamma,
                               threshold=float(controller.policy.cfg["corners"]["threshold"])))
        if decision.action is None:
            done = True
            break
        after = observer(obs, info, decision) if observer is not None else None
        obs, _, terminated, truncated, info = env.step(decision.action)
        if callable(after):
            after(info)
        steps[-1]["ok"], steps[-1]["message"] = info["ok"], info["message"]
        if "ground_truth" in info:  # scoring record only
            o = info["ground_truth"]["outcome"]
            steps[-1]["after"] = {"unfolded": o["unfolded"], "coverage": round(o["coverage"], 3),
                                  "held_corners": o["held_corners"]}
        if info.get("error"):
            error = info["error"]
        if terminated or truncated:
            break
    out = env.outcome() if error is None else {"held_corners": [-1, -1], "adjacent_corners": False,
                                               "coverage": 0.0, "unfolded": False}
    judged = [s["correct"] for s in steps if s.get("correct") is not None]
    res = {"seed": int(seed), "method": controller.method, "declared_done": done, "error": error,
           "actions": sum(1 for s in steps if s["action"] != "done"),
           "waits": sum(1 for s in steps if s["action"] == "wait"), "steps": steps, **out,
           "classified_steps": len(judged), "correct_steps": int(sum(judged)),
           "correct_all_steps": bool(judged) and all(judged),
           "hidden_seen": any(s.get("true", {}).get(k) == FORWARD_HIDDEN for s in steps for k in ("left", "right"))}
    if record:
        res["frames"] = frames
    return res


# --- parallel attempts -------------------------------------------------------------------------
_W: dict = {}


def _worker_init(cfg: dict) -> None:
    # unpickling this function imported the unfolding package, whose first import is edgenet's
    # import-order guard, and clothsim, which chooses OSMesa rendering
    _W.clear()
    _W["cfg"] = cfg


def _env(cloth: str):
    from clothsim.env import TowelEnv

    key = ("env", cloth)
    if key not in _W:
        c = _W["cfg"]
        _W[key] = TowelEnv({"world": c["world"], "camera": c["camera"], "cloth": c["episode_cloths"][cloth]},
                           oracle_labels=True)
    return _W[key]


def _controller(method: str):
    from .controller import Controller, HoughController, OracleController

    key = ("ctl", method)
    if key not in _W:
        c = dict(_W["cfg"])
        c["threads"] = 1
        kind = {"oracle": OracleController, "hough": HoughController}.get(method, Controller)
        _W[key] = kind.from_config(c, method)
    return _W[key]


def _task(task):
    import time

    cloth, method, seed, record = task
    t0 = time.perf_counter()
    r = run_attempt(_env(cloth), _controller(method), seed, record)
    r["cloth"] = cloth
    # the attempt's own wall time in its worker (a paused or shared run keeps its total only)
    r["wall_s"] = round(time.perf_counter() - t0, 2)
    return r


# unfolding modules that no attempt runs (tables and figures from finished attempts, the model
# release, the corner models' training, the offline scripts' view reader): editing them leaves
# cached attempts valid
NOT_IN_ATTEMPTS = ("report.py", "release.py", "statetrain.py", "views.py")
# clothsim modules that no attempt runs: dataset generation, the dataset files (and the cache's
# JSON lines, read before any attempt), dataset pictures. tests/test_unfolding.py checks that
# the modules an attempt runs import none of them.
CLOTHSIM_NOT_IN_ATTEMPTS = ("generate.py", "dataset.py", "contact_sheet.py")


def fingerprint(cfg: dict, method: str | None = None) -> str:
    """What an attempt's result depends on besides its seed: the world, camera, cloths, policy and
    model files, and the source of the packages that run it. Cached attempts made under another
    fingerprint are not reused. With a method, only that method's model files count (adding a
    method to a run leaves the others' cached attempts valid); without, those of every method
    in cfg.episodes.methods."""
    import hashlib

    h = hashlib.sha256()
    keys = ("world", "camera", "episode_cloths", "policy", "beta", "threshold")
    h.update(json.dumps({k: cfg.get(k) for k in keys}, sort_keys=True, default=str).encode())
    from .controller import NEEDS

    methods = [method] if method is not None else (cfg.get("episodes") or {}).get("methods", NEEDS)
    used = {k for m in methods for k in NEEDS.get(m, ())}
    if (cfg.get("policy") or {}).get("pattern", "geometric") != "geometric":
        used.add("corner_state")
        if ((cfg.get("policy") or {}).get("locator") or {}).get("states"):
            used.add("corner_locator")
    for k, v in sorted((cfg.get("models") or {}).items()):
        if k in used and v and Path(v).is_file():
            # the file's content, not its size and time: a fresh clone or a copy of the same
            # model gives the same fingerprint, so results made in two checkouts compare as one code
            h.update(f"{k}:".encode() + hashlib.sha256(Path(v).read_bytes()).digest())
    root = Path(__file__).resolve().parents[1]
    files = [*(f for f in sorted((root / "clothsim").rglob("*.py")) if f.name not in CLOTHSIM_NOT_IN_ATTEMPTS),
             *(f for f in sorted((root / "unfolding").rglob("*.py")) if f.name not in NOT_IN_ATTEMPTS),
             *(root / "edgenet" / f for f in ("runtime.py", "pipeline.py", "preprocess.py"))]
    for f in files:
        h.update(f.read_bytes())
    return h.hexdigest()[:16]


def run_attempts(cfg: dict, tasks: list, workers: int, cache: Path | None = None, desc: str = "attempts") -> list:
    """tasks: (cloth, method, seed, record) tuples. With cache, finished attempts are appended to
    a JSON-lines file and skipped on a rerun (long protocols resume), when they were made under
    the same fingerprint (code, config and models)."""
    import logging
    import multiprocessing as mp

    from tqdm import tqdm

    from clothsim.dataset import read_jsonl

    done, stale = {}, 0
    fps = {m: fingerprint(cfg, m) for m in {t[1] for t in tasks}}
    if cache is not None and cache.exists():
        # a line cut by an interrupted run is dropped, and cut from the file before appending
        for r in read_jsonl(cache, repair=True):
            if r.get("method") not in fps:
                continue  # a method this run does not ask for
            if r.get("fingerprint") != fps[r["method"]]:
                stale += 1
                continue
            done[(r["cloth"], r["method"], r["seed"])] = r
        if stale:
            logging.getLogger(__name__).warning(
                "%s: %d cached attempts were made by other code, config or models: ignored", cache, stale)
    todo = [t for t in tasks if (t[0], t[1], t[2]) not in done or t[3]]
    results = [done[(t[0], t[1], t[2])] for t in tasks if (t[0], t[1], t[2]) in done and not t[3]]
    if todo:
        ctx = mp.get_context("spawn")
        f = open(cache, "a") if cache is not None else None
        try:
            with ctx.Pool(max(1, int(workers)), initializer=_worker_init, initargs=(cfg,)) as pool:
                for r in tqdm(pool.imap_unordered(_task, todo), total=len(todo), desc=desc):
                    r["fingerprint"] = fps[r["method"]]
                    results.append(r)
                    if f is not None:
                        f.write(json.dumps({k: v for k, v in r.items() if k != "frames"}) + "\n")
                        f.flush()
        finally:
            if f is not None:
                f.close()
    return results
