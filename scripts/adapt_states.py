"""Test-time adaptation of the corner-state classifier to a new cloth, scored on stored views.

Each checkpoint (train.py model=corner_state) is adapted on the lateral windows of one set of frames
and scored, adapted and as it was, on the lateral points of another set, both in PyTorch on the same
windows. --method adabn (default): its BatchNorm statistics re-estimated on the adaptation windows
(edgenet.adapt.adapt_batchnorm, nothing else changes). --method prior: its class priors re-estimated
on them by EM (edgenet.adapt.em_priors), the source priors being its mean probabilities on the
--source-set windows, and the scored windows read under those priors (edgenet.adapt.reweight).
The windows are the planner's: the own edge model's edges (--own) and corners.analyse with the
presenting hand's pixel (unfolding.views.ViewReader). The adaptation and source frames' labels and
states are never read: only their depth, Z_EE and gripper pose, as a robot would see a new cloth.

    python scripts/adapt_states.py --checkpoint RUN/checkpoints/best-18.ckpt [--checkpoint ...] \\
        --own models/own.onnx --task b data/test30_b_s1000 data/adapt_b_s7100 \\
        [--task soft_a data/soft_train_y2e5_s11:4:8 data/soft_train_y2e5_s11:0:4 ...] \\
        [--pool soft soft_a soft_b] [--method prior --source-set data/adapt_train_s7100] [--export-dir DIR]

A set is DATASET or DATASET:a:b (configurations a..b-1). The checkpoints are pooled into one arm
per side (adapted, unadapted); the difference's 95 % interval resamples whole configurations
(edgenet.evaluation.accuracy_difference), since
the views of one configuration show one hanging shape. --export-dir (adabn only) writes, per task and
checkpoint, the adapted model as a corner_state ONNX that evaluate.py reads (models.corner_state=...).
"""
from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np

import unfolding  # noqa: F401  (import before clothsim)
from clothsim.dataset import Dataset
from clothsim.states import STATE_NAMES, UNKNOWN
from edgenet.evaluation import accuracy_difference, configuration_range


def parse_set(spec: str):
    """'DATASET' or 'DATASET:a:b' -> (root, configuration indices); a bad spec ends the script."""
    try:
        return configuration_range(spec)
    except ValueError as e:
        raise SystemExit(str(e)) from None


def windows(reader, spec: str, input_cfg: dict, labelled: bool):
    """(x (N, C, S, S) float32 or None, y (M,), configuration (M,), slot (M,)): the lateral windows
    of a set; slot[j] is row j's window in x, or -1 where the analysis found no lateral point
    (scored as read unknown, as the planner reads it). labelled=False never reads the states."""
    from tqdm import tqdm

    from unfolding.statenet import lateral_input

    root, idx = parse_set(spec)
    ds = Dataset(root)
    xs, ys, cs, slots = [], [], [], []
    for i in tqdm(idx, desc=spec, leave=False):
        c = ds.configuration(i)
        for v in range(c["depth"].shape[0]):
            view = reader.read(c, v, "own")
            for s in ("left", "right"):
                px = view.analysis[s].pixel
                if px[0] >= 0:
                    slots.append(len(xs))
                    xs.append(lateral_input(view.depth, view.z_ee, view.analysis["mask"], view.rows, view.cols,
                                            view.prob, px, s, input_cfg))
                else:
                    slots.append(-1)
                ys.append(int(c[f"{s}_state"][v]) if labelled else -1)
                cs.append(i)
    x = np.stack(xs).astype(np.float32) if xs else None
    return x, np.asarray(ys), np.asarray(cs), np.asarray(slots)


def probabilities(net, x, batch: int = 256) -> np.ndarray:
    import torch

    with torch.no_grad():
        return np.concatenate([torch.softmax(net(torch.from_numpy(x[k:k + batch])), 1).numpy()
                               for k in range(0, len(x), batch)]) if x is not None else np.zeros((0, 5))


def read(p: np.ndarray, slots) -> np.ndarray:
    """One state per lateral point: argmax of its window's probabilities, unknown without a window."""
    pred = np.full(len(slots), UNKNOWN)
    pred[slots >= 0] = p[slots[slots >= 0]].argmax(1)
    return pred


def predict(net, x, slots, batch: int = 256) -> np.ndarray:
    return read(probabilities(net, x, batch), slots)


def hits(y, pred, cfgs, key) -> dict:
    out = {}
    for c in np.unique(cfgs):
        m = cfgs == c
        out[(key, int(c))] = [int((y[m] == pred[m]).sum()), int(m.sum())]
    return out


def merge(*ds) -> dict:
    out: dict = {}
    for d in ds:
        for k, (ok, n) in d.items():
            v = out.setdefault(k, [0, 0])
            v[0] += ok
            v[1] += n
    return out


def rate(h: dict) -> str:
    ok, n = sum(v[0] for v in h.values()), sum(v[1] for v in h.values())
    return f"{100 * ok / n:5.1f} % ({ok}/{n})"


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--checkpoint", action="append", required=True, help="corner_state checkpoint (repeat: one arm)")
    ap.add_argument("--own", default="models/own.onnx", help="the own edge model's ONNX (the planner's edges)")
    ap.add_argument("--task", nargs=3, action="append", required=True, metavar=("NAME", "SCORE", "ADAPT"),
                    help="score SCORE's lateral points, adapting on ADAPT's frames (sets: DATASET[:a:b])")
    ap.add_argument("--pool", nargs="+", action="append", default=[], metavar=("NAME", "TASK"),
                    help="also the tasks' lateral points pooled (repeatable)")
    ap.add_argument("--method", choices=("adabn", "prior"), default="adabn",
                    help="adabn: BatchNorm statistics; prior: class priors by EM (needs --source-set)")
    ap.add_argument("--source-set", default=None,
                    help="with --method prior: the training towel's unlabelled frames whose mean probabilities "
                         "are the classifier's own priors")
    ap.add_argument("--batch", type=int, default=64, help="adaptation batch (windows)")
    ap.add_argument("--bootstrap", type=int, default=2000)
    ap.add_argument("--export-dir", default=None, help="write each task's adapted models as ONNX here")
    a = ap.parse_args()
    names = [t[0] for t in a.task]
    if len(set(names)) != len(names):
        ap.error(f"task names must differ, got {names}")
    for p in a.pool:
        if len(p) < 2 or any(t not in names for t in p[1:]):
            ap.error(f"--pool {' '.join(p)}: expected a name and tasks among {names}")
    if a.method == "prior" and not a.source_set:
        ap.error("--method prior needs --source-set (the training towel's unlabelled frames)")
    if a.method == "prior" and a.export_dir:
        ap.error("--export-dir writes AdaBN models only (--method adabn)")
    import torch

    from edgenet.adapt import adapt_batchnorm, em_priors, reweight
    from unfolding.statetrain import export, load_checkpoint
    from unfolding.views import ViewReader

    torch.set_num_threads(2)
    mods = [load_checkpoint(c, "corner_state") for c in a.checkpoint]
    inp = dict(mods[0].hparams.input)
    for c, m in zip(a.checkpoint[1:], mods[1:]):
        if dict(m.hparams.input) != inp:
            raise SystemExit(f"{c} builds another input window than {a.checkpoint[0]}")
    reader = ViewReader(own=a.own)
    for k, c in enumerate(a.checkpoint):
        print(f"checkpoint {k} = {c}")
    unlabelled = {}

    def adaptation_windows(spec):
        # a set that is both the source and an adaptation set (or adapts several tasks) is read once
        if spec not in unlabelled:
            unlabelled[spec] = windows(reader, spec, inp, labelled=False)[0]
        return unlabelled[spec]

    source = None
    if a.method == "prior":
        xs0 = adaptation_windows(a.source_set)
        if xs0 is None:
            raise SystemExit(f"{a.source_set} has no lateral window for the source priors")
        source = [probabilities(m.net.eval(), xs0).mean(0) for m in mods]
        for k, s0 in enumerate(source):
            print(f"checkpoint {k}: source priors on {a.source_set} ({len(xs0)} windows) "
                  f"{dict(zip(STATE_NAMES, np.round(s0, 3).tolist()))}")
    res = {}
    for name, score, adapt in a.task:
        xs, y, cfgs, slots = windows(reader, score, inp, labelled=True)
        xa = adaptation_windows(adapt)
        if xa is None:
            raise SystemExit(f"task {name}: {adapt} has no lateral window to adapt on")
        base, new = {}, {}
        M = {"base": np.zeros((5, 5), int), "adapted": np.zeros((5, 5), int)}
        for k, m in enumerate(mods):
            net = m.net.eval()
            if a.method == "adabn":
                ad = adapt_batchnorm(net, (torch.from_numpy(xa[j:j + a.batch]) for j in range(0, len(xa), a.batch)))
                pb, pa = predict(net, xs, slots), predict(ad, xs, slots)
            else:
                target, it = em_priors(probabilities(net, xa), source[k])
                print(f"  checkpoint {k}: priors on {adapt} after {it} EM iterations "
                      f"{np.round(target, 3).tolist()} (source {np.round(np.asarray(source[k], float), 3).tolist()})")
                p = probabilities(net, xs)
                pb, pa = read(p, slots), read(reweight(p, source[k], target), slots)
            base = merge(base, hits(y, pb, cfgs, name))
            new = merge(new, hits(y, pa, cfgs, name))
            np.add.at(M["base"], (y, pb), 1)
            np.add.at(M["adapted"], (y, pa), 1)
            if a.export_dir:
                out = Path(a.export_dir) / f"{name}_ck{k}.onnx"
                out.parent.mkdir(parents=True, exist_ok=True)
                saved, m.net = m.net, ad
                try:
                    export(m, out)
                finally:
                    m.net = saved
                print(f"  wrote {out}")
        res[name] = (base, new)
        d, lo, hi, _ = accuracy_difference(base, new, a.bootstrap)
        print(f"\n== {name}: score {score} ({len(y)} lateral points x {len(mods)} "
              f"checkpoints), adapt on {adapt} ({len(xa)} windows)")
        print(f"  unadapted {rate(base)}   adapted {rate(new)}   difference {d:+.1f} [{lo:+.1f}, {hi:+.1f}] points")
        for k, mat in M.items():
            print(f"  {k:>9} (rows true, cols read {[s[:8] for s in STATE_NAMES]}): {mat.tolist()}")
    for p in a.pool:
        base = merge(*(res[t][0] for t in p[1:]))
        new = merge(*(res[t][1] for t in p[1:]))
        d, lo, hi, _ = accuracy_difference(base, new, a.bootstrap)
        print(f"\n== pooled {p[0]} ({', '.join(p[1:])})")
        print(f"  unadapted {rate(base)}   adapted {rate(new)}   difference {d:+.1f} [{lo:+.1f}, {hi:+.1f}] points")


if __name__ == "__main__":
    main()
