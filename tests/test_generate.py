import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

from clothsim import generate as G
from clothsim.dataset import Dataset, existing_indices, load_configuration
from clothsim.scene import SimulationError
from tests.conftest import TINY


def _arrays(root):
    return {p.name: load_configuration(p) for p in sorted(Path(root).glob("cfg_*.npz"))}


def _same(a, b):
    assert a.keys() == b.keys()
    for name in a:
        for k in a[name]:
            if k == "meta":
                assert a[name][k] == b[name][k]
            else:
                np.testing.assert_array_equal(a[name][k], b[name][k], err_msg=f"{name}:{k}")


def test_same_seed_same_dataset_and_workers_do_not_change_it(tiny_cfg, tmp_path):
    G.generate(tiny_cfg("seed=3"), tmp_path / "a", progress=False)
    G.generate(tiny_cfg("seed=3", "workers=2"), tmp_path / "b", progress=False)
    _same(_arrays(tmp_path / "a"), _arrays(tmp_path / "b"))
    G.generate(tiny_cfg("seed=4"), tmp_path / "c", progress=False)
    a, c = _arrays(tmp_path / "a"), _arrays(tmp_path / "c")
    assert not np.array_equal(a["cfg_000000.npz"]["depth_mm"], c["cfg_000000.npz"]["depth_mm"])


def test_dataset_contents(tiny_cfg, tmp_path):
    m = G.generate(tiny_cfg(), tmp_path / "d", progress=False)
    assert m["complete"] and m["frames"] == 4 and m["randomised_physics"]
    ds = Dataset(tmp_path / "d")
    c = ds.configuration(0)
    V = 2
    assert c["depth_mm"].shape == (V, 106, 128) and c["depth_mm"].dtype == np.uint16
    assert set(np.unique(c["labels"])) <= {0, 1, 2} and (c["labels"] == 1).any() and (c["labels"] == 2).any()
    np.testing.assert_allclose(c["angle"], [0, 180])
    assert c["meta"]["cloth"]["name"] == "train" and "physics_factors" in c["meta"]
    assert ds.meta(1) == ds.configuration(1)["meta"] and ds.meta(1)["seed"] != c["meta"]["seed"]
    assert c["intrinsics"].shape == (V, 3, 3) and c["extrinsics"].shape == (V, 4, 4)
    assert c["left_state"].shape == (V,) and c["corner_visible"].shape == (V, 4)
    assert len(c["held0"]) > 0 and len(c["held1"]) == 0
    frames = list(ds.frames())
    assert len(frames) == 4 and frames[3][2]["depth"].shape == (106, 128)
    from clothsim.contact_sheet import contact_sheet
    import cv2
    png = contact_sheet(tmp_path / "d", samples=3, tile_h=80)
    img = cv2.imread(str(png))
    assert img.shape == (3 * 80, 4 * 60, 3)
    assert img.std() > 5  # not blank


def test_blown_up_simulation_is_retried_and_never_saved(tiny_cfg, tmp_path, monkeypatch, caplog):
    real = G._render_configuration
    calls = []

    def flaky(cfg, index, seed):
        calls.append((index, seed))
        if len([c for c in calls if c[0] == index]) == 1:
            raise SimulationError("cloth over-stretched (injected)")
        return real(cfg, index, seed)

    monkeypatch.setattr(G, "_render_configuration", flaky)
    G.generate(tiny_cfg("data.configurations=1"), tmp_path / "r", progress=False)
    assert "over-stretched" in caplog.text
    meta = load_configuration(tmp_path / "r" / "cfg_000000.npz")["meta"]
    assert meta["seed"] == G.config_seed(0, 0, 1)  # the retry's seed, not the blown-up one


def test_a_real_blow_up_fails_loudly_and_writes_nothing(tiny_cfg, tmp_path):
    with pytest.raises(SimulationError, match="failed after"):
        G.generate(tiny_cfg("data.configurations=1", "max_retries=1", "world.limits.max_stretch=-1"),
                   tmp_path / "x", progress=False)
    assert existing_indices(tmp_path / "x") == set()


def test_other_config_in_same_directory_is_refused(tiny_cfg, tmp_path, caplog):
    G.generate(tiny_cfg("data.configurations=1"), tmp_path / "o", progress=False)
    with pytest.raises(G.ConfigError, match=r"another config \(differs in: seed\)"):
        G.generate(tiny_cfg("data.configurations=1", "seed=9"), tmp_path / "o", progress=False)
    # A complete dataset is reused only when it was made with the same config: one made in
    # another world (here: another cloth mesh) is refused, naming the key, not silently mixed in.
    assert G.complete_dataset(tmp_path / "o", tiny_cfg("data.configurations=1"))
    assert not G.complete_dataset(tmp_path / "missing", tiny_cfg("data.configurations=1"))
    with pytest.raises(G.ConfigError, match=r"differs in: world\.cloth_mesh"):
        G.complete_dataset(tmp_path / "o", tiny_cfg("data.configurations=1", "world.cloth_mesh=grid"))
    # training on a dataset_dir the user chose: used as it is, with a warning naming the keys
    with caplog.at_level("WARNING", logger="clothsim.generate"):
        assert G.complete_dataset(tmp_path / "o", tiny_cfg("data.configurations=1", "world.cloth_mesh=grid"),
                                  strict=False)
    assert "differs in: world.cloth_mesh" in caplog.text
    # keys only episodes use (Follow-Edge's slide) make no other dataset, and a manifest written
    # before they existed (it records slide_step, not slide) still matches
    assert G.complete_dataset(tmp_path / "o", tiny_cfg("data.configurations=1", "world.robot.slide=hem",
                                                       "world.robot.slide_step=0.05"))
    m = tmp_path / "o" / "manifest.json"
    old = json.loads(m.read_text())
    assert "slide" not in old["config"]["world"]["robot"]
    old["config"]["world"]["robot"]["slide_step"] = 0.02
    m.write_text(json.dumps(old))
    assert G.complete_dataset(tmp_path / "o", tiny_cfg("data.configurations=1"))
    # a manifest written before a literal became config (ADDED_LATER) was made with the literal's
    # value: it matches that value and no other
    del old["config"]["world"]["initial_position"]["drop_jitter"]
    del old["config"]["world"]["robot"]["chase"]
    m.write_text(json.dumps(old))
    assert G.complete_dataset(tmp_path / "o", tiny_cfg("data.configurations=1"))
    with pytest.raises(G.ConfigError, match=r"differs in: world\.initial_position\.drop_jitter"):
        G.complete_dataset(tmp_path / "o", tiny_cfg("data.configurations=1", "world.initial_position.drop_jitter=0.1"))


def test_config_differences_name_the_dotted_keys():
    old = {"world": {"mesh": "grid", "speeds": [1, 2]}, "seed": 0, "cloth": {"mass": 0.06}}
    new = {"world": {"mesh": "alternating", "speeds": [1, 3]}, "seed": 0, "cloth": {"mass": 0.06, "x": 1}}
    assert G.config_differences(old, new) == ["cloth.x", "world.mesh", "world.speeds.1"]
    assert G.config_differences({"young": 1000000.0}, {"young": 1000000}) == []


@pytest.mark.slow
def test_killed_run_resumes_without_duplicates_or_losses(tiny_cfg, tmp_path):
    over = TINY + ["data.configurations=4", "workers=1"]
    out = tmp_path / "k"
    env = dict(os.environ, PYTHONUNBUFFERED="1")
    p = subprocess.Popen([sys.executable, "-m", "clothsim.generate", *over, f"out={out}"], env=env,
                         stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    t0 = time.time()
    while time.time() - t0 < 300 and (not out.exists() or len(existing_indices(out)) < 2):
        time.sleep(0.05)
    p.send_signal(signal.SIGKILL)
    p.wait()
    n_before = len(existing_indices(out))
    assert 1 <= n_before < 4
    # a stray temp file from the kill must not survive or count
    (out / "cfg_000003.npz.x.tmp").write_bytes(b"partial")
    r = subprocess.run([sys.executable, "-m", "clothsim.generate", *over, f"out={out}"], env=env,
                       capture_output=True, text=True, timeout=600)
    assert r.returncode == 0, r.stderr
    assert existing_indices(out) == {0, 1, 2, 3}
    assert not list(out.glob("*.tmp"))
    G.generate(tiny_cfg("data.configurations=4"), tmp_path / "ref", progress=False)
    _same(_arrays(out), _arrays(tmp_path / "ref"))
    assert json.loads((out / "manifest.json").read_text())["complete"]


def test_jsonl_rows_survive_a_cut_last_line_and_nothing_else(tmp_path):
    """The append-only result files (corner-state rows, cached attempts) after a kill mid-write."""
    from clothsim.dataset import read_jsonl

    f = tmp_path / "rows.jsonl"
    assert read_jsonl(f) == []
    f.write_text('{"i": 0}\n{"i": 1}\n{"i": 2, "sta')
    assert read_jsonl(f) == [{"i": 0}, {"i": 1}]
    assert f.read_text().endswith('"sta')                 # reading alone changes nothing
    assert read_jsonl(f, repair=True) == [{"i": 0}, {"i": 1}]
    assert f.read_text() == '{"i": 0}\n{"i": 1}\n'        # the cut line is gone; appends start clean
    f.write_text('{"i": 0}\n{"i": 1}')                    # whole, but without its newline
    assert read_jsonl(f, repair=True) == [{"i": 0}, {"i": 1}] and f.read_text().endswith("}\n")
    f.write_text('{"i": 0}\nnot json\n{"i": 2}\n')        # damage that is not a cut: an error
    with pytest.raises(ValueError, match="line 2"):
        read_jsonl(f)


def test_configurations_of_several_datasets_stay_distinct():
    """distinct_configurations: part j's indices move by CONFIG_OFFSET * j; indices that would reach
    the next part's range are refused, naming the part."""
    from clothsim.dataset import CONFIG_OFFSET, distinct_configurations

    a, b = np.array([0, 1, 1, 5]), np.array([0, 1, 2])
    got = distinct_configurations([a, b])
    np.testing.assert_array_equal(got, [0, 1, 1, 5, CONFIG_OFFSET, CONFIG_OFFSET + 1, CONFIG_OFFSET + 2])
    assert len(np.unique(got)) == len(np.unique(a)) + len(np.unique(b))
    with pytest.raises(ValueError, match="dataset part 1 span 0..100000"):
        distinct_configurations([a, np.array([0, CONFIG_OFFSET])])
    with pytest.raises(ValueError, match="part 0"):
        distinct_configurations([np.array([-1, 2])])


def test_atomic_writes_leave_no_file_when_the_write_fails(tmp_path):
    from clothsim.dataset import write_json_atomic

    p = tmp_path / "manifest.json"
    write_json_atomic(p, {"a": 1})
    with pytest.raises(TypeError):
        write_json_atomic(p, {"a": object()})            # not JSON-serialisable, mid-write
    assert json.loads(p.read_text()) == {"a": 1} and list(tmp_path.iterdir()) == [p]


def test_result_files_are_written_whole(tmp_path):
    """Tables, CSVs, config.yaml, PNGs and figures: the old file or the whole new one."""
    import cv2
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from clothsim.dataset import save_figure_atomic, write_png_atomic, write_text_atomic

    t = tmp_path / "table.txt"
    write_text_atomic(t, "old\n")
    with pytest.raises(TypeError):
        write_text_atomic(t, None)                      # fails inside the write
    assert t.read_text() == "old\n" and list(tmp_path.iterdir()) == [t]
    rgb = np.zeros((6, 5, 3), np.uint8)
    rgb[..., 0] = 200                                   # red, to catch an RGB / BGR swap
    png = tmp_path / "strip.png"
    write_png_atomic(png, rgb)
    np.testing.assert_array_equal(cv2.cvtColor(cv2.imread(str(png)), cv2.COLOR_BGR2RGB), rgb)
    fig, ax = plt.subplots(figsize=(1, 1), dpi=20)
    ax.plot([0, 1])
    f = tmp_path / "curve.png"
    save_figure_atomic(fig, f, dpi=20)
    plt.close(fig)
    assert cv2.imread(str(f)).shape == (20, 20, 3)
    assert sorted(p.name for p in tmp_path.iterdir()) == ["curve.png", "strip.png", "table.txt"]
    # as readable as a file open() makes (mkstemp's temp files are private)
    umask = os.umask(0)
    os.umask(umask)
    for p in tmp_path.iterdir():
        assert p.stat().st_mode & 0o777 == 0o666 & ~umask, p
