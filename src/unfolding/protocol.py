"""evaluate.py's closed-loop stage: seeded attempts per cloth and method, Tables 1-2, figures."""
from __future__ import annotations

import logging
import time
from pathlib import Path

from clothsim.dataset import write_text_atomic

from .controller import NEEDS
from .episodes import run_attempts
from .report import strip, summarise, write

log = logging.getLogger("evaluate")


def attempt_seeds(cfg) -> list[int]:
    """episodes.seeds when given (to rerun chosen attempts under another setting: the simulation
    is deterministic per seed), else first_seed .. first_seed + attempts - 1."""
    e = cfg["episodes"]
    seeds = e.get("seeds")
    if seeds is None:
        return [int(e["first_seed"]) + i for i in range(int(e["attempts"]))]
    if not isinstance(seeds, (list, tuple)) or not seeds \
            or any(isinstance(s, bool) or not isinstance(s, int) or s < 0 for s in seeds) or len(set(seeds)) != len(seeds):
        raise ValueError(f"episodes.seeds must be null or a non-empty list of distinct non-negative integers, "
                         f"got {seeds!r}")
    return list(seeds)


def check_disjoint(cfg, seeds: list[int]) -> None:
    """Attempt seeds must not be configuration seeds of any training or test dataset on disk."""
    from edgenet.evaluation import dataset_seeds

    dirs = [Path(cfg["validation"]["dataset_dir"])] + [
        Path(str(cfg["test_dir"]).replace("{cloth}", k)) for k in cfg["cloths"]]
    used, absent = set(), []
    for d in dirs:
        if d.is_dir():
            used |= dataset_seeds(d)
        else:
            absent.append(str(d))
    if absent:
        log.warning("datasets not on disk, their seeds not checked against the attempts': %s", ", ".join(absent))
    clash = sorted(set(seeds) & used)
    if clash:
        raise RuntimeError(f"attempt seeds {clash[:5]} are configuration seeds of a dataset; "
                           "choose another episodes.first_seed")


def run_episodes(cfg) -> dict:
    from omegaconf import DictConfig, OmegaConf

    c = OmegaConf.to_container(cfg, resolve=True) if isinstance(cfg, DictConfig) else dict(cfg)
    e = c["episodes"]
    out = Path(c["out"])
    out.mkdir(parents=True, exist_ok=True)
    methods = list(e["methods"])
    for m in methods:
        need = NEEDS.get(m, ())
        miss = [k for k in need if not c["models"].get(k) or not Path(c["models"][k]).is_file()]
        if miss:
            raise FileNotFoundError(f"method {m!r} needs the ONNX model(s) {miss} (models.<name>=path); "
                                    f"have {c['models']}")
    unknown = [k for k in e["cloths"] if k not in c["episode_cloths"]]
    if unknown:
        raise KeyError(f"episodes.cloths {unknown} not in {sorted(c['episode_cloths'])}")
    seeds = attempt_seeds(c)
    check_disjoint(c, seeds)
    k_strip = int(e["strip_attempts"])
    strip_method = "own" if "own" in methods else methods[0]
    tasks = [(cl, m, s, m == strip_method and i < k_strip)
             for i, s in enumerate(seeds) for cl in e["cloths"] for m in methods]
    t0 = time.time()
    cache = out / "attempts.jsonl" if e["resume"] else None
    results = run_attempts(c, tasks, int(e["workers"]), cache, desc="unfolding attempts")
    wall = time.time() - t0
    summary = summarise(results)
    text = write(summary, results, c, out)
    text += f"\n\n{len(tasks)} attempts ({len(results)} scored) in {wall / 60:.1f} min wall with {e['workers']} workers"
    print(text)
    write_text_atomic(out / "tables12.txt", text + "\n")
    strip([r for r in results if r.get("frames")], out / "episodes_strip.png")
    log.info("wrote %s", out)
    return summary
