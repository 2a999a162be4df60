import subprocess
import sys

import pytest

from clothsim.params import ConfigError, cloth_params


def test_every_cloth_config_is_valid(full_cfg):
    sizes = {}
    for name in ("train", "a", "b", "c", "d"):
        c = cloth_params(full_cfg(f"cloth={name}")["cloth"])
        sizes[name] = c
    # the table, fixed here so that nobody tunes it
    table = {"train": (0.50, 0.34, 0.060, 1e6, 1.0e-3), "a": (0.54, 0.36, 0.075, 1e6, 1.2e-3),
             "b": (0.30, 0.24, 0.030, 3e5, 0.8e-3), "c": (0.60, 0.40, 0.120, 2e6, 1.5e-3),
             "d": (0.30, 0.30, 0.045, 6e5, 1.2e-3)}
    for name, row in table.items():
        c = sizes[name]
        assert (c.width, c.height, c.mass, c.young, c.thickness) == pytest.approx(row, rel=1e-12), name
    assert sizes["b"].young < sizes["train"].young < sizes["c"].young  # b softest, c stiffest
    assert sizes["c"].width * sizes["c"].height > sizes["a"].width * sizes["a"].height


@pytest.mark.parametrize("key,value,msg", [
    ("width", -0.5, "cloth.width must be > 0"),
    ("mass", 0, "cloth.mass must be > 0"),
    ("grid", [2, 5], "cloth.grid must be two integers >= 3"),
    ("grid", "x", "cloth.grid must be two integers"),
    ("name", "towel9", "not a known cloth"),
    ("young", "soft", "cloth.young must be a number"),
])
def test_bad_cloth_values_are_named(full_cfg, key, value, msg):
    c = dict(full_cfg()["cloth"])
    c[key] = value
    with pytest.raises(ConfigError, match=msg):
        cloth_params(c)


@pytest.mark.parametrize("override,msg", [
    ("cloth.width=-1", "cloth.width must be > 0"),
    ("cloth.grid=[2,9]", "cloth.grid must be two integers >= 3"),
    ("data.views=0", "data.views must be >= 1"),
])
def test_cli_stops_at_start_with_a_clear_error(override, msg, tmp_path):
    p = subprocess.run([sys.executable, "-m", "clothsim.generate", override, f"out={tmp_path}/ds"],
                       capture_output=True, text=True, timeout=120)
    assert p.returncode == 2, p.stderr
    assert msg in p.stderr
    assert not (tmp_path / "ds").exists()  # nothing was simulated or written


def test_cli_unknown_cloth_is_rejected(tmp_path):
    p = subprocess.run([sys.executable, "-m", "clothsim.generate", "cloth=towel9", f"out={tmp_path}/ds"],
                       capture_output=True, text=True, timeout=120)
    assert p.returncode != 0
    assert "Could not find 'cloth/towel9'" in p.stderr, p.stderr
    assert not (tmp_path / "ds").exists()  # nothing was simulated or written


def test_randomised_physics_stays_within_ten_percent(full_cfg):
    import numpy as np
    from clothsim.generate import randomised_cloth

    cfg = full_cfg()
    base = cloth_params(cfg["cloth"])
    for s in range(20):
        c, f = randomised_cloth(cfg, np.random.default_rng(s))
        assert all(0.9 - 1e-9 <= v <= 1.1 + 1e-9 for v in f.values())
        assert abs(c.mass / base.mass - 1) <= 0.1 + 1e-9
    cfg["data"]["randomise_physics"] = 0.2
    with pytest.raises(ConfigError, match="10 %"):
        randomised_cloth(cfg, np.random.default_rng(0))
    # evaluation cloths are never randomised
    cfg_b = full_cfg("cloth=b")
    c, f = randomised_cloth(cfg_b, np.random.default_rng(0))
    assert f == {} and c == cloth_params(cfg_b["cloth"])
