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

from clothsim.dataset import Dataset, distinct_configurations
from clothsim.states import STATE_NAMES
from edgenet.lit import optimizers

from .corners import label_edges, lateral_pixels, outline, silhouette
from .statenet import INPUT_FORMAT, channels, heat_peak, lateral_input, to_net, window_size

log = logging.getLogger(__name__)
N_STATES = len(STATE_NAMES)


def build_samples(root, input_cfg: dict, max_configurations=None, progress: bool = True, corners: bool = False):
    """(x (N, 4, S, S) float16, y (N,) int64, configuration (N,) int) from a dataset directory;
    with corners, also (N, 2, 2) float32: the net pixels (x, y) of the two corners adjacent to
    the held one (the free corners a grasp should take), NaN where hidden or outside the window."""
    from tqdm import tqdm

    ds = Dataset(root)
    n = len(ds) if max_configurations is None else min(len(ds), int(max_configurations))
    xs, ys, cs, ks = [], [], [], []
    for i in tqdm(range(n), desc="lateral samples", disable=not progress):
        c = ds.configuration(i)
        hc = int(c["held_corner"])
        for v in range(c["depth"].shape[0]):
            depth, z = c["depth"][v], float(c["z_ee"][v])
            mask = silhouette(depth, z, float(input_cfg["gamma"]), int(input_cfg["close_px"]))
            if mask.sum() < int(input_cfg["min_cloth_px"]):
                continue
            lat = lateral_pixels(outline(mask), float(input_cfg["tie_px"]))
            rr, cc, prob = label_edges(c["labels"][v])
            for side in ("left", "right"):
                xs.append(lateral_input(depth, z, mask, rr, cc, prob, lat[side], side, input_cfg).astype(np.float16))
                ys.append(int(c[f"{side}_state"][v]))
                cs.append(i)
                if corners:
                    k = np.full((2, 2), np.nan, np.float32)
                    if hc >= 0:
                        adj = [(hc + 1) % 4, (hc + 3) % 4]
                        xy = to_net(c["corner_pixels"][v][adj], lat[side], side, window_size(mask, input_cfg), input_cfg)
                        size = int(input_cfg["size"])
                        ok = np.asarray(c["corner_visible"][v][adj], bool) & (xy >= -0.5).all(1) & (xy < size - 0.5).all(1)
                        k[ok] = xy[ok]
                    ks.append(k)
    if not xs:
        raise ValueError(f"{root}: no frame with a cloth in view")
    out = (np.stack(xs), np.asarray(ys, np.int64), np.asarray(cs))
    return (*out, np.stack(ks)) if corners else out


def val_configurations(cfgs, seed: int, val_fraction: float) -> np.ndarray:
    """The validation configurations among cfgs (as edgenet.frames.split_by_configuration)."""
    cfgs = np.unique(cfgs)
    rng = np.random.default_rng(int(seed))
    n_val = min(len(cfgs) - 1, max(1, int(round(float(val_fraction) * len(cfgs)))))
    return rng.choice(cfgs, n_val, replace=False)


class CornerStateData(pl.LightningDataModule):
    """extra_dirs: more datasets of the training towel (other generation seeds). With
    extra_split=True their configurations join the same split by configuration; with False they
    all train, and the validation configurations are dataset_dir's own (as without extra_dirs), so
    that models trained on more data are scored on the same held-out frames."""

    corners = False   # CornerLocatorData: the targets are the free corners' net pixels

    def __init__(self, *, dataset_dir: str, input: dict, seed: int = 0, val_fraction: float = 0.2,
                 batch_size: int = 64, max_configurations=None, progress: bool = True, extra_dirs=(),
                 extra_split: bool = True):
        super().__init__()
        self.kw = dict(dataset_dir=dataset_dir, input=dict(input), seed=int(seed), val_fraction=float(val_fraction),
                       batch_size=int(batch_size), max_configurations=max_configurations, progress=progress,
                       extra_dirs=list(extra_dirs or []), extra_split=bool(extra_split))
        self.train_ds = None

    def setup(self, stage=None):
        if self.train_ds is not None:
            return
        k = self.kw
        parts = [build_samples(d, k["input"], k["max_configurations"], k["progress"], self.corners)
                 for d in [k["dataset_dir"], *k["extra_dirs"]]]
        x = np.concatenate([p[0] for p in parts])
        y = np.concatenate([p[1] for p in parts])
        conf = distinct_configurations([p[2] for p in parts])
        if self.corners:    # the locator's target: corner coordinates instead of the state
            y = np.concatenate([p[3] for p in parts])
        cfgs = np.unique(conf if k["extra_split"] else parts[0][2])
        if len(cfgs) < 2:
            raise ValueError(f"need at least 2 configurations to split train/val, got {len(cfgs)}"
                             + ("" if k["extra_split"] else f" in {k['dataset_dir']} (extra_split=false)"))
        val = np.isin(conf, val_configurations(cfgs, k["seed"], k["val_fraction"]))
        if self.corners:
            log.info("corner-locator samples: train %d / val %d; with a free corner in the window: %d / %d",
                     (~val).sum(), val.sum(), _present(y[~val]).sum(), _present(y[val]).sum())
        else:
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


def _present(k: np.ndarray) -> np.ndarray:
    """(N,) bool: a free corner lies in the window (k: (N, 2, 2) net pixels, NaN where none)."""
    return np.isfinite(k[..., 0]).any(1)


class CornerLocatorData(CornerStateData):
    """Samples for model=corner_locator: the same windows, targets (N, 2, 2) free-corner pixels."""

    corners = True


def build_net(*, widths=(32, 64, 128, 128), hidden: int = 128, size: int = 80, dropout: float = 0.3,
              in_channels: int = 4) -> nn.Module:
    layers, c = [], int(in_channels)
    for w in widths:
        layers += [nn.Conv2d(c, w, 3, padding=1), nn.BatchNorm2d(w), nn.ReLU(inplace=True), nn.MaxPool2d(2)]
        c = w
    s = size // 2 ** len(widths)
    return nn.Sequential(*layers, nn.Flatten(), nn.Linear(c * s * s, hidden), nn.ReLU(inplace=True),
                         nn.Dropout(dropout), nn.Linear(hidden, N_STATES))


def flip_segments(edges: torch.Tensor, p: float) -> torch.Tensor:
    """(N, 2, S, S) physical / non-physical edge channels with each connected run (8-connected, of
    either channel) moved to the other channel with probability p. On an unseen cloth the edge
    classifier reads whole outline edges the wrong way (README, Table 3: b), not scattered pixels,
    which is all that augment.flip_edges imitates. The draws come from torch's generator (seeded)."""
    import cv2

    e = edges.detach().cpu().numpy() > 0
    out = e.copy()
    for i in range(len(e)):
        for k in (0, 1):
            n, lab = cv2.connectedComponents(e[i, k].astype(np.uint8), connectivity=8)
            if n <= 1:
                continue
            pick = np.concatenate([[False], (torch.rand(n - 1) < p).numpy()])[lab]
            out[i, k][pick] = False
            out[i, 1 - k][pick] = True
    return torch.from_numpy(out).to(edges)


class CornerStateModule(pl.LightningModule):
    kind = "corner_state"

    def __init__(self, *, net: dict, input: dict, optimizer: dict, augment: dict, class_weight_power: float = 0.5,
                 scheduler: dict | None = None):
        super().__init__()
        self.save_hyperparameters()
        n = dict(net)
        n.pop("name", None)
        self.net = build_net(size=int(input["size"]), in_channels=len(channels(input)), **n)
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
        """Edge classes swapped at random (an edge classifier's mistakes), the depth relief scaled,
        the window shifted: (x, (dy, dx)), the shift in net pixels."""
        a = self.hparams.augment
        x = x.float()
        p = float(a["flip_edges"])
        if p > 0:   # swap a fraction of edge pixels between the physical and non-physical channels
            for e in (2, 6) if x.shape[1] == 8 else (2,):     # 6, 7: the context window's edges
                flip = (torch.rand_like(x[:, e]) < p) & ((x[:, e] + x[:, e + 1]) > 0)
                ph, nph = x[:, e].clone(), x[:, e + 1].clone()
                x[:, e] = torch.where(flip, nph, ph)
                x[:, e + 1] = torch.where(flip, ph, nph)
        q = float(a.get("flip_segments") or 0.0)
        if q > 0:   # whole runs of one edge class swapped, as an edge classifier on an unseen cloth errs
            x[:, 2:4] = flip_segments(x[:, 2:4], q)
        rel = a.get("relief")
        if rel:     # the depth relief scaled per window, log-uniform in [lo, hi]: smaller or larger
            lo, hi = (float(v) for v in rel)     # cloths hang with proportionally less or more relief
            f = torch.exp(torch.empty(len(x), device=x.device).uniform_(np.log(lo), np.log(hi)))
            x[:, 0] = (x[:, 0] * f[:, None, None]).clamp(-1, 1)
            if x.shape[1] > 4:      # the detail channel, or the context window's depth, is relief too
                x[:, 4] = (x[:, 4] * f[:, None, None]).clamp(-1, 1)
        s, dy, dx = int(a["shift_px"]), 0, 0
        if s > 0:
            dy, dx = (int(v) for v in torch.randint(-s, s + 1, (2,)))
            x = torch.roll(x, (dy, dx), dims=(2, 3))
        return x, (dy, dx)

    def training_step(self, batch, _):
        x, y = batch
        logits = self.net(self._augment(x)[0])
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
        return optimizers(self.parameters(), self.hparams.optimizer, self.hparams.get("scheduler"), default="adamw")


class LocatorNet(nn.Module):
    """Encoder-decoder on the lateral window: a heat map (logits) at half the input's resolution
    of where a free corner lies, and a logit that one lies in the window at all."""

    def __init__(self, *, widths=(32, 64, 128, 128), hidden: int = 128, size: int = 80, dropout: float = 0.3,
                 in_channels: int = 4):
        super().__init__()
        if len(widths) < 2 or size % 2 ** (len(widths) - 1):
            raise ValueError(f"corner_locator: input.size ({size}) must be divisible by 2**(len(widths) - 1) "
                             f"with at least 2 widths, got widths {list(widths)}")
        block = lambda i, o: nn.Sequential(nn.Conv2d(i, o, 3, padding=1), nn.BatchNorm2d(o), nn.ReLU(inplace=True))
        c = int(in_channels)
        self.down = nn.ModuleList()
        for w in widths:
            self.down.append(block(c, w))
            c = w
        # up to level 1 (half resolution): each step doubles and joins the encoder's level
        self.up = nn.ModuleList(block(widths[k + 1] + widths[k], widths[k]) for k in range(len(widths) - 2, 0, -1))
        self.head = nn.Conv2d(widths[1], 1, 1)
        self.presence = nn.Sequential(nn.AdaptiveAvgPool2d(1), nn.Flatten(), nn.Linear(widths[-1], hidden),
                                      nn.ReLU(inplace=True), nn.Dropout(dropout), nn.Linear(hidden, 1))

    def forward(self, x):
        feats = []
        for k, f in enumerate(self.down):
            x = f(x if k == 0 else nn.functional.max_pool2d(x, 2))
            feats.append(x)
        y = x
        for k, f in zip(range(len(feats) - 2, 0, -1), self.up):
            y = f(torch.cat([nn.functional.interpolate(y, scale_factor=2.0, mode="nearest"), feats[k]], 1))
        return self.head(y)[:, 0], self.presence(x)[:, 0]


class CornerLocatorModule(CornerStateModule):
    """Loss: cross-entropy of the heat map's spatial softmax against Gaussians of sigma_px at the
    window's free corners (both, where both show: either is a corner adjacent to the held one),
    plus presence_weight x the presence BCE. val/acc: a window judged right (no corner and none
    predicted, or the peak within tol_px of a free corner)."""

    kind = "corner_locator"

    def __init__(self, *, net: dict, input: dict, optimizer: dict, augment: dict, loss: dict,
                 class_weight_power: float = 0.5, scheduler: dict | None = None):
        pl.LightningModule.__init__(self)
        self.save_hyperparameters(dict(net=net, input=input, optimizer=optimizer, augment=augment,
                                       class_weight_power=class_weight_power, loss=loss, scheduler=scheduler))
        n = dict(net)
        n.pop("name", None)
        self.net = LocatorNet(size=int(input["size"]), in_channels=len(channels(input)), **n)
        self.loss_cfg = dict(loss)    # configs/model/corner_locator.yaml

    def on_fit_start(self):
        pass    # no class weights: the loss is not a classification over states

    def _target(self, k, h: int, shift=(0, 0)):
        """(N, h*h) target distribution and (N,) presence from (N, 2, 2) corner net pixels."""
        size = int(self.hparams.input["size"])
        stride = size / h
        k = k.float().clone()
        k[..., 0] += shift[1]
        k[..., 1] += shift[0]
        inside = torch.isfinite(k[..., 0]) & (k >= -0.5).all(-1) & (k < size - 0.5).all(-1)
        c = (k + 0.5) / stride - 0.5                                   # heat-map cells
        g = torch.arange(h, dtype=torch.float32, device=k.device)
        sig = float(self.loss_cfg["sigma_px"]) / stride
        d2 = ((g[None, None, None, :] - c[..., 0, None, None]) ** 2 + (g[None, None, :, None] - c[..., 1, None, None]) ** 2)
        w = torch.where(inside[..., None, None], torch.exp(-0.5 * torch.nan_to_num(d2, nan=0.0) / sig ** 2), 0.0).sum(1)
        present = inside.any(1)
        return w.flatten(1) / w.flatten(1).sum(1, keepdim=True).clamp(min=1e-12), present

    def _loss(self, heat, pres, t, present):
        logp = torch.log_softmax(heat.flatten(1), 1)
        ce = -(t * logp).sum(1)
        ce = ce[present].mean() if present.any() else heat.sum() * 0
        bce = nn.functional.binary_cross_entropy_with_logits(pres, present.float())
        return ce + float(self.loss_cfg["presence_weight"]) * bce

    def training_step(self, batch, _):
        x, k = batch
        x, shift = self._augment(x)
        heat, pres = self.net(x)
        t, present = self._target(k, heat.shape[-1], shift)
        loss = self._loss(heat, pres, t, present)
        self.log("train/loss", loss, prog_bar=True)
        return loss

    def validation_step(self, batch, _):
        x, k = batch
        heat, pres = self.net(x.float())
        t, present = self._target(k, heat.shape[-1])
        self.log("val/loss", self._loss(heat, pres, t, present), prog_bar=True)
        size, ok = int(self.hparams.input["size"]), []
        said = (torch.sigmoid(pres) >= float(self.loss_cfg["min_presence"])).cpu().numpy()
        prob = torch.softmax(heat.flatten(1), 1).view_as(heat).cpu().numpy()
        kk = k.cpu().numpy()
        for i in range(len(x)):
            if not present[i]:
                ok.append(not said[i])
                continue
            d = np.hypot(*(kk[i] - heat_peak(prob[i], size)).T)
            ok.append(bool(said[i]) and bool(np.nanmin(d) <= float(self.loss_cfg["tol_px"])))
        self.log("val/acc", float(np.mean(ok)), prog_bar=True, batch_size=len(x))


def load_checkpoint(path, kind: str = "corner_state") -> CornerStateModule:
    path = Path(path)
    if not path.is_file():
        raise FileNotFoundError(f"checkpoint {path} does not exist")
    ck = torch.load(path, map_location="cpu", weights_only=True)
    if not isinstance(ck, dict) or ck.get("hyper_parameters", {}).get("net", {}).get("name") != kind:
        raise ValueError(f"{path} is not a {kind} checkpoint")
    m = {"corner_state": CornerStateModule, "corner_locator": CornerLocatorModule}[kind](**ck["hyper_parameters"])
    m.load_state_dict(ck["state_dict"])
    return m.eval()


class _Prob(nn.Module):
    def __init__(self, net):
        super().__init__()
        self.net = net

    def forward(self, x):
        return torch.softmax(self.net(x), 1)


class _Heat(nn.Module):
    def __init__(self, net):
        super().__init__()
        self.net = net

    def forward(self, x):
        heat, pres = self.net(x)
        return torch.softmax(heat.flatten(1), 1).view_as(heat), torch.sigmoid(pres)


class _MeanProb(nn.Module):
    """The members' class probabilities averaged: one ONNX file for the controller."""

    def __init__(self, nets):
        super().__init__()
        self.nets = nn.ModuleList(nets)

    def forward(self, x):
        return torch.stack([torch.softmax(n(x), 1) for n in self.nets]).mean(0)


def _meta(kind: str, inp: dict) -> dict:
    return {"kind": kind, "input_format": str(INPUT_FORMAT), "input": json.dumps(dict(inp))}


def _dummy(inp: dict) -> torch.Tensor:
    size = int(inp["size"])
    return torch.zeros(2, len(channels(inp)), size, size)


def _write_states(wrap: nn.Module, inp: dict, path, opset: int, **extra) -> Path:
    """A corner_state ONNX: wrap maps the input windows to class probabilities."""
    from edgenet.export import write_onnx

    meta = dict(_meta("corner_state", inp), states=json.dumps(STATE_NAMES), **extra)
    return write_onnx(wrap, _dummy(inp), path, "x", {"x": {0: "n"}, "prob": {0: "n"}}, meta, opset)


def export_ensemble(checkpoints, path, opset: int = 17) -> Path:
    """One corner_state ONNX whose output is the mean of several checkpoints' probabilities (models
    trained with other seeds, hence other validation splits of the training towel). The members
    must build the same input window: the runtime builds one input for all of them."""
    checkpoints = [Path(c) for c in checkpoints]
    if len(checkpoints) < 2:
        raise ValueError(f"an ensemble needs at least 2 corner_state checkpoints, got {len(checkpoints)}")
    mods = [load_checkpoint(c, "corner_state") for c in checkpoints]
    inp = dict(mods[0].hparams.input)
    for c, m in zip(checkpoints[1:], mods[1:]):
        if dict(m.hparams.input) != inp:
            raise ValueError(f"{c} builds another input window than {checkpoints[0]}: "
                             f"{dict(m.hparams.input)} != {inp}")
    return _write_states(_MeanProb([m.net.eval() for m in mods]), inp, path, opset,
                         members=json.dumps([str(c) for c in checkpoints]))


def export(module: CornerStateModule, path, opset: int = 17) -> Path:
    """ONNX with probability outputs and the input recipe in its metadata, written atomically."""
    from edgenet.export import write_onnx

    inp = module.hparams.input
    if module.kind == "corner_locator":
        return write_onnx(_Heat(module.net.eval()), _dummy(inp), path, "x",
                          {"x": {0: "n"}, "heat": {0: "n"}, "present": {0: "n"}}, _meta(module.kind, inp), opset,
                          output_names=["heat", "present"])
    return _write_states(_Prob(module.net.eval()), inp, path, opset)


def run(cfg) -> float | None:
    """train.py's recipe for model=corner_state and model=corner_locator (Lightning; same
    checkpoints, logs and export as the edge classifiers)."""
    from edgenet.training import fit, setup

    if cfg.get("init_from"):
        raise ValueError(f"init_from={cfg.init_from}: fine-tuning from a checkpoint is for the edge "
                         f"models; model={cfg.model.net.name} trains from scratch (resume a run with ckpt_path)")
    dm, model = setup(cfg)
    metric, best, out = fit(cfg, model, dm)
    if best and cfg.export_onnx and not cfg.trainer.get("fast_dev_run"):
        log.info("exported %s", export(load_checkpoint(best, model.kind), out / "model.onnx"))
    return metric
