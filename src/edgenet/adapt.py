"""Test-time batch-norm adaptation (AdaBN, Li et al. 2016): a trained net's BatchNorm statistics
re-estimated on unlabelled inputs of a new domain (frames of a cloth it was not trained on), with
no labels and no gradient step. Works on the PyTorch module; an exported ONNX has its BatchNorms
folded into the convolutions, so adapt first, then export."""
from __future__ import annotations

import copy
from typing import Iterable

import numpy as np
import torch
from torch import nn


def batchnorms(net: nn.Module) -> list[nn.modules.batchnorm._BatchNorm]:
    return [m for m in net.modules() if isinstance(m, nn.modules.batchnorm._BatchNorm)]


@torch.no_grad()
def adapt_batchnorm(net: nn.Module, batches: Iterable[torch.Tensor]) -> nn.Module:
    """A copy of net (eval mode) whose BatchNorm running mean and variance are re-estimated over
    `batches` (each an (N, C, ...) input tensor), everything else unchanged.

    As in AdaBN, the pass runs the BatchNorm layers in training mode (each normalises with its
    batch's statistics) and every other layer in eval mode (dropout off). Each layer's estimate is
    the average of its batches' means and (unbiased) variances weighted by their values per
    channel (N x H x W), so batches of unequal size or images of unequal area count by their size."""
    out = copy.deepcopy(net).eval()
    bns = batchnorms(out)
    if not bns:
        raise ValueError(f"{type(net).__name__} has no BatchNorm layer to adapt")
    momenta = [m.momentum for m in bns]
    seen = {}
    hooks = []
    for m in bns:
        m.reset_running_stats()
        m.train()

        def weigh(mod, args):
            # running <- (1 - w) running + w batch, w = this batch's share of the values so far
            k = args[0].numel() // args[0].shape[1]
            seen[mod] = seen.get(mod, 0) + k
            mod.momentum = k / seen[mod]
        hooks.append(m.register_forward_pre_hook(weigh))
    n = 0
    try:
        for x in batches:
            if not isinstance(x, torch.Tensor) or x.ndim < 2 or x.numel() // max(x.shape[1], 1) < 2:
                # a BatchNorm in training mode needs two values per channel: N >= 2, or an image
                raise ValueError(f"adaptation batches must be (N, C, ...) tensors with at least 2 values per "
                                 f"channel (N >= 2 or an image), got {getattr(x, 'shape', type(x).__name__)}")
            out(x)
            n += len(x)
    finally:
        for h in hooks:
            h.remove()
    if n == 0:
        raise ValueError("no adaptation inputs: nothing to estimate the BatchNorm statistics from")
    for m, mo in zip(bns, momenta):
        m.momentum = mo
        m.eval()
    return out


def em_priors(probs, source, *, tol: float = 1e-6, max_iter: int = 1000):
    """(target priors (K,), iterations): the class priors of unlabelled inputs whose classifier
    probabilities are probs (N, K), the classifier's own priors being source (K,), by EM (Saerens,
    Latinne and Decaestecker 2002): posteriors reweighted by target / source, target = their mean,
    repeated until it moves by less than tol. Corrects a classifier for a change in how often each
    class occurs, with no labels."""
    p = np.asarray(probs, float)
    s = np.asarray(source, float)
    if p.ndim != 2 or len(p) == 0 or s.shape != (p.shape[1],):
        raise ValueError(f"em_priors: expected probs (N >= 1, K) and source (K,), got {p.shape} and {s.shape}")
    if not np.isfinite(p).all() or (p < 0).any() or not np.allclose(p.sum(1), 1, atol=1e-3):
        raise ValueError("em_priors: probs must be finite, non-negative rows that sum to 1")
    if (s <= 0).any() or abs(s.sum() - 1) > 1e-3:
        raise ValueError(f"em_priors: source priors must be positive and sum to 1, got {s.tolist()}")
    t = s.copy()
    for it in range(1, int(max_iter) + 1):
        new = reweight(p, s, t).mean(0)
        if np.abs(new - t).max() < tol:
            return new, it
        t = new
    return t, int(max_iter)


def reweight(probs, source, target):
    """probs (N, K) read under other class priors: p(y|x) target(y) / source(y), renormalised."""
    q = np.asarray(probs, float) * (np.asarray(target, float) / np.asarray(source, float))
    return q / np.maximum(q.sum(1, keepdims=True), 1e-300)
