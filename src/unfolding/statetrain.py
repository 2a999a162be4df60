"""Training recipe of the corner-state classifier (unfolding.statenet): train.py model=corner_state.

Samples: every frame of a world dataset gives two (left, right), labelled with the mesh's
ground-truth lateral states; the lateral points and the silhouette come from corners.analyse's
own functions (as at inference), the edge classes from the painted-hem labels (the training
labels of the edge classifiers), with a fraction flipped at random so that the net tolerates an
edge classifier's mistakes. Split by configuration like the edge classifiers (never cloths a-d).
"""
from __future__ import annotations

import json
import logging
from pathlib import Path

import lightning.pytorch as pl
import numpy as np
import torch
from torch import nn
from torch.utils.data import DataLoader, TensorDataset

from clothsim.dataset import Dataset
from clothsim.states import STATE_NAMES

from .corners import PHYSICAL, lateral_pixels, outline, silhouette
from .statenet import INPUT_FORMAT, lateral_input

log = logging.getLogger(__name__)
N_STATES = len(STATE_NAMES)


def build_samples(root, input_cfg: dict, max_configurations=None, progress: bool = True):
    """(x (N, 4, S, S) float16, y (N,) int64, configuration (N,) int) from a dataset directory."""
    from tqdm import tqdm

    ds = Dataset(root)
    n = len(ds) if max_configurations is None else min(len(ds), int(max_configurations))
    xs, ys, cs = [], [], []
    for i in tqdm(range(n), desc="corner-state samples", disable=not progress):
        c = ds.configuration(i)
        for v in range(c["depth"].shape[0]):
            depth, z = c["depth"][v], float(c["z_ee"][v])
            mask = silhouette(depth, z, float(input_cfg["gamma"]), int(input_cfg["close_px"]))
            if mask.sum() < int(input_cfg["min_cloth_px"]):
                continue
            lat = lateral_pixels(outline(mask), float(input_cfg["tie_px"]))
            lab = c["labels"][v]
            rr, cc = np.nonzero(lab)
            prob = (lab[rr, cc] == PHYSICAL).astype(np.float32)
            for side in ("left", "right"):
                xs.append(lateral_input(depth, z, mask, rr, cc, prob, lat[side], side, input_cfg).astype(np.float16))
                ys.append(int(c[f"{side}_state"][v]))
                cs.append(i)
    if not xs:
        raise ValueError(f"{root}: no frame with a cloth in view")
    return np.stack(xs), np.asarray(ys, np.int64), np.asarray(cs)


class CornerStateData(pl.LightningDataModule):
    """extra_dirs: more datasets of the training towel (other generation seeds); their
    configurations join the same split by configuration."""

    def __init__(self, *, dataset_dir: str, input: dict, seed: int = 0, val_fraction: float = 0.2,
                 batch_size: int = 64, max_configurations=None, progress: bool = True, extra_dirs=()):
        super().__init__()
        self.kw = dict(dataset_dir=dataset_dir, input=dict(input), seed=int(seed), val_fraction=float(val_fraction),
                       batch_size=int(batch_size), max_configurations=max_configurations, progress=progress,
                       extra_dirs=list(extra_dirs or []))
        self.train_ds = None

    def setup(self, stage=None):
        if self.train_ds is not None:
            return
        k = self.kw
        parts = [build_samples(d, k["input"], k["max_configurations"], k["progress"])
                 for d in [k["dataset_dir"], *k["extra_dirs"]]]
        x = np.concatenate([p[0] for p in parts])
        y = np.concatenate([p[1] for p in parts])
        conf = np.concatenate([p[2] + 100_000 * j for j, p in enumerate(parts)])   # distinct per dataset
        cfgs = np.unique(conf)
        if len(cfgs) < 2:
            raise ValueError(f"need at least 2 configurations to split train/val, got {len(cfgs)}")
        rng = np.random.default_rng(k["seed"])     # as edgenet.frames.split_by_configuration
        n_val = min(len(cfgs) - 1, max(1, int(round(k["val_fraction"] * len(cfgs)))))
        val = np.isin(conf, rng.choice(cfgs, n_val, replace=False))
        self.counts = np.bincount(y[~val], minlength=N_STATES)
        log.info("corner-state samples: train %d / val %d; train class counts %s", (~val).sum(), val.sum(),
                 dict(zip(STATE_NAMES, self.counts.tolist())))
        t = lambda a: torch.from_numpy(np.ascontiguousarray(a))
        self.train_ds = TensorDataset(t(x[~val]), t(y[~val]))
        self.val_ds = TensorDataset(t(x[val]), t(y[val]))

    def train_dataloader(self):
        g = torch.Generator().manual_seed(self.kw["seed"])
        return DataLoader(self.train_ds, batch_size=self.kw["batch_size"], shuffle=True, generator=g)

    def val_dataloader(self):
        return DataLoader(self.val_ds, batch_size=256)


def build_net(*, widths=(32, 64, 128, 128), hidden: int = 128, size: int = 80, dropout: float = 0.3) -> nn.Module:
    layers, c = [], len(("depth", "silhouette", "physical", "non_physical"))
    for w in widths:
        layers += [nn.Conv2d(c, w, 3, padding=1), nn.BatchNorm2d(w), nn.ReLU(inplace=True), nn.MaxPool2d(2)]
        c = w
    s = size // 2 ** len(widths)
    return nn.Sequential(*layers, nn.Flatten(), nn.Linear(c * s * s, hidden), nn.ReLU(inplace=True),
                         nn.Dropout(dropout), nn.Linear(hidden, N_STATES))


class CornerStateModule(pl.LightningModule):
    kind = "corner_state"

    def __init__(self, *, net: dict, input: dict, optimizer: dict, augment: dict, class_weight_power: float = 0.5):
        super().__init__()
        self.save_hyperparameters()
        n = dict(net)
        n.pop("name", None)
        self.net = build_net(size=int(input["size"]), **n)
        self.register_buffer("class_weight", torch.ones(N_STATES))

    def on_fit_start(self):
        dm = getattr(self.trainer, "datamodule", None)
        if dm is not None and hasattr(dm, "counts") and not self.trainer.ckpt_path:
            # inverse class frequency to a power: the rare hidden folds still count
            f = torch.as_tensor(dm.counts, dtype=torch.float32).clamp(min=1)
            w = (f.sum() / f) ** float(self.hparams.class_weight_power)
            self.class_weight.copy_(w / w.mean())

    def forward(self, x):
        return self.net(x)

    def _augment(self, x):
        a = self.hparams.augment
        x = x.float()
        p = float(a["flip_edges"])
        if p > 0:   # swap a fraction of edge pixels between the physical and non-physical channels
            flip = (torch.rand_like(x[:, 2]) < p) & ((x[:, 2] + x[:, 3]) > 0)
            ph, nph = x[:, 2].clone(), x[:, 3].clone()
            x[:, 2] = torch.where(flip, nph, ph)
            x[:, 3] = torch.where(flip, ph, nph)
        s = int(a["shift_px"])
        if s > 0:
            dy, dx = (int(v) for v in torch.randint(-s, s + 1, (2,)))
            x = torch.roll(x, (dy, dx), dims=(2, 3))
        return x

    def training_step(self, batch, _):
        x, y = batch
        logits = self.net(self._augment(x))
        loss = nn.functional.cross_entropy(logits, y, weight=self.class_weight)
        self.log("train/loss", loss, prog_bar=True)
        self.log("train/acc", (logits.argmax(1) == y).float().mean())
        return loss

    def validation_step(self, batch, _):
        x, y = batch
        logits = self.net(x.float())
        self.log("val/loss", nn.functional.cross_entropy(logits, y, weight=self.class_weight), prog_bar=True)
        self.log("val/acc", (logits.argmax(1) == y).float().mean(), prog_bar=True, reduce_fx="mean")

    def configure_optimizers(self):
        o = dict(self.hparams.optimizer)
        o.pop("name", None)
        return torch.optim.AdamW(self.parameters(), **o)


def load_checkpoint(path) -> CornerStateModule:
    path = Path(path)
    if not path.is_file():
        raise FileNotFoundError(f"checkpoint {path} does not exist")
    ck = torch.load(path, map_location="cpu", weights_only=True)
    if not isinstance(ck, dict) or ck.get("hyper_parameters", {}).get("net", {}).get("name") != "corner_state":
        raise ValueError(f"{path} is not a corner_state checkpoint")
    m = CornerStateModule(**ck["hyper_parameters"])
    m.load_state_dict(ck["state_dict"])
    return m.eval()


class _Prob(nn.Module):
    def __init__(self, net):
        super().__init__()
        self.net = net

    def forward(self, x):
        return torch.softmax(self.net(x), 1)


def export(module: CornerStateModule, path, opset: int = 17) -> Path:
    """ONNX with softmax output and the input recipe in its metadata, written atomically."""
    from edgenet.export import write_onnx

    size = int(module.hparams.input["size"])
    meta = {"kind": "corner_state", "input_format": str(INPUT_FORMAT),
            "input": json.dumps(dict(module.hparams.input)), "states": json.dumps(STATE_NAMES)}
    return write_onnx(_Prob(module.net.eval()), torch.zeros(2, 4, size, size), path, "x",
                      {"x": {0: "n"}, "prob": {0: "n"}}, meta, opset)


def run(cfg) -> float | None:
    """train.py's recipe for model=corner_state (Lightning; same checkpoints, logs and export)."""
    import hydra
    from omegaconf import OmegaConf

    from clothsim.generate import ensure_dataset
    from edgenet.training import make_trainer

    if cfg.get("threads"):
        torch.set_num_threads(int(cfg.threads))
    pl.seed_everything(int(cfg.seed), workers=True)
    ensure_dataset(cfg)
    dm = hydra.utils.instantiate(cfg.datamodule)
    model = hydra.utils.instantiate(cfg.model)
    trainer, callbacks = make_trainer(cfg)
    out = Path(cfg.paths.output_dir)
    out.mkdir(parents=True, exist_ok=True)
    (out / "config.yaml").write_text(OmegaConf.to_yaml(cfg, resolve=True))
    trainer.fit(model, datamodule=dm, ckpt_path=cfg.get("ckpt_path"), weights_only=True)
    metric = trainer.callback_metrics.get(cfg.optimized_metric)
    for cb in callbacks:
        if isinstance(cb, pl.callbacks.ModelCheckpoint) and cb.best_model_path:
            if cb.best_model_score is not None:
                metric = cb.best_model_score
            if cfg.export_onnx and not cfg.trainer.get("fast_dev_run"):
                log.info("exported %s", export(load_checkpoint(cb.best_model_path), out / "model.onnx"))
    return None if metric is None else float(metric)
