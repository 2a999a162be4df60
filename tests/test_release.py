"""The released model set (models/, evaluate.py models=release): its manifest, its checks, and that
the committed release is what the config names and loads in the controller."""
import json
from pathlib import Path

import pytest
import yaml

from unfolding.release import MANIFEST, check_release, read_manifest, write_release

ROOT = Path(__file__).resolve().parents[1]


def _tiny_onnx(path, scale=1.0):
    import onnx
    from onnx import TensorProto, helper

    k = helper.make_tensor("k", TensorProto.FLOAT, [1], [scale])
    g = helper.make_graph([helper.make_node("Mul", ["x", "k"], ["y"])], "g",
                          [helper.make_tensor_value_info("x", TensorProto.FLOAT, [1])],
                          [helper.make_tensor_value_info("y", TensorProto.FLOAT, [1])], [k])
    onnx.save(helper.make_model(g, opset_imports=[helper.make_opsetid("", 17)]), path)
    return path


def test_release_copies_records_and_refuses_changed_files(tmp_path):
    a, b = _tiny_onnx(tmp_path / "a.onnx", 1.0), _tiny_onnx(tmp_path / "b.onnx", 2.0)
    rel = tmp_path / "rel"
    m = write_release({"own": a}, rel, notes={"own": "recipe A"})
    assert (rel / "own.onnx").read_bytes() == a.read_bytes()
    assert m["models"]["own"]["note"] == "recipe A" and m["models"]["own"]["bytes"] == a.stat().st_size
    write_release({"corner_state": b}, rel)                       # a second release keeps the first entry
    m = check_release(rel)
    assert sorted(m["models"]) == ["corner_state", "own"]
    assert json.loads((rel / MANIFEST).read_text()) == m
    assert not list(rel.glob("*.tmp"))                            # written atomically, no leftovers

    _tiny_onnx(rel / "own.onnx", 3.0)                             # changed without a release
    with pytest.raises(ValueError, match=r"own\.onnx \(own\) has sha256 .*changed without a release"):
        check_release(rel)
    (rel / "own.onnx").unlink()
    with pytest.raises(FileNotFoundError, match=r"own\.onnx \(own\) is listed in .* but missing"):
        check_release(rel)


def test_release_rejects_bad_input_by_name(tmp_path):
    good = _tiny_onnx(tmp_path / "a.onnx")
    junk = tmp_path / "junk.onnx"
    junk.write_bytes(b"not a model")
    with pytest.raises(ValueError, match=r"\['edges'\] are not evaluate.py models"):
        write_release({"edges": good}, tmp_path / "r")
    with pytest.raises(ValueError, match="own: .*junk.onnx is not a valid ONNX model"):
        write_release({"own": junk}, tmp_path / "r")
    with pytest.raises(FileNotFoundError, match="own: .*missing.onnx is not a file"):
        write_release({"own": tmp_path / "missing.onnx"}, tmp_path / "r")
    with pytest.raises(ValueError, match=r"notes for \['local'\], which are not released here"):
        write_release({"own": good}, tmp_path / "r", notes={"local": "x"})
    with pytest.raises(FileNotFoundError, match="is not a model release"):
        read_manifest(tmp_path / "nowhere")
    (tmp_path / "bad").mkdir()
    (tmp_path / "bad" / MANIFEST).write_text('{"format": "other"}')
    with pytest.raises(ValueError, match="expected a manifest with format 'unfolding-release/1'"):
        read_manifest(tmp_path / "bad")
    assert not (tmp_path / "r").exists() or not list((tmp_path / "r").iterdir())   # nothing half-written


def test_committed_release_matches_its_manifest_config_and_loads_in_the_controller(monkeypatch):
    from clothsim.configs import compose
    from omegaconf import OmegaConf

    from unfolding.controller import Controller

    m = check_release(ROOT / "models")
    named = {k: v for k, v in yaml.safe_load((ROOT / "configs/models/release.yaml").read_text()).items()
             if k != "defaults"}
    assert named == {k: f"models/{e['file']}" for k, e in m["models"].items()}   # the config names exactly the release
    for e in m["models"].values():
        assert e["note"], "every released model says how it was made"
    monkeypatch.chdir(ROOT)                                       # the config's paths are from the repository root
    over = ["models=release", "threads=1"] + ([] if "corner_locator" in m["models"] else ["policy.locator.states=[]"])
    cfg = OmegaConf.to_container(compose("evaluate", over), resolve=True)
    ctl = Controller.from_config(cfg, "own")                      # own edges, the corner-state model (and the locator)
    assert ctl.policy.state_model is not None and ctl.perception.available == ("own",)
    assert (ctl.policy.locator is not None) == ("corner_locator" in m["models"])


def test_release_script_checks_and_names_bad_arguments(tmp_path):
    import subprocess
    import sys

    run = lambda *a: subprocess.run([sys.executable, "scripts/release_models.py", *a], capture_output=True,
                                    text=True, cwd=ROOT)
    ok = run("--check")
    assert ok.returncode == 0 and "own" in ok.stdout and ok.stdout.count(" OK") == len(read_manifest(ROOT / "models")["models"])
    r = run("--check", "--out", str(tmp_path))
    assert r.returncode == 1 and "is not a model release" in r.stderr
    r = run("own", "--out", str(tmp_path))
    assert r.returncode == 1 and "models: expected name=value, got 'own'" in r.stderr
    src = _tiny_onnx(tmp_path / "a.onnx")
    r = run(f"own={src}", "--note", "own=tiny", "--out", str(tmp_path / "rel"))
    assert r.returncode == 0, r.stderr
    assert check_release(tmp_path / "rel")["models"]["own"]["note"] == "tiny"
