"""Train a model: python train.py model=local_patch|global_fcn|edge_unet|forest_edges|hough_corner|corner_state [overrides].

Sweeps: python train.py -m model.optimizer.lr=1e-3,1e-4   or   -m hparams_search=optuna
"""
import hydra
from omegaconf import DictConfig

from clothsim.configs import CONFIG_DIR


@hydra.main(config_path=str(CONFIG_DIR), config_name="train", version_base="1.3")
def main(cfg: DictConfig) -> float | None:
    target = str(cfg.model.get("_target_", ""))
    if target.startswith("forests."):
        from forests.training import run  # random / Hough forests: no torch, no Lightning
    elif target.startswith("unfolding."):
        from unfolding.statetrain import run  # the corner-state classifier of the planner
    else:
        from edgenet.training import run

    return run(cfg)


if __name__ == "__main__":
    main()
