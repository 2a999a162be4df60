"""Random and Hough forests of seed 000's pixel tests: learning, chance level, reproducibility,
files, the curvature channel, the towel models and training through train.py's recipe."""
import json
import subprocess
import sys
import zipfile
from pathlib import Path

import numpy as np
import pytest

from forests import Forest, HoughForest, load_model, pixeltests as pt, save_model
from forests.channels import mean_curvature
from forests.io import FORMAT
from tests.conftest import TINY

ROOT = Path(__file__).resolve().parents[1]
OUT = dict(outside_depth=10.0, outside_curvature=1000.0)
SMALL = dict(trees=4, tests=60, thresholds=10, min_samples=2, max_depth=None, subset=0.8,
             test_mix=[1, 1, 1], mode="bbox", max_offset=None, seed=0, **OUT)


def _blob_images(n, size, rng, visible=None, amplitude=0.08, sigma=2.0, pos=None):
    """Depth images of a plane at 1 m with a bump toward the camera at pos (normalised, random
    by default)."""
    yy, xx = np.mgrid[0:size, 0:size]
    pos = rng.uniform(0.15, 0.85, (n, 2)) if pos is None else pos
    D = np.full((n, size, size), 1.0, np.float32)
    for i in range(n):
        if visible is None or visible[i]:
            r, c = pos[i] * size
            D[i] -= amplitude * np.exp(-((yy - r) ** 2 + (xx - c) ** 2) / (2 * sigma ** 2))
    D += rng.normal(0, 0.002, D.shape).astype(np.float32)
    return D, pos


def _samples(D):
    n, S = D.shape[0], D.shape[1]
    X = pt.feature_images(D, np.zeros_like(D), **OUT)
    return X, np.arange(n), pt.bbox_frames(np.tile([0, 0, S, S], (n, 1)))


def _separable(n=300, size=24, seed=0):
    """Class 1: the bump is in the left third, class 0: in the right third (a clear margin)."""
    rng = np.random.default_rng(seed)
    y = rng.integers(0, 2, n)
    pos = np.stack([rng.uniform(0.2, 0.8, n), np.where(y == 1, rng.uniform(0.15, 0.35, n),
                                                       rng.uniform(0.65, 0.85, n))], 1)
    D, _ = _blob_images(n, size, rng, sigma=3.0, pos=pos)
    return _samples(D) + (y, pos)


# --- forests ------------------------------------------------------------------------------------


def test_separable_problem_is_learnt_perfectly_on_held_out_samples():
    X, img, fr, y, _ = _separable()
    tr, te = np.arange(200), np.arange(200, 300)
    f = Forest.fit(X, img[tr], fr[tr], y[tr], n_classes=2, **{**SMALL, "trees": 7, "tests": 200})
    p = f.predict_proba(X, img[te], fr[te])
    assert p.shape == (100, 2) and np.allclose(p.sum(1), 1)
    assert (p.argmax(1) == y[te]).mean() == 1.0


def test_shuffled_labels_stay_at_chance_on_held_out_samples():
    X, img, fr, y, _ = _separable(n=1000, seed=1)
    y = np.random.default_rng(5).integers(0, 2, len(y))
    tr, te = np.arange(400), np.arange(400, 1000)
    f = Forest.fit(X, img[tr], fr[tr], y[tr], n_classes=2, **SMALL)
    acc = (f.predict_proba(X, img[te], fr[te]).argmax(1) == y[te]).mean()
    sd = np.sqrt(0.25 / len(te))
    assert abs(acc - 0.5) < 3 * sd, acc


def test_same_seed_gives_identical_trees_and_other_seeds_differ():
    X, img, fr, y, _ = _separable(n=120)
    a = Forest.fit(X, img, fr, y, n_classes=2, **SMALL)
    b = Forest.fit(X, img, fr, y, n_classes=2, **SMALL)
    c = Forest.fit(X, img, fr, y, n_classes=2, **{**SMALL, "seed": 1})
    assert a.arrays.keys() == b.arrays.keys()
    for k in a.arrays:
        assert np.array_equal(a.arrays[k], b.arrays[k]), k
    assert a.n_nodes != c.n_nodes or not np.array_equal(a.arrays["par"], c.arrays["par"])


def test_thread_count_does_not_change_the_trees():
    import numba

    if numba.config.NUMBA_NUM_THREADS < 2:
        pytest.skip("numba has one thread here: nothing to compare")
    X, img, fr, y, _ = _separable(n=120)
    n = numba.get_num_threads()
    try:
        numba.set_num_threads(1)
        a = Forest.fit(X, img, fr, y, n_classes=2, **SMALL)
        numba.set_num_threads(2)
        b = Forest.fit(X, img, fr, y, n_classes=2, **SMALL)
    finally:
        numba.set_num_threads(n)
    assert all(np.array_equal(a.arrays[k], b.arrays[k]) for k in a.arrays)


@pytest.mark.parametrize("task", ["class", "squared", "euclidean"])
def test_root_split_is_the_best_candidate_by_brute_force(task):
    """The numba search (blocked, vectorised counts) picks the split a plain numpy search picks."""
    from forests.forest import tree_seed
    from forests.tree import node_candidates

    rng = np.random.default_rng(3)
    n, S = 120, 16
    vis = rng.random(n) < 0.6
    D, pos = _blob_images(n, S, rng, visible=vis, amplitude=0.1)
    X, img, fr = _samples(D)
    kw = {**SMALL, "trees": 1, "tests": 25, "thresholds": 12, "max_depth": 1, "subset": 1.0, "min_samples": 4}
    if task == "class":
        f = Forest.fit(X, img, fr, vis.astype(int), n_classes=2, **kw)
    else:
        f = HoughForest.fit(X, img, fr, vis, positions=pos, spread=task, regression_p=1.0, **kw)
    kinds, pars, tpos = node_candidates(tree_seed(0, 0), 0, n, tests=25, thresholds=12,
                                        kind_cdf=pt.kind_cdf(kw["test_mix"]), offset_lo=0.0, offset_hi=1.0)
    R = np.stack([[pt.feature.py_func(X, img[i], fr, i, kinds[j], pars, j, np.array([10.0, 1000.0]))
                   for j in range(len(kinds))] for i in range(n)])

    def cost(mask):
        if task == "class":
            c = np.bincount(vis[mask].astype(int), minlength=2)
            c = c[c > 0]
            return mask.sum() * np.log(mask.sum()) - (c * np.log(c)).sum()
        d = pos[mask & vis] - pos[mask & vis].mean(0) if (mask & vis).any() else np.zeros((0, 2))
        return (d ** 2).sum() if task == "squared" else np.linalg.norm(d, axis=1).sum()

    best = -np.inf
    for j in range(len(kinds)):
        for t in R[tpos, j]:
            L = R[:, j] <= t
            if L.sum() >= 4 and (~L).sum() >= 4:
                best = max(best, cost(np.ones(n, bool)) - cost(L) - cost(~L))
    a = f.arrays
    L = R[:, [j for j in range(len(kinds)) if np.array_equal(pars[j], a["par"][0])][0]] <= a["thr"][0]
    assert np.isclose(cost(np.ones(n, bool)) - cost(L) - cost(~L), best)


def test_min_samples_and_max_depth_hold():
    X, img, fr, y, _ = _separable(n=200)
    y = np.random.default_rng(0).integers(0, 2, len(y))
    f = Forest.fit(X, img, fr, y, n_classes=2, **{**SMALL, "min_samples": 5})
    a = f.arrays
    assert a["counts"][a["kind"] < 0].sum(1).min() >= 5
    g = Forest.fit(X, img, fr, y, n_classes=2, **{**SMALL, "max_depth": 3})
    assert g.arrays["depth"].max() <= 3


def test_pixel_tests_read_what_seed000_defines():
    D = np.arange(4 * 5, dtype=np.float32).reshape(1, 4, 5) + 1
    D[0, 3, 4] = 0  # missing
    C = -np.ones_like(D) * 2
    X = pt.feature_images(D, C, **OUT)
    fr = pt.bbox_frames([[0, 0, 4, 5]])
    pars = np.array([[0.0, 0.0, 0.5, 0.0, 0.5],     # u = (0,0), v = (2,0), w = (1,0)
                     [0.0, 0.0, 0.9, 0.9, 0.0],     # v = (3,4): missing
                     [0.6, 0.5, 0.0, 0.0, 0.0]], np.float64)  # u = (2,2)
    for kind, want in ((0, [1 - 11, 1 - 10, 13 - 1]), (1, [1 + 11 - 2 * 6, 1 + 10 - 2, 13 + 1 - 26]),
                       (2, [2, 2, 2])):
        got = pt.evaluate_tests(X, [0], fr, np.full(3, kind, np.int8), pars, outside=[10.0, 1000.0])[0]
        assert np.allclose(got, want), (kind, got)
    # a probe off the frame reads the constant too; pixel mode scales offsets by 1 / depth
    off = pt.evaluate_tests(X, [0], fr, np.array([0], np.int8), np.array([[0, 0, 1.5, 0, 0]]), outside=[10.0, 1000.0])
    assert off[0, 0] == 1 - 10
    frp = pt.pixel_frames([0], [0], [0.5])
    got = pt.evaluate_tests(X, [0], frp, np.array([0], np.int8), np.array([[0, 0, 1.0, 0.5, 0]]), outside=[10.0, 1000.0])
    assert got[0, 0] == D[0, 0, 0] - D[0, 2, 1]


def test_bad_inputs_get_clear_errors():
    X, img, fr, y, _ = _separable(n=40)
    with pytest.raises(ValueError, match="tests must be an integer >= 1"):
        Forest.fit(X, img, fr, y, n_classes=2, **{**SMALL, "tests": 0})
    with pytest.raises(ValueError, match="subset"):
        Forest.fit(X, img, fr, y, n_classes=2, **{**SMALL, "subset": 1.5})
    with pytest.raises(ValueError, match="test_mix"):
        Forest.fit(X, img, fr, y, n_classes=2, **{**SMALL, "test_mix": [1, 1]})
    with pytest.raises(ValueError, match="max_offset"):
        Forest.fit(X, img, fr, y, n_classes=2, **{**SMALL, "mode": "pixel"})
    with pytest.raises(ValueError, match="float32 \\(N, 2, H, W\\)"):
        Forest.fit(X.astype(np.float64), img, fr, y, n_classes=2, **SMALL)
    with pytest.raises(ValueError, match="frames must be"):
        Forest.fit(X, img, fr[:, :3], y, n_classes=2, **SMALL)
    with pytest.raises(ValueError, match="labels must lie in"):
        Forest.fit(X, img, fr, y + 2, n_classes=2, **SMALL)
    with pytest.raises(ValueError, match="image indices"):
        Forest.fit(X, img + 1000, fr, y, n_classes=2, **SMALL)


# --- files --------------------------------------------------------------------------------------


def test_save_load_round_trip_and_bad_files(tmp_path):
    X, img, fr, y, _ = _separable(n=120)
    f = Forest.fit(X, img, fr, y, n_classes=2, **SMALL)
    path = save_model(tmp_path / "m.npz", f, meta={"note": "x"})
    g, meta = load_model(path)
    assert meta == {"note": "x"} and g.hyper == f.hyper
    assert np.array_equal(f.predict_proba(X, img, fr), g.predict_proba(X, img, fr))
    assert not list(tmp_path.glob("*.tmp"))
    with np.load(path, allow_pickle=False) as z:
        blob = json.loads(z["meta"].tobytes())
    assert blob["format"] == FORMAT and blob["hyper"]["tests"] == SMALL["tests"]

    cut = tmp_path / "cut.npz"
    cut.write_bytes(path.read_bytes()[: path.stat().st_size // 2])
    with pytest.raises(ValueError, match=r"cut\.npz.*(truncated|corrupt|readable).*forests\.model"):
        load_model(cut)
    foreign = tmp_path / "foreign.npz"
    np.savez(foreign, weights=np.zeros(3))
    with pytest.raises(ValueError, match=r"foreign\.npz is not a forest model.*no 'meta'"):
        load_model(foreign)
    arrays = {k: v for k, v in f.arrays.items()}
    old = dict(blob, version=0)
    np.savez(tmp_path / "old.npz", **arrays, meta=np.frombuffer(json.dumps(old).encode(), np.uint8))
    with pytest.raises(ValueError, match=r"old\.npz is format 'forests\.model' version 0"):
        load_model(tmp_path / "old.npz")
    other = dict(blob, format="something.else")
    np.savez(tmp_path / "other.npz", **arrays, meta=np.frombuffer(json.dumps(other).encode(), np.uint8))
    with pytest.raises(ValueError, match="has format 'something.else'"):
        load_model(tmp_path / "other.npz")
    bad = dict(arrays, left=np.zeros_like(arrays["left"]))
    np.savez(tmp_path / "bad.npz", **bad, meta=np.frombuffer(json.dumps(blob).encode(), np.uint8))
    with pytest.raises(ValueError, match="child links"):
        load_model(tmp_path / "bad.npz")
    assert zipfile.is_zipfile(path)


# --- Hough forest -------------------------------------------------------------------------------


def test_hough_forest_finds_a_blob_and_its_visibility():
    rng = np.random.default_rng(0)
    n, S = 700, 40
    vis = rng.random(n) < 0.5
    D, pos = _blob_images(n, S, rng, visible=vis, amplitude=0.1)
    X, img, fr = _samples(D)
    tr, te = np.arange(500), np.arange(500, n)
    h = HoughForest.fit(X, img[tr], fr[tr], vis[tr], positions=pos[tr], spread="euclidean", regression_p=0.5,
                        **{**SMALL, "trees": 8, "tests": 150, "thresholds": 15, "test_mix": [1, 1, 0]})
    obj = h.arrays["objective"][h.arrays["kind"] >= 0]
    assert set(np.unique(obj)) == {0, 1}  # both objectives were drawn and recorded
    p, pts, maps = h.predict(X, img[te], fr[te], bboxes=np.tile([0, 0, S, S], (len(te), 1)), shape=(S, S),
                             sigma=1.5)
    assert maps.shape == (len(te), S, S) and (p >= 0).all() and (p <= 1).all()
    acc = ((p > 0.5) == vis[te]).mean()
    err = np.linalg.norm(pts[vis[te]] - pos[te][vis[te]] * S, axis=1)
    assert acc > 0.8, acc
    assert np.median(err) < 3 and (err < 4).mean() > 0.7, np.median(err)
    sq = HoughForest.fit(X, img[tr], fr[tr], vis[tr], positions=pos[tr], spread="squared", regression_p=0.5,
                         **{**SMALL, "trees": 4, "tests": 100, "thresholds": 15})
    assert sq.hyper["spread"] == "squared"
    p2, pts2, _ = sq.predict(X, img[te], fr[te], bboxes=np.tile([0, 0, S, S], (len(te), 1)), shape=(S, S),
                             sigma=1.5)
    err2 = np.linalg.norm(pts2[vis[te]] - pos[te][vis[te]] * S, axis=1)
    # the squared spread's smaller forest still finds the blob (3 of 109 visible samples get no vote: nan)
    assert ((p2 > 0.5) == vis[te]).mean() > 0.75
    assert np.isnan(err2).mean() < 0.1 and np.nanmedian(err2) < 3.5, np.nanmedian(err2)
    with pytest.raises(ValueError, match="spread"):
        HoughForest.fit(X, img[tr], fr[tr], vis[tr], positions=pos[tr], spread="abs", regression_p=0.5, **SMALL)


# --- channels -----------------------------------------------------------------------------------


def _sphere(R, z0, f=365.5, size=161, inside=False):
    """Depth (z) seen by a pinhole camera of a sphere of radius R centred on the axis at z0."""
    v, u = np.mgrid[0:size, 0:size] - (size - 1) / 2
    d = np.stack([u / f, v / f, np.ones_like(u, dtype=float)])
    d /= np.linalg.norm(d, axis=0)
    b = d[2] * z0
    disc = b * b - (z0 * z0 - R * R)
    t = (b + np.sqrt(np.maximum(disc, 0))) if inside else (b - np.sqrt(np.maximum(disc, 0)))
    return np.where(disc > 0, t * d[2], 0).astype(np.float32)


def test_mean_curvature_of_plane_and_sphere():
    plane = np.full((60, 80), 0.9, np.float32) + np.linspace(0, 0.05, 80, dtype=np.float32)[None]  # tilted
    H = mean_curvature(plane, blur=5, focal=365.5)
    assert np.abs(H[5:-5, 5:-5]).max() < 0.05
    R = 0.1
    for inside, sign in ((False, 1), (True, -1)):   # a ball bulges toward the camera, a bowl away
        z = _sphere(R, 0.8 if not inside else 0.75, inside=inside)
        H = mean_curvature(z, blur=3, focal=365.5)
        c = H[75:86, 75:86].mean()
        assert abs(c - sign / R) < 0.1 / R, (inside, c)
    zero = np.zeros((20, 20), np.float32)
    assert (mean_curvature(zero, blur=5, focal=365.5) == 0).all()
    with pytest.raises(ValueError, match="focal"):
        mean_curvature(plane, blur=5, focal=0)
    with pytest.raises(TypeError, match="float metres"):
        mean_curvature(plane.astype(np.uint16), blur=5, focal=365.5)


# --- towel models through the recipe ------------------------------------------------------------


FAST = ["model.trees=2", "model.tests=40", "model.thresholds=8", "model.progress=false"]


def _train_cfg(dataset, tmp, *extra):
    from omegaconf import open_dict

    from clothsim.configs import compose

    cfg = compose("train", [f"dataset_dir={dataset}", *TINY, *extra])
    with open_dict(cfg):
        cfg.paths.output_dir = str(tmp)
    return cfg


def test_forest_edges_trains_and_matches_full_frame_features(tiny_dataset, tmp_path):
    from clothsim.dataset import Dataset
    from forests.channels import compute_channels
    from forests.towel import ForestEdges
    from forests.training import run

    metric = run(_train_cfg(tiny_dataset, tmp_path, "model=forest_edges", *FAST, "model.pixels_per_tree=300"))
    assert 0 <= metric <= 1
    m = ForestEdges.load(tmp_path / "model.npz")
    assert (tmp_path / "config.yaml").exists() and json.loads((tmp_path / "metrics.json").read_text())["val/acc"] == metric
    c = Dataset(tiny_dataset).configuration(0)
    depth, vd = c["depth"][0], c["labels"][0] > 0
    p = m.probabilities(depth, vd)
    assert p.shape == (vd.sum(),) and p.dtype == np.float32 and (p >= 0).all() and (p <= 1).all()
    # the cropped computation equals the full-frame one
    ch = m.channels
    d, cv = compute_channels(depth, **ch)
    X = pt.feature_images(d, cv, outside_depth=m.forest.hyper["outside_depth"],
                          outside_curvature=m.forest.hyper["outside_curvature"])
    r, col = np.nonzero(vd)
    from forests.towel import edge_samples

    _, fr, _ = edge_samples(depth, vd, channels=ch, ref_window=m.ref_window, max_offset=m.forest.hyper["max_offset"],
                            **OUT)
    full = pt.pixel_frames(r, col, 1.0 / fr[:, 2])
    assert np.allclose(m.forest.predict_proba(X, np.zeros(len(r), np.int32), full)[:, 1], p)
    assert m.probabilities(depth, np.zeros_like(vd)).shape == (0,)
    with pytest.raises(ValueError, match="vd has shape"):
        m.probabilities(depth, vd[:-1])
    with pytest.raises(TypeError, match="boolean"):
        m.probabilities(depth, vd.astype(np.uint8))
    from forests.towel import HoughCorner

    with pytest.raises(ValueError, match="HoughForest"):
        HoughCorner.load(tmp_path / "model.npz")


def test_hough_corner_trains_and_predicts_both_sides(tiny_dataset, tmp_path):
    from clothsim.dataset import Dataset
    from forests.towel import HoughCorner
    from forests.training import run

    metric = run(_train_cfg(tiny_dataset, tmp_path, "model=hough_corner", *FAST, "model.canonical=32"))
    assert 0 <= metric <= 1
    m = HoughCorner.load(tmp_path / "model.npz")
    c = Dataset(tiny_dataset).configuration(0)
    depth, z = c["depth"][0], float(c["z_ee"][0])
    H, W = depth.shape
    p, (r, col), vote = m.predict(depth, z, "left")
    assert 0 <= p <= 1 and vote.shape == (H, W) and vote.dtype == np.float32
    # right = left of the mirrored frame, mapped back
    pr, (rr, cr), vr = m.predict(depth, z, "right")
    pm, (rm, cm), vm = m.predict(np.ascontiguousarray(depth[:, ::-1]), z, "left")
    assert pr == pm and np.allclose(vr, vm[:, ::-1]) and ((np.isnan(cr) and np.isnan(cm)) or (rr == rm and cr == W - 1 - cm))
    assert m.predict(depth, z + 10, "left")[0] == 0.0  # nothing in the band
    with pytest.raises(ValueError, match="side must be"):
        m.predict(depth, z, "up")


def test_train_py_dispatches_forest_models(tiny_dataset, tmp_path):
    out = tmp_path / "run"
    r = subprocess.run([sys.executable, "train.py", "model=forest_edges", f"dataset_dir={tiny_dataset}", *TINY, *FAST,
                        "model.pixels_per_tree=200", f"hydra.run.dir={out}"], cwd=ROOT, capture_output=True, text=True)
    assert r.returncode == 0, r.stderr[-3000:]
    assert (out / "model.npz").exists() and (out / "config.yaml").exists()
    from clothsim.dataset import Dataset
    from forests.towel import ForestEdges

    c = Dataset(tiny_dataset).configuration(1)
    vd = c["labels"][1] > 0
    p = ForestEdges.load(out / "model.npz").probabilities(c["depth"][1], vd)
    assert p.shape == (vd.sum(),) and ((p >= 0) & (p <= 1)).all()
