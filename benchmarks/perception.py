"""Perception speed, measured side by side in one run on this machine.

    python benchmarks/perception.py [--local RUN] [--global RUN] [--own RUN] [--frames 10]

1. One 512x424 frame, all edge pixels: the paper's fused model (local on every V_d patch + global
   FCN) against the project's EdgeUNet, torch and onnxruntime, p50 / p90 over --frames frames.
2. The local detector evaluated densely (dilated, edgenet.models.DenseLocal) against batched 50x50
   patches on the same pixels: max |difference| of P(physical) and time.
3. Training throughput: patches/s (local), crops/s (global, own) for one optimiser step.
"""
from __future__ import annotations

import argparse
import time
from pathlib import Path

import numpy as np
import torch

ROOT = Path(__file__).resolve().parents[1]


def p(ts, q):
    return 1000 * float(np.percentile(ts, q))


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--local", default=str(ROOT / "outputs/runs/local_patch_scale"), help="train.py run dir")
    ap.add_argument("--global", dest="global_", default=str(ROOT / "outputs/runs/global_fcn"))
    ap.add_argument("--own", default=str(ROOT / "outputs/runs/edge_unet_scale"))
    ap.add_argument("--own-average", default=str(ROOT / "outputs/runs/edge_unet_pair/model.onnx"),
                    help="an averaged own-model ONNX (scripts/export_own_average.py), timed beside the rest if it exists")
    ap.add_argument("--dataset", default=str(ROOT / "data/paper_train_s0"))
    ap.add_argument("--frames", type=int, default=10)
    ap.add_argument("--threads", type=int, default=2)
    a = ap.parse_args()
    torch.set_num_threads(a.threads)
    from edgenet.frames import load_frames
    from edgenet.lit import load_checkpoint
    from edgenet.models import DenseLocal
    from edgenet.perception import Perception
    from edgenet.preprocess import cloth_box, crop, edges, pad_for_patches, patches
    from edgenet.runtime import OnnxPerception

    from omegaconf import OmegaConf

    from clothsim.configs import compose
    ev = OmegaConf.to_container(compose("evaluate", []), resolve=True)   # beta, threshold
    dirs = {"local_patch": Path(a.local), "global_fcn": Path(a.global_), "edge_unet": Path(a.own)}
    ck = {k: next((d / "checkpoints").glob("best-*.ckpt")) for k, d in dirs.items()}
    mods = {k: load_checkpoint(v) for k, v in ck.items()}
    pp = mods["edge_unet"].pp
    torch_p = Perception(pp, local=mods["local_patch"].net, global_=mods["global_fcn"].net, own=mods["edge_unet"].net,
                         beta=ev["beta"], threshold=ev["threshold"])
    onnx_p = OnnxPerception(local=dirs["local_patch"] / "model.onnx", global_=dirs["global_fcn"] / "model.onnx",
                            own=dirs["edge_unet"] / "model.onnx", threads=a.threads, beta=ev["beta"],
                            threshold=ev["threshold"])
    avg_p = None
    if Path(a.own_average).is_file():
        avg_p = OnnxPerception(own=a.own_average, threads=a.threads, beta=ev["beta"], threshold=ev["threshold"])
    fr = load_frames(a.dataset, pp, configurations=a.frames, views=1, progress=False)
    frames = [(fr.depth_mm[i].astype(np.float32) / 1000, float(fr.z_ee[i])) for i in range(len(fr))]
    n_edges = [int(edges(d, z, pp).sum()) for d, z in frames]
    print(f"{len(frames)} frames of {frames[0][0].shape[1]}x{frames[0][0].shape[0]}, edge pixels per frame: "
          f"median {int(np.median(n_edges))} (min {min(n_edges)}, max {max(n_edges)}); {a.threads} threads")

    print("\n0. ONNX export vs the Lightning model's networks on these frames: max |P_onnx - P_torch|")
    worst = {}
    for d, z in frames:
        _, pt = torch_p.probabilities(d, z)
        _, po = onnx_p.probabilities(d, z)
        for k in pt:
            worst[k] = max(worst.get(k, 0.0), float(np.abs(pt[k] - po[k]).max()))
    print("  " + ", ".join(f"{k} {v:.1e}" for k, v in worst.items()) + " (target <= 1e-4)")

    if avg_p is not None:   # the averaged export against its members' Lightning networks, averaged alike
        import json

        from edgenet.perception import prob_own_box
        meta = avg_p.sessions["own"][0].get_modelmeta().custom_metadata_map
        members = [load_checkpoint(c).net.eval() for c in json.loads(meta["members"])]
        flip = meta.get("flip") == "True"

        class MeanOfMembers(Perception):
            def _own(self, xb, vb):
                ps = [prob_own_box(n, xb, vb) for n in members]
                if flip:
                    ps += [prob_own_box(n, np.ascontiguousarray(xb[:, ::-1]), np.ascontiguousarray(vb[:, ::-1]))[:, ::-1]
                           for n in members]
                return np.mean(ps, 0)

        ref = MeanOfMembers(pp, own=members[0], beta=ev["beta"], threshold=ev["threshold"])
        worst_avg = max(float(np.abs(ref.probabilities(d, z, ("own",))[1]["own"]
                                     - avg_p.probabilities(d, z, ("own",))[1]["own"]).max()) for d, z in frames)
        print(f"  own averaged ({len(members)} members, flip {flip}) vs the mean of its members' networks "
              f"{worst_avg:.1e} (target <= 1e-4)")

    print("\n1. perception of one frame (all edge pixels), ms")
    res = {}
    for name, pipe in (("torch", torch_p), ("onnxruntime", onnx_p)):
        for method in ("fused", "own"):
            pipe.probabilities(*frames[0], (method,))           # warm-up
            ts = []
            for d, z in frames:
                t = time.perf_counter()
                pipe.probabilities(d, z, (method,))
                ts.append(time.perf_counter() - t)
            res[(name, method)] = p(ts, 50)
            print(f"  {name:12s} {method:6s} p50 {p(ts, 50):8.1f}  p90 {p(ts, 90):8.1f}")
    if avg_p is not None:
        avg_p.probabilities(*frames[0], ("own",))
        ts = []
        for d, z in frames:
            t = time.perf_counter()
            avg_p.probabilities(d, z, ("own",))
            ts.append(time.perf_counter() - t)
        res[("onnxruntime", "own_avg")] = p(ts, 50)
        print(f"  {'onnxruntime':12s} own averaged ({Path(a.own_average).parent.name}) p50 {p(ts, 50):8.1f}  p90 {p(ts, 90):8.1f}")
    for name in ("torch", "onnxruntime"):
        print(f"  {name}: fused / own = {res[(name, 'fused')] / res[(name, 'own')]:.1f}x")
    print(f"  own model onnxruntime p50 {res[('onnxruntime', 'own')]:.1f} ms (target <= 50 ms)")
    if avg_p is not None:
        r = res[("onnxruntime", "own_avg")]
        print(f"  own averaged onnxruntime p50 {r:.1f} ms (target <= 50 ms): averaged / own = "
              f"{r / res[('onnxruntime', 'own')]:.2f}x, fused / averaged = {res[('onnxruntime', 'fused')] / r:.1f}x")

    print("\n2. local detector: dense (dilated) vs batched patches, same pixels")
    net = mods["local_patch"].net.eval()
    dense = DenseLocal(net).eval()
    d, z = frames[0]
    from edgenet.preprocess import normalise
    x = normalise(d, z, pp)
    vd = edges(d, z, pp)
    box = cloth_box(x, pp)
    xb = crop(x, box, pp.background)
    r, c = np.nonzero(crop(vd.astype(np.uint8), box, 0))
    xp = pad_for_patches(xb, net.patch, pp.background)
    with torch.no_grad():
        t = time.perf_counter()
        pd = torch.softmax(dense(torch.from_numpy(xp)[None, None]), 1)[0, 1].numpy()[r, c]
        t_dense = time.perf_counter() - t
        t = time.perf_counter()
        pb = np.concatenate([torch.softmax(net(torch.from_numpy(np.ascontiguousarray(
            patches(xp, r[s:s + 1024], c[s:s + 1024], net.patch)[:, None]))), 1)[:, 1].numpy()
            for s in range(0, len(r), 1024)])
        t_batch = time.perf_counter() - t
    print(f"  {len(r)} edge pixels in a {xb.shape[1]}x{xb.shape[0]} box: max |dense - batched| = "
          f"{np.abs(pd - pb).max():.2e} (target <= 1e-4)")
    print(f"  dense over the whole box {1000 * t_dense:.0f} ms, batched patches {1000 * t_batch:.0f} ms "
          f"(batched / dense = {t_batch / t_dense:.2f}x)")

    print("\n3. training throughput (one optimiser step, forward + backward)")
    from edgenet import losses
    g = torch.Generator().manual_seed(0)
    for kind, shape, unit in (("local_patch", (128, 1, 50, 50), "patches"), ("global_fcn", (8, 1, 160, 160), "crops"),
                              ("edge_unet", (8, 2, 160, 160), "crops")):
        m = load_checkpoint(ck[kind]).train()
        opt = torch.optim.Adam(m.net.parameters(), 1e-4)
        xb = torch.rand(shape, generator=g)
        if kind == "local_patch":
            y = torch.randint(0, 2, (shape[0],), generator=g)
            step = lambda: losses.bce_loss(m.net(xb), y)
        elif kind == "global_fcn":
            y = torch.randint(0, 3, (shape[0], 160, 160), generator=g)
            step = lambda: losses.total_loss(*m.net(xb, side_outputs=True), y, 0.99, 1.0)
        else:
            y = torch.randint(0, 3, (shape[0], 160, 160), generator=g)
            step = lambda: losses.edge_ce_loss(m.net(xb), y, torch.ones(2))
        ts = []
        for i in range(6):
            t = time.perf_counter()
            opt.zero_grad()
            step().backward()
            opt.step()
            ts.append(time.perf_counter() - t)
        print(f"  {kind:12s} {shape[0] / np.median(ts[1:]):8.0f} {unit}/s (batch {shape[0]})")


if __name__ == "__main__":
    main()
