"""World datasets as network-ready arrays: normalised depth, V_d and label maps per frame, split by
configuration (never by view: views of one configuration are near-duplicates)."""
from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np
from tqdm import tqdm

from clothsim.dataset import Dataset, distinct_configurations

from .preprocess import Preprocess, normalise

BACKGROUND, PHYSICAL, NONPHYSICAL = 0, 1, 2


@dataclass
class Frames:
    x: np.ndarray          # (F, H, W) float16 network input
    labels: np.ndarray     # (F, H, W) uint8 class map used for training (painted hem)
    exact: np.ndarray      # (F, H, W) uint8 class map for scoring (mesh border)
    config: np.ndarray     # (F,) configuration index within its dataset
    seeds: np.ndarray      # (F,) configuration seed (for disjointness checks)
    depth_mm: np.ndarray   # (F, H, W) uint16 raw frames (inference from scratch, export checks)
    z_ee: np.ndarray       # (F,)

    def __len__(self):
        return len(self.x)

    def subset(self, idx) -> "Frames":
        idx = np.asarray(idx)
        return Frames(**{k: getattr(self, k)[idx] for k in self.__dataclass_fields__})

    @staticmethod
    def concat(parts: list["Frames"]) -> "Frames":
        """Frames of several datasets in one; each part's configuration indices are offset by
        CONFIG_OFFSET x its position, so configurations of different datasets stay distinct."""
        out = {k: np.concatenate([getattr(p, k) for p in parts]) for k in Frames.__dataclass_fields__}
        out["config"] = distinct_configurations([p.config for p in parts])
        return Frames(**out)


def load_frames(root, pp: Preprocess, configurations=None, views=None, progress: bool = True) -> Frames:
    """Read a generated dataset. `configurations` / `views`: optional caps (first n)."""
    ds = Dataset(Path(root))
    n = len(ds) if configurations is None else min(len(ds), int(configurations))
    if n == 0:
        raise ValueError(f"dataset {root} holds no configuration files")
    out = {k: [] for k in Frames.__dataclass_fields__}
    for i in tqdm(range(n), desc=f"loading {Path(root).name}", disable=not progress, leave=False):
        c = ds.configuration(i)
        V = c["depth_mm"].shape[0] if views is None else min(int(views), c["depth_mm"].shape[0])
        seed = int(c["meta"].get("seed", -1))
        for v in range(V):
            d = c["depth"][v]
            out["x"].append(normalise(d, float(c["z_ee"][v]), pp).astype(np.float16))
            out["labels"].append(c["labels"][v])
            out["exact"].append(c["labels_exact"][v])
            out["config"].append(i)
            out["seeds"].append(seed)
            out["depth_mm"].append(c["depth_mm"][v])
            out["z_ee"].append(float(c["z_ee"][v]))
    return Frames(**{k: np.stack(v) if k in ("x", "labels", "exact", "depth_mm") else np.asarray(v)
                     for k, v in out.items()})


def split_by_configuration(frames: Frames, val_fraction: float, seed: int) -> tuple[Frames, Frames]:
    cfgs = np.unique(frames.config)
    if len(cfgs) < 2:
        raise ValueError(f"need at least 2 configurations to split train/val, got {len(cfgs)}")
    rng = np.random.default_rng(seed)
    n_val = min(len(cfgs) - 1, max(1, int(round(val_fraction * len(cfgs)))))
    val = set(rng.choice(cfgs, n_val, replace=False).tolist())
    is_val = np.array([c in val for c in frames.config])
    return frames.subset(np.flatnonzero(~is_val)), frames.subset(np.flatnonzero(is_val))


def edge_epsilon(labels: np.ndarray) -> float:
    """Seed 003's epsilon: the fraction of non-edge pixels, measured on the training labels."""
    return float((labels == BACKGROUND).mean())
