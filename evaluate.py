"""Evaluate on unseen cloths: python evaluate.py [models.own=path.onnx] [episodes.attempts=20]

Seed 003's Table 3 (edge-pixel accuracy of local, global, fused and the project's model on cloths
a-d) and Tables 1-2 (closed-loop unfolding with the folding-pattern planner, on the training towel
and cloths a-d, with an oracle that feeds ground-truth edge labels into the same planner), from
the exported ONNX models, beside the paper's numbers; writes outputs/evaluate/."""
import hydra
from omegaconf import DictConfig

from clothsim.configs import CONFIG_DIR


@hydra.main(config_path=str(CONFIG_DIR), config_name="evaluate", version_base="1.3")
def main(cfg: DictConfig) -> None:
    import edgenet  # noqa: F401  (imports torchvision before any OSMesa context)

    stages = list(cfg.stages)
    bad = set(stages) - {"table3", "episodes"}
    if bad:
        raise ValueError(f"unknown stages {sorted(bad)}; expected some of ['table3', 'episodes']")
    if "table3" in stages:
        from edgenet.evaluation import run_perception

        extra = {}
        if cfg.models.get("forest_edges"):
            from forests.towel import ForestEdges

            extra["forest"] = ForestEdges.load(cfg.models.forest_edges).probabilities
        run_perception(cfg, extra=extra)
    if "episodes" in stages:
        from unfolding.protocol import run_episodes

        run_episodes(cfg)


if __name__ == "__main__":
    main()
