"""Test-time batch-norm adaptation (AdaBN) of the own edge model, scored as Table 3 scores it.

The checkpoint (train.py model=edge_unet) is exported twice, as it is and with its BatchNorm
statistics re-estimated on one set's frames (edgenet.adapt.adapt_batchnorm over the own net's
inputs, the normalised cloth box and V_d as the runtime builds them, one frame per batch), and both
exports score another set's edge pixels against the exact labels with onnxruntime. The adaptation
frames' labels are never read: only their depth and Z_EE.

    python scripts/adabn_edges.py --checkpoint RUN/checkpoints/best-16.ckpt \\
        --task b data/test30_b_s1000 data/adapt_b_s7100 [--task ...] [--pool NAME TASK ...] \\
        [--validation-task train data/adapt_train_s7100] [--export-dir DIR] [overrides ...]

A set is DATASET or DATASET:a:b (configurations a..b-1). --validation-task scores the 64 training-
towel validation frames that choose beta (evaluate.py's), adapting on the set given. The difference's
95 % interval resamples whole configurations (edgenet.evaluation.configuration_bootstrap).
"""
from __future__ import annotations

import argparse
import sys
import tempfile
from pathlib import Path

import numpy as np

import unfolding  # noqa: F401  (import-order guard: edgenet before mujoco)
from edgenet.evaluation import (configuration_bootstrap, configuration_counts, configuration_range,
                                frame_probabilities, score_methods, script_pipeline, validation_frames)
from edgenet.frames import load_frames


def set_frames(spec: str, pp):
    """'DATASET' or 'DATASET:a:b' -> Frames of those configurations; a bad spec ends the script."""
    try:
        root, idx = configuration_range(spec)
    except ValueError as e:
        raise SystemExit(str(e)) from None
    fr = load_frames(root, pp, progress=False)
    return fr.subset(np.flatnonzero(np.isin(fr.config, idx)))


def own_inputs(onnx_path, frames, cfg):
    """The own net's (1, 2, h, w) inputs on each frame, as OnnxPerception builds them."""
    import torch

    from edgenet.runtime import OnnxPerception

    seen = []

    class Tap(OnnxPerception):
        def _own(self, xb, vb):
            seen.append(torch.from_numpy(np.stack([xb, vb]).astype(np.float32)[None]))
            return np.zeros(xb.shape, np.float32)

    tap = Tap(own=onnx_path, beta=cfg.beta, threshold=cfg.threshold, threads=cfg.threads)
    for i in range(len(frames)):
        tap.probabilities(frames.depth_mm[i].astype(np.float32) / 1000.0, float(frames.z_ee[i]), ("own",))
    return seen


def compare(cfg, base_onnx, adapted_onnx, frames, name: str, resamples: int) -> dict:
    from edgenet.runtime import OnnxPerception

    pipes = {k: OnnxPerception(own=p, beta=cfg.beta, threshold=cfg.threshold, threads=cfg.threads)
             for k, p in (("unadapted", base_onnx), ("adapted", adapted_onnx))}
    runs = {k: frame_probabilities(p, frames, ("own",), desc=f"{name} {k}") for k, p in pipes.items()}
    per_frame = [(ex, lab, {"unadapted": pu["own"], "adapted": pa["own"]})
                 for (ex, lab, pu), (_, _, pa) in zip(runs["unadapted"], runs["adapted"])]
    acc = score_methods(per_frame, cfg.threshold, truth="exact")
    ids, counts = configuration_counts(per_frame, frames.config, cfg.threshold, truth="exact")
    return {"acc": {k: v["accuracy"] for k, v in acc.items()}, "counts": counts, "ids": ids, "frames": len(frames),
            "resamples": resamples}


def report(name: str, r: dict, seed: int = 0) -> None:
    ci, diff = configuration_bootstrap(r["counts"], r["resamples"], seed, pairs=(("adapted", "unadapted"),))
    u, a = 100 * r["acc"]["unadapted"], 100 * r["acc"]["adapted"]
    lo, hi = (100 * v for v in diff[("adapted", "unadapted")])
    print(f"{name}: {r['frames']} frames, {len(r['ids'])} configurations, edge pixels right (exact labels): "
          f"unadapted {u:.2f} %, adapted {a:.2f} %, difference {a - u:+.2f} [{lo:+.2f}, {hi:+.2f}] points")
    sys.stdout.flush()


def pooled(rs: list) -> dict:
    counts = {k: tuple(np.concatenate([r["counts"][k][j] for r in rs]) for j in (0, 1)) for k in rs[0]["counts"]}
    acc = {k: counts[k][0].sum() / counts[k][1].sum() for k in counts}
    return {"acc": acc, "counts": counts, "ids": np.arange(len(counts["adapted"][0])),
            "frames": sum(r["frames"] for r in rs), "resamples": rs[0]["resamples"]}


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--checkpoint", required=True, help="an own-model (edge_unet) checkpoint")
    ap.add_argument("--task", nargs=3, action="append", default=[], metavar=("NAME", "SCORE", "ADAPT"))
    ap.add_argument("--validation-task", nargs=2, metavar=("NAME", "ADAPT"), default=None,
                    help="score the training towel's validation frames, adapting on ADAPT")
    ap.add_argument("--pool", nargs="+", action="append", default=[], metavar=("NAME", "TASK"))
    ap.add_argument("--bootstrap", type=int, default=2000)
    ap.add_argument("--export-dir", default=None, help="keep the exports here (default: a temporary folder)")
    ap.add_argument("overrides", nargs="*", help="evaluate-config overrides (threads=...)")
    a = ap.parse_args(argv)
    if not a.task and not a.validation_task:
        ap.error("give at least one --task or --validation-task")
    names = [t[0] for t in a.task] + ([a.validation_task[0]] if a.validation_task else [])
    if len(set(names)) != len(names):
        ap.error(f"task names must differ, got {names}")
    for p in a.pool:
        if len(p) < 2 or any(t not in names for t in p[1:]):
            ap.error(f"--pool {' '.join(p)}: expected a name and tasks among {names}")
    import torch

    from edgenet.adapt import adapt_batchnorm
    from edgenet.export import export_module
    from edgenet.lit import load_checkpoint

    try:
        module = load_checkpoint(a.checkpoint)
    except (FileNotFoundError, ValueError) as e:
        raise SystemExit(f"--checkpoint: {e} (expected an own-model, edge_unet, checkpoint)")
    if module.kind != "edge_unet":
        raise SystemExit(f"{a.checkpoint} is a {module.kind} checkpoint; AdaBN here is for the own model (edge_unet)")
    torch.set_num_threads(2)
    out = Path(a.export_dir) if a.export_dir else Path(tempfile.mkdtemp(prefix="adabn_edges_"))
    base = export_module(module, out / "unadapted.onnx")
    cfg, pipe, _ = script_pipeline(["models.local=null", "models.global=null", f"models.own={base}",
                                    *a.overrides])
    tasks = [(n, s, ad) for n, s, ad in a.task]
    if a.validation_task:
        tasks.insert(0, (a.validation_task[0], None, a.validation_task[1]))
    res = {}
    net = module.net.eval()
    for name, score, adapt in tasks:
        frames = validation_frames(cfg, pipe.pp) if score is None else set_frames(score, pipe.pp)
        inputs = own_inputs(base, set_frames(adapt, pipe.pp), cfg)
        saved, module.net = module.net, adapt_batchnorm(net, inputs)
        try:
            adapted = export_module(module, out / f"{name}_adapted.onnx")
        finally:
            module.net = saved
        res[name] = compare(cfg, base, adapted, frames, name, a.bootstrap)
        report(f"{name} (score {score or 'validation frames'}, adapt on {adapt}, {len(inputs)} frames)", res[name])
    for p in a.pool:
        report(f"pooled {p[0]} ({', '.join(p[1:])})", pooled([res[t] for t in p[1:]]))
    print(f"exports in {out}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
