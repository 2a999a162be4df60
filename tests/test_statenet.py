"""The learned corner-state classifier: its input window, training, ONNX export and runtime."""
import numpy as np
import pytest

from unfolding.statenet import CornerLocatorModel, CornerStateModel, heat_peak, lateral_input, to_frame, to_net

from .test_edgenet import _train_cfg

CFG = {"window_rel": 0.66, "min_window_px": 8, "max_window_px": 100, "size": 20, "lead": 0.15, "gamma": 0.35,
       "threshold": 0.5}


def _frame(rng, H=60, W=70):
    depth = (1.0 + 0.05 * rng.standard_normal((H, W))).astype(np.float32)
    mask = rng.random((H, W)) < 0.6
    rows, cols = np.nonzero(rng.random((H, W)) < 0.05)
    prob = rng.random(len(rows)).astype(np.float32)
    return depth, mask, rows, cols, prob


def test_right_window_is_the_mirror_of_the_left_one():
    rng = np.random.default_rng(0)
    depth, mask, rows, cols, prob = _frame(rng)
    W = depth.shape[1]
    for point in [(50, 30), (65, 5), (3, 58)]:           # partly outside the frame too
        right = lateral_input(depth, 1.0, mask, rows, cols, prob, point, "right", CFG)
        left = lateral_input(depth[:, ::-1], 1.0, mask[:, ::-1], rows, W - 1 - cols, prob,
                             (W - 1 - point[0], point[1]), "left", CFG)
        np.testing.assert_allclose(right, left, atol=1e-6)
        assert right.shape == (4, 20, 20) and right.dtype == np.float32


def _blank(H=60, W=70):
    """An empty frame: (depth, mask) of zeros."""
    return np.zeros((H, W), np.float32), np.zeros((H, W), bool)


def test_window_channels_keep_single_edge_pixels_and_the_band():
    depth, mask = _blank()
    mask[20:40, 30:50] = True
    depth[mask] = 1.1
    fixed = dict(CFG, min_window_px=40, max_window_px=40)
    x = lateral_input(depth, 1.0, mask, np.array([25, 35]), np.array([33, 44]), np.array([0.9, 0.1], np.float32),
                      (30, 30), "left", fixed)
    # one physical and one non-physical pixel survive the 2x pooling, each in its own channel
    assert x[2].sum() == 1 and x[3].sum() == 1 and x[2].max() == 1
    # depth is (depth - z_ee) / gamma on the silhouette, silhouette averaged
    assert x[0].max() == pytest.approx(0.1 / 0.35, rel=1e-5) and 0 < x[1].mean() < 1


def test_window_scales_with_the_silhouette():
    """The same cloth seen twice as large gives (nearly) the same input: the window is a fraction
    of the silhouette's height."""
    H, W = 80, 80
    mask = np.zeros((H, W), bool)
    mask[10:70, 20:50] = True
    mask[40:70, 50:60] = True                     # a step in the outline
    depth = np.where(mask, 1.05, 0).astype(np.float32)
    big_mask = np.kron(mask, np.ones((2, 2), bool))
    big_depth = np.kron(depth, np.ones((2, 2), np.float32))
    none = (np.zeros(0, int), np.zeros(0, int), np.zeros(0, np.float32))
    a = lateral_input(depth, 1.0, mask, *none, (20, 40), "left", CFG)
    b = lateral_input(big_depth, 1.0, big_mask, *none, (40, 80), "left", CFG)
    assert np.abs(a[:2] - b[:2]).mean() < 0.03, np.abs(a[:2] - b[:2]).mean()
    assert a[1].mean() > 0.2


def test_train_export_and_runtime_agree(tiny_dataset, tmp_path):
    import onnx
    import torch

    from unfolding.corners import analyse
    from unfolding.statetrain import build_samples, load_checkpoint, run

    over = ["model=corner_state", "model.input.min_window_px=16", "model.input.size=20", "model.input.min_cloth_px=20",
            "trainer.max_epochs=2", "callbacks.progress.refresh_rate=0", "logger=[]"]
    cfg = _train_cfg(tiny_dataset, tmp_path, *over)
    metric = run(cfg)
    assert metric is not None and 0.0 <= metric <= 1.0
    ckpts = sorted((tmp_path / "run").rglob("best-*.ckpt")) or sorted(tmp_path.rglob("best-*.ckpt"))
    assert ckpts, list(tmp_path.rglob("*"))
    mc = next(v for k, v in torch.load(ckpts[-1], weights_only=True)["callbacks"].items()
              if k.startswith("ModelCheckpoint"))
    assert metric == pytest.approx(float(mc["best_model_score"]))  # what sweepers get is the best epoch's
    onnx_path = next(tmp_path.rglob("model.onnx"))
    onnx.checker.check_model(onnx.load(onnx_path))
    module = load_checkpoint(ckpts[0])
    x, y, conf = build_samples(tiny_dataset, dict(module.hparams.input), progress=False)
    assert len(x) == 2 * 3 * 3 and set(np.unique(conf)) == {0, 1, 2}   # two sides of 3 views x 3 configurations
    with torch.no_grad():
        p_torch = torch.softmax(module(torch.from_numpy(x.astype(np.float32))), 1).numpy()
    m = CornerStateModel(onnx_path)
    p_onnx = m.sess.run(None, {"x": x.astype(np.float32)})[0]
    np.testing.assert_allclose(p_onnx, p_torch, atol=1e-5)
    # the runtime builds the same input from a frame and corners.analyse's output
    from clothsim.dataset import Dataset

    c = Dataset(tiny_dataset).configuration(0)
    lab = c["labels"][0]
    rr, cc = np.nonzero(lab)
    pr = (lab[rr, cc] == 1).astype(np.float32)
    ccfg = {"close_px": 2, "min_cloth_px": 20, "contour_px": 3, "tie_px": 1.0, "ring_px": 4, "ring_width_px": 1,
            "branch_pad_px": 1.5,
            "inner_px": 2, "reach_px": 1, "min_px": 1, "straight_deg": 135, "link_px": 1, "threshold": 0.5,
            "min_len_px": 3, "simplify_px": 1.0, "corner_angle_deg": 40, "min_segment_px": 2, "diagonal_px": 2,
            "junction_px": 1}
    a = analyse(c["depth"][0], float(c["z_ee"][0]), 0.35, rr, cc, pr, ccfg)
    probs = m.probabilities(c["depth"][0], float(c["z_ee"][0]), rr, cc, pr, a)
    np.testing.assert_allclose(probs["left"], p_onnx[0], atol=1e-5)
    np.testing.assert_allclose(probs["right"], p_onnx[1], atol=1e-5)
    # the controller with policy.pattern=learned (the default) judges the frame with it
    from omegaconf import OmegaConf

    from clothsim.configs import compose
    from unfolding.controller import OracleController

    ec = OmegaConf.to_container(compose("evaluate", [f"models.corner_state={onnx_path}", "policy.locator.states=[]",
                                                  "policy.locator.override_p=null"]),
                                resolve=True)
    assert ec["policy"]["pattern"] == "learned"
    ec["policy"]["corners"].update(ccfg)
    ctl = OracleController.from_config(ec)
    obs = {"depth": c["depth"][0], "intrinsics": c["intrinsics"][0], "extrinsics": c["extrinsics"][0],
           "gripper_poses": c["gripper_poses"][0], "grippers_closed": np.array([1, 0], np.int8)}
    d = ctl.act(obs, labels=lab)
    assert d.analysis is not None
    for s in ("left", "right"):
        assert d.analysis[s].reason.startswith("learned: ")
    # scripts/lateral_accuracy.py scores it on the mesh edges alone when there is no edge model
    import subprocess
    import sys

    r = subprocess.run([sys.executable, "scripts/lateral_accuracy.py", str(tiny_dataset), "--own", "none",
                        "--state-model", str(onnx_path), "--hidden-min-p", "0.55"], capture_output=True, text=True)
    assert r.returncode == 0, r.stderr
    scored = [ln.split(":")[0].strip() for ln in r.stdout.splitlines() if "of 18 lateral points" in ln]
    assert scored == ["oracle", "model_oracle", "model_oracle_minp"], r.stdout   # 2 sides x 3 views x 3 configurations
    # two state models: the later one compared with the first over resampled configurations (itself: no difference)
    r = subprocess.run([sys.executable, "scripts/lateral_accuracy.py", str(tiny_dataset), "--own", "none",
                        "--state-model", str(onnx_path), "--state-model", str(onnx_path), "--bootstrap", "50"],
                       capture_output=True, text=True)
    assert r.returncode == 0, r.stderr
    paired = [ln for ln in r.stdout.splitlines() if " - model0_" in ln]
    assert paired == ["model1_oracle - model0_oracle: +0.0 points, 95 % interval over 3 resampled configurations "
                      "[+0.0, +0.0]"], r.stdout
    # arms: groups of models (a recipe's seeds), pooled, the later compared with the first
    r = subprocess.run([sys.executable, "scripts/lateral_accuracy.py", str(tiny_dataset), "--own", "none",
                        "--arm", "one", str(onnx_path), "--arm", "again", str(onnx_path), "--bootstrap", "50"],
                       capture_output=True, text=True)
    assert r.returncode == 0, r.stderr
    assert "arm again - arm one (oracle): +0.0 points, 95 % interval over 3 resampled configurations [+0.0, +0.0]" \
        in r.stdout, r.stdout
    assert any(ln.startswith("arm one (oracle):") and "of 18 lateral-point readings (1 models)" in ln
               for ln in r.stdout.splitlines()), r.stdout
    r = subprocess.run([sys.executable, "scripts/lateral_accuracy.py", str(tiny_dataset), "--own", "none",
                        "--arm", "lonely"], capture_output=True, text=True)
    assert r.returncode == 2 and "--arm lonely: expected a name and at least one model" in r.stderr, r.stderr
    # a second run into the same folder sets the first run's checkpoints aside, as the edge models'
    # runs do (only the new best-*.ckpt stays where a glob looks); fine-tuning is refused by name
    ckpt_dir = ckpts[-1].parent
    old = {f.name: f.read_bytes() for f in ckpt_dir.glob("*.ckpt")}
    run(cfg)
    assert {f.name: f.read_bytes() for f in (ckpt_dir / "previous-1").glob("*.ckpt")} == old
    assert len(list(ckpt_dir.glob("best-*.ckpt"))) == 1
    with pytest.raises(ValueError, match="init_from=.*corner_state trains from scratch"):
        run(_train_cfg(tiny_dataset, tmp_path / "ft", *over, f"init_from={ckpts[-1]}"))


def test_runtime_rejects_missing_and_foreign_models(tmp_path):
    import torch

    with pytest.raises(FileNotFoundError, match="corner_state"):
        CornerStateModel(tmp_path / "none.onnx")
    (tmp_path / "junk.onnx").write_bytes(b"not a model")
    with pytest.raises(ValueError, match="junk.onnx"):
        CornerStateModel(tmp_path / "junk.onnx")
    torch.onnx.export(torch.nn.Linear(3, 2), (torch.zeros(1, 3),), str(tmp_path / "other.onnx"), input_names=["x"],
                      dynamo=False)
    with pytest.raises(ValueError, match="not a corner_state model"):
        CornerStateModel(tmp_path / "other.onnx")


@pytest.mark.parametrize("side", ["left", "right"])
@pytest.mark.parametrize("window", [20, 40])
def test_net_coordinates_are_where_lateral_input_draws_a_pixel(side, window):
    """to_net maps a frame pixel to where lateral_input puts it (mirrored on the right), and
    to_frame inverts it: the locator's targets and peaks share the window's geometry."""
    H, W = 60, 70
    depth, mask = np.ones((H, W), np.float32), np.ones((H, W), bool)
    cfg = dict(CFG, min_window_px=window, max_window_px=window)
    point = (40, 30)
    for pix in [(41, 25), (45, 33), (38, 21)] if side == "left" else [(39, 25), (35, 33), (42, 21)]:
        x = lateral_input(depth, 1.0, mask, np.array([pix[1]]), np.array([pix[0]]), np.array([0.9], np.float32),
                          point, side, cfg)
        lit = np.argwhere(x[2] > 0)                   # (row, col) of the net pixels it touches
        xy = to_net([pix], point, side, window, cfg)[0]
        assert len(lit) and np.abs(lit[:, ::-1] - xy).max() <= 0.5 + 1e-9, (lit, xy)
        np.testing.assert_allclose(to_frame([xy], point, side, window, cfg)[0], pix, atol=1e-9)


def test_heat_peak_refines_the_argmax_cell():
    heat = np.zeros((10, 10))
    heat[4, 6], heat[4, 7] = 0.6, 0.4          # peak between cells 6 and 7 of row 4
    x, y = heat_peak(heat / heat.sum(), 20)    # stride 2 net px per cell
    assert x == pytest.approx((6.4 + 0.5) * 2 - 0.5) and y == pytest.approx((4 + 0.5) * 2 - 0.5)


def test_locator_trains_exports_and_finds_corners_in_the_frame(tiny_dataset, tmp_path):
    import onnx
    import torch

    from clothsim.dataset import Dataset
    from unfolding.corners import lateral_pixels, outline, silhouette
    from unfolding.statenet import window_size
    from unfolding.statetrain import build_samples, load_checkpoint, run

    over = ["model=corner_locator", "model.input.min_window_px=16", "model.input.size=20",
            "model.input.min_cloth_px=20", "model.net.widths=[8,16,16]", "trainer.max_epochs=2",
            "callbacks.progress.refresh_rate=0", "logger=[]"]
    metric = run(_train_cfg(tiny_dataset, tmp_path, *over))
    assert metric is not None and 0.0 <= metric <= 1.0
    ckpts = sorted(tmp_path.rglob("best-*.ckpt"))
    onnx_path = next(tmp_path.rglob("model.onnx"))
    onnx.checker.check_model(onnx.load(onnx_path))
    module = load_checkpoint(ckpts[-1], "corner_locator")
    with pytest.raises(ValueError, match="not a corner_state checkpoint"):
        load_checkpoint(ckpts[-1])
    inp = dict(module.hparams.input)
    x, y, conf, k = build_samples(tiny_dataset, inp, progress=False, corners=True)
    assert k.shape == (len(x), 2, 2) and np.isfinite(k).any()
    # the targets, mapped back to the frame, are the dataset's free-corner pixels
    c = Dataset(tiny_dataset).configuration(0)
    hc, depth, z = int(c["held_corner"]), c["depth"][0], float(c["z_ee"][0])
    mask = silhouette(depth, z, float(inp["gamma"]), int(inp["close_px"]))
    lat = lateral_pixels(outline(mask), float(inp["tie_px"]))
    for j, side in enumerate(("left", "right")):
        ok = np.isfinite(k[j, :, 0])
        back = to_frame(k[j][ok], lat[side], side, window_size(mask, inp), inp)
        np.testing.assert_allclose(back, c["corner_pixels"][0][[(hc + 1) % 4, (hc + 3) % 4]][ok], atol=1e-3)
        assert c["corner_visible"][0][[(hc + 1) % 4, (hc + 3) % 4]][ok].all()
    assert np.isfinite(k[:2, :, 0]).any()      # the round trip above checked at least one corner
    # ONNX probabilities equal the Lightning module's
    xt = torch.from_numpy(x.astype(np.float32))
    with torch.no_grad():
        heat, pres = module.net(xt)
        heat_t = torch.softmax(heat.flatten(1), 1).view_as(heat).numpy()
        pres_t = torch.sigmoid(pres).numpy()
    m = CornerLocatorModel(onnx_path)
    heat_o, pres_o = m.sess.run(None, {"x": x.astype(np.float32)})
    assert heat_o.shape == (len(x), 10, 10)
    np.testing.assert_allclose(heat_o, heat_t, atol=1e-5)
    np.testing.assert_allclose(pres_o, pres_t, atol=1e-5)
    np.testing.assert_allclose(heat_o.sum((1, 2)), 1.0, atol=1e-5)
    # the runtime: per side, the peak in frame pixels and P(present), from the same window
    lab = c["labels"][0]
    rr, cc = np.nonzero(lab)
    pr = (lab[rr, cc] == 1).astype(np.float32)

    class _Lat:
        def __init__(self, px):
            self.pixel = px

    an = {"mask": mask, "left": _Lat(lat["left"]), "right": _Lat(lat["right"])}
    got = m.locations(depth, z, rr, cc, pr, an)
    for j, side in enumerate(("left", "right")):
        want = to_frame([heat_peak(heat_o[j], 20)], lat[side], side, window_size(mask, inp), inp)[0]
        assert np.abs(np.subtract(got[side][0], want)).max() <= 0.5 + 1e-9
        assert got[side][1] == pytest.approx(float(pres_o[j]), abs=1e-6)
    # a model of the other kind is refused by name
    with pytest.raises(ValueError, match="not a corner_state model"):
        CornerStateModel(onnx_path)
    with pytest.raises(FileNotFoundError, match="corner_locator"):
        CornerLocatorModel(tmp_path / "none.onnx")


def test_relief_augmentation_scales_only_the_depth_channel():
    import torch
    from clothsim.configs import compose
    from omegaconf import OmegaConf

    from unfolding.statetrain import CornerStateModule
    cfg = OmegaConf.to_container(compose("train", ["model=corner_state"]).model, resolve=True)
    assert cfg["augment"]["relief"] == [0.6, 1.25]               # the default
    aug = dict(cfg["augment"], flip_edges=0.0, shift_px=0, relief=[0.5, 0.8])
    m = CornerStateModule(net=cfg["net"], input=cfg["input"], optimizer=cfg["optimizer"], augment=aug)
    torch.manual_seed(0)
    x = torch.rand(16, 4, 80, 80) * 2 - 1
    x[:, 1:] = (x[:, 1:] > 0).float()
    y, shift = m._augment(x.clone())
    assert shift == (0, 0)
    assert torch.equal(y[:, 1:], x[:, 1:])                      # silhouette and edges untouched
    ratio = (y[:, 0] / x[:, 0]).flatten(1)                       # one factor per window
    assert torch.allclose(ratio.min(1).values, ratio.max(1).values, atol=1e-5)
    f = ratio[:, 0]
    assert (f >= 0.5 - 1e-6).all() and (f <= 0.8 + 1e-6).all() and f.std() > 0
    m.hparams.augment["relief"] = None                           # off: the depth is as given
    assert torch.equal(m._augment(x.clone())[0], x)


def test_extra_datasets_can_train_only_keeping_the_validation_split(tiny_dataset):
    from clothsim.configs import compose
    from omegaconf import OmegaConf

    from unfolding.statetrain import CornerStateData

    cfg = compose("train", ["model=corner_state", "model.input.min_window_px=16", "model.input.size=20",
                            "model.input.min_cloth_px=20"])
    inp = OmegaConf.to_container(cfg.model.input, resolve=True)

    def split(**kw):
        dm = CornerStateData(dataset_dir=str(tiny_dataset), input=inp, val_fraction=0.34, progress=False, **kw)
        dm.setup()
        return dm.train_ds.tensors[0].numpy(), dm.val_ds.tensors[0].numpy()

    train0, val0 = split()
    train1, val1 = split(extra_dirs=[str(tiny_dataset)], extra_split=False)
    np.testing.assert_array_equal(val1, val0)                 # the same held-out frames
    assert len(train1) == len(train0) + len(train0) + len(val0)   # every extra configuration trains
    _, val2 = split(extra_dirs=[str(tiny_dataset)], extra_split=True)
    assert len(val2) == 2 * len(val0)                         # round(0.34 x 6) = 2 configurations of 6
    with pytest.raises(ValueError, match="extra_split=false"):
        CornerStateData(dataset_dir=str(tiny_dataset), input=inp, max_configurations=1, progress=False,
                        extra_dirs=[str(tiny_dataset)], extra_split=False).setup()


def test_ensemble_export_averages_its_members_probabilities(tmp_path):
    import torch

    from unfolding.statetrain import CornerStateModule, export_ensemble

    inp = dict(CFG, close_px=2, tie_px=1.0, min_cloth_px=20, size=16)
    kw = dict(net={"name": "corner_state", "widths": [4, 8], "hidden": 8, "dropout": 0.0},
              optimizer={"name": "adamw", "lr": 1e-3}, augment={})
    paths = []
    for k in range(3):
        torch.manual_seed(k)
        m = CornerStateModule(input=inp, **kw)
        p = tmp_path / f"m{k}.ckpt"
        torch.save({"hyper_parameters": dict(m.hparams), "state_dict": m.state_dict()}, p)
        paths.append(p)
    out = export_ensemble(paths, tmp_path / "ens" / "model.onnx")
    x = np.random.default_rng(0).random((5, 4, 16, 16)).astype(np.float32)
    from unfolding.statetrain import load_checkpoint

    with torch.no_grad():
        each = [torch.softmax(load_checkpoint(p)(torch.from_numpy(x)), 1).numpy() for p in paths]
    got = CornerStateModel(out).sess.run(None, {"x": x})[0]
    np.testing.assert_allclose(got, np.mean(each, 0), atol=1e-5)
    assert not np.allclose(each[0], each[1], atol=1e-3)      # the members differ, so the mean is a test
    np.testing.assert_allclose(got.sum(1), 1.0, atol=1e-5)
    with pytest.raises(ValueError, match="at least 2"):
        export_ensemble(paths[:1], tmp_path / "one.onnx")
    m = CornerStateModule(input=dict(inp, window_rel=0.5), **kw)
    torch.save({"hyper_parameters": dict(m.hparams), "state_dict": m.state_dict()}, tmp_path / "other.ckpt")
    with pytest.raises(ValueError, match="other.ckpt builds another input window"):
        export_ensemble([paths[0], tmp_path / "other.ckpt"], tmp_path / "bad.onnx")
    assert not (tmp_path / "bad.onnx").exists()


def test_detail_channel_is_the_relief_about_the_windows_median():
    depth, mask = _blank()
    mask[10:50, 30:60] = True
    depth[mask] = 1.10
    depth[10:30, 30:40] = 1.08                      # a flap 2 cm in front of the cloth
    depth[30:50, 30:40] = 1.30                      # and a part 20 cm behind it: clipped
    rows, cols, prob = np.array([25, 35]), np.array([33, 44]), np.array([0.9, 0.1], np.float32)
    fixed = dict(CFG, min_window_px=40, max_window_px=40, size=40)
    plain = lateral_input(depth, 1.0, mask, rows, cols, prob, (30, 30), "left", fixed)
    x = lateral_input(depth, 1.0, mask, rows, cols, prob, (30, 30), "left", dict(fixed, detail_m=0.04))
    assert plain.shape == (4, 40, 40) and x.shape == (5, 40, 40)
    np.testing.assert_array_equal(x[:4], plain)                    # the other channels are unchanged
    # window rows 0..39 = frame rows 10..49, cols 0..39 = frame cols 24..63
    assert x[4, 5, 10] == pytest.approx(-0.5, abs=1e-5)            # (1.08 - 1.10) / 0.04
    assert x[4, 25, 10] == pytest.approx(1.0)                      # clipped
    assert x[4, 5, 25] == pytest.approx(0.0, abs=1e-6)             # the median surface
    assert x[4, 5, 2] == 0.0                                       # off the cloth
    assert x[4].min() >= -1 and x[4].max() <= 1
    # pooled to the net's size like the depth channel (2x2 area means here)
    half = dict(fixed, size=20)
    y = lateral_input(depth, 1.0, mask, rows, cols, prob, (30, 30), "left", dict(half, detail_m=0.04))
    assert y.shape == (5, 20, 20)
    np.testing.assert_array_equal(y[:4], lateral_input(depth, 1.0, mask, rows, cols, prob, (30, 30), "left", half))
    np.testing.assert_allclose(y[4], x[4].reshape(20, 2, 20, 2).mean((1, 3)), atol=1e-6)


def test_arms_pool_their_members_and_compare_accuracies(load_script):
    """lateral_accuracy's arms: counts summed over members per configuration; the difference is of
    accuracies, so arms of unequal size compare (hand-counted)."""
    la = load_script("scripts/lateral_accuracy.py")
    hits = {"model0_own": {0: [5, 10], 1: [6, 10]}, "model1_own": {0: [7, 10], 1: [8, 10]},
            "model2_own": {0: [9, 10], 1: [9, 10]}}
    pair = la.arm_hits(hits, ["model0_own", "model1_own"])
    assert pair == {0: [12, 20], 1: [14, 20]}                    # 26 of 40: 65 %
    d, lo, hi, n = la.rate_difference(pair, hits["model2_own"], 300)
    assert n == 2 and d == pytest.approx(100 * (18 / 20 - 26 / 40))  # 90 % - 65 %
    assert lo <= d <= hi
    assert la.rate_difference(pair, pair, 50)[:3] == (0.0, 0.0, 0.0)
    with pytest.raises(ValueError, match="same units"):
        la.rate_difference(pair, {0: [1, 2]}, 10)


def test_adapt_states_reads_the_planners_windows_and_no_state_of_the_adaptation_frames(tiny_dataset, load_script):
    """scripts/adapt_states.py: windows are lateral_input's on the own model's edges, one row per
    lateral point (slot -1 where the analysis found none, scored as read unknown); labelled=False
    reads no states."""
    import torch

    from clothsim.dataset import Dataset
    from unfolding.views import ViewReader

    ab = load_script("scripts/adapt_states.py")
    inp = dict(CFG, close_px=2, tie_px=1.0, min_cloth_px=20)
    reader = ViewReader(own="models/own.onnx")
    x, y, cfgs, slots = ab.windows(reader, f"{tiny_dataset}:1:3", inp, labelled=True)
    ds = Dataset(tiny_dataset)
    assert len(y) == 2 * 3 * 2 and set(cfgs.tolist()) == {1, 2} and (slots >= 0).any()
    c = ds.configuration(1)
    assert y[:6].tolist() == [int(c[f"{s}_state"][v]) for v in range(3) for s in ("left", "right")]
    j = int(np.flatnonzero(slots >= 0)[0])           # row j: configuration 1 or 2, view j // 2, side j % 2
    cj = ds.configuration(int(cfgs[j]))
    v, side = (j % 6) // 2, ("left", "right")[j % 2]
    view = reader.read(cj, v, "own")
    want = lateral_input(view.depth, view.z_ee, view.analysis["mask"], view.rows, view.cols, view.prob,
                         view.analysis[side].pixel, side, inp)
    np.testing.assert_array_equal(x[slots[j]], want)

    class NoStates(Dataset):      # the adaptation frames as a robot has them: no ground truth at all
        def configuration(self, i):
            return {k: v for k, v in super().configuration(i).items() if not k.endswith("_state")}

    ab.Dataset = NoStates
    _, y0, _, slots0 = ab.windows(reader, f"{tiny_dataset}:1:3", inp, labelled=False)
    assert (y0 == -1).all() and np.array_equal(slots0, slots)
    with pytest.raises(KeyError):
        ab.windows(reader, f"{tiny_dataset}:1:3", inp, labelled=True)
    with pytest.raises(SystemExit, match="whole numbers"):
        ab.parse_set(f"{tiny_dataset}:1:x")
    pred = ab.predict(lambda t: torch.zeros(len(t), 5), x, slots)       # every window read real_corner
    assert (pred[slots < 0] == 4).all() and (pred[slots >= 0] == 0).all()


def test_paired_difference_resamples_whole_configurations(load_script):
    la = load_script("scripts/lateral_accuracy.py")
    ref, other = {0: [5, 10], 1: [5, 10]}, {0: [6, 10], 1: [5, 10]}
    d, lo, hi, n = la.paired_difference(ref, other, 400)
    # +1 correct of 20 points; resampling two configurations gives +0, +5 or +10 points
    assert (d, lo, hi, n) == (5.0, 0.0, 10.0, 2)


def test_state_tta_averages_the_nets_probabilities_over_training_augmentations(tmp_path):
    import torch

    from unfolding.statenet import check_tta, tta_views
    from unfolding.statetrain import CornerStateModule, export

    inp = dict(CFG, close_px=2, tie_px=1.0, min_cloth_px=20, size=16)
    torch.manual_seed(0)
    m = CornerStateModule(input=inp, net={"name": "corner_state", "widths": [4, 8], "hidden": 8, "dropout": 0.0},
                          optimizer={"name": "adamw", "lr": 1e-3}, augment={}).eval()
    path = export(m, tmp_path / "model.onnx")
    x = (np.random.default_rng(0).random((2, 4, 16, 16)).astype(np.float32) * 2 - 1)
    tta = {"relief": [0.5, 1.0], "shift_px": 2}
    views = tta_views(x, check_tta(tta))
    assert views.shape == (10 * 2, 4, 16, 16)        # 2 factors x 5 shifts, each of the 2 windows
    np.testing.assert_allclose(views[2 * 5:2 * 5 + 2], x)                # factor 1, no shift: the windows
    np.testing.assert_allclose(views[0:2, 0], x[:, 0] * 0.5)             # factor 0.5 scales the depth only
    np.testing.assert_allclose(views[0:2, 1:], x[:, 1:])
    np.testing.assert_allclose(views[2:4], np.roll(x * [[[[0.5]], [[1]], [[1]], [[1]]]], (2, 0), axis=(2, 3)))
    with torch.no_grad():
        want = torch.softmax(m(torch.from_numpy(views)), 1).numpy().reshape(10, 2, -1).mean(0)
    got = CornerStateModel(path, tta=tta)._infer(x)[0]
    np.testing.assert_allclose(got, want, atol=1e-5)
    plain = CornerStateModel(path)._infer(x)[0]
    assert not np.allclose(got, plain, atol=1e-4)     # the augmented copies change the reading
    np.testing.assert_allclose(CornerStateModel(path, tta={"relief": [1.0], "shift_px": 0})._infer(x)[0], plain,
                               atol=1e-6)
    from clothsim.configs import compose
    from omegaconf import OmegaConf

    from unfolding.controller import state_model
    over = "policy.state_tta={relief:[0.5,1.0],shift_px:2}"
    for overrides, want in [([], None), ([over], check_tta(tta))]:      # off by default; the override reaches the model
        pol = OmegaConf.to_container(compose("evaluate", overrides).policy, resolve=True)
        assert state_model({"corner_state": str(path)}, pol).tta == want
    for bad, msg in [({"relief": [0.0]}, "relief must be"), ({"relief": [1.0], "shift_px": -1}, "shift_px must be"),
                     ({"scales": [1.0]}, "state_tta must be"), ([1.0], "state_tta must be")]:
        with pytest.raises(ValueError, match=msg):
            CornerStateModel(path, tta=bad)


def test_flip_segments_swaps_whole_runs_of_one_edge_class():
    import torch

    from unfolding.statetrain import flip_segments

    e = torch.zeros(1, 2, 12, 12)
    e[0, 0, 2, 1:6] = 1          # a physical run
    e[0, 0, 8, 1:6] = 1          # another physical run
    e[0, 1, 2:7, 9] = 1          # a non-physical run
    np.testing.assert_array_equal(flip_segments(e, 0.0).numpy(), e.numpy())
    np.testing.assert_array_equal(flip_segments(e, 1.0).numpy(), e.numpy()[:, ::-1])
    seen = set()
    for seed in range(40):
        torch.manual_seed(seed)
        f = flip_segments(e, 0.5)[0].numpy()
        assert f.sum() == e.sum() and ((f[0] > 0) & (f[1] > 0)).sum() == 0    # moved, not lost or doubled
        runs = [(0, np.s_[2, 1:6]), (0, np.s_[8, 1:6]), (1, np.s_[2:7, 9])]
        state = []
        for k, where in runs:
            kept, moved = f[k][where], f[1 - k][where]
            assert kept.all() or moved.all()          # a run is swapped whole or not at all
            state.append(bool(moved.all()))
        seen.add(tuple(state))
    assert len(seen) > 4                              # the runs are drawn independently


def test_view_agreement_counts_a_misreading_after_a_misreading_circularly(load_script):
    va = load_script("scripts/view_agreement.py")
    w = np.zeros((1, 2, 4), bool)
    w[0, 0, [0, 1]] = True            # left: two neighbouring views misread
    w[0, 1, 3] = True                 # right: the last view, whose next view (circularly) is view 0
    p, q, k = va.conditional_rates(w, 1)
    assert (p, k) == (3 / 8, 3) and q == pytest.approx(1 / 3)     # only left 0 -> 1 repeats
    p, q, k = va.conditional_rates(w, 3)
    assert q == pytest.approx(1 / 3)                               # left 1 -> 0 (1 + 3 = 4 = 0)


def test_view_agreement_second_look_replays_look_again_on_turned_views(load_script):
    va = load_script("scripts/view_agreement.py")
    # one configuration, 4 views; classes 0 real, 1 backward, 2 visible, 3 hidden, 4 unknown
    pred = np.array([[[2, 1, 0, 1], [1, 1, 1, 1]]])        # left reads visible, -, real, -; right backward
    p = np.array([[[0.6, 0.9, 0.95, 0.9], [0.9, 0.9, 0.9, 0.9]]])
    wrong = np.zeros((1, 2, 4), bool)
    wrong[0, 0, 0] = True                                  # the unsure visible reading in view 0 is wrong
    # a sure reading is never looked past; an unsure one with nothing else to act on is
    assert va.acted_reading(pred[0, :, 2], p[0, :, 2], 0.8) == (0, False)
    assert va.acted_reading(pred[0, :, 0], p[0, :, 0], 0.8) == (0, True)
    assert va.acted_reading(pred[0, :, 1], p[0, :, 1], 0.8) is None
    # turned by 2 views: view 2's sure real corner is acted on, and it is right
    o = va.second_look(pred, p, wrong, 0.8, lag=2, looks=2)
    assert o == dict(triggered=1, first_wrong=1, acted=1, right=1, none=0, sure=1, first_right_acted=0)
    # turned by 1 view: view 1 has nothing to act on, so the replay stops there
    o = va.second_look(pred, p, wrong, 0.8, lag=1, looks=2)
    assert (o["triggered"], o["acted"], o["none"]) == (1, 0, 1)
    # no turns allowed beyond a view that is unsure again: lag 4 comes back to view 0, acted on unsure
    o = va.second_look(pred, p, wrong, 0.8, lag=4, looks=1)
    assert (o["acted"], o["right"], o["sure"]) == (1, 0, 0)


def test_view_reader_reads_a_stored_view_as_the_planner_does(tiny_dataset):
    """unfolding.views: the offline scripts' edges and analysis of a view equal the pieces' own."""
    from clothsim.dataset import Dataset, held_pixel
    from edgenet.runtime import OnnxPerception
    from unfolding.corners import PHYSICAL, analyse
    from unfolding.views import ViewReader

    c = Dataset(tiny_dataset).configuration(0)
    views = ViewReader(own="models/own.onnx")
    ccfg, gamma = views.cfg["policy"]["corners"], views.cfg["world"]["labels"]["gamma"]
    assert gamma == views.gamma and 0 < gamma < 1
    lab = c["labels_exact"][1]
    rr, cc = np.nonzero(lab)
    r = OnnxPerception(own="models/own.onnx", beta=views.cfg["beta"], threshold=views.cfg["threshold"]).predict(
        c["depth"][1], float(c["z_ee"][1]), "own")
    for source, (er, ec, ep) in (("exact", (rr, cc, (lab[rr, cc] == PHYSICAL).astype(np.float32))),
                                 ("own", (r.rows, r.cols, r.prob))):
        view = views.read(c, 1, source)
        np.testing.assert_array_equal(view.rows, er)
        np.testing.assert_array_equal(view.cols, ec)
        np.testing.assert_allclose(view.prob, ep)
        want = analyse(c["depth"][1], float(c["z_ee"][1]), gamma, er, ec, ep, ccfg, held_px=held_pixel(c, 1))
        for s in ("left", "right"):
            assert view.analysis[s].state == want[s].state and view.analysis[s].pixel == want[s].pixel
        depth, z, *_ = view                     # unpacks as a corner model's arguments
        assert np.array_equal(depth, c["depth"][1]) and z == float(c["z_ee"][1])
    assert set(np.unique(views.read(c, 1, "exact").prob)) <= {0.0, 1.0}
    with pytest.raises(ValueError, match="edge source must be one of"):
        views.read(c, 0, "mesh")
    with pytest.raises(ValueError, match="needs the own edge model"):
        ViewReader().read(c, 0)
    # an override reaches the reader's config, and a composed config is taken as it is
    assert ViewReader(overrides=["policy.corners.close_px=7"]).ccfg["close_px"] == 7
    assert ViewReader(cfg=views.cfg).cfg is views.cfg


def test_context_channels_are_a_wider_window_about_the_same_point():
    """model.input.context_rel: channels 4-7 are the plain input of a window context_rel of the
    silhouette's height wide (clamped by max_context_px); the first four are unchanged; the edge
    flips reach both windows' edges and the relief factor both depths; detail_m with it is refused."""
    import torch
    from clothsim.configs import compose
    from omegaconf import OmegaConf

    from unfolding.statenet import channels, window_size
    from unfolding.statetrain import CornerStateModule

    depth, mask = _blank()
    mask[10:50, 30:60] = True                       # silhouette 40 px high
    depth[mask] = 1.10
    rows, cols, prob = np.array([25, 35, 12]), np.array([33, 44, 58]), np.array([0.9, 0.1, 0.8], np.float32)
    cfg = dict(CFG, window_rel=0.5, min_window_px=8, max_window_px=100, size=20)
    plain = lateral_input(depth, 1.0, mask, rows, cols, prob, (30, 30), "left", cfg)
    ctx = dict(cfg, context_rel=1.0, max_context_px=100)
    x = lateral_input(depth, 1.0, mask, rows, cols, prob, (30, 30), "left", ctx)
    assert x.shape == (8, 20, 20) and len(channels(ctx)) == 8 and channels(ctx)[4] == "context_depth"
    np.testing.assert_array_equal(x[:4], plain)
    assert window_size(mask, ctx) == 20 and window_size(mask, ctx, context=True) == 40
    wide = lateral_input(depth, 1.0, mask, rows, cols, prob, (30, 30), "left", dict(cfg, window_rel=1.0))
    np.testing.assert_array_equal(x[4:], wide)
    assert x[6].sum() > plain[2].sum()              # the wider window holds the far physical pixel too
    assert window_size(mask, dict(ctx, max_context_px=30), context=True) == 30
    with pytest.raises(ValueError, match="detail_m and model.input.context_rel"):
        lateral_input(depth, 1.0, mask, rows, cols, prob, (30, 30), "left", dict(ctx, detail_m=0.04))
    # training's augment: flips in both edge pairs, one relief factor for both depth channels
    m_cfg = OmegaConf.to_container(compose("train", ["model=corner_state", "model.input.context_rel=1.0"]).model,
                                   resolve=True)
    aug = dict(m_cfg["augment"], flip_edges=0.5, shift_px=0, relief=[0.5, 0.8])
    m = CornerStateModule(net=m_cfg["net"], input=m_cfg["input"], optimizer=m_cfg["optimizer"], augment=aug)
    assert m.net(torch.zeros(2, 8, 80, 80)).shape == (2, 5)
    torch.manual_seed(0)
    t = torch.zeros(4, 8, 80, 80)
    t[:, 0] = t[:, 4] = -0.5
    t[:, 2, 10:20, 10] = t[:, 6, 30:50, 40] = 1  # physical runs in both windows
    y, _ = m._augment(t.clone())
    assert (y[:, 3] > 0).any() and (y[:, 7] > 0).any()            # some of each window's edges flipped
    assert torch.equal(y[:, 2] + y[:, 3], t[:, 2] + t[:, 3]) and torch.equal(y[:, 6] + y[:, 7], t[:, 6] + t[:, 7])
    assert torch.allclose(y[:, 0], y[:, 4]) and not torch.allclose(y[:, 0], t[:, 0])


def test_state_confusions_draws_the_windows_of_a_confusion(tiny_dataset, tmp_path, load_script):
    """scripts/state_confusions.py: the picture of a window (depth grey on the silhouette, edge
    classes coloured), and on a dataset the counts it prints add up and its PNG is written."""
    import subprocess
    import sys

    from clothsim.dataset import Dataset
    from clothsim.states import STATE_NAMES

    sc = load_script("scripts/state_confusions.py")
    x = np.zeros((4, 10, 10), np.float32)
    x[1, 2:8, 2:8] = 1
    x[0, 2:8, 2:8] = -1.0                          # nearest: darkest cloth grey
    x[2, 3, 3] = x[3, 4, 4] = 1
    im = sc.window_picture(x, scale=2)
    assert im.shape == (20, 20, 3) and im.dtype == np.uint8
    assert tuple(im[0, 0]) == (25, 25, 25) and tuple(im[5, 5]) == (70, 70, 70)
    assert tuple(im[6, 6]) == (0, 220, 0) and tuple(im[8, 8]) == (230, 30, 30)

    ds = Dataset(tiny_dataset)
    states = np.concatenate([np.r_[ds.configuration(i)["left_state"], ds.configuration(i)["right_state"]]
                             for i in range(len(ds))])
    true = int(np.bincount(states, minlength=5).argmax())
    read = (true + 1) % 5
    out = tmp_path / "conf.png"
    r = subprocess.run([sys.executable, "scripts/state_confusions.py", str(tiny_dataset), "--state-model",
                        "models/corner_state.onnx", "--edges", "exact", "--true", STATE_NAMES[true],
                        "--read", STATE_NAMES[read], "--max", "2", "--out", str(out)], capture_output=True, text=True)
    assert r.returncode == 0, r.stderr
    import re
    m = re.search(r"(\d+) \w+ points \(exact edges\): (\d+) read \w+, (\d+) read right; drawn (\d+) and (\d+)", r.stdout)
    assert m, r.stdout
    n, k_read, k_right, d_read, d_right = (int(g) for g in m.groups())
    assert 0 < n <= int((states == true).sum()) and k_read + k_right <= n
    assert d_read == min(k_read, 2) and d_right == min(k_right, 2)
    assert out.exists() and out.stat().st_size > 0
    r = subprocess.run([sys.executable, "scripts/state_confusions.py", str(tiny_dataset), "--state-model",
                        "models/corner_state.onnx", "--true", "unknown", "--read", "unknown", "--out", str(out)],
                       capture_output=True, text=True)
    assert r.returncode == 2 and "--true and --read must differ" in r.stderr


def test_corner_models_read_the_optimizer_and_scheduler_from_their_config():
    """model.scheduler reaches the corner-state classifier (and the corner locator, which inherits
    its model group) through edgenet.lit.optimizers, as it reaches the edge models: the cosine
    schedule decays the rate to eta_min over T_max epochs; a wrong name is refused by key."""
    import hydra
    import torch

    from clothsim.configs import compose
    from edgenet.lit import optimizers

    cfg = compose("train", ["model=corner_state"])
    assert cfg.model.scheduler is None                   # the release's recipe: a constant rate
    assert isinstance(hydra.utils.instantiate(cfg.model).configure_optimizers(), torch.optim.AdamW)
    cfg = compose("train", ["model=corner_state", "model.scheduler={name:cosine,T_max:4}"])
    got = hydra.utils.instantiate(cfg.model).configure_optimizers()
    opt, sch = got["optimizer"], got["lr_scheduler"]
    assert isinstance(opt, torch.optim.AdamW) and opt.param_groups[0]["lr"] == pytest.approx(1e-3)
    lrs = []
    for _ in range(4):
        opt.step()
        sch.step()
        lrs.append(opt.param_groups[0]["lr"])
    assert lrs[0] == pytest.approx(1e-3 * (1 + np.cos(np.pi / 4)) / 2) and lrs[-1] == pytest.approx(0.0, abs=1e-12)
    loc = hydra.utils.instantiate(compose("train", ["model=corner_locator", "model.scheduler={name:cosine,T_max:4}"]).model)
    assert "lr_scheduler" in loc.configure_optimizers()
    p = [torch.nn.Parameter(torch.zeros(1))]
    with pytest.raises(KeyError, match="model.scheduler.name"):
        optimizers(p, {"name": "adamw", "lr": 1e-3}, {"name": "step"})
    with pytest.raises(KeyError, match="model.optimizer.name"):
        optimizers(p, {"name": "lion", "lr": 1e-3}, None)
