"""How far from the true corner does the planner aim? On dataset frames, for each lateral point
whose true state is real corner or folded forward with the corner visible, the planner's target
(corners.locate, given the true state, so the aim is judged apart from the classification, and
the exact mesh edge labels, so apart from perception) against the nearest free corner's pixel.
Distances in pixels and in metres at the corner's depth; "within tol" uses
world.success.corner_tol, the radius in which a held point counts as the corner.
With --locator, the learned corner locator names the target for the patterns in
policy.locator.states (as in the loop); --val-only keeps the training towel's validation
configurations of train.py's split (the locator never trained on them).

    python scripts/grasp_aim.py data/test_b_s1000 data/paper_train_s0 --every 4
    python scripts/grasp_aim.py data/paper_train_s0 --val-only --locator outputs/runs/corner_locator/model.onnx
"""
from __future__ import annotations

import argparse
import sys

import numpy as np

import unfolding  # noqa: F401  (import before clothsim)
from clothsim.dataset import Dataset
from clothsim.states import FORWARD_VISIBLE, REAL_CORNER, STATE_NAMES


def aims(root: str, cfg: dict, every: int = 1, configs=None, locator=None) -> dict:
    """{state name: [(distance px, distance m) or None when the planner finds no target]}"""
    from unfolding.policy import FoldingPolicy
    from unfolding.views import ViewReader

    views = ViewReader(cfg=cfg)
    policy = FoldingPolicy(cfg["policy"], views.gamma, None, locator)
    use = {STATE_NAMES.index(n) for n in (cfg["policy"].get("locator") or {}).get("states") or ()}
    ds = Dataset(root)
    out = {STATE_NAMES[s]: [] for s in (REAL_CORNER, FORWARD_VISIBLE)}
    idx = range(len(ds)) if configs is None else configs
    for i in idx:
        c = ds.configuration(i)
        held = int(c["held_corner"])
        for v in range(0, c["depth"].shape[0], every):
            K = c["intrinsics"][v].astype(float)
            view = views.read(c, v, "exact")
            z, an = view.z_ee, view.analysis
            found = locator.locations(*view) if locator is not None else {}
            free = [k for k in range(4) if k != held and c["corner_visible"][v][k]]
            for s in ("left", "right"):
                st = int(c[f"{s}_state"][v])
                if st not in (REAL_CORNER, FORWARD_VISIBLE) or not free:
                    continue
                corner, _, _ = policy.target(an, an[s], st, found.get(s) if st in use else None)
                if corner is None:
                    out[STATE_NAMES[st]].append(None)
                    continue
                d = min(float(np.hypot(*(np.asarray(corner, float) - c["corner_pixels"][v][k]))) for k in free)
                out[STATE_NAMES[st]].append((d, d * z / K[0, 0]))
    return out


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("datasets", nargs="+")
    ap.add_argument("--every", type=int, default=1, help="use every n-th view")
    ap.add_argument("--locator", help="corner locator ONNX (train.py model=corner_locator) for policy.locator.states")
    ap.add_argument("--states", nargs="*", help="patterns whose corner the locator names (default: "
                    "policy.locator.states)")
    ap.add_argument("--val-only", action="store_true",
                    help="only the validation configurations of train.py's split (seed, val_fraction of "
                         "configs/datamodule/corner_states.yaml)")
    a = ap.parse_args(argv)
    from omegaconf import OmegaConf

    from clothsim.configs import compose

    cfg = OmegaConf.to_container(compose("evaluate", []), resolve=True)
    if a.states is not None:
        cfg["policy"]["locator"]["states"] = list(a.states)
    tol = float(cfg["world"]["success"]["corner_tol"])
    locator = None
    if a.locator:
        from unfolding.statenet import CornerLocatorModel

        locator = CornerLocatorModel(a.locator)
    if a.val_only:
        from unfolding.statetrain import val_configurations

        split = OmegaConf.to_container(compose("train", ["model=corner_locator"]).datamodule, resolve=True)
    print(f"{'dataset':>22} {'true state':>16} {'n':>4} {'no target':>9} {'median px':>9} {'median m':>8} "
          f"{'within tol':>10}")
    for root in a.datasets:
        configs = None
        if a.val_only:
            configs = sorted(int(i) for i in val_configurations(np.arange(len(Dataset(root))), int(split["seed"]),
                                                                 float(split["val_fraction"])))
        for st, v in aims(root, cfg, a.every, configs, locator).items():
            got = [x for x in v if x is not None]
            if not v:
                continue
            med = np.median([x[0] for x in got]) if got else float("nan")
            medm = np.median([x[1] for x in got]) if got else float("nan")
            ok = sum(x[1] <= tol for x in got)
            print(f"{root[-22:]:>22} {st:>16} {len(v):4d} {len(v) - len(got):9d} {med:9.1f} {medm:8.3f} "
                  f"{100 * ok / len(v):9.1f}%")
    return 0


if __name__ == "__main__":
    sys.exit(main())
