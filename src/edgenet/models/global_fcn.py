"""Seed 003 Fig. 10: a fully convolutional encoder-decoder of residual blocks with skip connections
and deep supervision. The transcription gives no widths; ours: stages of (16, 32, 64, 128, 128)
channels, one residual block each, 5 encoder + 4 decoder stages = the paper's n = 9 side outputs.
Each side output is a 1x1 conv to K = 3 logits (physical, non-physical, background), upsampled to
the input; Y_out is a 1x1 conv over the 9 side outputs stacked (CASENet-style fusion)."""
from __future__ import annotations

import torch
from torch import nn
import torch.nn.functional as F


class ResBlock(nn.Module):
    def __init__(self, cin: int, cout: int, stride: int = 1):
        super().__init__()
        self.c1 = nn.Conv2d(cin, cout, 3, stride, 1, bias=False)
        self.b1 = nn.BatchNorm2d(cout)
        self.c2 = nn.Conv2d(cout, cout, 3, 1, 1, bias=False)
        self.b2 = nn.BatchNorm2d(cout)
        self.skip = (nn.Identity() if cin == cout and stride == 1 else
                     nn.Sequential(nn.Conv2d(cin, cout, 1, stride, bias=False), nn.BatchNorm2d(cout)))

    def forward(self, x):
        h = F.relu(self.b1(self.c1(x)))
        return F.relu(self.b2(self.c2(h)) + self.skip(x))


class GlobalFCN(nn.Module):
    def __init__(self, *, in_channels: int = 1, widths=(16, 32, 64, 128, 128), classes: int = 3):
        super().__init__()
        self.widths = tuple(widths)
        self.enc = nn.ModuleList()
        c = in_channels
        for i, w in enumerate(self.widths):
            self.enc.append(ResBlock(c, w, 1 if i == 0 else 2))
            c = w
        self.dec = nn.ModuleList()
        for w in reversed(self.widths[:-1]):
            self.dec.append(ResBlock(c + w, w))
            c = w
        self.side = nn.ModuleList(nn.Conv2d(w, classes, 1) for w in self.widths + tuple(reversed(self.widths[:-1])))
        self.fuse = nn.Conv2d(classes * len(self.side), classes, 1)
        self.multiple = 2 ** (len(self.widths) - 1)

    @property
    def n_side(self) -> int:
        return len(self.side)

    def forward(self, x: torch.Tensor, side_outputs: bool = False):
        """(N, 1, H, W) -> (N, 3, H, W) logits of Y_out; with side_outputs, also the list of the 9
        side-output logits at full size (for the deep-supervision loss)."""
        H, W = x.shape[-2:]
        if not torch.jit.is_tracing() and (H % self.multiple or W % self.multiple):
            raise ValueError(f"input height and width must be multiples of {self.multiple}, got {H}x{W}")
        feats, sides = [], []
        for blk in self.enc:
            x = blk(x)
            feats.append(x)
        enc = list(feats)
        for i, blk in enumerate(self.dec):
            skip = enc[-2 - i]
            x = F.interpolate(x, size=skip.shape[-2:], mode="bilinear", align_corners=False)
            x = blk(torch.cat([x, skip], 1))
            feats.append(x)
        for f, head in zip(feats, self.side):
            s = head(f)
            sides.append(s if s.shape[-2:] == (H, W) else
                         F.interpolate(s, size=(H, W), mode="bilinear", align_corners=False))
        out = self.fuse(torch.cat(sides, 1))
        return (out, sides) if side_outputs else out


def global_fcn(*, widths=(16, 32, 64, 128, 128), in_channels: int = 1) -> GlobalFCN:
    return GlobalFCN(in_channels=in_channels, widths=tuple(widths))
