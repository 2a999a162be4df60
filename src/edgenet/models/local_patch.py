"""Seed 003 Fig. 9: the local detector on a 50 x 50 depth patch, and the same weights evaluated
densely over a whole image (pooling without stride, later layers dilated: "a trous"), which gives
every pixel's patch output in one pass."""
from __future__ import annotations

import torch
from torch import nn
import torch.nn.functional as F


class LocalPatchNet(nn.Module):
    def __init__(self, *, patch: int = 50, widths=(32, 64, 128), hidden: int = 500, classes: int = 2):
        super().__init__()
        self.patch = patch
        layers, c, s = [], 1, patch
        for w in widths:
            layers += [nn.Conv2d(c, w, 3), nn.BatchNorm2d(w), nn.MaxPool2d(2), nn.ReLU(inplace=True)]
            c, s = w, (s - 2) // 2
        if s < 1:
            raise ValueError(f"patch {patch} is too small for {len(widths)} conv/pool blocks")
        self.features = nn.Sequential(*layers)
        self.flat = c * s * s               # 128 * 4 * 4 = 2048 for a 50 x 50 patch
        self.side = s
        self.fc = nn.Linear(self.flat, hidden)
        self.out = nn.Linear(hidden, classes)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        """(N, 1, patch, patch) -> (N, 2) logits (index 1 = physical)."""
        if not torch.jit.is_tracing() and (x.shape[-2:] != (self.patch, self.patch)):
            raise ValueError(f"patches must be {self.patch}x{self.patch}, got {tuple(x.shape[-2:])}")
        h = self.features(x).flatten(1)
        return self.out(F.relu(self.fc(h)))


class DenseLocal(nn.Module):
    """LocalPatchNet's weights over a whole padded image: output[i, j] equals the patch net on the
    patch whose top-left corner is (i, j). Shares (does not copy) the parameters."""

    def __init__(self, net: LocalPatchNet):
        super().__init__()
        self.net = net

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        """(N, 1, H, W) padded image -> (N, 2, H - patch + 1, W - patch + 1) logits."""
        H, W = x.shape[-2:]
        d = 1
        blocks = list(self.net.features)
        for i in range(0, len(blocks), 4):
            conv, bn = blocks[i], blocks[i + 1]
            x = F.conv2d(x, conv.weight, conv.bias, dilation=d)
            x = bn(x)
            x = F.max_pool2d(x, 2, stride=1, dilation=d)
            x = F.relu(x)
            d *= 2
        s, c = self.net.side, self.net.flat // (self.net.side ** 2)
        w = self.net.fc.weight.view(-1, c, s, s)
        x = F.relu(F.conv2d(x, w, self.net.fc.bias, dilation=d))
        x = F.conv2d(x, self.net.out.weight[:, :, None, None], self.net.out.bias)
        # Fig. 9's floor pooling never reads the last rows / columns of a 50 x 50 patch (its
        # receptive field is 46 x 46), so the dense map is longer by that much: keep one output
        # per whole patch position
        P = self.net.patch
        return x[..., : H - P + 1, : W - P + 1]


def local_patch(*, patch: int = 50, widths=(32, 64, 128), hidden: int = 500) -> LocalPatchNet:
    return LocalPatchNet(patch=patch, widths=tuple(widths), hidden=hidden)
