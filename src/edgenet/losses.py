"""Seed 003's losses: Eq. 1 (binary cross-entropy on the local net's physical probability; with
two softmax outputs it equals the 2-class cross-entropy used here), Eq. 2 (class-balanced
multi-label loss, epsilon = fraction of non-edge pixels) and Eq. 4 (output + lambda * the 9 side
outputs, Eq. 3)."""
from __future__ import annotations

import torch
import torch.nn.functional as F


def bce_loss(logits: torch.Tensor, target: torch.Tensor) -> torch.Tensor:
    """Eq. 1, mean over the batch. logits (N, 2), target (N,) 1 = physical."""
    return F.cross_entropy(logits, target.long())


def multilabel_loss(logits: torch.Tensor, target: torch.Tensor, epsilon: float) -> torch.Tensor:
    """Eq. 2 for K = 3 one-hot label images, summed over classes, averaged over pixels (the
    paper sums; the mean only rescales the learning rate and keeps losses comparable across crop
    sizes). logits (N, K, H, W), target (N, H, W) class ids."""
    K = logits.shape[1]
    y = F.one_hot(target.long(), K).permute(0, 3, 1, 2).to(logits.dtype)
    w = epsilon * y + (1.0 - epsilon) * (1.0 - y)
    return F.binary_cross_entropy_with_logits(logits, y, weight=w, reduction="sum") / y[:, 0].numel()


def total_loss(out: torch.Tensor, sides: list[torch.Tensor], target: torch.Tensor, epsilon: float,
               lam: float) -> torch.Tensor:
    """Eq. 4: ML(Y_out) + lambda * sum_i ML(Y_{w_i})."""
    sup = sum(multilabel_loss(s, target, epsilon) for s in sides)
    return multilabel_loss(out, target, epsilon) + lam * sup


def edge_ce_loss(logits: torch.Tensor, target: torch.Tensor, class_weights: torch.Tensor) -> torch.Tensor:
    """Own model: class-weighted 2-class cross-entropy over the edge pixels only (target 1 =
    physical, 2 = non-physical, 0 = not an edge pixel: ignored)."""
    t = torch.where(target == 1, 1, torch.where(target == 2, 0, -100)).long()
    if not (t >= 0).any():
        return logits.sum() * 0.0
    return F.cross_entropy(logits, t, weight=class_weights.to(logits.dtype), ignore_index=-100)
