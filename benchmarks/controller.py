"""The controller's decision time per frame (what a robot's loop waits for), split by stage,
measured side by side in one run on this machine.

    python benchmarks/controller.py [--dataset data/test_c_s1000] [--frames 32] [--threads 1] [models=release ...]

Each frame of the dataset goes through unfolding.controller.Controller.act with a fresh policy
(the first look of an attempt): the edge model (edgenet's OnnxPerception), the corner analysis
(corners.analyse), the corner-state net and the corner locator (each: its lateral windows, built
by statenet.lateral_input, then onnxruntime), the grasp target (corners.locate). Prints p50 / p90
per stage and each stage's share of the total. The state net and the locator each build the same
two windows (same size, same point); the windows' row says what sharing them would save.
"""
from __future__ import annotations

import argparse
import sys
import time
from collections import defaultdict
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "src"))

import unfolding  # noqa: E402,F401  (import-order guard: edgenet before mujoco)

STAGES = [  # (row name, module, attribute): the functions timed (their callers' time excludes none of it)
    ("edges (own model)", "edgenet.runtime", "OnnxPerception.probabilities"),
    ("corner analysis", "unfolding.corners", "analyse"),
    ("lateral windows", "unfolding.statenet", "lateral_input"),
    ("corner-state net", "unfolding.statenet", "CornerStateModel._infer"),
    ("corner locator net", "unfolding.statenet", "CornerLocatorModel._infer"),
    ("grasp target (locate)", "unfolding.corners", "locate"),
]


def _wrap(times: dict, name: str, fn, active: list, nested: set):
    """fn timed into times[name]; a stage entered while another runs is noted in nested as
    (outer, inner), since its time would then count twice in the shares."""
    def timed(*a, **k):
        if active:
            nested.add((active[-1], name))
        active.append(name)
        t = time.perf_counter()
        try:
            return fn(*a, **k)
        finally:
            times[name][-1] += time.perf_counter() - t
            active.pop()
    return timed


def install(times: dict, nested: set):
    """Time each STAGES function where its callers look it up (module globals and classes), noting
    in nested any stage that runs inside another. Returns a function that puts the originals back."""
    import importlib

    import unfolding.policy as policy_mod
    import unfolding.statenet as statenet_mod

    undo, active = [], []

    def patch(owner, attr, value):
        # a class attribute it only inherits (OnnxPerception.probabilities) is removed again, not copied
        undo.append((owner, attr, owner.__dict__.get(attr) if isinstance(owner, type) else getattr(owner, attr),
                     isinstance(owner, type) and attr not in owner.__dict__))
        setattr(owner, attr, value)

    for name, mod, attr in STAGES:
        m = importlib.import_module(mod)
        if "." in attr:
            cls, meth = attr.split(".")
            owner = getattr(m, cls)
            patch(owner, meth, _wrap(times, name, getattr(owner, meth), active, nested))
        else:
            f = _wrap(times, name, getattr(m, attr), active, nested)
            patch(m, attr, f)
            for user in (policy_mod, statenet_mod):
                if getattr(user, attr, None) is not None and user is not m:
                    patch(user, attr, f)

    def restore():
        for owner, attr, old, inherited in reversed(undo):
            if inherited:
                delattr(owner, attr)
            else:
                setattr(owner, attr, old)
    return restore


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--dataset", default=str(ROOT / "data/test_c_s1000"))
    ap.add_argument("--frames", type=int, default=32)
    ap.add_argument("--threads", type=int, default=1)
    ap.add_argument("overrides", nargs="*", help="evaluate-config overrides (default models=release)")
    a = ap.parse_args(argv)
    if a.frames < 1 or a.threads < 1:
        ap.error("--frames and --threads must be >= 1")
    from clothsim.configs import compose
    from clothsim.dataset import Dataset
    from unfolding.controller import Controller

    cfg = compose("evaluate", (a.overrides or ["models=release"]) + [f"threads={a.threads}"])
    ctl = Controller.from_config(cfg, "own")
    obs = []
    for _, _, f in Dataset(a.dataset).frames():
        obs.append({"depth": f["depth_mm"].astype(np.float32) / 1000.0, "intrinsics": f["intrinsics"],
                    "extrinsics": f["extrinsics"], "gripper_poses": f["gripper_poses"],
                    "grippers_closed": np.array([True, False])})
        if len(obs) >= a.frames:
            break
    times: dict = defaultdict(list)
    nested: set = set()
    restore = install(times, nested)
    total = []
    try:
        for o in [obs[0]] + obs:          # the first: a warm-up (onnxruntime's first run)
            for name, *_ in STAGES:
                times[name].append(0.0)
            ctl.reset()
            t = time.perf_counter()
            ctl.act(o)
            total.append(time.perf_counter() - t)
    finally:
        restore()
    total = total[1:]
    for name, *_ in STAGES:
        times[name] = times[name][1:]     # drop the warm-up's entry
    ms = lambda v, q: 1000 * float(np.percentile(v, q))
    print(f"{a.dataset}: {len(obs)} frames, first look of an attempt, {a.threads} thread(s); ms per frame")
    print(f"{'stage':24s} {'p50':>8s} {'p90':>8s} {'share':>7s}")
    for name, *_ in STAGES:
        v = np.asarray(times[name])
        print(f"{name:24s} {ms(v, 50):8.1f} {ms(v, 90):8.1f} {100 * v.sum() / np.sum(total):6.1f}%")
    print(f"{'whole decision':24s} {ms(total, 50):8.1f} {ms(total, 90):8.1f} {100.0:6.1f}%")
    print("stages run inside another (their time would count twice): "
          + (", ".join(f"{inner} in {outer}" for outer, inner in sorted(nested)) or "none"))
    return 0


if __name__ == "__main__":
    sys.exit(main())
