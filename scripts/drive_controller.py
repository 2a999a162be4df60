"""One unfolding attempt driven through the controller API, the loop a real robot's driver runs:
frame -> Controller.act -> action -> robot. Here the robot is the simulated one (TowelEnv) and
the models are the committed release by default, so a fresh clone runs it without training.

Each step prints what the policy decided and why. The ground truth (the mesh) is printed for
scoring only, after each action and at the end; the controller never sees it. --out writes the
frames as a strip (PNG) with the lateral states and the chosen action drawn.

    python scripts/drive_controller.py --cloth a --seed 100000
    python scripts/drive_controller.py --cloth c --seed 100003 --out outputs/drive_c.png models=runs
    python scripts/drive_controller.py --cloth b --seed 100000 policy.grasp.depth_percentile_visible=25

Trailing arguments are evaluate.yaml overrides (default: models=release). evaluate.py runs the
same loop (unfolding.episodes.run_attempt) over many seeds in parallel workers, and scores them.
"""
from __future__ import annotations

import argparse
import sys
from pathlib import Path

import unfolding  # noqa: F401  (import-order guard: edgenet before mujoco)
from unfolding.report import strip


def build(cloth: str, overrides: list[str]):
    """(cfg, env, controller): the evaluate config, an Env of `cloth` and the ONNX controller.
    Raises ValueError naming the choices for an unknown cloth."""
    from omegaconf import OmegaConf

    from clothsim.configs import compose
    from clothsim.env import TowelEnv
    from unfolding import Controller

    if not any(o.split("=")[0].lstrip("+~") == "models" for o in overrides):
        overrides = ["models=release"] + list(overrides)
    cfg = OmegaConf.to_container(compose("evaluate", list(overrides)), resolve=True)
    if cloth not in cfg["episode_cloths"]:
        raise ValueError(f"--cloth must be one of {sorted(cfg['episode_cloths'])}, got {cloth!r}")
    env = TowelEnv({"world": cfg["world"], "camera": cfg["camera"], "cloth": cfg["episode_cloths"][cloth]})
    return cfg, env, Controller.from_config(cfg)


def drive(env, ctl, seed: int, *, max_steps: int | None = None, frames: list | None = None, echo=print) -> dict:
    """Run one attempt from env.reset(seed) until the policy says done, the Env ends it or
    max_steps actions were sent. Returns the actions sent, how it ended and the last ground-truth outcome."""
    from unfolding.episodes import draw

    obs, info = env.reset(seed=seed)
    ctl.reset()
    names, sent, outcome, ended = [], [], None, "policy: done"
    while True:
        decision = ctl.act(obs)                      # depth, calibration and gripper poses only
        names.append(decision.name)
        echo(f"step {len(names):2d}  {decision.phase:>8} {decision.name:<12} {decision.note}")
        if frames is not None:
            frames.append(draw(obs, decision, ctl.edges(obs), gamma=ctl.policy.gamma,
                               threshold=float(ctl.policy.cfg["corners"]["threshold"])))
        if decision.action is None:
            break
        obs, _, terminated, truncated, info = env.step(decision.action)   # or send it to a real robot
        sent.append(decision.name)
        gt = info.get("ground_truth")
        if gt is not None:                            # scoring only
            o = gt["outcome"]
            outcome = {"unfolded": bool(o["unfolded"]), "coverage": round(float(o["coverage"]), 3),
                       "held_corners": [int(c) for c in o["held_corners"]]}
        echo(f"         -> {'ok' if info['ok'] else 'failed'}" + (f": {info['message']}" if info["message"] else "")
             + (f"   [ground truth: {outcome}]" if outcome else ""))
        if terminated or truncated:
            ended = "the Env ended the attempt (" + ("step limit" if truncated else info["message"] or "dropped") + ")"
            break
        if max_steps is not None and len(sent) >= max_steps:
            ended = f"--max-steps {max_steps} reached"
            break
    return {"seed": seed, "actions": sent, "ended": ended, "outcome": outcome}


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--cloth", default="a", help="train, a, b, c or d (evaluate.yaml's episode_cloths)")
    ap.add_argument("--seed", type=int, default=100000, help="the attempt's seed (TowelEnv.reset)")
    ap.add_argument("--max-steps", type=int, default=None, help="stop after sending this many actions (default: the Env's limit)")
    ap.add_argument("--out", type=Path, default=None, help="write the frames as a PNG strip here")
    ap.add_argument("overrides", nargs="*", help="evaluate.yaml overrides (default models=release)")
    a = ap.parse_args(argv)
    if a.max_steps is not None and a.max_steps < 1:
        ap.error(f"--max-steps must be >= 1, got {a.max_steps}")
    from hydra.errors import HydraException

    try:
        cfg, env, ctl = build(a.cloth, a.overrides)
    except (ValueError, FileNotFoundError, HydraException) as e:
        print(e, file=sys.stderr)
        return 2
    frames = [] if a.out else None
    try:
        r = drive(env, ctl, a.seed, max_steps=a.max_steps, frames=frames)
    finally:
        env.close()
    o = r["outcome"]
    print(f"\n{a.cloth} seed {a.seed}: {len(r['actions'])} action{'' if len(r['actions']) == 1 else 's'} sent, "
          f"{r['ended']}; ground truth: "
          + ("no action was sent" if o is None else
             f"{'unfolded' if o['unfolded'] else 'not unfolded'} (coverage {o['coverage']}, held corners {o['held_corners']})"))
    if frames:
        attempt = {"frames": frames, "cloth": a.cloth, "seed": a.seed, "method": ctl.method,
                   "unfolded": bool(o and o["unfolded"])}
        strip([attempt], a.out, max_frames=len(frames))   # evaluate.py's strip, one row
        print(f"frames: {a.out}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
