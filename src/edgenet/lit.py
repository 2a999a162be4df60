"""LightningModules for the three models. Hyperparameters are plain dicts and numbers, so
Lightning checkpoints load with torch.load(weights_only=True); values measured from the data
(epsilon, class weights) are buffers and travel in the state dict."""
from __future__ import annotations

import copy
from pathlib import Path

import lightning.pytorch as pl
import numpy as np
import torch
from torchmetrics.classification import BinaryAccuracy

from . import losses
from .frames import PHYSICAL
from .models import BUILDERS
from .perception import global_physical, prob_global_box, prob_local, prob_own_box
from .preprocess import Preprocess, cloth_box, crop

# Training-time validation scores a pixel physical when its physical probability is above 0.5:
# the two-class argmax (for the global net, over its normalised physical-vs-non-physical score),
# which needs no tuning. The fused decision threshold is evaluate.yaml's `threshold`.
ARGMAX = 0.5

OPTIMIZERS = {"adam": torch.optim.Adam, "adamw": torch.optim.AdamW, "sgd": torch.optim.SGD}


def optimizers(params, optimizer: dict, scheduler: dict | None, default: str = "adam"):
    """Lightning's configure_optimizers value from model.optimizer ({name, **kwargs}) and
    model.scheduler (null, {name: plateau, ...} on val/acc, or {name: cosine, T_max, ...}), shared
    by every trained module so that each config group reads the same way."""
    o = dict(optimizer)
    name = o.pop("name", default)
    if name not in OPTIMIZERS:
        raise KeyError(f"model.optimizer.name must be one of {sorted(OPTIMIZERS)}, got {name!r}")
    opt = OPTIMIZERS[name](params, **o)
    sch = dict(scheduler or {})
    kind = sch.pop("name", None)
    if kind is None:
        return opt
    if kind == "plateau":       # for time-budgeted runs: decay when val/acc stalls
        s = torch.optim.lr_scheduler.ReduceLROnPlateau(opt, mode="max", **sch)
        return {"optimizer": opt, "lr_scheduler": {"scheduler": s, "monitor": "val/acc"}}
    if kind == "cosine":
        return {"optimizer": opt, "lr_scheduler": torch.optim.lr_scheduler.CosineAnnealingLR(opt, **sch)}
    raise KeyError(f"model.scheduler.name must be null, 'plateau' or 'cosine', got {kind!r}")


class EdgeModule(pl.LightningModule):
    kind = ""

    def __init__(self, *, net: dict, optimizer: dict, preprocess: dict, panels: int = 2,
                 scheduler: dict | None = None, ema_decay: float | None = None, **extra):
        super().__init__()
        self.save_hyperparameters()
        if ema_decay is not None and not 0.0 < float(ema_decay) < 1.0:
            raise ValueError(f"model.ema_decay must be null or in (0, 1), got {ema_decay!r}")
        net = dict(net)
        name = net.pop("name", None)
        if name not in BUILDERS:
            raise KeyError(f"model.net.name must be one of {sorted(BUILDERS)}, got {name!r}")
        try:
            self.net = BUILDERS[name](**net)
        except TypeError as e:
            raise KeyError(f"model.net: bad arguments for {name}: {e}") from None
        # an exponential moving average of the weights (this project's addition, off by default):
        # validation, checkpoint selection and export use it; the optimiser steps self.net
        self.ema_net = None
        if ema_decay is not None:
            self.ema_net = copy.deepcopy(self.net).requires_grad_(False)
        self._train_state = None
        self.pp = Preprocess.from_dict(preprocess)
        self.val_acc = BinaryAccuracy()
        self.train_acc = BinaryAccuracy()

    def configure_optimizers(self):
        return optimizers(self.net.parameters(), self.hparams.optimizer, self.hparams.get("scheduler"))

    def on_train_epoch_start(self):
        dm = getattr(self.trainer, "datamodule", None)
        if dm is not None and hasattr(dm, "set_epoch"):
            dm.set_epoch(self.current_epoch)

    @torch.no_grad()
    def on_train_batch_end(self, *_):
        if self.ema_net is None:
            return
        # the decay warms up (timm's ModelEmaV2 schedule) so that the first steps' weights,
        # still near the initialisation, do not dominate the average
        t = self.global_step
        d = min(float(self.hparams.ema_decay), (1.0 + t) / (10.0 + t))
        for e, w in zip(self.ema_net.state_dict().values(), self.net.state_dict().values()):
            if e.is_floating_point():
                e.lerp_(w, 1.0 - d)
            else:
                e.copy_(w)

    def on_validation_epoch_start(self):
        if self.ema_net is not None and self.global_step > 0:
            self._train_state = copy.deepcopy(self.net.state_dict())
            self.net.load_state_dict(self.ema_net.state_dict())

    def on_validation_epoch_end(self):
        self.log("val/acc", self.val_acc.compute(), prog_bar=True)
        self.val_acc.reset()
        self._panels()
        if self._train_state is not None:     # the optimiser goes on from its own weights
            self.net.load_state_dict(self._train_state)
            self._train_state = None

    def on_train_epoch_end(self):
        self.log("train/acc", self.train_acc.compute())
        self.train_acc.reset()

    # --- image panels of predicted edges on validation frames -----------------------------------
    def frame_probabilities(self, x: np.ndarray, vd: np.ndarray) -> np.ndarray:
        raise NotImplementedError

    def _on_box(self, x, vd, box_fn) -> np.ndarray:
        """Whole-image nets: run box_fn(x_box, vd_box) on the cloth's box, P map back on V_d."""
        box = cloth_box(x, self.pp)
        pb = box_fn(crop(x, box, self.pp.background), crop(vd.astype(np.float32), box, 0.0))
        p = np.full(vd.shape, np.nan, np.float32)
        r, c = np.nonzero(vd)
        p[r, c] = pb[r - box[0], c - box[2]]
        self.net.train(self.training)
        return p

    def _panels(self):
        dm = getattr(self.trainer, "datamodule", None)
        exp = getattr(self.logger, "experiment", None) if self.logger else None
        if dm is None or exp is None or not hasattr(exp, "add_image") or self.hparams.panels <= 0:
            return
        fr = dm.val_box_frames
        from .viz import edge_panel
        for k in range(min(self.hparams.panels, len(fr))):
            x = fr.x[k].astype(np.float32)
            vd = fr.labels[k] > 0
            p = self.frame_probabilities(x, vd)
            img = edge_panel(x, vd, p, fr.labels[k], self.pp, ARGMAX)
            exp.add_image(f"val_edges/{k}", img, self.global_step, dataformats="HWC")


class LocalPatchModule(EdgeModule):
    kind = "local_patch"

    def training_step(self, batch, _):
        x, y = batch
        logits = self.net(x)
        loss = losses.bce_loss(logits, y)
        self.train_acc.update(logits.argmax(1), y)
        self.log("train/loss", loss, prog_bar=True)
        return loss

    def validation_step(self, batch, _):
        x, y = batch
        logits = self.net(x)
        self.log("val/loss", losses.bce_loss(logits, y), prog_bar=True)
        self.val_acc.update(logits.argmax(1), y)

    def frame_probabilities(self, x, vd):
        r, c = np.nonzero(vd)
        p = np.full(vd.shape, np.nan, np.float32)
        p[r, c] = prob_local(self.net, x, r, c, self.pp.background)
        self.net.train(self.training)
        return p


class GlobalFCNModule(EdgeModule):
    kind = "global_fcn"

    def __init__(self, *, lam: float = 1.0, epsilon: float | None = None, **kw):
        super().__init__(lam=lam, epsilon=epsilon, **kw)
        # seed 003: epsilon = fraction of non-edge pixels, measured from the training data
        self.register_buffer("epsilon", torch.tensor(-1.0 if epsilon is None else float(epsilon)))

    def on_fit_start(self):
        dm = getattr(self.trainer, "datamodule", None)
        if self.hparams.epsilon is None and dm is not None and float(self.epsilon) < 0:
            self.epsilon.fill_(dm.epsilon)
        if float(self.epsilon) < 0:
            raise ValueError("epsilon is unset: give model.epsilon or train with the EdgeDataModule")

    def _loss(self, x, y):
        out, sides = self.net(x, side_outputs=True)
        return out, losses.total_loss(out, sides, y, float(self.epsilon), self.hparams.lam)

    def training_step(self, batch, _):
        x, y = batch
        out, loss = self._loss(x, y)
        self.log("train/loss", loss, prog_bar=True)
        self._acc(self.train_acc, out, y)
        return loss

    def _acc(self, metric, out, y):
        m = y > 0
        if m.any():
            metric.update((global_physical(out)[m] > ARGMAX).long(), (y[m] == PHYSICAL).long())

    def validation_step(self, batch, _):
        x, y, _exact = batch
        out, loss = self._loss(x, y)
        self.log("val/loss", loss, prog_bar=True, batch_size=1)
        self._acc(self.val_acc, out, y)

    def frame_probabilities(self, x, vd):
        return self._on_box(x, vd, lambda xb, vb: prob_global_box(self.net, xb))


class EdgeUNetModule(EdgeModule):
    kind = "edge_unet"

    def __init__(self, **kw):
        super().__init__(**kw)
        self.register_buffer("class_weights", torch.ones(2))   # (non-physical, physical)

    def on_fit_start(self):
        dm = getattr(self.trainer, "datamodule", None)
        if dm is not None and self.global_step == 0:
            f = torch.tensor(dm.class_fractions, dtype=torch.float32)
            self.class_weights.copy_(0.5 / f.clamp_min(1e-6))

    def training_step(self, batch, _):
        x, y = batch
        logits = self.net(x)
        loss = losses.edge_ce_loss(logits, y, self.class_weights)
        self.log("train/loss", loss, prog_bar=True)
        self._acc(self.train_acc, logits, y)
        return loss

    def _acc(self, metric, logits, y):
        m = y > 0
        if m.any():
            metric.update(logits.argmax(1)[m], (y[m] == PHYSICAL).long())

    def validation_step(self, batch, _):
        x, y, _exact = batch
        logits = self.net(x)
        self.log("val/loss", losses.edge_ce_loss(logits, y, self.class_weights), prog_bar=True, batch_size=1)
        self._acc(self.val_acc, logits, y)

    def frame_probabilities(self, x, vd):
        return self._on_box(x, vd, lambda xb, vb: prob_own_box(self.net, xb, vb))


MODULES = {m.kind: m for m in (LocalPatchModule, GlobalFCNModule, EdgeUNetModule)}


def load_checkpoint(path, map_location="cpu") -> EdgeModule:
    """A trained module from a Lightning checkpoint, read with weights_only=True."""
    path = Path(path)
    if not path.is_file():
        raise FileNotFoundError(f"checkpoint {path} does not exist")
    try:
        ck = torch.load(path, map_location=map_location, weights_only=True)
    except Exception as e:
        raise ValueError(f"{path} is not a readable checkpoint: {type(e).__name__}: {e}") from None
    if not isinstance(ck, dict) or "state_dict" not in ck or "hyper_parameters" not in ck:
        raise ValueError(f"{path} is not an edgenet Lightning checkpoint (no state_dict / hyper_parameters)")
    hp = dict(ck["hyper_parameters"])
    kind = hp.get("net", {}).get("name")
    if kind not in MODULES:
        raise ValueError(f"{path}: unknown model kind {kind!r}; expected one of {sorted(MODULES)}")
    m = MODULES[kind](**hp)
    m.load_state_dict(ck["state_dict"])
    if m.ema_net is not None:     # the averaged weights are the trained model
        m.net.load_state_dict(m.ema_net.state_dict())
    return m.eval()
