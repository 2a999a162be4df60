"""Every edge model on the same validation frames of the training towel, scored alike.

train.py's `val/acc` is not comparable across models: the local detector scores sampled patches,
the FCNs scored crops. This scores the exported models on the frames that evaluate.py's beta
curve uses (the validation configurations as train.py split them, `validation.frames` evenly
spaced frames), against the painted training labels and the exact mesh labels, with the fused
model at evaluate.yaml's beta. Nothing here is chosen on cloths a-d.

  python scripts/validation_accuracy.py models.local=outputs/runs/local_patch_scale/model.onnx \
      models.own=outputs/runs/edge_unet_scale/model.onnx [validation.frames=320] [threads=2]
"""
from __future__ import annotations

import sys

import unfolding  # noqa: F401  (import-order guard: edgenet before mujoco)
from edgenet.evaluation import frame_probabilities, score_methods, script_pipeline, validation_frames


def main(overrides: list[str]) -> None:
    cfg, pipe, methods = script_pipeline(overrides)
    val = validation_frames(cfg, pipe.pp)
    per_frame = frame_probabilities(pipe, val, methods, desc="validation frames")
    print(f"{cfg.validation.dataset_dir}: {len(val)} validation frames, beta {cfg.beta}; % of edge pixels right")
    for truth, name in (("labels", "painted labels (training)"), ("exact", "exact mesh labels")):
        r = score_methods(per_frame, cfg.threshold, beta=cfg.beta, truth=truth)
        print(f"  {name:27s} " + "  ".join(f"{m} {100 * v['accuracy']:.2f}" for m, v in r.items()))


if __name__ == "__main__":
    main(sys.argv[1:])
