"""The project's own model: one light encoder-decoder pass over the cloth's box that labels every
edge pixel at once. It sees the normalised depth and V_d itself (so it knows where the edges are),
downsamples early (stride-2 stem) to stay within a robot loop's budget on a CPU, and is trained
only on edge pixels (2 classes), which is all the planner reads."""
from __future__ import annotations

import torch
from torch import nn
import torch.nn.functional as F


def conv_bn(cin, cout, stride=1, dilation=1):
    return nn.Sequential(nn.Conv2d(cin, cout, 3, stride, dilation, dilation=dilation, bias=False),
                         nn.BatchNorm2d(cout), nn.ReLU(inplace=True))


class EdgeUNet(nn.Module):
    def __init__(self, *, widths=(16, 32, 64, 96), context_dilations=(2, 4), classes: int = 2):
        super().__init__()
        w = tuple(widths)
        self.stem = conv_bn(2, w[0])                    # full resolution, cheap
        self.down = nn.ModuleList()
        c = w[0]
        for cw in w[1:]:
            self.down.append(nn.Sequential(conv_bn(c, cw, stride=2), conv_bn(cw, cw)))
            c = cw
        self.context = nn.Sequential(*[conv_bn(c, c, dilation=d) for d in context_dilations])
        self.up = nn.ModuleList()
        for cw in reversed(w[:-1]):
            self.up.append(conv_bn(c + cw, cw))
            c = cw
        self.head = nn.Conv2d(c, classes, 1)
        self.multiple = 2 ** (len(w) - 1)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        """(N, 2, H, W) [normalised depth, V_d] -> (N, 2, H, W) logits (index 1 = physical)."""
        H, W = x.shape[-2:]
        if not torch.jit.is_tracing() and (H % self.multiple or W % self.multiple):
            raise ValueError(f"input height and width must be multiples of {self.multiple}, got {H}x{W}")
        skips = [self.stem(x)]
        h = skips[0]
        for blk in self.down:
            h = blk(h)
            skips.append(h)
        h = self.context(h)
        for i, blk in enumerate(self.up):
            s = skips[-2 - i]
            h = F.interpolate(h, size=s.shape[-2:], mode="bilinear", align_corners=False)
            h = blk(torch.cat([h, s], 1))
        return self.head(h)


def edge_unet(*, widths=(16, 32, 64, 96), context_dilations=(2, 4)) -> EdgeUNet:
    return EdgeUNet(widths=tuple(widths), context_dilations=tuple(context_dilations))
