"""Where the Hydra configs live, and composing them from code (tests, notebooks, train.py)."""
from __future__ import annotations

from pathlib import Path

# src layout, editable install: <repo>/src/clothsim/configs.py -> <repo>/configs
CONFIG_DIR = Path(__file__).resolve().parents[2] / "configs"


def compose(config_name: str = "generate", overrides: list[str] | None = None):
    """Compose a config like the CLI does (e.g. compose("generate", ["cloth=b"]))."""
    from hydra import compose as _compose, initialize_config_dir
    from hydra.core.global_hydra import GlobalHydra

    if not CONFIG_DIR.is_dir():
        raise FileNotFoundError(f"config directory {CONFIG_DIR} not found (install the repo with pip install -e .)")
    GlobalHydra.instance().clear()
    with initialize_config_dir(config_dir=str(CONFIG_DIR), version_base="1.3"):
        return _compose(config_name=config_name, overrides=list(overrides or []), return_hydra_config=False)
