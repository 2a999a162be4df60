"""Would a half turn reveal a hidden corner? For each lateral point of a dataset whose reference
corner is hidden (ground truth folded backward or forward-hidden), whether that corner is visible
from the view opposite (the camera orbits the hanging cloth: 180 degrees, as policy.rotate_deg
turns it), from a view within --within degrees of the opposite, and from any view; counted by the
true state and, with --state-model, by the corner-state classifier's reading (own edges, as the
planner reads a frame).

It also sorts the forward-hidden points by how far behind the corner the rest of the sheet crosses
the corner's exact pixel ray (clothsim.states.ray_layer_behind): rule 5 counts any layer more than
world.states.layer_gap (3 mm) behind, and two layers of cloth in contact lie about twice the collision
radius (cloth.radius, 3 mm) apart: 6 mm.

Why: a backward fold's action is a Rotate, which shows the corner from the other face, and a
forward-hidden one's is a Follow-Edge. When the classifier reads a hidden fold as backward, the
planner turns the cloth; this says how often that turn would show the corner.

The reference corner of each point is not stored in a dataset, so each configuration is rebuilt
from its seed (clothsim.generate.make_configuration with the manifest's config) and its views are
rendered again; the rebuilt states must equal the stored ones (else the dataset was made by other
code, an error). Visibility comes from the stored views (`corner_visible`). About 15 s per
configuration of 12 views per worker on this CPU. Scoring only: the mesh never steers.

    python scripts/hidden_turn.py data/heldout_train_s2 --state-model models/corner_state.onnx
"""
from __future__ import annotations

import argparse
import json
import os
import sys
from collections import Counter
from multiprocessing import get_context

import numpy as np

import unfolding  # noqa: F401  (import before clothsim)
from clothsim.dataset import Dataset, write_text_atomic
from clothsim.generate import manifest_generate_config
from clothsim.states import BACKWARD, FORWARD_HIDDEN, STATE_NAMES

HIDDEN = (BACKWARD, FORWARD_HIDDEN)
SIDES = ("left", "right")


def _one_thread():
    os.environ.setdefault("OMP_NUM_THREADS", "1")


def hidden_points(job) -> list[dict]:
    """Rebuild one configuration; its lateral points whose reference corner is hidden, with that corner."""
    cfg, index, seed, stored = job
    from clothsim.generate import rebuilt_views

    out = []
    for v, _, frame in rebuilt_views(cfg, seed):   # at the generator's own float64 angles (the stored are float32)
        gt = frame["gt"]
        for side in SIDES:
            s = int(gt[side]["state"])
            if s != stored[side][v]:
                raise RuntimeError(f"configuration {index} view {v} {side}: the rebuilt state {STATE_NAMES[s]} "
                                   f"differs from the stored {STATE_NAMES[stored[side][v]]}; the dataset was "
                                   f"made by other code")
            if s in HIDDEN:
                out.append({"configuration": index, "view": v, "side": side, "state": STATE_NAMES[s],
                            "corner": int(gt[side]["corner"]), "g": round(float(gt[side]["g"]), 4),
                            "behind_m": gt[side]["behind_m"], "ray_behind_m": gt[side]["ray_behind_m"]})
    return out


def turn_visibility(angles, corner_visible, view: int, corner: int, within: float) -> dict:
    """Whether `corner` is visible from the view opposite `view`, from any view within `within`
    degrees of the opposite angle, and from any view. The opposite view must be in the orbit."""
    angles = np.asarray(angles, float)
    off = np.abs((angles - angles[view] - 180.0 + 180.0) % 360.0 - 180.0)   # circular distance to the opposite
    opp = int(np.argmin(off))
    if off[opp] > 1e-3:   # stored angles are float32
        raise ValueError(f"no view opposite view {view} (angle {angles[view]:g}) in the orbit {angles.tolist()}")
    vis = np.asarray(corner_visible, bool)[:, corner]
    return {"opposite": bool(vis[opp]), "near_opposite": bool(vis[off <= within].any()), "any": bool(vis.any())}


def table(points: list[dict], within: float) -> str:
    """Counts by (true state, reading): points, and how many have the corner visible from the
    opposite view, near it, and from any view."""
    groups = Counter()
    for p in points:
        read = p.get("read")
        key = (p["state"], "" if read is None else ("read right" if read == p["state"] else f"read {read}"))
        for k in ("n", "opposite", "near_opposite", "any"):
            groups[key + (k,)] += 1 if k == "n" else int(p[k])
    keys = sorted({k[:2] for k in groups})
    lines = [f"{'true state':16s} {'reading':24s} {'points':>6s} {'opposite':>9s} {f'within {within:g} deg':>14s} {'any view':>9s}"]
    for k in keys:
        n = groups[k + ("n",)]
        cell = lambda c: f"{groups[k + (c,)]:d} ({100 * groups[k + (c,)] / n:.0f} %)"
        lines.append(f"{k[0]:16s} {k[1]:24s} {n:6d} {cell('opposite'):>9s} {cell('near_opposite'):>14s} {cell('any'):>9s}")
    return "\n".join(lines)


def layer_table(points: list[dict], tol: float) -> str:
    """Forward-hidden points by how far behind the corner the rest of the sheet crosses its exact
    pixel ray (none, within tol of it, farther), by reading."""
    bins = (("no layer on the ray", lambda d: d is None), (f"<= {1000 * tol:g} mm", lambda d: d is not None and d <= tol),
            (f"> {1000 * tol:g} mm", lambda d: d is not None and d > tol))
    fh = [p for p in points if p["state"] == STATE_NAMES[FORWARD_HIDDEN]]
    lines = [f"{'layer behind on the ray':24s} {'points':>6s}  readings"]
    for name, test in bins:
        sel = [p for p in fh if test(p["ray_behind_m"])]
        reads = Counter(p.get("read", "-") for p in sel)
        lines.append(f"{name:24s} {len(sel):6d}  " + ", ".join(f"{k} {n}" for k, n in reads.most_common()))
    gaps = [p["ray_behind_m"] for p in fh if p["ray_behind_m"] is not None]
    if gaps:
        lines.append("gap percentiles 0/25/50/75/100 (mm): "
                     + " ".join(f"{1000 * x:.1f}" for x in np.percentile(gaps, [0, 25, 50, 75, 100])))
    return "\n".join(lines)


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("dataset")
    ap.add_argument("--state-model", default=None, help="corner-state ONNX whose readings are counted too")
    ap.add_argument("--own", default="models/own.onnx", help="own edge model's ONNX (with --state-model)")
    ap.add_argument("--within", type=float, default=30.0, help="degrees about the opposite view (default 30)")
    ap.add_argument("--configs", default=None, help="a:b slice of configurations")
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--out", default=None, help="write the points as JSONL here")
    a = ap.parse_args(argv)
    if a.workers < 1:
        ap.error(f"--workers must be >= 1, got {a.workers}")
    if not 0 <= a.within <= 180:
        ap.error(f"--within must be in [0, 180] degrees, got {a.within}")
    ds = Dataset(a.dataset)
    cfg = manifest_generate_config(ds.manifest["config"])
    lo, hi = None, None
    if a.configs:
        parts = a.configs.split(":")
        if len(parts) != 2 or not all(x.strip().lstrip("-").isdigit() or not x.strip() for x in parts):
            ap.error(f"--configs must be a slice of configuration indices such as 0:6, :12 or 4:, got {a.configs!r}")
        lo, hi = (int(x) if x.strip() else None for x in parts)
    indices = list(range(len(ds)))[lo:hi]
    confs = {i: ds.configuration(i) for i in indices}
    jobs = [(cfg, i, int(c["meta"]["seed"]), {s: c[f"{s}_state"].tolist() for s in SIDES})
            for i, c in confs.items()]
    from tqdm import tqdm

    pool = get_context("spawn").Pool(a.workers, initializer=_one_thread) if a.workers > 1 and len(jobs) > 1 else None
    points = []
    try:
        for pts in tqdm(pool.imap(hidden_points, jobs) if pool else map(hidden_points, jobs), total=len(jobs),
                        desc="configurations", file=sys.stderr):
            points += pts
    finally:
        if pool:
            pool.close()
    for p in points:
        c = confs[p["configuration"]]
        p.update(turn_visibility(c["angle"], c["corner_visible"], p["view"], p["corner"], a.within))
    if a.state_model:
        from unfolding.statenet import CornerStateModel
        from unfolding.views import ViewReader

        sm, reader = CornerStateModel(a.state_model), ViewReader(own=a.own)
        for ci, v in sorted({(p["configuration"], p["view"]) for p in points}):
            pr = sm.probabilities(*reader.read(confs[ci], v))
            for p in points:
                if (p["configuration"], p["view"]) == (ci, v):
                    p["read"] = STATE_NAMES[int(pr[p["side"]].argmax())] if p["side"] in pr else "none"
    print(f"{a.dataset}: {len(indices)} configurations, {len(points)} lateral points with a hidden reference corner"
          + (f"; readings by {a.state_model} (own edges {a.own})" if a.state_model else ""))
    print("the reference corner visible from the opposite view, from a view near it, from any view:")
    print(table(points, a.within))
    tol = float(cfg["world"]["states"]["visibility_tol"])
    print(f"forward-hidden points by the nearest layer of the rest of the sheet behind the corner on its pixel ray "
          f"(ray_behind_m; bins at world.states.visibility_tol, {1000 * tol:g} mm):")
    print(layer_table(points, tol))
    if a.out:
        write_text_atomic(a.out, "".join(json.dumps(p) + "\n" for p in points))
    return points


if __name__ == "__main__":
    main()
