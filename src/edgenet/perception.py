"""Inference with the torch networks: the paper's local, global and fused (Eq. 5) classifiers and
the project's own model, all returning P(physical) on the pixels of V_d."""
from __future__ import annotations

import numpy as np
import torch

from .pipeline import EdgePipeline, check_fusion
from .preprocess import Preprocess, pad_for_patches, patches


@torch.no_grad()
def prob_local(net, x: np.ndarray, rows: np.ndarray, cols: np.ndarray, background: float,
               batch: int = 1024) -> np.ndarray:
    """Seed 003's local detector on the 50 x 50 patch h(p) of every listed pixel."""
    net.eval()
    P = net.patch
    xp = pad_for_patches(x.astype(np.float32), P, background)
    out = np.empty(len(rows), np.float32)
    for s in range(0, len(rows), batch):
        h = torch.from_numpy(np.ascontiguousarray(patches(xp, rows[s:s + batch], cols[s:s + batch], P)[:, None]))
        out[s:s + batch] = torch.softmax(net(h), 1)[:, 1].numpy()
    return out


def global_physical(logits: torch.Tensor) -> torch.Tensor:
    """Global net's physical score normalised over the two edge classes (Eq. 5's P_global)."""
    s = torch.sigmoid(logits)
    return s[:, 1] / (s[:, 1] + s[:, 2] + 1e-12)


@torch.no_grad()
def prob_global_box(net, x_box: np.ndarray) -> np.ndarray:
    net.eval()
    return global_physical(net(torch.from_numpy(np.ascontiguousarray(x_box[None, None], np.float32))))[0].numpy()


@torch.no_grad()
def prob_own_box(net, x_box: np.ndarray, vd_box: np.ndarray) -> np.ndarray:
    net.eval()
    inp = torch.from_numpy(np.stack([x_box, vd_box]).astype(np.float32)[None])
    return torch.softmax(net(inp), 1)[0, 1].numpy()


class Perception(EdgePipeline):
    """Trained torch networks behind the shared pipeline (edgenet.runtime is the ONNX twin).
    Any of local / global_ / own may be None."""

    def __init__(self, pp: Preprocess, *, local=None, global_=None, own=None, beta: float,
                 threshold: float):
        self.pp, self.local, self.global_, self.own = pp, local, global_, own
        self.beta, self.threshold = check_fusion(beta, threshold)
        self.available = tuple(n for n, m in (("local", local), ("global", global_), ("own", own)) if m is not None)
        for n in (local, global_, own):
            if n is not None:
                n.eval()

    def _local(self, x, rows, cols):
        return prob_local(self.local, x, rows, cols, self.pp.background)

    def _global(self, xb):
        return prob_global_box(self.global_, xb)

    def _own(self, xb, vb):
        return prob_own_box(self.own, xb, vb)

    @classmethod
    def from_checkpoints(cls, *, local=None, global_=None, own=None, beta: float, threshold: float) -> "Perception":
        """beta and threshold have no default: they are the caller's config (evaluate.yaml)."""
        from .lit import load_checkpoint

        mods = {k: load_checkpoint(p) for k, p in (("local", local), ("global_", global_), ("own", own)) if p}
        if not mods:
            raise ValueError("give at least one checkpoint (local=, global_=, own=)")
        pps = {repr(m.pp) for m in mods.values()}
        if len(pps) > 1:
            raise ValueError(f"checkpoints were trained with different preprocessing: {sorted(pps)}")
        pp = next(iter(mods.values())).pp
        return cls(pp, beta=beta, threshold=threshold, **{k: m.net for k, m in mods.items()})
