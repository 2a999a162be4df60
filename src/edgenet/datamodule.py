"""Lightning data for the three models: class-balanced patches (local), random crops around the
cloth (global, own), validation on whole cloth boxes of held-out configurations."""
from __future__ import annotations

import logging
from pathlib import Path

import lightning.pytorch as pl
import cv2
import numpy as np
import torch
from torch.utils.data import DataLoader, Dataset as TorchDataset

from .frames import NONPHYSICAL, PHYSICAL, Frames, edge_epsilon, load_frames, split_by_configuration
from .preprocess import Preprocess, cloth_box, crop, patches

log = logging.getLogger(__name__)


def _log_uniform(rng, lo_hi):
    lo, hi = lo_hi
    return float(np.exp(rng.uniform(np.log(lo), np.log(hi))))


def _resize_nearest(a: np.ndarray, size: int) -> np.ndarray:
    return cv2.resize(a, (size, size), interpolation=cv2.INTER_NEAREST)


def scale_relief(x: np.ndarray, s: float, background: float) -> np.ndarray:
    """A cloth s times the size, seen from the same distance, has s times the depth relief about
    Z_EE: the image zoom alone would pair a small cloth's outline with a large cloth's folds."""
    return np.where(x == background, background, np.clip(x * s, -1.0, 1.0)).astype(np.float32)


def input_edges(x: np.ndarray, pp: Preprocess) -> np.ndarray:
    """V_d from Canny on a (resized) network input, as inference would compute it on the frame."""
    u8 = np.where(x == pp.background, 0, np.clip((x + 1.0) / 2.0 * 254.0 + 1.0, 1, 255)).astype(np.uint8)
    return cv2.Canny(u8, pp.canny_low, pp.canny_high, apertureSize=pp.canny_aperture) > 0


def relabel_edges(x: np.ndarray, labels: np.ndarray, pp: Preprocess, radius: float) -> np.ndarray:
    """After resizing a crop: V_d from Canny on the resized input (as inference would compute it)
    and each new edge pixel labelled with the class of the nearest old labelled pixel within
    `radius` px (0 = not an edge / ignored)."""
    return carry_labels(input_edges(x, pp), labels, radius)


def carry_labels(vd: np.ndarray, labels: np.ndarray, radius: float) -> np.ndarray:
    """Each pixel of the edge set vd labelled with the class of the nearest labelled pixel of
    `labels` within `radius` px (0 = none that near)."""
    lab = labels > 0
    if not lab.any() or not vd.any():
        return np.zeros_like(labels)
    dist, idx = cv2.distanceTransformWithLabels((~lab).astype(np.uint8), cv2.DIST_L2, 3,
                                                labelType=cv2.DIST_LABEL_PIXEL)
    lut = np.zeros(int(idx.max()) + 1, labels.dtype)
    lut[idx[lab]] = labels[lab]
    return np.where(vd & (dist <= radius), lut[idx], 0).astype(labels.dtype)


class PatchBatches(TorchDataset):
    """Item i is a whole batch of class-balanced patches (half physical, half non-physical),
    drawn with a generator seeded by (seed, epoch, i): reproducible and worker-independent."""

    def __init__(self, frames: Frames, pp: Preprocess, patch: int, batch_size: int, batches: int,
                 seed: int, balanced: bool = True, scale=None, relief: bool = False):
        self.pp, self.patch, self.bs, self.n, self.seed, self.balanced = pp, patch, batch_size, batches, seed, balanced
        self.scale = None if scale is None else (float(scale[0]), float(scale[1]))
        self.relief = bool(relief)
        # scale augmentation reads windows of patch / s pixels: pad for the largest one
        self.big = patch if self.scale is None else int(np.ceil(patch / self.scale[0])) + 1
        self.pad = self.big // 2 + 1
        self.padded = np.stack([np.pad(x, self.pad, constant_values=pp.background) for x in frames.x])
        f, r, c = np.nonzero(frames.labels > 0)
        cls = frames.labels[f, r, c]
        self.pix = {k: (f[cls == k], r[cls == k], c[cls == k]) for k in (PHYSICAL, NONPHYSICAL)}
        self.all = (f, r, c, cls)
        if any(len(v[0]) == 0 for v in self.pix.values()):
            raise ValueError("the training frames hold no physical or no non-physical edge pixel")
        self.epoch = 0

    def __len__(self):
        return self.n

    def __getitem__(self, i):
        rng = np.random.default_rng([self.seed, self.epoch, i])
        if self.balanced:
            parts, ys = [], []
            for k, n in ((PHYSICAL, self.bs // 2), (NONPHYSICAL, self.bs - self.bs // 2)):
                f, r, c = self.pix[k]
                j = rng.integers(len(f), size=n)
                parts.append((f[j], r[j], c[j]))
                ys.append(np.full(n, int(k == PHYSICAL)))
            f, r, c = (np.concatenate(p) for p in zip(*parts))
            y = np.concatenate(ys)
        else:
            f, r, c, cls = self.all
            j = rng.integers(len(f), size=self.bs)
            f, r, c, y = f[j], r[j], c[j], (cls[j] == PHYSICAL).astype(int)
        s = 1.0 if self.scale is None else _log_uniform(rng, self.scale)
        w = self.patch if self.scale is None else max(8, int(round(self.patch / s)))
        x = np.empty((len(f), w, w), np.float32)
        for fi in np.unique(f):
            m = f == fi
            # same placement as preprocess.patches: pixel at offset w // 2 of its window
            x[m] = patches(self.padded[fi], r[m] + self.pad - w // 2, c[m] + self.pad - w // 2, w)
        if w != self.patch:
            x = np.stack([_resize_nearest(p, self.patch) for p in x])
        if self.relief and s != 1.0:
            x = scale_relief(x, s, self.pp.background)
        return torch.from_numpy(np.ascontiguousarray(x[:, None])), torch.from_numpy(y)


class FixedPatches(TorchDataset):
    """Validation patches: a fixed, seeded sample of edge pixels at their natural class mix."""

    def __init__(self, frames: Frames, pp: Preprocess, patch: int, n: int, batch_size: int, seed: int):
        src = PatchBatches(frames, pp, patch, batch_size, 1, seed, balanced=False)
        self.items = []
        for i in range(-(-n // batch_size)):
            src.epoch = 10_000 + i
            self.items.append(src[0])

    def __len__(self):
        return len(self.items)

    def __getitem__(self, i):
        return self.items[i]


def _inputs(x: np.ndarray, labels: np.ndarray, with_edges: bool) -> np.ndarray:
    ch = [x.astype(np.float32)]
    if with_edges:
        ch.append((labels > 0).astype(np.float32))
    return np.stack(ch)


class CropBatches(TorchDataset):
    """Random crops (crop x crop) centred near a random edge pixel of a random training frame,
    mirrored left-right at random (a mirrored hanging towel is a valid towel)."""

    def __init__(self, frames: Frames, pp: Preprocess, crop_size: int, batch_size: int, batches: int,
                 seed: int, with_edges: bool, flip: bool = True, scale=None, relabel_radius: float = 2.0,
                 relief: bool = False):
        self.fr, self.pp, self.cs, self.bs, self.n, self.seed = frames, pp, crop_size, batch_size, batches, seed
        self.relief = bool(relief)
        self.with_edges, self.flip, self.epoch = with_edges, flip, 0
        self.scale = None if scale is None else (float(scale[0]), float(scale[1]))
        self.relabel_radius = float(relabel_radius)
        self.edges = [np.argwhere(l > 0) for l in frames.labels]
        if not any(len(e) for e in self.edges):
            raise ValueError("the training frames hold no edge pixel")

    def __len__(self):
        return self.n

    def __getitem__(self, i):
        rng = np.random.default_rng([self.seed, self.epoch, i])
        xs, ys = [], []
        while len(xs) < self.bs:
            f = int(rng.integers(len(self.fr)))
            if not len(self.edges[f]):
                continue
            r, c = self.edges[f][rng.integers(len(self.edges[f]))] + rng.integers(-self.cs // 4, self.cs // 4 + 1, 2)
            s = 1.0 if self.scale is None else _log_uniform(rng, self.scale)
            w = self.cs if self.scale is None else max(16, int(round(self.cs / s)))
            box = (r - w // 2, r - w // 2 + w, c - w // 2, c - w // 2 + w)
            x = crop(self.fr.x[f], box, self.pp.background)
            y = crop(self.fr.labels[f], box, 0)
            if w != self.cs or (self.relief and s != 1.0):
                x = _resize_nearest(x.astype(np.float32), self.cs)
                if self.relief:
                    x = scale_relief(x, s, self.pp.background)
                y = relabel_edges(x, _resize_nearest(y, self.cs), self.pp, self.relabel_radius)
            if self.flip and rng.random() < 0.5:
                x, y = x[:, ::-1], y[:, ::-1]
            xs.append(_inputs(np.ascontiguousarray(x), np.ascontiguousarray(y), self.with_edges))
            ys.append(y.astype(np.int64))
        return torch.from_numpy(np.stack(xs)), torch.from_numpy(np.stack(ys))


class BoxFrames(TorchDataset):
    """Whole cloth boxes of frames (validation / evaluation), one frame per item. Returns the
    input, the training label map and the exact (scoring) label map."""

    def __init__(self, frames: Frames, pp: Preprocess, with_edges: bool):
        self.fr, self.pp, self.with_edges = frames, pp, with_edges

    def __len__(self):
        return len(self.fr)

    def __getitem__(self, f):
        x = self.fr.x[f].astype(np.float32)
        box = cloth_box(x, self.pp)
        xc, yc = crop(x, box, self.pp.background), crop(self.fr.labels[f], box, 0)
        ec = crop(self.fr.exact[f], box, 0)
        return (torch.from_numpy(_inputs(xc, yc, self.with_edges)),
                torch.from_numpy(yc.astype(np.int64)), torch.from_numpy(ec.astype(np.int64)))


class EdgeDataModule(pl.LightningDataModule):
    """mode = "patches" (local detector) or "crops" (global FCN, own model).

    extra_dirs: more datasets of the training towel (other generation seeds), for training only.
    Validation stays dataset_dir's own split, so a model trained on more configurations is scored
    on the same held-out frames as one trained without them."""

    def __init__(self, *, dataset_dir: str, mode: str, preprocess: dict, seed: int = 0,
                 val_fraction: float = 0.2, max_configurations: int | None = None,
                 max_views: int | None = None, train_configurations: int | None = None, patch: int = 50, crop: int = 160, batch_size: int = 64,
                 train_batches: int = 200, val_patches: int = 8192, val_frames: int = 16,
                 with_edges: bool = False, scale: list | None = None, relief: bool = False,
                 relabel_radius: float = 2.0, num_workers: int = 0, progress: bool = True,
                 extra_dirs=()):
        super().__init__()
        if mode not in ("patches", "crops"):
            raise ValueError(f"datamodule mode must be 'patches' or 'crops', got {mode!r}")
        self.dataset_dir, self.mode, self.pp = Path(dataset_dir), mode, Preprocess.from_dict(preprocess)
        self.kw = dict(seed=seed, val_fraction=val_fraction, max_configurations=max_configurations,
                       max_views=max_views, train_configurations=train_configurations, patch=patch, crop=crop, batch_size=batch_size,
                       train_batches=train_batches, val_patches=val_patches, val_frames=val_frames,
                       with_edges=with_edges, scale=scale, relief=relief, relabel_radius=relabel_radius,
                       num_workers=num_workers)
        self.extra_dirs = [Path(d) for d in (extra_dirs or [])]
        for d in self.extra_dirs:
            if not any(d.glob("cfg_*.npz")):
                raise FileNotFoundError(f"datamodule.extra_dirs: {d} holds no cfg_*.npz files (generate it with "
                                        "python -m clothsim.generate ... out=<it>)")
            if d.resolve() == self.dataset_dir.resolve():
                raise ValueError(f"datamodule.extra_dirs holds dataset_dir itself ({d}): its validation "
                                 "configurations would be trained on")
        self.progress = progress
        self.train_frames = self.val_frames = None

    def setup(self, stage=None):
        if self.train_frames is not None:
            return
        k = self.kw
        frames = load_frames(self.dataset_dir, self.pp, k["max_configurations"], k["max_views"], self.progress)
        self.train_frames, self.val_frames = split_by_configuration(frames, k["val_fraction"], k["seed"])
        if k["train_configurations"]:
            # dataset-size studies: fewer training configurations, the same validation ones
            keep = np.unique(self.train_frames.config)[: int(k["train_configurations"])]
            self.train_frames = self.train_frames.subset(np.flatnonzero(np.isin(self.train_frames.config, keep)))
        if self.extra_dirs:
            extra = [load_frames(d, self.pp, None, k["max_views"], self.progress) for d in self.extra_dirs]
            self.train_frames = Frames.concat([self.train_frames, *extra])
            log.info("extra_dirs: %d more training frames from %s", sum(len(e) for e in extra),
                     ", ".join(map(str, self.extra_dirs)))
        self.epsilon = edge_epsilon(self.train_frames.labels)
        lab = self.train_frames.labels
        n_p, n_n = int((lab == PHYSICAL).sum()), int((lab == NONPHYSICAL).sum())
        self.class_fractions = (n_n / (n_p + n_n), n_p / (n_p + n_n))   # (non-physical, physical)
        log.info("train %d frames / val %d frames (by configuration); epsilon = %.4f; physical share %.3f",
                 len(self.train_frames), len(self.val_frames), self.epsilon, self.class_fractions[1])
        vsel = np.linspace(0, len(self.val_frames) - 1, min(k["val_frames"], len(self.val_frames))).round().astype(int)
        self.val_box_frames = self.val_frames.subset(np.unique(vsel))
        if self.mode == "patches":
            self.train_ds = PatchBatches(self.train_frames, self.pp, k["patch"], k["batch_size"],
                                         k["train_batches"], k["seed"], scale=k["scale"], relief=k["relief"])
            self.val_ds = FixedPatches(self.val_frames, self.pp, k["patch"], k["val_patches"], 512, k["seed"])
        else:
            self.train_ds = CropBatches(self.train_frames, self.pp, k["crop"], k["batch_size"],
                                        k["train_batches"], k["seed"], k["with_edges"], scale=k["scale"],
                                        relief=k["relief"], relabel_radius=k["relabel_radius"])
            self.val_ds = BoxFrames(self.val_box_frames, self.pp, k["with_edges"])

    def set_epoch(self, epoch: int):
        self.train_ds.epoch = epoch

    def train_dataloader(self):
        return DataLoader(self.train_ds, batch_size=None, shuffle=False, num_workers=self.kw["num_workers"],
                          persistent_workers=False)

    def val_dataloader(self):
        if self.mode == "patches":
            return DataLoader(self.val_ds, batch_size=None)
        return DataLoader(self.val_ds, batch_size=1)
