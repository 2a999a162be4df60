"""Evaluate on unseen cloths: python evaluate.py [models.own=path.onnx] [data.configurations=..]

Seed 003 Table 3 (edge-pixel accuracy of local, global, fused and the project's model on cloths
a-d) from the exported ONNX models, beside the paper's numbers; writes outputs/evaluate/."""
import hydra
from omegaconf import DictConfig

from clothsim.configs import CONFIG_DIR


@hydra.main(config_path=str(CONFIG_DIR), config_name="evaluate", version_base="1.3")
def main(cfg: DictConfig) -> None:
    from edgenet.evaluation import run_perception

    run_perception(cfg)


if __name__ == "__main__":
    main()
