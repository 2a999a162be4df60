import os

os.environ.setdefault("MUJOCO_GL", "osmesa")
os.environ.setdefault("PYOPENGL_PLATFORM", "osmesa")

import pytest
import torchvision  # noqa: F401  (before any OSMesa context: see src/edgenet/__init__.py)
from omegaconf import OmegaConf

# Small grid, small camera, short settles: the real configs, shrunk.
TINY = [
    "cloth.grid=[9,7]",
    "camera.width=128", "camera.height=106", "camera.fx=91.4", "camera.fy=91.4",
    "world.settle.max_time=1.0",
    "data.configurations=2", "data.views=2",
    "world.labels.label_radius=1", "world.labels.exact_radius=1",
]


@pytest.fixture
def tiny_cfg():
    from clothsim.configs import compose

    def make(*extra):
        return OmegaConf.to_container(compose("generate", TINY + list(extra)), resolve=True)
    return make


@pytest.fixture
def full_cfg():
    from clothsim.configs import compose

    def make(*extra):
        return OmegaConf.to_container(compose("generate", list(extra)), resolve=True)
    return make


@pytest.fixture(scope="session")
def tiny_dataset(tmp_path_factory):
    """Three configurations of three views from the shrunk world, shared by every test module
    that trains on a dataset (none writes into it)."""
    from clothsim.configs import compose
    from clothsim.generate import generate

    out = tmp_path_factory.mktemp("dataset") / "tiny"
    cfg = OmegaConf.to_container(compose("generate", TINY + ["data.views=3", "data.configurations=3"]), resolve=True)
    generate(cfg, out, progress=False)
    return out


@pytest.fixture
def load_script():
    """Import a script or benchmark file (scripts/x.py, benchmarks/x.py) as a module."""
    import importlib.util
    from pathlib import Path

    def load(path):
        spec = importlib.util.spec_from_file_location(Path(path).stem, path)
        mod = importlib.util.module_from_spec(spec)
        spec.loader.exec_module(mod)
        return mod
    return load
