"""The training recipe behind train.py: make the dataset if it is missing (clothsim's public
API), instantiate datamodule / model / callbacks / loggers / trainer from the config, fit (or
resume), export the best checkpoint to ONNX, and return the validation metric for sweepers."""
from __future__ import annotations

import logging
from pathlib import Path

import hydra
import lightning.pytorch as pl
from omegaconf import DictConfig, OmegaConf

from clothsim.dataset import write_text_atomic
from clothsim.generate import ensure_dataset

log = logging.getLogger(__name__)


def _instantiate_all(node) -> list:
    return [hydra.utils.instantiate(v) for v in (node or {}).values() if v and "_target_" in v]


def make_trainer(cfg: DictConfig):
    """The Trainer of cfg.trainer with cfg.callbacks and cfg.logger; returns (trainer, callbacks)."""
    callbacks = _instantiate_all(cfg.get("callbacks"))
    loggers = _instantiate_all(cfg.get("logger"))
    trainer = hydra.utils.instantiate(cfg.trainer, callbacks=callbacks, logger=loggers or False)
    return trainer, callbacks


def set_aside_checkpoints(ckpt_dir: Path) -> Path | None:
    """An earlier run's checkpoints in a reused run folder (the Makefile's fixed
    hydra.run.dir) move to ckpt_dir/previous-<n>/: ModelCheckpoint deletes only the files it
    wrote itself, so an old best-*.ckpt would stay beside the new run's and a `best-*.ckpt`
    glob could pick it. Nothing is deleted. Returns the folder they moved to, or None."""
    old = sorted(Path(ckpt_dir).glob("*.ckpt"))
    if not old:
        return None
    n = 1
    while (Path(ckpt_dir) / f"previous-{n}").exists():
        n += 1
    dest = Path(ckpt_dir) / f"previous-{n}"
    dest.mkdir()
    for f in old:
        f.rename(dest / f.name)
    log.warning("%s held %d checkpoints of an earlier run: moved to %s", ckpt_dir, len(old), dest)
    return dest


def setup(cfg: DictConfig):
    """Threads and seed set, the dataset made if it is missing; returns (datamodule, model)."""
    if cfg.get("threads"):
        import torch

        torch.set_num_threads(int(cfg.threads))
    pl.seed_everything(int(cfg.seed), workers=True)
    ensure_dataset(cfg)
    return hydra.utils.instantiate(cfg.datamodule), hydra.utils.instantiate(cfg.model)


def fit(cfg: DictConfig, model, dm):
    """Fit (or resume with cfg.ckpt_path) into cfg.paths.output_dir, an earlier run's checkpoints
    there set aside first; returns (metric, best checkpoint or None, output folder), the metric
    the best checkpoint's score where there is one (what a sweeper optimises)."""
    trainer, callbacks = make_trainer(cfg)
    if not cfg.get("ckpt_path"):  # a resume goes on from its own checkpoints
        for cb in callbacks:
            if isinstance(cb, pl.callbacks.ModelCheckpoint) and cb.dirpath:
                set_aside_checkpoints(Path(cb.dirpath))
    out = Path(cfg.paths.output_dir)
    out.mkdir(parents=True, exist_ok=True)
    write_text_atomic(out / "config.yaml", OmegaConf.to_yaml(cfg, resolve=True))
    trainer.fit(model, datamodule=dm, ckpt_path=cfg.get("ckpt_path"), weights_only=True)
    metric = trainer.callback_metrics.get(cfg.optimized_metric)
    best = None
    for cb in callbacks:
        if isinstance(cb, pl.callbacks.ModelCheckpoint) and cb.best_model_path:
            best = cb.best_model_path
            score = cb.best_model_score
            log.info("best checkpoint %s (%s = %s)", best, cb.monitor,
                     "none" if score is None else f"{float(score):.4f}")
            if cb.best_model_score is not None:
                metric = cb.best_model_score
    return (None if metric is None else float(metric)), best, out


def run(cfg: DictConfig) -> float | None:
    dm, model = setup(cfg)
    if cfg.get("init_from"):
        # fine-tuning: start from a checkpoint's weights (and measured buffers) with a fresh
        # optimiser, schedule and budget; ckpt_path instead resumes the very same run
        from .lit import load_checkpoint

        src = load_checkpoint(cfg.init_from)
        if src.kind != model.kind:
            raise ValueError(f"init_from={cfg.init_from} holds a {src.kind} model, not {model.kind}")
        # the weights that were validated (the average, where the source kept one) start
        # both this run's weights and its average
        sd = {k: v for k, v in src.state_dict().items() if not k.startswith("ema_net.")}
        missing, unexpected = model.load_state_dict(sd, strict=False)
        missing = [k for k in missing if not k.startswith("ema_net.")]
        if missing or unexpected:
            raise ValueError(f"init_from={cfg.init_from} does not match model.net: missing "
                             f"{missing[:5]}, unexpected {unexpected[:5]}")
        if model.ema_net is not None:
            model.ema_net.load_state_dict(model.net.state_dict())
        log.info("initialised %s from %s", model.kind, cfg.init_from)
    metric, best, out = fit(cfg, model, dm)
    if cfg.export_onnx and best and not cfg.trainer.get("fast_dev_run"):
        from .export import export_checkpoint

        onnx_path = export_checkpoint(best, out / "model.onnx")
        log.info("exported %s", onnx_path)
    return metric
