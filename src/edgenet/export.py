"""Export trained networks to ONNX for the controller. Each graph outputs P(physical) directly
(softmax / Eq. 5's normalised global score inside the graph) and carries its preprocessing in
the model's metadata, so edgenet.runtime needs neither torch nor this training code."""
from __future__ import annotations

import json
import os
import tempfile
from pathlib import Path

import torch
from torch import nn

from clothsim.dataset import usual_mode

from .perception import global_physical

FORMAT = "edgenet-onnx/1"


class _LocalProb(nn.Module):
    def __init__(self, net):
        super().__init__()
        self.net = net

    def forward(self, patches):
        return torch.softmax(self.net(patches), 1)[:, 1]


class _GlobalProb(nn.Module):
    def __init__(self, net):
        super().__init__()
        self.net = net

    def forward(self, x):
        return global_physical(self.net(x))


class _OwnProb(_GlobalProb):
    def forward(self, x):
        return torch.softmax(self.net(x), 1)[:, 1]


class _OwnMean(nn.Module):
    """The mean P(physical) of several own-model nets, each also read on the mirrored frame when
    flip is set (training crops are mirrored at random, so every net is trained for both)."""

    def __init__(self, nets, flip: bool):
        super().__init__()
        self.nets, self.flip = nn.ModuleList(nets), bool(flip)

    def forward(self, x):
        ps = [torch.softmax(n(x), 1)[:, 1] for n in self.nets]
        if self.flip:
            xm = torch.flip(x, dims=[3])
            ps += [torch.flip(torch.softmax(n(xm), 1)[:, 1], dims=[2]) for n in self.nets]
        return torch.stack(ps).mean(0)


def export_own_average(checkpoints, path, *, flip: bool, opset: int = 17) -> Path:
    """One own-model ONNX (kind edge_unet, read by the runtime like any own model) whose output is
    the mean P(physical) of the checkpoints' nets and, with flip, of their readings of the
    mirrored frame. The members must share the preprocessing and the input multiple."""
    from .lit import load_checkpoint

    checkpoints = [Path(c) for c in checkpoints]
    if not checkpoints or (len(checkpoints) == 1 and not flip):
        raise ValueError("give at least 2 edge_unet checkpoints, or 1 with flip=True "
                         f"(got {len(checkpoints)}, flip={flip})")
    mods = [load_checkpoint(c) for c in checkpoints]
    for c, m in zip(checkpoints, mods):
        if m.kind != "edge_unet":
            raise ValueError(f"{c} holds a {m.kind!r} model; only edge_unet (own) checkpoints average")
    pp, mult = mods[0].pp.to_dict(), mods[0].net.multiple
    for c, m in zip(checkpoints[1:], mods[1:]):
        if m.pp.to_dict() != pp or m.net.multiple != mult:
            raise ValueError(f"{c} was trained with other preprocessing or input multiple than {checkpoints[0]}")
    meta = {**_meta(mods[0]), "members": json.dumps([str(c) for c in checkpoints]), "flip": str(bool(flip))}
    return write_onnx(_OwnMean([m.net.eval() for m in mods], flip), torch.zeros(1, 2, 2 * mult, 3 * mult),
                      path, "x", _IMAGE_AXES, meta, opset)


_IMAGE_AXES = {"x": {2: "h", 3: "w"}, "prob": {1: "h", 2: "w"}}   # the FCNs' input and output sizes vary


def _meta(module) -> dict:
    """The runtime's metadata for an exported module: format, kind, preprocessing, patch and input multiple."""
    net = module.net
    return {"format": FORMAT, "kind": module.kind, "preprocess": json.dumps(module.pp.to_dict()),
            "patch": str(getattr(net, "patch", 0)), "multiple": str(getattr(net, "multiple", 1))}


def export_module(module, path, opset: int = 17) -> Path:
    """Write module (an edgenet LightningModule, eval mode) to path atomically; check the graph."""
    kind = module.kind
    net = module.net.eval()
    if kind == "local_patch":
        wrap, dummy, names = _LocalProb(net), torch.zeros(4, 1, net.patch, net.patch), {"patches": {0: "n"}, "prob": {0: "n"}}
        inp = "patches"
    else:
        ch = 1 if kind == "global_fcn" else 2
        wrap = _GlobalProb(net) if kind == "global_fcn" else _OwnProb(net)
        dummy = torch.zeros(1, ch, 2 * net.multiple, 3 * net.multiple)
        names = _IMAGE_AXES
        inp = "x"
    return write_onnx(wrap, dummy, path, inp, names, _meta(module), opset)


def write_onnx(wrap: nn.Module, dummy, path, input_name: str, dynamic_axes: dict, meta: dict,
               opset: int = 17, output_names=("prob",)) -> Path:
    """Export wrap (eval mode) with its outputs named output_names, add the metadata, check the graph,
    and write it to path atomically (temp file, then rename)."""
    import onnx

    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=path.name + ".", suffix=".tmp")
    os.close(fd)
    try:
        torch.onnx.export(wrap.eval(), (dummy,), tmp, input_names=[input_name], output_names=list(output_names),
                          dynamic_axes=dynamic_axes, opset_version=opset, dynamo=False)
        m = onnx.load(tmp)
        for k, v in meta.items():
            p = m.metadata_props.add()
            p.key, p.value = k, v
        onnx.checker.check_model(m, full_check=True)
        onnx.save(m, tmp)
        usual_mode(tmp)
        os.replace(tmp, path)
    finally:
        if os.path.exists(tmp):
            os.unlink(tmp)
    return path


def export_checkpoint(ckpt, path) -> Path:
    from .lit import load_checkpoint

    return export_module(load_checkpoint(ckpt), path)
