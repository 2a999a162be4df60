"""Reading evaluate.py's attempts.jsonl files for the diagnostic scripts (verify_thresholds.py,
grasp_outcomes.py): each attempt once, however many files or resumed runs hold it, by the
tables' rule; and the seed lists the scripts that run attempts themselves take
(tension_pull.py, grasp_miss.py)."""
from __future__ import annotations

import sys
from pathlib import Path

import unfolding  # noqa: F401  (import-order guard: edgenet before mujoco)
from unfolding.report import load_attempts


def seeds(text: str) -> list[int]:
    """'300000-300007' or '1,5,7' (or both, comma-separated) -> the seeds."""
    out = []
    for part in text.split(","):
        a, _, b = part.partition("-")
        out += list(range(int(a), int(b or a) + 1))
    return out


def seed_option(text: str | None) -> set | None:
    """A script's --seeds option: None (all seeds) or the set of seeds; ValueError names the option."""
    if text is None:
        return None
    try:
        return set(seeds(text))
    except ValueError:
        raise ValueError(f"--seeds {text!r}: expected ranges and seeds like 100020-100059 or 1,5,7") from None


def missing(paths) -> str | None:
    """An error line for the first path that is not a file, or None."""
    for p in paths:
        if not Path(p).is_file():
            return f"error: {p}: no such attempts file"
    return None


def records(paths, cloths=None, fingerprint=None) -> list:
    """The attempts in paths counted as the tables count them (unfolding.report.load_attempts:
    each cloth, method and seed once, the last line winning; a cut last line dropped); only those
    of `cloths`, and of one run's `fingerprint` (an out dir keeps the records of earlier code
    versions too), when given. What was dropped or mixed is said on stderr."""
    res, notes = load_attempts(paths, [fingerprint] if fingerprint else None)
    for n in notes:
        print(f"note: {n}", file=sys.stderr)
    return [r for r in res if not cloths or r.get("cloth") in cloths]


def with_free_hand(steps):
    """(free arm, step) for an attempt's steps: arm 1 starts free, and the hands swap roles at a
    regrasp's release (the presenting hand lets go; the regrasping hand presents)."""
    free = 1
    for s in steps:
        if s["phase"] == "regrasp" and s["action"] == "release":
            free = 1 - free
        yield free, s


def grasp_result(step, free: int) -> str:
    """What the free hand holds after a grasp step: corner, off corner (cloth off every corner) or
    no cloth (the grasp found none)."""
    if step["after"]["held_corners"][free] >= 0:
        return "corner"
    return "no cloth" if step.get("ok") is False else "off corner"


def run_from_args(doc: str, argv=None) -> list | None:
    """The attempts of a scoring script's command line (rule_margins.py, step_readings.py):
    attempts.jsonl files of one run and --cloths; None (the error said on stderr) for a missing file."""
    import argparse

    ap = argparse.ArgumentParser(description=doc.split("\n\n")[0])
    ap.add_argument("files", nargs="+", help="attempts.jsonl files of one run (evaluate.py out=...)")
    ap.add_argument("--cloths", nargs="*", default=None, help="only these cloths (default: all in the files)")
    args = ap.parse_args(argv)
    err = missing(args.files)
    if err:
        print(err, file=sys.stderr)
        return None
    return records(args.files, args.cloths)


def episode_setup(cloth: str, method: str, overrides) -> tuple | None:
    """(cfg, env, controller) for scripts that run attempts themselves (grasp_miss.py,
    follow_edge_probe.py): the evaluate config with overrides, one thread, an Env of `cloth` with
    oracle labels, and the controller of `method`; None (the error said on stderr) for an
    unknown cloth."""
    from omegaconf import OmegaConf

    from clothsim.configs import compose
    from clothsim.env import TowelEnv
    from unfolding.controller import Controller, OracleController

    cfg = OmegaConf.to_container(compose("evaluate", overrides), resolve=True)
    cfg["threads"] = 1
    if cloth not in cfg["episode_cloths"]:
        print(f"--cloth must be one of {sorted(cfg['episode_cloths'])}, got {cloth!r}", file=sys.stderr)
        return None
    env = TowelEnv({"world": cfg["world"], "camera": cfg["camera"], "cloth": cfg["episode_cloths"][cloth]},
                   oracle_labels=True)
    return cfg, env, (OracleController if method == "oracle" else Controller).from_config(cfg, method)
