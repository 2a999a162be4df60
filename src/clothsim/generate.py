"""Dataset generation: `python -m clothsim.generate [cloth=train] [data=small] [workers=2] [seed=0]`.

Each settled configuration (initial position, then an optional shape change by the free hand)
is seen from `data.views` viewpoints. The dataset ORBITS THE CAMERA about the vertical axis
through the hang point, where the holding gripper presents the cloth (360/V degrees apart; seed 004's 40 bins of 9 degrees at V = 40)
instead of turning the cloth: the views of one configuration show exactly the same cloth shape,
and no settle is spent per view. The Env's Rotate action does turn the cloth.

One file per configuration, written atomically (temp file + rename), so a killed run restarted
with the same arguments resumes with no duplicate and no lost sample. A blown-up simulation
(NaN, over-stretch, dropped cloth) is logged and retried with a new seed; it is never saved.
"""
from __future__ import annotations

import json
import logging
import multiprocessing as mp
import os
import sys
import time
from pathlib import Path

import numpy as np

from .dataset import FORMAT_VERSION, config_path, write_npz_atomic
from .params import RANDOMISED_FIELDS, ConfigError, cloth_params
from .scene import SimulationError

log = logging.getLogger("clothsim.generate")


def config_seed(seed: int, index: int, attempt: int) -> int:
    """A reproducible seed for configuration `index`, retry `attempt`."""
    return int(np.random.SeedSequence([int(seed), int(index), int(attempt)]).generate_state(1)[0])


def randomised_cloth(cfg, rng: np.random.Generator):
    """The cloth of this configuration: the training towel's physics within +- randomise_physics."""
    base = cloth_params(cfg["cloth"])
    frac = float(cfg["data"].get("randomise_physics", 0.0))
    if base.name != "train" or frac <= 0:
        return base, {}
    if frac > 0.10 + 1e-12:
        raise ConfigError(f"data.randomise_physics={frac} exceeds the allowed +-10 % of the training towel")
    factors = {k: float(rng.uniform(1 - frac, 1 + frac)) for k in RANDOMISED_FIELDS}
    return base.scaled(factors), factors


def make_configuration(cfg, seed: int, shape_change: bool = True):
    """Build a World in a settled configuration. Returns (world, record). Caller closes world."""
    from .world import World

    rng = np.random.default_rng(seed)
    cloth, factors = randomised_cloth(cfg, rng)
    world = World(cloth, cfg["world"], cfg["camera"])
    try:
        info = world.initial_position(rng)
        mode = world.shape_change(rng) if shape_change else "none"
    except BaseException:
        world.close()
        raise
    rec = dict(info, seed=int(seed), cloth=cloth.to_dict(), physics_factors=factors, shape_change=mode)
    return world, rec, rng


def view_angle(k: int, views: int) -> float:
    """Azimuth (deg) of view k of a configuration's orbit: `views` views evenly round it."""
    return 360.0 * k / views


def rebuilt_views(cfg, seed: int):
    """Rebuild a configuration from its seed and yield (view index, world, frame) for each of its
    data.views views, rendered as generation rendered them (the same float64 angles, the same
    noise draws), for diagnostics that need the mesh a dataset does not store. frame["pose"] is
    the float64 camera pose (the stored extrinsics are float32). Iterate it in a for loop: the
    world is closed when the loop ends or leaves by an exception."""
    world, _, rng = make_configuration(cfg, seed)
    V = int(cfg["data"]["views"])
    try:
        for v in range(V):
            pose = world.view_pose(view_angle(v, V))
            frame = world.render(pose, rng)
            frame["pose"] = pose
            yield v, world, frame
    finally:
        world.close()


def _render_configuration(cfg, index: int, seed: int) -> dict:
    world, rec, rng = make_configuration(cfg, seed)
    try:
        V = int(cfg["data"]["views"])
        frames = []
        for k in range(V):
            angle = view_angle(k, V)
            f = world.render(world.view_pose(angle), rng)
            f["angle"] = angle
            frames.append(f)
    finally:
        world.close()
    stack = lambda key, dt=None: np.stack([np.asarray(f[key], dt) for f in frames])
    arrays = {
        "depth_mm": np.rint(stack("depth") * 1000).astype(np.uint16),
        "labels": stack("labels", np.uint8),
        "labels_exact": stack("labels_exact", np.uint8),
        "paint": stack("paint", bool),
        "intrinsics": stack("intrinsics", np.float32),
        "extrinsics": stack("extrinsics", np.float32),
        "gripper_poses": stack("gripper_poses", np.float32),
        "z_ee": stack("z_ee", np.float32),
        "angle": stack("angle", np.float32),
        "left_state": np.array([f["gt"]["left"]["state"] for f in frames], np.int8),
        "right_state": np.array([f["gt"]["right"]["state"] for f in frames], np.int8),
        "left_pixel": np.array([f["gt"]["left"]["pixel"] for f in frames], np.float32),
        "right_pixel": np.array([f["gt"]["right"]["pixel"] for f in frames], np.float32),
        "corner_pixels": np.array([f["gt"]["corner_pixels"] for f in frames], np.float32),
        "corner_visible": np.array([f["gt"]["corner_visible"] for f in frames], bool),
        "held_corner": np.array(frames[0]["gt"]["held_corner"], np.int8),
        "held0": np.asarray(frames[0]["held"][0], np.int32),
        "held1": np.asarray(frames[0]["held"][1], np.int32),
    }
    if cfg["data"].get("store_rgb", True):
        arrays["rgb"] = stack("rgb", np.uint8)
    rec = dict(rec, index=index, views=V)
    arrays["meta"] = np.frombuffer(json.dumps(rec, sort_keys=True).encode(), np.uint8)
    return arrays


def work(args) -> dict:
    """Worker: produce configuration `index`, retrying blown-up simulations with new seeds."""
    cfg, out, index = args
    errors = []
    for attempt in range(int(cfg["max_retries"]) + 1):
        seed = config_seed(cfg["seed"], index, attempt)
        t = time.perf_counter()
        try:
            arrays = _render_configuration(cfg, index, seed)
        except SimulationError as e:
            errors.append(f"seed {seed}: {e}")
            continue
        write_npz_atomic(config_path(out, index), arrays)
        return {"index": index, "ok": True, "seed": seed, "attempt": attempt,
                "seconds": time.perf_counter() - t, "errors": errors}
    return {"index": index, "ok": False, "errors": errors}


def _init_worker():
    os.environ.setdefault("OMP_NUM_THREADS", "1")
    try:
        import cv2
        cv2.setNumThreads(1)
    except ImportError:  # pragma: no cover
        pass


def validate(cfg) -> None:
    cloth_params(cfg["cloth"])
    d = cfg["data"]
    for k in ("configurations", "views"):
        if int(d[k]) < 1:
            raise ConfigError(f"data.{k} must be >= 1, got {d[k]}")
    if int(cfg["workers"]) < 1:
        raise ConfigError(f"workers must be >= 1, got {cfg['workers']}")


IDENTITY_KEYS = ("world", "cloth", "camera", "data", "seed")
EPISODE_ONLY = (("world", "robot", "slide"), ("world", "robot", "slide_step"))   # no frame depends on them
# Keys that were literals in the code before they became config, with the value the code used: a
# manifest written before they existed was made with that value, so it still matches.
ADDED_LATER = {("world", "initial_position", "drop_jitter"): 0.05,
               ("world", "robot", "chase"): {"time": 10.0, "tol": 0.001}}


def _parent(d, path) -> dict | None:
    """The dict that holds the last key of path (a tuple of keys), or None where there is none."""
    for k in path[:-1]:
        d = d.get(k) if isinstance(d, dict) else None
    return d if isinstance(d, dict) else None


def with_added_later(config: dict) -> dict:
    """config (a manifest's, changed in place and returned) with each ADDED_LATER key it lacks set to
    the value the code used before the key existed."""
    import copy

    for path, value in ADDED_LATER.items():
        d = _parent(config, path)
        if d is not None and path[-1] not in d:
            d[path[-1]] = copy.deepcopy(value)
    return config


def manifest_generate_config(manifest_config: dict) -> dict:
    """The generate config a dataset was made with, to rebuild its configurations from their seeds:
    today's defaults under the manifest's groups (a manifest leaves out the keys only episodes use),
    and for keys that became config after the dataset was made, the value the code had then."""
    from omegaconf import OmegaConf

    from .configs import compose

    return OmegaConf.to_container(OmegaConf.merge(compose("generate", []),
                                                  OmegaConf.create(with_added_later(manifest_config))), resolve=True)


def identity(cfg) -> dict:
    """What makes a dataset: the config groups a manifest records and a rerun must match, less
    the keys only episodes use (EPISODE_ONLY: Follow-Edge's slide, which generation never makes)."""
    out = json.loads(json.dumps({k: cfg[k] for k in IDENTITY_KEYS}))
    for path in EPISODE_ONLY:
        d = _parent(out, path)
        if d is not None:
            d.pop(path[-1], None)
    return out


def config_differences(old, new, prefix: str = "") -> list[str]:
    """Dotted keys whose values differ between two plain configs (JSON types: 1 == 1.0)."""
    if isinstance(old, dict) and isinstance(new, dict):
        out = []
        for k in sorted(set(old) | set(new), key=str):
            key = f"{prefix}{k}"
            if k not in old or k not in new:
                out.append(key)
            else:
                out += config_differences(old[k], new[k], key + ".")
        return out
    if isinstance(old, (list, tuple)) and isinstance(new, (list, tuple)):
        if len(old) != len(new):
            return [prefix.rstrip(".") or "<root>"]
        return [d for i, (a, b) in enumerate(zip(old, new)) for d in config_differences(a, b, f"{prefix}{i}.")]
    return [] if old == new else [prefix.rstrip(".") or "<root>"]


def _refuse_foreign(out: Path, manifest: dict, ident: dict, strict: bool = True) -> None:
    old = manifest.get("config")
    diff = config_differences(with_added_later(identity(old)) if isinstance(old, dict) and set(IDENTITY_KEYS) <= set(old)
                              else old, ident)
    if diff:
        shown = ", ".join(diff[:6]) + (f" and {len(diff) - 6} more" if len(diff) > 6 else "")
        msg = f"{out} holds a dataset made with another config (differs in: {shown})"
        if strict:
            raise ConfigError(msg + "; choose another output directory or delete it")
        log.warning("%s; using it as it is (its manifest records the config it was made with)", msg)


def complete_dataset(out: str | os.PathLike, cfg, strict: bool = True) -> bool:
    """True when out holds a complete dataset; False when it is missing or incomplete (generate()
    completes it). A complete dataset made with another world, cloth, camera, data or seed is an
    error (strict: the fixed test sets, whose frames must be the ones the config names) or a
    warning that names the differing keys (training on a dataset_dir the user chose)."""
    m = Path(out) / "manifest.json"
    if not m.exists():
        return False
    manifest = json.loads(m.read_text())
    if not manifest.get("complete"):
        return False
    _refuse_foreign(Path(out), manifest, identity(_plain(cfg)), strict)
    return True


def generate(cfg, out: str | os.PathLike, progress: bool = True) -> dict:
    """Write (or complete) the dataset described by cfg into out. Returns the manifest."""
    from tqdm import tqdm

    from .dataset import clean_temp, existing_indices, write_json_atomic

    cfg = _plain(cfg)
    validate(cfg)
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    clean_temp(out)
    manifest_path = out / "manifest.json"
    ident = identity(cfg)
    if manifest_path.exists():
        _refuse_foreign(out, json.loads(manifest_path.read_text()), ident)
    write_json_atomic(manifest_path, {"format": FORMAT_VERSION, "config": ident, "complete": False})
    n = int(cfg["data"]["configurations"])
    todo = [i for i in range(n) if i not in existing_indices(out)]
    results, failed = [], []
    jobs = [(cfg, str(out), i) for i in todo]
    bar = tqdm(total=n, initial=n - len(todo), desc=f"{cfg['cloth']['name']} configurations",
               disable=not progress, unit="cfg")
    workers = min(int(cfg["workers"]), max(1, len(todo)))
    if workers == 1:
        _init_worker()
        it = map(work, jobs)
        pool = None
    else:
        pool = mp.get_context("spawn").Pool(workers, initializer=_init_worker, maxtasksperchild=20)
        it = pool.imap_unordered(work, jobs)
    try:
        for r in it:
            for e in r["errors"]:
                log.warning("configuration %d: blown up, retried: %s", r["index"], e)
            (results if r["ok"] else failed).append(r)
            bar.update(1)
    finally:
        bar.close()
        if pool is not None:
            pool.close()
            pool.join()
    if failed:
        raise SimulationError(f"{len(failed)} configurations failed after {cfg['max_retries']} retries: "
                              f"{[f['index'] for f in failed]}")
    have = sorted(existing_indices(out))
    manifest = {"format": FORMAT_VERSION, "config": ident, "complete": len(have) == n,
                "configurations": n, "views": int(cfg["data"]["views"]), "frames": n * int(cfg["data"]["views"]),
                "randomised_physics": cfg["cloth"]["name"] == "train" and cfg["data"]["randomise_physics"] > 0,
                "randomise_physics_fraction": cfg["data"]["randomise_physics"] if cfg["cloth"]["name"] == "train" else 0.0,
                "view_mode": "camera orbit about the vertical axis through the hang point (where the holding gripper presents the cloth)",
                "labels_for_training": "labels (painted hem, seed 003)",
                "labels_for_scoring": "labels_exact (mesh border projected, depth-tested)"}
    write_json_atomic(manifest_path, manifest)
    return manifest


def _plain(cfg) -> dict:
    try:
        from omegaconf import DictConfig, OmegaConf
        if isinstance(cfg, DictConfig):
            c = OmegaConf.to_container(cfg, resolve=True)
            c.pop("hydra", None)
            return c
    except ImportError:  # pragma: no cover
        pass
    return cfg


def main() -> None:
    import hydra
    from omegaconf import DictConfig

    from .configs import CONFIG_DIR

    @hydra.main(config_path=str(CONFIG_DIR), config_name="generate", version_base="1.3")
    def _run(cfg: DictConfig) -> None:
        try:
            validate(_plain(cfg))
        except ConfigError as e:
            print(f"error: {e}", file=sys.stderr)
            raise SystemExit(2)
        m = generate(cfg, cfg.out)
        from .contact_sheet import contact_sheet
        png = contact_sheet(cfg.out, samples=int(cfg.contact_sheet.samples), seed=int(cfg.seed))
        print(f"dataset: {cfg.out} ({m['frames']} frames), contact sheet: {png}")

    _run()


if __name__ == "__main__":
    main()


def ensure_dataset(cfg) -> Path:
    """The dataset a training config names (cfg.dataset_dir), generated first from its world,
    cloth, camera and data groups when it is missing or incomplete (train.py's recipes)."""
    from omegaconf import OmegaConf

    out = Path(cfg.dataset_dir)
    gen = OmegaConf.to_container(cfg, resolve=True)
    gcfg = {k: gen[k] for k in ("world", "cloth", "camera", "data")}
    gcfg.update(seed=int(cfg.data_seed), workers=int(cfg.generate.workers),
                max_retries=int(cfg.generate.max_retries))
    if complete_dataset(out, gcfg, strict=False):
        return out
    log.info("dataset %s is missing or incomplete: generating it (%s configurations x %s views)",
             out, cfg.data.configurations, cfg.data.views)
    generate(gcfg, out)
    return out
