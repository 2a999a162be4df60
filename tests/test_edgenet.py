"""Edge classifiers: architecture facts from seed 003, losses, fusion, preprocessing errors,
training through the real Hydra config, checkpoints, ONNX export and the torch-free runtime."""
import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
import torch

from edgenet import losses
from edgenet.models import DenseLocal, global_fcn, local_patch, edge_unet
from edgenet.pipeline import fuse, z_ee_from
from edgenet.preprocess import Preprocess, edges, normalise, pad_for_patches, patches
from tests.conftest import TINY

ROOT = Path(__file__).resolve().parents[1]


def _train_cfg(dataset, tmp, *extra):
    from clothsim.configs import compose
    from omegaconf import open_dict

    cfg = compose("train", [f"dataset_dir={dataset}", "datamodule.progress=false", *extra])
    with open_dict(cfg):
        cfg.paths.output_dir = str(tmp)
    return cfg


# --- architecture -------------------------------------------------------------------------------

def test_local_detector_is_seed003_fig9():
    net = local_patch()
    assert net.flat == 2048 and net.fc.out_features == 500 and net.out.out_features == 2
    convs = [m for m in net.features if isinstance(m, torch.nn.Conv2d)]
    assert [c.out_channels for c in convs] == [32, 64, 128]
    assert all(c.kernel_size == (3, 3) and c.stride == (1, 1) and c.padding == (0, 0) for c in convs)
    assert net(torch.zeros(3, 1, 50, 50)).shape == (3, 2)
    with pytest.raises(ValueError, match="50x50"):
        net(torch.zeros(1, 1, 40, 40))


def test_dense_local_equals_batched_patches():
    torch.manual_seed(0)
    net = local_patch().eval()
    for bn in net.features:
        if isinstance(bn, torch.nn.BatchNorm2d):      # non-trivial running statistics
            bn.running_mean.uniform_(-0.5, 0.5)
            bn.running_var.uniform_(0.5, 2.0)
    x = np.random.default_rng(0).normal(size=(37, 41)).astype(np.float32)
    xp = pad_for_patches(x, 50, 1.0)
    rows, cols = np.meshgrid(np.arange(37), np.arange(41), indexing="ij")
    rows, cols = rows.ravel(), cols.ravel()
    with torch.no_grad():
        dense = torch.softmax(DenseLocal(net)(torch.from_numpy(xp)[None, None]), 1)[0, 1].numpy()
        batched = torch.softmax(net(torch.from_numpy(patches(xp, rows, cols, 50)[:, None].copy())), 1)[:, 1].numpy()
    assert dense.shape == (37, 41)
    np.testing.assert_allclose(dense[rows, cols], batched, atol=1e-4)


def test_global_fcn_has_nine_side_outputs_of_three_labels():
    net = global_fcn().eval()
    out, sides = net(torch.zeros(1, 1, 64, 96), side_outputs=True)
    assert out.shape == (1, 3, 64, 96) and len(sides) == 9
    assert all(s.shape == (1, 3, 64, 96) for s in sides)
    with pytest.raises(ValueError, match="multiples of 16"):
        net(torch.zeros(1, 1, 50, 64))


def test_own_model_shapes():
    net = edge_unet().eval()
    assert net(torch.zeros(1, 2, 64, 96)).shape == (1, 2, 64, 96)


# --- losses and fusion --------------------------------------------------------------------------

def test_multilabel_loss_is_eq2():
    torch.manual_seed(1)
    logits = torch.randn(1, 3, 2, 3)
    target = torch.tensor([[[0, 1, 2], [0, 0, 1]]])
    eps = 0.9
    y = torch.nn.functional.one_hot(target, 3).permute(0, 3, 1, 2).float()
    s = torch.sigmoid(logits)
    manual = (-(eps * y * torch.log(s)) - (1 - eps) * (1 - y) * torch.log(1 - s)).sum() / 6
    assert torch.allclose(losses.multilabel_loss(logits, target, eps), manual, atol=1e-6)
    sides = [torch.randn(1, 3, 2, 3) for _ in range(9)]
    tot0 = losses.total_loss(logits, sides, target, eps, 0.0)
    tot1 = losses.total_loss(logits, sides, target, eps, 1.0)
    assert torch.allclose(tot0, manual, atol=1e-6)
    assert torch.allclose(tot1 - tot0, sum(losses.multilabel_loss(s, target, eps) for s in sides), atol=1e-5)


def test_bce_is_eq1():
    logits = torch.tensor([[0.2, 1.0], [2.0, -1.0]])
    y = torch.tensor([1, 0])
    p = torch.softmax(logits, 1)[:, 1]
    manual = -(y * torch.log(p) + (1 - y) * torch.log(1 - p)).mean()
    assert torch.allclose(losses.bce_loss(logits, y), manual, atol=1e-6)


def test_fusion_is_eq5():
    pl, pg = np.array([0.9, 0.2, 0.5]), np.array([0.1, 0.8, 0.7])
    np.testing.assert_allclose(fuse(pl, pg, 0.6), 0.6 * pl + 0.4 * pg)
    with pytest.raises(ValueError, match="beta"):
        fuse(pl, pg, 1.5)


def test_adapt_batchnorm_reestimates_only_the_statistics_on_the_new_inputs():
    from edgenet.adapt import adapt_batchnorm

    torch.manual_seed(0)
    net = torch.nn.Sequential(torch.nn.Conv2d(2, 3, 3, padding=1), torch.nn.BatchNorm2d(3),
                              torch.nn.Dropout(0.5), torch.nn.BatchNorm2d(3)).eval()
    before = {k: v.clone() for k, v in net.state_dict().items()}
    x = 5 + 2 * torch.randn(8, 2, 6, 6)                  # a "new domain": far from BN's (0, 1) init
    out = adapt_batchnorm(net, [x[:6], x[6:]])           # unequal batches weigh by their size
    for k, v in net.state_dict().items():                # the given net is left as it was
        assert torch.equal(v, before[k]), k
    assert not out.training and not any(m.training for m in out.modules())
    assert [m.momentum for m in out.modules() if isinstance(m, torch.nn.BatchNorm2d)] == [0.1, 0.1]
    conv, bn = out[0], out[1]
    h = conv(x)
    assert torch.allclose(bn.running_mean, h.mean((0, 2, 3)), atol=1e-5)     # the mean over all 8 inputs
    var = lambda t: t.transpose(0, 1).flatten(1).var(1)
    assert torch.allclose(bn.running_var, (6 * var(h[:6]) + 2 * var(h[6:])) / 8, rtol=1e-4)
    assert torch.equal(conv.weight, net[0].weight) and torch.equal(bn.weight, net[1].weight)
    # the second BN saw the first one's output with the dropout between them off: about (0, 1)
    y = out[:3](x)
    assert torch.allclose(out[3].running_mean, y.mean((0, 2, 3)), atol=0.05)
    assert torch.allclose(out[3].running_var, torch.ones(3), atol=0.1)
    with pytest.raises(ValueError, match="no BatchNorm"):
        adapt_batchnorm(torch.nn.Sequential(torch.nn.Conv2d(2, 3, 1)), [x])
    with pytest.raises(ValueError, match="no adaptation inputs"):
        adapt_batchnorm(net, [])
    with pytest.raises(ValueError, match="2 values per channel"):
        adapt_batchnorm(torch.nn.Sequential(torch.nn.Linear(2, 3), torch.nn.BatchNorm1d(3)), [torch.ones(1, 2)])
    one = adapt_batchnorm(net, [x[:1]])                  # one image: its pixels give the statistics
    assert torch.allclose(one[1].running_mean, conv(x[:1]).mean((0, 2, 3)), atol=1e-5)


def test_em_priors_recovers_a_shifted_class_prior_without_labels():
    """Two 1-D Gaussian classes, a classifier exact under priors (0.5, 0.5); inputs drawn at (0.9, 0.1)
    give back about (0.9, 0.1), inputs drawn at the source priors give those back."""
    from edgenet.adapt import em_priors, reweight

    rng = np.random.default_rng(0)

    def draw(prior, n=4000):
        y = rng.random(n) < prior[1]
        x = rng.normal(np.where(y, 1.0, -1.0), 1.0)
        l0, l1 = np.exp(-(x + 1) ** 2 / 2), np.exp(-(x - 1) ** 2 / 2)
        return np.stack([l0, l1], 1) / (l0 + l1)[:, None], y

    src = np.array([0.5, 0.5])
    p, y = draw((0.9, 0.1))
    t, it = em_priors(p, src)
    assert abs(t[0] - 0.9) < 0.03 and 1 < it < 1000
    q = reweight(p, src, t)
    assert np.allclose(q.sum(1), 1) and (q.argmax(1) == y).mean() > (p.argmax(1) == y).mean()
    t2, _ = em_priors(draw((0.5, 0.5))[0], src)
    assert abs(t2[0] - 0.5) < 0.03
    with pytest.raises(ValueError, match="source priors"):
        em_priors(p, np.array([1.0, 0.0]))
    with pytest.raises(ValueError, match="expected probs"):
        em_priors(p, np.array([0.2, 0.3, 0.5]))
    with pytest.raises(ValueError, match="sum to 1"):
        em_priors(p * 2, src)


def test_table3_counts_and_bootstraps_by_configuration():
    from edgenet.evaluation import configuration_bootstrap, configuration_counts

    P, N = 1, 2
    # three frames: configurations 7, 7 and 3; "own" right on 2 + 1 + 0 pixels, "local" on all
    truth = [np.array([P, N, P]), np.array([N, N]), np.array([P, P])]
    own = [np.array([.9, .1, .2]), np.array([.1, .8]), np.array([.1, .2])]
    per_frame = [(t, t, {"own": o, "local": (t == P).astype(float), "global": np.full(len(t), .5)})
                 for t, o in zip(truth, own)]
    assert "fused" not in configuration_counts(per_frame, [7, 7, 3], 0.5)[1]
    ids, cc = configuration_counts(per_frame, [7, 7, 3], 0.5, beta=0.6)
    assert ids.tolist() == [3, 7]
    assert cc["own"][0].tolist() == [0, 3] and cc["own"][1].tolist() == [2, 5]
    assert cc["local"][0].tolist() == [2, 5]
    # fused = 0.6 local + 0.4 * 0.5 is right wherever local is
    assert cc["fused"][0].tolist() == [2, 5]
    with pytest.raises(ValueError, match="one configuration id per frame"):
        configuration_counts(per_frame, [7, 3], 0.5)

    # equal accuracy in every configuration: every resample gives it back
    same = {"a": (np.array([9, 18, 90]), np.array([10, 20, 100]))}
    lo, hi = configuration_bootstrap(same, 500, 0)[0]["a"]
    assert lo == pytest.approx(0.9) and hi == pytest.approx(0.9)
    # one configuration all wrong, one all right (equal pixels): the interval reaches both ends,
    # the draws are seeded, and a method against itself differs by exactly 0 in every draw
    split = {"a": (np.array([0, 10]), np.array([10, 10])), "b": (np.array([0, 10]), np.array([10, 10]))}
    ci, diff = configuration_bootstrap(split, 2000, 1, pairs=(("a", "b"),))
    assert ci["a"][0] == 0.0 and ci["a"][1] == 1.0
    assert diff == {("a", "b"): (0.0, 0.0)}
    assert (ci, diff) == configuration_bootstrap(split, 2000, 1, pairs=(("a", "b"),))
    # pixel-weighted (a ratio of sums): 0/10 and 90/90 give 0.9 whenever both are drawn (half the
    # draws), not the 0.5 a mean of per-configuration rates would give
    lo, hi = configuration_bootstrap({"a": (np.array([0, 90]), np.array([10, 90]))}, 4000, 0, level=0.4)[0]["a"]
    assert lo == pytest.approx(0.9) and hi == pytest.approx(0.9)
    # the paired difference of a method that is better in only one of two configurations
    better = {"a": (np.array([10, 5]), np.array([10, 10])), "b": (np.array([5, 5]), np.array([10, 10]))}
    lo, hi = configuration_bootstrap(better, 2000, 0, pairs=(("a", "b"),))[1][("a", "b")]
    assert lo == pytest.approx(0.0) and hi == pytest.approx(0.5)
    for kw, msg in (({"resamples": 0}, "resamples"), ({"level": 1.0}, "level")):
        with pytest.raises(ValueError, match=msg):
            configuration_bootstrap(same, **{"resamples": 10, "seed": 0, **kw})
    with pytest.raises(ValueError, match="same configurations"):
        configuration_bootstrap({**same, "b": (np.array([1]), np.array([2]))}, 10, 0)


# --- preprocessing and bad input ------------------------------------------------------------------

def _frame():
    d = np.zeros((60, 80), np.float32)
    d[10:50, 20:60] = 0.8
    d[20:30, 30:40] = 0.78
    return d


def test_preprocess_defaults_are_the_configs():
    """Preprocess() (scripts and tests build it bare) holds the values train.py's config gives it:
    the world's gamma and Canny settings and the preprocess group, so the two cannot drift apart."""
    from omegaconf import OmegaConf

    from clothsim.configs import compose

    cfg = compose("train", [])
    assert Preprocess.from_dict(OmegaConf.to_container(cfg.preprocess, resolve=True)) == Preprocess()
    w = OmegaConf.to_container(cfg.world.labels, resolve=True)
    pp = Preprocess()
    assert (pp.gamma, pp.canny_low, pp.canny_high, pp.canny_aperture) == (
        w["gamma"], w["canny"]["low"], w["canny"]["high"], w["canny"]["aperture"])


def test_bad_frames_get_clear_errors():
    pp = Preprocess()
    d = _frame()
    with pytest.raises(ValueError, match="NaN or inf"):
        edges(np.where(d > 0, np.nan, 0).astype(np.float32), 0.8, pp)
    with pytest.raises(ValueError, match="NaN or inf"):
        normalise(np.full((4, 4), np.inf, np.float32), 0.8, pp)
    with pytest.raises(ValueError, match="2D"):
        edges(d[None], 0.8, pp)
    with pytest.raises(TypeError, match="float metres"):
        edges((d * 1000).astype(np.uint16), 0.8, pp)
    with pytest.raises(ValueError, match="z_ee"):
        edges(d, float("nan"), pp)
    from edgenet.preprocess import cloth_box
    with pytest.raises(ValueError, match="empty cloth"):
        cloth_box(normalise(np.zeros((60, 80), np.float32), 0.8, pp), pp)
    with pytest.raises(KeyError, match="unknown preprocess keys"):
        Preprocess.from_dict({"gama": 0.3})
    with pytest.raises(ValueError, match="4x4"):
        z_ee_from(np.eye(3), [0, 0, 1])


def test_edge_set_at_inference_equals_the_datasets(tiny_dataset):
    from clothsim.dataset import Dataset
    from edgenet.frames import load_frames

    fr = load_frames(tiny_dataset, Preprocess(), progress=False)
    for i in range(len(fr)):
        vd = edges(fr.depth_mm[i].astype(np.float32) / 1000, float(fr.z_ee[i]), Preprocess())
        np.testing.assert_array_equal(vd, fr.labels[i] > 0)
    assert len(Dataset(tiny_dataset)) == 3


# --- training through the real config ---------------------------------------------------------------

@pytest.mark.parametrize("model", ["local_patch", "global_fcn", "edge_unet"])
def test_train_fast_dev_run(model, tiny_dataset, tmp_path):
    from edgenet.training import run

    metric = run(_train_cfg(tiny_dataset, tmp_path, f"model={model}", "debug=fast", "logger=[]"))
    # one training and one validation batch ran: the validation metric exists and is a number;
    # a smoke run leaves no checkpoint and no export behind
    assert metric is not None and np.isfinite(metric)
    assert not list(tmp_path.rglob("*.ckpt")) and not list(tmp_path.rglob("*.onnx"))


def test_extra_dirs_train_only_and_keep_the_validation_split(tiny_dataset, tmp_path):
    import shutil

    import hydra

    from clothsim.configs import compose

    def dm(*extra):
        cfg = compose("train", [f"dataset_dir={tiny_dataset}", "datamodule.progress=false", "model=edge_unet", *extra])
        d = hydra.utils.instantiate(cfg.datamodule)
        d.setup()
        return d

    # a copy of the dataset stands in for another generation seed's
    other = tmp_path / "other"
    shutil.copytree(tiny_dataset, other)
    base, more = dm(), dm(f"datamodule.extra_dirs=[{other}]")
    np.testing.assert_array_equal(more.val_frames.x, base.val_frames.x)
    assert len(more.train_frames) == len(base.train_frames) + len(base.train_frames) + len(base.val_frames)
    # the extra dataset's configurations stay distinct from dataset_dir's
    assert len(np.unique(more.train_frames.config)) == len(np.unique(base.train_frames.config)) + 3
    # (hydra wraps the datamodule's error; its message names the key and the folder)
    with pytest.raises(Exception, match="extra_dirs holds dataset_dir itself"):
        dm(f"datamodule.extra_dirs=[{tiny_dataset}]")
    with pytest.raises(Exception, match="nowhere holds no cfg_"):
        dm(f"datamodule.extra_dirs=[{tmp_path / 'nowhere'}]")


def test_unknown_config_key_is_an_error(tiny_dataset, tmp_path):
    from hydra.errors import ConfigCompositionException, InstantiationException

    from edgenet.training import run

    with pytest.raises(ConfigCompositionException):
        _train_cfg(tiny_dataset, tmp_path, "model.net.bogus=1")
    # hydra wraps the model's KeyError; its message names the key and the builder
    with pytest.raises(InstantiationException, match=r"model\.net: bad arguments for edge_unet: .*'bogus'"):
        run(_train_cfg(tiny_dataset, tmp_path, "+model.net.bogus=1", "debug=fast", "logger=[]"))


def _short(*extra):
    return ["trainer.max_epochs=1", "datamodule.train_batches=2", "datamodule.batch_size=4",
            "datamodule.val_frames=1", "datamodule.val_patches=64", "model.panels=1",
            "callbacks.progress.refresh_rate=0", *extra]


def test_checkpoints_resume_export_and_runtime_in_a_fresh_process(tiny_dataset, tmp_path):
    from edgenet.lit import load_checkpoint
    from edgenet.perception import Perception
    from edgenet.training import run

    exports = {}
    for model in ("local_patch", "global_fcn", "edge_unet"):
        out = tmp_path / model
        metric = run(_train_cfg(tiny_dataset, out, f"model={model}", *_short()))
        ck = out / "checkpoints"
        best = next(ck.glob("best-*.ckpt"))
        assert (ck / "last.ckpt").is_file() and (out / "model.onnx").is_file()
        assert (out / "tensorboard").is_dir() and (out / "csv" / "metrics.csv").is_file()
        ckd = torch.load(best, weights_only=True)     # plain containers only
        assert ckd["hyper_parameters"]["net"]["name"] == model
        # the metric returned to sweepers is the best checkpoint's validation accuracy
        mc = next(v for k, v in ckd["callbacks"].items() if k.startswith("ModelCheckpoint"))
        assert metric == pytest.approx(float(mc["best_model_score"]))
        exports[model] = (load_checkpoint(best), out / "model.onnx")
    # resume from last.ckpt for one more epoch, into a new run directory
    last = tmp_path / "edge_unet" / "checkpoints" / "last.ckpt"
    before = torch.load(last, weights_only=True)
    out = tmp_path / "edge_unet_resumed"
    run(_train_cfg(tiny_dataset, out, "model=edge_unet", *_short("trainer.max_epochs=2", f"ckpt_path={last}")))
    after = torch.load(out / "checkpoints" / "last.ckpt", weights_only=True)
    assert after["epoch"] == before["epoch"] + 1 and after["global_step"] == 2 * before["global_step"]

    # a new run into a used run folder sets the earlier run's checkpoints aside (none is lost, and
    # only the new run's best-*.ckpt is left at the top, where the Makefile's glob looks)
    import shutil

    own = tmp_path / "reused"
    shutil.copytree(tmp_path / "edge_unet", own)
    old = {f.name: f.read_bytes() for f in (own / "checkpoints").glob("*.ckpt")}
    run(_train_cfg(tiny_dataset, own, "model=edge_unet", *_short()))
    moved = own / "checkpoints" / "previous-1"
    assert {f.name: f.read_bytes() for f in moved.glob("*.ckpt")} == old
    assert len(list((own / "checkpoints").glob("best-*.ckpt"))) == 1

    # fine-tune from weights (fresh optimiser); a checkpoint of another model kind is refused
    best_own = next((tmp_path / "edge_unet" / "checkpoints").glob("best-*.ckpt"))
    run(_train_cfg(tiny_dataset, tmp_path / "ft", "model=edge_unet", *_short(f"init_from={best_own}")))
    best_local = next((tmp_path / "local_patch" / "checkpoints").glob("best-*.ckpt"))
    with pytest.raises(ValueError, match="local_patch model, not edge_unet"):
        run(_train_cfg(tiny_dataset, tmp_path / "ft2", "model=edge_unet", *_short(f"init_from={best_local}")))

    per = Perception(exports["edge_unet"][0].pp, local=exports["local_patch"][0].net,
                     global_=exports["global_fcn"][0].net, own=exports["edge_unet"][0].net, beta=0.6, threshold=0.5)
    c = np.load(next(Path(tiny_dataset).glob("cfg_*.npz")))
    depth = c["depth_mm"][0].astype(np.float32) / 1000
    z = float(c["z_ee"][0])
    _, ref = per.probabilities(depth, z)
    # bad input to the public predict function: each a clear error
    with pytest.raises(ValueError, match="NaN or inf"):
        per.predict(np.where(depth > 0, np.nan, depth).astype(np.float32), z)
    with pytest.raises(ValueError, match="2D"):
        per.predict(depth[None], z)
    with pytest.raises(TypeError, match="float metres"):
        per.predict(c["depth_mm"][0], z)
    with pytest.raises(ValueError, match="empty cloth"):
        per.predict(np.zeros_like(depth), z)
    with pytest.raises(ValueError, match="unknown methods"):
        per.probabilities(depth, z, ("magic",))
    res = per.predict(depth, z, "fused")
    assert res.label_map().max() <= 2 and res.physical.shape == res.prob.shape
    np.save(tmp_path / "depth.npy", depth)
    script = f"""
import sys, json, numpy as np
sys.modules['torch'] = None          # the runtime must not need torch
from edgenet.runtime import OnnxPerception
p = OnnxPerception(local={str(exports['local_patch'][1])!r}, global_={str(exports['global_fcn'][1])!r},
                   own={str(exports['edge_unet'][1])!r}, beta=0.6, threshold=0.5)
vd, probs = p.probabilities(np.load({str(tmp_path / 'depth.npy')!r}), {z!r})
print(json.dumps({{k: v.tolist() for k, v in probs.items()}}))
"""
    r = subprocess.run([sys.executable, "-c", script], capture_output=True, text=True, cwd=ROOT, timeout=300)
    assert r.returncode == 0, r.stderr
    got = json.loads(r.stdout.strip().splitlines()[-1])
    assert set(got) == set(ref) and len(ref["own"]) > 0
    for k in ref:
        np.testing.assert_allclose(np.array(got[k]), ref[k], atol=1e-4, err_msg=k)


def test_bad_checkpoints_and_models_are_clear_errors(tmp_path):
    from edgenet.lit import load_checkpoint
    from edgenet.runtime import OnnxPerception

    with pytest.raises(FileNotFoundError, match="does not exist"):
        load_checkpoint(tmp_path / "nope.ckpt")
    junk = tmp_path / "junk.ckpt"
    junk.write_bytes(b"not a checkpoint")
    with pytest.raises(ValueError, match="not a readable checkpoint"):
        load_checkpoint(junk)
    foreign = tmp_path / "foreign.ckpt"
    torch.save({"weights": torch.zeros(2)}, foreign)
    with pytest.raises(ValueError, match="not an edgenet Lightning checkpoint"):
        load_checkpoint(foreign)
    with pytest.raises(FileNotFoundError, match="does not exist"):
        OnnxPerception(own=tmp_path / "none.onnx", beta=0.6, threshold=0.5)
    bad = tmp_path / "bad.onnx"
    bad.write_bytes(b"\x00" * 10)
    with pytest.raises(ValueError, match="not a loadable ONNX model"):
        OnnxPerception(own=bad, beta=0.6, threshold=0.5)
    # the fusion's numbers and the runtime's settings are checked before any model is read
    for kw, exc, msg in (({"beta": 1.5}, ValueError, "beta must lie in"),
                         ({"threshold": float("nan")}, ValueError, "threshold must lie in"),
                         ({"beta": "high"}, TypeError, "beta must be a number"),
                         ({"batch": 0}, ValueError, "batch must be an integer"),
                         ({"threads": 0}, ValueError, "threads must be None or an integer")):
        with pytest.raises(exc, match=msg):
            OnnxPerception(**{"own": bad, "beta": 0.6, "threshold": 0.5, **kw})


_SHORT_CLI = ["trainer.max_epochs=1", "datamodule.train_batches=2", "datamodule.val_frames=1",
              "export_onnx=false", "callbacks.progress.refresh_rate=0", "logger=[]"]


@pytest.mark.slow
def test_multirun_sweep_and_optuna_search(tiny_dataset, tmp_path):
    import yaml

    env = {**__import__("os").environ, "MUJOCO_GL": "osmesa"}
    r = subprocess.run([sys.executable, "train.py", "-m", "model.optimizer.lr=1e-3,1e-4", f"dataset_dir={tiny_dataset}",
                        *_SHORT_CLI, f"hydra.sweep.dir={tmp_path / 'grid'}"], cwd=ROOT, capture_output=True,
                       text=True, timeout=600, env=env)
    assert r.returncode == 0, r.stderr[-3000:]
    runs = sorted((tmp_path / "grid").glob("[0-9]*"))
    assert len(runs) == 2
    lrs = [yaml.safe_load((d / "config.yaml").read_text())["model"]["optimizer"]["lr"] for d in runs]
    assert sorted(lrs) == [1e-4, 1e-3]
    r = subprocess.run([sys.executable, "train.py", "-m", "hparams_search=optuna", "hydra.sweeper.n_trials=2",
                        "hydra.sweeper.sampler.n_startup_trials=2", f"dataset_dir={tiny_dataset}", *_SHORT_CLI,
                        f"hydra.sweep.dir={tmp_path / 'optuna'}"], cwd=ROOT, capture_output=True, text=True,
                       timeout=600, env=env)
    assert r.returncode == 0, r.stderr[-3000:]
    res = yaml.safe_load((tmp_path / "optuna" / "optimization_results.yaml").read_text())
    assert 0.0 <= res["best_value"] <= 1.0 and "model.optimizer.lr" in res["best_params"]


def test_scale_augmentation_relabels_canny_edges_of_the_resized_crop(tiny_dataset):
    import cv2

    from edgenet.datamodule import CropBatches, PatchBatches, relabel_edges
    from edgenet.frames import load_frames

    pp = Preprocess()
    fr = load_frames(tiny_dataset, pp, progress=False)
    x, lab = fr.x[0].astype(np.float32), fr.labels[0]
    # at scale 1 the relabelling gives back the dataset's own labels
    np.testing.assert_array_equal(relabel_edges(x, lab, pp, 2.0), lab)
    # zoomed: labels lie exactly on Canny edges of the zoomed input
    big = cv2.resize(x, None, fx=1.5, fy=1.5, interpolation=cv2.INTER_NEAREST)
    lb = relabel_edges(big, cv2.resize(lab, None, fx=1.5, fy=1.5, interpolation=cv2.INTER_NEAREST), pp, 2.0)
    z = float(fr.z_ee[0])
    vd_big = edges(np.where(big == pp.background, 0, big * pp.gamma + z).astype(np.float32), z, pp)
    assert (lb > 0).sum() > 0.9 * vd_big.sum() and not ((lb > 0) & ~vd_big).any()
    xs, ys = CropBatches(fr, pp, 64, 3, 1, 0, True, scale=(0.6, 1.25))[0]
    assert xs.shape == (3, 2, 64, 64) and ys.shape == (3, 64, 64)
    np.testing.assert_array_equal(xs[:, 1].numpy() > 0, ys.numpy() > 0)
    p0, y0 = PatchBatches(fr, pp, 50, 8, 1, 0)[0]
    p1, y1 = PatchBatches(fr, pp, 50, 8, 1, 0, scale=(0.6, 1.25))[0]
    assert p1.shape == p0.shape and torch.equal(y0, y1)     # same pixels, zoomed context
    assert not torch.equal(p0, p1)                          # ... and the context did change


def test_train_generates_a_missing_dataset(tmp_path):
    from edgenet.training import run

    ds = tmp_path / "made_by_train"
    tiny = [o for o in TINY if not o.startswith("data.")] + ["data.configurations=2", "data.views=2"]
    run(_train_cfg(ds, tmp_path / "run", "model=edge_unet", "debug=fast", "logger=[]", "generate.workers=1", *tiny))
    assert json.loads((ds / "manifest.json").read_text())["complete"]


def test_relief_scales_depth_offsets_by_the_zoom_factor(tiny_dataset):
    from edgenet.datamodule import CropBatches, PatchBatches
    from edgenet.frames import load_frames

    pp = Preprocess()
    fr = load_frames(tiny_dataset, pp, progress=False)
    p1, y1 = PatchBatches(fr, pp, 50, 8, 1, 0, scale=(0.6, 1.25))[0]
    p2, y2 = PatchBatches(fr, pp, 50, 8, 1, 0, scale=(0.6, 1.25), relief=True)[0]
    assert torch.equal(y1, y2)
    band = (p1 != pp.background) & (p1.abs() > 1e-3) & (p1.abs() < 0.75)
    assert torch.equal(p1 == pp.background, p2 == pp.background) and band.any()
    ratio = (p2[band] / p1[band]).numpy()
    # one zoom factor per batch: the same ratio on every in-band pixel, inside the scale range
    assert np.ptp(ratio) < 1e-5 and 0.6 <= ratio[0] <= 1.25 and abs(ratio[0] - 1.0) > 1e-6
    xs, ys = CropBatches(fr, pp, 64, 3, 1, 0, True, scale=(0.6, 1.25), relief=True)[0]
    xo, _ = CropBatches(fr, pp, 64, 3, 1, 0, True, scale=(0.6, 1.25))[0]
    banded = 0
    for i in range(3):
        band = (xo[i, 0] != pp.background) & (xo[i, 0].abs() > 1e-3) & (xo[i, 0].abs() < 0.75)
        if band.any():
            r = (xs[i, 0][band] / xo[i, 0][band]).numpy()
            assert np.ptp(r) < 1e-5 and 0.6 <= r[0] <= 1.25
            banded += 1
    assert banded >= 1
    # the edge channel is Canny re-run on the scaled relief, and the labels lie on it
    np.testing.assert_array_equal(xs[:, 1].numpy() > 0, ys.numpy() > 0)


def test_relief_recipe_trains_and_the_diagnostic_scripts_read_its_export(tiny_dataset, tmp_path):
    from edgenet.training import run

    out = tmp_path / "own"
    run(_train_cfg(tiny_dataset, out, "model=edge_unet", "datamodule.scale=[0.6,1.25]", "datamodule.relief=true",
                   "model.scheduler={name:plateau,factor:0.3,patience:2}", "logger=[]", *_short()))
    png = tmp_path / "worst.png"
    r = subprocess.run([sys.executable, "scripts/worst_frames.py", str(tiny_dataset), "--own", str(out / "model.onnx"),
                        "--n", "2", "--out", str(png)], cwd=ROOT, capture_output=True, text=True, timeout=300)
    assert r.returncode == 0, r.stderr[-2000:]
    assert "per-frame accuracy median" in r.stdout and png.stat().st_size > 0
    r = subprocess.run([sys.executable, "scripts/cloth_stats.py", str(tiny_dataset), str(tiny_dataset)],
                       cwd=ROOT, capture_output=True, text=True, timeout=300)
    assert r.returncode == 0, r.stderr[-2000:]
    row = r.stdout.strip().splitlines()[-1]
    assert row.count("(1.00)") == 4          # a dataset against itself: every ratio is 1


def test_grasp_aim_judges_every_real_or_visible_corner_once(tiny_dataset):
    """scripts/grasp_aim.py: one entry per lateral point whose true state is a real or visible
    corner (with a free corner in view), a distance or None when the planner finds no target."""
    sys.path.insert(0, str(ROOT / "scripts"))
    try:
        import grasp_aim
    finally:
        sys.path.pop(0)
    from omegaconf import OmegaConf

    from clothsim.configs import compose
    from clothsim.dataset import Dataset

    cfg = OmegaConf.to_container(compose("evaluate", []), resolve=True)
    got = grasp_aim.aims(str(tiny_dataset), cfg)
    ds = Dataset(tiny_dataset)
    want = {"real_corner": 0, "forward_visible": 0}
    for i in range(len(ds)):
        c = ds.configuration(i)
        for v in range(c["depth"].shape[0]):
            free = [k for k in range(4) if k != int(c["held_corner"]) and c["corner_visible"][v][k]]
            for s in ("left", "right"):
                st = int(c[f"{s}_state"][v])
                if free and st in (0, 2):
                    want["real_corner" if st == 0 else "forward_visible"] += 1
    assert {k: len(v) for k, v in got.items()} == want and sum(want.values()) > 0
    for v in got.values():
        assert all(x is None or (np.isfinite(x[0]) and x[0] >= 0 and x[1] >= 0) for x in v)

    class _AtLateral:       # a corner locator whose peak is the lateral point itself
        def locations(self, depth, z_ee, rows, cols, prob, analysis):
            return {s: (analysis[s].pixel, 0.9) for s in ("left", "right") if analysis[s].pixel[0] >= 0}

    with_loc = grasp_aim.aims(str(tiny_dataset), cfg, locator=_AtLateral())
    assert {k: len(v) for k, v in with_loc.items()} == want
    # it names a target wherever the lateral point is not an excluded corner, so never fewer
    assert sum(x is None for x in with_loc["forward_visible"]) <= sum(x is None for x in got["forward_visible"])
    cfg["policy"]["locator"]["states"] = []
    assert grasp_aim.aims(str(tiny_dataset), cfg, locator=_AtLateral()) == got   # asked for no state: unused


def test_weight_average_is_validated_chosen_and_exported(tiny_dataset, tmp_path, monkeypatch):
    """model.ema_decay: the optimiser steps the weights, validation and export see their average."""
    from edgenet.export import export_module
    from edgenet.lit import EdgeUNetModule, load_checkpoint
    from edgenet.training import run

    # the update: before any step the decay is warmed up to 1/10, so ema <- 0.1 ema + 0.9 w
    cfg = _train_cfg(tiny_dataset, tmp_path / "u", "model=edge_unet", "model.ema_decay=0.99")
    from omegaconf import OmegaConf
    hp = OmegaConf.to_container(cfg.model, resolve=True)
    hp.pop("_target_"), hp.pop("_convert_")
    m = EdgeUNetModule(**hp)
    w0 = {k: v.clone() for k, v in m.net.state_dict().items()}
    with torch.no_grad():
        for p in m.net.parameters():
            p.add_(1.0)
    m.on_train_batch_end(None, None, 0)
    for k, e in m.ema_net.state_dict().items():
        w = m.net.state_dict()[k]
        want = 0.1 * w0[k] + 0.9 * w if w.is_floating_point() else w
        torch.testing.assert_close(e, want.to(e.dtype), msg=k)
    # validation swaps the average in and the training weights back out
    monkeypatch.setattr(EdgeUNetModule, "global_step", property(lambda self: 7))
    monkeypatch.setattr(m, "log", lambda *a, **k: None)
    monkeypatch.setattr(m, "_panels", lambda: None)
    trained = {k: v.clone() for k, v in m.net.state_dict().items()}
    m.on_validation_epoch_start()
    for k, v in m.net.state_dict().items():
        torch.testing.assert_close(v, m.ema_net.state_dict()[k])
    m.val_acc.update(torch.ones(3, dtype=torch.long), torch.ones(3, dtype=torch.long))
    m.on_validation_epoch_end()
    for k, v in m.net.state_dict().items():
        torch.testing.assert_close(v, trained[k])

    # a real run: the checkpoint keeps both, the loaded model (and its export) is the average
    out = tmp_path / "ema"
    run(_train_cfg(tiny_dataset, out, "model=edge_unet", "model.ema_decay=0.5", *_short("datamodule.train_batches=4")))
    last = torch.load(out / "checkpoints" / "last.ckpt", weights_only=True)["state_dict"]
    net = {k[4:]: v for k, v in last.items() if k.startswith("net.")}
    ema = {k[8:]: v for k, v in last.items() if k.startswith("ema_net.")}
    assert net.keys() == ema.keys()
    assert any(not torch.equal(net[k], ema[k]) for k in net if net[k].is_floating_point())
    loaded = load_checkpoint(out / "checkpoints" / "last.ckpt")
    for k, v in loaded.net.state_dict().items():
        torch.testing.assert_close(v, ema[k])
    import onnxruntime as ort
    x = torch.randn(1, 2, 2 * loaded.net.multiple, 2 * loaded.net.multiple)
    path = export_module(loaded, tmp_path / "ema.onnx")
    got = ort.InferenceSession(str(path)).run(None, {"x": x.numpy()})[0]
    with torch.no_grad():
        want = torch.softmax(loaded.net(x), 1)[:, 1].numpy()
    np.testing.assert_allclose(got, want, atol=1e-5)
    # fine-tuning from an averaged checkpoint into a model without an average, and back
    run(_train_cfg(tiny_dataset, tmp_path / "ft", "model=edge_unet",
                   *_short(f"init_from={out / 'checkpoints' / 'last.ckpt'}")))
    import edgenet.training as training

    started = []
    monkeypatch.setattr(training, "fit", lambda cfg, model, dm: (started.append(model), (None, None, out))[1])
    run(_train_cfg(tiny_dataset, tmp_path / "ft_a", "model=edge_unet",
                   *_short(f"init_from={out / 'checkpoints' / 'last.ckpt'}")))
    assert started[-1].ema_net is None          # the averaged weights start the plain model
    for k, v in started[-1].net.state_dict().items():
        torch.testing.assert_close(v, ema[k])
    plain = load_checkpoint(tmp_path / "ft" / "checkpoints" / "last.ckpt")
    assert plain.ema_net is None
    run(_train_cfg(tiny_dataset, tmp_path / "ft_b", "model=edge_unet", "model.ema_decay=0.5",
                   *_short(f"init_from={tmp_path / 'ft' / 'checkpoints' / 'last.ckpt'}")))
    back = started[-1]                          # a plain checkpoint starts both the weights and the average
    for k, v in plain.net.state_dict().items():
        torch.testing.assert_close(back.net.state_dict()[k], v)
        torch.testing.assert_close(back.ema_net.state_dict()[k], v)
    with pytest.raises(ValueError, match="ema_decay"):
        EdgeUNetModule(**{**hp, "ema_decay": 1.5})


def test_scale_shift_validation_zooms_frames_and_their_labels(tiny_dataset):
    """scripts/scale_shift_validation.py: s = 1 leaves a frame's band, V_d and exact labels as they
    are; s = 1.25 makes the cloth 1.25x as wide and its relief about Z_EE 1.25x as deep."""
    sys.path.insert(0, str(ROOT / "scripts"))
    try:
        from scale_shift_validation import zoom_frame
    finally:
        sys.path.pop(0)
    from edgenet.frames import load_frames
    from edgenet.preprocess import normalise

    pp = Preprocess()
    fr = load_frames(tiny_dataset, pp, progress=False)
    depth, z, ex = fr.depth_mm[0].astype(np.float32) / 1000, float(fr.z_ee[0]), fr.exact[0]
    d, vd, lab = zoom_frame(depth, ex, z, 1.0, pp, 1.0)
    band = (depth > 0) & (np.abs(depth - z) <= pp.gamma)
    np.testing.assert_allclose(d[band], depth[band])
    assert not d[~band].any()
    np.testing.assert_array_equal(vd, edges(depth, z, pp))
    np.testing.assert_array_equal(lab[vd], ex[vd])
    d2, vd2, lab2 = zoom_frame(depth, ex, z, 1.25, pp, 1.0)
    x1, x2 = normalise(depth, z, pp), normalise(d2, z, pp)
    span = lambda x: np.ptp(np.flatnonzero((x != pp.background).any(0)))  # noqa: E731  (cloth width, px)
    assert span(x2) == pytest.approx(1.25 * span(x1), abs=2)
    rel = lambda x: np.ptp(x[x != pp.background])  # noqa: E731  (relief about Z_EE, in gamma)
    assert rel(x2) == pytest.approx(1.25 * rel(x1), rel=0.02)
    assert set(np.unique(lab2[vd2])) <= {0, 1, 2} and (lab2[vd2] > 0).mean() > 0.5


def test_own_average_export_is_the_mean_of_members_and_mirrors(tiny_dataset, tmp_path):
    """scripts/export_own_average.py: one edge_unet ONNX = the mean P(physical) of its members'
    nets, each also read on the mirrored frame with flip; the runtime reads it as an own model."""
    from omegaconf import OmegaConf

    from edgenet.export import export_own_average
    from edgenet.lit import MODULES, load_checkpoint
    from edgenet.runtime import OnnxPerception

    def save(model, seed, name):
        hp = OmegaConf.to_container(_train_cfg(tiny_dataset, tmp_path, f"model={model}").model, resolve=True)
        hp.pop("_target_"), hp.pop("_convert_")
        torch.manual_seed(seed)
        m = MODULES[hp["net"]["name"]](**hp)
        torch.save({"hyper_parameters": dict(m.hparams), "state_dict": m.state_dict()}, tmp_path / name)
        return tmp_path / name

    a, b = save("edge_unet", 0, "a.ckpt"), save("edge_unet", 1, "b.ckpt")
    nets = [load_checkpoint(p).net.eval() for p in (a, b)]
    mult = nets[0].multiple
    x = torch.from_numpy(np.random.default_rng(0).random((1, 2, 2 * mult, 3 * mult)).astype(np.float32))
    with torch.no_grad():
        plain = [torch.softmax(n(x), 1)[:, 1].numpy() for n in nets]
        mirror = [torch.softmax(n(x.flip(3)), 1)[:, 1].flip(2).numpy() for n in nets]
    assert not np.allclose(plain[0], plain[1], atol=1e-3)     # the members differ, so the mean is a test
    assert not np.allclose(plain[0], mirror[0], atol=1e-3)    # and an untrained net is not mirror-symmetric
    import onnxruntime as ort

    def run(path):
        return ort.InferenceSession(str(path)).run(None, {"x": x.numpy()})[0]

    np.testing.assert_allclose(run(export_own_average([a], tmp_path / "f.onnx", flip=True)),
                               (plain[0] + mirror[0]) / 2, atol=1e-5)
    np.testing.assert_allclose(run(export_own_average([a, b], tmp_path / "ab.onnx", flip=False)),
                               (plain[0] + plain[1]) / 2, atol=1e-5)
    both = export_own_average([a, b], tmp_path / "abf.onnx", flip=True)
    np.testing.assert_allclose(run(both), np.mean(plain + mirror, 0), atol=1e-5)
    assert OnnxPerception(own=both, beta=0.6, threshold=0.5).available == ("own",)
    with pytest.raises(ValueError, match="at least 2"):
        export_own_average([a], tmp_path / "one.onnx", flip=False)
    with pytest.raises(ValueError, match="local_patch"):
        export_own_average([a, save("local_patch", 0, "l.ckpt")], tmp_path / "bad.onnx", flip=True)
    assert not (tmp_path / "one.onnx").exists() and not (tmp_path / "bad.onnx").exists()


def test_mirror_average_reads_the_mirrored_frames_pixel():
    """scripts/mirror_average.py: each V_d pixel averages its own P with the mirrored frame's P at
    the mirrored pixel; pixels the mirrored V_d lacks keep their plain reading."""
    sys.path.insert(0, str(ROOT / "scripts"))
    try:
        from mirror_average import Mirrored
    finally:
        sys.path.pop(0)

    class Fake:   # V_d: row 1 at columns 0, 1, 3; P = column / 10, + 0.5 where the frame is mirrored
        def probabilities(self, depth, z_ee, methods):
            vd = np.zeros((3, 4), bool)
            mirrored = depth[0, 0] == 1.0
            vd[1, [0, 1, 3] if not mirrored else [0, 2]] = True   # mirrors columns 3 and 1, not 0
            if mirrored:
                vd[2, 2] = True                                     # only in the mirrored frame
            r, c = np.nonzero(vd)
            return vd, {"own": c / 10 + (0.5 if mirrored else 0.0)}

    depth = np.zeros((3, 4), np.float32)
    depth[0, 3] = 1.0                       # so that the mirrored frame has depth[0, 0] == 1
    vd, p = Mirrored(Fake()).probabilities(depth, 0.0, ("own",))
    # pixel (1, c) pairs with the mirrored frame's (1, 3 - c), read as (3 - c) / 10 + 0.5;
    # (1, 0) has no partner (the mirrored V_d lacks (1, 3)) and keeps its plain 0.0
    np.testing.assert_allclose(p["own"], [0.0, (0.1 + 0.7) / 2, (0.3 + 0.5) / 2])
    assert vd.sum() == 3


@pytest.mark.parametrize("budget,epochs,max_time", [(["TRAIN_EPOCHS=3"], 3, None),
                                                     (["TRAIN_MINUTES=45"], 1000, "00:00:45:00"),
                                                     (["TRAIN_MINUTES=3"], 1000, "00:00:03:00"),
                                                     (["TRAIN_MINUTES=150"], 1000, "00:02:30:00")])
def test_make_training_budget_is_epochs_or_wall_clock(budget, epochs, max_time):
    # the Makefile's recipe line composes into the trainer budget it names (make -n: nothing runs),
    # and Lightning's Timer takes it (it wants two-digit hours and minutes: 00:00:3:00 failed)
    import shlex
    import shutil

    from clothsim.configs import compose

    if shutil.which("make") is None:
        pytest.skip("make is not installed")
    root = Path(__file__).resolve().parents[1]
    out = subprocess.run(["make", "-n", "-s", "-C", str(root), "train-scale-own", *budget],
                         capture_output=True, text=True, check=True).stdout
    line = next(ln for ln in out.splitlines() if "train.py" in ln and "model=edge_unet" in ln)
    args = shlex.split(line)
    overrides = [a for a in args[args.index("train.py") + 1:] if not a.startswith("hydra.")]
    cfg = compose("train", overrides)
    assert cfg.trainer.max_epochs == epochs
    assert cfg.trainer.max_time == max_time
    if max_time is not None:
        from lightning.pytorch.callbacks import Timer

        Timer(duration=max_time)


@pytest.mark.parametrize("minutes", ["2.5", "0", "45min"])
def test_make_training_minutes_must_be_whole(minutes):
    import shutil

    if shutil.which("make") is None:
        pytest.skip("make is not installed")
    root = Path(__file__).resolve().parents[1]
    r = subprocess.run(["make", "-n", "-s", "-C", str(root), "train-scale-own", f"TRAIN_MINUTES={minutes}"],
                       capture_output=True, text=True)
    assert r.returncode != 0
    assert f"TRAIN_MINUTES={minutes}: expected a whole number of minutes, at least 1" in r.stderr


def test_zoom_tta_at_zoom_one_gives_the_pipelines_probabilities_back(tiny_dataset, load_script):
    """scripts/zoom_tta.py: at zoom 1 the re-run V_d is the frame's and every pixel carries its own
    probability back, so the zoomed reading equals the pipeline's; at zoom 1.5 it is a probability
    per V_d pixel."""
    from clothsim.dataset import Dataset
    from edgenet.runtime import OnnxPerception

    zt = load_script("scripts/zoom_tta.py")
    pipe = OnnxPerception(own="models/own.onnx", beta=0.6, threshold=0.5, threads=1)
    n = 0
    for _, _, f in Dataset(tiny_dataset).frames():
        depth, z = f["depth_mm"].astype(np.float32) / 1000.0, float(f["z_ee"])
        vd, p = pipe.probabilities(depth, z, ("own",))
        if not vd.any():
            continue
        np.testing.assert_allclose(zt.zoomed_own(pipe, 1.0)(depth, vd, z), p["own"], atol=1e-6)
        q = zt.zoomed_own(pipe, 1.5)(depth, vd, z)
        assert q.shape == p["own"].shape and ((q >= 0) & (q <= 1)).all()
        n += 1
    assert n >= 3


def test_adabn_edges_adapts_on_the_runtimes_own_inputs_and_exports_what_it_reads(tiny_dataset, tmp_path,
                                                                                  load_script):
    """scripts/adabn_edges.py: the own net's inputs are tapped from the runtime (one per frame with a
    cloth, of a set's configurations only), the BatchNorm statistics adapted on them reach the ONNX
    export, and the runtime reads that export."""
    from types import SimpleNamespace

    from edgenet.adapt import adapt_batchnorm, batchnorms
    from edgenet.export import export_module
    from edgenet.lit import EdgeUNetModule
    from edgenet.runtime import OnnxPerception

    ab = load_script("scripts/adabn_edges.py")
    pp = OnnxPerception(own="models/own.onnx", beta=0.6, threshold=0.5, threads=1).pp
    torch.manual_seed(0)
    m = EdgeUNetModule(net={"name": "edge_unet", "widths": [4, 8], "context_dilations": [2]},
                       optimizer={"name": "adam", "lr": 1e-3}, preprocess=pp.to_dict()).eval()
    base = export_module(m, tmp_path / "base.onnx")
    frames = ab.set_frames(f"{tiny_dataset}:1:3", pp)
    assert set(frames.config.tolist()) == {1, 2} and len(frames) == 6
    cfg = SimpleNamespace(beta=0.6, threshold=0.5, threads=1)
    inputs = ab.own_inputs(base, frames, cfg)
    assert 3 <= len(inputs) <= 6 and all(x.shape[:2] == (1, 2) for x in inputs)
    assert all(set(torch.unique(x[0, 1]).tolist()) <= {0.0, 1.0} for x in inputs)    # channel 2 is V_d
    ad = adapt_batchnorm(m.net, inputs)
    first = batchnorms(ad)[0]
    assert not torch.allclose(first.running_mean, batchnorms(m.net)[0].running_mean)
    m.net = ad
    adapted = export_module(m, tmp_path / "adapted.onnx")
    pb = OnnxPerception(own=base, beta=0.6, threshold=0.5, threads=1)
    pa = OnnxPerception(own=adapted, beta=0.6, threshold=0.5, threads=1)
    depth = frames.depth_mm[0].astype(np.float32) / 1000.0
    vb, qb = pb.probabilities(depth, float(frames.z_ee[0]), ("own",))
    va, qa = pa.probabilities(depth, float(frames.z_ee[0]), ("own",))
    assert np.array_equal(vb, va) and vb.any()
    assert not np.allclose(qa["own"], qb["own"], atol=1e-4)
    with pytest.raises(SystemExit, match="outside 0:3"):
        ab.set_frames(f"{tiny_dataset}:2:7", pp)
    with pytest.raises(SystemExit, match="whole numbers"):
        ab.set_frames(f"{tiny_dataset}:2:", pp)


def test_compare_table3_pairs_two_runs_over_their_configurations(tmp_path, capsys, load_script):
    """scripts/compare_table3.py: the per-cloth accuracies and the paired difference of two runs'
    table3_configurations.csv; a run that scored other pixels is refused."""
    ct = load_script("scripts/compare_table3.py")

    def run(name, accs, pixels=100):
        d = tmp_path / name
        d.mkdir()
        rows = ["cloth,configuration,seed,shape_change,method,pixels,accuracy"]
        rows += [f"b,{i},{i},none,own,{pixels},{a}" for i, a in enumerate(accs)]
        rows += [f"b,{i},{i},none,local,{pixels},0.5" for i in range(len(accs))]
        (d / "table3_configurations.csv").write_text("\n".join(rows) + "\n")
        return str(d)

    base = run("base", [0.90, 0.80, 0.70, 0.60])
    cand = run("cand", [0.95, 0.85, 0.75, 0.55])       # +5 points on three, -5 on one
    assert ct.main([base, cand]) == 0
    line = capsys.readouterr().out.splitlines()[1]
    assert line.startswith("  b: 75.00 -> 77.50  (+2.50 [") and "better 3, worse 1" in line
    lo, hi = (float(x) for x in line.split("[")[1].split("]")[0].split(","))
    assert -5.0 <= lo <= 2.5 <= hi <= 5.0
    with pytest.raises(SystemExit, match="other configurations or pixels"):
        ct.main([base, run("other", [0.9, 0.8, 0.7, 0.6], pixels=99)])
    with pytest.raises(SystemExit, match="no rows for method 'fused'"):
        ct.main([base, cand, "--method", "fused"])
